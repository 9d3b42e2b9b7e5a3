"""The run specification of ONE batch (``docs/run-spec.md``): a frozen :class:`RunSpec`, written to and read
from TOML (:func:`dump_spec`, :func:`load_spec`), hashed by its canonical TOML (:meth:`RunSpec.sha256`).

A batch is what one solver integrates together: one model, one geometry, one integrator with its
parameters and one time step for every case, so a spec cannot mix them (they are batch-level keys; a
case has none of them). ``taichi-flutter run`` builds the same spec from its options
(:mod:`taichi_flutter.runs.options`) and runs it through the same driver as ``run --spec``.
"""

from __future__ import annotations

import hashlib
import math
import os
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from pathlib import Path

from taichi_flutter.errors import UserError
from taichi_flutter.fem.damping import RAYLEIGH_STIFFNESS
from taichi_flutter.fem.geometry import GEOMETRIES
from taichi_flutter.runs.cases import Case, CaseTable, Perturbation
from taichi_flutter.runs.recorders import RecorderSpec

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

SPEC_VERSION = 1
IMPLICIT_INTEGRATORS = ("newmark", "hht", "generalized-alpha")
INTEGRATORS = ("explicit",) + IMPLICIT_INTEGRATORS
ARCHS = ("cpu", "cuda")
DEFAULT_MODES = 20
DEFAULT_AIR_DENSITY = 1.225
DEFAULT_DAMPING_MODES = ("V-S-1", "T-S-1")

#: the option of ``taichi-flutter run`` behind each field (messages about a spec built from options)
OPTION_OF = {
    "model": "MODEL", "geometry": "--geometry", "dt": "--dt", "duration": "--duration", "load_case": "--load-case",
    "modes": "--modes", "arch": "--arch", "checkpoint_every": "--checkpoint-every", "damping_modes": "--damping-modes",
    "damping_model": "--damping-model", "integrator.name": "--integrator", "integrator.newmark_gamma": "--newmark-gamma",
    "integrator.newmark_beta": "--newmark-beta", "integrator.hht_alpha": "--hht-alpha",
    "integrator.rho_inf": "--rho-inf", "integrator.newton": "--newton", "integrator.predictor": "--predictor",
    "wind.rf": "--rf", "wind.air_density": "--rho", "wind.frozen_amplitude": "--frozen-amplitude",
    "recorders": "--record", "layout": "--layout", "wind.mean_angle": "--mean-angle",
    "rayleigh_stiffness": "--rayleigh-stiffness",
}
_SCHEME_OF = {"newmark_gamma": "newmark", "newmark_beta": "newmark", "hht_alpha": "hht",
              "rho_inf": "generalized-alpha"}


@dataclass(frozen=True)
class IntegratorSpec:
    """The integrator and its parameters (None: the scheme's default; ``docs/implicit-solver.md``)."""

    name: str = "explicit"
    newmark_gamma: float | None = None
    newmark_beta: float | None = None
    hht_alpha: float | None = None
    rho_inf: float | None = None
    newton: str | None = None       # full (default) | modified
    predictor: str | None = None    # displacement (default) | auto

    @property
    def implicit(self) -> bool:
        return self.name != "explicit"

    def scheme(self):
        """The implicit :class:`~taichi_flutter.time.implicit.Scheme` (None for the explicit integrator)."""
        if not self.implicit:
            return None
        from taichi_flutter.time.implicit import generalized_alpha, hht, newmark

        if self.name == "newmark":
            return newmark(0.5 if self.newmark_gamma is None else self.newmark_gamma,
                           0.25 if self.newmark_beta is None else self.newmark_beta)
        if self.name == "hht":
            return hht(0.05 if self.hht_alpha is None else self.hht_alpha)
        return generalized_alpha(0.8 if self.rho_inf is None else self.rho_inf)

    def parameters(self) -> dict:
        """The integrator and its parameters (results-file attributes and JSON of an implicit run)."""
        s = self.scheme()
        out = {"integrator": self.name, "scheme": s.name, "scheme_gamma": s.gamma, "scheme_beta": s.beta,
               "scheme_alpha_m": s.alpha_m, "scheme_alpha_f": s.alpha_f}
        if self.name == "hht":
            out["hht_alpha"] = s.alpha_f
        if self.name == "generalized-alpha":
            out["rho_inf"] = 0.8 if self.rho_inf is None else float(self.rho_inf)
        out["newton"] = self.newton or "full"
        out["predictor"] = self.predictor or "displacement"
        return out


