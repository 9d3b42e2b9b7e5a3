"""Aerodynamic work on each harmonic component per cycle, integrated over the span, with its sign (paper
Eqs. 40-41, Fig. 30), on models/paper_1650m with the shipped synthetic truss RF.

    python experiments/aerodynamic_work.py [--speed 40] [--damping 0] [--all-speeds] [--study-dir out/paper_study]
        [--out out/aerodynamic_work] [--quick] [--no-run]

What it does
------------
Reads the paper's study (``paper_study.load_or_run``) and, at ``--speed`` (default 40 m/s, this model's
counterpart of the paper's 32 m/s case 4, see harmonic_components.py), for each geometry takes the
self-excited forces the explicit solver applied to every deck node and the mid-step velocities of the
same steps (the study's ``deck_forces`` recorder: no replay; ``study.postprocess.aerodynamic_work``),
splits the velocities h', p', alpha' into components 0..5 f0 (``analysis.harmonics.harmonic_components``)
and sums the moment's work on each torsional component, the lift's on each vertical and the drag's on each
lateral one over consecutive periods T_n = 1/f0 and over the deck nodes (the nodal forces include the
tributary lengths: ``analysis.work.component_work``): W_alpha_i and W_h_i of Eqs. 40-41, per period t_n
(Fig. 30), and their mean over the interior periods (10 periods from each end of the record: the filters
ring at the ends, on components 1e-4 the size of f0, for longer than the 5 trimmed cycles; the study's
``mean_work_J``, over every valid period, is kept in the JSON). Positive = the wind feeds the component.
The solver's energy account over the same periods (``energy_balance``: wind, damping, energy change and
the residual, docs/explicit-solver.md "Energy") is the check: the works' sum over the components is the
wind's net work, which balances the damping and the change of energy. ``--all-speeds`` does the same at every
oscillating speed of ``--damping`` (the mean work per component against speed).

Accuracy: the deck is recorded at >= 12 samples per f0 cycle (5 Hz here: 27 per cycle, 5.5 per 5 f0
cycle); the forces and velocities are exact at the samples, the work integral over a period is the
trapezoid of their product (at 5.5 samples per 5 f0 cycle the power of that component is resolved only
to ~10 %; its sign is not affected).

JSON: per geometry the mean work per component (J per cycle over the span) and its sign, for moment on
alpha, lift on h and drag on p, the per-period series (t_n, W) plotted, their standard deviation over the
periods and whether each sign is resolved against that scatter (|mean| > 3 std / sqrt(n)), the energy
balance, and with ``--all-speeds`` the means per speed.

Cost: ~1 s per case.

Output (``--out``): ``fig30_work_U<U>_xi<xi>.png`` (and ``work_vs_speed_xi<xi>.png``), ``aerodynamic_work.json``.
"""

from __future__ import annotations

import sys

import numpy as np
import paper_study as ps

from taichi_flutter.study import figures as fg

NAME = "aerodynamic_work"
KINDS = (("moment_on_alpha", "moment on torsion, W_alpha_i"), ("lift_on_h", "lift on vertical, W_h_i"),
         ("drag_on_p", "drag on lateral, W_p_i"))
MARGIN_CYCLES = 10  # periods left out at each end of the record for the interior mean (see with_scatter)
GEOM_LS = {"stress-stiffening": "--", "large-deformation": "-"}


def work_at(st, geom: str, U: float, xi: float) -> dict:
    from taichi_flutter.study.postprocess import aerodynamic_work

    e = st.entry(geom, U, xi)
    return aerodynamic_work(st.runs[geom], st.case(geom, U, xi), e["frequency"], tuple(e["window_s"]), st.model)


def with_scatter(w: dict, f0: float, t_end: float) -> dict:
    """Adds, per kind, the mean over the *interior* periods (start >= MARGIN_CYCLES periods after the
    record's start and end <= MARGIN_CYCLES before its end: away from the band-pass filters'
    end ringing, which the valid interior of
    ``harmonic_components`` (5 cycles) does not remove from components 1e-4 the size of f0), its
    standard deviation over those periods and whether its sign is resolved against that scatter
    (|mean| > 3 std / sqrt(n))."""
    for kind, _ in KINDS:
        t = np.asarray(w[kind]["t_start_s"], dtype=float)
        W = np.asarray(w[kind]["span_work_J"], dtype=float)
        keep = (t >= MARGIN_CYCLES / f0) & (t + 1.0 / f0 <= t_end - MARGIN_CYCLES / f0)
        Wi = W[:, keep]
        n = int(keep.sum())
        mean = Wi.mean(axis=1) if n else np.full(W.shape[0], np.nan)
        std = Wi.std(axis=1, ddof=1) if n > 1 else np.full(W.shape[0], np.nan)
        w[kind].update({"interior_periods": [float(t[keep][0]), float(t[keep][-1] + 1.0 / f0)] if n else None,
                        "interior_n": n, "interior_mean_work_J": mean.tolist(),
                        "interior_sign": np.sign(mean).astype(int).tolist(), "std_over_periods_J": std.tolist(),
                        "sign_resolved": (np.abs(mean) > 3.0 * std / np.sqrt(max(n, 1))).tolist()})
    return w


