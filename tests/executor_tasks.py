"""Module-level task functions for the executor tests (workers import them by name).

Each item is ``(value, action, marker_dir)``: the task leaves one file in ``marker_dir``
per call (so a test counts how often a task really ran), then does ``action``.
"""

from __future__ import annotations

import os
import threading
import time
import uuid
from pathlib import Path
from typing import Any

#: An item of the test tasks: (value, action, marker folder or "").
Item = tuple[int, str, str]


def task(item: Item) -> dict[str, Any]:
    """``{"value", "square", "pid"}`` after ``action``: ok, raise, hang, die, sleep, unpicklable."""
    value, action, marker_dir = item
    if marker_dir:
        (Path(marker_dir) / f"{value}-{uuid.uuid4().hex}").touch()
    if action == "raise":
        raise ValueError(f"value {value} is bad")
    if action == "hang":
        time.sleep(600)
    if action == "die":
        os._exit(7)
    if action == "sleep":
        time.sleep(0.5)
    if action == "unpicklable":
        return {"value": value, "lock": threading.Lock()}  # cannot be sent back
    return {"value": value, "square": value * value, "pid": os.getpid()}


def calls(marker_dir: Path, value: int | None = None) -> int:
    """How many times ``task`` ran (for ``value``, or for any) with this marker folder."""
    names = [p.name for p in Path(marker_dir).iterdir()]
    if value is None:
        return len(names)
    return sum(1 for n in names if n.split("-")[0] == str(value))


#: How often a :class:`CountingTask` was unpickled in this process.
UNPICKLED = 0


class CountingTask:
    """A task object like ``TrialTask``: reports how often this process unpickled one."""

    def __init__(self) -> None:
        self.model: object | None = None
        self.builds = 0

    def __call__(self, value: int) -> dict[str, Any]:
        if self.model is None:  # "the model", built at the first task of this worker
            self.model = object()
            self.builds += 1
        return {"value": value, "pid": os.getpid(), "unpickled": UNPICKLED,
                "builds": self.builds}  # fmt: skip

    def __getstate__(self) -> dict[str, Any]:
        return {}

    def __setstate__(self, state: dict[str, Any]) -> None:
        global UNPICKLED
        UNPICKLED += 1
        self.model = None
        self.builds = 0
