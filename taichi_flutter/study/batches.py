"""How a study's time-domain batches (one run spec per geometry x damping) run: one after another in this
process, or each in its own ``taichi-flutter run --spec`` subprocess through the run layer's Dask executor
(:class:`taichi_flutter.runs.dask_executor.DaskExecutor`, the sweep's: a ``LocalCluster`` sized to the
machine, or ``--scheduler``), ``--workers`` at a time with the machine's cores split between them.

Either way a batch is its spec file (``OUTDIR/results_<geometry>_xi<damping>.spec.toml``) and its results
file, with the same checkpoints and ``--reuse`` rule: a results file with the batch's spec hash is read back,
a checkpoint with it is resumed (with ``--reuse``), anything else runs afresh. Why the two ways and what
decides between them: ``docs/study.md`` (Concurrency).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["StudyBatch", "BatchesFailed", "study_workers", "run_batches"]


@dataclass(frozen=True)
class StudyBatch:
    """One batch: its geometry and damping ratio, its plan (``time_cases.BatchPlan``) and results file."""

    geometry: str
    damping: float
    plan: object
    path: Path

    @property
    def name(self) -> str:
        return f"{self.geometry} xi = {self.damping:g}"

    @property
    def spec_path(self) -> Path:
        return Path(self.path).with_suffix(".spec.toml")


class BatchesFailed(RuntimeError):
    """Batches that failed after the others finished (their results files are kept): ``failures`` maps a
    batch's name to the reason."""

    def __init__(self, failures: dict):
        self.failures = dict(failures)
        super().__init__("; ".join(f"{k}: {v}" for k, v in self.failures.items()))


LONG_BATCH_S = 60.0
"""s: a batch whose time loop is expected to last this long runs concurrently with the others by default."""


def study_workers(workers: int | None, loop_seconds: list) -> int:
    """Batches at a time for batches whose time loops are expected to last ``loop_seconds`` (s) each:
    ``workers``, at most the batches (a worker without a batch would only take its share of the cores).
    Default: the cores this process may use when every loop lasts at least :data:`LONG_BATCH_S`, else 1:
    a concurrent batch costs a subprocess start, a modal analysis and a kernel-cache load (~10-15 s), which
    only a long loop repays; a batch of at most 8 cases is one block and runs on one thread alone, so the
    paper study's damped batches leave a core idle one after another (docs/study.md, Concurrency)."""
    from taichi_flutter.runs.dask_executor import machine_cores

    n_batches = len(loop_seconds)
    if workers is None:
        long = n_batches > 0 and min(loop_seconds) >= LONG_BATCH_S
        workers = machine_cores() if long else 1
    return max(1, min(int(workers), n_batches))


def run_batches(model, config, batches: list, *, workers: int | None = None, scheduler: str | None = None,
                bar=None, log=print) -> dict:
    """Every batch's ``TimeRun``, keyed ``(geometry, damping)``: read back (``config.reuse`` and a results
    file of the batch's spec), else run -- in this process when one batch at a time runs here (one batch to
    run, or ``workers`` = 1, and no ``scheduler``), else concurrently through the Dask executor. A batch that
    fails does not stop the others; :class:`BatchesFailed` names it after they finish."""
    from taichi_flutter.study.time_cases import load_time_run

    done, todo = {}, []
    for b in batches:
        run = load_time_run(b.path, model, config, b.geometry, b.damping, spec=b.plan.spec) if config.reuse else None
        if run is None:
            todo.append(b)
            continue
        log(f"{b.name}: reused {b.path} (the same run spec)")
        _advance(bar, model, config, b, "reused")
        done[(b.geometry, b.damping)] = run
    loops = {b.name: config.loop_seconds(model.n_nodes, float(b.plan.spec.dt), b.damping, b.geometry) for b in todo}
    n = study_workers(workers, list(loops.values()))
    if todo and scheduler is None and n <= 1:
        done.update(_run_here(model, config, todo, bar, log))
    elif todo:  # the longest first, so that the last batch to start is a short one (docs/study.md, Concurrency)
        todo = sorted(todo, key=lambda b: -loops[b.name])
        done.update(_run_concurrently(model, config, todo, n if scheduler is None else None, scheduler, bar, log))
    return done


