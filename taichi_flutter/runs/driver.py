"""Run one batch: ``run_spec(spec, out)`` prepares it (:func:`taichi_flutter.runs.batch.prepare`) and hands it to
the driver of its integrator (explicit: :mod:`.explicit_driver`; implicit: :mod:`.implicit_driver` through an
executor). What ``taichi-flutter run`` does after parsing, and what a sweep worker does per batch."""

from __future__ import annotations

import time

from taichi_flutter.errors import UserError
from taichi_flutter.runs.results_builder import DriverResult
from taichi_flutter.runs.spec import RunSpec


def run_spec(spec: RunSpec, out, *, resume: bool = False, executor=None, log=None, progress: bool = True,
             t_wall0: float | None = None, guard=None) -> DriverResult:
    """Integrate the batch ``spec`` and write its results file ``out`` (atomically; root attribute
    ``spec_sha256`` = ``spec.sha256()``). ``resume``: continue from ``out``'s checkpoint (explicit only);
    ``executor``: where the implicit cases run (default: :class:`~taichi_flutter.runs.executor.LocalExecutor`,
    min(cases, CPU cores) fresh processes); ``log``: callable(str) for the report lines; ``guard``: the
    command's :class:`~taichi_flutter.io.output_guard.RunGuard` (default: the driver's own of ``out``:
    preflight, lock, memory and disk checks, guarded writes, the interruption message)."""
    from taichi_flutter.runs.batch import prepare

    t_wall0 = time.perf_counter() if t_wall0 is None else t_wall0
    if spec.integrator.implicit:
        if resume:
            raise UserError(f"--resume: not available with {spec.where('integrator.name')} {spec.integrator.name} "
                            f"(implicit runs write no checkpoints)")
        from taichi_flutter.runs.implicit_driver import run_implicit

        return run_implicit(prepare(spec), out, executor=executor, log=log, progress=progress, t_wall0=t_wall0,
                            guard=guard)
    from taichi_flutter.runs.explicit_driver import require_checkpoint, run_explicit

    if resume:
        require_checkpoint(out)  # before the model is prepared
    return run_explicit(prepare(spec), out, resume=resume, log=log, progress=progress, t_wall0=t_wall0, guard=guard)
