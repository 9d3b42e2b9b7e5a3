"""``taichi-flutter static MODEL.toml``: nonlinear (or linear) static solution of a load case."""

from __future__ import annotations

from taichi_flutter.commands._common import write_json
from taichi_flutter.fem.geometry import GEOMETRIES


def register(sub):
    p = sub.add_parser("static", help="static solution of a load case (Newton-Raphson, load stepping)")
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--load-case", default=None, help="load case name (default: the only one, or 'dead')")
    p.add_argument("--geometry", default="large-deformation",
                   choices=GEOMETRIES)
    p.add_argument("--steps", type=int, default=10, help="load steps (large deformation)")
    p.add_argument("--json", default=None, metavar="PATH", help="write results as JSON (docs/cli.md)")
    p.set_defaults(func=run)


def pick_load_case(model, name):
    from taichi_flutter.errors import UserError

    if name is not None:
        if name not in model.load_cases:
            raise UserError(f"{model.source}: no load case {name!r} (defined: {', '.join(model.load_cases) or 'none'})")
        return name
    if len(model.load_cases) == 1:
        return next(iter(model.load_cases))
    if "dead" in model.load_cases:
        return "dead"
    raise UserError(f"{model.source}: choose a load case with --load-case ({', '.join(model.load_cases) or 'none'})")


def run(args):
    import numpy as np

    from taichi_flutter import backend
    from taichi_flutter.errors import UserError
    from taichi_flutter.fem.static import ConvergenceError, SingularStiffnessError, solve_static
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.model import load_model

    if args.steps < 1:
        raise UserError(f"--steps {args.steps}: give at least 1 load step")
    model = load_model(args.model)
    lc = pick_load_case(model, args.load_case)
    backend.init()
    system = StructuralSystem(model)

    def report(step):
        print(f"  load factor {step.load_factor:5.3f}: {step.iterations:2d} iterations, residual {step.residual:.2e}"
              + (f", {step.line_search_cuts} line-search cuts" if step.line_search_cuts else ""))

    print(f"{model.name}: static '{lc}', geometry {args.geometry}")
    try:
        res = solve_static(system, lc, geometry=args.geometry, n_steps=args.steps, report=report)
    except (SingularStiffnessError, ConvergenceError) as exc:
        raise UserError(str(exc)) from None
    d = res.displacements
    k = int(np.argmax(np.linalg.norm(d[:, :3], axis=1)))
    print(f"  max displacement {np.linalg.norm(d[k, :3]):.6g} m at node {int(model.node_ids[k])}")
    write_json(args.json, {
        "model": model.name,
        "load_case": lc,
        "geometry": args.geometry,
        "units": {"displacements": "m, rad (rotation vector)", "reactions": "N, N m"},
        "node_ids": model.node_ids,
        "displacements": d,
        "reactions": {str(int(model.node_ids[i])): res.reactions[i] for i in np.flatnonzero(model.fixed.any(axis=1))},
        "truss_axial_force": res.truss_axial_force,
        "steps": [vars(s) for s in res.steps],
    })
    return 0
