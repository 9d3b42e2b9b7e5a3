"""``taichi-flutter study --quick`` on models/small_suspension end to end (one damping ratio: each ratio is its own
batch and compile): every promised file, a readable results file per geometry, the summary's keys; bad input
exits 2 naming the option."""

from __future__ import annotations

import json

import numpy as np
import pytest

from taichi_flutter.cli import main
from tests.helpers.paths import SMALL_MODEL as MODEL, SYNTHETIC_RF as RF
from tests.helpers.interrupt import interrupted_after_first_checkpoint


def test_quick_study_writes_every_file(tmp_path):
    from taichi_flutter.time.results import read_results

    out = tmp_path / "study"
    rc = main(["study", str(MODEL), "--rf", str(RF), "--speeds", "85:105:5", "--modes", "50", "--quick",
               "--duration", "30", "--dampings", "0.003", "--no-progress", "-o", str(out)])
    assert rc == 0
    for name in ("summary.json", "report.md", "lco_amplitude.png", "mid_span_histories.png",
                 "span_amplitude_and_mean.png", "spectrograms.png", "harmonics_and_work.png",
                 "results_stress-stiffening_xi0.003.h5", "results_large-deformation_xi0.003.h5"):
        assert (out / name).stat().st_size > 0, name
    s = json.loads((out / "summary.json").read_text())
    assert s["config"]["speeds"] == [85.0, 95.0, 105.0]  # --quick: three of the five speeds
    assert set(s["time_domain"]) == {"stress-stiffening", "large-deformation"}
    cases = s["time_domain"]["large-deformation"]
    assert len(cases) == 3 and {c["damping"] for c in cases} == {0.003}
    top = [c for c in cases if c["speed"] == 105.0][0]
    assert top["oscillating"] and top["alpha_amplitude_deg"] > 0.5  # far above the flutter speed: grows
    assert s["frequency_domain"]["0.003"]["critical_speed"] < 105.0  # consistent: it grows in the time domain
    assert set(s["work"]) <= {"stress-stiffening", "large-deformation"}
    for w in s["work"].values():  # from the forces the solver applied, with its energy account (issue 13)
        eb = w["energy_balance"]
        assert {"aero_work_J", "damping_J", "energy_change_J", "relative_error", "window_s"} <= set(eb)
        assert eb["relative_error"] <= 0.01 and eb["damping_J"] > 0
        assert len(w["drag_on_p"]["mean_work_J"]) == len(w["moment_on_alpha"]["sign_resolved"]) == 6
    res = read_results(out / "results_large-deformation_xi0.003.h5")
    mid = res.recorders["mid_span"]
    assert mid.data.shape[0] == 3 and mid.dof == ["uz", "uy", "rx"] and mid.units == ["m", "m", "rad"]
    np.testing.assert_allclose(res.cases["wind_speed"], [85, 95, 105])
    np.testing.assert_allclose(res.cases["damping_ratio"], 0.003)
    assert res.recorders["deck"].data.shape[2] == 3 * len(res.plugins[0]["deck_node_id"])
    assert res.recorders["deck_forces"].dof[:6] == ["lift", "drag", "moment", "hdot", "pdot", "alphadot"]
    assert res.plugins[0]["energy_account"].shape[0] == 3
    report = (out / "report.md").read_text()
    assert "## Frequency domain" in report and "## Time domain" in report and "## What the numbers say" in report
    # --start lco (default): a speed starts in the frequency-domain LCO exactly where that has a stable LCO,
    # at its amplitude at x_max (torsion there at t = 0, zero phase)
    lcos = {lc["speed"]: lc["amplitude_deg"] for lc in s["frequency_domain"]["0.003"]["lco"] if lc["stable"]}
    kinds = [str(k) for k in res.cases["start"]]
    assert kinds == ["lco" if U in lcos else "perturbation" for U in (85.0, 95.0, 105.0)]
    deck = res.recorders["deck"]
    for c, U in enumerate((85.0, 95.0, 105.0)):
        if U in lcos:
            assert np.rad2deg(res.cases["start_amplitude"][c]) == pytest.approx(lcos[U], rel=1e-12)
            assert np.rad2deg(np.abs(deck.data[c, 0, 2::3]).max()) >= lcos[U] * (1 - 1e-6)
    # --reuse: the batches come from the results files (no run): the same numbers
    rc = main(["study", str(MODEL), "--rf", str(RF), "--speeds", "85:105:5", "--modes", "50", "--quick",
               "--duration", "30", "--dampings", "0.003", "--no-progress", "--reuse", "-o", str(out)])
    assert rc == 0
    again = json.loads((out / "summary.json").read_text())
    assert again["time_domain"] == s["time_domain"]


