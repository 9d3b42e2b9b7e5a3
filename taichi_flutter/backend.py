"""Taichi initialisation, once per process.

Taichi is initialised lazily on the first call of :func:`init` (float64, CPU by default, offline kernel
cache in the user's cache directory, :func:`default_cache_dir`, or none where that cannot be written).
Calling ``ti.init`` twice invalidates every field made before it (docs/taichi-performance.md), so every
module of this package goes through :func:`init` and nothing else in the package calls ``ti.init``.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")

_state: dict = {"arch": None}


def is_initialized() -> bool:
    """Whether :func:`init` has run in this process."""
    return _state["arch"] is not None


def _short_position_info() -> None:
    """Make Taichi's per-statement debug text one line (file, line, function).

    Taichi 1.7 formats a multi-line source excerpt with a caret hint for every AST node it compiles
    (``ASTTransformerContext.get_pos_info``); for our element kernels that formatting is most of the
    compile time (cold compiles 9-21 s -> ~2 s, measured). Error messages keep file, line and function.
    Set ``TAICHI_FLUTTER_FULL_DEBUG_INFO=1`` to keep Taichi's original (see docs/taichi-compile-time.md).
    """
    if os.environ.get("TAICHI_FLUTTER_FULL_DEBUG_INFO"):
        return
    try:
        from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext
    except ImportError:  # pragma: no cover - another Taichi layout: keep its behaviour
        return

    def get_pos_info(self, node):
        return f'File "{self.file}", line {node.lineno + self.lineno_offset}, in {self.func.func.__name__}\n'

    ASTTransformerContext.get_pos_info = get_pos_info


def default_cache_dir() -> str:
    """Taichi's offline kernel cache: ``$TI_OFFLINE_CACHE_FILE_PATH``, else
    ``$XDG_CACHE_HOME/taichi-flutter``, else ``~/.cache/taichi-flutter`` (never inside the package: an
    installed package may be read-only)."""
    env = os.environ.get("TI_OFFLINE_CACHE_FILE_PATH")
    if env:
        return env
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return str(Path(base) / "taichi-flutter")


def cache_unusable(path) -> str | None:
    """Why the kernel cache at ``path`` cannot be used (created where missing), or None. Taichi writes its
    cache and lock files there; where it cannot, it prints lock warnings or crashes at exit."""
    from taichi_flutter.io.output_guard import cannot_write_in

    try:
        Path(path).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return exc.strerror or str(exc)
    return cannot_write_in(path)


def machine_cores() -> int:
    """Cores this process may use (its CPU affinity, else ``os.cpu_count()``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def cpu_threads() -> int:
    """Threads Taichi's CPU runtime runs a parallel loop on: its cap (``cpu_max_num_threads``, or the
    ``TI_CPU_MAX_NUM_THREADS`` it read) and at most :func:`machine_cores`. Taichi initialised first."""
    import taichi as ti

    cap = int(ti.lang.impl.current_cfg().cpu_max_num_threads or machine_cores())
    return max(1, min(cap, machine_cores()))


def init(arch: str = "cpu", cpu_max_num_threads: int | None = None):
    """Initialise Taichi once (float64). Returns the ``taichi`` module.

    Parameters
    ----------
    arch : {"cpu", "cuda"}
        Backend. A second call with another arch raises, since re-initialising would invalidate fields.
    """
    import taichi as ti

    if _state["arch"] is not None:
        if _state["arch"] != arch:
            raise RuntimeError(
                f"Taichi already initialised with arch={_state['arch']!r}; cannot switch to {arch!r} "
                "in the same process"
            )
        return ti
    cache = default_cache_dir()
    reason = cache_unusable(cache)
    path = cache
    if reason is not None:
        # Taichi touches the cache path at exit even with the cache off (it hangs or crashes where the path
        # cannot be made): give it a scratch directory
        import tempfile

        path = tempfile.mkdtemp(prefix="taichi-flutter-nocache-")
        print(f"taichi-flutter: kernel cache {cache} cannot be written ({reason}); compiling without a cache "
              "(set TI_OFFLINE_CACHE_FILE_PATH or XDG_CACHE_HOME to a writable directory)", file=sys.stderr)
    kwargs = dict(
        default_fp=ti.f64,
        default_ip=ti.i32,
        offline_cache=reason is None,
        # Taichi's default cap (100 MB, LRU) is smaller than this package's kernels (~110 MB for the test
        # suite): kernels were evicted and recompiled (10-150 s each) between runs; 2 GB (an int32)
        offline_cache_max_size_of_files=2**31 - 1,
        log_level=ti.WARN,
    )
    if path != os.environ.get("TI_OFFLINE_CACHE_FILE_PATH"):
        kwargs["offline_cache_file_path"] = path  # (from the environment Taichi reads it itself)
    if cpu_max_num_threads is not None:
        kwargs["cpu_max_num_threads"] = cpu_max_num_threads
    if arch == "cuda":
        # IEEE float64 on the device (no approximate division/sqrt/transcendentals), so that a case agrees
        # with the CPU path to round-off (docs/taichi-performance.md, GPU)
        kwargs["fast_math"] = False
    _short_position_info()
    ti_arch = {"cpu": ti.cpu, "cuda": ti.cuda}.get(arch)
    if ti_arch is None:
        raise ValueError(f"unknown Taichi arch {arch!r}: use 'cpu' or 'cuda'")
    ti.init(arch=ti_arch, **kwargs)
    _state["arch"] = arch
    return ti


# ------------------------------------------------------------------------------------------------------
# BLAS threads. ARPACK and SuperLU work on vectors and small dense blocks, where OpenBLAS' thread pool costs
# far more than it gains (measured: 15x slower on 2 shared cores); the
# frequency-domain analyses run with one thread (``single_blas_thread``). OpenBLAS is found among the
# libraries loaded in this process (NumPy's and SciPy's copies) and driven through ctypes.
def _openblas_handles():
    import ctypes

    out = []
    try:
        paths = sorted({ln.split()[-1] for ln in open("/proc/self/maps") if "openblas" in ln.lower() and "/" in ln})
    except OSError:
        return out
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for suffix in ("64_", "", "_"):
            for base in ("scipy_openblas", "openblas"):
                setter = getattr(lib, f"{base}_set_num_threads{suffix}", None)
                getter = getattr(lib, f"{base}_get_num_threads{suffix}", None)
                if setter is not None and getter is not None:
                    setter.argtypes, getter.restype = [ctypes.c_int], ctypes.c_int
                    out.append((setter, getter))
                    break
            else:
                continue
            break
    return out


class blas_threads:
    """Context manager: OpenBLAS thread count ``n`` inside, the previous counts restored after
    (no-op where OpenBLAS is not found)."""

    def __init__(self, n: int = 1):
        self.n = n
        self.saved = []

    def __enter__(self):
        try:
            for setter, getter in _openblas_handles():
                self.saved.append((setter, getter()))
                setter(self.n)
        except Exception:  # pragma: no cover - never let thread tuning stop an analysis
            pass
        return self

    def __exit__(self, *exc):
        for setter, old in self.saved:
            try:
                setter(old)
            except Exception:  # pragma: no cover
                pass
        return False


def single_blas_thread(fn):
    """Decorator: run ``fn`` inside ``blas_threads(1)``."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with blas_threads(1):
            return fn(*args, **kwargs)
    return wrapper
