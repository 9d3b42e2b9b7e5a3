"""Time-frequency spectra (wavelet scalograms) of the mid-span torsion and vertical motion, Table 7 cases 5
(stress stiffening) and 6 (large deformation) at 42 m/s, xi = 0.3 % (paper Figs. 34-35), on models/paper_1650m
with the shipped synthetic truss RF.

    python experiments/time_frequency.py [--speed 42] [--damping 0.003] [--study-dir out/paper_study]
        [--out out/time_frequency] [--quick] [--no-run] [--any-study]

What it does
------------
Reads the paper's study (``paper_study.load_or_run``) and, per geometry, computes the amplitude-scaled
Morlet scalogram (``analysis.spectra.morlet_scalogram``: w0 = 12, i.e. a relative frequency resolution
sigma_f / f = 1/12 at every frequency and a time width sigma_t = 2 cycles of the frequency; a sinusoid
reads its amplitude; 300 log-spaced frequencies from 0.5 to 6 f0) of the mid-span alpha and h, and the
ridges of the harmonics 1..5 f0 (``analysis.spectra.scalogram_ridges``: the largest amplitude within
+-0.25 f0 of i f0, log-parabola refined) over the time outside the cone of influence (4 sigma_t from the
record's ends). f0 is the study's (``analyse_run``: the mid-span torsion's spectral peak over the second
half of the record). The figures show log10 of the amplitude relative to the fundamental's largest, with
the ridges drawn over it. Why a scalogram and not the STFT of ``spectra.py``: the STFT's window is 12
cycles of f0 at every frequency; the wavelet keeps the same relative resolution at 2-5 f0 and a shorter
time width there (the paper's Figs. 34-35 are wavelet spectra); the JSON also gives the STFT's harmonic
amplitudes (``analysis.spectra.harmonic_tracks``, last frame) as a cross-check of the levels.

JSON, per geometry and DOF, per order i = 1..5: the ridge frequency (median over the interior, and its
ratio to i f0), the ridge amplitude (median, first and last interior quarter, and relative to the
fundamental), and ``locked``: the ridge stays within half a resolution (f / (2 w0)) of i f0 over 90 % of the
interior -- a ridge that wanders is the skirt of another component or noise, not an i f0 component.

Cost: reading the study and four scalograms, ~10-20 s.

Output (``--out``): ``fig34_time_frequency_case<5>_U<U>_xi<xi>.png`` (stress stiffening),
``fig35_time_frequency_case<6>_U<U>_xi<xi>.png`` (large deformation), ``time_frequency.json``.
"""

from __future__ import annotations

import sys

import numpy as np
import paper_study as ps

from taichi_flutter.study import figures as fg

NAME = "time_frequency"
ORDERS = (1, 2, 3, 4, 5)
W0 = 12.0
N_FREQ = 300
DOFS = (("alpha", "torsion", np.rad2deg(1.0), "deg"), ("h", "vertical", 1.0, "m"))
FIG_NO = {"stress-stiffening": 34, "large-deformation": 35}


