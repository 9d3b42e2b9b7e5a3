"""The sweep's progress line (``taichi_flutter.runs.sweep_progress``): cases done / total, case-steps/s and an
ETA that counts the steps of running batches (from their checkpoints) from where this sweep started them."""

import io
import time

from taichi_flutter.runs.sweep_progress import SweepProgress


class Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_counts_running_batches_from_where_they_were_resumed():
    s = Tty()
    p = SweepProgress(16, cases_done=8, total_case_steps=8 * 1000, stream=s, min_interval=0.0)
    p.t0 = time.perf_counter() - 10.0                 # 10 s into the sweep
    p.resumed("b001", 8 * 200)                        # 200 steps were done before this sweep
    p.running("b001", 8 * 600)                        # 400 steps x 8 cases in 10 s: 320 case-steps/s
    line = p.line()
    assert line.startswith("sweep: cases 8/16 done,") and "ETA" in line
    assert abs(p.rate() - 320.0) < 5.0                # (600 - 200) x 8 / 10 s, to the clock's drift
    assert "ETA 0:1" in line                          # (8000 - 4800) / 320 = 10 s
    p.batch_done("b001", 8, 8 * 1000)
    assert "cases 16/16 done" in s.getvalue() and p.line().endswith("ETA 0:00")
    assert abs(p.case_steps - 8 * 800) == 0           # the part done before the resume is not this sweep's
    p.close()
    assert s.getvalue().endswith("\n")


def test_not_a_terminal_one_line_per_finished_batch():
    s = io.StringIO()
    p = SweepProgress(4, stream=s)
    p.running("b000", 100)
    assert s.getvalue() == ""
    p.batch_done("b000", 2, 300, failed=True)
    assert s.getvalue().count("\n") == 1 and "cases 2/4 done, 2 failed" in s.getvalue()


def test_batch_first_seen_at_its_last_checkpoint_still_counts_every_step():
    # A slow machine: the watcher first reads the checkpoint the batch wrote at its end. Those steps ran in
    # this sweep, so the rate counts them all (the CI failure of stop 18 gave 0 case-steps/s).
    p = SweepProgress(4, total_case_steps=4 * 500, stream=io.StringIO())
    p.t0 = time.perf_counter() - 5.0
    p.running("b000", 4 * 500)
    p.batch_done("b000", 4, 4 * 500)
    assert p.case_steps == 4 * 500 and abs(p.rate() - 400.0) < 5.0