def _advance(bar, model, config, b: StudyBatch, text: str):
    if bar is not None:
        bar.advance(config.batch_seconds(model.n_nodes, float(b.plan.spec.dt), b.damping, b.geometry),
                    f"{b.name}: {text}")


def _run_here(model, config, todo: list, bar, log) -> dict:
    """One after another in this process (the run layer's explicit driver; a progress line per step)."""
    from taichi_flutter.study.time_cases import time_case

    out = {}
    for b in todo:
        if bar is not None:
            bar.advance(90.0, f"{b.name}: compiling")
        per_step = len(b.plan.spec.cases) * model.n_nodes / 3.0e7
        progress = None if bar is None else (lambda k, text, ps=per_step: bar.advance(k * ps, text))
        out[(b.geometry, b.damping)] = time_case(model, config, b.plan, b.path, progress=progress, log=log)
    return out


def _run_concurrently(model, config, todo: list, workers, scheduler, bar, log) -> dict:
    """Each batch a ``taichi-flutter run --spec`` subprocess on the Dask executor; a checkpoint of another
    spec (or any, without ``--reuse``) and a results file that is not reused are removed first, so the
    subprocess starts afresh as the in-process run would (and a retried attempt resumes from its own)."""
    from taichi_flutter.runs.dask_executor import BatchTask, DaskExecutor
    from taichi_flutter.runs.explicit_driver import checkpoint_path, checkpoint_spec_sha256
    from taichi_flutter.study.time_cases import load_time_run

    tasks = []
    for b in todo:
        sha = b.plan.spec.sha256()
        if config.reuse and checkpoint_spec_sha256(b.path) == sha:
            log(f"{b.name}: resuming the batch from its checkpoint")
        else:
            checkpoint_path(b.path).unlink(missing_ok=True)
        Path(b.path).unlink(missing_ok=True)
        tasks.append(BatchTask(b.name, b.spec_path, sha, Path(b.path), len(b.plan.spec.cases), checkpointed=True))
    by_name = {b.name: b for b in todo}
    with DaskExecutor(workers=workers, scheduler=scheduler) as ex:
        threads = f"{ex.threads} Taichi threads each" if ex.threads else "Taichi threads from the workers"
        log(f"time domain: {len(tasks)} batches, {ex.workers} at a time (taichi-flutter run --spec, {threads}; "
            f"logs OUTDIR/results_*.log)" + (f"; Dask dashboard {ex.dashboard}" if ex.dashboard else ""))
        outcomes = ex.run_batches(tasks, on_done=lambda o: _advance(bar, model, config, by_name[o.name],
                                                                     "done" if o.ok else "FAILED"))
    out, failures = {}, {}
    for b, o in zip(todo, outcomes):
        run = load_time_run(b.path, model, config, b.geometry, b.damping, spec=b.plan.spec) if o.ok else None
        if run is None:
            failures[b.name] = f"{_reason(o)} (log {Path(b.path).with_suffix('.log')})"
            log(f"{b.name}: FAILED: {failures[b.name]}")
            continue
        out[(b.geometry, b.damping)] = run
    if failures:
        raise BatchesFailed(failures)
    return out


def _reason(outcome) -> str:
    """One line of a failed batch's outcome: the error line of a refused spec (exit 2), else the crash."""
    lines = [s for s in (outcome.error or "").splitlines() if s.strip()]
    if not lines:
        return f"exit code {outcome.returncode}"
    errors = [s for s in lines if ": error: " in s]
    return (errors[-1] if errors else lines[0]).strip()
