"""The options of ``taichi-flutter run`` that define a batch, and the :class:`~taichi_flutter.runs.spec.RunSpec`
they build (:func:`spec_from_args`): the option texts are parsed here (no model needed), the spec is checked
by :func:`taichi_flutter.runs.spec.check_spec`, the model-dependent checks run in
:func:`taichi_flutter.runs.batch.prepare` (the same for ``run --spec``)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from taichi_flutter.errors import UserError
from taichi_flutter.fem.geometry import GEOMETRIES
from taichi_flutter.runs.cases import CaseTable, Perturbation
from taichi_flutter.runs.modes import MAX_MODES
from taichi_flutter.runs.recorders import DOFS, RecorderSpec
from taichi_flutter.runs.spec import (ARCHS, DEFAULT_AIR_DENSITY, DEFAULT_DAMPING_MODES, DEFAULT_MODES,
                                      IMPLICIT_INTEGRATORS, INTEGRATORS, IntegratorSpec, RunSpec, WindSpec,
                                      check_spec)
from taichi_flutter.aero.timedomain import MEAN_ANGLE
from taichi_flutter.fem.damping import DAMPING_MODELS, RAYLEIGH_STIFFNESS

_UNITS = {"m": (1.0, "m"), "mm": (1e-3, "m"), "rad": (1.0, "rad"), "deg": (np.pi / 180.0, "rad")}
_QTY = re.compile(r"^\s*([-+0-9.eE:]+?)\s*(mm|m|deg|rad)\s*$")

#: dest -> default of every option that defines the batch (``run --spec`` refuses them: they are in the spec)
BATCH_OPTIONS = {"model": None, "geometry": "large-deformation", "duration": None, "dt": "auto", "cases": None,
                 "perturb": [], "damping": None, "damping_modes": None, "rayleigh": None, "rf": None, "speeds": None,
                 "rho": DEFAULT_AIR_DENSITY, "frozen_amplitude": None, "record": None, "load_case": None,
                 "modes": DEFAULT_MODES, "checkpoint_every": None, "arch": "cpu", "integrator": "explicit",
                 "newmark_gamma": None, "newmark_beta": None, "hht_alpha": None, "rho_inf": None, "newton": None,
                 "predictor": None, "damping_model": None, "layout": None, "mean_angle": None,
                 "rayleigh_stiffness": None}


def register_batch_options(p):
    """Add the options that define a batch to parser ``p`` (docs/cli.md)."""
    p.add_argument("model", nargs="?", default=None,
                   help="model file (TOML), e.g. a form-found bridge (its saved dead-load state); not with --spec")
    p.add_argument("--geometry", choices=GEOMETRIES, default="large-deformation",
                   help="large-deformation (corotational, default), stress-stiffening (tangent at the "
                        "initial state held constant) or linear (material stiffness)")
    p.add_argument("--duration", type=float, default=None, metavar="SECONDS", help="simulated time (s)")
    p.add_argument("--dt", default="auto",
                   help="time step (s) or 'auto' (0.8 x the damped critical step); a step above the critical "
                        "one is refused")
    p.add_argument("--cases", type=int, default=None, metavar="N",
                   help="number of cases: must equal the number of combinations, or copies of a single one")
    p.add_argument("--perturb", action="append", default=[], metavar="SPEC",
                   help="initial perturbation along a mode: mode=LABEL|NUMBER,amplitude=VALUE[UNIT] "
                        "(units m, mm, deg, rad; start:stop:stepUNIT for several cases)[,dof=uz|rx|...]"
                        "[,node=ID][,kind=displacement|velocity]; repeat for more modes")
    p.add_argument("--damping", default=None, metavar="XI",
                   help="Rayleigh damping ratio of the two --damping-modes (paper Eqs. 14-15): a value "
                        "(0.003 or 0.3%%) or a comma list (one set of cases each)")
    p.add_argument("--damping-modes", default=None, metavar="M1,M2",
                   help="the two modes of --damping (labels or 1-based numbers; default V-S-1,T-S-1)")
    p.add_argument("--rayleigh", default=None, metavar="ALPHA,BETA",
                   help="Rayleigh coefficients alpha (1/s) and beta (s) directly, instead of --damping")
    p.add_argument("--damping-model", default=None, choices=DAMPING_MODELS,
                   help="how the explicit solver applies the Rayleigh stiffness term: lowpass (default: beta K v "
                        "through a first-order low-pass filter, so the time step stays the undamped one) or "
                        "rayleigh (beta K v as it is: the step shrinks with beta; docs/explicit-solver.md)")
    p.add_argument("--rayleigh-stiffness", default=None, choices=RAYLEIGH_STIFFNESS,
                   help="large deformation: the tangent of the Rayleigh stiffness term, committed (default: the "
                        "current one) or initial (the dead-load state's; docs/explicit-solver.md)")
    p.add_argument("--layout", default=None, metavar="LAYOUT",
                   help="how the explicit solver's CPU threads share a batch: blocks (a thread per block of 2-8 "
                        "cases), cooperative (every thread on every block) or parallel (the GPU's); default: the "
                        "solver's choice (docs/explicit-solver.md, Performance layout)")
    p.add_argument("--rf", default=None, metavar="RF.toml",
                   help="rational-function aerodynamic model: self-excited forces on the deck (needs --speeds)")
    p.add_argument("--speeds", default=None, help="mean wind speeds (m/s): start:stop:step or a comma list; one "
                                                  "set of cases per speed")
    p.add_argument("--rho", type=float, default=DEFAULT_AIR_DENSITY, help="air density (kg/m^3)")
    p.add_argument("--frozen-amplitude", default=None, metavar="VALUE[UNIT]",
                   help="hold the RF coefficients at this amplitude (e.g. 2deg) instead of tracking it "
                        "(verification against the frequency domain)")
    p.add_argument("--mean-angle", default=None, choices=MEAN_ANGLE,
                   help="whether the RF stiffness term acts on the deck's mean twist: included (default, the "
                        "paper's Eqs. 35-37) or excluded (about its last whole cycle's mean; "
                        "docs/self-excited-forces.md)")
    p.add_argument("--record", action="append", default=None, metavar="SPEC",
                   help="recorder: nodes=GROUP|mid|all|ID+ID..,dofs=uz+rx+...,every=0.02s|STEPS[,name=NAME]; "
                        "repeatable (default: the deck mid-span node, all DOFs, every 0.02 s, and the deck "
                        "uy+uz+rx every 0.5 s; without a deck group all nodes every 0.1 s)")
    p.add_argument("--load-case", default=None,
                   help="load case in equilibrium with the initial state (default: 'dead' when the model has it "
                        "and a saved initial state)")
    p.add_argument("--modes", type=int, default=DEFAULT_MODES,
                   help="modes computed first to resolve mode names (doubled up to %d until found)" % MAX_MODES)
    p.add_argument("--checkpoint-every", type=float, default=None, metavar="SECONDS",
                   help="write the full solver state every SECONDS of simulated time to RESULTS.ckpt.h5")
    p.add_argument("--arch", choices=ARCHS, default="cpu", help="Taichi backend (float64)")
    p.add_argument("--integrator", choices=INTEGRATORS, default="explicit",
                   help="explicit central differences (default) or an implicit scheme (needs --dt VALUE; "
                        "docs/implicit-solver.md)")
    g = p.add_argument_group("implicit integrators (--integrator newmark|hht|generalized-alpha)")
    g.add_argument("--newmark-gamma", type=float, default=None, metavar="G",
                   help="Newmark gamma (default 0.5: average acceleration); needs --integrator newmark")
    g.add_argument("--newmark-beta", type=float, default=None, metavar="B",
                   help="Newmark beta (default 0.25); needs --integrator newmark")
    g.add_argument("--hht-alpha", type=float, default=None, metavar="A",
                   help="HHT alpha in [0, 1/3] (default 0.05; rho_inf = (1-alpha)/(1+alpha)); needs --integrator hht")
    g.add_argument("--rho-inf", type=float, default=None, metavar="R",
                   help="spectral radius at infinite frequency in [0, 1] (default 0.8); needs --integrator "
                        "generalized-alpha")
    g.add_argument("--newton", choices=("full", "modified"), default=None,
                   help="full Newton (default) or modified (the step-start Newton matrix, refreshed when slow)")
    g.add_argument("--predictor", choices=("displacement", "auto"), default=None,
                   help="first iterate of a step: D = 0 (displacement, default: robust) or a(n+1) = a(n) where "
                        "that lowers the first residual (auto)")
    return g


# ------------------------------------------------------------------------------------------------------
# option texts
# ------------------------------------------------------------------------------------------------------
def parse_amplitudes(text: str, where: str) -> tuple[np.ndarray, str]:
    """'0.5deg' or '0.5:4:0.5deg' -> (SI values, 'm' | 'rad')."""
    m = _QTY.match(text)
    if not m:
        raise UserError(f"{where}: amplitude {text!r}: give a number with a unit (m, mm, deg, rad), e.g. "
                        f"amplitude=0.5deg, or start:stop:step with one unit, e.g. amplitude=0.5:2:0.5deg")
    num, unit = m.groups()
    scale, si = _UNITS[unit]
    try:
        if ":" in num:
            a, b, c = (float(v) for v in num.split(":"))
            if not (c > 0 and b >= a):
                raise ValueError
            vals = np.round(np.arange(a, b + 0.5 * c, c), 12)
        else:
            vals = np.array([float(num)])
    except ValueError:
        raise UserError(f"{where}: amplitude {text!r}: start:stop:step needs step > 0 and stop >= start") from None
    if not np.all(np.isfinite(vals)):
        raise UserError(f"{where}: amplitude {text!r} is not finite")
    return vals * scale, si


def _key_values(text: str, where: str, keys: tuple, usage: str) -> dict:
    """``key=value,key=value`` of an option -> dict; a part without '=', an unknown key or a key given twice
    is a UserError naming the option and the text."""
    out = {}
    for part in text.split(","):
        if "=" not in part:
            raise UserError(f"{where}: {part.strip()!r} is not key=value; use {usage}")
        k, v = (s.strip() for s in part.split("=", 1))
        if k not in keys:
            raise UserError(f"{where}: unknown key {k!r} (keys: {', '.join(keys)})")
        if k in out:
            raise UserError(f"{where}: key {k!r} given twice")
        out[k] = v
    return out


def parse_perturb(text: str) -> list[Perturbation]:
    """One ``--perturb`` text -> one :class:`Perturbation` per amplitude."""
    where = f"--perturb {text!r}"
    f = _key_values(text, where, ("mode", "amplitude", "dof", "node", "kind"),
                    "mode=LABEL,amplitude=VALUE[UNIT][,dof=D][,node=ID][,kind=displacement|velocity], e.g. "
                    "mode=T-S-1,amplitude=0.5deg")
    for k in ("mode", "amplitude"):
        if not f.get(k):
            raise UserError(f"{where}: missing {k}=...; e.g. --perturb mode=T-S-1,amplitude=0.5deg")
    amps, unit = parse_amplitudes(f["amplitude"], where)
    node = f.get("node")
    if node is not None:
        try:
            node = int(node)
        except ValueError:
            raise UserError(f"{where}: node={node!r} is not an integer node id") from None
    out = [Perturbation(mode=f["mode"], amplitude=float(a), unit=unit, dof=f.get("dof"), node_id=node,
                        kind=f.get("kind", "displacement"), source=text) for a in amps]
    bad = out[0].problem()
    if bad:
        raise UserError(f"{where}: {bad}")
    return out


def parse_record(text: str, k: int) -> RecorderSpec:
    where = f"--record {text!r}"
    f = _key_values(text, where, ("nodes", "dofs", "every", "name"),
                    "nodes=GROUP|mid|all|ID+ID,dofs=uz+rx,every=0.02s|STEPS[,name=NAME]")
    if not f.get("nodes"):
        raise UserError(f"{where}: missing nodes=...")
    dofs = tuple(d for d in f.get("dofs", "ux+uy+uz+rx+ry+rz").split("+") if d)
    bad = [d for d in dofs if d not in DOFS]
    if bad or not dofs:
        raise UserError(f"{where}: unknown dof {bad[0] if bad else ''!r} (use {'+'.join(DOFS)})")
    ev = f.get("every", "0.02s")
    try:
        every = float(ev[:-1]) if ev.endswith("s") else int(ev)
        if not every > 0:
            raise ValueError
    except ValueError:
        raise UserError(f"{where}: every={ev!r}: give seconds (0.02s) or a whole number of steps (> 0)") from None
    name = f.get("name") or re.sub(r"[^A-Za-z0-9_.-]", "_", f["nodes"]) or f"rec{k}"
    return RecorderSpec(f["nodes"], dofs, every, name, source=text)


def parse_damping(text: str) -> list[float]:
    out = []
    for v in text.split(","):
        v = v.strip()
        try:
            x = float(v[:-1]) / 100.0 if v.endswith("%") else float(v)
        except ValueError:
            raise UserError(f"--damping {text!r}: {v!r} is not a damping ratio (0.003 or 0.3%)") from None
        if not (0.0 <= x < 1.0):
            raise UserError(f"--damping {text!r}: ratio {x!r} must be in [0, 1)")
        out.append(x)
    return out


def _parse_dt(text: str, integrator: str):
    if text == "auto":
        return "auto"
    try:
        dt = float(text)
    except ValueError:
        tail = f"(--integrator {integrator} has no 'auto')" if integrator != "explicit" else "or 'auto'"
        raise UserError(f"--dt {text!r}: give a time step in seconds {tail}") from None
    if not (dt > 0 and math.isfinite(dt)):
        raise UserError(f"--dt {text!r}: must be positive")
    return dt


# ------------------------------------------------------------------------------------------------------
# options -> spec
# ------------------------------------------------------------------------------------------------------
def spec_from_args(args) -> RunSpec:
    """The :class:`RunSpec` of the batch options of ``args`` (UserError naming the option and value)."""
    from taichi_flutter.runs.ranges import parse_range
    from taichi_flutter.time.results import file_sha256

    if args.model is None:
        raise UserError("give the MODEL file (or --spec BATCH.toml)")
    if args.duration is None:
        raise UserError("--duration SECONDS is required (or --spec BATCH.toml)")
    if not (args.duration > 0 and np.isfinite(args.duration)):
        raise UserError(f"--duration {args.duration!r}: must be a positive number of seconds")
    if args.checkpoint_every is not None and not args.checkpoint_every > 0:
        raise UserError(f"--checkpoint-every {args.checkpoint_every!r}: must be > 0 s")
    integrator = IntegratorSpec(args.integrator, args.newmark_gamma, args.newmark_beta, args.hht_alpha, args.rho_inf,
                                args.newton, args.predictor)
    dt = _parse_dt(args.dt, args.integrator)
    perturbs = [p for t in args.perturb for p in parse_perturb(t)]
    records = tuple(parse_record(t, k) for k, t in enumerate(args.record)) if args.record else ()
    if args.damping is not None and args.rayleigh is not None:
        raise UserError("give either --damping (with --damping-modes) or --rayleigh ALPHA,BETA, not both")
    dampings = parse_damping(args.damping) if args.damping is not None else [0.0]
    rayleigh = None
    if args.rayleigh is not None:
        try:
            rayleigh = tuple(float(v) for v in args.rayleigh.split(","))
            if len(rayleigh) != 2 or min(rayleigh) < 0:
                raise ValueError
        except ValueError:
            raise UserError(f"--rayleigh {args.rayleigh!r}: give ALPHA,BETA (non-negative, 1/s and s)") from None
    if args.damping_modes is not None and args.damping is None:
        raise UserError("--damping-modes needs --damping")
    damping_modes = None
    if args.damping is not None:
        damping_modes = tuple(args.damping_modes.split(",")) if args.damping_modes else DEFAULT_DAMPING_MODES
        if len(damping_modes) != 2:
            raise UserError(f"--damping-modes {args.damping_modes!r}: give two modes, e.g. V-S-1,T-S-1")
    speeds = [None]
    if args.speeds is not None:
        if args.rf is None:
            raise UserError("--speeds needs --rf (the aerodynamic model)")
        speeds = [float(u) for u in parse_range(args.speeds, "--speeds")]
        if min(speeds) <= 0:
            raise UserError(f"--speeds {args.speeds!r}: wind speeds must be > 0 m/s")
    elif args.rf is not None:
        raise UserError("--rf needs --speeds (one set of cases per mean wind speed)")
    if args.frozen_amplitude is not None and args.rf is None:
        raise UserError("--frozen-amplitude needs --rf")
    if getattr(args, "mean_angle", None) is not None and args.rf is None:
        raise UserError("--mean-angle needs --rf")
    if args.cases is not None and args.cases < 1:
        raise UserError(f"--cases {args.cases}: must be at least 1")
    table = CaseTable.combine(speeds, dampings, perturbs or [None], rayleigh=rayleigh)
    if args.cases is not None and args.cases != len(table):
        if len(table) != 1:
            raise UserError(f"--cases {args.cases}: the options give {len(table)} cases ({len(speeds)} speeds x "
                            f"{len(dampings) if rayleigh is None else 1} damping values x {max(len(perturbs), 1)} "
                            f"perturbations); omit --cases or give --cases {len(table)}")
        table = CaseTable(table.cases * args.cases)
    model = _existing(args.model, "MODEL")
    wind = None
    if args.rf is not None:
        frozen = unit = None
        if args.frozen_amplitude is not None:
            vals, unit = parse_amplitudes(args.frozen_amplitude, f"--frozen-amplitude {args.frozen_amplitude!r}")
            if len(vals) != 1 or vals[0] < 0:
                raise UserError(f"--frozen-amplitude {args.frozen_amplitude!r}: give one non-negative amplitude")
            frozen = float(vals[0])
        rf = _existing(args.rf, "--rf")
        wind = WindSpec(rf=rf, rf_sha256=file_sha256(rf), air_density=float(args.rho), frozen_amplitude=frozen,
                        frozen_amplitude_unit=unit, mean_angle=getattr(args, "mean_angle", None))
    spec = RunSpec(model=model, model_sha256=file_sha256(model), duration=float(args.duration), cases=table,
                   geometry=args.geometry, integrator=integrator, dt=dt, load_case=args.load_case, wind=wind,
                   damping_modes=damping_modes, recorders=records, modes=int(args.modes),
                   checkpoint_every=args.checkpoint_every, arch=args.arch,
                   damping_model=getattr(args, "damping_model", None), layout=getattr(args, "layout", None),
                   rayleigh_stiffness=getattr(args, "rayleigh_stiffness", None))
    return check_spec(spec)


def _existing(path: str, option: str) -> str:
    p = Path(path)
    if not p.is_file():
        raise UserError(f"{option} {path}: no such file")
    return str(p.resolve())


def given_batch_options(args) -> list[str]:
    """The batch options given on the command line (not at their defaults), as option names."""
    out = []
    for dest, default in BATCH_OPTIONS.items():
        if getattr(args, dest, default) != default:
            out.append("MODEL" if dest == "model" else "--" + dest.replace("_", "-"))
    return out


__all__ = ["register_batch_options", "spec_from_args", "parse_perturb", "parse_record", "parse_damping",
           "parse_amplitudes", "given_batch_options", "BATCH_OPTIONS", "IMPLICIT_INTEGRATORS", "MAX_MODES"]