def test_study_bad_input_exits_2(tmp_path, capsys):
    rc = main(["study", str(MODEL), "--rf", str(RF), "--speeds", "90:80:5", "-o", str(tmp_path)])
    assert rc == 2 and "--speeds" in capsys.readouterr().err
    rc = main(["study", str(MODEL), "--rf", str(RF), "--speeds", "80:90:5", "--dampings", "zero", "-o", str(tmp_path)])
    assert rc == 2 and "--dampings 'zero'" in capsys.readouterr().err
    rc = main(["study", str(MODEL), "--rf", str(RF), "--speeds", "80:90:5", "--start", "lco:x", "-o", str(tmp_path)])
    assert rc == 2 and "--start 'lco:x'" in capsys.readouterr().err
    rc = main(["study", str(MODEL), "--rf", str(RF), "--speeds", "80:90:5", "--start", "random", "-o", str(tmp_path)])
    assert rc == 2 and "start 'random'" in capsys.readouterr().err
    # --workers/--scheduler checked before anything is computed (nothing is written)
    rc = main(["study", str(MODEL), "--rf", str(RF), "--speeds", "80:90:5", "--workers", "0", "-o", str(tmp_path / "w")])
    assert rc == 2 and "--workers 0" in capsys.readouterr().err and not (tmp_path / "w").exists()
    rc = main(["study", str(MODEL), "--rf", str(RF), "--speeds", "80:90:5", "--workers", "2", "--scheduler",
               "tcp://127.0.0.1:1", "-o", str(tmp_path / "w")])
    assert rc == 2 and "--scheduler" in capsys.readouterr().err and not (tmp_path / "w").exists()



QUICK = ["study", str(MODEL), "--rf", str(RF), "--speeds", "85:105:5", "--modes", "50", "--quick",
         "--duration", "10", "--dampings", "0.003", "--no-progress"]


@pytest.fixture(scope="module")
def sequential_and_concurrent(tmp_path_factory):
    """The same quick study (2 batches: stress-stiffening and large-deformation at xi = 0.003, 3 cases x 10 s)
    one batch after another in this process (--workers 1) and concurrently, each batch a `run --spec`
    subprocess on a 2-worker LocalCluster with 1 Taichi thread (--workers 2)."""
    root = tmp_path_factory.mktemp("study_workers")
    seq, con = root / "seq", root / "con"
    assert main(QUICK + ["--workers", "1", "-o", str(seq)]) == 0
    assert main(QUICK + ["--workers", "2", "-o", str(con)]) == 0
    return seq, con


def test_concurrent_study_equals_sequential(sequential_and_concurrent):
    """The concurrent study's records equal the sequential study's bit for bit (the same specs, the same code,
    the same lanes where both run one thread: the explicit solver's lanes do not interact and its kernels do
    no cross-thread reduction, so the process a batch runs in changes nothing), hence the same analysis. The
    reference is the in-process run, which shares no process, executor or thread count with the other.
    A 10 s record is shorter than one spectrogram window (12 cycles of the flutter frequency): the study
    warns, naming the record's and the window's length, and skips that figure instead of failing (exit 2)."""
    from dataclasses import replace

    from taichi_flutter.runs.spec import load_spec
    from taichi_flutter.time.results import read_results

    seq, con = sequential_and_concurrent
    for geom in ("stress-stiffening", "large-deformation"):
        name = f"results_{geom}_xi0.003.h5"
        a, b = read_results(seq / name), read_results(con / name)
        sa, sb = (load_spec(d / f"results_{geom}_xi0.003.spec.toml") for d in (seq, con))
        assert a.attrs["spec_sha256"] == sa.sha256() and b.attrs["spec_sha256"] == sb.sha256()
        # the same spec but for the LCO starts' file, which lives in each OUTDIR (same motions: same SHA-256)
        assert replace(sa, start_motions=None) == replace(sb, start_motions=None)
        assert set(a.recorders) == set(b.recorders) == {"mid_span", "deck", "deck_forces"}
        # one thread each under pytest-xdist (the session's share of 2 cores, the executor's): the same
        # blocks. An in-process study with more threads narrows the lanes: round-off equal only
        # (docs/explicit-solver.md), which this bitwise test does not cover
        if a.attrs["lanes"] != b.attrs["lanes"]:
            pytest.skip(f"the in-process batches ran {a.attrs['lanes']} lanes, "
                        f"the concurrent ones {b.attrs['lanes']}")
        for k in a.recorders:
            np.testing.assert_array_equal(a.recorders[k].t, b.recorders[k].t)
            np.testing.assert_array_equal(a.recorders[k].data, b.recorders[k].data)
        np.testing.assert_array_equal(a.plugins[0]["tracked_amplitude"], b.plugins[0]["tracked_amplitude"])
        for k in ("wind_speed", "start_amplitude", "rayleigh_alpha", "rayleigh_beta"):
            np.testing.assert_array_equal(a.cases[k], b.cases[k])
        assert (con / f"results_{geom}_xi0.003.log").is_file() and not (seq / f"results_{geom}_xi0.003.log").exists()
    s, c = (json.loads((d / "summary.json").read_text()) for d in (seq, con))
    assert s["time_domain"] == c["time_domain"] and s["work"] == c["work"] and s["warnings"] == c["warnings"]
    short = [w for w in s["warnings"] if "spectrogram window" in w]
    assert short and all(" samples (" in w and "no spectrogram" in w for w in short)
    assert not (seq / "spectrograms.png").exists() and (seq / "mid_span_histories.png").stat().st_size > 0


