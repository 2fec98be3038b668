"""Running many independent tasks (one plan, one simulation) on processes or a Ray cluster.

The one interface that ``bench``, ``sweep``, ``reach`` and ``robustness`` send their work
through. A *task* is ``func(item)``: ``func`` a module-level function or a picklable callable
object of one argument, ``item`` a small picklable value (a tuple or a frozen dataclass) that
carries its own seed, so results never depend on the backend or on the number of workers.

Two entry points:

- :func:`execute` runs every task and returns an :class:`ExecutionReport`: one
  :class:`TaskOutcome` per item, in the order of the items, a task that raised recorded with
  its error instead of ending the run.
- :func:`run_tasks` is ``[func(item) for item in items]`` on top of it (the results in the order
  of the items); it raises :class:`TaskFailedError` (one line) after the other tasks finished
  when any task failed.

Backends (:attr:`ExecutorOptions.backend`):

- ``"local"`` (the default): ``jobs`` spawned worker processes on this machine; with
  ``jobs == 1`` and no task timeout everything runs in this process.
- ``"ray"``: ``jobs`` Ray actors (one CPU each) on a Ray instance: a new local one
  (``address=None``), a running cluster (``address="auto"`` after ``ray start --head``, or
  ``"HOST:PORT"``) or a remote one through Ray Client (``"ray://HOST:PORT"``). Ray is the
  optional extra ``pip install 'reorient[ray]'``; without it :func:`require_ray` raises a
  one-line :class:`~reorient.errors.ReorientError`.

On both backends a worker receives ``func`` once, when it starts (the Ray backend puts it in
the object store once), and keeps it for all its tasks: a callable object that builds its
model lazily and drops it when pickled (see :class:`reorient.bench.TrialTask`) therefore
parses the model once per worker, never per task. Each worker runs one task at a time; the
results stream back as they finish (``progress(done, total)`` after each).

Faults: a task that takes longer than ``task_timeout`` seconds, or whose worker dies, is
retried on a fresh worker up to ``retries`` more times and then recorded as failed with the
reason. A task that *raises* is not retried (a task carries its seed: it would raise again);
it is recorded as failed with ``"ExceptionType: message"``.

Results file: with ``results_path`` every finished task is appended to a JSON-lines file as
it arrives (a header line naming the task function, then one line per task:
index, key, status, attempts, elapsed_s, error, result). With ``resume`` the finished tasks of
that file are reused and only the others run; a task's key is a hash of ``repr(item)``, so the
same items resume in any order. A killed run loses at most the tasks that were running.

Wiring a command (one line each)::

    from reorient.commands._executor import add_executor_arguments, executor_options_from_args

    add_executor_arguments(parser)                        # in register(): --backend ...
    options = executor_options_from_args(args)            # in run()
    rows = run_tasks(func, items, args.jobs, progress, options=options)

If a parent-side ``BaseException`` (KeyboardInterrupt, a ``Terminated`` raised from a SIGTERM
handler) interrupts :func:`execute`, the worker processes are terminated (and Ray actors
killed) before it propagates; local workers also exit by themselves when their parent dies.
"""

from __future__ import annotations

import contextlib
import enum
import hashlib
import json
import math
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from multiprocessing import get_context
from multiprocessing.connection import Connection, wait
from pathlib import Path
from typing import Any, Generic, TypeVar

from reorient.errors import ReorientError

T = TypeVar("T")
R = TypeVar("R")

#: ``progress(done, total)``, called after every finished task.
Progress = Callable[[int, int], None]

BACKENDS = ("local", "ray")

#: Version of the results file's layout.
RESULTS_FORMAT = 1

#: Seconds a terminated local worker gets before it is killed.
_TERMINATE_GRACE_S = 1.0


class TaskFailedError(ReorientError):
    """One or more tasks of :func:`run_tasks` failed (the message names the first)."""


class TaskStatus(enum.Enum):
    """How a task ended."""

    DONE = "done"
    FAILED = "failed"


