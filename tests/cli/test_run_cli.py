"""`taichi-flutter run`: end to end on models/small_suspension (results file readable, per-case parameters,
perturbation amplitudes), clear errors with exit code 2 naming the option and value, and a run interrupted
after a checkpoint and resumed equals the uninterrupted run (1e-12), also when a finished run is extended.

All runs share one solver configuration (2 cases, large deformation, Rayleigh damping, one recorder) so the
kernels compile once (offline cache)."""

import json
import shutil

import h5py
import numpy as np
import pytest

from taichi_flutter.cli import main
from taichi_flutter.time.results import file_sha256, read_checkpoint, read_results
from tests.helpers.paths import SMALL_MODEL as MODEL, SYNTHETIC_RF as RF
from tests.helpers.interrupt import interrupted_after_first_checkpoint

MID = 6  # deck node at x = 0 (mid-span)



def base(out, duration="0.6", *extra):
    return ["run", str(MODEL), "--geometry", "large-deformation", "--duration", duration, "--dt", "auto",
            "--perturb", f"mode=V-S-1,amplitude=0.2:0.4:0.2m,node={MID}", "--damping", "1%",
            "--damping-modes", "V-S-1,V-A-1", "--record", f"nodes={MID},dofs=uz+rx+vz,every=10,name=mid",
            "-o", str(out), "--quiet", *extra]


