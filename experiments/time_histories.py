"""Mid-span torsion and vertical histories at chosen wind speeds, both geometries (paper Figs. 13, 22, 33),
on models/paper_1650m with the shipped synthetic truss RF.

    python experiments/time_histories.py [--cases 28:0,40:0,42:0.003] [--study-dir out/paper_study]
        [--out out/time_histories] [--quick] [--no-run]

What it does
------------
Reads the paper's study (``paper_study.load_or_run``) and, for each ``U:xi`` of ``--cases`` (default:
28 m/s and 40 m/s undamped, 42 m/s at 0.3 %: the paper's Figs. 13 (28 m/s), 22 (32 m/s, ~8.8 deg in the
paper's frequency domain, 10 deg here at 40 m/s) and 33 (42 m/s, xi = 0.3 %)), plots the mid-span
torsion alpha and vertical displacement h of stress stiffening (case 3/5) and large deformation (case
4/6) against time (``taichi_flutter.study.figures.time_histories``, the study command's figure), and their
cycle-by-cycle envelopes (``analysis.amplitude.cycle_envelope`` at the case's f0: amplitude of alpha and
h, and the cycle mean of h, the uplift of Fig. 13). The runs start in the frequency-domain LCO's
flutter-branch motion where there is a stable LCO (the study's ``start = "lco"``), so the growth phase of
the paper's Fig. 13 (from a small perturbation) is not part of these records.

JSON: per case and geometry, the stable-stage numbers of the study summary (amplitude, A_inf, mean,
f0, settled) and the envelopes plotted (cycle centre, alpha and h amplitude, h mean).

Cost: a few seconds.

Output (``--out``): ``mid_span_histories_U<U>_xi<xi>.png``, ``envelopes_U<U>_xi<xi>.png``, ``time_histories.json``.
"""

from __future__ import annotations

import sys

import numpy as np
import paper_study as ps

from taichi_flutter.study import figures as fg

NAME = "time_histories"
KEEP = ("alpha_amplitude_deg", "alpha_amplitude_inf_deg", "alpha_mean_deg", "h_amplitude_m", "h_mean_m",
        "frequency", "settled", "drift_per_cycle", "oscillating", "unstable")


def envelopes(run, case: int, f0: float) -> dict:
    from taichi_flutter.analysis.amplitude import cycle_envelope
    from taichi_flutter.study.postprocess import ALPHA, H

    fs = 1.0 / (run.t_mid[1] - run.t_mid[0])
    ea = cycle_envelope(run.mid[case, :, ALPHA], fs, f0)
    eh = cycle_envelope(run.mid[case, :, H], fs, f0)
    return {"t_center_s": ea.t_center, "alpha_amplitude_deg": np.rad2deg(ea.amplitude),
            "h_amplitude_m": eh.amplitude, "h_mean_m": eh.mean}


def plot_envelopes(out, title, env, name, written):
    plt = fg._plt()
    fig, axes = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    for geom, e in env.items():
        color = fg.STYLE.get(geom, ("k", "x"))[0]
        for ax, key in zip(axes, ("alpha_amplitude_deg", "h_amplitude_m", "h_mean_m")):
            ax.plot(e["t_center_s"], e[key], ".-", color=color, ms=3, lw=0.8, label=geom)
    for ax, lab in zip(axes, ("alpha amplitude per cycle (deg)", "h amplitude per cycle (m)", "h cycle mean (m)")):
        ax.set_ylabel(lab, fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_title(title, fontsize=10)
    axes[-1].set_xlabel("t (s, cycle centre)")
    fg._save(fig, out / name, written)


def main(argv=None):
    args, st, out, t0 = ps.start(NAME, __doc__, argv, cases="28:0,40:0,42:0.003")
    figures, cases = [], []
    for U, xi in ps.case_list(st, args.cases):
        c = st.case(st.geometries[0], U, xi)
        tag = f"U{U:g}_xi{xi:g}"
        fg.time_histories(out, st.runs, c, figures, name=f"mid_span_histories_{tag}.png")
        entry = {"speed": U, "damping": xi, "geometries": {}}
        env = {}
        for g in st.geometries:
            e = st.entry(g, U, xi)
            entry["geometries"][g] = {"case": ps.table7_case(g, xi), **{k: e.get(k) for k in KEEP}}
            if st.oscillating(g, U, xi):
                env[g] = envelopes(st.runs[g], c, e["frequency"])
                entry["geometries"][g]["envelope"] = env[g]
            print(f"U = {U:g} m/s, xi = {100 * xi:g} %, {g:18s}: alpha {e.get('alpha_amplitude_deg', np.nan):.3f} deg "
                  f"(A_inf {e.get('alpha_amplitude_inf_deg', np.nan):.3f}), h {e.get('h_amplitude_m', np.nan):.4f} m, "
                  f"h mean {e.get('h_mean_m', np.nan):+.4f} m, settled {e.get('settled')}")
        if env:
            plot_envelopes(out, f"mid-span cycle envelopes, U = {U:g} m/s, xi = {100 * xi:g} %", env,
                           f"envelopes_{tag}.png", figures)
        cases.append(entry)
    ps.finish(out, NAME, st, {"cases": cases}, figures, t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
