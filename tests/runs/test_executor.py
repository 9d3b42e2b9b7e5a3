"""The run layer's executor (taichi_flutter.runs.executor): results in item order, a failing item gives a
CaseFailed in its place while the others go on (in this process and in fresh worker processes), and the
implicit driver reports a case whose process raised as a failed case (step 0, NaN samples) without losing the
others."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from taichi_flutter.cli import main
from taichi_flutter.runs.executor import CaseFailed, LocalExecutor
from taichi_flutter.time.results import read_results

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "models/small_suspension/model.toml"


def square_or_fail(x):
    if x == 3:
        raise ValueError("three is bad on purpose")
    return x * x


@pytest.mark.parametrize("processes", [1, 2])
def test_a_failing_item_gives_case_failed_and_the_others_go_on(processes):
    out = LocalExecutor(processes, progress=False).map_cases(square_or_fail, [1, 2, 3, 4])
    assert out[:2] == [1, 4] and out[3] == 16
    assert isinstance(out[2], CaseFailed) and out[2].index == 2
    assert out[2].error == "ValueError: three is bad on purpose"
    assert "Traceback" in out[2].traceback
    assert LocalExecutor(processes, progress=False).map_cases(square_or_fail, []) == []
    with pytest.raises(ValueError, match="processes must be >= 1"):
        LocalExecutor(0)


def test_implicit_case_whose_process_raised_is_a_failed_case(tmp_path, monkeypatch, capsys):
    from taichi_flutter.runs import implicit_driver

    real = implicit_driver.run_case

    def broken(job):
        if job.case == 1:
            raise OSError("disk on fire (made to fail by the test)")
        return real(job)

    monkeypatch.setattr(implicit_driver, "run_case", broken)
    out = tmp_path / "r.h5"
    argv = ["run", str(MODEL), "--geometry", "stress-stiffening", "--duration", "0.25", "--integrator", "newmark",
            "--dt", "0.05", "--perturb", "mode=V-S-1,amplitude=0.1:0.2:0.1m,node=6", "--record",
            "nodes=6,dofs=uz,every=1,name=mid", "--processes", "1", "--modes", "10", "-o", str(out)]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert "warning: case 1: stopped at t = 0 s (step 0), node -1: the case's process failed: OSError: disk on fire" \
        in err, err
    res = read_results(out)
    data = res.recorders["mid"].data
    assert np.all(np.isfinite(data[0])) and np.all(np.isnan(data[1]))
    assert list(res.instabilities["case"]) == [1] and list(res.instabilities["step"]) == [0]
    assert res.cases["failure"][0] == "" and "disk on fire" in res.cases["failure"][1]
    assert list(res.cases["steps"]) == [5, 0]
