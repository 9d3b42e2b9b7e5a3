"""Flutter (LCO) frequency against wind speed, Table 7 cases 1, 3 and 4 (paper Fig. 31), on models/paper_1650m
with the shipped synthetic truss RF.

    python experiments/flutter_frequency.py [--damping 0] [--study-dir out/paper_study] [--out out/flutter_frequency]
        [--quick] [--no-run] [--any-study]

What it does
------------
Reads the paper's study (``paper_study.load_or_run``) and plots, against wind speed, at one structural damping
(default 0: cases 1, 3, 4; ``--damping 0.003``: cases 2, 5, 6):

* frequency domain (case 1): the frequency of the stable LCO of the T-S-1 branch (the full-mode nonlinear
  branch, ``summary.json`` ``frequency_domain.<xi>.lco``) and the linear flutter point (critical speed and
  frequency);
* time domain (cases 3, 4): f0 of the mid-span torsion, the peak of a zero-padded Hann spectrum refined by
  a Gaussian fit (``analysis.spectra.fundamental_frequency``, via ``study.postprocess.analyse_run``:
  recomputed from the records, ``PaperStudy.time_domain``), over the second half of the record; filled
  where the case settled, open where not (its f0 is that of a changing amplitude).

The bin of a time-domain f0 is ``1 / T_half`` (T_half: the second half of the record, 150 s: 0.0067 Hz); the
Gaussian refinement reads a clean tone far below a bin (``tests/analysis/test_spectra.py``), so the
differences of 1e-4 Hz between the geometries are resolved where the amplitude is steady. The JSON gives
the bin per case.

JSON: per speed the frequency-domain LCO frequency, the time-domain f0 of both geometries, their window
and settled flag, and the differences (time - frequency domain, %, and LD - SS, Hz).

Cost: reading the study, a few seconds.

Output (``--out``): ``fig31_flutter_frequency_xi<xi>.png``, ``flutter_frequency.json``.
"""

from __future__ import annotations

import sys

import paper_study as ps

from taichi_flutter.study import figures as fg

NAME = "flutter_frequency"


def table(st, damping: float) -> dict:
    """The frequency-domain LCO frequencies and the time-domain f0 per geometry at ``damping``."""
    fd = next((v for k, v in st.summary["frequency_domain"].items() if abs(float(k) - damping) < 1e-12), None)
    if fd is None:
        raise SystemExit(f"the study has no frequency-domain case at xi = {damping:g}")
    fd_lco = {float(r["speed"]): float(r["frequency"]) for r in fd["lco"] if r["stable"]}
    rows = []
    for U in sorted({float(e["speed"]) for g in st.geometries for e in st.time_domain[g]
                     if abs(e["damping"] - damping) < 1e-12} | set(fd_lco)):
        row = {"speed": U, "fd_lco_frequency_hz": fd_lco.get(U)}
        for g in st.geometries:
            e = st.entry(g, U, damping)
            osc = bool(e and e.get("oscillating") and not e.get("unstable") and e.get("frequency"))
            f = float(e["frequency"]) if osc else None
            row[g] = {"case": ps.table7_case(g, damping), "f0_hz": f, "settled": bool(osc and e.get("settled")),
                      "bin_hz": 2.0 / float(st.runs[g].t_mid[-1]) if osc else None,
                      "alpha_amplitude_deg": e.get("alpha_amplitude_deg") if osc else None,
                      "vs_fd_percent": None if f is None or U not in fd_lco else 100.0 * (f / fd_lco[U] - 1.0)}
        fs = [row[g]["f0_hz"] for g in ("stress-stiffening", "large-deformation") if g in row]
        row["ld_minus_ss_hz"] = fs[1] - fs[0] if len(fs) == 2 and None not in fs else None
        rows.append(row)
    return {"case": ps.table7_case("frequency", damping), "critical_speed": fd["critical_speed"],
            "critical_frequency": fd["critical_frequency"], "rows": rows}


def plot(out, tab: dict, geometries, damping: float, written: list):
    plt = fg._plt()
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    rows = tab["rows"]
    U = [r["speed"] for r in rows if r["fd_lco_frequency_hz"] is not None]
    ax.plot(U, [r["fd_lco_frequency_hz"] for r in rows if r["fd_lco_frequency_hz"] is not None], "-",
            color="0.6", lw=4, zorder=0, label=f"case {tab['case']}: frequency domain (stable LCO)")
    ax.plot([tab["critical_speed"]], [tab["critical_frequency"]], "k*", ms=9,
            label=f"linear flutter {tab['critical_speed']:.2f} m/s, {tab['critical_frequency']:.4f} Hz")
    for g in geometries:
        color, marker = fg.STYLE.get(g, ("C0", "o"))
        pts = [(r["speed"], r[g]["f0_hz"], r[g]["settled"]) for r in rows if r[g]["f0_hz"] is not None]
        if not pts:
            continue
        ax.plot([p[0] for p in pts], [p[1] for p in pts], "-", color=color, lw=0.8,
                label=f"case {ps.table7_case(g, damping)}: {g}")
        for u, f, settled in pts:
            ax.plot(u, f, marker, color=color, ms=5, mfc=color if settled else "none")
    ax.set_xlabel("U (m/s)")
    ax.set_ylabel("flutter frequency (Hz)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(f"flutter (LCO) frequency vs wind speed, xi = {100 * damping:g} % (open: not settled)", fontsize=9)
    fg._save(fig, out / f"fig31_flutter_frequency_xi{damping:g}.png", written)


def main(argv=None):
    args, st, out, t0 = ps.start(NAME, __doc__, argv, options=(
        ("--damping", {"type": float, "default": 0.0, "help": "structural damping ratio (default 0: cases 1, 3, 4)"}),))
    figures: list = []
    tab = table(st, args.damping)
    plot(out, tab, st.geometries, args.damping, figures)
    print(f"{'U':>4} {'FD (Hz)':>9} " + " ".join(f"{g[:6]:>9} {'vs FD %':>8}" for g in st.geometries))
    for r in tab["rows"]:
        f = lambda v, s="{:9.5f}": "        -" if v is None else s.format(v)  # noqa: E731
        print(f"{r['speed']:4.0f} {f(r['fd_lco_frequency_hz'])} " + " ".join(
            f"{f(r[g]['f0_hz'])} {f(r[g]['vs_fd_percent'], '{:+8.3f}')}" for g in st.geometries))
    ps.finish(out, NAME, st, {"damping": args.damping, **tab,
                              "units": {"frequency": "Hz", "vs_fd_percent": "(time / frequency domain - 1) x 100"}},
              figures, t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
