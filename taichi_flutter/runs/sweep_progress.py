"""One progress line for a whole sweep on stderr: cases done / total, case-steps/s, ETA.

Cases count when their batch finishes; the rate and the ETA also count the steps of running batches, read
from their checkpoint files (``step`` of the checkpoint's root attributes, written every
``checkpoint_every`` of simulated time), so a sweep of a few long batches shows progress before the first
one ends. On a terminal the line is redrawn in place (at most once a second); otherwise one plain line per
finished batch, so a log file shows the sweep's progress too. The rate counts the case-steps run by this
sweep (batches skipped on a rerun, and the part of a resumed batch done before, do not count): the part
done before is what the batch's checkpoint held when the sweep started (``resumed``), not what the
progress watcher first saw, which on a slow machine may be the batch's last checkpoint.
"""

from __future__ import annotations

import sys
import threading
import time

from taichi_flutter.time.progress import format_duration, format_rate


class SweepProgress:
    """``total_case_steps``: cases x steps of the batches to run (None when unknown: no ETA before the first
    batch ends)."""

    def __init__(self, n_cases: int, *, cases_done: int = 0, total_case_steps: int | None = None, stream=None,
                 enabled: bool = True, min_interval: float = 1.0):
        self.n_cases, self.skipped = int(n_cases), int(cases_done)
        self.cases_done, self.case_steps, self.failed = int(cases_done), 0, 0
        self.total_case_steps = total_case_steps
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.enabled, self.min_interval = bool(enabled), float(min_interval)
        self.t0 = time.perf_counter()
        self._width, self._last = 0, -1e9
        self._running: dict = {}   # batch -> (case-steps done before this sweep, case-steps now)
        self._lock = threading.Lock()

    def note(self, text: str):
        """A line of its own (e.g. the dashboard address), above the progress line."""
        if self.enabled:
            with self._lock:
                self.stream.write(("\r" + " " * self._width + "\r" if self.tty and self._width else "") + text + "\n")
                self.stream.flush()
                self._width = 0

    def _ran(self) -> int:
        return self.case_steps + sum(now - first for first, now in self._running.values())

    def rate(self) -> float:
        el = time.perf_counter() - self.t0
        return self._ran() / el if el > 0 else 0.0

    def line(self) -> str:
        el = time.perf_counter() - self.t0
        rate = self.rate()
        left_cases = self.n_cases - self.cases_done
        if left_cases == 0:
            eta = "0:00"
        elif self.total_case_steps and rate > 0:
            done = self.case_steps + sum(now for _, now in self._running.values())
            eta = format_duration(max(self.total_case_steps - done, 0) / rate)
        elif self.cases_done > self.skipped:
            eta = format_duration(left_cases * el / (self.cases_done - self.skipped))
        else:
            eta = "?"
        failed = f", {self.failed} failed" if self.failed else ""
        return (f"sweep: cases {self.cases_done}/{self.n_cases} done{failed}, {format_rate(rate)} case-steps/s, "
                f"elapsed {format_duration(el)}, ETA {eta}")

    def _draw(self, force: bool):
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and (not self.tty or now - self._last < self.min_interval):
            return
        self._last = now
        text = self.line()
        if self.tty:
            self.stream.write("\r" + text + " " * max(self._width - len(text), 0))
            self._width = len(text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def resumed(self, batch: str, case_steps: int):
        """A batch to run had done ``case_steps`` (its checkpoint) before this sweep started."""
        with self._lock:
            self._running[batch] = (int(case_steps), int(case_steps))

    def running(self, batch: str, case_steps: int):
        """A running batch has done ``case_steps`` (from its checkpoint)."""
        with self._lock:
            first, _ = self._running.get(batch, (0, 0))
            self._running[batch] = (first, int(case_steps))
            self._draw(force=False)

    def batch_done(self, batch: str, n_cases: int, case_steps: int, failed: bool = False):
        """``case_steps``: what the batch's results file holds (the part run before a resume included)."""
        with self._lock:
            first, _ = self._running.pop(batch, (0, 0))
            self.cases_done += int(n_cases)
            self.case_steps += max(int(case_steps) - first, 0)
            self.failed += int(n_cases) if failed else 0
            self._draw(force=True)

    def close(self):
        if self.enabled and self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()
