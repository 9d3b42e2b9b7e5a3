"""The implicit driver: every case of a batch integrated by its own
:class:`~taichi_flutter.time.implicit.ImplicitSolver` (``docs/implicit-solver.md``), the cases in parallel
through an :class:`~taichi_flutter.runs.executor.Executor` (default: fresh local processes).

Decisions:

* **The parent resolves everything, the workers only integrate.** Mode shapes, Rayleigh coefficients,
  recorder channels and tracker starts are computed once here (:func:`taichi_flutter.runs.batch.prepare`)
  and handed to every case as arrays (a :class:`CaseJob`), so a case's initial state does not depend on a
  modal analysis repeated in its process: a case gives the same result in the pool as alone.
* **Failures are per case.** A step whose Newton iteration fails after the solver's step cuts
  (``ConvergenceError``, a singular Newton matrix) or a state that leaves the bounds
  (:func:`taichi_flutter.runs.batch.state_bounds`) stops that case: it is reported (case, time, step, the
  node of the largest residual entry) in ``/instabilities``, ``/cases/failure`` and the JSON; its
  recorder samples after the failure are NaN; the other cases go on. A case whose process raised
  (anything else) is reported the same way, at step 0.
* **Recorded values**: displacements and rotation vectors as the explicit recorders (from the reference
  geometry, ``log R``); velocities are those of the sample's step (the explicit ones are half a step
  earlier: central differences).
* No checkpoints, no resume, no CUDA (:func:`taichi_flutter.runs.spec.check_spec` refuses them).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taichi_flutter.errors import UserError
from taichi_flutter.runs.batch import Batch, n_steps_of, state_bounds
from taichi_flutter.runs.executor import CaseFailed, Executor, LocalExecutor
from taichi_flutter.runs.recorders import check_history_fits, make_recorder
from taichi_flutter.runs.results_builder import CaseFailure, DriverResult, Timing, implicit_results


@dataclass(frozen=True)
class WindJob:
    rf: str
    speed: float
    rho: float
    frozen: float | None
    tracker0: float


@dataclass(frozen=True)
class CaseJob:
    """Everything one case's process needs (picklable)."""

    case: int
    model: str
    geometry: str
    dt: float
    n_steps: int
    scheme: object
    newton: str
    predictor: str
    load_case: str | None
    rayleigh: tuple
    displacement: np.ndarray | None
    velocity: np.ndarray | None
    recorders: tuple          # (nodes, codes, every) per recorder
    bound: float
    omega_bound: float
    wind: WindJob | None
    rayleigh_stiffness: str = "committed"


@dataclass
class CaseOutcome:
    """One case's result: recorder samples (NaN after a failure), the failure or None, counters."""

    recorders: list
    failure: CaseFailure | None
    steps: int
    wall_s: float
    build_s: float
    ms_per_step: float
    newton_iterations_per_step: float
    factorizations: int
    step_cuts: int
    timing_s: dict = field(default_factory=dict)
    hook: dict | None = None


def _out_of_bounds(solver, ds, bound, omega_bound):
    """Index of the first node whose state is non-finite or beyond the bounds, or None."""
    n = solver.model.n_nodes
    u = ds.state.u if ds.state is not None else (solver.T0 @ ds.q).reshape(n, 6)[:, :3]
    vel = solver.nodal_motion(ds, np.arange(n))[0]
    bad = (~np.isfinite(u).all(axis=1) | (np.abs(u).max(axis=1) > bound) | ~np.isfinite(vel).all(axis=1)
           | ((vel[:, 3:] ** 2).sum(axis=1) > omega_bound ** 2))
    idx = np.flatnonzero(bad)
    return int(idx[0]) if len(idx) else None


def _failure_node(system, exc) -> int:
    """Node of the largest entry of the failed step's residual (-1: unknown)."""
    r = getattr(exc, "residual", None)
    if r is None or np.size(r) != system.dofs.n_free:
        return -1
    mag = np.abs(np.asarray(r, dtype=float))
    mag[~np.isfinite(mag)] = np.inf
    return int(np.argmax(system.dofs.expand(mag).max(axis=1)))


