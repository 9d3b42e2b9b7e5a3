"""The Taichi offline kernel cache (backend.default_cache_dir): the user's cache directory, the
environment's path when set, and no cache with one line where it cannot be written (a read-only home
used to crash at exit, rc 139). Subprocesses: Taichi is initialised once per process."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from taichi_flutter import backend

ROOT = Path(__file__).resolve().parents[1]
KERNEL = """
from taichi_flutter import backend
ti = backend.init()
x = ti.field(ti.f64, shape=4)

@ti.kernel
def fill():
    for i in x:
        x[i] = 2.0 * i

fill()
print("sum", x.to_numpy().sum())
"""


def _run(tmp_path, **env):
    """The kernel script in a subprocess (Taichi reads kernel source from a file)."""
    script = tmp_path / "kernel.py"
    script.write_text(KERNEL)
    return subprocess.run([sys.executable, str(script)], env=_env(**env), capture_output=True, text=True,
                          timeout=300)


def _env(**kw):
    env = {k: v for k, v in os.environ.items() if k not in ("TI_OFFLINE_CACHE_FILE_PATH", "XDG_CACHE_HOME")}
    env.update(PYTHONPATH=str(ROOT), TI_SKIP_VERSION_CHECK="ON", **kw)
    return env


def test_default_cache_dir(monkeypatch, tmp_path):
    monkeypatch.delenv("TI_OFFLINE_CACHE_FILE_PATH", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert backend.default_cache_dir() == str(tmp_path / "xdg" / "taichi-flutter")
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert backend.default_cache_dir() == str(tmp_path / "home" / ".cache" / "taichi-flutter")
    monkeypatch.setenv("TI_OFFLINE_CACHE_FILE_PATH", str(tmp_path / "ti"))
    assert backend.default_cache_dir() == str(tmp_path / "ti")


def test_cache_written_in_the_user_cache_dir(tmp_path):
    r = _run(tmp_path, XDG_CACHE_HOME=str(tmp_path / "xdg"))
    assert r.returncode == 0 and "sum 12.0" in r.stdout, r.stderr
    assert any((tmp_path / "xdg" / "taichi-flutter").rglob("*")), "no cache written"
    assert "cannot be written" not in r.stderr


@pytest.mark.parametrize("where", ["under_a_file", "read_only_mount"])
def test_unwritable_cache_falls_back_with_one_line(tmp_path, tmpfs, where):
    if where == "under_a_file":
        (tmp_path / "file").write_text("")
        cache = tmp_path / "file" / "cache"
    else:
        cache = tmpfs("ro", "size=64k,ro")
    r = _run(tmp_path, TI_OFFLINE_CACHE_FILE_PATH=str(cache))
    assert r.returncode == 0 and "sum 12.0" in r.stdout, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if "kernel cache" in ln]
    assert len(lines) == 1 and f"kernel cache {cache} cannot be written" in lines[0]
    assert "compiling without a cache" in lines[0]
