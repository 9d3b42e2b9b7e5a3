"""The explicit driver: every case of a batch as a SIMD lane of one
:class:`~taichi_flutter.time.explicit.ExplicitSolver` (one process, one compile), with checkpoints every
``spec.checkpoint_every`` s of simulated time to ``RESULTS.ckpt.h5`` and ``resume`` from them (the same
spec; a longer ``duration`` extends a finished run). A case that leaves the state bounds is stopped by
the solver (its lane freezes) and reported in ``/instabilities``; the other cases go on."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from taichi_flutter.errors import UserError
from taichi_flutter.runs.batch import Batch, n_steps_of, stability_of, state_bounds
from taichi_flutter.runs.recorders import check_history_fits, deck_nodes, make_recorder
from taichi_flutter.runs.results_builder import DriverResult, Timing, explicit_results


def checkpoint_path(out) -> Path:
    """RESULTS.h5 -> RESULTS.ckpt.h5 (another suffix: RESULTS.x.ckpt.h5)."""
    out = Path(out)
    return out.with_name(out.name + ".ckpt.h5") if out.suffix != ".h5" else out.with_suffix(".ckpt.h5")


def require_checkpoint(out) -> Path:
    """The checkpoint file of results file ``out``; UserError when there is none."""
    path = checkpoint_path(out)
    if not path.is_file():
        raise UserError(f"--resume: no checkpoint file {path} (written by --checkpoint-every)")
    return path


def checkpoint_spec_sha256(out) -> str | None:
    """The spec hash of the checkpoint of results file ``out`` (None: no readable checkpoint)."""
    from taichi_flutter.time.results import read_checkpoint

    path = checkpoint_path(out)
    if not path.is_file():
        return None
    try:
        return read_checkpoint(path)[0].attrs.get("spec_sha256")
    except Exception:  # noqa: BLE001 - an unreadable checkpoint is no checkpoint
        return None


def time_step(batch: Batch):
    """(dt, stability bound) of the batch: ``dt='auto'`` is the bound's ``dt_auto``; a given step above the
    critical one is refused (UserError naming the field)."""
    from taichi_flutter.time.explicit_stability import SAFETY

    spec = batch.spec
    sb = stability_of(batch.system, batch.initial, spec.geometry, batch.f_dead, batch.alpha, batch.beta,
                      spec.damping_model, batch.damping_frequencies)
    if spec.dt == "auto":
        return sb.dt_auto, sb
    if spec.dt > sb.dt_limit:
        c = int(np.argmin(sb.dt_critical))
        raise UserError(f"{spec.where('dt', spec.dt)}: above the critical time step {sb.dt_limit:.6g} s of central "
                        f"differences (omega_max <= {sb.omega_max:.6g} rad/s, {sb.which}, damping ratio "
                        f"{sb.xi[c]:.3g} at omega_max in case {c}); use {spec.setting('dt', SAFETY * sb.dt_limit)} "
                        f"or less, or {spec.setting('dt', 'auto')}")
    return float(spec.dt), sb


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


def _wind_plugin(batch: Batch):
    from taichi_flutter.time.self_excited import SelfExcitedForces

    wd = batch.spec.wind
    try:
        return SelfExcitedForces(batch.model, batch.rf, batch.speeds(), rho=wd.air_density, group="deck",
                                 frozen_amplitude=wd.frozen_amplitude, initial_amplitude=batch.tracker_start(),
                                 reference_u=batch.initial.u, mean_angle=wd.mean_angle or "included")
    except ValueError as exc:
        raise UserError(f"{batch.spec.where('wind.rf', wd.rf)}: {exc}") from None


def _lco_start(spec):
    """The start hook of the cases with ``start = "lco"``: their flutter-branch motions from the spec's
    ``start_motions`` file, the self-excited forces' lag states steady for them (None: no such case)."""
    lco = [i for i, c in enumerate(spec.cases) if c.start == "lco"]
    if not lco:
        return None
    from taichi_flutter.runs.starts import read_start_motions
    from taichi_flutter.time.flutter_start import explicit_start

    motions = read_start_motions(spec.start_motions, len(spec.cases), lco,
                                 spec.where("start_motions", spec.start_motions))

    def start(solver, plugins, state):
        return explicit_start(solver, plugins[0] if plugins else None, motions, base=state)

    return start


