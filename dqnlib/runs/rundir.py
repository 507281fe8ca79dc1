"""The run directory: one trainer at a time (an ``fcntl.flock`` lock), no stale files, and the
test hook that stops a process at a chosen point so a kill test can kill it there."""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import stat
import time
from collections.abc import Iterator
from pathlib import Path

try:
    import fcntl
except ImportError:  # pragma: no cover - not on Linux/macOS
    fcntl = None

LOCK_NAME = ".lock"
"""The lock file of a run dir: ``fcntl.flock``-ed by the training process, holding its pid."""

TRAINER_FILES = ("config.json", "episodes.csv", "checkpoint.pt", "model.pt")
"""The files ``train`` writes (plus ``replay-*.pt``); ``--overwrite`` also removes ``eval*.json``
(the evaluation of a policy that is being replaced)."""

REPLAY_CHUNKS = "replay_chunks"
"""The directory (in a run dir) of the replay's content-addressed array chunks."""


class RunLockedError(OSError):
    """The run dir is locked by another training process (its pid is in the message)."""

    def __init__(self, message: str, pid: str = "unknown"):
        super().__init__(message)
        self.pid = pid


class LinkedFileError(ValueError):
    """A file or folder of a run dir is a symbolic link: nothing is read, written, removed or
    locked through one, so that a run never touches anything outside its own directory."""


def refuse_link(path: str | os.PathLike) -> Path:
    """``path``, if it is not a symbolic link (or does not exist); else LinkedFileError."""
    path = Path(path)
    try:
        is_link = stat.S_ISLNK(os.lstat(path).st_mode)
    except FileNotFoundError:
        return path
    if is_link:
        raise LinkedFileError(
            f"{path} is a symbolic link (to {os.readlink(path)}): a run dir's files must be its "
            "own, nothing is used through a link; replace the link by the file (or folder) "
            "itself, or remove it"
        )
    return path


def is_run_file(name: str) -> bool:
    """A name of the files the project reads, writes or locks in a run dir."""
    return (
        name in (*TRAINER_FILES, "validation.csv", LOCK_NAME, REPLAY_CHUNKS)
        or is_replay_file(name)
        or is_eval_file(name)
        or _is_temp(name)
    )


def is_eval_file(name: str) -> bool:
    """An evaluation's file: ``eval.json``, ``eval_<n>.json`` and other ``eval*.json``."""
    return name.startswith("eval") and name.endswith(".json")