def ridge_table(sc, f0: float) -> tuple:
    """(ridge frequencies, amplitudes (n_orders, n_t)) and the per-order summary of one scalogram."""
    from taichi_flutter.analysis.spectra import scalogram_ridges

    f, a = scalogram_ridges(sc, f0, ORDERS)
    summary = []
    a1 = np.nanmedian(a[0])
    for k, i in enumerate(ORDERS):
        inside = np.isfinite(f[k])
        fi, ai = f[k][inside], a[k][inside]
        q = max(1, len(ai) // 4)
        locked = float(np.mean(np.abs(fi / (i * f0) - 1.0) < 0.5 / W0))
        summary.append({"order": i, "ridge_frequency_hz": float(np.median(fi)),
                        "ridge_over_order_f0": float(np.median(fi) / (i * f0)),
                        "amplitude_median": float(np.median(ai)), "amplitude_first_quarter": float(np.median(ai[:q])),
                        "amplitude_last_quarter": float(np.median(ai[-q:])),
                        "relative_to_f0": float(np.median(ai) / a1), "locked_fraction": locked, "locked": locked >= 0.9})
    return f, a, summary


def plot(out, st, g, U, xi, f0, scs, ridges, written):
    plt = fg._plt()
    fig, axes = plt.subplots(2, 1, figsize=(9, 7), sharex=True)
    for (dof, label, scale, unit), ax in zip(DOFS, axes):
        sc = scs[dof]
        a = sc.amplitude
        ref = np.nanmax(np.where(sc.valid, a, np.nan))
        img = np.log10(np.maximum(a / ref, 1e-6))
        step = max(1, len(sc.t) // 1500)
        m = ax.pcolormesh(sc.t[::step], sc.f / f0, img[:, ::step], shading="auto", cmap="viridis", vmin=-5, vmax=0)
        f, amp = ridges[dof]
        for k, i in enumerate(ORDERS):
            ax.plot(sc.t[::step], f[k][::step] / f0, "w-", lw=0.7)
        edge = sc.params["edge_sigmas"] * sc.params["sigma_t"]
        ax.plot(edge, sc.f / f0, "w--", lw=0.6)
        ax.plot(sc.t[-1] - edge, sc.f / f0, "w--", lw=0.6)
        ax.set_yscale("log")
        ax.set_yticks(ORDERS)
        ax.set_yticklabels([f"{i} f0" for i in ORDERS])
        ax.set_ylabel(f"{label}: f / f0")
        ax.set_title(f"{label}: log10(amplitude / max), ridges white, cone of influence dashed", fontsize=8)
        fig.colorbar(m, ax=ax, pad=0.01)
    axes[-1].set_xlabel("t (s)")
    case = ps.table7_case(g, xi)
    fig.suptitle(f"case {case} ({g}), U = {U:g} m/s, xi = {100 * xi:g} %: mid-span Morlet scalogram (w0 = {W0:g}), "
                 f"f0 = {f0:.4f} Hz", fontsize=9)
    name = f"fig{FIG_NO.get(g, 36)}_time_frequency_case{case}_U{U:g}_xi{xi:g}.png"
    fg._save(fig, out / name, written)


def main(argv=None):
    args, st, out, t0 = ps.start(NAME, __doc__, argv, speed=42.0)
    if args.damping == 0.0 and not any(a.startswith("--damping") for a in (argv or sys.argv[1:])):
        args.damping = 0.003 if 0.003 in st.config.dampings else 0.0  # the paper's Figs. 34-35 are at 0.3 %
    from taichi_flutter.analysis.spectra import harmonic_tracks, morlet_scalogram
    from taichi_flutter.study.postprocess import spectrogram

    U, xi = ps.pick_speed(st, args.speed, args.damping), args.damping
    figures, entries = [], {}
    for g in st.geometries:
        if not st.oscillating(g, U, xi):
            print(f"U = {U:g} m/s, xi = {xi:g}, {g}: not oscillating, no scalogram")
            continue
        e, c, run = st.entry(g, U, xi), st.case(g, U, xi), st.runs[g]
        f0 = float(e["frequency"])
        fs = 1.0 / (run.t_mid[1] - run.t_mid[0])
        freqs = np.geomspace(0.5 * f0, 6.0 * f0, N_FREQ)
        scs, ridges, dof_out = {}, {}, {}
        sa, sh = spectrogram(run, c, f0)
        stft = {"alpha": harmonic_tracks(sa, f0, ORDERS)[0][:, -1], "h": harmonic_tracks(sh, f0, ORDERS)[0][:, -1]}
        for k, (dof, label, scale, unit) in enumerate(DOFS):
            x = run.mid[c, :, 2 if dof == "alpha" else 0]
            scs[dof] = morlet_scalogram(x, fs, freqs, w0=W0)
            f, a, summary = ridge_table(scs[dof], f0)
            ridges[dof] = (f, a)
            for s, v in zip(summary, stft[dof]):
                s["stft_last_frame_amplitude"] = float(abs(v))
                for key in ("amplitude_median", "amplitude_first_quarter", "amplitude_last_quarter",
                            "stft_last_frame_amplitude"):
                    s[key] *= scale
            dof_out[dof] = {"unit": unit, "orders": summary}
            print(f"case {ps.table7_case(g, xi)} {g:18s} {label:8s}: " + ", ".join(
                f"{s['order']} f0 {s['ridge_over_order_f0']:.4f} x {s['amplitude_median']:.3g} {unit}"
                f"{'' if s['locked'] else ' (not locked)'}" for s in summary))
        plot(out, st, g, U, xi, f0, scs, ridges, figures)
        entries[g] = {"case": ps.table7_case(g, xi), "f0_hz": f0, "alpha_amplitude_deg": e["alpha_amplitude_deg"],
                      "settled": e.get("settled"), "record_s": float(run.t_mid[-1]), "dofs": dof_out}
    ps.finish(out, NAME, st, {"speed": U, "damping": xi, "w0": W0, "frequency_grid": [0.5, 6.0, N_FREQ],
                              "edge_sigmas": 4.0, "geometries": entries,
                              "units": {"frequency": "Hz", "amplitude": "deg (alpha), m (h)"}}, figures, t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