def initial_state(batch: Batch, solver):
    """The batch's initial states: the model's initial state plus each case's perturbation."""
    state = solver.initial_state()
    C = batch.n_cases
    groups: dict = {}
    for c, p in enumerate(batch.perturbations):
        if p is not None:
            groups.setdefault(p, []).append(c)
    for p, members in groups.items():
        amp = np.zeros(C)
        amp[members] = p.amplitude
        st = solver.initial_state(mode=p.mode, amplitude=amp, kind=p.kind, mode_dof=p.mode_dof, modes=batch.book.res)
        for arr, src in ((state.u, st.u), (state.R, st.R), (state.v, st.v), (state.omega, st.omega)):
            arr[members] = src[members]
    return state


def run_explicit(batch: Batch, out, *, resume: bool = False, log=None, progress: bool = True,
                 t_wall0: float | None = None, start=None, on_progress=None, attrs: dict | None = None,
                 guard=None, extra_plugins: tuple = ()) -> DriverResult:
    """Integrate ``batch`` and write its results file ``out`` (atomically); checkpoints to
    :func:`checkpoint_path` when the spec asks for them.

    log : callable(str) for the report lines (default: none); progress : the progress line on a terminal
    start : callable(solver, plugins, state) -> ExplicitState: the initial state of a fresh run after the
        perturbations (default: the flutter-branch motions of the cases with ``start = "lco"`` from the
        spec's ``start_motions``); not called on resume
    on_progress : callable(steps_done, n_steps) after every kernel launch (instead of the progress line)
    attrs : extra root attributes of the results file (e.g. a title)
    guard : the :class:`~taichi_flutter.io.output_guard.RunGuard` of the command that writes ``out`` (default:
        one of ``out`` alone, held for the run): stale ``.tmp`` files removed, the recorder histories checked
        against memory and disk before compiling, the writes guarded, the time reached and the last checkpoint
        kept for the interruption message
    extra_plugins : nodal-force plugins applied after the spec's self-excited forces (e.g. a per-case
        :func:`~taichi_flutter.time.static_wind.static_wind_load`); not part of the spec, so a results file
        or checkpoint does not record them: the caller keeps track of what it added"""
    from taichi_flutter.io.output_guard import guarded

    t_wall0 = time.perf_counter() if t_wall0 is None else t_wall0
    with guarded(guard, out) as guard:
        return _run_explicit(batch, out, resume=resume, log=log, progress=progress, t_wall0=t_wall0,
                             hooks=_Hooks(start, on_progress, dict(attrs or {}), guard, tuple(extra_plugins)))


