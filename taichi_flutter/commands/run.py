"""``taichi-flutter run``: time integration of a batch of cases of one model (docs/cli.md): explicit (Taichi,
all cases in one kernel; the default) or implicit (``--integrator newmark|hht|generalized-alpha``: SciPy, one
case per process, :mod:`taichi_flutter.commands.run_implicit`).

    taichi-flutter run MODEL.toml --geometry large-deformation --duration 600 --dt auto \
        --perturb mode=T-S-1,amplitude=0.5:4:0.5deg --damping 0.003 --damping-modes V-S-1,T-S-1 \
        [--rf RF.toml --speeds 30:44:2] [--record nodes=mid,dofs=uz+rx,every=0.02s] \
        -o RESULTS.h5 [--json SUMMARY.json] [--checkpoint-every 60] [--resume] [--arch cpu|cuda]
    taichi-flutter run MODEL.toml --integrator newmark|hht|generalized-alpha --dt 0.01 [--hht-alpha 0.05]
        [--rho-inf 0.8] [--processes N] ... (the same cases, recorders and results file; no checkpoints)

The cases are every combination of the wind speeds (``--speeds``), damping ratios (``--damping``) and
perturbation amplitudes (each ``--perturb``, each of its amplitudes), in that order (speed slowest).
Results: HDF5 (``docs/results-file.md``); checkpoints in ``RESULTS.ckpt.h5``.
"""

from __future__ import annotations

import itertools
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_flutter.commands._common import parse_range, write_json  # noqa: F401 (parse_range re-exported)

GEOMETRIES = ("linear", "stress-stiffening", "large-deformation")
DOFS = ("ux", "uy", "uz", "rx", "ry", "rz", "vx", "vy", "vz", "wx", "wy", "wz")
MAX_MODES = 160
"""Most modes computed to find a mode label (the search doubles from ``--modes``)."""

_UNITS = {"m": (1.0, "m"), "mm": (1e-3, "m"), "rad": (1.0, "rad"), "deg": (np.pi / 180.0, "rad")}
_QTY = re.compile(r"^\s*([-+0-9.eE:]+?)\s*(mm|m|deg|rad)\s*$")


def _err(msg):
    from taichi_flutter.errors import UserError

    return UserError(msg)


def register(sub):
    p = sub.add_parser("run", help="time integration of many cases (explicit: Taichi, all at once; implicit: SciPy)",
                       description=__doc__, formatter_class=_Formatter)
    p.add_argument("model", help="model file (TOML), e.g. a form-found bridge (its saved dead-load state)")
    p.add_argument("--geometry", choices=GEOMETRIES, default="large-deformation",
                   help="large-deformation (corotational, default), stress-stiffening (tangent at the "
                        "initial state held constant) or linear (material stiffness)")
    p.add_argument("--duration", type=float, required=True, metavar="SECONDS", help="simulated time (s)")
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
    p.add_argument("--rf", default=None, metavar="RF.toml",
                   help="rational-function aerodynamic model: self-excited forces on the deck (needs --speeds)")
    p.add_argument("--speeds", default=None, help="mean wind speeds (m/s): start:stop:step or a comma list; one "
                                                  "set of cases per speed")
    p.add_argument("--rho", type=float, default=1.225, help="air density (kg/m^3)")
    p.add_argument("--frozen-amplitude", default=None, metavar="VALUE[UNIT]",
                   help="hold the RF coefficients at this amplitude (e.g. 2deg) instead of tracking it "
                        "(verification against the frequency domain)")
    p.add_argument("--record", action="append", default=None, metavar="SPEC",
                   help="recorder: nodes=GROUP|mid|all|ID+ID..,dofs=uz+rx+...,every=0.02s|STEPS[,name=NAME]; "
                        "repeatable (default: the deck mid-span node, all DOFs, every 0.02 s, and the deck "
                        "uy+uz+rx every 0.5 s; without a deck group all nodes every 0.1 s)")
    p.add_argument("--load-case", default=None,
                   help="load case in equilibrium with the initial state (default: 'dead' when the model has it "
                        "and a saved initial state)")
    p.add_argument("--modes", type=int, default=20,
                   help="modes computed first to resolve mode names (doubled up to %d until found)" % MAX_MODES)
    p.add_argument("-o", "--output", required=True, metavar="RESULTS.h5", help="results file (HDF5)")
    p.add_argument("--json", default=None, metavar="SUMMARY", help="write a JSON summary (docs/cli.md)")
    p.add_argument("--checkpoint-every", type=float, default=None, metavar="SECONDS",
                   help="write the full solver state every SECONDS of simulated time to RESULTS.ckpt.h5")
    p.add_argument("--resume", action="store_true",
                   help="continue from RESULTS.ckpt.h5 (same model and options; --duration may be longer)")
    p.add_argument("--arch", choices=("cpu", "cuda"), default="cpu", help="Taichi backend (float64)")
    from taichi_flutter.commands.run_implicit import INTEGRATORS, register_options

    p.add_argument("--integrator", choices=("explicit",) + INTEGRATORS, default="explicit",
                   help="explicit central differences (default) or an implicit scheme (needs --dt VALUE; "
                        "docs/implicit-solver.md)")
    register_options(p)
    p.add_argument("--quiet", action="store_true", help="no progress bar, memory report or summary lines")
    p.set_defaults(func=run)


class _Formatter(__import__("argparse").RawDescriptionHelpFormatter):
    pass


