"""`taichi-flutter run` in a hostile environment (issue 14): bad output paths, a locked results file and too
large recorders are refused with exit 2 and one line before any computing; a full disk at the first
checkpoint is one line with nothing half-written; SIGINT is one line with the checkpoint to resume from and
exit 130. The runs share tests/cli/test_run_cli.py's solver configuration (its kernels are cached)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from taichi_flutter.cli import main
from taichi_flutter.io.output_guard import OutputLock

ROOT = Path(__file__).resolve().parents[2]
MODEL = ROOT / "models/small_suspension/model.toml"

def base(out, duration="0.6", *extra):  # tests/cli/test_run_cli.py's configuration
    return ["run", str(MODEL), "--geometry", "large-deformation", "--duration", duration, "--dt", "auto",
            "--perturb", "mode=V-S-1,amplitude=0.2:0.4:0.2m,node=6", "--damping", "1%",
            "--damping-modes", "V-S-1,V-A-1", "--record", "nodes=6,dofs=uz+rx+vz,every=10,name=mid",
            "-o", str(out), "--quiet", *extra]


def _cli(argv, **kw):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "taichi_flutter.cli", *argv], env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw)


def test_output_paths_checked_first(tmp_path, capsys, monkeypatch):
    """-o naming a directory, --json under a regular file: exit 2, one line, before the model is read."""
    from taichi_flutter import model as model_pkg

    monkeypatch.setattr(model_pkg, "load_model", lambda *a: pytest.fail("computing began"))
    (tmp_path / "d").mkdir()
    assert main(base(tmp_path / "d")) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "run: error: -o " in err and "d: is a directory" in err
    (tmp_path / "f").write_text("")
    assert main(base(tmp_path / "r.h5", "0.6", "--json", str(tmp_path / "f" / "s.json"))) == 2
    assert "--json " in (err := capsys.readouterr().err) and "is a file, not a directory" in err


def test_second_run_on_the_same_output_refused(tmp_path, capsys):
    out = tmp_path / "r.h5"
    lock = OutputLock(out, "-o").acquire()  # as another run would hold it
    try:
        assert main(base(out)) == 2
    finally:
        lock.release()
    err = capsys.readouterr().err
    assert f"-o {out}: in use by another run (PID {os.getpid()}" in err and not out.exists()


def test_recorders_that_cannot_fit_refused_before_compiling(tmp_path, capsys):
    """The issue's case: every DOF of every node at every step for 1e5 s (GiBs of histories)."""
    assert main(base(tmp_path / "r.h5", "100000", "--record", "nodes=all,dofs=ux+uy+uz+rx+ry+rz,every=1")) == 2
    err = capsys.readouterr().err
    assert "recorder histories: " in err and "will not fit in memory" in err and "larger every=" in err
    assert "--duration" in err


def test_full_disk_at_the_first_checkpoint(tmpfs):
    """A 100 KiB file system: the results (~60 KiB) would fit, the checkpoint (~150 KiB) does not. One line
    naming the file, exit 2, no .tmp left, no crash."""
    disk = tmpfs("disk", "size=100k")
    p = _cli(base(disk / "r.h5", "0.6", "--checkpoint-every", "0.2"))
    _, err = p.communicate(timeout=300)
    lines = [ln for ln in err.splitlines() if ln.startswith("taichi-flutter")]
    assert p.returncode == 2, err
    assert lines == [f"taichi-flutter run: error: {disk / 'r.ckpt.h5'}: cannot write the checkpoint (No space "
                     "left on device); nothing was written"], err
    assert "Traceback" not in err and "HDF5-DIAG" not in err
    assert sorted(os.listdir(disk)) == []