@dataclass(frozen=True)
class WindSpec:
    """Self-excited forces of a rational-function model on the deck: the RF file and its SHA-256, the air
    density (kg/m^3) and, optionally, the amplitude at which the RF coefficients are frozen (SI, in
    ``frozen_amplitude_unit``: rad for an RF model with torsion levels, m for heave levels); ``mean_angle``:
    whether the stiffness term acts on the deck's mean twist (None: ``included``, the paper's model;
    ``excluded``: about its mean over the last whole cycle; docs/self-excited-forces.md)."""

    rf: str
    rf_sha256: str
    air_density: float = DEFAULT_AIR_DENSITY
    frozen_amplitude: float | None = None
    frozen_amplitude_unit: str | None = None
    mean_angle: str | None = None


@dataclass(frozen=True)
class RunSpec:
    """One batch: every field is documented in ``docs/run-spec.md``.

    ``dt`` is ``"auto"`` (explicit only: 0.8 x the damped critical step) or seconds; ``recorders=()`` takes
    :func:`taichi_flutter.runs.recorders.default_recorders`; ``load_case=None`` takes ``dead`` where the model
    has it and a saved initial state; ``damping_modes`` are the two modes of the cases' damping ratios
    (labels or 1-based numbers); ``damping_model=None`` and ``layout=None`` are the solver's defaults
    (``layout``: how the explicit solver's threads share the work, ``docs/explicit-solver.md``);
    ``rayleigh_stiffness``: the tangent of the Rayleigh stiffness term in large deformation (None:
    ``committed``, the current one; ``initial``: the dead-load state's); ``start_motions`` (with its
    SHA-256) is the file of the flutter-branch motions of the cases with ``start = "lco"``
    (:mod:`taichi_flutter.runs.starts`). ``origin`` (the spec file, or "" for one built from options) only
    names fields in messages.
    """

    model: str
    model_sha256: str
    duration: float
    cases: CaseTable
    geometry: str = "large-deformation"
    integrator: IntegratorSpec = IntegratorSpec()
    dt: float | str = "auto"
    load_case: str | None = None
    wind: WindSpec | None = None
    damping_modes: tuple | None = None
    recorders: tuple = ()
    modes: int = DEFAULT_MODES
    checkpoint_every: float | None = None
    arch: str = "cpu"
    damping_model: str | None = None
    layout: str | None = None
    rayleigh_stiffness: str | None = None
    start_motions: str | None = None
    start_motions_sha256: str | None = None
    origin: str = field(default="", compare=False, repr=False)

    # --- naming -------------------------------------------------------------------------------------
    def where(self, key: str, value=None) -> str:
        """How a message names field ``key`` (and its value): the option for a spec built from options,
        ``FILE: key = value`` for a spec file."""
        shown = "" if value is None else (f"{value:g}" if isinstance(value, float) else f"{value}")
        if not self.origin:
            opt = OPTION_OF.get(key, key)
            return f"{opt} {shown}".rstrip() if value is not None else opt
        return f"{self.origin}: {key}" + (f" = {value!r}" if value is not None else "")

    def setting(self, key: str, value) -> str:
        """How a message suggests a value: ``--dt 0.0008`` (options) or ``dt = 0.0008`` (a spec file)."""
        if not self.origin:
            return self.where(key, value)
        return f"{key} = {value:.4g}" if isinstance(value, float) else f"{key} = {value!r}"

    def where_perturbation(self, p: Perturbation, i: int) -> str:
        if not self.origin:
            return f"--perturb {p.source or _perturb_text(p)!r}"
        return f"{self.origin}: cases[{i}].perturbation"

    def where_recorder(self, r: RecorderSpec, k: int) -> str:
        if r.source == "default recorder":
            return "default recorder"
        if not self.origin:
            return f"--record {r.source!r}"
        return f"{self.origin}: recorders[{k}]"

    # --- TOML ---------------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The TOML document (None fields left out: TOML has no null)."""
        d = {"spec_version": SPEC_VERSION, "model": self.model, "model_sha256": self.model_sha256,
             "geometry": self.geometry, "dt": self.dt, "duration": self.duration, "load_case": self.load_case,
             "modes": self.modes, "arch": self.arch, "checkpoint_every": self.checkpoint_every,
             "damping_modes": list(self.damping_modes) if self.damping_modes is not None else None,
             "damping_model": self.damping_model, "layout": self.layout,
             "rayleigh_stiffness": self.rayleigh_stiffness, "start_motions": self.start_motions,
             "start_motions_sha256": self.start_motions_sha256,
             "integrator": _drop_none({f.name: getattr(self.integrator, f.name) for f in fields(IntegratorSpec)})}
        if self.wind is not None:
            d["wind"] = _drop_none({f.name: getattr(self.wind, f.name) for f in fields(WindSpec)})
        if self.recorders:
            d["recorders"] = [_drop_none({"name": r.name, "nodes": r.nodes, "dofs": list(r.dofs),
                                          "every_steps": r.every if isinstance(r.every, int) else None,
                                          "every_s": r.every if isinstance(r.every, float) else None})
                              for r in self.recorders]
        d["cases"] = [_case_dict(c) for c in self.cases]
        return _drop_none(d)

    @cached_property
    def _toml(self) -> str:
        import tomli_w

        return tomli_w.dumps(self.to_dict())

    def to_toml(self) -> str:
        """The canonical TOML text (computed once: the spec is frozen)."""
        return self._toml

    def sha256(self) -> str:
        """SHA-256 of the canonical TOML (:meth:`to_toml`): the same batch, the same hash (a results file
        stores it as the root attribute ``spec_sha256``)."""
        return hashlib.sha256(self.to_toml().encode("utf-8")).hexdigest()

    def with_(self, **changes) -> "RunSpec":
        return replace(self, **changes)


