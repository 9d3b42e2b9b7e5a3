"""The one builder of :class:`taichi_flutter.time.results.RunResults` for a batch (both integrators; the
layout of ``docs/results-file.md``): the attributes every run has (:func:`common_attrs`), the per-case table
(:func:`case_columns`), the instabilities/failures and the plug-in entries, then the integrator's own part
(:func:`explicit_results`, :func:`implicit_results`)."""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taichi_flutter.runs.batch import Batch

CASE_UNITS = {"wind_speed": "m/s", "damping_ratio": "1", "rayleigh_alpha": "1/s", "rayleigh_beta": "s",
              "perturb_amplitude": "see perturb_amplitude_units (m or rad)", "dt_critical": "s",
              "perturb_mode_number": "1", "perturb_node_id": "1", "start_amplitude": "rad", "steps": "1",
              "ms_per_step": "ms", "newton_iterations_per_step": "1", "factorizations": "1", "step_cuts": "1"}


@dataclass
class CaseFailure:
    """A case that stopped: at ``step`` (time ``time`` s), node index ``node`` (-1: unknown), why."""

    case: int
    step: int
    time: float
    node: int
    reason: str = ""


@dataclass
class DriverResult:
    """What a driver hands back: the results written to ``path``, the checkpoint file (or None) and how many
    checkpoints were written, the warnings to show (one line each), and extra JSON summary keys."""

    results: object
    path: Path
    checkpoint: Path | None = None
    checkpoints_written: int = 0
    warnings: list = field(default_factory=list)
    summary_extra: dict = field(default_factory=dict)
    line: str = ""
    """The closing report line (stdout)."""
    failures: list = field(default_factory=list)
    """:class:`~taichi_flutter.runs.results_builder.CaseFailure` of the cases that stopped (implicit)."""


@dataclass
class Timing:
    """Wall-clock seconds of a run: since the command started (plus earlier pieces of a resumed run) and of
    the integration itself; the steps integrated (all cases) in that time."""

    wall_total: float
    run_wall: float
    case_steps: int
    extra: dict = field(default_factory=dict)