def test_sigint_one_line_then_resume(tmp_path):
    """SIGINT after the first checkpoint: exit 130, one line with the time reached and the checkpoint, no
    traceback; --resume then carries on from it (the stale .tmp of a killed write is removed and said)."""
    out = tmp_path / "r.h5"
    p = _cli(base(out, "200", "--checkpoint-every", "0.2"))
    ckpt = tmp_path / "r.ckpt.h5"
    t0 = time.time()
    while not ckpt.exists() and time.time() - t0 < 240 and p.poll() is None:
        time.sleep(0.1)
    assert ckpt.exists()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("taichi-flutter run: interrupted at t = ") and "; checkpoint at t = " in last
    assert last.endswith(f"({ckpt}); rerun with --resume")
    assert not out.exists() and not (tmp_path / "r.h5.lock").exists()
    (tmp_path / "r.ckpt.h5.tmp").write_text("half")
    t_ck = float(last.split("; checkpoint at t = ")[1].split(" s")[0])
    q = _cli(base(out, f"{t_ck + 0.2:.6g}", "--checkpoint-every", "0.2", "--resume"))
    _, err = q.communicate(timeout=300)
    assert q.returncode == 0, err
    assert f"removed {tmp_path / 'r.ckpt.h5.tmp'}" in err and out.exists()


RF = ROOT / "models/aero/truss_girder_synthetic_rf.toml"
STUDY = ["study", str(MODEL), "--rf", str(RF), "--speeds", "85:105:5", "--modes", "50", "--quick", "--duration", "30",
         "--dampings", "0.003", "--no-progress"]


def test_study_output_checked_and_locked(tmp_path, capsys):
    (tmp_path / "f").write_text("")
    assert main([*STUDY, "-o", str(tmp_path / "f")]) == 2
    assert "-o " in (err := capsys.readouterr().err) and "f: is a file; give a directory" in err
    out = tmp_path / "study"
    out.mkdir()
    lock = OutputLock(out, "-o").acquire()
    try:
        assert main([*STUDY, "-o", str(out)]) == 2
    finally:
        lock.release()
    assert f"in use by another run (PID {os.getpid()}" in capsys.readouterr().err


def test_study_sigint_one_line(tmp_path):
    """SIGINT during the frequency domain: exit 130, one line pointing to --reuse, no traceback."""
    p = _cli([*STUDY, "-o", str(tmp_path / "s")])
    err = []
    for line in p.stderr:
        err.append(line)
        if line.startswith("study of "):
            break
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    text = "".join(err) + p.communicate(timeout=120)[1]
    assert p.returncode == 130, text
    assert "Traceback" not in text
    last = text.strip().splitlines()[-1]
    assert last == "taichi-flutter study: interrupted; finished parts are kept: rerun with --reuse"


def _spawned_children(pid: int) -> int:
    """Child processes of ``pid`` started by multiprocessing's spawn, read from /proc (``ps`` cuts its
    argument column to the terminal width, which hid ``spawn_main`` on a machine with a longer venv path)."""
    n = 0
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            if ppid == pid and b"spawn_main" in (stat.parent / "cmdline").read_bytes():
                n += 1
        except (OSError, ValueError, IndexError):
            continue
    return n


def test_implicit_pool_sigint_to_the_process_group(tmp_path):
    """Ctrl-C reaches the whole process group: the implicit integrator's worker processes and its progress
    manager leave it to the parent, which stops them: exit 130, one line, nothing left. (Before, workers
    died of it mid-task; once in two tries by hand the pool then hung. That race is not forced here.)"""
    import subprocess as sp

    argv = ["run", str(MODEL), "--geometry", "stress-stiffening", "--duration", "20000", "--integrator", "hht",
            "--hht-alpha", "0.1", "--dt", "0.05", "--perturb", "mode=V-S-1,amplitude=0.2:0.4:0.2m,node=6",
            "--processes", "2", "-o", str(tmp_path / "r.h5"), "--quiet"]
    p = _cli(argv, start_new_session=True)
    t0 = time.time()
    while time.time() - t0 < 240 and p.poll() is None:  # until both workers run
        if _spawned_children(p.pid) >= 3:  # the manager and two workers
            break
        time.sleep(0.2)
    assert p.poll() is None and _spawned_children(p.pid) >= 3, "the pool's processes did not start in 240 s"
    time.sleep(2.0)
    os.killpg(p.pid, signal.SIGINT)
    try:
        _, err = p.communicate(timeout=60)
    except sp.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        pytest.fail("the pool hung after SIGINT")
    assert p.returncode == 130, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("taichi-flutter run: interrupted")
    assert err.strip().endswith("nothing written (this run cannot be resumed)")
    assert not (tmp_path / "r.h5").exists() and not (tmp_path / "r.h5.lock").exists()