def _run_explicit(batch: Batch, out, *, resume, log, progress, t_wall0, hooks) -> DriverResult:
    from taichi_flutter.time import results as results_io
    from taichi_flutter.time.explicit import ExplicitSolver

    guard = hooks.guard
    log = log or (lambda msg: None)
    spec, model, system = batch.spec, batch.model, batch.system
    out, ckpt_path = Path(out), checkpoint_path(out)
    guard.remove_stale_tmp(out)
    guard.remove_stale_tmp(ckpt_path)
    if resume:
        require_checkpoint(out)
    if hooks.start is None:
        hooks.start = _lco_start(spec)
    C = batch.n_cases
    alpha, beta = batch.alpha, batch.beta
    dt, sb = time_step(batch)  # before compiling: a refused dt fails fast
    n_steps = n_steps_of(spec, dt)
    specs = batch.recorder_specs
    wind_nodes = deck_nodes(model) if spec.wind is not None else None  # where the self-excited forces act
    recorders = [make_recorder(s, model, dt, system.dofs.master_of, spec.where_recorder(s, k), wind_nodes)
                 for k, s in enumerate(specs)]
    check_history_fits(guard, recorders, C, n_steps, out, spec)
    plugins = ([_wind_plugin(batch)] if spec.wind is not None else []) + list(hooks.extra_plugins)
    config = {
        "model_sha256": spec.model_sha256, "geometry": spec.geometry, "dt": dt, "n_cases": C,
        "load_case": batch.load_case, "alpha": alpha.tolist(), "beta": beta.tolist(),
        "speeds": [c.wind_speed for c in spec.cases],
        "perturbations": [p.description if p else "none" for p in batch.perturbations],
        "recorders": [[r.name, [list(c) for c in r.channels], r.every] for r in recorders],
        "rf_sha256": spec.wind.rf_sha256 if spec.wind else None, "rho": spec.wind.air_density if spec.wind else None,
        "frozen_amplitude": spec.wind.frozen_amplitude if spec.wind else None,
        "damping_model": spec.damping_model,
        "mean_angle": spec.wind.mean_angle if spec.wind else None, "rayleigh_stiffness": spec.rayleigh_stiffness,
    }
    wall_before, resumed_from, prev = 0.0, None, None
    if resume:
        prev, ckpt, prev_config = results_io.read_checkpoint(ckpt_path)
        diff = _config_diff(config, prev_config)
        if diff:
            raise UserError(f"--resume: {ckpt_path} was written with other options or another model file "
                            f"(differs: {', '.join(diff)}); rerun without --resume or with the same options")
        # the checkpoint's own numbers (the modal frequencies behind alpha and beta vary with round-off)
        config = prev_config
        alpha, beta, dt = np.array(config["alpha"]), np.array(config["beta"]), float(config["dt"])
        n_steps = n_steps_of(spec, dt)
        if int(ckpt["state"].step) > n_steps:
            raise UserError(f"--resume: the checkpoint is at t = {ckpt['state'].t:.6g} s, beyond "
                            f"{spec.where('duration', spec.duration)}: give a duration of at least that")
        wall_before = float(prev.attrs.get("wall_s_total", 0.0))
        resumed_from = float(ckpt["state"].t)
        guard.checkpointed(ckpt_path, resumed_from)

    bound, omega_bound = state_bounds(model)
    extra = {} if spec.damping_model is None else {"damping_model": spec.damping_model}
    if spec.layout is not None:
        extra["layout"] = spec.layout
    if spec.rayleigh_stiffness is not None:
        extra["rayleigh_stiffness"] = spec.rayleigh_stiffness
    step_every = [r.every for r in recorders if r.step_channels]
    if step_every:  # the applied forces are recorded: the energy account at their rate (docs/results-file.md)
        extra["energy_every"] = min(step_every)
    try:
        solver = ExplicitSolver(system, C, spec.geometry, load_case=batch.load_case, rayleigh=(alpha, beta),
                                damping_frequencies=batch.damping_frequencies,
                                plugins=plugins, recorders=recorders, initial=batch.initial, arch=spec.arch,
                                bound=bound, omega_bound=omega_bound, **extra)
    except ValueError as exc:
        raise UserError(str(exc)) from None
    try:
        return _integrate(batch, solver, recorders, plugins, dt, n_steps, sb, config, out, ckpt_path, prev,
                          ckpt if prev is not None else None, wall_before, resumed_from, t_wall0, log, progress, hooks)
    finally:
        solver.close()


@dataclass
class _Hooks:
    start: object
    on_progress: object
    attrs: dict
    guard: object
    extra_plugins: tuple = ()