def common_attrs(batch: Batch, complete: bool) -> dict:
    """Root attributes of a results file that do not depend on the integrator."""
    spec, model, book, damp_modes = batch.spec, batch.model, batch.book, batch.damp_modes
    wind = spec.wind
    return {
        "title": f"taichi-flutter run of {model.name}",
        "complete": bool(complete),
        "package": "taichi-flutter", "package_version": batch.version,
        "command": " ".join(sys.argv) if sys.argv else "",
        "options_json": spec.to_dict(),
        "spec_sha256": spec.sha256(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "model_name": model.name, "model_path": str(Path(spec.model).resolve()),
        "model_sha256": spec.model_sha256,
        "geometry": spec.geometry, "load_case": batch.load_case or "",
        "integrator": spec.integrator.name,
        "arch": spec.arch,
        "damping_model": spec.damping_model,
        "rayleigh_stiffness": spec.rayleigh_stiffness or "committed",
        "mean_angle": (wind.mean_angle or "included") if wind else None,
        "rf_path": wind.rf if wind else None,
        "rf_sha256": wind.rf_sha256 if wind else None, "air_density": wind.air_density if wind else None,
        "damping_modes": ",".join(book.describe(j) for j in damp_modes) if damp_modes else None,
        "damping_mode_frequencies_hz": [float(book.res.omega[j] / (2 * np.pi)) for j in damp_modes]
        if damp_modes else None,
    }


def case_columns(batch: Batch) -> dict:
    """The per-case table (``/cases``) of the batch's cases and their resolved perturbations."""
    cases, pert = batch.spec.cases, batch.perturbations
    out = {
        "wind_speed": batch.speeds(),
        "damping_ratio": np.array([np.nan if c.damping_ratio is None else c.damping_ratio for c in cases], dtype=float),
        "rayleigh_alpha": np.asarray(batch.alpha, dtype=float), "rayleigh_beta": np.asarray(batch.beta, dtype=float),
        "perturbation": np.array([p.description if p else "none" for p in pert], dtype=object),
        "perturb_mode": np.array([p.label if p else "" for p in pert], dtype=object),
        "perturb_mode_number": np.array([p.mode + 1 if p else 0 for p in pert], dtype=np.int64),
        "perturb_amplitude": np.array([p.amplitude if p else 0.0 for p in pert], dtype=float),
        "perturb_amplitude_units": np.array([p.unit if p else "" for p in pert], dtype=object),
        "perturb_dof": np.array([p.dof if p else "" for p in pert], dtype=object),
        "perturb_node_id": np.array([p.node_id if p else -1 for p in pert], dtype=np.int64),
        "perturb_kind": np.array([p.kind if p else "" for p in pert], dtype=object),
    }
    if any(c.start != "perturbation" or c.start_amplitude is not None for c in cases):
        out["start"] = np.array([c.start for c in cases], dtype=object)
        out["start_amplitude"] = np.array([np.nan if c.start_amplitude is None else c.start_amplitude for c in cases])
    return out


def failures_table(batch: Batch, failures: list) -> dict:
    """``/instabilities`` of a list of :class:`CaseFailure`."""
    ids = batch.model.node_ids
    return {"case": [f.case for f in failures], "step": [f.step for f in failures], "time": [f.time for f in failures],
            "node_id": [int(ids[f.node]) if f.node >= 0 else -1 for f in failures],
            "node_index": [f.node for f in failures]}


def recorder_data(rec, model, t=None, data=None, earlier=None):
    """The :class:`~taichi_flutter.time.results.RecorderData` of solver recorder ``rec``: its own history, or
    the samples ``t`` (T,), ``data`` (C, T, K) given; ``earlier`` (a RecorderData of the part before a
    resume) goes first."""
    from dataclasses import replace

    from taichi_flutter.time.results import RecorderData

    rd = RecorderData.from_recorder(rec, model)
    if t is not None:
        rd = replace(rd, t=np.asarray(t), data=np.asarray(data))
    if earlier is not None:
        rd = replace(rd, t=np.concatenate([earlier.t, rd.t]), data=np.concatenate([earlier.data, rd.data], axis=1))
    return rd


def _build(batch: Batch, attrs: dict, cases: dict, recorders: dict, failures: list, plugins: list):
    from taichi_flutter.time.results import RunResults

    model = batch.model
    units = {k: v for k, v in CASE_UNITS.items() if k in cases}
    return RunResults(attrs=attrs, cases=cases, recorders=recorders, instabilities=failures_table(batch, failures),
                      plugins=plugins, case_units=units, node_ids=model.node_ids.astype(np.int64),
                      coords=model.coords.copy())


def explicit_results(batch: Batch, solver, recorders, dt: float, n_steps: int, sb, timing: Timing,
                     resumed_from: float | None, complete: bool, earlier: dict | None = None):
    """The results of an explicit batch at the solver's current step (also a checkpoint's partial results);
    ``earlier``: the recorders' RecorderData before a resume (by name)."""
    C = solver.n_cases
    ins = solver.instabilities(dt)
    attrs = common_attrs(batch, complete)
    attrs.update({
        "dt": float(dt), "dt_limit": float(sb.dt_limit), "dt_safety": float(dt / sb.dt_limit),
        "omega_max_bound": float(sb.omega_max), "omega_max_bound_where": sb.which,
        "duration": float(n_steps * dt), "n_steps": int(n_steps), "n_cases": int(C),
        "step": int(solver.step), "time": float(solver.time),
        "lanes": int(solver.lanes), "layout": solver.layout, "threads": int(solver.threads),
        "wall_s_total": float(timing.wall_total), "run_wall_s": float(timing.run_wall),
        "case_steps_per_s": float(timing.case_steps / max(timing.run_wall, 1e-12)) if timing.case_steps else 0.0,
        "compile_s": float(solver.info.get("compile_s", 0.0)),
        "initial_residual": float(solver.info.get("initial_residual", 0.0)),
        "equilibrated": bool(solver.info.get("equilibrated", False)),
        "memory_device_bytes": int(sum(v for k, v in solver.memory_bytes(0).items() if not k.endswith("_history"))),
        "resumed_from_time": resumed_from,
        "damping_model": solver.damping_model,  # the model the solver ran (the spec may leave it to the default)
    })
    attrs.update(timing.extra)
    cases = case_columns(batch)
    cases["rayleigh_alpha"] = np.asarray(solver.alpha, dtype=float)
    cases["rayleigh_beta"] = np.asarray(solver.beta, dtype=float)
    cases["dt_critical"] = np.asarray(sb.dt_critical, dtype=float)
    failures = [CaseFailure(i.case, i.step, i.t, i.node) for i in ins]
    plugins = []
    for pl in solver.plugins:
        entry = {"name": type(pl).__name__, "report": pl.report()}
        if hasattr(pl, "tracked_amplitude"):
            entry["tracked_amplitude"] = np.asarray(pl.tracked_amplitude())
            entry["deck_node_id"] = batch.model.node_ids[pl.nodes].astype(np.int64)
            entry["units"] = {"tracked_amplitude": "rad (torsion) or m"}
            if solver.energy_every:  # the solver's energy account of the run (these forces' work in it)
                t_e, e = solver.energy_history()
                entry["energy_account_t"] = t_e
                entry["energy_account"] = e
                entry["units"].update({"energy_account_t": "s", "energy_account": "J"})
        plugins.append(entry)
    recs = {r.name: recorder_data(r, batch.model, earlier=(earlier or {}).get(r.name)) for r in recorders}
    return _build(batch, attrs, cases, recs, failures, plugins)


def implicit_results(batch: Batch, outcomes: list, recorders, dt: float, n_steps: int, processes: int,
                     timing: Timing, plugin: dict | None):
    """The results of an implicit batch: ``outcomes`` are the per-case
    :class:`~taichi_flutter.runs.implicit_driver.CaseOutcome` (a failed case has ``failure``)."""
    spec = batch.spec
    attrs = common_attrs(batch, True)
    attrs.update(spec.integrator.parameters())
    attrs.update({
        "dt": dt, "duration": float(n_steps * dt), "n_steps": n_steps, "n_cases": batch.n_cases, "step": n_steps,
        "time": float(n_steps * dt), "processes": processes,
        "wall_s_total": float(timing.wall_total), "run_wall_s": float(timing.run_wall),
        "case_steps_per_s": float(timing.case_steps / max(timing.run_wall, 1e-12)),
        "case_setup_s": float(sum(o.build_s for o in outcomes)),
        "ms_per_step": float(np.mean([o.ms_per_step for o in outcomes])),
        "newton_iterations_per_step": float(np.mean([o.newton_iterations_per_step for o in outcomes])),
    })
    attrs.update(timing.extra)
    cases = case_columns(batch)
    cases.update({
        "steps": np.array([o.steps for o in outcomes], dtype=np.int64),
        "ms_per_step": np.array([o.ms_per_step for o in outcomes]),
        "newton_iterations_per_step": np.array([o.newton_iterations_per_step for o in outcomes]),
        "factorizations": np.array([o.factorizations for o in outcomes], dtype=np.int64),
        "step_cuts": np.array([o.step_cuts for o in outcomes], dtype=np.int64),
        "failure": np.array([o.failure.reason if o.failure else "" for o in outcomes], dtype=object),
    })
    failures = [o.failure for o in outcomes if o.failure]
    recs = {}
    for r, rec in enumerate(recorders):
        t = np.arange(n_steps // rec.every + 1) * rec.every * dt
        recs[rec.name] = recorder_data(rec, batch.model, t, np.stack([o.recorders[r] for o in outcomes]))
    return _build(batch, attrs, cases, recs, failures, [plugin] if plugin else [])
