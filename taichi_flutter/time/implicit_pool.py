"""Several independent implicit cases (wind speeds, time steps, schemes), one case per process.

The implicit solver (:mod:`taichi_flutter.time.implicit`) advances one case at a time in SciPy, so
several cases run side by side in a process pool, one fresh process per case::

    from taichi_flutter.time.implicit_pool import run_cases, report

    def make_case(i):                      # a module-level function (it is pickled by name)
        solver, ds = build(i)              # build everything inside the worker
        res = solver.run(ds, n, rec, callback=lambda d, info: report(d.t / t_end))
        return {"t": res.t, "rx": res.displacement[:, 0, 3]}   # something picklable

    results = run_cases(make_case, 4, processes=2)   # [make_case(0), ..., make_case(3)], in case order

Decisions a newcomer may question:

* **One case per process, fresh processes** (``maxtasksperchild=1``, ``spawn`` start method by default):
  every case builds its own model, Taichi fields and kernels; nothing is shared, so a case gives the
  same result in a pool as alone (tested bitwise, ``tests/time/test_implicit_pool.py``). ``fork`` would
  copy a parent that may already hold an initialised Taichi runtime with its threads, which is not safe.
  The price is the start-up of each worker (imports, Taichi initialisation, the kernel compiles that the
  offline cache makes fast after the first run): seconds per case, against minutes per bridge case.
* **``processes=1`` runs serially in this process** (no pool, no pickling): the reference the pool is
  tested against, and the sensible choice on a shared machine. ``processes=None`` takes
  ``min(n_cases, os.cpu_count())``.
* **Threads per worker**: BLAS/OpenMP thread counts are set to 1 in the workers (environment variables
  before the imports; Taichi's CPU threads via ``TI_CPU_MAX_NUM_THREADS`` when ``threads`` is given), so that
  ``processes`` workers do not oversubscribe the cores.
* **Progress**: one line on ``stream`` (stderr), ``cases 2/4 done, 57 % [case 0 100 %, ...] 1:12 elapsed,
  eta 0:54``, redrawn in place on a terminal (at most twice a second), and written as plain lines at each
  case's end otherwise. A case reports its own progress by calling :func:`report` with a fraction in
  [0, 1] (e.g. from ``ImplicitSolver.run(callback=...)``); without it a case counts 0 until it ends.
* **Errors**: the first case that raises stops the pool; the exception is re-raised as
  :class:`CaseError` naming the case, with the worker's traceback text. With ``on_error="return"`` the
  other cases go on and the failed case's entry of the result list is its :class:`CaseError` (the local
  executor of the run layer, :class:`taichi_flutter.runs.executor.LocalExecutor`).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import time
import traceback
from multiprocessing.managers import SyncManager
from typing import Callable

__all__ = ["run_cases", "report", "CaseError"]

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

# per-process reporting hook: set in workers (queue) and by the serial path (direct update)
_reporter: dict = {"fn": None, "case": None}


class CaseError(RuntimeError):
    """A case raised in a worker: ``case`` is its index, ``worker_traceback`` the worker's traceback."""

    def __init__(self, case: int, message: str, worker_traceback: str = ""):
        super().__init__(f"case {case}: {message}" + (f"\n--- worker traceback ---\n{worker_traceback}"
                                                       if worker_traceback else ""))
        self.case = case
        self.message = message
        self.worker_traceback = worker_traceback


def report(fraction: float) -> None:
    """Progress of the current case (fraction done, 0..1). A no-op outside :func:`run_cases`."""
    fn = _reporter["fn"]
    if fn is not None:
        fn(_reporter["case"], min(max(float(fraction), 0.0), 1.0))


