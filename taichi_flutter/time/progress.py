"""Progress lines on stderr for long analyses (no dependency): the one module for them.

* :class:`RunProgress` -- steps of a batch of cases (the explicit ``run``): case-steps/s and ETA. The
  first update after the start ends the warm-up: on a cold kernel cache the first chunk includes the
  Taichi compile (tens of seconds), so the rate and the ETA are measured from there on, and the first line
  shows neither (``start_clock`` lets a caller that knows when compiling ended set the reference itself).
* :class:`ProgressBar` -- a count of work items (the nonlinear frequency-domain scan).
* :func:`format_duration`, :func:`format_rate`, :func:`eta_seconds`, :func:`is_terminal` -- the pieces,
  for the other progress displays (the implicit process pool, the study).

A bar is drawn only when enabled (``--quiet`` / ``--no-progress`` turn it off) and, for
:class:`RunProgress`, only on a terminal; at most two updates per second.
"""

from __future__ import annotations

import math
import sys
import time


def format_duration(seconds: float) -> str:
    """``h:mm:ss`` (or ``m:ss`` under an hour); ``?`` for an unknown (infinite or NaN) duration."""
    if not math.isfinite(seconds):
        return "?"
    s = max(0, int(round(seconds)))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def format_rate(x: float) -> str:
    """``12.3k``, ``1.5M``, ``850``; ``?`` when not yet measured (NaN)."""
    if not math.isfinite(x):
        return "?"
    for div, suffix in ((1e6, "M"), (1e3, "k")):
        if x >= div:
            return f"{x / div:.1f}{suffix}"
    return f"{x:.0f}"


def eta_seconds(elapsed: float, fraction: float) -> float:
    """Time left when ``fraction`` of the work took ``elapsed`` seconds at a constant rate (inf at 0)."""
    return elapsed * (1.0 - fraction) / fraction if fraction > 0 else math.inf


def is_terminal(stream) -> bool:
    isatty = getattr(stream, "isatty", None)
    return bool(isatty and isatty())


class RunProgress:
    """Progress of ``n_steps`` steps of ``n_cases`` cases, starting at ``step0`` (resumed runs).
    ``update(steps_done)`` after every chunk, ``close()`` at the end."""

    def __init__(self, n_steps: int, n_cases: int, *, step0: int = 0, stream=None, enabled: bool = True,
                 width: int = 24, label: str = "run", min_interval: float = 0.5):
        self.n_steps, self.n_cases, self.step0 = max(int(n_steps), 1), int(n_cases), int(step0)
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(enabled) and is_terminal(self.stream)
        self.width, self.label, self.min_interval = int(width), label, float(min_interval)
        self.t0 = time.perf_counter()
        self._clock = None  # (time, steps done) from which the rate is measured: the end of the warm-up
        self._last = -1e9
        self._shown = False

    def start_clock(self, steps_done: int):
        """Measure the rate from now and ``steps_done`` on (e.g. once the kernels are compiled)."""
        self._clock = (time.perf_counter(), int(steps_done))

    def rate(self, steps_done: int) -> float:
        """Case-steps per second since the end of the warm-up; NaN before a step was timed after it."""
        if self._clock is None:
            return math.nan
        t, s = self._clock
        steps = int(steps_done) - s
        return steps * self.n_cases / max(time.perf_counter() - t, 1e-9) if steps > 0 else math.nan

    def line(self, steps_done: int) -> str:
        done = int(steps_done)
        f = min(max(done / self.n_steps, 0.0), 1.0)
        fill = int(f * self.width)
        rate = self.rate(done)
        left = (self.n_steps - done) * self.n_cases / rate if rate > 0 else math.inf
        return (f"{self.label} [{'#' * fill}{'.' * (self.width - fill)}] {100 * f:5.1f}% step {done}/{self.n_steps} "
                f"{format_rate(rate)} case-steps/s elapsed {format_duration(time.perf_counter() - self.t0)} "
                f"ETA {format_duration(left)}")

    def update(self, steps_done: int, force: bool = False):
        if self._clock is None:  # the first chunk (compile on a cold cache) is the warm-up
            self.start_clock(steps_done)
        if not self.enabled:
            return
        now = time.perf_counter()
        if not force and now - self._last < self.min_interval and steps_done < self.n_steps:
            return
        self._last = now
        self.stream.write("\r" + self.line(steps_done) + "  ")
        self.stream.flush()
        self._shown = True

    def close(self):
        if self.enabled and self._shown:
            self.stream.write("\n")
            self.stream.flush()


class ProgressBar:
    """``total`` work items: ``update(n, text)`` after each, ``close()`` at the end; elapsed time and the
    ETA at the mean rate so far."""

    def __init__(self, total: int, label: str = "", stream=None, enabled: bool = True, width: int = 30,
                 min_interval: float = 0.5):
        self.total, self.label, self.width = max(int(total), 1), label, int(width)
        self.stream = stream or sys.stderr
        self.enabled = bool(enabled)
        self.min_interval = float(min_interval)
        self.done = 0
        self.t0 = time.perf_counter()
        self._last = -1e9

    def update(self, n: int = 1, text: str = ""):
        self.done += n
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.done < self.total and now - self._last < self.min_interval:
            return
        self._last = now
        f = self.done / self.total
        fill = int(f * self.width)
        el = now - self.t0
        self.stream.write(f"\r{self.label} [{'#' * fill}{'.' * (self.width - fill)}] {self.done}/{self.total} "
                          f"elapsed {format_duration(el)} ETA {format_duration(eta_seconds(el, f))} {text:30s}")
        self.stream.flush()

    def close(self):
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()
