"""One progress line for a whole sweep on stderr: cases done / total, case-steps/s, ETA.

Updated when a batch finishes (and redrawn in place at most twice a second on a terminal; one plain line
per finished batch otherwise, so a log file shows the sweep's progress too). The rate counts the
case-steps of the batches run by this sweep (batches skipped on a rerun do not count).
"""

from __future__ import annotations

import sys
import time

from taichi_flutter.time.progress import format_duration, format_rate


class SweepProgress:
    def __init__(self, n_cases: int, *, cases_done: int = 0, stream=None, enabled: bool = True):
        self.n_cases, self.skipped = int(n_cases), int(cases_done)
        self.cases_done, self.case_steps, self.failed = int(cases_done), 0, 0
        self.stream = stream if stream is not None else sys.stderr
        isatty = getattr(self.stream, "isatty", None)
        self.tty = bool(isatty and isatty())
        self.enabled = bool(enabled)
        self.t0 = time.perf_counter()
        self._width = 0

    def note(self, text: str):
        """A line of its own (e.g. the dashboard address), above the progress line."""
        if self.enabled:
            self.stream.write(("\r" + " " * self._width + "\r" if self.tty and self._width else "") + text + "\n")
            self.stream.flush()
            self._width = 0

    def line(self) -> str:
        el = time.perf_counter() - self.t0
        ran = self.cases_done - self.skipped
        rate = self.case_steps / el if el > 0 else 0.0
        left = self.n_cases - self.cases_done
        eta = format_duration(left * el / ran) if ran > 0 and left > 0 else ("0:00" if left == 0 else "?")
        failed = f", {self.failed} failed" if self.failed else ""
        return (f"sweep: cases {self.cases_done}/{self.n_cases} done{failed}, {format_rate(rate)} case-steps/s, "
                f"elapsed {format_duration(el)}, ETA {eta}")

    def batch_done(self, n_cases: int, case_steps: int, failed: bool = False):
        self.cases_done += int(n_cases)
        self.case_steps += int(case_steps)
        self.failed += int(n_cases) if failed else 0
        if not self.enabled:
            return
        text = self.line()
        if self.tty:
            self.stream.write("\r" + text + " " * max(self._width - len(text), 0))
            self._width = len(text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def rate(self) -> float:
        el = time.perf_counter() - self.t0
        return self.case_steps / el if el > 0 else 0.0

    def close(self):
        if self.enabled and self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()
