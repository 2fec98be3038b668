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
