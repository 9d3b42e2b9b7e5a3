"""``taichi-flutter modal MODEL.toml --modes N``: natural modes about the model's saved state."""

from __future__ import annotations

from taichi_flutter.commands._common import write_json
from taichi_flutter.errors import UserError
from taichi_flutter.fem.geometry import GEOMETRIES


def register(sub):
    p = sub.add_parser("modal", help="natural frequencies and mode shapes about the model's state")
    p.add_argument("model", help="model file (TOML)")
    p.add_argument("--modes", type=int, default=10, help="number of modes")
    p.add_argument("--geometry", default="stress-stiffening",
                   choices=GEOMETRIES,
                   help="stiffness used: tangent at the state (default) or linear (material only)")
    p.add_argument("--json", default=None, metavar="PATH", help="write results as JSON (docs/cli.md)")
    p.add_argument("--shapes", action="store_true", help="include mode shapes in the JSON")
    p.add_argument("--plot", default=None, metavar="DIR",
                   help="draw deck and cable mode shapes, one PNG per mode, into DIR")
    p.set_defaults(func=run)


def run(args):
    from taichi_flutter import backend
    from taichi_flutter.fem.modal import modal_analysis
    from taichi_flutter.fem.static import SingularStiffnessError
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.model import load_model

    model = load_model(args.model)
    if args.modes < 1:
        raise UserError(f"--modes must be at least 1, got {args.modes}")
    backend.init()
    system = StructuralSystem(model)
    try:
        # the saved state of a form-found model is the dead-load equilibrium: its load enters the
        # rigid-link geometric stiffness (the slave loads turn with the arms)
        f_ext = system.external_force("dead") if "dead" in model.load_cases and model.initial_displacement is not None \
            else None
        res = modal_analysis(system, args.modes, geometry=args.geometry, f_ext=f_ext)
    except (SingularStiffnessError, ValueError) as exc:
        raise UserError(str(exc)) from None
    labels = _labels(model, res)
    print(f"{model.name}: {args.modes} modes ({args.geometry})")
    print(f"{'mode':>4} {'label':>8} {'f (Hz)':>10} {'T (s)':>9}")
    for i, (f, T) in enumerate(zip(res.frequency, res.period)):
        print(f"{i + 1:4d} {labels[i] or '':>8} {f:10.5f} {T:9.4f}")
    modes = []
    for i in range(args.modes):
        entry = {"index": i + 1, "frequency": float(res.frequency[i]), "period": float(res.period[i]),
                 "omega": float(res.omega[i]), "effective_mass": dict(zip(
                     ("ux", "uy", "uz", "rx", "ry", "rz"), res.effective_mass[i].tolist()))}
        if labels[i] is not None:
            entry["label"] = labels[i]
        if args.shapes:
            entry["shape"] = res.shapes[i]
        modes.append(entry)
    if args.plot:
        from taichi_flutter.analysis.mode_plots import plot_modes

        paths = plot_modes(model, res, args.plot, labels=labels)
        print(f"  {len(paths)} mode-shape plots in {args.plot}")
    write_json(args.json, {"model": model.name, "geometry": args.geometry, "node_ids": model.node_ids,
                           "units": {"frequency": "Hz", "period": "s", "omega": "rad/s"}, "modes": modes})
    return 0


def _labels(model, res):
    """Mode labels (V-S-1, T-A-1, ...; docs/bridge-builder.md), None where a mode has none (no deck group)."""
    from taichi_flutter.analysis.mode_labels import label_modes

    return label_modes(model, res)