def _integrate(batch, solver, recorders, plugins, dt, n_steps, sb, config, out, ckpt_path, prev, ckpt, wall_before,
               resumed_from, t_wall0, log, progress, hooks) -> DriverResult:
    from taichi_flutter.time import results as results_io
    from taichi_flutter.time.progress import RunProgress

    spec, C = batch.spec, batch.n_cases
    state = initial_state(batch, solver)
    if hooks.start is not None and prev is None:
        state = hooks.start(solver, plugins, state)
    solver.set_state(state)
    if prev is not None:
        solver.restore(ckpt)
        log(f"resuming from {ckpt_path} at t = {resumed_from:.6g} s (step {int(ckpt['state'].step)})")

    step0 = solver.step if prev is not None else 0
    remaining = n_steps - step0
    log(f"{batch.model.name}: {C} cases, {spec.geometry}, dt = {dt:.6g} s (limit {sb.dt_limit:.6g} s), "
        f"{n_steps} steps to t = {n_steps * dt:.6g} s" + (f", {remaining} to go" if prev is not None else ""))
    memory = solver.memory_report(remaining)
    log(memory)
    hooks.attrs.setdefault("memory_report", memory)
    bar = RunProgress(n_steps, C, step0=step0, enabled=progress and hooks.on_progress is None, label="run")
    chunk = None
    ck_steps = max(1, int(round(spec.checkpoint_every / dt))) if spec.checkpoint_every else None
    if ck_steps:  # checkpoints fall between kernel launches: align the launches with them
        if ck_steps <= solver.chunk:
            chunk = ck_steps
        else:
            chunk = solver.chunk
            ck_steps = max(1, int(round(ck_steps / chunk))) * chunk
    next_ck = [((step0 // ck_steps) + 1) * ck_steps] if ck_steps else None
    n_ckpt = [0]
    if remaining > 0:  # the stepping kernels compile on first launch: keep that out of the timed loop
        solver.info["compile_s"] = solver.info.get("compile_s", 0.0) + solver.compile()
    run_t0 = time.perf_counter()

    def snapshot(complete: bool):
        steps = solver.step - step0
        extra = dict(hooks.attrs)
        if plugins:
            import json

            extra["self_excited_warnings_json"] = json.dumps(
                [w for pl in plugins for w in getattr(pl, "extrapolation_warnings", lambda: [])()])
        timing = Timing(wall_before + time.perf_counter() - t_wall0, time.perf_counter() - run_t0, steps * C, extra)
        return explicit_results(batch, solver, recorders, dt, n_steps, sb, timing, resumed_from, complete,
                                earlier=prev.recorders if prev is not None else None)

    def checkpoint():
        res = snapshot(False)
        S = solver.step
        for rd in res.recorders.values():
            keep = (S + rd.every - 1) // rd.every  # samples of steps < S (the next run records step S)
            rd.t, rd.data = rd.t[:keep], rd.data[:, :keep]
        with hooks.guard.writing(ckpt_path, "checkpoint"):
            results_io.write_checkpoint(ckpt_path, res, solver.checkpoint(), config)
            hooks.guard.checkpointed(ckpt_path, S * dt)
        n_ckpt[0] += 1

    def callback(slv, done, total):
        bar.update(step0 + done)
        hooks.guard.time = (step0 + done) * dt
        if hooks.on_progress is not None:
            hooks.on_progress(step0 + done, n_steps)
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
        checkpoint()  # the final state: a later resume with a longer duration extends the run
    res = snapshot(True)
    with hooks.guard.writing(out, "results"):
        results_io.write_results(out, res)
    warnings = [w for pl in plugins for w in getattr(pl, "extrapolation_warnings", lambda: [])()]
    warnings += [str(i) for i in insts]
    line = (f"{batch.model.name}: {C} cases x {remaining} steps in {res.attrs['run_wall_s']:.2f} s "
            f"({res.attrs['case_steps_per_s']:.4g} case-steps/s; compile {solver.info.get('compile_s', 0):.1f} s); "
            f"{len(insts)} unstable; results {out}")
    return DriverResult(res, out, ckpt_path if ck_steps else None, n_ckpt[0], warnings, line=line)
