"""taichi_flutter.io.output_guard: preflight of output paths, the results-file lock (released by kill -9 of
its holder), the memory preflight, a full disk at write time and SIGINT held back during a write.

The test process runs as root, which ignores permission bits, so unwritable places are a path under a
regular file and a read-only tmpfs mount (skipped where mounting is not allowed); the full disk is a
64 KiB tmpfs."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from taichi_flutter.errors import RunInterrupted, UserError
from taichi_flutter.io.output_guard import (OutputLock, RunGuard, available_memory, check_dir_target,
                                            check_file_target)


def test_file_target_errors(tmp_path, tmpfs):
    (tmp_path / "d").mkdir()
    with pytest.raises(UserError, match=r"-o .*/d: is a directory; give a file name"):
        check_file_target(tmp_path / "d", "-o")
    (tmp_path / "f").write_text("x")
    with pytest.raises(UserError, match=r"--json .*/f/sub/s.json: .*/f is a file, not a directory"):
        check_file_target(tmp_path / "f" / "sub" / "s.json", "--json")
    assert check_file_target(tmp_path / "new" / "deep" / "r.h5", "-o") == tmp_path / "new" / "deep" / "r.h5"
    assert not (tmp_path / "new").exists()  # the check creates nothing
    ro = tmpfs("ro", "size=64k,ro")
    with pytest.raises(UserError, match=r"-o .*/ro/r.h5: cannot write in .*/ro \(Read-only file system\)"):
        check_file_target(ro / "r.h5", "-o")
    with pytest.raises(UserError, match=r"-o .*/ro/out: cannot write in .*/ro"):
        check_dir_target(ro / "out", "-o")
    with pytest.raises(UserError, match="is a file; give a directory"):
        check_dir_target(tmp_path / "f", "-o")


HOLD = """
import sys, time
from taichi_flutter.io.output_guard import OutputLock
OutputLock(sys.argv[1], "-o").acquire()
print("locked", flush=True)
time.sleep(60)
"""


def test_lock_refuses_a_second_holder_and_is_released_by_kill_9(tmp_path):
    out = tmp_path / "r.h5"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(out)], stdout=subprocess.PIPE, env=env, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        busy = rf"-o .*r.h5: in use by another run \(PID {holder.pid}, lock .*r.h5.lock\)"
        with pytest.raises(UserError, match=busy):
            OutputLock(out, "-o").acquire()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    lock = OutputLock(out, "-o").acquire()  # the kernel dropped the dead holder's lock
    assert (tmp_path / "r.h5.lock").read_text().strip() == str(os.getpid())
    lock.release()
    assert not (tmp_path / "r.h5.lock").exists()
    # a directory (a study's output) is locked through DIR/.lock
    (tmp_path / "study").mkdir()
    with RunGuard(directory=(tmp_path / "study", "-o")):
        with pytest.raises(UserError, match=f"PID {os.getpid()}"):
            RunGuard(directory=(tmp_path / "study", "-o")).__enter__()


def test_memory_preflight_names_size_and_remedy(tmp_path):
    avail = available_memory()
    assert avail is not None and avail > 0
    guard = RunGuard(files=[(tmp_path / "r.h5", "-o")])
    guard.check_memory(1024, "recorder histories", "record less")  # fits
    with pytest.raises(UserError, match=r"recorder histories: .* GiB will not fit in memory \(.* available.*\); "
                                        r"record fewer nodes"):
        guard.check_memory(4 * avail, "recorder histories", "record fewer nodes")


def test_full_disk_one_line_nothing_half_written(tmp_path, tmpfs):
    """A write that fills the file system: one UserError naming the file and the reason, no .tmp left,
    the previous file unchanged."""
    from taichi_flutter.time.results import _atomic  # noqa: PLC2701 - the results writers' atomic replace

    small = tmpfs("full", "size=64k")
    path = small / "r.h5"
    path.write_bytes(b"previous")
    guard = RunGuard(files=[(path, "-o")])
    with guard, pytest.raises(UserError) as err:
        with guard.writing(path, "results"):
            _atomic(path, lambda f: f.create_dataset("x", data=np.zeros(100_000)))
    msg = str(err.value)
    assert msg == f"{path}: cannot write the results (No space left on device); the previous r.h5 is unchanged"
    assert path.read_bytes() == b"previous" and sorted(os.listdir(small)) == ["r.h5"]


def test_stale_tmp_removed_and_said(tmp_path):
    said = []
    guard = RunGuard(files=[(tmp_path / "r.h5", "-o")], log=said.append)
    (tmp_path / "r.h5.tmp").write_text("half")
    guard.remove_stale_tmp(tmp_path / "r.h5")
    assert not (tmp_path / "r.h5.tmp").exists() and said == [f"removed {tmp_path / 'r.h5.tmp'}, left by an "
                                                              "interrupted write of an earlier run"]


def test_sigint_held_during_a_write_then_one_line(tmp_path):
    """SIGINT in the middle of a write lets the write finish, then the guard turns it into RunInterrupted
    with the time reached and the last checkpoint."""
    path = tmp_path / "c.h5"
    guard = RunGuard(files=[(tmp_path / "r.h5", "-o")])
    with pytest.raises(RunInterrupted) as err:
        with guard:
            guard.time = 12.5
            with guard.writing(path, "checkpoint"):
                with h5py.File(path, "w") as f:
                    os.kill(os.getpid(), signal.SIGINT)
                    time.sleep(0.05)
                    f["x"] = np.arange(3)
                guard.checkpointed(path, 10.0)
            pytest.fail("the SIGINT was lost")
    assert str(err.value) == f"interrupted at t = 12.5 s; checkpoint at t = 10 s ({path}); rerun with --resume"
    with h5py.File(path, "r") as f:
        assert list(f["x"][()]) == [0, 1, 2]
    assert not (tmp_path / "r.h5.lock").exists()


def test_full_disk_json_summary_not_half_written(tmp_path, tmpfs):
    """commands._common.write_json through the guard on a full file system: one line, no partial JSON."""
    from taichi_flutter.commands._common import write_json

    small = tmpfs("fulljson", "size=64k")
    path = small / "s.json"
    guard = RunGuard(files=[(small / "r.h5", "-o"), (path, "--json")])
    with guard, pytest.raises(UserError, match=r"s.json: cannot write the JSON summary \(No space left on device\); "
                                               "nothing was written"):
        with guard.writing(path, "JSON summary"):
            write_json(path, {"x": list(range(100_000))})
    assert os.listdir(small) == []


def test_batch_lock_inside_a_locked_directory(tmp_path):
    """A study (or sweep) holds OUTDIR/.lock while its batches, in this process or in subprocesses, lock
    their own results files in OUTDIR (FILE.lock): another file, so both are held at once, no deadlock (the
    lock never waits: a holder of the same file is refused at once, in this process too)."""
    out = tmp_path / "study"
    with RunGuard(directory=(out, "-o"), resume_hint="--reuse"):
        assert (out / ".lock").is_file()
        with RunGuard(files=[(out / "results_a.h5", "-o")], resume_hint="--reuse"):
            assert (out / "results_a.h5.lock").is_file()
            with pytest.raises(UserError, match=r"results_a.h5: in use by another run \(PID "):
                RunGuard(files=[(out / "results_a.h5", "-o")]).__enter__()
        assert not (out / "results_a.h5.lock").exists()
        with pytest.raises(UserError, match="in use by another run"):
            RunGuard(directory=(out, "-o")).__enter__()
    assert not (out / ".lock").exists()
