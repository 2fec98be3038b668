"""Atomic output files: write to a temporary file beside the target, then rename.

A reader never sees a partial file, and an interrupted run leaves the old file
(or none) in place.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

from reorient.errors import ReorientError


def check_writable(path: str | os.PathLike[str]) -> Path:
    """Fail early, with a one-line message, if ``path`` cannot be written.

    Args:
        path: the output file that will be written later.

    Returns:
        The path as a :class:`Path`.

    Raises:
        ReorientError: the parent folder is missing or not writable, or the path is a folder.
    """
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise ReorientError(f"cannot write {str(target)!r}: it is a directory")
    if not parent.is_dir():
        raise ReorientError(f"cannot write {str(target)!r}: folder {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK):
        raise ReorientError(f"cannot write {str(target)!r}: folder {str(parent)!r} is not writable")
    return target


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO]:  # type: ignore[type-arg]
    """Open a temporary file beside ``path``; rename it over ``path`` on success.

    On any exception (including KeyboardInterrupt) the temporary file is removed
    and ``path`` is untouched.
    """
    target = check_writable(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent or ".")
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
        with os.fdopen(fd, mode) as handle:
            yield handle
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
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
