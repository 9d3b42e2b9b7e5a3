"""Why Rayleigh damping on the initial tangent lowers the large-deformation LCO (issue 13's variant (d),
docs/results.md): the stiffness-damping power of the initial and of the current tangent along ONE settled
flutter cycle, with the girder's real and with an isotropic lateral stiffness.

    python experiments/initial_tangent_damping_mechanism.py [--speed 44] [--settle 40] [--snapshots 24]
        [--json docs/results/initial_tangent_damping_mechanism.json]

What it does
------------
Runs paper_1650m in large deformation at ``--speed`` (xi = 0.3 %, the study's Rayleigh pair, damping on the
current tangent, started in the frequency-domain LCO) for ``--settle`` s, then takes ``--snapshots`` states
over one flutter period. At each it evaluates, for the state's velocities v (independent DOFs: translations
and spatial angular velocities), the quadratic forms ``v.K v`` of four tangents (all through
``StructuralSystem.initial_tangent``, the solvers' one rule):

* ``K_0``: the tangent at the dead-load state (what ``rayleigh_stiffness = "initial"`` damps with);
* ``K_t``: the tangent at the snapshot's state (what the current-tangent damping follows, to second order);
* the same two of the model with the girder's lateral bending stiffness set to its vertical one
  (``I_z = I_y``; stiffness only: the mass does not enter a tangent).

The cycle means give the stiffness-damping power ``beta <v.K v>`` of each. If the excess of ``K_0`` over
``K_t`` comes from the non-objectivity of a fixed tangent (the twisted deck's vertical-bending velocity has
a sin(theta) part along the global lateral axis, where ``K_0`` holds the 8.3x stiffer lateral bending),
it shrinks when the lateral stiffness equals the vertical one. Measured (docs/results.md): +2.2 / +15.1 /
+66.5 % at 36 / 40 / 44 m/s with the real girder, +0.28 / +1.9 / +8.3 % with the isotropic one. ~30 s with a
warm kernel cache (its one large-deformation kernel takes ~1.5 min to compile cold).
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "experiments"))

import paper_study as ps  # noqa: E402

GIRDER = "girder"  # the spine's section in paper_1650m


def isotropic_girder(model):
    """The model with the girder's I_z set to its I_y (lateral bending as stiff as vertical)."""
    sec = model.sections[GIRDER]
    return replace(model, sections={**model.sections, GIRDER: replace(sec, Iz=sec.Iy)}, source="")


def main(argv=None):
    from taichi_flutter import conventions as cv
    from taichi_flutter.commands._common import write_json
    from taichi_flutter.fem import rotations
    from taichi_flutter.fem.state import StructuralState
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.study.config import StudyConfig
    from taichi_flutter.study.frequency_cases import frequency_cases
    from taichi_flutter.study.runner import load_rf
    from taichi_flutter.runs.recorders import mid_span_node
    from taichi_flutter.study.time_cases import lco_at, lco_motions
    from taichi_flutter.time.explicit import ExplicitSolver
    from taichi_flutter.time.flutter_start import explicit_start
    from taichi_flutter.time.self_excited import SelfExcitedForces

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--speed", type=float, default=44.0, help="wind speed (m/s)")
    p.add_argument("--settle", type=float, default=40.0, help="simulated seconds before the snapshots")
    p.add_argument("--snapshots", type=int, default=24, help="states over one flutter period")
    p.add_argument("--json", default=str(ROOT / "out" / "initial_tangent_damping_mechanism.json"))
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    xi, U = 0.003, float(args.speed)
    model = load_model(str(ps.MODEL))
    rf = load_rf(str(ps.RF), log=lambda s: None)
    config = StudyConfig(str(ps.MODEL), str(ps.RF), [U], dampings=(xi,), duration=args.settle, start="lco")
    fd = frequency_cases(model, rf, config, rf.B)[xi]
    prob = fd["problem"]
    r = prob.rayleigh
    freqs = tuple(float(prob.modes.omega[k]) for k in r["modes"])
    motion = lco_motions(fd, [U])
    if motion[0] is None:
        raise SystemExit(f"no stable frequency-domain LCO at {U:g} m/s to start from")
    pl = SelfExcitedForces(model, rf, [U], rho=config.rho)
    solver = ExplicitSolver(model, 1, "large-deformation", load_case="dead", rayleigh=(r["alpha"], r["beta"]),
                            damping_frequencies=freqs, plugins=[pl])
    solver.set_state(explicit_start(solver, pl, motion))
    dt = solver.resolve_dt("auto")
    solver.run(int(args.settle / dt), dt)
    period = 1.0 / float(lco_at(fd, U)["frequency"])  # the frequency-domain LCO's (Hz)
    per_snap = max(1, int(round(period / args.snapshots / dt)))
    mid = mid_span_node(model, prob.deck.nodes)
    systems = {"real": StructuralSystem(model), "isotropic": StructuralSystem(isotropic_girder(model))}
    state0 = StructuralState.initial(model)
    systems["real"].dofs.place_slaves(state0)
    f_dead = {k: s.external_force("dead") for k, s in systems.items()}
    K0 = {k: s.initial_tangent(state0, "stress-stiffening", f_ext=f_dead[k]) for k, s in systems.items()}
    free = systems["real"].dofs.free_full
    forms = {f"{k}_{which}": [] for k in systems for which in ("K0", "Kt")}
    twist = []
    for _ in range(args.snapshots):
        solver.run(per_snap, dt)
        st = solver.get_state()
        v = np.concatenate([st.v[0], st.omega[0]], axis=1).ravel()[free]
        state = StructuralState(st.u[0].copy(), st.R[0].copy())
        rot = rotations.np_log_so3(st.R[0][mid])  # the rotation vector; alpha from the conventions
        twist.append(float(np.rad2deg(cv.aero_kinematics(np.concatenate([st.u[0][mid], rot]))["alpha"])))
        for k, s in systems.items():
            Kt = s.initial_tangent(state, "stress-stiffening", f_ext=f_dead[k])
            forms[f"{k}_K0"].append(float(v @ (K0[k] @ v)))
            forms[f"{k}_Kt"].append(float(v @ (Kt @ v)))
    solver.close()
    mean = {k: float(np.mean(x)) for k, x in forms.items()}
    out = {"experiment": "initial_tangent_damping_mechanism", "speed": U, "damping": xi, "settle_s": args.settle,
           "period_s": period, "snapshots": args.snapshots, "beta_s": float(r["beta"]),
           "mid_span_twist_deg_range": [min(twist), max(twist)],
           "cycle_mean_vKv": mean,
           "excess_K0_over_Kt": {k: mean[f"{k}_K0"] / mean[f"{k}_Kt"] - 1.0 for k in systems},
           "per_snapshot_vKv": forms, "mid_span_twist_deg": twist, "wall_s": time.perf_counter() - t0}
    write_json(Path(args.json), out)
    for k in systems:
        print(f"{k:9s} girder: <v.K0 v> / <v.Kt v> - 1 = {out['excess_K0_over_Kt'][k]:+.4f}")
    print(f"twist at mid-span {min(twist):.2f} .. {max(twist):.2f} deg; wrote {args.json} "
          f"({out['wall_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
