"""A study batch is a run spec that runs alone (``run --spec`` gives the study's records bit for bit); it
checkpoints, and ``study --reuse`` resumes a batch interrupted inside it:
the resumed batch equals the uninterrupted one to 1e-12 of each channel's peak (the restart is bitwise,
tests/time/test_results_file.py; the tolerance is the one of tests/cli/test_run_cli.py, whose resume has the
same checkpoint path), and a finished batch is reused (its results file has the batch's spec hash)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from taichi_flutter.cli import main
from taichi_flutter.runs.spec import load_spec
from taichi_flutter.time.results import read_checkpoint, read_results
from tests.helpers.interrupt import interrupted_after_first_checkpoint

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "models/small_suspension/model.toml"
RF = ROOT / "models/aero/truss_girder_synthetic_rf.toml"



def study(out, *extra):
    return ["study", str(MODEL), "--rf", str(RF), "--speeds", "95:105:10", "--modes", "50", "--quick", "--duration",
            "30", "--dampings", "0.003", "--geometries", "stress-stiffening", "--checkpoint-every", "10",
            "--no-progress", "-o", str(out), *extra]


@pytest.mark.slow  # three quick studies (frequency domain each): ~2-3 min with a warm kernel cache
def test_reuse_resumes_an_interrupted_batch(tmp_path, monkeypatch, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    name = "results_stress-stiffening_xi0.003.h5"
    assert main(study(a)) == 0
    # the batch runs from its spec alone (LCO starts from its start_motions file): the same records, bitwise
    # (run --spec resolves the perturbation in its own modal analysis: the frequency-domain problem's call)
    assert main(["run", "--spec", str(a / "results_stress-stiffening_xi0.003.spec.toml"), "-o", str(tmp_path / "c.h5"),
                 "--quiet"]) == 0
    ra, rc = read_results(a / name), read_results(tmp_path / "c.h5")
    assert list(rc.cases["start"]) == list(ra.cases["start"]) and "lco" in list(ra.cases["start"])
    for rec in ("mid_span", "deck"):
        assert np.array_equal(ra.recorders[rec].data, rc.recorders[rec].data), rec
    with interrupted_after_first_checkpoint(monkeypatch):
        main(study(b))
    assert not (b / name).exists()
    part, ck, _ = read_checkpoint(b / "results_stress-stiffening_xi0.003.ckpt.h5")
    assert part.attrs["complete"] is False and 0 < ck["state"].t < 30
    capsys.readouterr()
    assert main(study(b, "--reuse")) == 0
    assert "resuming the batch from its checkpoint" in capsys.readouterr().err
    ra, rb = read_results(a / name), read_results(b / name)
    assert rb.attrs["spec_sha256"] == load_spec(b / "results_stress-stiffening_xi0.003.spec.toml").sha256()
    assert rb.attrs["resumed_from_time"] == pytest.approx(ck["state"].t, rel=1e-12)
    for rec in ("mid_span", "deck"):
        x, y = ra.recorders[rec], rb.recorders[rec]
        assert x.data.shape == y.data.shape and np.array_equal(x.t, y.t)
        scale = np.maximum(np.abs(x.data).max(axis=(0, 1)), 1e-3)
        assert np.all(np.abs(x.data - y.data).max(axis=(0, 1)) <= 1e-12 * scale), rec
    # a finished batch is read back, not run
    capsys.readouterr()
    assert main(study(b, "--reuse")) == 0
    assert "reused" in capsys.readouterr().err


def test_long_batches_run_side_by_side_by_default(monkeypatch):
    """The default of ``study --workers`` (study.batches.study_workers): one batch at a time unless every
    time loop is expected to last LONG_BATCH_S or more, then as many as the cores, never more than the
    batches; an explicit --workers is kept (capped at the batches)."""
    import taichi_flutter.runs.dask_executor as de
    from taichi_flutter.study.batches import LONG_BATCH_S, study_workers

    monkeypatch.setattr(de, "machine_cores", lambda: 4)
    assert study_workers(None, [LONG_BATCH_S, 3 * LONG_BATCH_S]) == 2
    assert study_workers(None, [LONG_BATCH_S] * 6) == 4
    assert study_workers(None, [LONG_BATCH_S * 0.99, 3 * LONG_BATCH_S]) == 1
    assert study_workers(None, []) == 1
    assert study_workers(3, [1.0, 1.0]) == 2 and study_workers(1, [1e4] * 4) == 1
