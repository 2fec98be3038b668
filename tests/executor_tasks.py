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
    """``{"value", "square", "pid"}`` after ``action``: ok, raise, hang, die, die-once (the
    first call's worker dies), sleep, unpicklable."""
    value, action, marker_dir = item
    if marker_dir:
        (Path(marker_dir) / f"{value}-{uuid.uuid4().hex}").touch()
    if action == "raise":
        raise ValueError(f"value {value} is bad")
    if action == "hang":
        time.sleep(600)
    if action == "die":
        os._exit(7)
    if action == "die-once":  # the first attempt's worker dies, a retry finishes
        died = Path(marker_dir) / f"{value}-died"
        if not died.exists():
            died.touch()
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


class CheckedTask:
    """``task`` with the executor's hooks: a result read back must be ``task``'s own row."""

    def __call__(self, item: Item) -> dict[str, Any]:
        return task(item)

    def check_result(self, item: Item, result: Any) -> str | None:
        if not isinstance(result, dict):
            return "result is not an object"
        for name in ("value", "square"):
            if not isinstance(result.get(name), int) or isinstance(result.get(name), bool):
                return f"result has no integer {name!r}"
        if result["value"] != item[0]:
            return f"result is of value {result['value']}, not {item[0]}"
        return None


class ContentTask:
    """A task whose result depends on a file's content: ``fingerprint`` hashes the file."""

    def __init__(self, path: str) -> None:
        self.path = path

    def fingerprint(self, item: Item) -> str:
        return Path(self.path).read_text()

    def __call__(self, item: Item) -> dict[str, Any]:
        return {**task(item), "content": Path(self.path).read_text()}


class SlowStartTask:
    """A task object whose ``prepare`` (its "model build") takes ``prepare_s`` seconds."""

    def __init__(self, prepare_s: float) -> None:
        self.prepare_s = prepare_s
        self.prepared = False

    def prepare(self) -> None:
        time.sleep(self.prepare_s)
        self.prepared = True

    def __call__(self, item: Item) -> dict[str, Any]:
        if not self.prepared:
            raise RuntimeError("a task ran before prepare")
        return task(item)


class DyingStartTask:
    """A task object whose worker dies in ``prepare`` the first ``deaths`` times (any worker).

    Starts are counted with files ``start-*`` in ``marker_dir``; ``deaths < 0``: always;
    ``die_at``: also the starts of these numbers (0: the first worker to start).
    """

    def __init__(self, marker_dir: str, deaths: int = 0, die_at: tuple[int, ...] = ()) -> None:
        self.marker_dir = marker_dir
        self.deaths = deaths
        self.die_at = die_at

    def prepare(self) -> None:
        folder = Path(self.marker_dir)
        started = len(list(folder.glob("start-*")))
        (folder / f"start-{uuid.uuid4().hex}").touch()
        if self.deaths < 0 or started < self.deaths or started in self.die_at:
            os._exit(3)

    def __call__(self, item: Item) -> dict[str, Any]:
        return task(item)


class RaisingPrepareTask:
    """A task object whose ``prepare`` raises (a model that cannot be built)."""

    def prepare(self) -> None:
        raise ValueError("the model cannot be built")

    def __call__(self, item: Item) -> dict[str, Any]:
        return task(item)
