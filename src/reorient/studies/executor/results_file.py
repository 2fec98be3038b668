"""The JSON-lines results file: written as tasks finish, read back (and checked) by resume.

Layout (format 2)::

    {"reorient_results": 2, "run": "reach", "function": "reorient.studies.reach:ReachTask"}
    {"run": "reach", "index": 3, "key": "9f2c...", "status": "done", "attempts": 1,
     "elapsed_s": 0.52, "error": null, "faults": [], "result": {...}}
    ...

One owner: the run holds :class:`~reorient.studies.executor.file_lock.FileLock` on the file from
:meth:`ResultsLog.open` to :meth:`ResultsLog.close`; a second run on it refuses (naming the
owner's PID). Each row is one ``write`` of a whole line on an ``O_APPEND`` descriptor, then
``fsync``; a short or failed write (a full disk, an I/O error) is cut back to the previous
length, so the file holds only whole rows, and the run ends (:class:`ResultsWriteError`).

The file is data from outside: :func:`read_results` is its one reader, and checks every row
(its fields, their types, and the task's own ``check_result``). A row that cannot be used
(not UTF-8, not JSON, cut short by a kill, a field missing or of the wrong type, a result
its task rejects, a row of the older format 1) is reported by line number and dropped, and
its task runs again; a row of another run (another command or sweep) refuses the file.
Resume rewrites the file (under the lock, atomically) only when it drops something;
otherwise it appends.

A task's key is the first 16 hex digits of ``sha256(context + repr(item))``, where the
context is the task function's ``fingerprint(item)``: a hash of what besides the item
decides its result (the model's content), so a changed model reruns its tasks.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from reorient.errors import ReorientError
from reorient.studies.executor.file_lock import FileLock
from reorient.studies.executor.outcomes import TaskOutcome, TaskStatus

#: Version of the results file's layout (1: keys of repr(item) alone, rows without "run").
RESULTS_FORMAT = 2

#: How many dropped rows are reported one by one (the rest are counted).
MAX_NOTES = 5

_KEY = re.compile(r"[0-9a-f]{16}")

#: Writes ``data`` to a file descriptor, returns the bytes written (``os.write``); tests
#: replace it with one that fails like a full disk.
os_write: Callable[[int, bytes], int] = os.write
#: Flushes a file descriptor to the disk (``os.fsync``).
os_fsync: Callable[[int], None] = os.fsync


class ResultsWriteError(ReorientError):
    """A row could not be written whole (the file was cut back to its last whole row)."""


def task_key(item: object, context: str = "") -> str:
    """A task's identity in a results file.

    Args:
        item: the task's argument (its ``repr`` names it).
        context: what besides the item decides the result (the task function's
            ``fingerprint(item)``, e.g. a hash of the model's content); "" for none.

    Returns:
        The first 16 hex digits of ``sha256(context + "\\n" + repr(item))`` (of ``repr(item)``
        alone without a context).
    """
    text = repr(item) if not context else f"{context}\n{item!r}"
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def content_digest(text: str | bytes) -> str:
    """sha256 of a text or bytes (e.g. a model's MJCF), as hex: a task key's context."""
    data = text.encode("utf-8") if isinstance(text, str) else text
    return hashlib.sha256(data).hexdigest()


def describe_function(func: Callable[..., Any]) -> str:
    """``module:qualname`` of a function, or of a callable object's class."""
    if hasattr(func, "__qualname__"):
        return f"{func.__module__}:{func.__qualname__}"
    cls = type(func)
    return f"{cls.__module__}:{cls.__qualname__}"


def _same_function(written: Any, ours: str) -> bool:
    """Whether a file's ``function`` names ours: the same qualname (the module may have moved,
    as ``reorient.reach`` to ``reorient.studies.reach``)."""
    return isinstance(written, str) and written.split(":")[-1] == ours.split(":")[-1]


# ---------------------------------------------------------------------------- checks

#: The JSON types of :func:`check_fields`: a name for each accepted Python type.
_TYPE_NAMES = {bool: "true/false", int: "an integer", float: "a number", str: "a string",
               list: "a list", dict: "an object", type(None): "null"}  # fmt: skip


def _is(value: Any, kinds: tuple[type, ...]) -> bool:
    if object in kinds:
        return True
    if isinstance(value, bool):
        return bool in kinds
    if isinstance(value, int) and float in kinds:
        return True
    return isinstance(value, kinds)


def check_fields(
    result: Any, fields: Mapping[str, type | tuple[type, ...]], what: str = "result"
) -> str | None:
    """What is wrong with a JSON object read back from a file, or None.

    Args:
        result: the parsed value.
        fields: required keys and their accepted types (``float`` accepts integers too,
            ``int`` never accepts true/false; ``type(None)`` allows null).
        what: how the message names the value.

    Returns:
        ``"result has no 'success'"``, ``"result 'candidates' is 'x', expected an
        integer"``, ..., or None when every field is there with an accepted type.
    """
    if not isinstance(result, dict):
        return f"{what} is {_shown(result)}, expected an object"
    for name, kinds in fields.items():
        accepted = kinds if isinstance(kinds, tuple) else (kinds,)
        if name not in result:
            return f"{what} has no {name!r}"
        if not _is(result[name], accepted):
            expected = " or ".join(_TYPE_NAMES.get(k, k.__name__) for k in accepted)
            return f"{what} {name!r} is {_shown(result[name])}, expected {expected}"
    return None


def _shown(value: Any) -> str:
    text = json.dumps(value, allow_nan=True) if _jsonable(value) else repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _jsonable(value: Any) -> bool:
    try:
        json.dumps(value, allow_nan=True)
    except (TypeError, ValueError):
        return False
    return True


def _row_problem(row: dict[str, Any], check: Callable[[str, Any], str | None]) -> str | None:
    """What is wrong with a parsed row (its ``run`` aside), or None."""
    key = row.get("key")
    if not isinstance(key, str) or not _KEY.fullmatch(key):
        return f"key is {_shown(key)}, not a task key" if "key" in row else "no key"
    status = row.get("status")
    if status not in (TaskStatus.DONE.value, TaskStatus.FAILED.value):
        return f"status is {_shown(status)}, expected \"done\" or \"failed\""
    problem = check_fields(
        row, {"index": int, "attempts": int, "elapsed_s": float, "faults": list}, what="row"
    )
    if problem is not None:
        return problem
    if row["index"] < 0 or row["attempts"] < 0:
        return "index and attempts must be >= 0"
    if not (math.isfinite(row["elapsed_s"]) and row["elapsed_s"] >= 0):
        return f"elapsed_s is {_shown(row['elapsed_s'])}, expected a time >= 0"
    if not all(isinstance(f, str) for f in row["faults"]):
        return "faults must be strings"
    if status == TaskStatus.FAILED.value:
        if not isinstance(row.get("error"), str):
            return "a failed row without an error"
        return None
    if "result" not in row:
        return "no result"
    problem = check(key, row["result"])
    return None if problem is None else problem


# ---------------------------------------------------------------------------- reading


@dataclass
class ResultsRead:
    """What :func:`read_results` found.

    Attributes:
        finished: the first usable "done" row of each key.
        kept: the raw lines of every usable row (done and failed), in file order.
        notes: one line per dropped row (at most :data:`MAX_NOTES`, then a count).
        dropped: how many rows were dropped.
        rewrite: whether the file must be rewritten (rows dropped, an old header, a line
            cut short).
    """

    finished: dict[str, dict[str, Any]] = field(default_factory=dict)
    kept: list[bytes] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    dropped: int = 0
    rewrite: bool = False


def read_results(
    path: Path,
    header: dict[str, Any],
    check: Callable[[str, Any], str | None] | None = None,
) -> ResultsRead:
    """Read and check a results file: its usable rows, and what was wrong with the others.

    Args:
        path: the file.
        header: this run's header (its ``run`` and ``function`` must match the file's).
        check: ``check(key, result)``: what is wrong with a done row's result, or None.

    Raises:
        ReorientError: unreadable, not a results file, or a file (or a row) of another run
            or task function (one line: use another results file).
    """
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ReorientError(f"cannot read results file {path}: {exc.strerror or exc}") from None
    out = ResultsRead()
    lines = data.split(b"\n")
    cut_short = lines[-1] != b""  # the last line has no newline: its write was interrupted
    if not cut_short:
        lines.pop()
    if not lines:
        out.rewrite = True
        return out  # an empty file: a header is written, as for a new one
    first = _parse(lines[0])
    if not isinstance(first, dict) or not isinstance(first.get("reorient_results"), int):
        raise ReorientError(f"{path} is not a reorient results file (its first line)")
    version = first["reorient_results"]
    if version == 1:
        return _old_format(path, first, header, len(lines) - 1, out)
    if version != RESULTS_FORMAT:
        raise ReorientError(
            f"results file {path} has format {version}; this reorient reads format "
            f"{RESULTS_FORMAT}: use another results file"
        )
    if first.get("run") != header["run"] or not _same_function(first.get("function"),
                                                              header["function"]):
        raise ReorientError(
            f"results file {path} holds the tasks of {_run_name(first)}, not of "
            f"{_run_name(header)}: use another results file"
        )
    check = check or (lambda key, result: None)
    for number, raw in enumerate(lines[1:], start=2):
        last = number == len(lines)
        problem, row = _read_row(raw, cut_short and last)
        if problem is None:
            run = row.get("run")
            if isinstance(run, str) and run != header["run"]:
                raise ReorientError(
                    f"results file {path} line {number} is a row of {_run_name(row)}, not "
                    f"of {_run_name(header)}: use another results file"
                )
            elif not isinstance(run, str):
                problem = "no run" if run is None else f"run is {_shown(run)}, not a name"
            else:
                problem = _row_problem(row, check)
        if problem is not None:
            out.dropped += 1
            out.rewrite = True
            if out.dropped <= MAX_NOTES:
                out.notes.append(f"results file {path} line {number} dropped: {problem}")
            continue
        out.kept.append(raw)
        if row["status"] == TaskStatus.DONE.value and row["key"] not in out.finished:
            out.finished[row["key"]] = row
    if out.dropped > MAX_NOTES:
        out.notes.append(f"... and {out.dropped - MAX_NOTES} more dropped rows of {path}")
    if out.dropped:
        out.notes.append(f"{out.dropped} row(s) of {path} dropped: their tasks run again")
    return out


def _parse(raw: bytes) -> Any:
    try:
        return json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None


def _read_row(raw: bytes, cut_short: bool) -> tuple[str | None, dict[str, Any]]:
    """A line parsed as a JSON object, or what keeps it from being one."""
    if cut_short:
        return "cut short (the run writing it was killed)", {}
    if not raw.strip():
        return "an empty line", {}
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        return f"not UTF-8 text (byte {exc.start + 1})", {}
    try:
        row = json.loads(text)
    except json.JSONDecodeError as exc:
        return f"not JSON ({exc.msg} at column {exc.colno})", {}
    if not isinstance(row, dict):
        return f"the row is {_shown(row)}, not an object", {}
    return None, row


def _run_name(header: Mapping[str, Any]) -> str:
    run = header.get("run")
    name = f"reorient {run}" if isinstance(run, str) and run else "another run"
    function = header.get("function")
    return f"{name} ({function})" if isinstance(function, str) else name


def _old_format(
    path: Path, first: dict[str, Any], header: dict[str, Any], rows: int, out: ResultsRead
) -> ResultsRead:
    """A format-1 file of the same task module: its rows are reported, dropped, run again.

    (Format 1 named the function of a reach run ``reorient.reach:plan_reach_item``: the
    module's last name is compared, ``reach``.)
    """
    function = first.get("function")
    module = header["function"].split(":")[0].split(".")[-1]
    if not isinstance(function, str) or function.split(":")[0].split(".")[-1] != module:
        raise ReorientError(
            f"results file {path} holds the tasks of {function}, not of {header['function']}: "
            "use another results file"
        )
    out.rewrite = True
    out.dropped = rows
    out.notes.append(
        f"results file {path} has the older format 1 (task keys without the model's hash): "
        f"its {rows} row(s) are dropped and their tasks run again"
    )
    return out


# ---------------------------------------------------------------------------- writing


class ResultsLog:
    """The open results file of a run: its lock, its append descriptor, its finished rows.

    Attributes:
        path: the results file.
        finished: the usable "done" rows read back at the start (``resume``), by key.
        notes: what the reader said about dropped rows.
    """

    def __init__(
        self,
        path: Path,
        lock: FileLock,
        fd: int,
        run: str,
        finished: dict[str, dict[str, Any]],
        notes: list[str],
    ) -> None:
        self.path = path
        self.lock = lock
        self.fd: int | None = fd
        self.run = run
        self.finished = finished
        self.notes = notes
        self.size = os.fstat(fd).st_size

    @classmethod
    def open(
        cls,
        path: Path,
        resume: bool,
        run: str,
        func: Callable[..., Any],
        check: Callable[[str, Any], str | None] | None = None,
    ) -> ResultsLog:
        """Lock ``path`` and open it: a new file, or (``resume``) the rows of an old one.

        Args:
            path: the results file.
            resume: continue an existing file (else an existing file is refused).
            run: what the run is (``"reach"``, ``"sweep NAME"``): rows of another are refused.
            func: the task function (its name is in the header).
            check: ``check(key, result)`` for the rows read back (see :func:`read_results`).

        Raises:
            ReorientError: the file is locked by another run, exists without ``resume``,
                belongs to another run, or cannot be read or written.
        """
        from reorient.atomic_io import check_writable

        check_writable(path)
        lock = FileLock.acquire(path)
        try:
            return cls._open_locked(path, resume, run, func, check, lock)
        except BaseException:
            lock.release()
            raise

    @classmethod
    def _open_locked(
        cls,
        path: Path,
        resume: bool,
        run: str,
        func: Callable[..., Any],
        check: Callable[[str, Any], str | None] | None,
        lock: FileLock,
    ) -> ResultsLog:
        header = {"reorient_results": RESULTS_FORMAT, "run": run,
                  "function": describe_function(func)}  # fmt: skip
        header_line = (json.dumps(header) + "\n").encode("utf-8")
        read = ResultsRead(rewrite=True)
        exists = path.exists()
        if exists and not resume:
            raise ReorientError(
                f"results file {path} exists: pass --resume to continue it, or remove it"
            )
        if exists:
            read = read_results(path, header, check)
        if read.rewrite:
            _write_file(path, header_line + b"".join(line + b"\n" for line in read.kept))
        try:
            fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CLOEXEC)
        except OSError as exc:
            raise ReorientError(
                f"cannot append to results file {path}: {exc.strerror or exc}"
            ) from None
        return cls(path, lock, fd, run, read.finished, read.notes)

    def append(self, outcome: TaskOutcome[Any]) -> None:
        """Write one finished task as one whole line, flushed to the disk.

        Raises:
            ResultsWriteError: the row cannot be written (a full disk, an I/O error; the
                file is cut back to its last whole row and closed) or is not JSON.
        """
        if self.fd is None:
            raise ResultsWriteError(f"results file {self.path} is closed")
        row = {
            "run": self.run,
            "index": outcome.index,
            "key": outcome.key,
            "status": outcome.status.value,
            "attempts": outcome.attempts,
            "elapsed_s": outcome.elapsed_s,
            "error": outcome.error,
            "faults": list(outcome.faults),
            "result": outcome.result,
        }
        try:
            data = (json.dumps(row, allow_nan=True) + "\n").encode("utf-8")
        except (TypeError, ValueError) as exc:
            raise ResultsWriteError(
                f"task {outcome.index}'s result cannot be written as JSON: {exc}"
            ) from None
        written = 0
        try:
            while written < len(data):  # a short write (a disk filling up) goes on, or fails
                n = os_write(self.fd, data[written:])
                if n <= 0:
                    raise OSError(28, "No space left on device")
                written += n
            os_fsync(self.fd)
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.ftruncate(self.fd, self.size)  # only whole rows stay
            self.close()
            raise ResultsWriteError(
                f"cannot write results file {self.path}: {exc.strerror or exc} (it keeps the "
                "rows written so far: --resume continues it)"
            ) from None
        except BaseException:  # SIGINT or SIGTERM between two parts of a row: cut it back
            if written < len(data):
                with contextlib.suppress(OSError):
                    os.ftruncate(self.fd, self.size)
            else:
                self.size += len(data)
            raise
        self.size += len(data)

    def close(self) -> None:
        """Close the file, then release its lock (idempotent)."""
        if self.fd is not None:
            with contextlib.suppress(OSError):
                os.close(self.fd)
            self.fd = None
        self.lock.release()


def _write_file(path: Path, data: bytes) -> None:
    """Replace ``path`` by ``data`` atomically (a temporary file renamed over it)."""
    from reorient.atomic_io import atomic_open

    with atomic_open(path, "wb") as handle:
        handle.write(data)