def refuse_links(run_dir: str | os.PathLike) -> None:
    """LinkedFileError naming the first of the run's files in ``run_dir`` (and in its
    replay_chunks/) that is a symbolic link; nothing when there is none."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        return
    for entry in sorted(os.scandir(run_dir), key=lambda e: e.name):
        if is_run_file(entry.name):
            refuse_link(entry.path)
    chunks = run_dir / REPLAY_CHUNKS
    if chunks.is_dir():
        for entry in sorted(os.scandir(chunks), key=lambda e: e.name):
            refuse_link(entry.path)


_LOCK_FDS: set[int] = set()
_LENT: dict[Path, int] = {}  # run dir -> a lock this process holds for a lock_run_dir inside it
_BORROWED: set[int] = set()


def _close_locks_in_child() -> None:
    # A forked child (e.g. the env worker) must not keep the parent's lock alive: closing its
    # copy of the descriptor leaves the parent's lock in place (flock locks belong to the open
    # file, which the parent still holds).
    for fd in list(_LOCK_FDS):
        try:
            os.close(fd)
        except OSError:
            pass
    _LOCK_FDS.clear()
    _LENT.clear()
    _BORROWED.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_locks_in_child)


def lock_run_dir(run_dir: str | os.PathLike) -> int | None:
    """Take the exclusive lock of ``run_dir`` (created if needed) for this process.

    Returns the lock's file descriptor, for :func:`unlock_run_dir` (None where ``fcntl`` is
    missing, e.g. Windows: no lock). The kernel drops the lock when the process dies, however
    it dies, so a killed run never leaves its dir locked.

    Raises:
        RunLockedError: another process holds it; the message names that process's pid.
    """
    if fcntl is None:  # pragma: no cover - not on Linux/macOS
        return None
    run_dir = Path(run_dir)
    lent = _LENT.pop(run_dir.resolve(), None)
    if lent is not None:  # taken by this process for the caller (see lend_lock)
        _BORROWED.add(lent)
        return lent
    run_dir.mkdir(parents=True, exist_ok=True)
    fd = _open_lock(run_dir / LOCK_NAME, os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BaseException as e:
        if not isinstance(e, BlockingIOError):  # not "held by another process": as it is
            os.close(fd)
            raise
        try:
            pid = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
        finally:
            os.close(fd)
        raise RunLockedError(
            f"{run_dir} is in use by another training process (pid {pid}); wait for it to "
            "end or stop it, then --resume",
            pid,
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
    _LOCK_FDS.add(fd)
    return fd


def _open_lock(path: Path, flags: int) -> int:
    """The lock file opened without following a link (a link: LinkedFileError)."""
    flags |= getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOFOLLOW", 0)
    try:
        return os.open(path, flags, 0o644)
    except OSError as e:
        if e.errno == errno.ELOOP:
            refuse_link(path)
        raise


def unlock_run_dir(fd: int | None) -> None:
    """Release a lock taken by :func:`lock_run_dir` (the lock file stays, harmless). A lock
    lent by :func:`lend_lock` stays held: its lender releases it."""
    if fd in _BORROWED:
        _BORROWED.discard(fd)
    elif fd is not None and fd in _LOCK_FDS:
        _LOCK_FDS.discard(fd)
        os.close(fd)


@contextlib.contextmanager
def lend_lock(run_dir: str | os.PathLike) -> Iterator[int | None]:
    """Take ``run_dir``'s lock for the ``with`` block, and lend it to the first
    :func:`lock_run_dir` of this process inside it (e.g. the trainer's): the caller does its
    part (such as removing stale evaluations) and the trainer its own under one lock, with no
    moment between them where another process could take the dir.

    Raises:
        RunLockedError: another process holds it.
    """
    fd = lock_run_dir(run_dir)
    key = Path(run_dir).resolve()
    if fd is not None:
        _LENT[key] = fd
    try:
        yield fd
    finally:
        if _LENT.get(key) == fd:
            del _LENT[key]
        _BORROWED.discard(fd)
        unlock_run_dir(fd)


def run_dir_is_locked(run_dir: str | os.PathLike) -> bool:
    """Whether another process holds ``run_dir``'s lock now (a training is running there).

    Raises:
        LinkedFileError: the lock file is a symbolic link.
    """
    path = Path(run_dir) / LOCK_NAME
    if not os.path.lexists(path):
        return False
    if fcntl is None:  # pragma: no cover
        return False
    fd = _open_lock(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)  # closing drops the shared lock we may have taken
    return False


def _is_temp(name: str) -> bool:
    """A temp file of :func:`~dqnlib.runs.files.atomic_write_bytes` for one of the trainer's
    files or an evaluation's (``.eval.json.<random>.tmp``)."""
    if not (name.startswith(".") and name.endswith(".tmp")):
        return False
    if name.startswith(".eval") and ".json." in name:
        return True
    return name.startswith(tuple(f".{f}." for f in TRAINER_FILES) + (".replay",))


def remove_stale_temp_files(run_dir: str | os.PathLike) -> list[str]:
    """Remove the temp files a killed trainer or evaluation left in ``run_dir`` (call with the
    lock held: no one else writes there then). A link is removed, never what it points to."""
    removed = []
    for p in sorted(Path(run_dir).iterdir()):
        if _is_temp(p.name) and (p.is_symlink() or p.is_file()):
            p.unlink()
            removed.append(p.name)
    return removed


def run_dir_contents(run_dir: str | os.PathLike) -> list[str]:
    """What ``run_dir`` holds, apart from its lock file and the trainer's temp files."""
    d = Path(run_dir)
    if not d.is_dir():
        return []
    return sorted(p.name for p in d.iterdir() if p.name != LOCK_NAME and not _is_temp(p.name))


def is_replay_file(name: str) -> bool:
    """A replay file's name: ``replay-<step>-<token>.pt``, or an older run's ``replay.pt``."""
    return name == "replay.pt" or (name.startswith("replay-") and name.endswith(".pt"))


def remove_run_files(run_dir: str | os.PathLike) -> list[str]:
    """``--overwrite``: remove a run's own files (those ``train`` and ``eval`` write), nothing
    else. A link among them is removed itself, never what it points to."""
    removed = []
    for p in sorted(Path(run_dir).iterdir()):
        ours = p.name in TRAINER_FILES or is_replay_file(p.name) or is_eval_file(p.name)
        if p.is_symlink() and (ours or p.name == REPLAY_CHUNKS):
            p.unlink()
            removed.append(p.name)
        elif p.is_file() and ours:
            p.unlink()
            removed.append(p.name)
        elif p.is_dir() and p.name == REPLAY_CHUNKS:
            shutil.rmtree(p)  # removes the links inside, not what they point to
            removed.append(p.name)
    return removed


_PAUSES: dict[str, int] = {}


def pause_for_tests(point: str) -> None:
    """A hook for kill tests; nothing happens unless ``DQNLIB_TEST_PAUSE`` names ``point``.

    Then its ``DQNLIB_TEST_PAUSE_AT``-th pass (default the first) writes the pid to the file
    ``DQNLIB_TEST_PAUSE_FILE`` and sleeps until the process is killed, so a test can kill it at
    exactly that point. Points: ``atomic-write:<file name>`` (temp file written, not yet renamed)
    and ``replay-saved`` (a checkpoint's replay written, its checkpoint.pt not yet).
    """
    if os.environ.get("DQNLIB_TEST_PAUSE") != point:
        return
    _PAUSES[point] = _PAUSES.get(point, 0) + 1
    if _PAUSES[point] != int(os.environ.get("DQNLIB_TEST_PAUSE_AT", "1")):
        return
    Path(os.environ["DQNLIB_TEST_PAUSE_FILE"]).write_text(f"{os.getpid()}\n")
    while True:
        time.sleep(1)