@dataclass(frozen=True)
class ExecutorOptions:
    """Where and how :func:`execute` runs its tasks.

    Attributes:
        backend: ``"local"`` (processes of this machine) or ``"ray"``.
        address: Ray only: None starts a local Ray instance with ``jobs`` CPUs; ``"auto"``
            joins the cluster started on this machine by ``ray start --head``;
            ``"HOST:PORT"`` a cluster's head (GCS address); ``"ray://HOST:PORT"`` Ray Client.
        task_timeout: seconds one attempt of a task may take (None: no limit); counted from
            the moment a ready worker receives the task.
        retries: further attempts after a timeout or a dead worker (0: none).
        results_path: the JSON-lines file every finished task is appended to (None: none).
        resume: reuse the finished tasks of ``results_path`` instead of starting a new file.
    """

    backend: str = "local"
    address: str | None = None
    task_timeout: float | None = None
    retries: int = 2
    results_path: Path | None = None
    resume: bool = False

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ReorientError(
                f"unknown backend {self.backend!r}; choose one of {', '.join(BACKENDS)}"
            )
        if self.address is not None and self.backend != "ray":
            raise ReorientError(f"an address ({self.address!r}) needs the ray backend")
        if self.address is not None:
            check_ray_address(self.address)
        if self.task_timeout is not None and not (
            math.isfinite(self.task_timeout) and self.task_timeout > 0
        ):
            raise ReorientError(f"task timeout must be > 0 s, got {self.task_timeout!r}")
        if self.retries < 0:
            raise ReorientError(f"retries must be >= 0, got {self.retries}")
        if self.resume and self.results_path is None:
            raise ReorientError("resume needs a results file (--results FILE.jsonl)")


@dataclass(frozen=True)
class TaskOutcome(Generic[R]):
    """How one task ended.

    Attributes:
        index: position of the item in ``items``.
        key: the task's identity in the results file (hash of ``repr(item)``).
        status: done or failed.
        result: ``func(item)`` when done, else None.
        error: why it failed (``"ValueError: ..."``, ``"timed out after 5 s"``, ...), else None.
        attempts: attempts made (0 for a task reused from the results file).
        elapsed_s: wall time of the last attempt [s].
        resumed: read from the results file instead of run.
    """

    index: int
    key: str
    status: TaskStatus
    result: R | None
    error: str | None
    attempts: int
    elapsed_s: float
    resumed: bool = False

    @property
    def ok(self) -> bool:
        """Whether the task finished with a result."""
        return self.status is TaskStatus.DONE


@dataclass(frozen=True)
class ExecutionReport(Generic[R]):
    """Everything :func:`execute` did.

    Attributes:
        outcomes: one per item, in the order of the items.
        backend: the backend used.
        workers: worker processes or Ray actors started for the run (0: ran in this process).
        elapsed_s: wall time of the whole call [s].
        startup_s: wall time until every first worker was ready to take tasks
            (Ray's start or connection included) [s].
        retried: tasks that needed more than one attempt.
    """

    outcomes: tuple[TaskOutcome[R], ...]
    backend: str
    workers: int
    elapsed_s: float
    startup_s: float
    retried: int

    @property
    def results(self) -> list[R | None]:
        """``func(item)`` per item (None where the task failed)."""
        return [o.result for o in self.outcomes]

    @property
    def failed(self) -> list[TaskOutcome[R]]:
        """The failed tasks."""
        return [o for o in self.outcomes if not o.ok]

    @property
    def resumed(self) -> int:
        """Tasks reused from the results file."""
        return sum(1 for o in self.outcomes if o.resumed)

    def summary(self) -> str:
        """One line: tasks done, resumed, retried and failed, and where they ran."""
        done = sum(1 for o in self.outcomes if o.ok)
        where = "this process" if self.workers == 0 else f"{self.workers} {self.backend} workers"
        return (
            f"{done}/{len(self.outcomes)} tasks done ({self.resumed} resumed, "
            f"{self.retried} retried, {len(self.failed)} failed) on {where} "
            f"in {self.elapsed_s:.1f} s"
        )


# ---------------------------------------------------------------------------- public API


def run_tasks(
    func: Callable[[T], R],
    items: Sequence[T],
    jobs: int = 1,
    progress: Progress | None = None,
    *,
    options: ExecutorOptions | None = None,
) -> list[R]:
    """``[func(item) for item in items]`` on ``jobs`` workers of ``options.backend``.

    Args:
        func: a module-level function or picklable callable object of one argument.
        items: the tasks' arguments (picklable; ``repr`` identifies a task when resuming).
        jobs: worker processes (local) or Ray actors (ray); local 1 runs in this process.
        progress: called as ``progress(done, total)`` after each finished task.
        options: backend, timeout, retries, results file (default: local, no file).

    Returns:
        The results, in the order of ``items``.

    Raises:
        TaskFailedError: a task raised, timed out or lost its worker too often; raised after
            all other tasks finished (and were written to the results file).
    """
    report = execute(func, items, jobs, progress, options=options)
    failed = report.failed
    if failed:
        first = failed[0]
        more = f" (and {len(failed) - 1} more)" if len(failed) > 1 else ""
        raise TaskFailedError(
            f"task {first.index} of {len(items)} failed after {first.attempts} attempt(s): "
            f"{first.error}{more}"
        )
    return [o.result for o in report.outcomes]  # type: ignore[misc]


