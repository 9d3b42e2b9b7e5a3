"""How the cases of a batch (implicit: one job per case) or the batches of a sweep are spread over
processes: the :class:`Executor` interface, tiny on purpose, and its local implementation
(:class:`LocalExecutor`, a pool of fresh processes on this machine: :mod:`taichi_flutter.time.implicit_pool`).
A distributed executor (Dask) implements the same two members.

``map_cases(fn, items)`` calls ``fn(item)`` for every item and returns the results in item order; an item
whose call raised gets a :class:`CaseFailed` in its place and the other items go on (a driver records it as
a failed case: nothing finished is lost). ``fn`` and the items must be picklable (a module-level function,
or a ``functools.partial`` of one). Inside ``fn``, :func:`report` shows the item's progress (fraction done).
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass
from typing import Any, Callable, Protocol, Sequence

from taichi_flutter.time.implicit_pool import CaseError, report, run_cases

__all__ = ["Executor", "CaseFailed", "LocalExecutor", "report"]


@dataclass(frozen=True)
class CaseFailed:
    """Item ``index`` raised: ``error`` is ``"Type: message"``, ``traceback`` the worker's traceback text."""

    index: int
    error: str
    traceback: str = ""


class Executor(Protocol):
    """Runs independent items; ``workers`` is how many at a time (for messages and result attributes)."""

    workers: int

    def map_cases(self, fn: Callable[[Any], Any], items: Sequence, *, label: str = "run") -> list:
        """``[fn(item) or CaseFailed for item in items]``, in item order."""
        ...


def _call_item(fn, items, i):
    return fn(items[i])


class LocalExecutor:
    """One fresh process per item, ``processes`` at a time (None: min(items, CPU cores); 1: one after the
    other in this process), with the progress line of :func:`taichi_flutter.time.implicit_pool.run_cases` on
    ``stream`` (stderr) when ``progress``; ``threads``: Taichi CPU threads per worker."""

    def __init__(self, processes: int | None = None, *, progress: bool = True, stream=None,
                 start_method: str = "spawn", threads: int | None = None):
        if processes is not None and int(processes) < 1:
            raise ValueError(f"processes must be >= 1, got {processes}")
        self.processes = processes
        self.progress, self.stream, self.start_method, self.threads = progress, stream, start_method, threads
        self.workers = int(processes) if processes is not None else (os.cpu_count() or 1)

    def map_cases(self, fn, items, *, label: str = "run") -> list:
        items = tuple(items)
        n = len(items)
        processes = min(max(n, 1), self.workers)
        out = run_cases(functools.partial(_call_item, fn, items), n, processes=processes, progress=self.progress,
                        stream=self.stream, label=label, start_method=self.start_method, threads=self.threads,
                        on_error="return")
        return [CaseFailed(r.case, r.message, r.worker_traceback) if isinstance(r, CaseError) else r for r in out]
