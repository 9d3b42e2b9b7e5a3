"""pytest plug-in for benchmarks/gpu_check.sh: initialise Taichi on CUDA before the test session (the
suite's conftest asks for the CPU; here that request is answered by the CUDA runtime already running, so
every solver of the tests runs on the GPU and ``layout="auto"`` picks ``parallel``)."""

from taichi_flutter import backend

ti = backend.init("cuda")
_init = backend.init


def _init_any(arch: str = "cpu", cpu_max_num_threads=None):
    return ti


backend.init = _init_any
