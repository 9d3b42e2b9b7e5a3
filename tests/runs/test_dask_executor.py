"""The Dask executor's scheduling on a real LocalCluster (taichi_flutter.runs.dask_executor)."""

from taichi_flutter.runs.dask_executor import DaskExecutor


def test_next_task_goes_to_the_first_free_worker():
    """Four tasks of 4, 1, 2 and 0.5 s on two workers, in that order (the study's longest first): each is
    submitted when a worker is free, so the 3rd starts when the 2nd ends (at ~1 s, on its worker) and the
    4th only after that (~3 s), in item order; results come back in item order. Submitted all at once,
    Dask assigns them to the workers at submission (1st and 3rd to one, 2nd and 4th to the other), so the
    4th started at ~1 s, before the 3rd: the paper study's damped large-deformation batch waited so.
    Margins of a second or more, not a timing test."""
    def timed(seconds):
        import os
        import time

        t0 = time.time()
        time.sleep(seconds)
        return seconds, t0, time.time(), os.getpid()

    with DaskExecutor(workers=2) as ex:
        assert ex.slots() == 2
        res = ex.map_cases(timed, [4.0, 1.0, 2.0, 0.5])
    assert [r[0] for r in res] == [4.0, 1.0, 2.0, 0.5]
    start = [r[1] for r in res]
    assert start[2] < start[3] and start[2] < res[0][2], res  # the 3rd before the 4th, beside the 1st
    assert res[2][3] == res[1][3] != res[0][3], res
