"""The Python names of release 0.1 that changed, kept as aliases for one release.

Release 0.1 called every finger's contact geom a "plate" (the paper's hand has plates; the
Allegro hand has capsule tips). Its names stay usable beside the generic ones
(``HandModel.plate_half_size`` beside ``contact_box_half_size``, ...): each alias is made
here (:func:`renamed_property`, :func:`renamed_function`) and warns with a
:class:`DeprecationWarning` that names the new name. Module constants cannot warn and are
plain assignments. Nothing written to plan files or printed changed.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable
from typing import Any, ParamSpec, TypeVar

P = ParamSpec("P")
R = TypeVar("R")


def warn_renamed(old: str, new: str) -> None:
    """Warn that ``old`` is the 0.1 name of ``new`` (a :class:`DeprecationWarning`).

    Called from an alias: the warning names the line that used the alias.

    Args:
        old: the old name as the user wrote it (``"HandModel.plate_pose"``).
        new: the name to use instead.
    """
    warnings.warn(
        f"{old} is deprecated; use {new} (the old name goes in the next release)",
        DeprecationWarning,
        stacklevel=3,
    )


def renamed_property(owner: str, old: str, new: str) -> Any:
    """A read-only property ``old`` of class ``owner`` that warns and reads attribute ``new``.

    Use in a class body: ``plate_half_size = renamed_property("HandModel",
    "plate_half_size", "contact_box_half_size")``.
    """

    def read(self: object) -> Any:
        warn_renamed(f"{owner}.{old}", new)
        return getattr(self, new)

    return property(read, doc=f"Deprecated alias of ``{new}`` (the 0.1 name).")


def renamed_function(old: str, new: Callable[P, R]) -> Callable[P, R]:
    """A function (or method) named ``old`` that warns and calls ``new``, same signature.

    Use at module level (``plate_faces = renamed_function("plate_faces",
    contact_face_corners)``) or in a class body for a method.
    """

    @functools.wraps(new)
    def alias(*args: P.args, **kwargs: P.kwargs) -> R:
        warn_renamed(old, new.__name__)
        return new(*args, **kwargs)

    alias.__name__, alias.__qualname__ = old.rpartition(".")[2], old
    alias.__doc__ = f"Deprecated alias of :func:`{new.__name__}` (the 0.1 name)."
    return alias
