import os
import signal
import subprocess

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

import pytest


def pytest_configure(config):
    """A test run started in the background of a shell without job control (``(pytest &)``, nohup in a
    script) inherits SIGINT ignored, and so does every process it starts (POSIX keeps an ignored signal
    ignored across exec; the CLI's guard rightly leaves it so). The Ctrl-C tests (tests/cli/test_run_guard.py,
    tests/io/test_output_guard.py) need it delivered: give this process (each pytest-xdist worker runs this
    too) Python's default handler back, which its children reset to the default action at exec."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session", autouse=True)
def taichi_session():
    """Initialise Taichi once per test session (float64, CPU), each pytest-xdist worker with its share of the
    cores (as the Dask executor gives each batch), so that no worker runs threads on cores another worker is
    using. On 2 cores that is one thread, as the executor's batches have: the solvers' default lanes (narrowed
    where a batch has fewer blocks than threads, docs/explicit-solver.md) are then the same in this process
    and in the executor's subprocesses, which the bitwise in-process = concurrent tests rely on (``-n 0``
    on several cores gives this process more threads)."""
    from taichi_flutter import backend

    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    return backend.init("cpu", cpu_max_num_threads=max(1, backend.machine_cores() // workers))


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
