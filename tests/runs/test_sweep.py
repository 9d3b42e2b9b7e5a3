"""``taichi-flutter sweep`` on a real 2-worker Dask LocalCluster (models/small_suspension, 0.1 s per case):

* the ensemble equals the same cases run by one ``taichi-flutter run`` at the sweep's time step, bitwise
  per case (explicit: each case is a SIMD lane whose arithmetic does not depend on the other lanes, so
  batching may not change a bit; both runs in fresh processes with one Taichi thread and one BLAS thread,
  so the modal analyses behind the damping and the perturbation are the same), and it opens with xarray
  with the per-case coordinates;
* a batch subprocess killed with SIGKILL after its first checkpoint is retried by Dask, resumes from the
  checkpoint, and the sweep's ensemble equals the uninterrupted one bitwise (the restart is bitwise:
  tests/time/test_results_file.py);
* a rerun after completion runs nothing; after a lost batch, only that batch;
* bad options and specs give clear errors (exit 2) before anything runs.

The solver configuration (2 cases per batch, large deformation, Rayleigh damping, one recorder) is the one
of tests/cli/test_run_cli.py, so the kernels compile once (offline cache)."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import distributed  # noqa: F401  (a dependency: a broken install fails here, it is not skipped)
import numpy as np
import psutil
import pytest
import xarray as xr

from taichi_flutter.cli import main
from taichi_flutter.time.results import read_results

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "models/small_suspension/model.toml"
RF = ROOT / "models/aero/truss_girder_synthetic_rf.toml"
MID = 6
DURATION = "0.1"
CASE_OPTIONS = ["--perturb", f"mode=V-S-1,amplitude=0.2:0.4:0.2m,node={MID}", "--damping-modes", "V-S-1,V-A-1",
                "--record", f"nodes={MID},dofs=uz+rx+vz,every=10,name=mid"]
SWEEP_DAMPINGS = "0.01,0.02"


def _env():
    env = dict(os.environ, TI_CPU_MAX_NUM_THREADS="1", OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               MKL_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def sweep_args(outdir, *extra):
    return ["sweep", str(MODEL), "--geometries", "large-deformation", "--duration", DURATION, "--dampings",
            SWEEP_DAMPINGS, *CASE_OPTIONS, "--batch-size", "2", "--workers", "2", "-o", str(outdir), *extra]


def cli(args, **kw):
    """``taichi-flutter ARGS`` in a fresh process (Taichi owns that process's main thread)."""
    return subprocess.run([sys.executable, "-m", "taichi_flutter.cli", *args], env=_env(), capture_output=True,
                          text=True, **kw)


@pytest.fixture(scope="module")
def first_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "out"
    p = cli(sweep_args(out, "--json", str(out.parent / "s.json")))
    assert p.returncode == 0, p.stderr
    return out, json.loads((out.parent / "s.json").read_text()), p.stderr


def test_sweep_equals_one_run_and_opens_with_xarray(first_sweep, tmp_path):
    out, summary, stderr = first_sweep
    assert summary["cases"] == 4 and summary["batches"] == 2 and summary["workers"] == 2
    assert summary["skipped_batches"] == [] and summary["failed_cases"] == []
    assert summary["ensemble"] == str(out / "ensemble.nc") and summary["case_steps_per_s"] > 0
    assert "sweep: cases 4/4 done" in stderr and "case-steps/s" in stderr and "ETA" in stderr
    ref = tmp_path / "ref.h5"
    p = cli(["run", str(MODEL), "--geometry", "large-deformation", "--duration", DURATION, "--damping",
             SWEEP_DAMPINGS, *CASE_OPTIONS, "--dt", repr(summary["dt"]), "-o", str(ref), "--quiet"])
    assert p.returncode == 0, p.stderr
    r = read_results(ref)
    with xr.open_dataset(out / "ensemble.nc", engine="h5netcdf") as ens:
        assert ens["data"].dims == ("case", "time", "channel")
        for name in ("wind_speed", "damping_ratio", "geometry", "integrator", "rf_sha256", "perturbation",
                     "batch", "spec_sha256"):
            assert ens[name].dims == ("case",), name
        assert list(ens["batch"].values) == ["b000", "b000", "b001", "b001"]
        assert list(ens["geometry"].values) == ["large-deformation"] * 4
        assert list(ens["integrator"].values) == ["explicit"] * 4
        assert np.array_equal(ens["damping_ratio"].values, r.cases["damping_ratio"])
        assert list(ens["perturbation"].values) == list(r.cases["perturbation"])
        # sample times: the same steps; the batch accumulates time per checkpoint segment, the run in one
        # segment, so they agree to round-off of t (measured 1.4e-17 s = 1 ulp), not bitwise
        assert np.abs(ens["time"].values - r.recorders["mid"].t).max() <= 1e-9 * r.attrs["dt"]
        assert list(ens["channel_label"].values) == r.recorders["mid"].labels
        assert np.array_equal(ens["data"].values, r.recorders["mid"].data)  # bitwise, every case
        assert np.array_equal(ens["rayleigh_beta"].values, r.cases["rayleigh_beta"])
        assert float(ens["dt"].values[0]) == r.attrs["dt"]
    for b in ("b000", "b001"):
        assert read_results(out / "batches" / f"{b}.h5").attrs["spec_sha256"]


def test_implicit_sweep_equals_one_run(tmp_path):
    """--integrator hht: one case per batch (each batch runs its case in its worker's process), the ensemble
    equals one `run` of both cases bitwise (the implicit solver is SciPy per case, nothing shared: a case
    gives the same numbers alone as in a pool, tests/time/test_implicit_pool.py)."""
    opts = ["--perturb", f"mode=V-S-1,amplitude=0.2:0.4:0.2m,node={MID}", "--damping-modes", "V-S-1,V-A-1",
            "--record", f"nodes={MID},dofs=uz+rx+vz,every=1,name=mid", "--integrator", "hht", "--dt", "0.05",
            "--duration", "0.5"]
    out = tmp_path / "out"
    p = cli(["sweep", str(MODEL), "--geometries", "large-deformation", "--dampings", "0.01", *opts,
             "--batch-size", "1", "--workers", "2", "-o", str(out), "--quiet"])
    assert p.returncode == 0, p.stderr
    p = cli(["run", str(MODEL), "--geometry", "large-deformation", "--damping", "0.01", *opts, "-o",
             str(tmp_path / "ref.h5"), "--quiet"])
    assert p.returncode == 0, p.stderr
    r = read_results(tmp_path / "ref.h5")
    with xr.open_dataset(out / "ensemble.nc", engine="h5netcdf") as ens:
        assert list(ens["integrator"].values) == ["hht", "hht"] and list(ens["batch"].values) == ["b000", "b001"]
        assert np.array_equal(ens["time"].values, r.recorders["mid"].t)
        assert np.array_equal(ens["data"].values, r.recorders["mid"].data)


def test_rerun_after_completion_runs_nothing(first_sweep, tmp_path):
    out, summary, _ = first_sweep
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    mtimes = {p.name: p.stat().st_mtime_ns for p in (copy / "batches").glob("*.h5")}
    assert main(sweep_args(copy, "--json", str(tmp_path / "again.json"), "--quiet")) == 0
    again = json.loads((tmp_path / "again.json").read_text())
    assert again["skipped_batches"] == ["b000", "b001"] and again["workers"] == 0
    assert {p.name: p.stat().st_mtime_ns for p in (copy / "batches").glob("*.h5")} == mtimes
    # a lost batch: only that one runs again (--resume: the same rule)
    (copy / "batches/b001.h5").unlink()
    (copy / "batches/b001.ckpt.h5").unlink()
    p = cli(sweep_args(copy, "--json", str(tmp_path / "third.json"), "--resume", "--quiet"))
    assert p.returncode == 0, p.stderr
    third = json.loads((tmp_path / "third.json").read_text())
    assert third["skipped_batches"] == ["b000"]
    assert (copy / "batches/b000.h5").stat().st_mtime_ns == mtimes["b000.h5"]
    with xr.open_dataset(out / "ensemble.nc", engine="h5netcdf") as a, \
            xr.open_dataset(copy / "ensemble.nc", engine="h5netcdf") as b:
        assert np.array_equal(a["data"].values, b["data"].values)


def _batch_process(outdir, batch):
    spec = str(outdir / "batches" / f"{batch}.toml")
    for proc in psutil.process_iter(["cmdline"]):
        cmd = proc.info["cmdline"] or []
        if spec in cmd and "run" in cmd:
            return proc
    return None


@pytest.mark.parametrize("victim_kind", ["batch subprocess", "dask worker"])
def test_killed_batch_is_retried_from_its_checkpoint(first_sweep, tmp_path, victim_kind):
    """SIGKILL after b000's first checkpoint, to its batch subprocess (the task fails: Dask retries it) or to
    the Dask worker running it (the subprocess dies with it; the scheduler reschedules the task on the
    restarted worker): the new attempt resumes from the checkpoint."""
    out, summary, _ = first_sweep
    killed = tmp_path / "out"
    sweep = subprocess.Popen([sys.executable, "-m", "taichi_flutter.cli", *sweep_args(killed, "--quiet",
                              "--checkpoint-every", "0.02", "--dt", repr(summary["dt"]))], env=_env(), stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    ckpt, victim, t0 = killed / "batches/b000.ckpt.h5", None, time.time()
    while victim is None and time.time() - t0 < 240 and sweep.poll() is None:
        if ckpt.exists() and not (killed / "batches/b000.h5").exists():
            victim = _batch_process(killed, "b000")
        time.sleep(0.05)
    assert victim is not None, "b000 finished before it could be killed"
    if victim_kind == "dask worker":
        batch, victim = victim, victim.parent()
        assert "distributed" in " ".join(victim.cmdline()) or "multiprocessing" in " ".join(victim.cmdline())
    victim.send_signal(signal.SIGKILL)
    if victim_kind == "dask worker":
        batch.wait(timeout=10)  # PR_SET_PDEATHSIG: no orphan goes on writing b000's files
    _, err = sweep.communicate(timeout=300)
    assert sweep.returncode == 0, err
    log = (killed / "batches/b000.log").read_text()
    assert log.count("--- ") == 2 and "resuming" in log
    assert read_results(killed / "batches/b000.h5").attrs["resumed_from_time"] > 0
    with xr.open_dataset(out / "ensemble.nc", engine="h5netcdf") as a, \
            xr.open_dataset(killed / "ensemble.nc", engine="h5netcdf") as b:
        assert np.array_equal(a["data"].values, b["data"].values)  # bitwise, as if never killed


def test_a_failing_batch_does_not_stop_the_others(first_sweep, tmp_path):
    """A batch that fails in its worker (an unknown mode label, found by its modal analysis: exit 2, not
    retried) is reported, the sweep exits 1, and the finished batch is in the ensemble, equal to the same
    cases of the first sweep bitwise."""
    out, summary, _ = first_sweep
    args = ["sweep", str(MODEL), "--geometries", "large-deformation", "--duration", DURATION, "--dampings", "0.01",
            *CASE_OPTIONS, "--perturb", "mode=X-Y-9,amplitude=0.1m", "--dt", repr(summary["dt"]), "--batch-size", "2",
            "--workers", "2", "-o", str(tmp_path / "out"), "--json", str(tmp_path / "s.json"), "--quiet"]
    p = cli(args)
    assert p.returncode == 1 and "1 batches failed: b001" in p.stderr, p.stderr
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["failed_batches"] == ["b001"] and len(s["failed_cases"]) == 1
    assert s["failed_cases"][0]["case"] is None and "X-Y-9" in s["failed_cases"][0]["reason"]
    with xr.open_dataset(out / "ensemble.nc", engine="h5netcdf") as a, \
            xr.open_dataset(tmp_path / "out/ensemble.nc", engine="h5netcdf") as b:
        assert list(b["batch"].values) == ["b000", "b000"]
        assert np.array_equal(a["data"].values[:2], b["data"].values)


@pytest.mark.parametrize("extra, needles", [
    (["--geometries", "twisted"], ["--geometries", "twisted", "unknown geometry"]),
    (["--integrator", "leapfrog"], ["--integrator", "leapfrog", "unknown integrator"]),
    (["--rf", "missing_rf.toml", "--speeds", "20"], ["--rf", "missing_rf.toml", "no such file"]),
    (["--batch-size", "0"], ["--batch-size", "0"]),
    (["--workers", "0"], ["--workers", "0"]),
    (["--scheduler", "tcp://127.0.0.1:1"], ["--workers N", "--scheduler", "not both"]),
])
def test_bad_options_exit_2(tmp_path, capsys, extra, needles):
    args = sweep_args(tmp_path / "out") + extra
    assert main(args) == 2
    err = capsys.readouterr().err
    assert all(n in err for n in needles), err
    assert not (tmp_path / "out/batches").exists() or not list((tmp_path / "out/batches").glob("*.h5"))


def test_second_sweep_on_one_outdir_refused(tmp_path, capsys):
    """OUTDIR is locked for the whole sweep (OUTDIR/.lock, the lock a running sweep holds): a second sweep on
    it is refused, exit 2, one line naming OUTDIR and the holder's PID, before anything is planned; an OUTDIR
    that is a file and a --json under a file are refused the same way."""
    from taichi_flutter.io.output_guard import OutputLock

    out = tmp_path / "out"
    out.mkdir()
    lock = OutputLock(out, "-o").acquire()  # as the first sweep holds it
    try:
        assert main(sweep_args(out, "--plan-only")) == 2
    finally:
        lock.release()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"-o {out}: in use by another run (PID {os.getpid()}" in err, err
    assert not (out / "batches").exists()
    (tmp_path / "f").write_text("")
    assert main(sweep_args(tmp_path / "f", "--plan-only")) == 2
    assert "f: is a file; give a directory" in capsys.readouterr().err
    assert main(sweep_args(out, "--plan-only", "--json", str(tmp_path / "f" / "s.json"))) == 2
    assert "--json " in (err := capsys.readouterr().err) and "is a file, not a directory" in err
    assert main(sweep_args(out, "--plan-only", "--dt", "1e-4")) == 0  # released: the next sweep runs
    assert (out / "batches/b000.toml").is_file() and not (out / ".lock").exists()


def test_missing_model_and_other_options_outdir(tmp_path, capsys):
    args = sweep_args(tmp_path / "out")
    args[1] = str(tmp_path / "nope.toml")
    assert main(args) == 2
    assert "nope.toml" in capsys.readouterr().err
    # an OUTDIR holding batches of other options is refused, never overwritten
    assert main(sweep_args(tmp_path / "out", "--plan-only", "--dt", "1e-4")) == 0
    spec = (tmp_path / "out/batches/b000.toml").read_text()
    assert main(sweep_args(tmp_path / "out", "--plan-only", "--dt", "1e-4", "--duration", "0.5")) == 2
    assert "b000.toml is a batch of other sweep options" in capsys.readouterr().err
    assert (tmp_path / "out/batches/b000.toml").read_text() == spec


def test_bad_batch_specs(tmp_path, capsys):
    """What a worker reads: a spec whose RF file changed, a batch mixing geometries (refused by run --spec)."""
    out = tmp_path / "out"
    args = sweep_args(out, "--plan-only", "--dt", "1e-4", "--rf", str(RF), "--speeds", "20")
    assert main(args) == 0
    spec = out / "batches/b000.toml"
    text = spec.read_text()
    rf_sha = [line for line in text.splitlines() if line.startswith("rf_sha256")][0]
    spec.write_text(text.replace(rf_sha, 'rf_sha256 = "' + "0" * 64 + '"'))
    assert main(["run", "--spec", str(spec), "-o", str(out / "x.h5")]) == 2
    err = capsys.readouterr().err
    assert "rf_sha256" in err and "0" * 64 in err and str(RF.name) in err
    mixed = text.replace("[[cases]]", '[[cases]]\ngeometry = "stress-stiffening"', 1)
    spec.write_text(mixed)
    assert main(["run", "--spec", str(spec), "-o", str(out / "x.h5")]) == 2
    err = capsys.readouterr().err
    assert "geometry" in err and "cannot mix" in err