def _perturb_text(p: Perturbation) -> str:
    return f"mode={p.mode},amplitude={p.amplitude:g}{p.unit}"


def _drop_none(d: dict) -> dict:
    return {k: v for k, v in d.items() if v is not None}


def _case_dict(c: Case) -> dict:
    d = _drop_none({"wind_speed": c.wind_speed, "damping_ratio": c.damping_ratio, "rayleigh_alpha": c.rayleigh_alpha,
                    "rayleigh_beta": c.rayleigh_beta, "start": c.start, "start_amplitude": c.start_amplitude})
    if c.perturbation is not None:
        p = c.perturbation
        d["perturbation"] = _drop_none({"mode": p.mode, "amplitude": p.amplitude, "unit": p.unit, "dof": p.dof,
                                        "node_id": p.node_id, "kind": p.kind})
    return d


def dump_spec(spec: RunSpec, path) -> Path:
    """Write ``spec`` to ``path`` as TOML, atomically (a temporary file renamed over it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(spec.to_toml())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


# ------------------------------------------------------------------------------------------------------
# validation: one place for the rules of a spec, named by field (file) or option (options)
# ------------------------------------------------------------------------------------------------------
def check_spec(spec: RunSpec) -> RunSpec:
    """Raise UserError for the first thing wrong with ``spec`` that needs no model (named with
    :meth:`RunSpec.where`); returns ``spec``."""
    w = spec.where
    if spec.geometry not in GEOMETRIES:
        raise UserError(f"{w('geometry', spec.geometry)}: unknown geometry (use {', '.join(GEOMETRIES)})")
    if spec.arch not in ARCHS:
        raise UserError(f"{w('arch', spec.arch)}: unknown backend (use cpu or cuda)")
    if not (isinstance(spec.duration, (int, float)) and math.isfinite(spec.duration) and spec.duration > 0):
        raise UserError(f"{w('duration', spec.duration)}: must be a positive number of seconds")
    if spec.dt != "auto" and not (isinstance(spec.dt, (int, float)) and math.isfinite(spec.dt) and spec.dt > 0):
        raise UserError(f"{w('dt', spec.dt)}: must be positive (seconds) or 'auto'")
    if spec.checkpoint_every is not None and not spec.checkpoint_every > 0:
        raise UserError(f"{w('checkpoint_every', spec.checkpoint_every)}: must be > 0 s")
    if not (isinstance(spec.modes, int) and spec.modes >= 1):
        raise UserError(f"{w('modes', spec.modes)}: must be a whole number >= 1")
    _check_integrator(spec)
    if spec.damping_modes is not None and len(spec.damping_modes) != 2:
        raise UserError(f"{w('damping_modes', ','.join(map(str, spec.damping_modes)))}: give two modes, e.g. "
                        f"V-S-1,T-S-1")
    if len(spec.cases) == 0:
        raise UserError(f"{w('cases')}: no cases")
    for i, c in enumerate(spec.cases):
        bad = c.problem()
        if bad:
            raise UserError(f"{spec.origin or 'cases'}: cases[{i}]: {bad}")
        if c.wind_speed is not None and spec.wind is None:
            raise UserError(f"{spec.origin or 'cases'}: cases[{i}]: wind_speed {c.wind_speed:g} needs a [wind] table "
                            f"(the RF model)" if spec.origin else "--speeds needs --rf (the aerodynamic model)")
    if spec.wind is not None:
        if not spec.cases.has_wind() or not all(c.wind_speed is not None for c in spec.cases):
            raise UserError(f"{w('wind.rf', spec.wind.rf)}: every case needs a wind speed with an RF model"
                            if spec.origin else "--rf needs --speeds (one set of cases per mean wind speed)")
        if not (math.isfinite(spec.wind.air_density) and spec.wind.air_density > 0):
            raise UserError(f"{w('wind.air_density', spec.wind.air_density)}: the air density must be > 0 kg/m^3")
        if spec.wind.mean_angle is not None:
            from taichi_flutter.aero.timedomain import MEAN_ANGLE

            if spec.wind.mean_angle not in MEAN_ANGLE:
                raise UserError(f"{w('wind.mean_angle', spec.wind.mean_angle)}: use {' or '.join(MEAN_ANGLE)} "
                                f"(whether the RF stiffness term acts on the deck's mean twist; "
                                f"docs/self-excited-forces.md)")
    names = [r.name for r in spec.recorders]
    if len(set(names)) != len(names):
        raise UserError(f"{w('recorders') if spec.origin else '--record'}: two recorders have the same name; "
                        f"give name=... to one of them")
    for k, r in enumerate(spec.recorders):
        bad = r.problem()
        if bad:
            raise UserError(f"{spec.where_recorder(r, k)}: {bad}")
    lco = [i for i, c in enumerate(spec.cases) if c.start == "lco"]
    if lco and spec.start_motions is None:
        raise UserError(f"{spec.origin or 'cases'}: cases[{lco[0]}]: start 'lco' needs start_motions (the file of "
                        f"the flutter-branch motions, written by `taichi-flutter study`)")
    if (spec.start_motions is None) != (spec.start_motions_sha256 is None):
        raise UserError(f"{w('start_motions', spec.start_motions)}: give start_motions with start_motions_sha256")
    if spec.damping_model is not None:
        from taichi_flutter.fem.damping import DAMPING_MODELS

        if spec.damping_model not in DAMPING_MODELS:
            raise UserError(f"{w('damping_model', spec.damping_model)}: unknown damping model (use "
                            f"{', '.join(DAMPING_MODELS)}; docs/explicit-solver.md)")
    if spec.rayleigh_stiffness is not None and spec.rayleigh_stiffness not in RAYLEIGH_STIFFNESS:
        raise UserError(f"{w('rayleigh_stiffness', spec.rayleigh_stiffness)}: use {' or '.join(RAYLEIGH_STIFFNESS)} "
                        f"(the tangent of the Rayleigh stiffness term in large deformation; docs/explicit-solver.md)")
    if spec.layout is not None:
        from taichi_flutter.time.explicit_launch import LAYOUTS

        if spec.layout not in LAYOUTS:
            raise UserError(f"{w('layout', spec.layout)}: unknown kernel layout (use {', '.join(LAYOUTS)}, or leave "
                            f"it out for the solver's choice; docs/explicit-solver.md)")
        if spec.integrator.implicit:
            raise UserError(f"{w('layout', spec.layout)}: the explicit solver's kernel layout; "
                            f"{w('integrator.name')} {spec.integrator.name} has none (leave it out)")
    return spec


def _check_integrator(spec: RunSpec):
    w, ig = spec.where, spec.integrator
    if ig.name not in INTEGRATORS:
        raise UserError(f"{w('integrator.name', ig.name)}: unknown integrator (use {', '.join(INTEGRATORS)})")
    given = {k: getattr(ig, k) for k in ("newmark_gamma", "newmark_beta", "hht_alpha", "rho_inf", "newton",
                                         "predictor") if getattr(ig, k) is not None}
    if not ig.implicit:
        for k, v in given.items():
            raise UserError(f"{w('integrator.' + k, v)}: applies to the implicit integrators only (give "
                            f"{w('integrator.name')} {_SCHEME_OF.get(k, 'newmark|hht|generalized-alpha')})")
        return
    for k, v in given.items():
        if k in _SCHEME_OF and _SCHEME_OF[k] != ig.name:
            raise UserError(f"{w('integrator.' + k, v)}: a parameter of {w('integrator.name')} {_SCHEME_OF[k]}, not "
                            f"of {w('integrator.name')} {ig.name}")
    if ig.newton not in (None, "full", "modified"):
        raise UserError(f"{w('integrator.newton', ig.newton)}: use full or modified")
    if ig.predictor not in (None, "displacement", "auto"):
        raise UserError(f"{w('integrator.predictor', ig.predictor)}: use displacement or auto")
    if spec.dt == "auto":
        raise UserError(f"{w('integrator.name')} {ig.name} needs {w('dt')} VALUE (s): {w('dt')} auto (the default) "
                        f"is the explicit solver's stability rule; an implicit step is chosen for accuracy, e.g. "
                        f"{w('dt')} 0.01")
    if spec.checkpoint_every is not None:
        raise UserError(f"{w('checkpoint_every', spec.checkpoint_every)}: not available with {w('integrator.name')} "
                        f"{ig.name} (implicit runs are not checkpointed; run shorter pieces or use the explicit "
                        f"integrator)")
    if spec.arch != "cpu":
        raise UserError(f"{w('arch', spec.arch)}: {w('integrator.name')} {ig.name} runs on the CPU (SciPy sparse "
                        f"LU); use {w('arch')} cpu or the explicit integrator")
    if ig.name == "newmark":
        gamma = 0.5 if ig.newmark_gamma is None else ig.newmark_gamma
        beta = 0.25 if ig.newmark_beta is None else ig.newmark_beta
        if not (math.isfinite(gamma) and gamma >= 0.5):
            raise UserError(f"{w('integrator.newmark_gamma', float(gamma))}: must be >= 0.5 (below it the scheme "
                            f"amplifies the motion)")
        if not (math.isfinite(beta) and 0.0 < beta <= 1.0):
            raise UserError(f"{w('integrator.newmark_beta', float(beta))}: must be in (0, 1] (unconditionally "
                            f"stable for beta >= (gamma + 1/2)^2 / 4 = {0.25 * (gamma + 0.5) ** 2:g})")
    elif ig.name == "hht":
        a = 0.05 if ig.hht_alpha is None else ig.hht_alpha
        if not (math.isfinite(a) and 0.0 <= a <= 1.0 / 3.0):
            raise UserError(f"{w('integrator.hht_alpha', float(a))}: must be in [0, 1/3] (0: Newmark average "
                            f"acceleration; 1/3 the most numerical damping, rho_inf = 1/2)")
    else:
        r = 0.8 if ig.rho_inf is None else ig.rho_inf
        if not (math.isfinite(r) and 0.0 <= r <= 1.0):
            raise UserError(f"{w('integrator.rho_inf', float(r))}: must be in [0, 1] (1: no numerical damping; 0: "
                            f"asymptotic annihilation)")


# ------------------------------------------------------------------------------------------------------
# reading
# ------------------------------------------------------------------------------------------------------
_TOP = {"spec_version", "model", "model_sha256", "geometry", "dt", "duration", "load_case", "modes", "arch",
        "checkpoint_every", "damping_modes", "damping_model", "layout", "integrator", "wind", "recorders", "cases",
        "start_motions", "start_motions_sha256", "rayleigh_stiffness"}
_BATCH_ONLY = {"geometry", "integrator", "dt", "model", "duration", "load_case", "arch"}
_CASE = {"wind_speed", "damping_ratio", "rayleigh_alpha", "rayleigh_beta", "start", "start_amplitude", "perturbation"}
_PERT = {"mode", "amplitude", "unit", "dof", "node_id", "kind"}
_REC = {"name", "nodes", "dofs", "every_steps", "every_s"}


class _Reader:
    """Typed access to one table of the TOML document, naming ``FILE: a.b = value`` in every error."""

    def __init__(self, path, table: dict, prefix: str, allowed: set, hint: dict | None = None):
        self.path, self.t, self.prefix = path, table, prefix
        if not isinstance(table, dict):
            raise UserError(f"{path}: {prefix.rstrip('.') or 'document'} must be a table")
        for k in table:
            if k not in allowed:
                extra = (hint or {}).get(k, "")
                raise UserError(f"{path}: {prefix}{k}: unknown key (keys: {', '.join(sorted(allowed))}){extra}")

    def name(self, key):
        return f"{self.path}: {self.prefix}{key}"

    def get(self, key, types, default=None, required=False):
        if key not in self.t:
            if required:
                raise UserError(f"{self.name(key)}: missing")
            return default
        v = self.t[key]
        if float in types and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if not isinstance(v, types) or isinstance(v, bool) and bool not in types:
            want = " or ".join(t.__name__ for t in types)
            raise UserError(f"{self.name(key)} = {v!r}: must be a {want}")
        return v


def load_spec(path) -> RunSpec:
    """Read and validate a spec file: unknown keys, types and values (:func:`check_spec`), the model and RF
    files (present, SHA-256 as recorded). Relative paths are relative to the spec file. UserError names
    the file, the field and the value."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise UserError(f"{path}: no such run spec file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read the run spec ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{path}: not valid TOML ({exc})") from None
    top = _Reader(path, doc, "", _TOP)
    version = top.get("spec_version", (int,), required=True)
    if version != SPEC_VERSION:
        raise UserError(f"{top.name('spec_version')} = {version!r}: this version reads spec_version {SPEC_VERSION}")
    base = path.resolve().parent
    model = _file(top, "model", base, top.get("model_sha256", (str,), required=True), "model_sha256")
    dt = top.get("dt", (str, float), "auto")
    if isinstance(dt, str) and dt != "auto":
        raise UserError(f"{top.name('dt')} = {dt!r}: give seconds (a number) or 'auto'")
    damping_modes = top.get("damping_modes", (list,))
    if damping_modes is not None:
        damping_modes = tuple(str(m) for m in damping_modes)
    ig_table = _Reader(path, top.get("integrator", (dict,), {}), "integrator.",
                       {f.name for f in fields(IntegratorSpec)})
    integrator = IntegratorSpec(
        name=ig_table.get("name", (str,), "explicit"),
        **{k: ig_table.get(k, (float,)) for k in ("newmark_gamma", "newmark_beta", "hht_alpha", "rho_inf")},
        newton=ig_table.get("newton", (str,)), predictor=ig_table.get("predictor", (str,)))
    wind = None
    if "wind" in doc:
        wt = _Reader(path, top.get("wind", (dict,)), "wind.", {f.name for f in fields(WindSpec)})
        rf_sha = wt.get("rf_sha256", (str,), required=True)
        unit = wt.get("frozen_amplitude_unit", (str,))
        wind = WindSpec(rf=_file(wt, "rf", base, rf_sha, "rf_sha256"), rf_sha256=rf_sha,
                        air_density=wt.get("air_density", (float,), DEFAULT_AIR_DENSITY),
                        frozen_amplitude=wt.get("frozen_amplitude", (float,)), frozen_amplitude_unit=unit,
                        mean_angle=wt.get("mean_angle", (str,)))
        if (wind.frozen_amplitude is None) != (unit is None) or unit not in (None, "m", "rad"):
            raise UserError(f"{wt.name('frozen_amplitude_unit')} = {unit!r}: give frozen_amplitude (SI) with its "
                            f"unit 'rad' or 'm', or neither")
    recorders = tuple(_recorder(path, k, t) for k, t in enumerate(top.get("recorders", (list,), [])))
    starts = None
    if "start_motions" in doc:
        starts = _file(top, "start_motions", base, top.get("start_motions_sha256", (str,), required=True),
                       "start_motions_sha256")
    cases = top.get("cases", (list,), required=True)
    hint = {k: " (a batch has one geometry, integrator, time step and model: they are batch-level keys, so one "
               "batch cannot mix them; put cases that differ in them in separate spec files)" for k in _BATCH_ONLY}
    table = CaseTable(tuple(_case(path, i, t, hint) for i, t in enumerate(cases)))
    spec = RunSpec(model=model, model_sha256=top.get("model_sha256", (str,)), duration=top.get("duration", (float,), required=True),
                   cases=table, geometry=top.get("geometry", (str,), "large-deformation"), integrator=integrator,
                   dt=dt, load_case=top.get("load_case", (str,)), wind=wind, damping_modes=damping_modes,
                   recorders=recorders, modes=top.get("modes", (int,), DEFAULT_MODES), arch=top.get("arch", (str,), "cpu"),
                   checkpoint_every=top.get("checkpoint_every", (float,)),
                   damping_model=top.get("damping_model", (str,)), layout=top.get("layout", (str,)),
                   rayleigh_stiffness=top.get("rayleigh_stiffness", (str,)),
                   start_motions=starts,
                   start_motions_sha256=top.get("start_motions_sha256", (str,)), origin=str(path))
    return check_spec(spec)


