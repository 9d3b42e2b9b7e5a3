"""Batches of a sweep on a Dask distributed cluster: a ``LocalCluster`` on this machine by default, or an
existing scheduler (``--scheduler tcp://HOST:PORT``, e.g. one started by dask-jobqueue on SLURM/PBS).

Each batch is one Dask task, and each task runs its batch in a **fresh subprocess**
(``python -m taichi_flutter.cli run --spec SPEC -o OUT``): Taichi must own the main thread of its process
and compiles its kernels per process, and a Dask worker runs tasks in threads. The subprocess gets

* ``TI_CPU_MAX_NUM_THREADS`` = the cores of its worker (Taichi's CPU thread pool, read by ``ti.init``) and
  one BLAS/OpenMP thread, so that the workers of a machine do not oversubscribe its cores;
* the shared offline kernel cache, ``TI_OFFLINE_CACHE_FILE_PATH`` (``backend.default_cache_dir()``: the
  variable when set, else ``.taichi_cache`` in the checkout), so the kernels compile once per machine;
* ``--resume`` when the batch's checkpoint exists (explicit batch specs carry ``checkpoint_every``), and
  ``--processes`` = the worker's cores for implicit batches (one case per process, one Taichi thread each).

A worker that dies, or a batch subprocess that is killed, fails the task; Dask runs it again elsewhere
(``retries``; a dead worker's tasks are rescheduled by the scheduler), and the new attempt resumes from
the batch's last checkpoint. Each batch writes its own results file atomically (``run`` writes
``OUT.tmp`` and renames it), and a task whose results file is already complete with the batch's
``spec_sha256`` returns at once, so nothing finished is run or lost twice. The subprocess is killed with
its worker (``PR_SET_PDEATHSIG`` on Linux): a retry never races an orphan over the same files.
Design notes: ``docs/sweeps.md``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from taichi_flutter.backend import machine_cores
from taichi_flutter.errors import UserError
from taichi_flutter.runs.executor import CaseFailed
from taichi_flutter.runs.explicit_driver import checkpoint_path

__all__ = ["BatchTask", "BatchOutcome", "BatchCrashed", "DaskExecutor", "run_batch", "batch_is_done",
           "machine_cores"]

THREADS_VAR = "TAICHI_FLUTTER_THREADS"
"""Taichi CPU threads per batch on a worker of an external cluster (default 1; set it in the job script)."""

_LOG_TAIL = 2000


@dataclass(frozen=True)
class BatchTask:
    """One batch: its run specification (TOML), results file, and what the progress needs."""

    name: str
    spec: Path
    spec_sha256: str
    output: Path
    n_cases: int
    implicit: bool = False      # implicit integrator: its cases in `threads` processes (--processes)
    checkpointed: bool = False  # the spec has checkpoint_every: a retry resumes from the checkpoint


@dataclass(frozen=True)
class BatchOutcome:
    name: str
    output: Path
    n_cases: int
    case_steps: int
    wall_s: float
    returncode: int
    resumed: bool = False
    skipped: bool = False
    error: str = ""

    @property
    def ok(self) -> bool:
        return self.returncode == 0 and not self.error


class BatchCrashed(RuntimeError):
    """The batch subprocess died (signal or unexpected exit code): Dask retries the task."""


def batch_is_done(output: Path, spec_sha256: str) -> tuple[bool, int]:
    """(whether ``output`` is a complete results file of the spec with this hash, its case-steps)."""
    import h5py

    output = Path(output)
    if not output.is_file():
        return False, 0
    try:
        with h5py.File(output, "r") as f:
            a = f.attrs
            done = bool(a.get("complete", False)) and a.get("spec_sha256") == spec_sha256
            steps = int(a.get("n_steps", 0)) * int(a.get("n_cases", 0))
    except OSError:  # a foreign or damaged file: run the batch again
        return False, 0
    return done, steps


def _die_with_parent():  # pragma: no cover - runs in the child between fork and exec
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def batch_command(task: BatchTask, resume: bool, threads: int) -> list:
    cmd = [sys.executable, "-m", "taichi_flutter.cli", "run", "--spec", str(task.spec), "-o", str(task.output),
           "--quiet"]
    if task.implicit:
        cmd += ["--processes", str(max(1, min(threads, task.n_cases)))]
    if resume:
        cmd.append("--resume")
    return cmd


def run_batch(task: BatchTask, threads: int | None = None) -> BatchOutcome:
    """Run one batch in a fresh subprocess (on a Dask worker, or here). Returns its outcome; a bad
    specification (exit 2) is an outcome with ``error``, a crash raises :class:`BatchCrashed` (retried)."""
    t0 = time.perf_counter()
    done, steps = batch_is_done(task.output, task.spec_sha256)
    if done:
        return BatchOutcome(task.name, task.output, task.n_cases, steps, 0.0, 0, skipped=True)
    if threads is None:
        threads = int(os.environ.get(THREADS_VAR, "1"))
    from taichi_flutter.backend import default_cache_dir

    env = dict(os.environ)
    env.update({"TI_CPU_MAX_NUM_THREADS": str(1 if task.implicit else max(1, int(threads))), "OMP_NUM_THREADS": "1",
                "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                "TI_OFFLINE_CACHE_FILE_PATH": default_cache_dir(), "TI_SKIP_VERSION_CHECK": "ON"})
    resume = task.checkpointed and checkpoint_path(task.output).is_file()
    cmd = batch_command(task, resume, threads)
    log = task.output.with_suffix(".log")
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "a") as fh:
        fh.write(f"--- {time.strftime('%Y-%m-%dT%H:%M:%S%z')} on {os.uname().nodename} pid {os.getpid()}, "
                 f"{threads} Taichi threads{', resuming' if resume else ''}\n")
        fh.flush()
        proc = subprocess.run(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env,
                              preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
    wall = time.perf_counter() - t0
    if proc.returncode == 2:  # UserError: the same again on a retry
        return BatchOutcome(task.name, task.output, task.n_cases, 0, wall, 2, resume, error=_tail(log))
    if proc.returncode != 0:
        raise BatchCrashed(f"batch {task.name}: `{' '.join(cmd)}` exited with "
                           f"{proc.returncode}; log {log}:\n{_tail(log)}")
    done, steps = batch_is_done(task.output, task.spec_sha256)
    if not done:
        raise BatchCrashed(f"batch {task.name}: exited 0 but {task.output} is not a complete results file of "
                           f"spec_sha256 {task.spec_sha256}")
    return BatchOutcome(task.name, task.output, task.n_cases, steps, wall, 0, resume)


def _tail(log: Path) -> str:
    try:
        text = log.read_text(errors="replace")
    except OSError:
        return ""
    return text[-_LOG_TAIL:].strip()


class DaskExecutor:
    """Runs :class:`BatchTask` s on a Dask cluster: ``with DaskExecutor(workers=2) as ex:
    ex.run_batches(tasks)``; ``map_cases(fn, items)`` is the run layer's Executor interface
    (:mod:`taichi_flutter.runs.executor`) for any picklable ``fn``.

    workers : LocalCluster size (default: the cores of this machine); one task at a time per worker
        (``threads_per_worker=1``, worker processes), and cores // workers Taichi threads per batch.
    scheduler : address of an existing scheduler instead (``tcp://HOST:PORT``); threads per batch from the
        workers' ``TAICHI_FLUTTER_THREADS`` (default 1).
    retries : extra attempts of a batch whose subprocess crashed (a dead worker's task is rescheduled by
        the scheduler, up to its ``allowed-failures``).
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None, retries: int = 2):
        if workers is not None and scheduler is not None:
            raise UserError("give either --workers N (a local cluster) or --scheduler ADDRESS, not both")
        if workers is not None and workers < 1:
            raise UserError(f"--workers {workers}: must be at least 1")
        self.scheduler, self.retries = scheduler, int(retries)
        self.workers = workers if workers is not None else (None if scheduler else machine_cores())
        self.cluster = self.client = None

    def __enter__(self):
        import logging

        from distributed import Client, LocalCluster

        logging.getLogger("distributed").setLevel(logging.ERROR)
        if self.scheduler:
            try:
                self.client = Client(self.scheduler, timeout="30s")
            except (OSError, TimeoutError) as exc:
                raise UserError(f"--scheduler {self.scheduler}: cannot connect ({exc})") from None
            self.workers = len(self.client.scheduler_info().get("workers", {}))
            self.threads = None
        else:
            self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                        dashboard_address=":0", silence_logs=logging.CRITICAL)
            self.client = Client(self.cluster)
            self.threads = max(1, machine_cores() // self.workers)
        return self

    def __exit__(self, *exc):
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()
        self.client = self.cluster = None

    @property
    def dashboard(self) -> str | None:
        """The Dask dashboard address, when the scheduler serves one (its pages need bokeh)."""
        import importlib.util

        if self.client is None or (self.cluster is not None and importlib.util.find_spec("bokeh") is None):
            return None
        services = self.client.scheduler_info().get("services", {})
        return self.client.dashboard_link if "dashboard" in services else None

    def slots(self) -> int:
        """Tasks the cluster runs at once: its workers' threads (at least 1), asked anew each time, so that
        workers that join a running sweep are used."""
        workers = self.client.scheduler_info().get("workers", {})
        return max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()))

    def map_cases(self, fn, items, *, label: str = "run", on_done=None) -> list:
        """``[fn(item) or CaseFailed for item in items]`` in item order (the run layer's Executor interface),
        each item a Dask task with ``retries``; ``on_done(index, result)`` as each finishes.

        Items are submitted in order, only as many at a time as the cluster has :meth:`slots`, the next one
        when one finishes: so each goes to the first free worker, in the caller's order (the study's longest
        first). Submitted all at once, the scheduler assigns each task to a worker at submission (the 2nd
        and 4th of four to the same worker, whatever they cost), docs/sweeps.md, Where it runs."""
        from distributed import as_completed

        items = list(items)
        futures, pending = {}, as_completed()
        nxt = 0

        def fill():
            nonlocal nxt
            while nxt < len(items) and len(futures) - len(out) < self.slots():
                fut = self.client.submit(fn, items[nxt], retries=self.retries, pure=False,
                                         key=f"{label}-{nxt}-{time.time_ns()}")
                futures[fut] = nxt
                pending.add(fut)
                nxt += 1

        out = {}
        fill()
        for fut in pending:
            i = futures[fut]
            try:
                res = fut.result()
            except Exception as exc:  # noqa: BLE001 - failed after the retries, or KilledWorker
                res = CaseFailed(i, f"{type(exc).__name__}: {exc}")
            out[i] = res
            if on_done is not None:
                on_done(i, res)
            fill()
        return [out[i] for i in range(len(items))]

    def run_batches(self, tasks: list[BatchTask], on_done=None) -> list[BatchOutcome]:
        """Run the batches (:func:`run_batch` on the workers); ``on_done(outcome)`` as each finishes. A batch
        that still crashes after the retries is an outcome with ``error`` (the others go on)."""
        import functools

        def outcome(i, res):
            if isinstance(res, CaseFailed):
                t = tasks[i]
                res = BatchOutcome(t.name, t.output, t.n_cases, 0, 0.0, -1, error=res.error)
            return res

        done = (lambda i, res: on_done(outcome(i, res))) if on_done is not None else None
        results = self.map_cases(functools.partial(run_batch, threads=self.threads), tasks, label="batch",
                                 on_done=done)
        return [outcome(i, r) for i, r in enumerate(results)]
