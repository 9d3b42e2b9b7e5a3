"""3D vibration shapes of the deck over one cycle at the stable stage (paper Figs. 25-26), on
models/paper_1650m with the shipped synthetic truss RF.

    python experiments/deck_shapes.py [--speed 40] [--damping 0] [--snapshots 8] [--cycles 1]
        [--study-dir out/paper_study] [--out out/deck_shapes] [--quick] [--no-run]

What it does
------------
Reads the paper's study (``paper_study.load_or_run``) and, at ``--speed`` (default 40 m/s, this model's
counterpart of the paper's 32 m/s, see span_amplitudes.py), for each geometry takes the deck recorder's
(h, p, alpha) of every deck node and cuts ``--snapshots`` phase-resolved snapshots out of the last whole
cycle of the record, phase zero at the last up-crossing of the mid-span torsion that leaves ``--cycles``
cycles (``analysis.shapes.cycle_snapshots``: cubic-spline interpolation between samples; with
``--cycles`` > 1 each phase is averaged over that many consecutive cycles, which keeps only what is
locked to f0). Each snapshot is drawn as the deck's two edges in 3D (windward edge at y = -B/2 + p,
z = h + B/2 sin(alpha), leeward at y = +B/2 + p, z = h - B/2 sin(alpha); B = the deck width; vertical
scale exaggerated), and as h(x) and alpha(x) lines, one colour per phase (the lines of Figs. 25-26).
The paper reads from these figures a T-S-1 torsion with higher symmetric torsion shapes mixed in, and a
vertical shape coupling V-S-1 and V-A-1; the JSON gives, per phase, the snapshot and the part of it that
is not proportional to the cycle's largest snapshot (``higher_shape_fraction``: norm of the orthogonal
part / norm of the largest snapshot, about the cycle mean; 0 = one standing shape, a travelling or mixed
shape gives more).

Cost: a few seconds.

Output (``--out``): ``fig25_26_deck_shapes_<geometry>_U<U>_xi<xi>.png``, ``deck_shapes.json``.
"""

from __future__ import annotations

import sys

import numpy as np
import paper_study as ps

from taichi_flutter.study import figures as fg

NAME = "deck_shapes"


def snapshots(run, case: int, f0: float, n_snapshots: int, n_cycles: int):
    from taichi_flutter.analysis.shapes import cycle_snapshots
    from taichi_flutter.study.postprocess import ALPHA

    fs = 1.0 / (run.t_deck[1] - run.t_deck[0])
    u = run.deck[case]  # (T, n, 3) = (h, p, alpha)
    i_mid = int(np.flatnonzero(run.deck_nodes == run.mid_node)[0])
    return cycle_snapshots(u, fs, f0, n_snapshots=n_snapshots, n_cycles=n_cycles, axis=0,
                           reference=u[:, i_mid, ALPHA])


def higher_shape_fraction(shapes: np.ndarray) -> np.ndarray:
    """Per snapshot (n_snap, n): the norm of its part orthogonal to the cycle's largest snapshot, relative
    to the largest snapshot's norm (0: every snapshot is a multiple of one standing shape)."""
    ref = shapes[int(np.argmax(np.linalg.norm(shapes, axis=1)))]
    rr = float(ref @ ref)
    if rr == 0.0:
        return np.zeros(len(shapes))
    resid = shapes - np.outer(shapes @ ref / rr, ref)
    return np.linalg.norm(resid, axis=1) / np.sqrt(rr)