def run_case(job: CaseJob) -> CaseOutcome:
    """Build and integrate one case (module level: the executor pickles it by name)."""
    from taichi_flutter import backend

    backend.init("cpu")
    from taichi_flutter.fem.state import StructuralState
    from taichi_flutter.fem.system import StructuralSystem
    from taichi_flutter.model import load_model
    from taichi_flutter.runs.executor import report
    from taichi_flutter.time.implicit import ImplicitSolver

    t0 = time.perf_counter()
    model = load_model(job.model)
    system = StructuralSystem(model)
    state0 = StructuralState.initial(model)
    system.dofs.place_slaves(state0)
    hook = None
    w = job.wind
    if w is not None:
        from taichi_flutter.aero.rational_function import load_rf_toml
        from taichi_flutter.time.self_excited_implicit import ImplicitSelfExcited

        hook = ImplicitSelfExcited(model, load_rf_toml(w.rf), w.speed, frozen_amplitude=w.frozen, rho=w.rho,
                                   group="deck", initial_amplitude=w.tracker0, reference_u=state0.u)
    solver = ImplicitSolver(system, job.dt, job.scheme, geometry=job.geometry, dead_load=job.load_case,
                            state0=state0, rayleigh=job.rayleigh, external=hook, newton=job.newton,
                            rayleigh_stiffness=job.rayleigh_stiffness,
                            predictor=job.predictor)
    ds = solver.initial(displacement=job.displacement, velocity=job.velocity)
    n, dt = int(job.n_steps), float(job.dt)
    recs = job.recorders
    data = [np.full((n // every + 1, len(nodes)), np.nan) for nodes, _, every in recs]

    def sample(d, k):
        for r, (nodes, codes, every) in enumerate(recs):
            if k % every:
                continue
            x = solver.nodal_displacements(d, nodes)
            if np.any(codes >= 6):
                x = np.concatenate([x, solver.nodal_motion(d, nodes)[0]], axis=1)
            data[r][k // every] = x[np.arange(len(nodes)), codes]

    sample(ds, 0)
    build_s = time.perf_counter() - t0
    iters = cuts = 0
    failure = None
    every_report = max(1, n // 200)
    k = 0
    t1 = time.perf_counter()
    while k < n:
        try:
            ds, info = solver.step(ds)
        except (RuntimeError, ArithmeticError, np.linalg.LinAlgError) as exc:
            failure = CaseFailure(job.case, k + 1, (k + 1) * dt, _failure_node(system, exc),
                                  f"Newton iteration failed: {exc}")
            break
        k += 1
        iters += info["iterations"]
        cuts += info["cuts"]
        bad = _out_of_bounds(solver, ds, job.bound, job.omega_bound)
        if bad is not None:
            failure = CaseFailure(job.case, k, k * dt, bad, f"state left the bounds (non-finite, |u| > "
                                                              f"{job.bound:g} m or |w| > {job.omega_bound:g} rad/s)")
            break
        sample(ds, k)
        if k % every_report == 0:
            report(k / n)
    wall = time.perf_counter() - t1
    out = CaseOutcome(recorders=data, failure=failure, steps=k, wall_s=wall, build_s=build_s,
                      ms_per_step=1e3 * wall / max(k, 1), newton_iterations_per_step=iters / max(k, 1),
                      factorizations=int(solver.factorizations), step_cuts=int(cuts),
                      timing_s={key: float(v) for key, v in solver.timing.items()})
    if hook is not None:
        below, above = hook.range_counts()
        cfg = hook.config
        out.hook = {"tracked_amplitude": hook.tracked_amplitude(), "below": below, "above": above, "B": cfg.B,
                    "n_states": int(cfg.td.n_states), "levels": [float(cfg.td.amplitudes[0]),
                                                                 float(cfg.td.amplitudes[-1])],
                    "added_mass_ratio": cfg.added_mass_ratio, "amp_motion": int(cfg.amp_motion),
                    "nodes": np.asarray(hook.nodes, dtype=np.int64)}
    return out


def case_jobs(batch: Batch, dt: float, n_steps: int, recorders) -> list[CaseJob]:
    """One picklable job per case: everything a worker needs, resolved here."""
    spec = batch.spec
    ig = spec.integrator
    bound, omega_bound = state_bounds(batch.model)
    recs = tuple((np.array([nd for nd, _ in r.channels], dtype=np.int64), np.array([c for _, c in r.channels]),
                  r.every) for r in recorders)
    speeds, tracker = batch.speeds(), batch.tracker_start()
    jobs = []
    for c, p in enumerate(batch.perturbations):
        disp, vel = p.initial_motion(batch.book) if p is not None else (None, None)
        wind = None
        if spec.wind is not None:
            wind = WindJob(spec.wind.rf, float(speeds[c]), float(spec.wind.air_density), spec.wind.frozen_amplitude,
                           float(tracker[c]))
        jobs.append(CaseJob(case=c, model=str(Path(spec.model).resolve()), geometry=spec.geometry, dt=dt,
                            n_steps=n_steps, scheme=ig.scheme(), newton=ig.newton or "full",
                            predictor=ig.predictor or "displacement", load_case=batch.load_case,
                            rayleigh=(float(batch.alpha[c]), float(batch.beta[c])), displacement=disp, velocity=vel,
                            recorders=recs, bound=bound, omega_bound=omega_bound, wind=wind,
                            rayleigh_stiffness=spec.rayleigh_stiffness or "committed"))
    return jobs


def _failed_outcome(job: CaseJob, f: CaseFailed) -> CaseOutcome:
    """A case whose process raised: no samples after the start (NaN), failure at step 0."""
    data = [np.full((job.n_steps // every + 1, len(nodes)), np.nan) for nodes, _, every in job.recorders]
    return CaseOutcome(recorders=data, failure=CaseFailure(job.case, 0, 0.0, -1, f"the case's process failed: "
                                                                                   f"{f.error}"),
                       steps=0, wall_s=0.0, build_s=0.0, ms_per_step=0.0, newton_iterations_per_step=0.0,
                       factorizations=0, step_cuts=0)


def _plugin_entry(batch: Batch, outcomes: list):
    """The results file's plug-in entry of the per-case RF hooks (the explicit plug-in's report keys) and the
    warnings of cases above the top RF level."""
    model, wd = batch.model, batch.spec.wind
    hooks = [o.hook for o in outcomes if o.hook is not None]
    if not hooks:
        return None, []
    h0 = hooks[0]
    n_deck = len(h0["nodes"])
    nan = {"tracked_amplitude": np.full(n_deck, np.nan), "below": np.zeros(n_deck, int), "above": np.zeros(n_deck, int)}
    per = [o.hook or nan for o in outcomes]
    amp = np.stack([h["tracked_amplitude"] for h in per])
    speeds = batch.speeds()
    report = {"rf": wd.rf, "rho": float(wd.air_density), "B": h0["B"], "deck_nodes": n_deck,
              "lag_states_per_node": h0["n_states"], "amplitude_levels": h0["levels"],
              "added_mass_ratio_max": h0["added_mass_ratio"],
              "cases": [{"speed": float(speeds[c]), "frozen_amplitude": wd.frozen_amplitude,
                         "tracked_amplitude_max": float(np.max(h["tracked_amplitude"])),
                         "steps_below_range_max": int(h["below"].max()),
                         "steps_above_range_max": int(h["above"].max())} for c, h in enumerate(per)]}
    warnings = []
    top = h0["levels"][1]
    shown, unit = (np.rad2deg(top), "deg") if h0["amp_motion"] == 2 else (top, "m")
    for c, (entry, h) in enumerate(zip(report["cases"], per)):
        steps = entry["steps_above_range_max"]
        if steps:
            node = int(model.node_ids[h0["nodes"][int(np.argmax(h["above"]))]])
            warnings.append(f"case {c} (U = {entry['speed']:g} m/s): {steps} steps above the top RF level "
                            f"{shown:.4g} {unit} at deck node {node} (level held: FD table extrapolated)")
    return {"name": "ImplicitSelfExcited", "report": report, "tracked_amplitude": amp,
            "deck_node_id": model.node_ids[h0["nodes"]].astype(np.int64),
            "units": {"tracked_amplitude": "rad (torsion) or m"}}, warnings


def run_implicit(batch: Batch, out, *, executor: Executor | None = None, log=None, progress: bool = True,
                 t_wall0: float | None = None, guard=None) -> DriverResult:
    """Integrate every case of ``batch`` through ``executor`` and write the results file ``out``. ``guard``: the
    :class:`~taichi_flutter.io.output_guard.RunGuard` of the command (default: one of ``out`` alone), as
    :func:`taichi_flutter.runs.explicit_driver.run_explicit`'s (no checkpoints: not resumable)."""
    from taichi_flutter.io.output_guard import guarded

    t_wall0 = time.perf_counter() if t_wall0 is None else t_wall0
    with guarded(guard, out, resume_hint=None) as guard:
        return _run_implicit(batch, out, executor, log, progress, t_wall0, guard)


def _run_implicit(batch: Batch, out, executor, log, progress, t_wall0, guard) -> DriverResult:
    from taichi_flutter.time.results import write_results

    guard.remove_stale_tmp(out)
    log = log or (lambda msg: None)
    spec, model = batch.spec, batch.model
    lco = [i for i, c in enumerate(spec.cases) if c.start == "lco"]
    if lco:
        raise UserError(f"{spec.origin or 'cases'}: cases[{lco[0]}]: start 'lco' is an explicit-driver start (the "
                        f"study's); the implicit integrators start from a perturbation")
    if spec.damping_model is not None:
        raise UserError(f"{spec.where('damping_model', spec.damping_model)}: not available with "
                        f"{spec.where('integrator.name')} {spec.integrator.name} (Rayleigh damping only)")
    if spec.wind is not None and spec.wind.mean_angle not in (None, "included"):
        raise UserError(f"{spec.where('wind.mean_angle', spec.wind.mean_angle)}: not available with "
                        f"{spec.where('integrator.name')} {spec.integrator.name} (the explicit integrator's "
                        f"sensitivity option)")
    executor = executor or LocalExecutor(progress=progress)
    dt = float(spec.dt)
    n_steps = n_steps_of(spec, dt)
    recorders = [make_recorder(s, model, dt, batch.system.dofs.master_of, spec.where_recorder(s, k))
                 for k, s in enumerate(batch.recorder_specs)]
    jobs = case_jobs(batch, dt, n_steps, recorders)
    C = len(jobs)
    check_history_fits(guard, recorders, C, n_steps, out, spec)
    workers = min(C, executor.workers)
    scheme = spec.integrator.scheme()
    log(f"{model.name}: {C} cases, {spec.geometry}, {scheme.name}, dt = {dt:.6g} s, {n_steps} steps to "
        f"t = {n_steps * dt:.6g} s, {workers} process{'es' if workers > 1 else ''}")
    run_t0 = time.perf_counter()
    raw = executor.map_cases(run_case, jobs, label="run")
    run_wall = time.perf_counter() - run_t0
    outcomes = [_failed_outcome(j, r) if isinstance(r, CaseFailed) else r for j, r in zip(jobs, raw)]
    plugin, warnings = _plugin_entry(batch, outcomes) if spec.wind is not None else (None, [])
    timing = Timing(time.perf_counter() - t_wall0, run_wall, sum(o.steps for o in outcomes))
    res = implicit_results(batch, outcomes, recorders, dt, n_steps, workers, timing, plugin)
    with guard.writing(out, "results"):
        write_results(out, res)
    fails = [o.failure for o in outcomes if o.failure]
    ids = model.node_ids
    for f in fails:
        node = int(ids[f.node]) if f.node >= 0 else -1
        warnings.append(f"case {f.case}: stopped at t = {f.time:.6g} s (step {f.step}), node {node}: {f.reason}")
    a = res.attrs
    line = (f"{model.name}: {C} cases x {n_steps} steps ({scheme.name}) in {run_wall:.2f} s "
            f"({a['ms_per_step']:.3g} ms/step, {a['newton_iterations_per_step']:.2f} Newton corrections/step); "
            f"{len(fails)} failed; results {out}")
    extra = {key: a[key] for key in ("scheme", "ms_per_step", "newton_iterations_per_step", "processes",
                                     "case_setup_s")}
    extra["scheme_parameters"] = {k: v for k, v in spec.integrator.parameters().items()
                                  if k not in ("integrator", "scheme")}
    return DriverResult(res, Path(out), None, 0, warnings, extra, line=line, failures=fails)
