"""Guards of a run's outputs against its environment: nothing is computed that cannot be kept.

One :class:`RunGuard` per command that writes results (``run``, ``study``):

- **preflight** (:func:`check_file_target`, :func:`check_dir_target`): every output path is checked before
  anything is computed: a directory where a file is wanted, a parent under a regular file, a directory
  that cannot be written (tried with a scratch file, since root ignores permission bits), a read-only
  file system: :class:`~taichi_flutter.errors.UserError`, one line naming the option and the path;
- **lock** (:class:`OutputLock`): ``fcntl.flock`` on ``PATH.lock`` for the whole command, so a second run
  on the same results file (and its checkpoint) or study directory is refused naming the PID that holds
  it. The kernel releases the lock when the holder dies, ``kill -9`` included; the holder removes the
  ``.lock`` file when done, and an acquirer re-checks that the file it locked is still the one on disk;
- **memory and disk** (:meth:`RunGuard.check_memory`, :meth:`RunGuard.check_disk`): the recorder
  histories against the available memory (``MemAvailable``, and the cgroup limit where there is one)
  and the results file against the free space of its file system, before compiling;
- **writes** (:meth:`RunGuard.writing`): a results or checkpoint write that fails (full disk, quota,
  read-only) becomes one line naming the file; the writers replace their file atomically through
  ``PATH.tmp`` (:mod:`taichi_flutter.time.results`), so the previous file stays whole, and a ``.tmp``
  left by a killed write is removed (and said) by the next run (:meth:`RunGuard.remove_stale_tmp`).
  SIGINT is held back during a write and acted on after it;
- **interruption**: SIGINT (``KeyboardInterrupt``) inside the guard becomes
  :class:`~taichi_flutter.errors.RunInterrupted`: the command line prints one line (the time reached, the
  last checkpoint, how to go on) and exits with 130.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import shutil
import signal
import sys
import tempfile
import threading
from pathlib import Path

from taichi_flutter.errors import RunInterrupted, UserError

#: share of the available memory a run may plan to fill with recorder histories: they are held in chunks,
#: joined into one array and written through an in-memory file (three copies at the end), plus the model
MEMORY_SHARE = 0.3
#: errno values of a write that the environment refused (not a bug of ours)
_ENV_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EFBIG}


def _mib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.1f} MiB"


def _existing_ancestor(path: Path) -> Path:
    p = path
    while not p.exists():
        if p.parent == p:
            break
        p = p.parent
    return p


def cannot_write_in(directory) -> str | None:
    """None if a file can be created in ``directory`` (tried: root ignores permission bits), else why not."""
    try:
        fd, name = tempfile.mkstemp(prefix=".taichi-flutter-probe-", dir=directory)
    except OSError as exc:
        return exc.strerror or str(exc)
    os.close(fd)
    os.unlink(name)
    return None


def _check_in(directory: Path, path: Path, option: str) -> None:
    """``path`` will be made in ``directory`` (which may not exist yet): its nearest existing ancestor
    must be a directory one can create files in."""
    anc = _existing_ancestor(directory)
    if not anc.is_dir():
        raise UserError(f"{option} {path}: {anc} is a file, not a directory")
    reason = cannot_write_in(anc)
    if reason is not None:
        raise UserError(f"{option} {path}: cannot write in {anc} ({reason})")


def check_file_target(path, option: str) -> Path:
    """A file the command will write: not a directory, in a directory that can be written (created with
    its missing parents when written). Returns the path."""
    path = Path(path)
    if path.is_dir():
        raise UserError(f"{option} {path}: is a directory; give a file name (e.g. {path / 'results.h5'})")
    _check_in(path.parent, path, option)
    if path.exists() and not os.access(path, os.W_OK):
        raise UserError(f"{option} {path}: the existing file cannot be replaced (no write permission)")
    return path


def check_dir_target(path, option: str) -> Path:
    """A directory the command will fill: not a file, writable (created when missing)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"{option} {path}: is a file; give a directory")
    if path.is_dir():
        reason = cannot_write_in(path)
        if reason is not None:
            raise UserError(f"{option} {path}: cannot write in this directory ({reason})")
    else:
        _check_in(path, path, option)
    return path


def available_memory() -> int | None:
    """Bytes this process can still allocate: ``MemAvailable`` of /proc/meminfo, lowered by a cgroup v2
    ``memory.max`` where set; None where neither can be read."""
    avail = None
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        used = int(Path("/sys/fs/cgroup/memory.current").read_text())
        if limit != "max":
            room = int(limit) - used
            avail = room if avail is None else min(avail, room)
    except (OSError, ValueError):
        pass
    return avail


class OutputLock:
    """Exclusive, non-blocking lock of ``target`` (a results file or a directory) through ``target.lock``
    (a directory: ``target/.lock``), held until :meth:`release` or the process ends."""

    def __init__(self, target, option: str):
        target = Path(target)
        self.target, self.option = target, option
        self.path = target / ".lock" if target.is_dir() else target.with_name(target.name + ".lock")
        self.fd = None

    def acquire(self) -> "OutputLock":
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                pid = os.read(fd, 32).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise UserError(f"{self.option} {self.target}: in use by another run (PID {pid}, lock "
                                f"{self.path}); wait for it to end or give another output") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:  # not a file its previous holder removed between our open and flock
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        os.close(self.fd)
        self.fd = None


