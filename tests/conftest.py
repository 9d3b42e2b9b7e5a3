import os
import subprocess

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

import pytest


@pytest.fixture(scope="session", autouse=True)
def taichi_session():
    """Initialise Taichi once per test session (float64, CPU)."""
    from taichi_flutter import backend

    return backend.init("cpu")


@pytest.fixture()
def tmpfs(tmp_path):
    """A mounter of small tmpfs file systems under tmp_path (``tmpfs(name, "size=64k,ro")`` -> the mount
    point), unmounted at the end; the test is skipped where mounting is not allowed."""
    mounted = []

    def mount(name, options):
        p = tmp_path / name
        p.mkdir(parents=True, exist_ok=True)
        r = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(p)], capture_output=True)
        if r.returncode:
            pytest.skip("cannot mount a tmpfs here (not root, or no mount permission)")
        mounted.append(p)
        return p

    yield mount
    for p in mounted:
        subprocess.run(["umount", str(p)], capture_output=True)