# ------------------------------------------------------------------------------------------------------
# option parsing (no model needed)
# ------------------------------------------------------------------------------------------------------
def parse_amplitudes(text: str, where: str) -> tuple[np.ndarray, str]:
    """'0.5deg' or '0.5:4:0.5deg' -> (SI values, 'm' | 'rad')."""
    m = _QTY.match(text)
    if not m:
        raise _err(f"{where}: amplitude {text!r}: give a number with a unit (m, mm, deg, rad), e.g. "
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
        raise _err(f"{where}: amplitude {text!r}: start:stop:step needs step > 0 and stop >= start") from None
    if not np.all(np.isfinite(vals)):
        raise _err(f"{where}: amplitude {text!r} is not finite")
    return vals * scale, si


@dataclass
class PerturbSpec:
    text: str
    mode: str
    amplitudes: np.ndarray  # SI (m or rad)
    unit: str               # 'm' or 'rad'
    dof: str | None
    node: int | None        # user id
    kind: str


def parse_perturb(text: str) -> PerturbSpec:
    where = f"--perturb {text!r}"
    fields = {}
    for part in text.split(","):
        if "=" not in part:
            raise _err(f"{where}: {part.strip()!r} is not key=value; use mode=LABEL,amplitude=VALUE[UNIT]"
                       f"[,dof=D][,node=ID][,kind=displacement|velocity], e.g. mode=T-S-1,amplitude=0.5deg")
        k, v = (s.strip() for s in part.split("=", 1))
        if k not in ("mode", "amplitude", "dof", "node", "kind"):
            raise _err(f"{where}: unknown key {k!r} (keys: mode, amplitude, dof, node, kind)")
        if k in fields:
            raise _err(f"{where}: key {k!r} given twice")
        fields[k] = v
    for k in ("mode", "amplitude"):
        if not fields.get(k):
            raise _err(f"{where}: missing {k}=...; e.g. --perturb mode=T-S-1,amplitude=0.5deg")
    amps, unit = parse_amplitudes(fields["amplitude"], where)
    dof = fields.get("dof")
    if dof is not None:
        allowed = ("ux", "uy", "uz") if unit == "m" else ("rx", "ry", "rz")
        if dof not in allowed:
            raise _err(f"{where}: dof={dof!r} does not match the amplitude unit {unit!r} (use one of "
                       f"{', '.join(allowed)})")
    node = fields.get("node")
    if node is not None:
        try:
            node = int(node)
        except ValueError:
            raise _err(f"{where}: node={node!r} is not an integer node id") from None
    kind = fields.get("kind", "displacement")
    if kind not in ("displacement", "velocity"):
        raise _err(f"{where}: kind={kind!r}: use displacement or velocity")
    return PerturbSpec(text, fields["mode"], amps, unit, dof, node, kind)


@dataclass
class RecordSpec:
    text: str
    nodes: str
    dofs: tuple
    every: float | int  # seconds (float) or steps (int)
    name: str


def parse_record(text: str, k: int) -> RecordSpec:
    where = f"--record {text!r}"
    fields = {}
    for part in text.split(","):
        if "=" not in part:
            raise _err(f"{where}: {part.strip()!r} is not key=value; use nodes=GROUP|mid|all|ID+ID,"
                       f"dofs=uz+rx,every=0.02s|STEPS[,name=NAME]")
        key, v = (s.strip() for s in part.split("=", 1))
        if key not in ("nodes", "dofs", "every", "name"):
            raise _err(f"{where}: unknown key {key!r} (keys: nodes, dofs, every, name)")
        fields[key] = v
    if not fields.get("nodes"):
        raise _err(f"{where}: missing nodes=...")
    dofs = tuple(d for d in fields.get("dofs", "ux+uy+uz+rx+ry+rz").split("+") if d)
    bad = [d for d in dofs if d not in DOFS]
    if bad or not dofs:
        raise _err(f"{where}: unknown dof {bad[0] if bad else ''!r} (use {'+'.join(DOFS)})")
    ev = fields.get("every", "0.02s")
    try:
        every = float(ev[:-1]) if ev.endswith("s") else int(ev)
        if not every > 0:
            raise ValueError
    except ValueError:
        raise _err(f"{where}: every={ev!r}: give seconds (0.02s) or a whole number of steps (> 0)") from None
    name = fields.get("name") or re.sub(r"[^A-Za-z0-9_.-]", "_", fields["nodes"]) or f"rec{k}"
    return RecordSpec(text, fields["nodes"], dofs, every, name)


def parse_damping(text: str) -> np.ndarray:
    out = []
    for v in text.split(","):
        v = v.strip()
        try:
            x = float(v[:-1]) / 100.0 if v.endswith("%") else float(v)
        except ValueError:
            raise _err(f"--damping {text!r}: {v!r} is not a damping ratio (0.003 or 0.3%)") from None
        if not (0.0 <= x < 1.0):
            raise _err(f"--damping {text!r}: ratio {x!r} must be in [0, 1)")
        out.append(x)
    return np.array(out)


# ------------------------------------------------------------------------------------------------------
# modes
# ------------------------------------------------------------------------------------------------------
class ModeBook:
    """Modes of the solver's geometry about the initial state, computed lazily and grown until a label is
    found (labels: :func:`taichi_flutter.analysis.mode_labels.label_modes`)."""

    def __init__(self, system, state, geometry, f_ext, n_first):
        self.system, self.state, self.f_ext = system, state, f_ext
        self.geometry = "linear" if geometry == "linear" else "stress-stiffening"
        self.n_first = max(1, int(n_first))
        self.n_max = max(1, min(MAX_MODES, system.dofs.n_free - 2))
        self.res, self.labels = None, []

    def _compute(self, n):
        from taichi_flutter.analysis.mode_labels import label_modes
        from taichi_flutter.fem.modal import modal_analysis

        n = min(int(n), self.n_max)
        try:
            self.res = modal_analysis(self.system, n, state=self.state, geometry=self.geometry, f_ext=self.f_ext)
        except Exception as exc:  # noqa: BLE001 - a singular tangent etc.: a user-facing message
            raise _err(f"modal analysis of {n} modes failed ({exc})") from None
        try:
            self.labels = list(label_modes(self.system.model, self.res))
        except Exception:  # noqa: BLE001 - labels are a convenience
            self.labels = [None] * n

    def resolve(self, spec: str, option: str) -> int:
        """0-based index of a mode given as a label (V-S-1) or a 1-based number."""
        spec = str(spec).strip()
        if re.fullmatch(r"\d+", spec):
            j = int(spec) - 1
            if not 0 <= j < self.n_max:
                raise _err(f"{option}: mode number {spec} outside 1..{self.n_max}")
            if self.res is None or len(self.labels) <= j:
                self._compute(max(self.n_first, j + 1))
            return j
        n = self.n_first if self.res is None else len(self.labels)
        while True:
            if self.res is None or len(self.labels) < n:
                self._compute(n)
            if spec in self.labels:
                return self.labels.index(spec)
            if len(self.labels) >= self.n_max:
                break
            n = min(2 * len(self.labels), self.n_max)
        known = ", ".join(f"{i + 1}:{lab}" for i, lab in enumerate(self.labels) if lab) or "none"
        raise _err(f"{option}: unknown mode {spec!r}: no mode has this label among the {len(self.labels)} lowest "
                   f"modes; give a label or a 1-based mode number (labels: {known})")

    def describe(self, j) -> str:
        lab = self.labels[j] if j < len(self.labels) else None
        return f"{lab} (mode {j + 1})" if lab else f"mode {j + 1}"


# ------------------------------------------------------------------------------------------------------
# the command
# ------------------------------------------------------------------------------------------------------
@dataclass
class Setup:
    """What both integrators take from the options and the model: the cases (speed x damping x perturbation
    combinations), their Rayleigh coefficients and initial perturbations, the modes behind them."""

    dt_opt: object          # 'auto' or seconds
    scheme: object          # the implicit Scheme, None for --integrator explicit
    records: list | None
    out: Path
    ckpt_path: Path
    model: object
    system: object
    load_case: str | None
    initial: object
    book: ModeBook
    damp_modes: list | None
    dampings: np.ndarray
    deck: np.ndarray | None
    pert_cases: list
    speed_list: list
    combos: list
    alpha: np.ndarray
    beta: np.ndarray
    version: str


def prepare(args) -> Setup:
    """Options, model, modes, damping and cases (``docs/cli.md``); bad input raises UserError."""
    # --- options that need no model ----------------------------------------------------------------
    if not (args.duration > 0 and np.isfinite(args.duration)):
        raise _err(f"--duration {args.duration!r}: must be a positive number of seconds")
    if args.checkpoint_every is not None and not args.checkpoint_every > 0:
        raise _err(f"--checkpoint-every {args.checkpoint_every!r}: must be > 0 s")
    from taichi_flutter.commands.run_implicit import check_options

    scheme = check_options(args)  # integrator options (None: explicit); before anything is loaded
    dt_opt = args.dt
    if dt_opt != "auto":
        try:
            dt_opt = float(dt_opt)
        except ValueError:
            raise _err(f"--dt {args.dt!r}: give a time step in seconds or 'auto'") from None
        if not (dt_opt > 0 and np.isfinite(dt_opt)):
            raise _err(f"--dt {args.dt!r}: must be positive")
    perturbs = [parse_perturb(t) for t in args.perturb]
    records = [parse_record(t, k) for k, t in enumerate(args.record)] if args.record else None
    if records and len({r.name for r in records}) != len(records):
        raise _err("--record: two recorders have the same name; give name=... to one of them")
    if args.damping is not None and args.rayleigh is not None:
        raise _err("give either --damping (with --damping-modes) or --rayleigh ALPHA,BETA, not both")
    dampings = parse_damping(args.damping) if args.damping is not None else None
    rayleigh = None
    if args.rayleigh is not None:
        try:
            rayleigh = tuple(float(v) for v in args.rayleigh.split(","))
            if len(rayleigh) != 2 or min(rayleigh) < 0:
                raise ValueError
        except ValueError:
            raise _err(f"--rayleigh {args.rayleigh!r}: give ALPHA,BETA (non-negative, 1/s and s)") from None
    if args.damping_modes is not None and dampings is None:
        raise _err("--damping-modes needs --damping")
    speeds = None
    if args.speeds is not None:
        if args.rf is None:
            raise _err("--speeds needs --rf (the aerodynamic model)")
        speeds = parse_range(args.speeds, "--speeds")
        if np.any(speeds <= 0):
            raise _err(f"--speeds {args.speeds!r}: wind speeds must be > 0 m/s")
    elif args.rf is not None:
        raise _err("--rf needs --speeds (one set of cases per mean wind speed)")
    if args.frozen_amplitude is not None and args.rf is None:
        raise _err("--frozen-amplitude needs --rf")
    if args.cases is not None and args.cases < 1:
        raise _err(f"--cases {args.cases}: must be at least 1")
    out = Path(args.output)
    ckpt_path = out.with_name(out.name + ".ckpt.h5") if out.suffix != ".h5" else out.with_suffix(".ckpt.h5")
    if args.resume and not ckpt_path.is_file():
        raise _err(f"--resume: no checkpoint file {ckpt_path} (written by --checkpoint-every)")

    # --- model, modes, damping, cases --------------------------------------------------------------
    from taichi_flutter import __version__, backend
    from taichi_flutter.model import load_model
    from taichi_flutter.model.validation import check_dynamic_mass

    model = load_model(args.model)
    check_dynamic_mass(model)
    try:
        ti = backend.init(args.arch)
    except Exception as exc:  # noqa: BLE001
        raise _err(f"--arch {args.arch}: cannot start the Taichi backend ({exc})") from None
    if args.arch == "cuda":
        from taichi.lang import impl

        if impl.current_cfg().arch != ti.cuda:  # Taichi falls back to the CPU with a warning only
            raise _err("--arch cuda: no CUDA device here (Taichi fell back to the CPU); use --arch cpu")
    from taichi_flutter.fem.damping import rayleigh_coefficients
    from taichi_flutter.fem.state import StructuralState
    from taichi_flutter.fem.system import StructuralSystem

    system = StructuralSystem(model)
    load_case = args.load_case
    if load_case is None:
        load_case = "dead" if ("dead" in model.load_cases and model.initial_displacement is not None) else None
    elif load_case not in model.load_cases:
        raise _err(f"--load-case {load_case!r}: no such load case (defined: {', '.join(model.load_cases) or 'none'})")
    initial = StructuralState.initial(model)
    system.dofs.place_slaves(initial)
    f_dead = system.external_force(load_case)
    book = ModeBook(system, initial, args.geometry, f_dead if load_case else None, args.modes)

    damp_modes = None
    if dampings is not None:
        names = (args.damping_modes or "V-S-1,T-S-1").split(",")
        if len(names) != 2:
            raise _err(f"--damping-modes {args.damping_modes!r}: give two modes, e.g. V-S-1,T-S-1")
        opt = f"--damping-modes {args.damping_modes or 'V-S-1,T-S-1 (default)'}"
        damp_modes = [book.resolve(nm, opt) for nm in names]
        w1, w2 = (float(book.res.omega[j]) for j in damp_modes)
        try:
            ab = [rayleigh_coefficients(w1, w2, x, x) for x in dampings]
        except ValueError as exc:
            raise _err(f"{opt}: {exc}") from None
    else:
        dampings = np.array([np.nan if rayleigh is not None else 0.0])  # NaN: given as alpha, beta
        ab = [rayleigh if rayleigh is not None else (0.0, 0.0)]

    deck = np.asarray(model.groups["deck"], dtype=np.int64) if "deck" in model.groups else None
    pert_cases = _perturbation_cases(perturbs, book, model, deck)
    speed_list = list(speeds) if speeds is not None else [np.nan]
    combos = list(itertools.product(range(len(speed_list)), range(len(dampings)), range(len(pert_cases))))
    if args.cases is not None and args.cases != len(combos):
        if len(combos) != 1:
            raise _err(f"--cases {args.cases}: the options give {len(combos)} cases ({len(speed_list)} speeds x "
                       f"{len(dampings)} damping values x {len(pert_cases)} perturbations); omit --cases or "
                       f"give --cases {len(combos)}")
        combos = combos * args.cases
    alpha = np.array([ab[d][0] for _, d, _ in combos])
    beta = np.array([ab[d][1] for _, d, _ in combos])
    return Setup(dt_opt, scheme, records, out, ckpt_path, model, system, load_case, initial, book, damp_modes,
                 dampings, deck, pert_cases, speed_list, combos, alpha, beta, __version__)


def run(args):
    from taichi_flutter.io.output_guard import RunGuard

    resumable = "--resume" if args.integrator == "explicit" else None  # (implicit runs write no checkpoints)
    with RunGuard(files=[(args.output, "-o"), (args.json, "--json")], resume_hint=resumable) as guard:
        return _run(args, guard)


def _run(args, guard):
    t_wall0 = time.perf_counter()
    log = (lambda *a: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr))
    setup = prepare(args)
    guard.remove_stale_tmp(setup.out)
    guard.remove_stale_tmp(setup.ckpt_path)
    if setup.scheme is not None:
        from taichi_flutter.commands.run_implicit import run_implicit

        return run_implicit(args, setup, t_wall0, log)
    from taichi_flutter.time.explicit import ExplicitSolver, Recorder
    from taichi_flutter.time.explicit_stability import SAFETY, stability_bound
    from taichi_flutter.time.results import file_sha256, read_checkpoint, write_checkpoint, write_results

    quiet = args.quiet
    dt_opt, records, out, ckpt_path = setup.dt_opt, setup.records, setup.out, setup.ckpt_path
    model, system, load_case, initial, book = setup.model, setup.system, setup.load_case, setup.initial, setup.book
    damp_modes, dampings, deck, pert_cases = setup.damp_modes, setup.dampings, setup.deck, setup.pert_cases
    speed_list, combos, alpha, beta = setup.speed_list, setup.combos, setup.alpha, setup.beta
    C = len(combos)
    f_dead = system.external_force(load_case)

    # --- time step (before compiling: a refused dt fails fast) ---------------------------------------
    if args.geometry == "linear":
        K = system.tangent(initial, "linear")
    elif args.geometry == "stress-stiffening":
        K = system.tangent(initial, "stress-stiffening", f_ext=f_dead)
    else:
        K = system.tangent(initial, "large-deformation", f_ext=f_dead)
    sb = stability_bound(system, alpha, beta, K=K, M=system.mass_matrix(initial))
    if dt_opt == "auto":
        dt = sb.dt_auto
    elif dt_opt > sb.dt_limit:
        c = int(np.argmin(sb.dt_critical))
        raise _err(f"--dt {args.dt}: above the critical time step {sb.dt_limit:.6g} s of central differences "
                   f"(omega_max <= {sb.omega_max:.6g} rad/s, {sb.which}, damping ratio {sb.xi[c]:.3g} at omega_max "
                   f"in case {c}); use --dt {SAFETY * sb.dt_limit:.4g} or less, or --dt auto")
    else:
        dt = float(dt_opt)
    n_steps = int(round(args.duration / dt))
    if n_steps < 1:
        raise _err(f"--duration {args.duration}: shorter than one time step ({dt:.4g} s)")

    # --- recorders and plug-ins ------------------------------------------------------------------
    specs = records if records is not None else _default_records(model, deck)
    recorders = [_make_recorder(Recorder, s, model, deck, dt, system.dofs.master_of) for s in specs]
    history = sum(r.nbytes(C, n_steps) for r in recorders)
    reduce = "record fewer nodes or dofs (--record nodes=...,dofs=...), a larger every=, or a shorter --duration"
    guard.check_memory(history, "recorder histories", reduce)
    guard.check_disk(out, history, "the results file", reduce)
    plugins, rf_sha = [], None
    if args.rf is not None:
        plugins = [_wind_plugin(model, args, setup, initial.u)]
        rf_sha = file_sha256(args.rf)

    config = {
        "model_sha256": file_sha256(args.model), "geometry": args.geometry, "dt": dt, "n_cases": C,
        "load_case": load_case, "alpha": alpha.tolist(), "beta": beta.tolist(),
        "speeds": [None if np.isnan(speed_list[s]) else float(speed_list[s]) for s, _, _ in combos],
        "perturbations": [pert_cases[p]["description"] for _, _, p in combos],
        "recorders": [[r.name, [list(c) for c in r.channels], r.every] for r in recorders],
        "rf_sha256": rf_sha, "rho": args.rho if args.rf else None,
        "frozen_amplitude": args.frozen_amplitude if args.rf else None,
    }

    wall_before, resumed_from, prev = 0.0, None, None
    if args.resume:
        prev, ckpt, prev_config = read_checkpoint(ckpt_path)
        diff = _config_diff(config, prev_config)
        if diff:
            raise _err(f"--resume: {ckpt_path} was written with other options or another model file "
                       f"(differs: {', '.join(diff)}); rerun without --resume or with the same options")
        # the checkpoint's own numbers (the modal frequencies behind alpha and beta vary with round-off)
        config = prev_config
        alpha, beta, dt = np.array(config["alpha"]), np.array(config["beta"]), float(config["dt"])
        n_steps = int(round(args.duration / dt))
        S = int(ckpt["state"].step)
        if S > n_steps:
            raise _err(f"--resume: the checkpoint is at t = {ckpt['state'].t:.6g} s, beyond --duration "
                       f"{args.duration}: give a --duration of at least that")
        wall_before = float(prev.attrs.get("wall_s_total", 0.0))
        resumed_from = float(ckpt["state"].t)
        guard.checkpointed(ckpt_path, resumed_from)

    # --- solver ------------------------------------------------------------------------------------
    try:
        solver = ExplicitSolver(system, C, args.geometry, load_case=load_case, rayleigh=(alpha, beta),
                                plugins=plugins, recorders=recorders, initial=initial, arch=args.arch)
    except ValueError as exc:
        raise _err(str(exc)) from None
    state = solver.initial_state()
    for p_idx, pc in enumerate(pert_cases):
        if pc["mode"] is None:
            continue
        members = [c for c, (_, _, p) in enumerate(combos) if p == p_idx]
        amp = np.zeros(C)
        amp[members] = pc["amplitude"]
        st = solver.initial_state(mode=pc["mode"], amplitude=amp, kind=pc["kind"], mode_dof=pc["mode_dof"],
                                  modes=book.res)
        for arr, src in ((state.u, st.u), (state.R, st.R), (state.v, st.v), (state.omega, st.omega)):
            arr[members] = src[members]
    solver.set_state(state)

    if prev is not None:
        solver.restore(ckpt)
        for rec in recorders:
            pr = prev.recorders[rec.name]
            rec._t, rec._data = [pr.t], [pr.data]
        log(f"resuming from {ckpt_path} at t = {resumed_from:.6g} s (step {int(ckpt['state'].step)})")

    # --- run ---------------------------------------------------------------------------------------
    from taichi_flutter.time.progress import RunProgress

    step0 = solver.get_state().step if args.resume else 0
    remaining = n_steps - step0
    log(f"{model.name}: {C} cases, {args.geometry}, dt = {dt:.6g} s (limit {sb.dt_limit:.6g} s), "
        f"{n_steps} steps to t = {n_steps * dt:.6g} s" + (f", {remaining} to go" if args.resume else ""))
    log(solver.memory_report(remaining))
    bar = RunProgress(n_steps, C, step0=step0, enabled=not quiet, label="run")
    chunk = None
    ck_steps = max(1, int(round(args.checkpoint_every / dt))) if args.checkpoint_every else None
    if ck_steps:  # checkpoints fall between kernel launches: align the launches with them
        if ck_steps <= solver.chunk:
            chunk = ck_steps
        else:
            chunk = solver.chunk
            ck_steps = max(1, int(round(ck_steps / chunk))) * chunk
    next_ck = [((step0 // ck_steps) + 1) * ck_steps] if ck_steps else None
    n_ckpt = [0]
    run_t0 = time.perf_counter()

    def snapshot(complete: bool):
        return _results(solver, args, config, setup, recorders, dt, n_steps, sb,
                        wall_before + time.perf_counter() - t_wall0, time.perf_counter() - run_t0, step0, resumed_from,
                        complete)

    def checkpoint():
        res = snapshot(False)
        S = solver.get_state().step
        for name, rd in res.recorders.items():
            keep = (S + rd.every - 1) // rd.every  # samples of steps < S (the next run records step S)
            rd.t, rd.data = rd.t[:keep], rd.data[:, :keep]
        with guard.writing(ckpt_path, "checkpoint"):
            write_checkpoint(ckpt_path, res, solver.checkpoint(), config)
            guard.checkpointed(ckpt_path, S * dt)
        n_ckpt[0] += 1

    def callback(slv, done, total):
        bar.update(step0 + done)
        guard.time = (step0 + done) * dt
        if ck_steps and step0 + done >= next_ck[0] and step0 + done < n_steps:
            checkpoint()
            while next_ck[0] <= step0 + done:
                next_ck[0] += ck_steps

    if remaining > 0:
        try:
            result = solver.run(remaining, dt, callback=callback, chunk=chunk)
        finally:
            bar.close()
        insts = result.instabilities
    else:
        insts = solver.instabilities(dt)
    if ck_steps:
        checkpoint()  # the final state: a later --resume with a longer --duration extends the run
    res = snapshot(True)
    with guard.writing(out, "results"):
        write_results(out, res)

    # --- report ------------------------------------------------------------------------------------
    for pl in plugins:
        for w in getattr(pl, "extrapolation_warnings", lambda: [])():
            print(f"warning: {w}", file=sys.stderr)
    for ins in insts:
        print(f"warning: {ins}", file=sys.stderr)
    run_wall = res.attrs["run_wall_s"]
    if not quiet:
        print(f"{model.name}: {C} cases x {remaining} steps in {run_wall:.2f} s "
              f"({res.attrs['case_steps_per_s']:.4g} case-steps/s; compile {solver.info.get('compile_s', 0):.1f} s); "
              f"{len(insts)} unstable; results {out}")
    summary = _summary(res, out, ckpt_path if ck_steps else None, n_ckpt[0])
    with guard.writing(args.json or out, "JSON summary"):
        write_json(args.json, summary)
    solver.close()
    return 0


# ------------------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------------------
def _perturbation_cases(perturbs, book, model, deck) -> list[dict]:
    """One entry per case of the perturbation axis: mode (0-based or None), amplitude (SI), mode_dof."""
    if not perturbs:
        return [{"mode": None, "amplitude": 0.0, "unit": "", "kind": "", "dof": "", "node_id": -1,
                 "label": "", "description": "none", "mode_dof": None}]
    out = []
    ids = {int(n): i for i, n in enumerate(model.node_ids)}
    for p in perturbs:
        opt = f"--perturb {p.text!r}"
        j = book.resolve(p.mode, opt)
        phi = book.res.shapes[j]
        cand = deck if deck is not None else np.arange(model.n_nodes)
        if p.dof is None:
            names = ("ux", "uy", "uz") if p.unit == "m" else ("rx", "ry", "rz")
            cols = [("ux", "uy", "uz", "rx", "ry", "rz").index(n) for n in names]
            mags = [np.abs(phi[cand, c]).max() for c in cols]
            dof = names[int(np.argmax(mags))]
        else:
            dof = p.dof
        col = ("ux", "uy", "uz", "rx", "ry", "rz").index(dof)
        if p.node is None:
            node = int(cand[np.argmax(np.abs(phi[cand, col]))])
        else:
            if p.node not in ids:
                raise _err(f"{opt}: node={p.node}: no node with this id")
            node = ids[p.node]
        if abs(phi[node, col]) <= 1e-9 * np.abs(phi).max():
            raise _err(f"{opt}: {book.describe(j)} has no {dof} at node {int(model.node_ids[node])}: cannot scale "
                       f"the amplitude there (give another dof= or node=)")
        for a in p.amplitudes:
            shown = f"{np.degrees(a):.6g} deg" if p.unit == "rad" else f"{a:.6g} m"
            out.append({"mode": j, "amplitude": float(a), "unit": p.unit, "kind": p.kind, "dof": dof,
                        "node_id": int(model.node_ids[node]), "label": book.labels[j] if j < len(book.labels) else "",
                        "mode_dof": (node, dof),
                        "description": f"{book.describe(j)} {p.kind} {dof} = {shown} at node {int(model.node_ids[node])}"})
    return out


def _mid_node(model, deck) -> int:
    meta = (model.metadata or {}).get("bridge", {}) if isinstance(model.metadata, dict) else {}
    x = model.coords[deck, 0]
    xm = float(meta.get("mid_span_x", 0.5 * (x.min() + x.max()))) if isinstance(meta, dict) else 0.5 * (x.min() + x.max())
    return int(deck[np.argmin(np.abs(x - xm))])


def _default_records(model, deck) -> list[RecordSpec]:
    if deck is not None:
        return [RecordSpec("default", "mid", ("ux", "uy", "uz", "rx", "ry", "rz"), 0.02, "mid"),
                RecordSpec("default", "deck", ("uy", "uz", "rx"), 0.5, "deck")]
    return [RecordSpec("default", "all", ("ux", "uy", "uz", "rx", "ry", "rz"), 0.1, "all")]


def _make_recorder(Recorder, spec: RecordSpec, model, deck, dt, master_of):
    where = f"--record {spec.text!r}" if spec.text != "default" else "default recorder"
    if spec.nodes == "mid":
        if deck is None:
            raise _err(f"{where}: nodes=mid needs a 'deck' node group")
        nodes = [_mid_node(model, deck)]
    elif spec.nodes == "all":
        nodes = list(range(model.n_nodes))
    elif spec.nodes in model.groups:
        nodes = list(model.groups[spec.nodes])
    else:
        ids = {int(n): i for i, n in enumerate(model.node_ids)}
        try:
            wanted = [int(v) for v in spec.nodes.split("+")]
        except ValueError:
            groups = ", ".join(model.groups) or "none"
            raise _err(f"{where}: nodes={spec.nodes!r} is no group (groups: {groups}), 'mid', 'all' or node ids "
                       f"joined by '+'") from None
        missing = [n for n in wanted if n not in ids]
        if missing:
            raise _err(f"{where}: no node with id {missing[0]}")
        nodes = [ids[n] for n in wanted]
    every = spec.every if isinstance(spec.every, int) else max(1, int(round(spec.every / dt)))
    vel = [d for d in spec.dofs if d[0] in "vw"]
    if vel:
        slaves = [int(model.node_ids[n]) for n in nodes if master_of[n] >= 0]
        if slaves:
            raise _err(f"{where}: velocities ({'+'.join(vel)}) of rigid-link slave nodes are not recorded (node "
                       f"{slaves[0]}): record its master")
    return Recorder(nodes, spec.dofs, every, spec.name)


def wind_options(model, args):
    """The RF model of ``--rf`` and the ``--frozen-amplitude`` (SI, or None), checked against the model."""
    from taichi_flutter.aero.rational_function import load_rf_toml

    try:
        rf = load_rf_toml(args.rf)
    except ValueError as exc:
        raise _err(f"--rf {args.rf}: {exc}") from None
    frozen = None
    if args.frozen_amplitude is not None:
        vals, unit = parse_amplitudes(args.frozen_amplitude, f"--frozen-amplitude {args.frozen_amplitude!r}")
        want = "rad" if rf.amplitude_dof == "alpha" else "m"
        if unit != want or len(vals) != 1 or vals[0] < 0:
            raise _err(f"--frozen-amplitude {args.frozen_amplitude!r}: give one non-negative amplitude in "
                       f"{'deg or rad' if want == 'rad' else 'm or mm'} (the RF levels are amplitudes of "
                       f"{rf.amplitude_dof})")
        frozen = vals[0]
    if "deck" not in model.groups:
        raise _err(f"--rf {args.rf}: the model has no 'deck' node group (the self-excited forces act on it)")
    if not args.rho > 0:
        raise _err(f"--rho {args.rho!r}: the air density must be > 0 kg/m^3")
    return rf, frozen


def tracker_start(setup, rf) -> np.ndarray:
    """(C,) initial amplitude of the RF amplitude tracker: the case's torsional perturbation amplitude (for
    an RF model with torsion levels), 0 otherwise."""
    pc = [setup.pert_cases[p] for _, _, p in setup.combos]
    if rf.amplitude_dof != "alpha":
        return np.zeros(len(pc))
    return np.array([p["amplitude"] if p["unit"] == "rad" else 0.0 for p in pc])


def _wind_plugin(model, args, setup, reference_u):
    """Self-excited forces of the RF model on the deck (imported lazily: the only aerodynamic dependency).
    The amplitude tracker starts from the case's torsional perturbation amplitude (0 otherwise)."""
    from taichi_flutter.time.self_excited import SelfExcitedForces

    rf, frozen = wind_options(model, args)
    speeds = np.array([setup.speed_list[s] for s, _, _ in setup.combos])
    try:
        return SelfExcitedForces(model, rf, speeds, rho=args.rho, group="deck", frozen_amplitude=frozen,
                                 initial_amplitude=tracker_start(setup, rf), reference_u=reference_u)
    except ValueError as exc:
        raise _err(f"--rf {args.rf}: {exc}") from None


def common_attrs(args, setup, model_sha256, rf_sha256, complete) -> dict:
    """Root attributes of a results file that do not depend on the integrator (docs/results-file.md)."""
    model, book, damp_modes = setup.model, setup.book, setup.damp_modes
    return {
        "title": f"taichi-flutter run of {model.name}",
        "complete": bool(complete),
        "package": "taichi-flutter", "package_version": setup.version,
        "command": " ".join(sys.argv) if sys.argv else "",
        "options_json": {k: v for k, v in vars(args).items() if k != "func"},
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "model_name": model.name, "model_path": str(Path(args.model).resolve()),
        "model_sha256": model_sha256,
        "geometry": args.geometry, "load_case": setup.load_case or "",
        "integrator": args.integrator,
        "arch": args.arch,
        "rf_path": str(Path(args.rf).resolve()) if args.rf else None,
        "rf_sha256": rf_sha256, "air_density": args.rho if args.rf else None,
        "damping_modes": ",".join(book.describe(j) for j in damp_modes) if damp_modes else None,
        "damping_mode_frequencies_hz": [float(book.res.omega[j] / (2 * np.pi)) for j in damp_modes]
        if damp_modes else None,
    }


def case_table(setup) -> tuple[dict, dict]:
    """Per-case parameters (``/cases`` of the results file) and their units."""
    combos, pert_cases = setup.combos, setup.pert_cases
    pc = [pert_cases[p] for _, _, p in combos]
    cases = {
        "wind_speed": np.array([setup.speed_list[s] for s, _, _ in combos], dtype=float),
        "damping_ratio": np.array([setup.dampings[d] for _, d, _ in combos], dtype=float),
        "rayleigh_alpha": np.asarray(setup.alpha, dtype=float), "rayleigh_beta": np.asarray(setup.beta, dtype=float),
        "perturbation": np.array([p["description"] for p in pc], dtype=object),
        "perturb_mode": np.array([p["label"] or "" for p in pc], dtype=object),
        "perturb_mode_number": np.array([(p["mode"] + 1) if p["mode"] is not None else 0 for p in pc], dtype=np.int64),
        "perturb_amplitude": np.array([p["amplitude"] for p in pc], dtype=float),
        "perturb_amplitude_units": np.array([p["unit"] for p in pc], dtype=object),
        "perturb_dof": np.array([p["dof"] for p in pc], dtype=object),
        "perturb_node_id": np.array([p["node_id"] for p in pc], dtype=np.int64),
        "perturb_kind": np.array([p["kind"] for p in pc], dtype=object),
    }
    case_units = {"wind_speed": "m/s", "damping_ratio": "1", "rayleigh_alpha": "1/s", "rayleigh_beta": "s",
                  "perturb_amplitude": "see perturb_amplitude_units (m or rad)", "dt_critical": "s",
                  "perturb_mode_number": "1", "perturb_node_id": "1"}
    return cases, case_units


def _results(solver, args, config, setup, recorders, dt, n_steps, sb, wall_total, run_wall, step0, resumed_from,
             complete):
    from taichi_flutter.time.results import RecorderData, RunResults

    model = setup.model
    st_step = solver._step
    C = solver.n_cases
    ins = solver.instabilities(dt)
    steps_run = st_step - step0
    attrs = common_attrs(args, setup, config["model_sha256"], config["rf_sha256"], complete)
    attrs.update({
        "dt": float(dt), "dt_limit": float(sb.dt_limit), "dt_safety": float(dt / sb.dt_limit),
        "omega_max_bound": float(sb.omega_max), "omega_max_bound_where": sb.which,
        "duration": float(n_steps * dt), "n_steps": int(n_steps), "n_cases": int(C),
        "step": int(st_step), "time": float(solver._t),
        "lanes": int(solver.lanes),
        "wall_s_total": float(wall_total), "run_wall_s": float(run_wall),
        "case_steps_per_s": float(steps_run * C / max(run_wall, 1e-12)) if steps_run else 0.0,
        "compile_s": float(solver.info.get("compile_s", 0.0)),
        "initial_residual": float(solver.info.get("initial_residual", 0.0)),
        "equilibrated": bool(solver.info.get("equilibrated", False)),
        "memory_device_bytes": int(sum(v for k, v in solver.memory_bytes(0).items() if not k.endswith("_history"))),
        "resumed_from_time": resumed_from,
    })
    cases, case_units = case_table(setup)
    cases["rayleigh_alpha"] = np.asarray(solver.alpha, dtype=float)
    cases["rayleigh_beta"] = np.asarray(solver.beta, dtype=float)
    cases["dt_critical"] = np.asarray(sb.dt_critical, dtype=float)
    recs = {rec.name: RecorderData.from_recorder(rec, model) for rec in recorders}
    instab = {"case": [i.case for i in ins], "step": [i.step for i in ins], "time": [i.t for i in ins],
              "node_id": [i.node_id for i in ins], "node_index": [i.node for i in ins]}
    plugins = []
    for pl in solver.plugins:
        entry = {"name": type(pl).__name__, "report": pl.report()}
        if hasattr(pl, "tracked_amplitude"):
            entry["tracked_amplitude"] = np.asarray(pl.tracked_amplitude())
            entry["deck_node_id"] = model.node_ids[pl.nodes].astype(np.int64)
            entry["units"] = {"tracked_amplitude": "rad (torsion) or m"}
        plugins.append(entry)
    return RunResults(attrs=attrs, cases=cases, recorders=recs, instabilities=instab, plugins=plugins,
                      case_units=case_units, node_ids=model.node_ids.astype(np.int64), coords=model.coords.copy())


def _config_diff(a, b, rtol: float = 1e-9) -> list:
    """Keys whose values differ (numbers to ``rtol``: the modal frequencies behind the Rayleigh coefficients
    and the time step come out of iterative solvers)."""

    def same(x, y):
        if isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
            return len(x) == len(y) and all(same(p, q) for p, q in zip(x, y))
        if isinstance(x, (int, float)) and isinstance(y, (int, float)) and not isinstance(x, bool):
            return x == y or abs(x - y) <= rtol * max(abs(x), abs(y))
        return x == y

    return sorted(k for k in set(a) | set(b) if not same(a.get(k), b.get(k)))


def _plain(x):
    """A JSON-friendly scalar (NaN -> None)."""
    x = x.item() if hasattr(x, "item") else x
    return None if isinstance(x, float) and not np.isfinite(x) else x


def _half_range(x) -> float:
    """Half the peak-to-peak range of the finite samples (an implicit case that failed has NaN after)."""
    x = x[np.isfinite(x)]
    return float(0.5 * np.ptp(x)) if x.size else None


def _summary(res, out, ckpt_path, n_ckpt, extra: dict | None = None) -> dict:
    a = res.attrs
    cases = []
    C = res.n_cases
    for c in range(C):
        entry = {k: _plain(v[c]) for k, v in res.cases.items()}
        amp, amp_end = {}, {}
        for name, rd in res.recorders.items():
            if len(rd.dof) <= 12 and rd.data.shape[1]:
                x = rd.data[c]
                tail = x[-max(1, x.shape[0] // 4):]
                amp[name] = {lab: _half_range(x[:, k]) for k, lab in enumerate(rd.labels)}
                amp_end[name] = {lab: _half_range(tail[:, k]) for k, lab in enumerate(rd.labels)}
        entry["amplitude"] = amp
        entry["amplitude_last_quarter"] = amp_end
        entry["unstable"] = bool(c in set(int(i) for i in res.instabilities.get("case", [])))
        cases.append(entry)
    summary = {
        "results": str(out), "checkpoint": str(ckpt_path) if ckpt_path else None, "checkpoints_written": n_ckpt,
        "model": a["model_name"], "model_path": a["model_path"], "model_sha256": a["model_sha256"],
        "geometry": a["geometry"], "integrator": a.get("integrator", "explicit"), "dt": a["dt"],
        "dt_limit": a.get("dt_limit"), "n_steps": a["n_steps"],
        "duration": a["duration"], "n_cases": C, "wall_s": a["wall_s_total"], "run_wall_s": a["run_wall_s"],
        "compile_s": a.get("compile_s"), "case_steps_per_s": a["case_steps_per_s"],
        "memory_device_bytes": a.get("memory_device_bytes"), "resumed_from_time": a.get("resumed_from_time"),
        "units": {"dt": "s", "duration": "s", "wind_speed": "m/s (null: no wind)",
                  "amplitude": "half the peak-to-peak range of each channel over the record (m, rad, m/s, rad/s)"},
        "recorders": {name: {"channels": rd.labels, "n_samples": int(len(rd.t)), "every": rd.every}
                      for name, rd in res.recorders.items()},
        "instabilities": [{"case": int(c), "time": float(t), "node_id": int(n)} for c, t, n in
                          zip(res.instabilities["case"], res.instabilities["time"], res.instabilities["node_id"])],
        "plugins": [p["report"] for p in res.plugins],
        "cases": cases,
    }
    summary.update(extra or {})
    return summary
