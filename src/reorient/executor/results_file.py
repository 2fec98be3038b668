"""The JSON-lines results file: written as tasks finish, read back by ``resume``."""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from reorient.errors import ReorientError
from reorient.executor.options import ExecutorOptions
from reorient.executor.outcomes import TaskOutcome, TaskStatus

#: Version of the results file's layout.
RESULTS_FORMAT = 1


def task_key(item: object) -> str:
    """A task's identity in a results file: the first 16 hex digits of sha256(repr(item))."""
    return hashlib.sha256(repr(item).encode("utf-8")).hexdigest()[:16]


def describe_function(func: Callable[..., Any]) -> str:
    """``module:qualname`` of a function, or of a callable object's class with its repr."""
    if hasattr(func, "__qualname__"):
        return f"{func.__module__}:{func.__qualname__}"
    cls = type(func)
    return f"{cls.__module__}:{cls.__qualname__}:{func!r}"



class ResultsLog:
    """The JSON-lines results file: a header line, then one line per finished task."""

    def __init__(self, path: Path, handle: Any, finished: dict[str, dict[str, Any]]) -> None:
        self.path = path
        self.handle = handle
        self.finished = finished

    @classmethod
    def open(cls, opts: ExecutorOptions, func: Callable[..., Any], keys: list[str]) -> ResultsLog:
        from reorient.atomic_io import atomic_open, check_writable

        path = check_writable(opts.results_path)  # type: ignore[arg-type]
        header = {"reorient_results": RESULTS_FORMAT, "function": describe_function(func)}
        finished: dict[str, dict[str, Any]] = {}
        kept: list[str] = []
        if path.exists() and not opts.resume:
            raise ReorientError(
                f"results file {path} exists: pass --resume to continue it, or remove it"
            )
        if path.exists():
            finished, kept = _read_results(path, header)
        # (Re)write header and the finished lines atomically, dropping failed, partial lines.
        with atomic_open(path) as handle:
            handle.write(json.dumps(header) + "\n")
            for line in kept:
                handle.write(line + "\n")
        try:
            handle = path.open("a", encoding="utf-8")
        except OSError as exc:
            raise ReorientError(f"cannot append to results file {path}: {exc}") from None
        return cls(path, handle, finished)

    def append(self, outcome: TaskOutcome[Any]) -> None:
        row = {
            "index": outcome.index,
            "key": outcome.key,
            "status": outcome.status.value,
            "attempts": outcome.attempts,
            "elapsed_s": outcome.elapsed_s,
            "error": outcome.error,
            "result": outcome.result,
        }
        try:
            text = json.dumps(row, allow_nan=True)
        except (TypeError, ValueError) as exc:
            raise ReorientError(
                f"task {outcome.index}'s result cannot be written as JSON: {exc}"
            ) from None
        self.handle.write(text + "\n")
        self.handle.flush()
        os.fsync(self.handle.fileno())

    def close(self) -> None:
        self.handle.close()


def _read_results(
    path: Path, header: dict[str, Any]
) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """The finished rows of a results file by key, and their lines as they stand."""
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        raise ReorientError(f"cannot read results file {path}: {exc}") from None
    try:
        first = json.loads(lines[0]) if lines else None
    except json.JSONDecodeError:
        first = None
    if not isinstance(first, dict) or first.get("reorient_results") != RESULTS_FORMAT:
        raise ReorientError(f"{path} is not a reorient results file (version {RESULTS_FORMAT})")
    if first.get("function") != header["function"]:
        raise ReorientError(
            f"results file {path} holds tasks of {first.get('function')}, not of "
            f"{header['function']}: use another --results file"
        )
    finished: dict[str, dict[str, Any]] = {}
    kept: list[str] = []
    for line in lines[1:]:
        try:
            row = json.loads(line)
        except json.JSONDecodeError:  # the line being written when the run was killed
            continue
        if isinstance(row, dict) and row.get("status") == TaskStatus.DONE.value and "key" in row:
            if row["key"] not in finished:
                finished[row["key"]] = row
                kept.append(line)
    return finished, kept