def test_failed_batch_named_others_kept_interrupted_resumed(sequential_and_concurrent, tmp_path, monkeypatch):
    """Two batches on the executor with --reuse: one interrupted after its first checkpoint (t = 5 s of 10), the
    other a spec file that does not parse. BatchesFailed names the broken batch (and its log); the
    interrupted one resumes from its checkpoint in its `run --spec --resume` subprocess and equals the
    study's uninterrupted batch to 1e-12 of each channel's peak (the restart is bitwise,
    tests/time/test_results_file.py; the tolerance is tests/runs/test_study_batches.py's, whose resume takes
    the same checkpoint path; the segments' times may differ in the last bits)."""
    from dataclasses import replace

    from taichi_flutter.model.toml_io import load_model
    from taichi_flutter.runs.spec import dump_spec, load_spec
    from taichi_flutter.study.batches import BatchesFailed, StudyBatch, run_batches
    from taichi_flutter.study.config import StudyConfig
    from taichi_flutter.study.time_cases import BatchPlan
    from taichi_flutter.time.results import read_checkpoint, read_results

    _, con = sequential_and_concurrent
    config = StudyConfig(str(MODEL), str(RF), [85.0, 95.0, 105.0], dampings=(0.003,), duration=10.0, reuse=True)
    batches = []
    for geom in ("stress-stiffening", "large-deformation"):
        spec = replace(load_spec(con / f"results_{geom}_xi0.003.spec.toml"), checkpoint_every=5.0)
        batches.append(StudyBatch(geom, 0.003, BatchPlan(spec, None), tmp_path / f"results_{geom}_xi0.003.h5"))
    first = batches[0]
    dump_spec(first.plan.spec, first.spec_path)
    batches[1].spec_path.write_text("spec_version = [\n")
    with interrupted_after_first_checkpoint(monkeypatch):
        main(["run", "--spec", str(first.spec_path), "-o", str(first.path), "--quiet"])
    t_ck = read_checkpoint(tmp_path / "results_stress-stiffening_xi0.003.ckpt.h5")[1]["state"].t
    assert not first.path.exists() and 0 < t_ck < 10
    logs = []
    with pytest.raises(BatchesFailed) as err:
        run_batches(load_model(MODEL), config, batches, workers=2, log=logs.append)
    assert list(err.value.failures) == ["large-deformation xi = 0.003"]
    assert "results_large-deformation_xi0.003.log" in err.value.failures["large-deformation xi = 0.003"]
    assert any("large-deformation xi = 0.003: FAILED" in s for s in logs)
    assert "stress-stiffening xi = 0.003: resuming the batch from its checkpoint" in logs
    a, b = (read_results(d / "results_stress-stiffening_xi0.003.h5") for d in (tmp_path, con))
    assert a.attrs["resumed_from_time"] == pytest.approx(t_ck, rel=1e-12)
    for rec in ("mid_span", "deck"):
        x, y = a.recorders[rec], b.recorders[rec]
        assert x.data.shape == y.data.shape
        scale = np.maximum(np.abs(y.data).max(axis=(0, 1)), 1e-3)
        assert np.all(np.abs(x.data - y.data).max(axis=(0, 1)) <= 1e-12 * scale), rec