def test_run_writes_a_readable_results_file(tmp_path):
    out, summary = tmp_path / "r.h5", tmp_path / "r.json"
    assert main(base(out, "0.6", "--json", str(summary))) == 0
    res = read_results(out)
    a = res.attrs
    assert a["complete"] is True and a["geometry"] == "large-deformation" and a["n_cases"] == 2
    assert a["model_sha256"] == file_sha256(MODEL) and a["model_path"] == str(MODEL.resolve())
    assert a["dt"] == pytest.approx(0.8 * a["dt_limit"], rel=1e-12)
    assert a["n_steps"] == round(0.6 / a["dt"]) and a["package_version"]
    rec = res.recorders["mid"]
    assert rec.data.shape == (2, a["n_steps"] // 10 + 1, 3) and rec.dof == ["uz", "rx", "vz"]
    assert list(rec.node_id) == [MID] * 3 and rec.units == ["m", "rad", "m/s"]
    assert np.allclose(np.diff(rec.t), 10 * a["dt"], rtol=1e-9)
    # the perturbation: V-S-1 scaled to 0.2 and 0.4 m at the mid-span node, on top of the dead-load state
    assert rec.data[1, 0, 0] - rec.data[0, 0, 0] == pytest.approx(0.2, abs=1e-9)
    assert list(res.cases["perturb_amplitude"]) == [0.2, 0.4]
    assert list(res.cases["perturb_mode"]) == ["V-S-1", "V-S-1"] and list(res.cases["perturb_node_id"]) == [MID, MID]
    assert np.all(res.cases["damping_ratio"] == 0.01) and np.all(res.cases["rayleigh_beta"] > 0)
    assert np.all(np.isnan(res.cases["wind_speed"]))
    assert len(res.instabilities["case"]) == 0
    # it moves: V-S-1 at 0.24 Hz, 0.6 s is about half a quarter period, the mid-span comes down
    assert np.all(rec.data[:, -1, 0] < rec.data[:, 0, 0])
    data = json.loads(summary.read_text())
    assert data["n_cases"] == 2 and data["results"] == str(out) and data["case_steps_per_s"] > 0
    assert data["cases"][1]["perturb_amplitude"] == 0.4 and data["cases"][0]["wind_speed"] is None
    assert data["cases"][0]["amplitude"]["mid"]["node 6 uz"] > 0
    with h5py.File(out, "r") as f:  # without this package
        assert f["recorders/mid/data"].attrs["dims"] == "case,time,channel"


@pytest.mark.parametrize("extra, needles", [
    (["--perturb", "mode=T-X-1,amplitude=1deg"], ["--perturb 'mode=T-X-1,amplitude=1deg'", "unknown mode 'T-X-1'",
                                                  "V-S-1"]),
    (["--perturb", "T-S-1:0.5deg"], ["--perturb 'T-S-1:0.5deg'", "key=value"]),
    (["--perturb", "mode=V-S-1,amplitude=0.5"], ["amplitude '0.5'", "unit"]),
    (["--perturb", "mode=V-S-1,amplitude=1m,colour=red"], ["unknown key 'colour'"]),
    (["--dt", "0.01"], ["--dt 0.01", "critical time step", "--dt auto"]),
    (["--dt", "fast"], ["--dt 'fast'"]),
    (["--speeds", "30:40:2"], ["--speeds needs --rf"]),
    (["--damping", "0.003", "--damping-modes", "V-S-1"], ["--damping-modes 'V-S-1'", "two modes"]),
    (["--record", "nodes=mid,dofs=uz+tz"], ["--record 'nodes=mid,dofs=uz+tz'", "unknown dof 'tz'"]),
    (["--record", "nodes=mid,every=10,every=20"], ["--record 'nodes=mid,every=10,every=20'", "key 'every' given twice"]),
    (["--record", "nodes=mid,dofs=uz+lift"], ["--record 'nodes=mid,dofs=uz+lift'", "lift", "need a run with wind"]),
    (["--resume"], ["--resume", "no checkpoint file"]),
    (["--cases", "3", "--perturb", "mode=V-S-1,amplitude=0.1:0.2:0.1m"], ["--cases 3", "give --cases 2"]),
])
def test_bad_input_exit_code_2(tmp_path, capsys, extra, needles):
    argv = ["run", str(MODEL), "--duration", "0.1", "--geometry", "stress-stiffening", "-o", str(tmp_path / "x.h5"),
            "--quiet", "--modes", "10", *extra]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("taichi-flutter run: error: ")
    for needle in needles:
        assert needle in err, (needle, err)
    assert not (tmp_path / "x.h5").exists()



@pytest.fixture()
def same_modes(monkeypatch):
    """Every run in this process gets the modal analysis of the first (it saves the repeated eigensolves;
    the start vector of ARPACK is fixed, so the modes, and the runs started from them, are the same with or
    without it)."""
    from taichi_flutter.fem import modal

    real, memo = modal.modal_analysis, {}

    def cached(system, n_modes, **kw):
        key = (system.model.name, n_modes, kw.get("geometry"))
        if key not in memo:
            memo[key] = real(system, n_modes, **kw)
        return memo[key]

    monkeypatch.setattr(modal, "modal_analysis", cached)


def test_resume_equals_uninterrupted(tmp_path, monkeypatch, same_modes):
    """Checkpoints every 0.2 s; run B is killed right after its first checkpoint (t = 0.2 s) and resumed:
    the recorders and the final solver state equal run A's (uninterrupted) to 1e-12 (the restart itself is
    bitwise: tests/time/test_results_file.py)."""
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    assert main(base(a, "0.6", "--checkpoint-every", "0.2")) == 0

    with interrupted_after_first_checkpoint(monkeypatch):
        main(base(b, "0.6", "--checkpoint-every", "0.2"))
    assert not b.exists()
    part, ck, _ = read_checkpoint(tmp_path / "b.ckpt.h5")
    assert part.attrs["complete"] is False and ck["state"].t == pytest.approx(0.2, abs=part.attrs["dt"])
    assert main(base(b, "0.6", "--checkpoint-every", "0.2", "--resume")) == 0

    ra, rb = read_results(a), read_results(b)
    assert rb.attrs["resumed_from_time"] == pytest.approx(ck["state"].t, rel=1e-12)
    _same(ra, rb)
    _, cka, _ = read_checkpoint(tmp_path / "a.ckpt.h5")
    _, ckb, _ = read_checkpoint(tmp_path / "b.ckpt.h5")
    assert cka["state"].step == ckb["state"].step == ra.attrs["n_steps"]
    for key in ("u", "R", "v", "omega"):
        x, y = getattr(cka["state"], key), getattr(ckb["state"], key)
        assert np.abs(x - y).max() <= 1e-12 * np.abs(x).max(), key

    # a finished run extended with --resume and a longer --duration equals the longer run
    c, d = tmp_path / "c.h5", tmp_path / "d.h5"
    assert main(base(c, "0.9")) == 0
    shutil.copy(tmp_path / "a.ckpt.h5", tmp_path / "d.ckpt.h5")
    assert main(base(d, "0.9", "--checkpoint-every", "0.2", "--resume")) == 0
    _same(read_results(c), read_results(d))

    # options that differ from the checkpoint's are refused
    bad = base(d, "0.9", "--resume")
    bad[bad.index("1%")] = "2%"
    assert main(bad) == 2


def _same(ra, rb):
    x, y = ra.recorders["mid"], rb.recorders["mid"]
    assert x.data.shape == y.data.shape
    assert np.abs(x.t - y.t).max() <= 1e-12 * x.t.max()
    # 1e-12 of each channel's peak, floored at 1e-3 (m, rad, m/s: rx of a vertical mode is round-off itself)
    scale = np.maximum(np.abs(x.data).max(axis=(0, 1)), 1e-3)
    assert np.all(np.abs(x.data - y.data).max(axis=(0, 1)) <= 1e-12 * scale)


@pytest.mark.slow  # compiles its own large-deformation + self-excited-forces kernel (2-10 min cold); the plug-in
# state round trip is in the default suite (tests/time/test_self_excited.py), resume without wind too
def test_wind_cases_and_resume_with_lag_states(tmp_path, monkeypatch, same_modes):
    """--rf/--speeds: one set of cases per speed with the self-excited forces (RF lag states and amplitude tracker
    on the deck), the plug-in report in the file; interrupted after a checkpoint and resumed (the plug-in's
    get_state/set_state) it equals the uninterrupted run to 1e-12."""
    wind = ["--rf", str(RF), "--speeds", "20,40", "--checkpoint-every", "0.2"]
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    assert main(base(a, "0.5", *wind)) == 0
    ra = read_results(a)
    # speeds x perturbation amplitudes, speed slowest
    assert list(ra.cases["wind_speed"]) == [20.0, 20.0, 40.0, 40.0] and ra.attrs["rf_sha256"] == file_sha256(RF)
    assert list(ra.cases["perturb_amplitude"]) == [0.2, 0.4, 0.2, 0.4]
    pl = ra.plugins[0]
    assert pl["name"] == "SelfExcitedForces" and [c["speed"] for c in pl["report"]["cases"]] == [20, 20, 40, 40]
    assert pl["tracked_amplitude"].shape == (4, len(pl["deck_node_id"]))
    with interrupted_after_first_checkpoint(monkeypatch):
        main(base(b, "0.5", *wind))
    assert main(base(b, "0.5", *wind, "--resume")) == 0
    rb = read_results(b)
    _same(ra, rb)
    assert rb.attrs["resumed_from_time"] > 0
    _, cka, _ = read_checkpoint(tmp_path / "a.ckpt.h5")
    _, ckb, _ = read_checkpoint(tmp_path / "b.ckpt.h5")
    for key in ("lag_states", "tracker", "aux"):
        x, y = cka["plugins"][0][key], ckb["plugins"][0][key]
        assert np.abs(x - y).max() <= 1e-12 * max(np.abs(x).max(), 1e-30), key