def plot(out, geom, snap, x, B, U, xi, name, written):
    plt = fg._plt()
    cmap = plt.get_cmap("tab10" if len(snap.phase) <= 10 else "viridis")
    fig = plt.figure(figsize=(14, 5.2))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ah = fig.add_subplot(2, 2, 2)
    aa = fig.add_subplot(2, 2, 4, sharex=ah)
    h, p, a = (snap.shapes[:, :, k] for k in range(3))
    for k, ph in enumerate(snap.phase):
        color = cmap(k if len(snap.phase) <= 10 else ph)
        for side in (-1.0, 1.0):
            ax3.plot(x, side * 0.5 * B + p[k], h[k] - side * 0.5 * B * np.sin(a[k]), color=color, lw=0.9)
        j = len(x) // 2
        ax3.plot([x[j], x[j]], [-0.5 * B + p[k, j], 0.5 * B + p[k, j]],
                 [h[k, j] + 0.5 * B * np.sin(a[k, j]), h[k, j] - 0.5 * B * np.sin(a[k, j])], color=color, lw=1.5)
        ah.plot(x, h[k], color=color, lw=1.0, label=f"phase {ph:.3f} T")
        aa.plot(x, np.rad2deg(a[k]), color=color, lw=1.0)
    ax3.set_xlabel("x (m)")
    ax3.set_ylabel("y (m)")
    ax3.set_zlabel("z (m)")
    ax3.set_box_aspect((4, 1, 1))
    ax3.set_title("deck edges over one cycle (mid-span cross-section drawn)", fontsize=9)
    ah.set_ylabel("h (m, + up)")
    aa.set_ylabel("alpha (deg, + nose up)")
    aa.set_xlabel("arc length along the deck (m)")
    for ax in (ah, aa):
        ax.grid(alpha=0.3)
        ax.axhline(0, color="k", lw=0.5)
    ah.legend(fontsize=6, ncol=2)
    fig.suptitle(f"{geom}: deck vibration shapes over one cycle at the stable stage, U = {U:g} m/s, "
                 f"xi = {100 * xi:g} % "
                 f"(cf. paper Figs. 25-26; {snap.n_cycles} cycle(s) phase-averaged, from t = {snap.t_ref:.1f} s)",
                 fontsize=10)
    fg._save(fig, out / name, written)


def main(argv=None):
    args, st, out, t0 = ps.start(NAME, __doc__, argv, speed=40.0, options=(
        ("--snapshots", dict(type=int, default=8, help="phases per cycle (default 8)")),
        ("--cycles", dict(type=int, default=1, help="consecutive cycles averaged per phase (default 1)"))))
    U, xi = ps.chosen(st, args)
    x = st.deck_x()
    figures: list = []
    payload = {"speed": U, "damping": xi, "deck_width_m": st.deck_width, "x_m": x, "geometries": {}}
    for g in st.geometries:
        if not st.oscillating(g, U, xi):
            print(f"{g}: not oscillating at {U:g} m/s, xi = {xi:g}")
            continue
        e = st.entry(g, U, xi)
        snap = snapshots(st.runs[g], st.case(g, U, xi), e["frequency"], args.snapshots, args.cycles)
        plot(out, g, snap, x, st.deck_width, U, xi, f"fig25_26_deck_shapes_{g}_U{U:g}_xi{xi:g}.png", figures)
        h, a = snap.shapes[:, :, 0], np.rad2deg(snap.shapes[:, :, 2])
        hf = {"h": higher_shape_fraction(h - h.mean(0)), "alpha": higher_shape_fraction(a - a.mean(0))}
        payload["geometries"][g] = {
            "case": ps.table7_case(g, xi), "f0_hz": e["frequency"], "t_ref_s": snap.t_ref, "phase": snap.phase,
            "time_s": snap.time, "n_cycles": snap.n_cycles, "h_m": h, "p_m": snap.shapes[:, :, 1], "alpha_deg": a,
            "max_abs_h_m": float(np.abs(h).max()), "max_abs_alpha_deg": float(np.abs(a).max()),
            "higher_shape_fraction": hf}
        print(f"{g:18s} t_ref {snap.t_ref:.1f} s: max |h| {np.abs(h).max():.3f} m, "
              f"max |alpha| {np.abs(a).max():.3f} deg; "
              f"part orthogonal to the largest snapshot (about the cycle mean), per phase: h "
              + " ".join(f"{v:.3f}" for v in hf["h"]) + ", alpha " + " ".join(f"{v:.3f}" for v in hf["alpha"]))
    ps.finish(out, NAME, st, payload, figures, t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())