def plot_fig30(out, works, U, xi, name, written):
    plt = fg._plt()
    cmap = plt.get_cmap("tab10")
    fig, axes = plt.subplots(1, 4, figsize=(20, 4.3))
    for g, w in works.items():
        for ax, (kind, title) in zip(axes[:3], KINDS):
            t, W = np.asarray(w[kind]["t_start_s"]), np.asarray(w[kind]["span_work_J"])
            for k, order in enumerate(w["orders"]):
                if order == 0:
                    continue
                ax.plot(t, W[k], color=cmap(order), ls=GEOM_LS.get(g, "-"), lw=1.0, marker=".", ms=3,
                        label=f"{g}: {order} f0")
            if w[kind]["interior_periods"]:
                ax.axvspan(*w[kind]["interior_periods"], color="0.9", zorder=0)
            ax.set_title(title + " (grey: the periods of the mean)", fontsize=9)
    width = 0.8 / (len(KINDS) * max(len(works), 1))
    for j, (g, w) in enumerate(works.items()):
        o = np.array(w["orders"], dtype=float)
        color = fg.STYLE.get(g, ("k", "x"))[0]
        for i, (kind, title) in enumerate(KINDS):
            axes[3].bar(o - 0.4 + (len(KINDS) * j + i + 0.5) * width, w[kind]["interior_mean_work_J"], width,
                        color=color, alpha=(1.0, 0.55, 0.25)[i], label=f"{g}: {title.split(',')[0]}")
    axes[3].set_title("mean work per cycle over the span, interior periods (+ = the wind feeds it)", fontsize=9)
    axes[3].set_xlabel("harmonic order i (component at i f0)")
    for ax in axes[:3]:
        ax.set_xlabel("t_n (s, start of the period)")
    for ax in axes:
        ax.set_yscale("symlog", linthresh=1e3)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_ylabel("work per period over the span (J)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=5, ncol=2)
    fig.suptitle(f"aerodynamic work per component, U = {U:g} m/s, xi = {100 * xi:g} % (cf. paper Fig. 30)", fontsize=10)
    fg._save(fig, out / name, written)


def plot_vs_speed(out, per_speed, xi, name, written):
    plt = fg._plt()
    cmap = plt.get_cmap("tab10")
    fig, axes = plt.subplots(1, 3, figsize=(18, 4.2))
    for g, rows in per_speed.items():
        if not rows:
            continue
        u = [r["speed"] for r in rows]
        for ax, (kind, title) in zip(axes, KINDS):
            W = np.array([r[kind]["interior_mean_work_J"] for r in rows])
            for k, order in enumerate(rows[0]["orders"]):
                if order == 0:
                    continue
                ax.plot(u, W[:, k], color=cmap(order), ls=GEOM_LS.get(g, "-"), marker="o", ms=3,
                        label=f"{g}: {order} f0")
            ax.set_title(title, fontsize=9)
    for ax in axes:
        ax.set_yscale("symlog", linthresh=1e3)
        ax.axhline(0, color="k", lw=0.5)
        ax.set_xlabel("wind speed U (m/s)")
        ax.set_ylabel("mean work per cycle over the span (J)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=5, ncol=2)
    fig.suptitle(f"aerodynamic work per component against speed, xi = {100 * xi:g} %", fontsize=10)
    fg._save(fig, out / name, written)


def main(argv=None):
    args, st, out, t0 = ps.start(NAME, __doc__, argv, speed=40.0, options=(
        ("--all-speeds", dict(action="store_true", help="also the mean work at every oscillating speed")),))
    U, xi = ps.chosen(st, args)
    figures: list = []
    works = {g: with_scatter(work_at(st, g, U, xi), st.entry(g, U, xi)["frequency"], float(st.runs[g].t_deck[-1]))
             for g in st.geometries if st.oscillating(g, U, xi)}
    for g, w in works.items():
        for kind, title in KINDS:
            print(f"U = {U:g} m/s, {g:18s} {kind:16s} work per cycle (J), orders {w['orders']}: interior mean "
                  + " ".join(f"{v:+.3e}" for v in w[kind]["interior_mean_work_J"])
                  + " (std over the periods " + " ".join(f"{v:.1e}" for v in w[kind]["std_over_periods_J"])
                  + f"; sign resolved {[int(v) for v in w[kind]['sign_resolved']]}); all valid periods "
                  + " ".join(f"{v:+.3e}" for v in w[kind]["mean_work_J"]))
    for g, w in works.items():
        eb = w.get("energy_balance")
        if eb:
            print(f"U = {U:g} m/s, {g:18s} energy balance {eb['window_s'][0]:.1f}-{eb['window_s'][1]:.1f} s: wind "
                  f"{eb['aero_work_J']:+.4e} J, damping {eb['damping_J']:+.4e} J, energy change "
                  f"{eb['energy_change_J']:+.4e} J, residual {eb['relative_error']:.2e} of the absolute works")
    if works:
        plot_fig30(out, works, U, xi, f"fig30_work_U{U:g}_xi{xi:g}.png", figures)
    payload = {"speed": U, "damping": xi, "units": "J per period T_n = 1/f0, integrated over the span",
               "geometries": {g: {"case": ps.table7_case(g, xi), **w} for g, w in works.items()}}
    if args.all_speeds:
        per_speed = {}
        for g in st.geometries:
            run = st.runs[g]
            speeds = [float(u) for u, d in zip(run.speeds, run.dampings) if abs(d - xi) < 1e-12]
            per_speed[g] = []
            for u in speeds:
                if not st.oscillating(g, u, xi):
                    continue
                w = with_scatter(work_at(st, g, u, xi), st.entry(g, u, xi)["frequency"], float(run.t_deck[-1]))
                per_speed[g].append({"speed": u, "orders": w["orders"], **{
                    kind: {k: w[kind][k] for k in ("interior_mean_work_J", "interior_sign", "sign_resolved",
                                                    "std_over_periods_J", "mean_work_J")} for kind, _ in KINDS}})
        plot_vs_speed(out, per_speed, xi, f"work_vs_speed_xi{xi:g}.png", figures)
        payload["per_speed"] = per_speed
    ps.finish(out, NAME, st, payload, figures, t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
