"""Mean displacement at the stable stage: mid-span mean against wind speed (paper Fig. 18) and the mean
vertical displacement along the span (Fig. 19), on models/paper_1650m with the shipped synthetic truss RF.

    python experiments/mean_displacement.py [--speed 40] [--damping 0] [--study-dir out/paper_study]
        [--out out/mean_displacement] [--quick] [--no-run]

What it does
------------
Reads the paper's study (``paper_study.load_or_run``). The mean of a case is the mean over the window of
whole cycles of its stable stage (``analysis.amplitude.stable_amplitude``: the same window as its
stable amplitude), of the displacement from the dead-load equilibrium (the runs start there); positive h
= uplift.

* ``fig18_mean_vs_speed.png``: mid-span mean h and mean alpha against speed, cases 3-6, and mean h
  against the stable torsional amplitude (the paper's uplift grows with the amplitude: the JSON gives
  h_mean / A_alpha^2 per case to check a quadratic scaling);
* ``fig19_mean_span_U<U>_xi<xi>.png``: the span-wise mean h at ``--speed`` (default 40 m/s, see
  span_amplitudes.py), both geometries (``taichi_flutter.study.figures.span_shapes``);
* ``mean_span_all_speeds.png``: the span-wise mean h at every oscillating speed of ``--damping``, one
  panel per geometry (whether the uplift keeps its shape as it grows).

JSON: the mid-span means per case, the span-wise mean arrays, and per span curve its mid-span value,
maximum, where it is, and how often it changes sign along the span (0: one-signed, a V-S-1-like uplift).

Cost: a few seconds.

Output (``--out``): the three PNGs and ``mean_displacement.json``.
"""

from __future__ import annotations

import sys

import numpy as np
import paper_study as ps

from taichi_flutter.study import figures as fg

NAME = "mean_displacement"


def span_stats(x, y) -> dict:
    y = np.asarray(y, dtype=float)
    k = int(np.nanargmax(np.abs(y)))
    inner = y[np.abs(y) > 0.05 * np.abs(y[k])]  # the sign changes of the shape, not of the end zeros
    return {"mid_span_m": float(np.interp(0.5 * (x[0] + x[-1]), x, y)), "max_m": float(y[k]),
            "x_of_max_m": float(x[k]), "sign_changes": int(np.sum(np.diff(np.sign(inner)) != 0))}


def plot_vs_speed(out, st, written):
    plt = fg._plt()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    for g in st.geometries:
        color, marker = fg.STYLE.get(g, ("k", "x"))
        for xi in st.config.dampings:
            sel = [e for e in st.time_domain[g] if e["damping"] == xi and "h_mean_m" in e]
            if not sel:
                continue
            u = [e["speed"] for e in sel]
            ls, mfc = ("-", color) if xi == 0 else (":", "white")
            lab = f"case {ps.table7_case(g, xi)}: {g}, xi = {100 * xi:g} %"
            axes[0].plot(u, [e["h_mean_m"] for e in sel], marker=marker, ls=ls, color=color, mfc=mfc, label=lab)
            axes[1].plot(u, [e["alpha_mean_deg"] for e in sel], marker=marker, ls=ls, color=color, mfc=mfc, label=lab)
            osc = [e for e in sel if e.get("oscillating")]
            axes[2].plot([e["alpha_amplitude_deg"] for e in osc], [e["h_mean_m"] for e in osc], marker=marker, ls=ls,
                         color=color, mfc=mfc, label=lab)
    axes[0].set_ylabel("mean vertical displacement at mid-span (m, + up)")
    axes[1].set_ylabel("mean torsion at mid-span (deg)")
    axes[2].set_ylabel("mean vertical displacement at mid-span (m, + up)")
    axes[2].set_xlabel("stable torsional amplitude at mid-span (deg)")
    for ax in axes[:2]:
        ax.set_xlabel("wind speed U (m/s)")
    for ax in axes:
        ax.axhline(0, color="k", lw=0.5)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.suptitle("mean displacement at mid-span at the stable stage (cf. paper Fig. 18)", fontsize=10)
    fg._save(fig, out / "fig18_mean_vs_speed.png", written)