def _file(reader: _Reader, key: str, base: Path, sha: str, sha_key: str) -> str:
    """The absolute path of file field ``key``, checked to exist and to hash to ``sha``."""
    from taichi_flutter.time.results import file_sha256

    given = reader.get(key, (str,), required=True)
    p = Path(given)
    p = p if p.is_absolute() else base / p
    if not p.is_file():
        raise UserError(f"{reader.name(key)} = {given!r}: no such file ({p})")
    actual = file_sha256(p)
    if actual != sha:
        raise UserError(f"{reader.name(sha_key)} = {sha!r}: {p} has SHA-256 {actual} (the file changed since the "
                        f"spec was written: rebuild the spec, or restore the file)")
    return str(p.resolve())


def _recorder(path, k, t) -> RecorderSpec:
    r = _Reader(path, t, f"recorders[{k}].", _REC)
    steps, secs = r.get("every_steps", (int,)), r.get("every_s", (float,))
    if (steps is None) == (secs is None):
        raise UserError(f"{r.name('every_s')}: give one of every_s (seconds) or every_steps (steps)")
    dofs = r.get("dofs", (list,), list(("ux", "uy", "uz", "rx", "ry", "rz")))
    return RecorderSpec(nodes=str(r.get("nodes", (str, int), required=True)), dofs=tuple(str(d) for d in dofs),
                        every=steps if steps is not None else secs, name=r.get("name", (str,), required=True),
                        source=f"recorders[{k}]")


def _case(path, i, t, hint) -> Case:
    r = _Reader(path, t, f"cases[{i}].", _CASE, hint)
    pert = None
    if "perturbation" in t:
        p = _Reader(path, r.get("perturbation", (dict,)), f"cases[{i}].perturbation.", _PERT)
        node = p.get("node_id", (int,))
        pert = Perturbation(mode=str(p.get("mode", (str, int), required=True)),
                            amplitude=p.get("amplitude", (float,), required=True),
                            unit=p.get("unit", (str,), required=True), dof=p.get("dof", (str,)),
                            node_id=node, kind=p.get("kind", (str,), "displacement"))
    undamped = 0.0 if not {"damping_ratio", "rayleigh_alpha", "rayleigh_beta"} & set(t) else None
    return Case(wind_speed=r.get("wind_speed", (float,)), damping_ratio=r.get("damping_ratio", (float,), undamped),
                rayleigh_alpha=r.get("rayleigh_alpha", (float,)), rayleigh_beta=r.get("rayleigh_beta", (float,)),
                perturbation=pert, start=r.get("start", (str,), "perturbation"),
                start_amplitude=r.get("start_amplitude", (float,)))
