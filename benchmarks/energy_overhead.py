"""Cost of recording the applied self-excited forces and of the energy account (issue 13): paper_1650m, the
shipped truss RF model with the live tracker, C = 8 cases (one block), the study's recorders (mid-span
uz+uy+rx at 50 samples per flutter cycle, the deck's every ~0.2 s: ``study.time_cases.plan_batch``'s rates),
with and without the deck's step channels (lift, drag, moment and the mid-step velocities at the deck rate)
and the energy account sampled at the deck rate.

    python benchmarks/energy_overhead.py [--geometry large-deformation] [--steps 4000] [--repeat 3]

Each configuration is compiled first (not timed); then the two run alternately ``--repeat`` times on the
same state, so the ratio is measured under the same load (this machine is shared: the load average is
printed). Reported: wall seconds per run, the ratio with / without (best and median of the pairs).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MODEL = ROOT / "models" / "paper_1650m" / "model.toml"
RF = ROOT / "models" / "aero" / "truss_girder_synthetic_rf.toml"
STEP_DOFS = ("lift", "drag", "moment", "hdot", "pdot", "alphadot")


def build(model, rf, geometry, with_energy, dt_guess):
    from taichi_flutter.runs.recorders import deck_nodes, mid_span_node
    from taichi_flutter.time.explicit import ExplicitSolver, Recorder
    from taichi_flutter.time.self_excited import SelfExcitedForces

    deck = deck_nodes(model)
    speeds = np.linspace(30.0, 44.0, 8)
    f_flutter = 0.2  # Hz, paper_1650m's flutter branch: 50 samples per cycle at mid-span, 12 on the deck
    every_mid = max(1, int(round(1.0 / (50 * f_flutter) / dt_guess)))
    every_deck = every_mid * max(1, int(np.floor((1.0 / (12 * f_flutter)) / (every_mid * dt_guess))))
    recs = [Recorder([mid_span_node(model, deck)], ("uz", "uy", "rx"), every_mid, "mid_span"),
            Recorder(deck, ("uz", "uy", "rx"), every_deck, "deck")]
    if with_energy:
        recs.append(Recorder(deck, STEP_DOFS, every_deck, "deck_forces"))
    pl = SelfExcitedForces(model, rf, speeds)
    solver = ExplicitSolver(model, len(speeds), geometry, load_case="dead", damping=(0.003, 0.76, 1.2),
                            plugins=[pl], recorders=recs, energy_every=every_deck if with_energy else 0)
    return solver, every_mid, every_deck


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--geometry", default="large-deformation")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json")
    args = ap.parse_args()
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.study.runner import load_rf

    model = load_model(str(MODEL))
    rf = load_rf(str(RF), log=lambda s: None)
    solvers = {}
    for flag in (False, True):
        t0 = time.perf_counter()
        solver, em, ed = build(model, rf, args.geometry, flag, 9e-4)
        solver.compile()
        solvers[flag] = solver
        print(f"energy={flag}: built and compiled in {time.perf_counter() - t0:.1f} s (every {em} / {ed} steps)",
              file=sys.stderr)
    dt = min(s.resolve_dt("auto") for s in solvers.values())
    start = {flag: s.initial_state(mode=None) for flag, s in solvers.items()}
    walls = {False: [], True: []}
    loads = []
    for _ in range(args.repeat):
        for flag in (False, True):
            s = solvers[flag]
            s.set_state(start[flag])
            loads.append(os.getloadavg()[0])
            t0 = time.perf_counter()
            s.run(args.steps, dt)
            walls[flag].append(time.perf_counter() - t0)
    ratios = [b / a for a, b in zip(walls[False], walls[True])]
    out = {"geometry": args.geometry, "steps": args.steps, "dt": dt, "cases": 8, "wall_s_without": walls[False],
           "wall_s_with": walls[True], "ratio_best": min(walls[True]) / min(walls[False]),
           "ratio_median": float(np.median(ratios)), "load_average_1min": loads}
    print(json.dumps(out, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