def plot_all_speeds(out, st, x, damping, written):
    plt = fg._plt()
    fig, axes = plt.subplots(len(st.geometries), 1, figsize=(8, 2.6 * len(st.geometries) + 0.6), sharex=True,
                             squeeze=False)
    for ax, g in zip(axes[:, 0], st.geometries):
        an = st.analysis(g)
        run = st.runs[g]
        sel = [c for c in range(len(run.speeds)) if abs(run.dampings[c] - damping) < 1e-12
               and an["cases"][c].get("oscillating")]
        cmap = plt.get_cmap("viridis")
        for j, c in enumerate(sel):
            ax.plot(x, an["arrays"]["span_h_mean"][c], color=cmap(j / max(len(sel) - 1, 1)),
                    label=f"{run.speeds[c]:g} m/s")
        ax.axhline(0, color="k", lw=0.5)
        ax.set_title(f"{g}, xi = {100 * damping:g} %", fontsize=9)
        ax.set_ylabel("mean h (m, + up)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
    axes[-1, 0].set_xlabel("arc length along the deck (m)")
    fg._save(fig, out / "mean_span_all_speeds.png", written)


def main(argv=None):
    args, st, out, t0 = ps.start(NAME, __doc__, argv, speed=40.0)
    figures: list = []
    x = st.deck_x()
    plot_vs_speed(out, st, figures)
    U, xi = ps.chosen(st, args)
    analyses = {g: st.analysis(g) for g in st.geometries if st.oscillating(g, U, xi)}
    if analyses:
        case = st.case(next(iter(analyses)), U, xi)
        fg.span_shapes(out, {g: st.runs[g] for g in analyses}, analyses, case, x, None, figures,
                       panels=("h_mean",), name=f"fig19_mean_span_U{U:g}_xi{xi:g}.png")
    plot_all_speeds(out, st, x, xi, figures)
    mid, span = {}, {}
    for g in st.geometries:
        an = st.analysis(g)
        mid[g] = []
        for c, e in enumerate(st.time_domain[g]):
            if "h_mean_m" not in e:
                continue
            a = e.get("alpha_amplitude_deg")
            mid[g].append({"case": ps.table7_case(g, e["damping"]), "speed": e["speed"], "damping": e["damping"],
                           "h_mean_m": e["h_mean_m"], "alpha_mean_deg": e["alpha_mean_deg"],
                           "alpha_amplitude_deg": a, "oscillating": e.get("oscillating"), "settled": e.get("settled"),
                           "h_mean_per_alpha_amp_sq_m_per_deg2": e["h_mean_m"] / a**2 if e.get("oscillating") else None,
                           "span": span_stats(x, an["arrays"]["span_h_mean"][c])})
        c = st.case(g, U, xi)
        span[g] = an["arrays"]["span_h_mean"][c]
    print(f"{'geometry':18s} {'xi %':>5} {'U':>4} {'h mean mid (m)':>15} {'alpha mean (deg)':>17} {'amp (deg)':>10} "
          f"{'h/A^2':>9} {'span max (m)':>13} {'at x (m)':>9} {'sign chg':>8}")
    for g, rows in mid.items():
        for r in rows:
            q = r["h_mean_per_alpha_amp_sq_m_per_deg2"]
            print(f"{g:18s} {100 * r['damping']:5.1f} {r['speed']:4.0f} {r['h_mean_m']:+15.5f} "
                  f"{r['alpha_mean_deg']:+17.4f} "
                  f"{r['alpha_amplitude_deg'] or 0:10.3f} {'-' if q is None else f'{q:+.2e}':>9} "
                  f"{r['span']['max_m']:+13.5f} {r['span']['x_of_max_m']:9.0f} {r['span']['sign_changes']:8d}")
    ps.finish(out, NAME, st, {"mid_span": mid, "span_speed": U, "span_damping": xi, "x_m": x,
                              "span_h_mean_m": span,
                              "units": {"h": "m from the dead-load equilibrium, + up", "alpha": "deg, + nose up"}},
              figures, t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
