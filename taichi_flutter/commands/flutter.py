"""``taichi-flutter flutter``: full-mode (or multimode) flutter of a bridge model, linear and nonlinear.

    taichi-flutter flutter MODEL.toml --fd FD.csv|--rf RF.toml --branch T-S-1 --speeds 20:44:1 \
        [--amplitudes 1:14:1] [--linear] [--damping 0.003] --json OUT [--plot DIR]

Method and JSON keys: ``docs/frequency-domain.md``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from taichi_flutter.commands._common import write_json
from taichi_flutter.errors import UserError


def register(sub):
    p = sub.add_parser("flutter", help="full-mode flutter: critical speed, branches, nonlinear LCO scan",
                       description=__doc__)
    p.add_argument("model", help="model file (TOML) with a 'deck' node group in span order")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--fd", help="FD table (.csv), or theodorsen / jones (flat plate)")
    src.add_argument("--rf", help="RF model (.toml): FDs back-calculated from the fitted RFs (the paper's "
                                  "cases 1-2; same aerodynamics as the time domain)")
    p.add_argument("--branch", required=True,
                   help="branch(es) to track: mode label (T-S-1) or 1-based mode number; comma list allowed "
                        "(the first one is scanned in the nonlinear analysis)")
    p.add_argument("--speeds", required=True, help="wind speeds start:stop:step or a comma list (m/s)")
    p.add_argument("--amplitudes", default=None,
                   help="amplitudes at x_max for the nonlinear scan, start:stop:step (deg for torsion; "
                        "default: the FD levels)")
    p.add_argument("--linear", action="store_true", help="linear flutter only (no amplitude scan)")
    p.add_argument("--amplitude", type=float, default=None,
                   help="linear analysis with amplitude-dependent FDs: uniform amplitude (deg; default the "
                        "lowest level)")
    p.add_argument("--damping", type=float, default=0.0, help="structural damping ratio of the two Rayleigh modes")
    p.add_argument("--rayleigh-modes", default=None,
                   help="two modes (labels or numbers) for Rayleigh damping (default V-S-1,T-S-1, else the "
                        "lowest vertical and torsional deck modes)")
    p.add_argument("--B", type=float, default=None,
                   help="deck width (m) (default: the model's metadata.bridge.deck_width, else the FD file's B)")
    p.add_argument("--rho", type=float, default=1.225, help="air density (kg/m^3)")
    p.add_argument("--modes", type=int, default=30, help="structural modes computed (branch starts, labels)")
    p.add_argument("--multimode", type=int, default=None, metavar="N",
                   help="project on the N lowest modes instead of the full-mode analysis")
    p.add_argument("--formulation", choices=("lumped", "consistent"), default="lumped",
                   help="aerodynamic matrices: tributary-length lumping (paper) or consistent")
    p.add_argument("--scheme", choices=("merged", "nested"), default="merged",
                   help="nonlinear iteration: frequency and shape together (merged) or the paper's double loop")
    p.add_argument("--shape", choices=("iterate", "fixed", "uniform"), default="iterate",
                   help="amplitude shape: iterated (paper), fixed to the structural mode (Eq. 18), uniform")
    p.add_argument("--span-speed", type=float, default=None,
                   help="speed of the span-wise amplitude plot (default: the LCO speed nearest 32 m/s)")
    p.add_argument("--extrapolate", action="store_true", help="allow FD extrapolation outside the table")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--json", default=None, metavar="PATH")
    p.add_argument("--plot", default=None, metavar="DIR", help="write figures (PNG) to DIR")
    p.set_defaults(func=run)


def _deck_width(model, aero, given):
    if given is not None:
        return float(given)
    bridge = model.metadata.get("bridge", {}) if isinstance(model.metadata, dict) else {}
    if isinstance(bridge, dict) and bridge.get("deck_width"):
        return float(bridge["deck_width"])
    B = getattr(aero, "B", None)
    if B:
        return float(B)
    raise UserError("deck width unknown: give --B")


def run(args) -> int:
    from taichi_flutter import backend
    from taichi_flutter.commands.section_flutter import load_aero, parse_range
    from taichi_flutter.fem.static import SingularStiffnessError
    from taichi_flutter.runs.modes import MAX_MODES
    from taichi_flutter.frequency.fullmode import FullModeSolver, build_problem, linear_flutter, nonlinear_scan
    from taichi_flutter.frequency.multimode import MultiModeSolver
    from taichi_flutter.model import load_model

    model = load_model(args.model)
    aero = load_aero(args.fd or args.rf, args.extrapolate)
    if args.rf and not Path(args.rf).suffix.lower() == ".toml":
        raise UserError(f"--rf {args.rf}: expected an RF model file (.toml)")
    speeds = parse_range(args.speeds, "--speeds")
    if np.any(speeds <= 0) or np.any(np.diff(speeds) <= 0):
        raise UserError("--speeds: wind speeds must be positive and ascending")
    backend.init()
    B = _deck_width(model, aero, args.B)
    rmodes = None if args.rayleigh_modes is None else [m.strip() for m in args.rayleigh_modes.split(",")]
    if rmodes is not None and len(rmodes) != 2:
        raise UserError("--rayleigh-modes: give two modes, e.g. V-S-1,T-S-1 or 4,7")
    n_modes = max(args.modes, args.multimode or 0)
    while True:  # as run does: more modes until every named mode is found (up to MAX_MODES)
        try:
            prob = build_problem(model, B, rho=args.rho, n_modes=n_modes, damping=args.damping,
                                 rayleigh_modes=rmodes, formulation=args.formulation)
            branches = [prob.resolve_mode(b.strip()) for b in args.branch.split(",")]
            break
        except (SingularStiffnessError, ValueError) as exc:
            if "unknown mode" not in str(exc) or n_modes >= MAX_MODES:
                raise UserError(str(exc)) from None
            n_modes = min(2 * n_modes, MAX_MODES)
            print(f"--branch {args.branch}: a named mode is not among the lowest modes; computing {n_modes}",
                  file=sys.stderr)
    solver = MultiModeSolver(prob, aero, args.multimode) if args.multimode else FullModeSolver(prob, aero)
    amp_dep = solver.transfer.amplitude_dependent
    unit_deg = solver.transfer.amplitude_dof == "alpha"
    lin_amp = None
    if args.amplitude is not None:
        lin_amp = np.deg2rad(args.amplitude) if unit_deg else args.amplitude
    try:
        lin = linear_flutter(solver, speeds, branches, amplitude=lin_amp)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    payload = {
        "model": model.name, "aero": args.fd or args.rf, "solver": solver.kind,
        "multimode_modes": args.multimode, "deck_width": B, "rho": args.rho, "formulation": args.formulation,
        "structural_damping": {"ratio": args.damping, "rayleigh_alpha": prob.rayleigh["alpha"],
                               "rayleigh_beta": prob.rayleigh["beta"],
                               "modes": None if prob.rayleigh["modes"] is None else
                               [prob.mode_name(i) for i in prob.rayleigh["modes"]]},
        "structural_modes": [{"index": i + 1, "label": prob.labels[i], "frequency": float(f)}
                             for i, f in enumerate(prob.modes.frequency)],
        "units": {"critical_speed": "m/s", "critical_frequency": "Hz", "frequency": "Hz", "damping_ratio": "-",
                  "amplitude_deg": "deg at x_max of the branch's structural mode", "x": "m along the deck"},
    }
    payload.update(lin.to_json())
    payload["lco"] = []
    nl = None
    if not args.linear:
        if not amp_dep:
            raise UserError(f"{args.fd or args.rf}: the nonlinear scan needs amplitude-dependent FDs "
                              "(two levels or more); use --linear")
        if args.amplitudes:
            amps = parse_range(args.amplitudes, "--amplitudes")
            amps = np.deg2rad(amps) if unit_deg else amps
        else:
            amps = solver.transfer.levels
        try:
            nl = nonlinear_scan(solver, speeds, amps, branches[0], scheme=args.scheme, shape_mode=args.shape,
                                progress=not args.no_progress)
        except ValueError as exc:
            raise UserError(str(exc)) from None
        payload["lco"] = nl.lco
        payload["nonlinear"] = nl.to_json()
        if nl.stats.get("clamped_high"):
            print(f"note: {nl.stats['clamped_high']} node amplitudes above the highest FD level were held at it",
                  file=sys.stderr)
    write_json(args.json, payload)
    cs = lin.critical_speed
    print(f"{model.name}: {solver.kind}, branches {', '.join(prob.mode_name(j) for j in branches)}")
    print(f"{lin.status}: critical speed {'none in range' if cs is None else f'{cs:.3f} m/s'}"
          + ("" if lin.critical_frequency is None else f", frequency {lin.critical_frequency:.4f} Hz"
             f" ({lin.critical_branch})"))
    if nl is not None:
        key = "amplitude_deg" if unit_deg else "amplitude_m"
        for e in nl.lco:
            print(f"  LCO U = {e['speed']:7.3f} m/s  A = {e[key]:8.4f}  f = {e['frequency']:.4f} Hz  "
                  f"{'stable' if e['stable'] else 'unstable'}")
        print(f"nonlinear scan: {nl.seconds:.1f} s, {nl.stats['eigen_solves']} eigen solves")
    if args.plot:
        from taichi_flutter.frequency.flutter_plots import plot_flutter

        for path in plot_flutter(args.plot, lin, nl, span_speed=args.span_speed):
            print(f"wrote {path}")
    return 0