def _format_duration(seconds: float) -> str:
    s = max(0, int(round(seconds)))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class _Progress:
    def __init__(self, n: int, label: str, stream, enabled: bool, min_interval: float = 0.5):
        self.n, self.label = n, label
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(enabled)
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.frac = [0.0] * n
        self.done = [False] * n
        self.t0 = time.perf_counter()
        self.min_interval = min_interval
        self._last = -1e9
        self._width = 0

    def line(self) -> str:
        n_done = sum(self.done)
        total = sum(1.0 if d else f for d, f in zip(self.done, self.frac)) / max(self.n, 1)
        el = time.perf_counter() - self.t0
        eta = f", eta {_format_duration(el * (1 - total) / total)}" if 0 < total < 1 else ""
        parts = " ".join(f"{i}:{100 * (1.0 if d else f):.0f}%" for i, (d, f) in enumerate(zip(self.done, self.frac)))
        return (f"{self.label}: cases {n_done}/{self.n} done, {100 * total:.0f} % [{parts}] "
                f"{_format_duration(el)} elapsed{eta}")

    def _draw(self, force: bool = False):
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < self.min_interval:
            return
        self._last = now
        text = self.line()
        if self.tty:
            pad = max(self._width - len(text), 0)
            self.stream.write("\r" + text + " " * pad)
            self._width = len(text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def update(self, case: int, fraction: float):
        self.frac[case] = fraction
        if self.tty:
            self._draw()

    def finish(self, case: int):
        self.done[case] = True
        self._draw(force=True)

    def close(self):
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


# ------------------------------------------------------------------------------------------------------
# worker side
# ------------------------------------------------------------------------------------------------------
def _ignore_sigint():
    """Workers and the progress manager leave Ctrl-C (sent to the whole process group) to the parent, which
    terminates them: a worker or manager that dies of it mid-task hangs the pool."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _worker_init(queue, threads):
    _ignore_sigint()
    for var in _THREAD_VARS:
        os.environ[var] = "1"
    if threads is not None:
        os.environ["TI_CPU_MAX_NUM_THREADS"] = str(int(threads))  # read by ti.init (cfg.cpu_max_num_threads)
    _reporter["fn"] = lambda case, f: queue.put(("progress", case, f))


def _worker_run(args):
    make_case, i = args
    _reporter["case"] = i
    try:
        return i, True, make_case(i), ""
    except BaseException as exc:  # noqa: BLE001 - handed back to the parent, re-raised there
        return i, False, f"{type(exc).__name__}: {exc}", traceback.format_exc()


# ------------------------------------------------------------------------------------------------------
# driver
# ------------------------------------------------------------------------------------------------------
def run_cases(make_case: Callable[[int], object], n_cases: int, *, processes: int | None = None,
              progress: bool = True, stream=None, label: str = "implicit", start_method: str = "spawn",
              threads: int | None = None, on_error: str = "raise") -> list:
    """Run ``make_case(i)`` for ``i = 0 .. n_cases - 1``, one case per process; results in case order.

    Parameters
    ----------
    make_case : callable(i) -> result
        Builds and runs case ``i`` and returns something picklable (arrays, dicts). With ``processes > 1``
        it must be picklable itself: a module-level function, or a ``functools.partial`` of one with
        picklable arguments. It may call :func:`report` to show its progress.
    n_cases : int
    processes : int or None
        Worker processes (at most ``n_cases``); 1 runs serially in this process; None:
        ``min(n_cases, os.cpu_count())``.
    progress : bool
        Show the progress line on ``stream`` (default stderr).
    label : str
        Prefix of the progress line.
    start_method : "spawn" (default) | "forkserver" | "fork"
    threads : int or None
        Taichi CPU threads per worker (``TI_CPU_MAX_NUM_THREADS``); BLAS/OpenMP threads are always 1 in workers.
    on_error : "raise" (default) | "return"
        "return": a case that raises gets its :class:`CaseError` as its result and the others go on.

    Raises
    ------
    CaseError
        The first case that raised (with its index and the worker's traceback).
    """
    n_cases = int(n_cases)
    if n_cases < 0:
        raise ValueError(f"n_cases must be >= 0, got {n_cases}")
    if processes is None:
        processes = min(max(n_cases, 1), os.cpu_count() or 1)
    processes = int(processes)
    if processes < 1:
        raise ValueError(f"processes must be >= 1, got {processes}")
    if on_error not in ("raise", "return"):
        raise ValueError(f"on_error must be 'raise' or 'return', got {on_error!r}")
    bar = _Progress(n_cases, label, stream, progress)
    results: list = [None] * n_cases
    if n_cases == 0:
        return results
    if processes == 1 or n_cases == 1:
        saved = dict(_reporter)
        _reporter["fn"] = bar.update
        try:
            for i in range(n_cases):
                _reporter["case"] = i
                try:
                    results[i] = make_case(i)
                except Exception as exc:
                    if on_error == "raise":
                        raise CaseError(i, f"{type(exc).__name__}: {exc}") from exc
                    results[i] = CaseError(i, f"{type(exc).__name__}: {exc}", traceback.format_exc())
                bar.finish(i)
        finally:
            _reporter.update(saved)
            bar.close()
        return results

    ctx = mp.get_context(start_method)
    # workers inherit the environment when they start (also the ones that replace a finished worker), and
    # BLAS reads its thread count at import, before any initializer runs: set it here for the pool's life
    saved_env = {v: os.environ.get(v) for v in _THREAD_VARS}
    os.environ.update({v: "1" for v in _THREAD_VARS})
    manager = SyncManager(ctx=ctx)
    manager.start(_ignore_sigint)
    queue = manager.Queue()
    pool = ctx.Pool(min(processes, n_cases), initializer=_worker_init, initargs=(queue, threads),
                    maxtasksperchild=1)
    try:
        pending = {i: pool.apply_async(_worker_run, ((make_case, i),)) for i in range(n_cases)}
        while pending:
            while not queue.empty():
                kind, case, f = queue.get_nowait()
                if kind == "progress":
                    bar.update(case, f)
            for i in [k for k, r in pending.items() if r.ready()]:
                idx, ok, value, tb = pending.pop(i).get()
                if not ok and on_error == "raise":
                    raise CaseError(idx, value, tb)
                results[idx] = value if ok else CaseError(idx, value, tb)
                bar.finish(idx)
            if pending:
                time.sleep(0.05)
        pool.close()
        pool.join()
    except BaseException:
        pool.terminate()
        pool.join()
        raise
    finally:
        bar.close()
        manager.shutdown()
        for v, val in saved_env.items():
            if val is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = val
    return results