class RunGuard:
    """Preflight, lock, guarded writes and SIGINT of one command (see the module docstring).

    ``files``: (path, option) of the files it will write (the first is locked: a results file with its
    checkpoint); ``directory``: (path, option) of an output directory instead (locked). ``resume_hint``:
    what the interruption line tells to rerun with (``--resume``, ``--reuse``; None: a run that cannot be
    resumed, such as an implicit one)."""

    def __init__(self, files=(), directory=None, resume_hint: str = "--resume", log=None):
        self.files = [(check_file_target(p, opt), opt) for p, opt in files if p is not None]
        self.directory = None if directory is None else (check_dir_target(*directory), directory[1])
        target, option = self.directory if self.directory is not None else self.files[0]
        if self.directory is not None:
            target.mkdir(parents=True, exist_ok=True)
        self.lock = OutputLock(target, option)
        self.resume_hint = resume_hint
        self.log = log or (lambda msg: print(msg, file=sys.stderr))
        self.time = None        # simulated time reached (s), set by the command
        self.checkpoint_time = None  # time of the last checkpoint written
        self.checkpoint_path = None

    # ----- context ---------------------------------------------------------------------------------
    def __enter__(self) -> "RunGuard":
        self.lock.acquire()
        return self

    def __exit__(self, kind, exc, tb):
        self.lock.release()
        if kind is not None and issubclass(kind, KeyboardInterrupt):
            raise self.interrupted() from None
        if isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS):
            # a write outside :meth:`writing` (the writers replace their files atomically: nothing half-written)
            where = exc.filename or (self.directory or self.files[0])[0]
            raise UserError(f"{where}: cannot write ({os.strerror(exc.errno)}); finished files are kept") from None
        return False

    def interrupted(self) -> RunInterrupted:
        at = "interrupted" if self.time is None else f"interrupted at t = {self.time:.6g} s"
        if self.checkpoint_time is not None:
            return RunInterrupted(f"{at}; checkpoint at t = {self.checkpoint_time:.6g} s ({self.checkpoint_path}); "
                                  f"rerun with {self.resume_hint}")
        if self.resume_hint is None:
            return RunInterrupted(f"{at}; nothing written (this run cannot be resumed)")
        if self.resume_hint == "--resume":
            return RunInterrupted(f"{at}; no checkpoint (give --checkpoint-every to make a run resumable); "
                                  "nothing written")
        return RunInterrupted(f"{at}; finished parts are kept: rerun with {self.resume_hint}")

    # ----- preflight of sizes ------------------------------------------------------------------------
    def check_memory(self, nbytes: int, what: str, reduce: str) -> None:
        """Refuse (before compiling) ``nbytes`` of ``what`` that exceed :data:`MEMORY_SHARE` of the
        available memory; ``reduce`` says how to make it smaller."""
        avail = available_memory()
        if avail is not None and nbytes > MEMORY_SHARE * avail:
            raise UserError(f"{what}: {_mib(nbytes)} will not fit in memory ({_mib(avail)} available, at most "
                            f"{MEMORY_SHARE:.0%} of it for them); {reduce}")

    def check_disk(self, path, nbytes: int, what: str, reduce: str) -> None:
        """Refuse ``nbytes`` of ``what`` for ``path`` beyond the free space of its file system."""
        path = Path(path)
        free = shutil.disk_usage(_existing_ancestor(path.parent)).free
        if nbytes > free:
            raise UserError(f"{path}: {what} of about {_mib(nbytes)} will not fit on its file system "
                            f"({_mib(free)} free); {reduce}")

    # ----- writes ------------------------------------------------------------------------------------
    def remove_stale_tmp(self, path) -> None:
        """Remove ``PATH.tmp`` left by a killed write (we hold the lock: no write of ours is under way)."""
        tmp = Path(path).with_name(Path(path).name + ".tmp")
        if tmp.exists():
            tmp.unlink()
            self.log(f"removed {tmp}, left by an interrupted write of an earlier run")

    @contextlib.contextmanager
    def writing(self, path, what: str):
        """Write ``path`` (``what``: 'results', 'checkpoint') inside this block: SIGINT is held until the
        write ends; a write the environment refuses becomes a UserError naming the file."""
        path = Path(path)
        pending = []
        previous = None
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
            previous = signal.signal(signal.SIGINT, lambda sig, frame: pending.append(sig))
        try:
            yield
        except OSError as exc:
            code = exc.errno
            if code not in _ENV_ERRNOS and "No space left" not in str(exc):
                raise
            reason = os.strerror(code) if code else "write failed"
            tmp = path.with_name(path.name + ".tmp")
            if tmp.exists():
                tmp.unlink()
            kept = (f"the previous {path.name} is unchanged" if path.exists() else "nothing was written")
            if what == "checkpoint" and self.checkpoint_time is not None:
                kept = f"the checkpoint at t = {self.checkpoint_time:.6g} s is unchanged"
            raise UserError(f"{path}: cannot write the {what} ({reason}); {kept}") from None
        finally:
            if previous is not None:
                signal.signal(signal.SIGINT, previous)
        if pending:
            raise KeyboardInterrupt

    def checkpointed(self, path, t: float) -> None:
        self.checkpoint_path, self.checkpoint_time = Path(path), float(t)


@contextlib.contextmanager
def guarded(guard: RunGuard | None, path, option: str = "-o", resume_hint: str | None = "--resume"):
    """``guard`` for the block, or (None) a new :class:`RunGuard` of the results file ``path`` held for it:
    the run layer's drivers write through the guard of the command that called them, or their own."""
    if guard is not None:
        yield guard
        return
    with RunGuard(files=[(path, option)], resume_hint=resume_hint) as own:
        yield own
