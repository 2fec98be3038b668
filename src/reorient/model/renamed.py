"""The Python names of release 0.1 that changed, kept as aliases for one release.

Release 0.1 called every finger's contact geom a "plate" (the paper's hand has plates; the
Allegro hand has capsule tips). Its names stay importable beside the generic ones
(``HandModel.plate_half_size`` beside ``contact_box_half_size``, ...); each alias calls
:func:`warn_renamed`, so a use says which name to write instead. Module constants cannot
warn and are plain assignments. Nothing written to plan files or printed changed.
"""

from __future__ import annotations

import warnings


def warn_renamed(old: str, new: str) -> None:
    """Warn that ``old`` is the 0.1 name of ``new`` (a :class:`DeprecationWarning`).

    Called from the alias itself: the warning names the alias's caller's line.

    Args:
        old: the old name as the user wrote it (``"HandModel.plate_pose"``).
        new: the name to use instead.
    """
    warnings.warn(
        f"{old} is deprecated; use {new} (the old name goes in the next release)",
        DeprecationWarning,
        stacklevel=3,
    )
