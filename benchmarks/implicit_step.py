"""Benchmark: time per implicit (Newmark + Newton) step in large deformation, ours vs OpenSees.

    python benchmarks/implicit_step.py [--json OUT] [--steps 40] [--dt 0.01] [--model PATH]

Model: ``models/paper_1650m/model.toml`` if it exists (its saved dead-load equilibrium), else a synthetic
four-cable suspension bridge (spine girder with rigid-link hanger anchors, four parabolic main cables,
hangers, backstays and beam towers: ~1,500 nodes / ~1,900 elements, in the size class of the paper's
1,368-node / 2,153-element single-spine model), brought to its dead-load equilibrium by our static
Newton solver first. Both solvers then integrate the same free vibration (velocity in the first
deck-torsion mode, 5 deg amplitude; the dead load held; Rayleigh 0.5 % at 0.1 and 0.3 Hz) with
average-acceleration Newmark and Newton iterations; OpenSees gets the same lumped masses
(``io.opensees.build(nodal_masses=...)``) and first solves the dead load itself. The JSON holds
``ms_per_step`` (the solver's defaults), ``opensees_ms_per_step``, the split of our time, and the
``options`` (faster predictor / modified Newton). Timings: fastest of 3 blocks (the machine is shared; the
1-minute load average at the start and the end is recorded).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PAPER_MODEL = ROOT / "models" / "paper_1650m" / "model.toml"


def synthetic_bridge(main_span=1650.0, n_seg=165, sag_ratio=0.1, side_span=500.0, n_side=40, n_tower=20):
    """A four-cable single-span suspension bridge, x along the bridge (origin mid-span), z up."""
    from taichi_flutter.model.model_builder import ModelBuilder

    b = ModelBuilder("synthetic-four-cable-suspension")
    b.material("steel", E=2.06e11, G=7.9e10, density=0.0)
    b.material("concrete", E=3.45e10, G=1.44e10, density=0.0)
    m_girder = 2.4e4  # kg/m
    b.section("girder", A=1.8, Iy=5.0, Iz=120.0, J=12.0, material="steel", mass_per_length=m_girder,
              polar_mass_per_length=2.5e6)
    b.section("tower", A=40.0, Iy=300.0, Iz=500.0, J=600.0, material="concrete", mass_per_length=1.0e5,
              polar_mass_per_length=1.0e6)
    b.section("crossbeam", A=10.0, Iy=60.0, Iz=60.0, J=100.0, material="concrete", mass_per_length=2.5e4,
              polar_mass_per_length=1.0e5)
    L = main_span
    f = sag_ratio * L
    ys = (-17.0, -15.0, 15.0, 17.0)  # two cables a side
    m_cable = 1.5e3
    A_cable, E_cable = 0.19, 2.0e11
    z_deck, z_top = 0.0, f + 10.0
    dx = L / n_seg
    xs = -L / 2 + dx * np.arange(n_seg + 1)
    # girder
    g = [b.node(x, 0.0, z_deck) for x in xs]
    for i in range(n_seg):
        b.beam(g[i], g[i + 1], "girder", orientation=(0.0, 0.0, 1.0))
    b.fix(g[0], ["ux", "uy", "uz", "rx"])
    b.fix(g[-1], ["uy", "uz", "rx"])
    # towers: two legs at y = +-16 from z = -60 to the saddle, a cross beam under the deck and at the top
    tops = {}
    for side, xt in (("w", -L / 2), ("e", L / 2)):
        legs = []
        for yl in (-16.0, 16.0):
            zz = np.linspace(-60.0, z_top, n_tower + 1)
            nodes = [b.node(xt, yl, z) for z in zz]
            b.fix(nodes[0])
            for k in range(n_tower):
                b.beam(nodes[k], nodes[k + 1], "tower", orientation=(1.0, 0.0, 0.0))
            legs.append(nodes)
        for k in (n_tower // 3, n_tower):
            b.beam(legs[0][k], legs[1][k], "crossbeam", orientation=(0.0, 0.0, 1.0))
        # saddles: rigid-link slaves of the leg tops (two cables per leg)
        tops[side] = {}
        for yc in ys:
            leg = legs[0] if yc < 0 else legs[1]
            s = b.node(xt, yc, z_top)
            b.rigid_link(leg[-1], [s])
            tops[side][yc] = s
    # hanger anchors: slaves of the girder nodes, one per cable pair side
    anchors = {}
    for i in range(1, n_seg):
        a = [b.node(xs[i], y, z_deck) for y in (-16.0, 16.0)]
        b.rigid_link(g[i], a)
        anchors[i] = a
    # dead load per cable (girder shared by four cables, plus the cable itself): H = w L^2 / (8 f)
    w = (m_girder / 4 + m_cable) * 9.80665
    H = w * L**2 / (8 * f)
    for yc in ys:
        zc = z_top - f + 4 * f * (xs / L) ** 2  # parabola: z_top at the towers, sag f at mid-span
        cn = [tops["w"][yc]] + [b.node(xs[i], yc, zc[i]) for i in range(1, n_seg)] + [tops["e"][yc]]
        for i in range(n_seg):
            slope = 8 * f * (0.5 * (xs[i] + xs[i + 1])) / L**2
            b.truss(cn[i], cn[i + 1], A=A_cable, E=E_cable, mass_per_length=m_cable, tension_only=True,
                    tension=H * np.sqrt(1 + slope**2))
        for i in range(1, n_seg):
            a = anchors[i][0] if yc < 0 else anchors[i][1]
            b.truss(cn[i], a, A=0.006, E=E_cable, mass_per_length=50.0, tension_only=True, tension=w * dx)
        # backstays: straight to ground anchors, same horizontal tension
        for side, sgn in (("w", -1.0), ("e", 1.0)):
            xa = sgn * (L / 2 + side_span)
            anchor = b.node(xa, yc, -60.0)
            b.fix(anchor)
            xb = np.linspace(sgn * L / 2, xa, n_side + 1)
            zb = np.linspace(z_top, -60.0, n_side + 1)
            nodes = [tops[side][yc]] + [b.node(xb[k], yc, zb[k]) for k in range(1, n_side)] + [anchor]
            slope = (z_top + 60.0) / side_span
            for k in range(n_side):
                b.truss(nodes[k], nodes[k + 1], A=A_cable, E=E_cable, mass_per_length=m_cable, tension_only=True,
                        tension=H * np.sqrt(1 + slope**2))
    b.load_case("dead", gravity=1.0)
    return b.build()


def load_case_model(path):
    """(model, state0, dead-load case name, deck node indices, description)."""
    from taichi_flutter.fem.state import StructuralState
    from taichi_flutter.model.toml_io import load_model

    if path is not None and Path(path).exists():
        model = load_model(path)
        deck = model.groups.get("deck")
        if deck is None:
            raise SystemExit(f"{path}: no 'deck' group to excite")
        return model, StructuralState.initial(model), "dead", np.asarray(deck), str(Path(path).relative_to(ROOT))
    return None


def synthetic_case():
    from taichi_flutter.fem.static import solve_static
    from taichi_flutter.fem.system import StructuralSystem

    model = synthetic_bridge()
    res = solve_static(StructuralSystem(model), "dead", n_steps=4)
    X = model.coords
    deck = np.flatnonzero((np.abs(X[:, 1]) < 1e-9) & (np.abs(X[:, 2]) < 1e-9))
    return model, res.state, "dead", deck, "synthetic four-cable suspension bridge (benchmarks/implicit_step.py)"


def torsional_velocity(system, state0, dead, deck, amplitude=np.radians(5.0), n_modes=12):
    """Initial velocity in the first mode dominated by deck torsion (the paper's T-S-1 branch), scaled to
    a deck torsion amplitude of 5 deg: v0 = omega A phi / max|phi_rx(deck)|. Returns (v0, Hz, mode #)."""
    from taichi_flutter.fem.modal import modal_analysis

    F = system.external_force(dead)
    modes = modal_analysis(system, n_modes, state=state0, f_ext=F)
    rx = np.abs(modes.shapes[:, deck, 3]).max(axis=1)
    other = np.abs(modes.shapes[:, deck, :3]).max(axis=(1, 2)) / 20.0  # 20 m ~ deck width scale
    k = int(np.flatnonzero(rx > other)[0]) if np.any(rx > other) else int(np.argmax(rx))
    v0 = modes.omega[k] * amplitude * modes.shapes[k] / rx[k]
    return v0, float(modes.frequency[k]), k + 1


def time_ours(system, state0, dead, v0, dt, n_steps, rayleigh, blocks=3, **options):
    from taichi_flutter.time.implicit import ImplicitSolver, newmark

    solver = ImplicitSolver(system, dt, newmark(), geometry="large-deformation", dead_load=dead, state0=state0,
                            rayleigh=rayleigh, **options)
    ds = solver.initial(velocity=v0)
    for _ in range(2):  # warm-up (kernel compilation is not part of a step)
        ds, _ = solver.step(ds)
    for k in solver.timing:
        solver.timing[k] = 0.0
    f0 = solver.factorizations
    iters = []
    best = None
    for block in range(blocks):  # the machine is shared: keep the fastest block of n_steps
        for k in solver.timing:
            solver.timing[k] = 0.0
        t0 = time.perf_counter()
        for _ in range(n_steps):
            ds, info = solver.step(ds)
            iters.append(info["iterations"])
        wall = time.perf_counter() - t0
        if best is None or wall < best[0]:
            best = (wall, dict(solver.timing))
    wall, timing = best
    parts = {k: 1e3 * v / n_steps for k, v in timing.items()}
    parts["other"] = 1e3 * wall / n_steps - sum(parts.values())
    return {
        "ms_per_step": 1e3 * wall / n_steps,
        "newton_iterations_per_step": float(np.mean(iters)),
        "factorizations_per_step": (solver.factorizations - f0) / (n_steps * blocks),
        "breakdown_ms_per_step": {k: round(v, 2) for k, v in parts.items()},
        "final": solver.nodal_displacements(ds, []),
        "ds": ds,
        "solver": solver,
    }


def time_opensees(model, masses, dead, v0, dt, n_steps, rayleigh, record, blocks=3):
    import openseespy.opensees as ops

    from taichi_flutter.io import opensees as tos

    t0 = time.perf_counter()
    _, om = tos.static_solve(model, dead, n_steps=10, return_build=True, nodal_masses=masses)
    t_static = time.perf_counter() - t0
    ops.loadConst("-time", 0.0)
    ops.wipeAnalysis()
    tos.set_initial_velocity(om, model, v0)
    tos.define_newmark(tol=1e-8, rayleigh=rayleigh)
    for _ in range(2):
        if ops.analyze(1, float(dt)) != 0:
            raise RuntimeError("OpenSees transient step failed")
    iters = 0
    wall = np.inf
    for block in range(blocks):
        t0 = time.perf_counter()
        for _ in range(n_steps):
            if ops.analyze(1, float(dt)) != 0:
                raise RuntimeError("OpenSees transient step failed")
            iters += ops.testIter()
        wall = min(wall, time.perf_counter() - t0)
    iters /= blocks
    rec = np.array([ops.nodeDisp(om.node_tag(int(i))) for i in record])
    ops.wipe()
    return {"ms_per_step": 1e3 * wall / n_steps, "newton_iterations_per_step": iters / n_steps,
            "static_dead_load_s": t_static, "record": rec}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--model", default=str(PAPER_MODEL), help="model file (default: models/paper_1650m)")
    ap.add_argument("--synthetic", action="store_true", help="use the synthetic bridge even if the model exists")
    ap.add_argument("--steps", type=int, default=10, help="steps per timed block (3 blocks, fastest kept)")
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--no-opensees", action="store_true")
    args = ap.parse_args(argv)

    import os

    load0 = os.getloadavg()[0]
    from taichi_flutter import backend

    backend.init("cpu")
    from taichi_flutter.fem.damping import rayleigh_coefficients
    from taichi_flutter.fem.system import StructuralSystem

    case = None if args.synthetic else load_case_model(args.model)
    model, state0, dead, deck, what = case or synthetic_case()
    system = StructuralSystem(model)
    v0, f_tor, k_tor = torsional_velocity(system, state0, dead, deck)
    rayleigh = rayleigh_coefficients(2 * np.pi * 0.1, 2 * np.pi * 0.3, 0.005, 0.005)
    out = {
        "model": what, "n_nodes": int(model.n_nodes), "n_beams": int(len(model.beams)),
        "n_trusses": int(len(model.trusses)), "n_rigid_links": int(len(model.rigid_links)),
        "n_free_dofs": int(system.dofs.n_free), "dt": args.dt, "steps_per_block": args.steps,
        "timing": "fastest of 3 blocks (shared machine), after 2 warm-up steps",
        "scheme": "Newmark average acceleration, large deformation, Rayleigh (beta on the step-start tangent)",
        "initial_condition": f"velocity in mode {k_tor} (first deck-torsion mode, {f_tor:.3f} Hz), 5 deg amplitude",
    }
    mid = [int(deck[np.argmin(np.abs(model.coords[deck, 0] - np.median(model.coords[deck, 0])))])]
    configs = {
        "default": dict(newton="full", predictor="displacement"),
        "full_auto": dict(newton="full", predictor="auto"),
        "modified_auto": dict(newton="modified", predictor="auto"),
    }
    keys = ("ms_per_step", "newton_iterations_per_step", "factorizations_per_step", "breakdown_ms_per_step")
    runs = {name: time_ours(system, state0, dead, v0, args.dt, args.steps, rayleigh, **opt)
            for name, opt in configs.items()}
    r = lambda v: round(v, 2) if isinstance(v, float) else v  # noqa: E731
    out["newton"] = "full Newton, displacement predictor (the solver's defaults)"
    for k in keys:
        out[k] = r(runs["default"][k])
    out["options"] = {name: {"settings": configs[name], **{k: r(runs[name][k]) for k in keys}}
                      for name in configs if name != "default"}
    out["fastest_ms_per_step"] = r(min(v["ms_per_step"] for v in runs.values()))
    out["midspan_rx_rad"] = {name: float(v["solver"].nodal_displacements(v["ds"], mid)[0][3])
                             for name, v in runs.items()}
    if not args.no_opensees:
        try:
            peer = time_opensees(model, system.mass, dead, v0, args.dt, args.steps, rayleigh, mid)
        except ImportError as exc:
            print(f"OpenSees skipped: {exc}", file=sys.stderr)
        else:
            out["opensees_ms_per_step"] = round(peer["ms_per_step"], 2)
            out["opensees_newton_iterations_per_step"] = peer["newton_iterations_per_step"]
            out["opensees_static_dead_load_s"] = round(peer["static_dead_load_s"], 2)
            out["midspan_rx_rad"]["opensees"] = float(peer["record"][0, 3])
    import os
    import platform

    out["machine"] = f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs (shared)"
    out["load_average_1min_start_end"] = [round(load0, 2), round(os.getloadavg()[0], 2)]  # other users' jobs
    text = json.dumps(out, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")


if __name__ == "__main__":
    main()
