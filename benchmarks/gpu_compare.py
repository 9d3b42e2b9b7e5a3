"""Case-by-case agreement of the explicit solver on two backends (issue 16): ``--arch cpu --out REF.npz``
writes a reference, ``--arch cuda --out X.npz --compare REF.npz`` checks every case against it.

small_suspension, large deformation, 64 cases (per-case Rayleigh coefficients under the low-pass model
and perturbation amplitudes of the first torsional-ish mode), 10^4 steps at dt='auto'; the CPU runs 8-lane
blocks, CUDA the ``parallel`` layout with 1 lane per case. Pass: every displacement within 1e-9 of the
largest displacement response of the run (issue 16; round-off of two compilers, no reduction-order change:
the node gather has the same fixed order on both). Exit status 1 on failure.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--arch", default="cpu", choices=["cpu", "cuda"])
    ap.add_argument("--out", required=True)
    ap.add_argument("--compare", default=None)
    ap.add_argument("--steps", type=int, default=10_000)
    ap.add_argument("--cases", type=int, default=64)
    args = ap.parse_args(argv)
    from taichi_flutter import backend

    backend.init(args.arch)
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.time.explicit import ExplicitSolver, Recorder

    model = load_model(str(ROOT / "models/small_suspension/model.toml"))
    system = StructuralSystem(model)
    C = args.cases
    mid = int(model.groups["deck"][len(model.groups["deck"]) // 2])
    rec = Recorder([mid], ("uz", "rx"), every=50)
    lanes = 1 if args.arch == "cuda" else 8
    solver = ExplicitSolver(system, C, "large-deformation", load_case="dead" if "dead" in model.load_cases else None,
                            rayleigh=(np.linspace(0.0, 0.02, C), np.linspace(0.0, 2e-3, C)), recorders=[rec],
                            arch=args.arch, lanes=lanes)
    dt = solver.resolve_dt("auto")
    state = solver.initial_state(mode=1, amplitude=np.linspace(0.01, 0.5, C))
    res = solver.run(args.steps, dt, state=state)
    du = res.state.u - solver.initial.u[None]
    np.savez(args.out, u=du, rec=rec.data, dt=dt, layout=solver.layout, case_steps_per_s=res.case_steps_per_s)
    print(f"{args.arch}: layout {solver.layout}, lanes {lanes}, dt {dt:.4g} s, {res.case_steps_per_s:.0f} case-steps/s")
    if args.compare:
        ref = np.load(args.compare)
        scale = np.abs(ref["u"]).max()
        err = np.abs(du - ref["u"]).max(axis=(1, 2)) / scale
        print(f"largest difference per case / largest response: max {err.max():.3g} (case {int(err.argmax())}), "
              f"limit 1e-9")
        if not err.max() <= 1e-9:
            sys.exit(1)


if __name__ == "__main__":
    main()
