"""One owner per results file: an advisory lock held for the whole run.

The lock is ``fcntl.flock`` on a lock file beside the results file (``.NAME.lock``, holding
the owner's PID), not on the results file itself, so that the results file may be rewritten
(swapped) under the lock. The kernel releases the lock when its owner exits, however it
exits (SIGKILL included); a lock file left behind by a killed run is simply taken over.

A lock file is removed by its owner at the end; a second process that opened it just
before would then lock a deleted file, so :meth:`FileLock.acquire` checks, once it holds
the lock, that the path still names the file it locked, and starts again if not.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import os
from pathlib import Path

from reorient.errors import ReorientError


def lock_path(path: Path) -> Path:
    """The lock file of ``path``: ``.NAME.lock`` in the same folder (of the file a symlink
    names: :meth:`FileLock.acquire` resolves ``path`` first)."""
    return path.with_name(f".{path.name}.lock")


class FileLock:
    """An exclusive advisory lock on ``path`` (through its lock file).

    Args:
        path: the file the lock protects.
        fd: the open, locked lock file.
    """

    def __init__(self, path: Path, fd: int) -> None:
        self.path = path
        self.fd: int | None = fd

    @classmethod
    def acquire(cls, path: Path, what: str = "results file") -> FileLock:
        """Lock ``path`` for this process, or refuse at once (never waits).

        Args:
            path: the file to own.
            what: how the messages name it.

        Raises:
            ReorientError: another process holds the lock (the message names its PID), or
                the lock file cannot be created (a read-only folder, ...).
        """
        target = lock_path(Path(os.path.realpath(path)))  # one lock for every name of the file
        for _ in range(100):  # another owner may remove the file between open and lock
            try:
                fd = os.open(target, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            except OSError as exc:
                raise ReorientError(
                    f"cannot lock {what} {path}: {exc.strerror or exc} ({target})"
                ) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = _read_pid(fd)
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    who = f"process {holder}" if holder else "another process"
                    raise ReorientError(
                        f"{what} {path} is in use by {who} (another reorient run): wait for "
                        f"it to end, or use another {what}"
                    ) from None
                raise ReorientError(
                    f"cannot lock {what} {path}: {exc.strerror or exc}"
                ) from None
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(target))
            except FileNotFoundError:
                same = False
            if not same:  # its last owner removed it after we opened it: open the new one
                os.close(fd)
                continue
            with contextlib.suppress(OSError):  # the lock holds even if the PID cannot be written
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            return cls(path, fd)
        raise ReorientError(f"cannot lock {what} {path}: its lock file keeps changing")

    def release(self) -> None:
        """Remove the lock file and drop the lock (idempotent)."""
        if self.fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(lock_path(Path(os.path.realpath(self.path))))
        with contextlib.suppress(OSError):
            os.close(self.fd)
        self.fd = None


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
    except OSError:
        return None
    return int(text) if text.isdigit() else None