def execute(
    func: Callable[[T], R],
    items: Sequence[T],
    jobs: int = 1,
    progress: Progress | None = None,
    *,
    options: ExecutorOptions | None = None,
) -> ExecutionReport[R]:
    """Run ``func`` on every item; record each task's result or failure.

    Args:
        func: a module-level function or picklable callable object of one argument.
        items: the tasks' arguments.
        jobs: worker processes (local) or Ray actors (ray), >= 1.
        progress: called as ``progress(done, total)`` after each finished task (and once
            at the start when tasks were resumed).
        options: backend, timeout, retries, results file.

    Returns:
        The outcomes in the order of ``items``, with counts and times.

    Raises:
        ReorientError: bad options, ray missing or unreachable, a results file that cannot
            be written or belongs to another task function.
    """
    opts = options or ExecutorOptions()
    if jobs < 1:
        raise ReorientError(f"jobs must be >= 1, got {jobs}")
    started = time.perf_counter()
    keys = [task_key(item) for item in items]
    total = len(items)
    outcomes: list[TaskOutcome[R] | None] = [None] * total
    log = _ResultsLog.open(opts, func, keys) if opts.results_path is not None else None
    try:
        if log is not None:
            for i, key in enumerate(keys):
                row = log.finished.get(key)
                if row is not None:
                    outcomes[i] = TaskOutcome(
                        i, key, TaskStatus.DONE, row["result"], None, 0,
                        float(row.get("elapsed_s", 0.0)), resumed=True,
                    )  # fmt: skip
        todo = [i for i in range(total) if outcomes[i] is None]
        done = total - len(todo)
        if progress and done:
            progress(done, total)

        def record(outcome: TaskOutcome[R]) -> None:
            nonlocal done
            outcomes[outcome.index] = outcome
            if log is not None:
                log.append(outcome)
            done += 1
            if progress:
                progress(done, total)

        work = [(i, keys[i], items[i]) for i in todo]
        if opts.backend == "ray":
            workers, startup = _run_ray(func, work, jobs, opts, record)
        elif (min(jobs, len(work)) <= 1 and opts.task_timeout is None) or not work:
            workers, startup = 0, 0.0
            _run_in_process(func, work, record)
        else:
            workers, startup = _run_processes(func, work, min(jobs, len(work)), opts, record)
    finally:
        if log is not None:
            log.close()
    final = tuple(o for o in outcomes if o is not None)
    assert len(final) == total
    return ExecutionReport(
        outcomes=final,
        backend=opts.backend,
        workers=workers,
        elapsed_s=time.perf_counter() - started,
        startup_s=startup,
        retried=sum(1 for o in final if o.attempts > 1),
    )


def task_key(item: object) -> str:
    """A task's identity in a results file: the first 16 hex digits of sha256(repr(item))."""
    return hashlib.sha256(repr(item).encode("utf-8")).hexdigest()[:16]


def describe_function(func: Callable[..., Any]) -> str:
    """``module:qualname`` of a function, or of a callable object's class with its repr."""
    if hasattr(func, "__qualname__"):
        return f"{func.__module__}:{func.__qualname__}"
    cls = type(func)
    return f"{cls.__module__}:{cls.__qualname__}:{func!r}"


def check_ray_address(address: str) -> str:
    """Accept ``auto``, ``HOST:PORT`` or ``ray://HOST:PORT``; else a one-line ReorientError."""
    if address == "auto":
        return address
    rest = address.removeprefix("ray://")
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ReorientError(
            f"Ray address {address!r}: expected auto, HOST:PORT or ray://HOST:PORT"
        )
    return address


def require_ray() -> Any:
    """Import and return the ``ray`` module.

    Raises:
        ReorientError: ray is not installed (names the extra that installs it).
    """
    try:
        import ray
    except ImportError:
        raise ReorientError(
            "the ray backend needs the ray package: pip install 'reorient[ray]'"
        ) from None
    return ray


# ---------------------------------------------------------------------------- results file


