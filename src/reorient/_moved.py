"""The module paths of release 0.1, kept importable for one release.

The package was regrouped by concept (``docs/architecture.md``): ``reorient.hand_model``
is now ``reorient.model.hand_model``, ``reorient.connect`` (the function's module) is
``reorient.connect.local_planner``, and so on (:data:`MOVED`). ``import reorient.hand_model``
still works: the finder below answers for every old path with the module at its new one
(the same module object, so a monkeypatch or an ``isinstance`` through either path sees
the other) and warns with a :class:`DeprecationWarning` naming the new path.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType

#: Old path -> new path, for every module that moved.
MOVED = {
    "reorient.mujoco_native": "reorient.model.mujoco_native",
    "reorient.model_io": "reorient.model.model_io",
    "reorient.hand_description": "reorient.model.hand_description",
    "reorient.hand_model": "reorient.model.hand_model",
    "reorient.configuration": "reorient.model.configuration",
    "reorient.contact_kinematics": "reorient.model.contact_kinematics",
    "reorient.layouts": "reorient.model.layouts",
    "reorient.geom_bounds": "reorient.model.geom_bounds",
    "reorient.surfaces": "reorient.model.surfaces",
    "reorient.trajectory": "reorient.connect.trajectory",
    "reorient.contact_forces": "reorient.connect.contact_forces",
    "reorient.dynamics": "reorient.connect.dynamics",
    "reorient.clearance": "reorient.connect.clearance",
    "reorient.checks": "reorient.connect.checks",
    "reorient.kinematic_kernel": "reorient.connect.kinematic_kernel",
    "reorient.segments": "reorient.connect.segments",
    "reorient.sampling": "reorient.search.sampling",
    "reorient.subgoal_planner": "reorient.search.subgoal_planner",
    "reorient.strategies": "reorient.search.strategies",
    "reorient.shortcut": "reorient.search.shortcut",
    "reorient.preflight": "reorient.search.preflight",
    "reorient.plan_file": "reorient.plans.plan_file",
    "reorient.plan_schema": "reorient.plans.plan_schema",
    "reorient.validation": "reorient.plans.validation",
    "reorient.controllers": "reorient.execution.controllers",
    "reorient.simulation": "reorient.execution.simulation",
    "reorient.playback": "reorient.execution.playback",
    "reorient.report": "reorient.media.report",
    "reorient.video": "reorient.media.video",
    "reorient.viewer": "reorient.media.viewer",
    "reorient.export": "reorient.media.export",
    "reorient.bench": "reorient.studies.bench",
    "reorient.reach": "reorient.studies.reach",
    "reorient.sweep": "reorient.studies.sweep",
    "reorient.robustness": "reorient.studies.robustness",
    "reorient.executor": "reorient.studies.executor",
}


class _Alias(importlib.abc.Loader):
    """Loads an old path as the module at its new path."""

    def __init__(self, new: str) -> None:
        self.new = new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        warnings.warn(
            f"{spec.name} moved to {self.new}; the old path goes in the next release",
            DeprecationWarning,
            stacklevel=2,
        )
        return importlib.import_module(self.new)

    def exec_module(self, module: ModuleType) -> None:
        """Nothing to run: the module at the new path is already executed."""


class _MovedFinder(importlib.abc.MetaPathFinder):
    """Finds the old paths of :data:`MOVED` (and any module under an old package path)."""

    def find_spec(
        self, fullname: str, path: object = None, target: object = None
    ) -> importlib.machinery.ModuleSpec | None:
        new = MOVED.get(fullname)
        if new is None:
            head, _, tail = fullname.rpartition(".")
            while head and head not in MOVED:
                head, _, more = head.rpartition(".")
                tail = f"{more}.{tail}"
            if not head:
                return None
            new = f"{MOVED[head]}.{tail}"
        return importlib.machinery.ModuleSpec(fullname, _Alias(new))


def install() -> None:
    """Put the finder on ``sys.meta_path`` once."""
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(_MovedFinder())
