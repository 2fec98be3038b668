"""Atomic output files and folders: write beside the target, then rename into place.

A reader never sees a partial file, and an interrupted run leaves the old file (or none)
in place. Output paths are untrusted too:

* only a regular file is ever replaced: a FIFO, a device, a socket is refused (so
  ``--out /dev/null`` never replaces ``/dev/null``, even as root);
* a symlink is followed: its target is written (atomically, beside the target), the
  link stays;
* a name too long, a path under ``/proc``, a read-only or full file system: one line
  (:class:`~reorient.errors.ReorientError`), no traceback, no temporary file left.

Folder outputs (``report``, ``run``) are written by :func:`atomic_folder` into a temporary
folder and moved into place at the end; on an error, SIGINT or SIGTERM the temporary folder
is removed and the target folder is as it was.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import stat
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

from reorient.errors import ReorientError

#: Longest file name most file systems allow (bytes); temporary names stay within it.
NAME_MAX = 255


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _shown(path: str | os.PathLike[str]) -> str:
    text = str(path)
    return repr(text if len(text) <= 120 else text[:60] + "..." + text[-40:])


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc) or exc.__class__.__name__


def resolve_output(path: str | os.PathLike[str]) -> Path:
    """The file that writing ``path`` will replace: ``path``, or its symlink's final target.

    Raises:
        ReorientError: the path (or its target) exists and is not a regular file, or it
            cannot be examined (name too long, permission, ...).
    """
    target = Path(path)
    try:
        if target.is_symlink():
            target = Path(os.path.realpath(target))
        info = os.stat(target)
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise ReorientError(f"cannot write {_shown(path)}: {_reason(exc)}") from None
    if not stat.S_ISREG(info.st_mode):
        kind = _kind(info.st_mode)
        if kind == "a directory":
            raise ReorientError(f"cannot write {_shown(path)}: it is a directory")
        raise ReorientError(
            f"cannot write {_shown(path)}: it is {kind}; only a regular file is replaced"
        )
    return target


def check_writable(path: str | os.PathLike[str]) -> Path:
    """Fail early, with a one-line message, if ``path`` cannot be written.

    Args:
        path: the output file that will be written later.

    Returns:
        The path as a :class:`Path`.

    Raises:
        ReorientError: the parent folder is missing or not writable, the path is a folder,
            a FIFO, a device or a socket, or its name is too long.
    """
    given = Path(path)
    target = resolve_output(given)
    parent = target.parent if str(target.parent) else Path(".")
    if len(os.fsencode(target.name)) > NAME_MAX:
        raise ReorientError(f"cannot write {_shown(given)}: file name too long")
    try:
        parent_is_dir = parent.is_dir()
    except OSError as exc:
        raise ReorientError(f"cannot write {_shown(given)}: {_reason(exc)}") from None
    if not parent_is_dir:
        raise ReorientError(
            f"cannot write {_shown(given)}: folder {_shown(parent)} does not exist"
        )
    if not os.access(parent, os.W_OK):
        raise ReorientError(
            f"cannot write {_shown(given)}: folder {_shown(parent)} is not writable"
        )
    return given


def _temp_prefix(name: str) -> str:
    stem = os.fsdecode(os.fsencode(name)[: NAME_MAX - 32])
    return f".{stem}."


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO]:  # type: ignore[type-arg]
    """Open a temporary file beside ``path`` (or its symlink's target); rename it over it.

    On any exception (including KeyboardInterrupt and SIGTERM's
    :class:`~reorient.errors.Terminated`) the temporary file is removed and ``path`` is
    untouched. An operating-system error becomes a one-line :class:`ReorientError`.
    """
    check_writable(path)
    target = resolve_output(path)
    try:
        fd, tmp = tempfile.mkstemp(
            prefix=_temp_prefix(target.name), suffix=".tmp", dir=target.parent or "."
        )
    except OSError as exc:
        raise ReorientError(f"cannot write {_shown(path)}: {_reason(exc)}") from None
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
        with os.fdopen(fd, mode) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        resolve_output(path)  # still not a FIFO or device at the moment of the rename
        os.replace(tmp, target)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise ReorientError(f"cannot write {_shown(path)}: {_reason(exc)}") from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write(
    path: str | os.PathLike[str], writer: Callable[[IO], None], binary: bool = False
) -> Path:  # type: ignore[type-arg]
    """Call ``writer(handle)`` on a temporary file, then rename it to ``path``.

    Returns:
        The written path.
    """
    with atomic_open(path, "wb" if binary else "w") as handle:
        writer(handle)
    return Path(path)


# ---------------------------------------------------------------------------- folders
def check_folder(path: str | os.PathLike[str]) -> Path:
    """Check that ``path`` can become an output folder (exists as one, or can be created).

    Returns:
        The folder that will be written (a symlink's target, resolved).

    Raises:
        ReorientError: it exists and is not a folder, or no existing ancestor is writable.
    """
    given = Path(path)
    try:
        folder = Path(os.path.realpath(given))
        if folder.exists():
            info = os.stat(folder)
            if not stat.S_ISDIR(info.st_mode):
                raise ReorientError(
                    f"cannot use {_shown(given)} as output folder: it is {_kind(info.st_mode)}"
                    if _kind(info.st_mode) != "not a regular file"
                    else f"cannot use {_shown(given)} as output folder: it is not a folder"
                )
            if not os.access(folder, os.W_OK):
                raise ReorientError(f"cannot write into folder {_shown(given)}: not writable")
            return folder
        if any(len(os.fsencode(part)) > NAME_MAX for part in folder.parts):
            raise ReorientError(f"cannot create folder {_shown(given)}: file name too long")
        ancestor = folder.parent
        while not ancestor.exists():
            ancestor = ancestor.parent
        if not ancestor.is_dir():
            raise ReorientError(
                f"cannot create folder {_shown(given)}: {_shown(ancestor)} is not a folder"
            )
        if not os.access(ancestor, os.W_OK):
            raise ReorientError(
                f"cannot create folder {_shown(given)}: {_shown(ancestor)} is not writable"
            )
    except OSError as exc:
        raise ReorientError(
            f"cannot use {_shown(given)} as output folder: {_reason(exc)}"
        ) from None
    return folder


def _merge(source: Path, target: Path) -> None:
    """Move every entry of ``source`` into the existing folder ``target`` (renames)."""
    for entry in sorted(source.iterdir(), key=lambda p: p.name == "index.html"):
        dest = target / entry.name
        if entry.is_dir() and not entry.is_symlink() and dest.is_dir():
            _merge(entry, dest)
        else:
            try:
                mode = os.lstat(dest).st_mode
            except FileNotFoundError:
                mode = stat.S_IFREG
            if not (stat.S_ISREG(mode) or stat.S_ISLNK(mode)):
                raise ReorientError(f"cannot write {_shown(dest)}: it is {_kind(mode)}")
            os.replace(entry, dest)


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Write a folder output atomically: yield a temporary folder, move it into place.

    * ``path`` missing: the temporary folder is a hidden sibling, renamed to ``path`` at the
      end (missing parents are created, and removed again on failure).
    * ``path`` an existing folder: its other files are kept; the temporary folder is
      hidden inside it, and at the end each new file is renamed over its old version
      (``index.html`` last), with SIGINT and SIGTERM held back for those renames.

    On any exception (an error, KeyboardInterrupt, SIGTERM's ``Terminated``) the temporary
    folder and any parents created for it are removed; ``path`` is as it was.

    Raises:
        ReorientError: see :func:`check_folder`; or an operating-system error, in one line.
    """
    folder = check_folder(path)
    existed = folder.exists()
    created: list[Path] = []
    try:
        if existed:
            parent = folder
        else:
            missing = [p for p in [folder.parent, *folder.parent.parents] if not p.exists()]
            for p in reversed(missing):
                p.mkdir()
                created.append(p)
            parent = folder.parent
        prefix = _temp_prefix(folder.name or "out")
        tmp = Path(tempfile.mkdtemp(prefix=prefix, suffix=".tmp", dir=parent))
    except OSError as exc:
        for p in reversed(created):
            with contextlib.suppress(OSError):
                p.rmdir()
        raise ReorientError(f"cannot create folder {_shown(path)}: {_reason(exc)}") from None
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        blocked = {signal.SIGINT, signal.SIGTERM}
        old = signal.pthread_sigmask(signal.SIG_BLOCK, blocked)
        try:
            if existed:
                _merge(tmp, folder)
                tmp.rmdir()
            else:
                os.rename(tmp, folder)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        for p in reversed(created):
            with contextlib.suppress(OSError):
                p.rmdir()
        if isinstance(exc, OSError):
            raise ReorientError(f"cannot write folder {_shown(path)}: {_reason(exc)}") from None
        raise


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
