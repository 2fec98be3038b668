"""MuJoCo's own messages: caught, counted and reported in one line, never written to disk.

MuJoCo's default warning handler prints every warning to stderr and appends it to
``MUJOCO_LOG.TXT`` in the current folder (a model with a NaN gravity warns at every step:
tens of thousands of lines). :func:`install` replaces that handler with one that keeps the
first message and a count; the CLI shows them as one line (:func:`summary`). MuJoCo's
errors already reach Python as exceptions through its bindings.

The handler is process-wide (MuJoCo has one); :func:`install` is idempotent and
:func:`uninstall` restores MuJoCo's default.
"""

from __future__ import annotations

import threading

_lock = threading.Lock()
_first: list[str] = []
_count = [0]
_installed = [False]


def _on_warning(message: str) -> None:
    with _lock:
        _count[0] += 1
        if not _first:
            _first.append(" ".join(str(message).split()))


def install() -> None:
    """Route MuJoCo's warnings to this module (nothing printed, no ``MUJOCO_LOG.TXT``)."""
    import mujoco

    if not _installed[0]:
        mujoco.set_mju_user_warning(_on_warning)
        _installed[0] = True


def uninstall() -> None:
    """Restore MuJoCo's default warning handler."""
    import mujoco

    if _installed[0]:
        mujoco.set_mju_user_warning(None)
        _installed[0] = False


def take() -> tuple[str | None, int]:
    """The first warning since the last call and how many there were; resets both."""
    with _lock:
        first = _first[0] if _first else None
        count = _count[0]
        _first.clear()
        _count[0] = 0
    return first, count


def summary() -> str | None:
    """One line about the warnings since the last call (and reset), or None if there were none."""
    first, count = take()
    if first is None:
        return None
    more = f" ({count} warnings)" if count > 1 else ""
    return f"MuJoCo warned: {first}{more}"