class _ResultsLog:
    """The JSON-lines results file: a header line, then one line per finished task."""

    def __init__(self, path: Path, handle: Any, finished: dict[str, dict[str, Any]]) -> None:
        self.path = path
        self.handle = handle
        self.finished = finished

    @classmethod
    def open(cls, opts: ExecutorOptions, func: Callable[..., Any], keys: list[str]) -> _ResultsLog:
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


# ---------------------------------------------------------------------------- shared parts

_Work = list[tuple[int, str, Any]]
_Record = Callable[[TaskOutcome[Any]], None]


def _describe_exception(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


@dataclass
class _Attempts:
    """Retry bookkeeping shared by the process and the Ray backends."""

    retries: int
    queue: deque[tuple[int, str, Any]] = field(default_factory=deque)
    attempts: dict[int, int] = field(default_factory=dict)

    def next(self) -> tuple[int, str, Any]:
        task = self.queue.popleft()
        self.attempts[task[0]] = self.attempts.get(task[0], 0) + 1
        return task

    def fault(
        self, task: tuple[int, str, Any], reason: str, elapsed: float, record: _Record
    ) -> None:
        """A timeout or a dead worker: queue the task again, or record it as failed."""
        index, key, _ = task
        if self.attempts[index] <= self.retries:
            self.queue.appendleft(task)
        else:
            n = self.attempts[index]
            record(TaskOutcome(index, key, TaskStatus.FAILED, None, reason, n, elapsed))


def _run_in_process(func: Callable[[Any], Any], work: _Work, record: _Record) -> None:
    for index, key, item in work:
        t0 = time.perf_counter()
        try:
            result = func(item)
        except Exception as exc:  # recorded; BaseException (Ctrl-C) ends the run
            record(TaskOutcome(index, key, TaskStatus.FAILED, None, _describe_exception(exc), 1,
                               time.perf_counter() - t0))  # fmt: skip
        else:
            record(TaskOutcome(index, key, TaskStatus.DONE, result, None, 1,
                               time.perf_counter() - t0))  # fmt: skip


# ---------------------------------------------------------------------------- local processes


def _watch_parent(parent: int) -> None:
    """Exit this worker as soon as the process that started it is gone."""
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(0.5)


def _worker_main(conn: Connection, func: Callable[[Any], Any], parent: int) -> None:
    """A local worker: receive ``(index, item)``, send back the outcome, until told to stop."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    conn.send(("ready", os.getpid()))
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        index, item = message
        t0 = time.perf_counter()
        try:
            reply: tuple[Any, ...] = ("done", index, func(item), time.perf_counter() - t0)
            conn.send(reply)
        except Exception as exc:
            conn.send(("error", index, _describe_exception(exc), time.perf_counter() - t0))


class _LocalWorker:
    """One spawned worker process and its end of the pipe."""

    def __init__(self, func: Callable[[Any], Any]) -> None:
        ctx = get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.process = ctx.Process(
            target=_worker_main, args=(child, func, os.getpid()), daemon=True
        )
        self.process.start()
        child.close()
        self.ready = False
        self.task: tuple[int, str, Any] | None = None
        self.started = 0.0

    def stop(self) -> None:
        """Terminate the process (SIGTERM, then SIGKILL after a grace period)."""
        with contextlib.suppress(Exception):
            self.conn.close()
        if self.process.is_alive():
            self.process.terminate()
            self.process.join(_TERMINATE_GRACE_S)
            if self.process.is_alive():
                self.process.kill()
        self.process.join(_TERMINATE_GRACE_S)


def _run_processes(
    func: Callable[[Any], Any], work: _Work, n: int, opts: ExecutorOptions, record: _Record
) -> tuple[int, float]:
    t_start = time.perf_counter()
    startup: float | None = None
    attempts = _Attempts(opts.retries, deque(work))
    workers = [_LocalWorker(func) for _ in range(n)]
    started = n
    remaining = len(work)

    def replace_worker(w: _LocalWorker) -> None:
        nonlocal started
        w.stop()
        workers[workers.index(w)] = _LocalWorker(func)
        started += 1

    def finish(w: _LocalWorker, outcome: TaskOutcome[Any]) -> None:
        nonlocal remaining
        w.task = None
        remaining -= 1
        record(outcome)

    try:
        while remaining:
            now = time.perf_counter()
            for w in workers:
                if w.ready and w.task is None and attempts.queue:
                    w.task = attempts.next()
                    w.started = now
                    w.conn.send((w.task[0], w.task[2]))
            timeout = None
            if opts.task_timeout is not None:
                deadlines = [w.started + opts.task_timeout for w in workers if w.task]
                timeout = max(min(deadlines) - now, 0.0) if deadlines else None
            waitables: list[Any] = [w.conn for w in workers] + [w.process.sentinel for w in workers]
            ready = set(wait(waitables, timeout))
            now = time.perf_counter()
            for w in list(workers):
                message = None
                died = False
                if w.conn in ready or w.process.sentinel in ready:
                    try:
                        message = w.conn.recv() if w.conn.poll() else None
                        died = message is None and not w.process.is_alive()
                    except (EOFError, OSError):
                        died = True
                if message is not None and message[0] == "ready":
                    w.ready = True
                    if startup is None and all(x.ready for x in workers):
                        startup = time.perf_counter() - t_start
                elif message is not None and w.task is not None:
                    kind, index, payload, elapsed = message
                    index_, key, _ = w.task
                    assert index == index_
                    if kind == "done":
                        finish(w, TaskOutcome(index, key, TaskStatus.DONE, payload, None,
                                              attempts.attempts[index], elapsed))  # fmt: skip
                    else:
                        finish(w, TaskOutcome(index, key, TaskStatus.FAILED, None, payload,
                                              attempts.attempts[index], elapsed))  # fmt: skip
                elif died:
                    task = w.task
                    code = w.process.exitcode
                    if task is not None:
                        if not _fault(attempts, task, f"worker died (exit code {code})",
                                      now - w.started, record):  # fmt: skip
                            remaining -= 1
                    elif not w.ready:
                        raise ReorientError(
                            f"a local worker process exited while starting (exit code {code})"
                        )
                    replace_worker(w)
                elif (
                    w.task is not None
                    and opts.task_timeout is not None
                    and now - w.started >= opts.task_timeout
                ):
                    task = w.task
                    if not _fault(attempts, task, f"timed out after {opts.task_timeout:g} s",
                                  now - w.started, record):  # fmt: skip
                        remaining -= 1
                    replace_worker(w)
    finally:
        for w in workers:
            with contextlib.suppress(Exception):
                if w.ready and w.process.is_alive() and w.task is None:
                    w.conn.send(None)
            w.stop()
    return started, startup if startup is not None else time.perf_counter() - t_start


def _fault(
    attempts: _Attempts, task: tuple[int, str, Any], reason: str, elapsed: float, record: _Record
) -> bool:
    """Retry ``task`` (True) or record it as failed (False)."""
    before = len(attempts.queue)
    attempts.fault(task, reason, elapsed, record)
    return len(attempts.queue) > before


# ---------------------------------------------------------------------------- Ray


class _RayWorker:
    """A Ray actor's body: holds ``func`` (deserialized once) and runs one item per call."""

    def __init__(self, func: Callable[[Any], Any]) -> None:
        self.func = func

    def ready(self) -> int:
        return os.getpid()

    def run(self, item: Any) -> tuple[str, Any, float]:
        t0 = time.perf_counter()
        try:
            return "done", self.func(item), time.perf_counter() - t0
        except Exception as exc:
            return "error", _describe_exception(exc), time.perf_counter() - t0


#: Seconds to wait for a Ray head's port to accept a connection before giving up.
RAY_CONNECT_TIMEOUT_S = 10.0


def check_ray_reachable(address: str, timeout: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """Fail fast, in one line, when ``HOST:PORT`` or ``ray://HOST:PORT`` accepts no connection.

    (Ray itself keeps retrying an unreachable head for a minute or more.) ``auto`` is left to
    Ray, which finds the cluster started on this machine or says that there is none.

    Raises:
        ReorientError: nothing listens there, or the host does not resolve.
    """
    import socket

    if address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except OSError as exc:
        hint = "ray start --head" if not address.startswith("ray://") else "the Ray Client server"
        raise ReorientError(
            f"cannot reach Ray at {address}: {exc.strerror or exc} (is {hint} running there?)"
        ) from None


@contextlib.contextmanager
def _ray_session(ray: Any, opts: ExecutorOptions, jobs: int) -> Iterator[None]:
    """Use the running Ray instance, or connect/start one for the call and shut it down.

    A caller that initialized Ray itself (``ray.init(...)``) keeps its instance: the address
    of the options is then not used.
    """
    if ray.is_initialized():
        yield
        return
    # No usage reports to Ray's servers from an instance started here (a user's own setting
    # of the variable wins).
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True}
    if opts.address is None:
        kwargs["num_cpus"] = jobs
    try:
        if opts.address is None:
            ray.init(**kwargs)
        else:
            check_ray_reachable(opts.address)
            ray.init(address=opts.address, log_to_driver=True)
    except ReorientError:
        raise
    except Exception as exc:
        where = opts.address or "a new local instance"
        raise ReorientError(f"cannot start Ray ({where}): {_describe_exception(exc)}") from None
    try:
        yield
    finally:
        ray.shutdown()


@dataclass
class _RaySlot:
    """One Ray actor and what it is doing: starting (``ready_ref``) or running ``task``."""

    actor: Any
    ready_ref: Any
    task: tuple[int, str, Any] | None = None
    ref: Any = None
    started: float = 0.0


def _run_ray(
    func: Callable[[Any], Any], work: _Work, jobs: int, opts: ExecutorOptions, record: _Record
) -> tuple[int, float]:
    ray = require_ray()
    from ray.exceptions import RayError, RayTaskError

    t_start = time.perf_counter()
    if not work:
        return 0, 0.0
    n = min(jobs, len(work))
    with _ray_session(ray, opts, jobs):
        actor_class = ray.remote(num_cpus=1, max_restarts=0)(_RayWorker)
        func_ref = ray.put(func)  # one copy in the object store, for every actor
        attempts = _Attempts(opts.retries, deque(work))
        remaining = len(work)
        started = 0
        slots: list[_RaySlot] = []

        def new_slot() -> _RaySlot:
            nonlocal started
            started += 1
            actor = actor_class.remote(func_ref)
            return _RaySlot(actor, actor.ready.remote())

        def kill(slot: _RaySlot) -> None:
            with contextlib.suppress(Exception):
                ray.kill(slot.actor, no_restart=True)

        startup: float | None = None
        try:
            slots = [new_slot() for _ in range(n)]
            while remaining:
                now = time.perf_counter()
                for slot in slots:
                    if slot.ready_ref is None and slot.task is None and attempts.queue:
                        slot.task = attempts.next()
                        slot.started = now
                        slot.ref = slot.actor.run.remote(slot.task[2])
                refs = [s.ready_ref if s.ready_ref is not None else s.ref for s in slots]
                refs = [r for r in refs if r is not None]
                timeout = None
                if opts.task_timeout is not None:
                    deadlines = [s.started + opts.task_timeout for s in slots if s.task]
                    timeout = max(min(deadlines) - now, 0.0) if deadlines else None
                ready, _ = ray.wait(refs, num_returns=1, timeout=timeout)
                ready_set = set(ready)
                now = time.perf_counter()
                for i, slot in enumerate(slots):
                    if slot.ready_ref is not None:
                        if slot.ready_ref in ready_set:
                            try:
                                ray.get(slot.ready_ref)
                            except RayError as exc:
                                raise ReorientError(
                                    f"a Ray worker failed to start: {_describe_exception(exc)}"
                                ) from None
                            slot.ready_ref = None
                            if startup is None and all(s.ready_ref is None for s in slots):
                                startup = time.perf_counter() - t_start
                        continue
                    task = slot.task
                    if task is None:
                        continue
                    index, key, _ = task
                    if slot.ref in ready_set:
                        try:
                            kind, payload, elapsed = ray.get(slot.ref)
                        except RayTaskError as exc:  # e.g. a result Ray cannot serialize
                            cause = getattr(exc, "cause", None) or exc
                            kind, payload, elapsed = "error", _describe_exception(cause), 0.0
                        except RayError as exc:  # the actor died (or was lost with its node)
                            reason = f"worker died ({type(exc).__name__})"
                            if not _fault(attempts, task, reason, now - slot.started, record):
                                remaining -= 1
                            kill(slot)
                            slots[i] = new_slot()
                            continue
                        slot.task, slot.ref = None, None
                        remaining -= 1
                        if kind == "done":
                            outcome = TaskOutcome(index, key, TaskStatus.DONE, payload, None,
                                                  attempts.attempts[index], elapsed)  # fmt: skip
                        else:
                            outcome = TaskOutcome(index, key, TaskStatus.FAILED, None, payload,
                                                  attempts.attempts[index], elapsed)  # fmt: skip
                        record(outcome)
                    elif opts.task_timeout is not None and now - slot.started >= opts.task_timeout:
                        reason = f"timed out after {opts.task_timeout:g} s"
                        if not _fault(attempts, task, reason, now - slot.started, record):
                            remaining -= 1
                        kill(slot)
                        slots[i] = new_slot()
        finally:
            for slot in slots:
                kill(slot)
    return started, startup if startup is not None else time.perf_counter() - t_start
