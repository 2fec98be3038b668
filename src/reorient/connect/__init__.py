"""CONNECT (section IV-B): the local planner between two configurations.

``local_planner`` runs it: the object trajectory of eq. (13) (``trajectory``), the contact
kinematics' solve of eq. (6) with the compiled kernels (``kinematic_kernel``), the contact
forces (``contact_forces``), the dynamics (``dynamics``), every validity condition
(``checks``), the proven clearance between samples (``clearance``) and the segment's
values (``segments``).

``from reorient.connect import connect`` (the path of release 0.1) still gives the function:
this package's attributes not defined here are looked up in ``local_planner``, on first use
(so that importing one part of CONNECT does not import all of it).
"""

from __future__ import annotations

import importlib
from typing import Any

_PARTS = frozenset({"checks", "clearance", "contact_forces", "dynamics", "kinematic_kernel",
                    "local_planner", "segments", "trajectory"})  # fmt: skip


def __getattr__(name: str) -> Any:
    if name in _PARTS:
        return importlib.import_module(f"{__name__}.{name}")
    if name.startswith("__"):
        raise AttributeError(name)
    local_planner = importlib.import_module(f"{__name__}.local_planner")
    try:
        return getattr(local_planner, name)
    except AttributeError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
