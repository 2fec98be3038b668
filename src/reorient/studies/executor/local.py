"""The local backend: this process, or spawned worker processes of this machine."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections import deque
from collections.abc import Callable
from multiprocessing import get_context
from multiprocessing.connection import Connection, wait
from multiprocessing.reduction import ForkingPickler
from typing import Any

from reorient.studies.executor.options import ExecutorOptions
from reorient.studies.executor.outcomes import (
    Attempts,
    BackendStats,
    Record,
    StartFailures,
    TaskOutcome,
    TaskStatus,
    Work,
    WorkerStartError,
    describe_exception,
)

#: Seconds a terminated local worker gets before it is killed.
_TERMINATE_GRACE_S = 1.0


def prepare_task_function(func: Callable[[Any], Any]) -> None:
    """Call ``func.prepare()`` when it has one (the model built before any task's timer)."""
    prepare = getattr(func, "prepare", None)
    if prepare is not None:
        prepare()


def run_in_process(func: Callable[[Any], Any], work: Work, record: Record) -> None:
    """Run every task here, one after the other (``jobs`` 1, no timeout).

    Raises:
        WorkerStartError: the task function's ``prepare`` raised.
    """
    if not work:
        return
    try:
        prepare_task_function(func)
    except Exception as exc:
        raise WorkerStartError(
            f"the tasks could not be prepared: {describe_exception(exc)}"
        ) from None
    for index, key, item in work:
        t0 = time.perf_counter()
        try:
            result = func(item)
        except Exception as exc:  # recorded; BaseException (Ctrl-C) ends the run
            record(TaskOutcome(index, key, TaskStatus.FAILED, None, describe_exception(exc), 1,
                               time.perf_counter() - t0))  # fmt: skip
        else:
            record(TaskOutcome(index, key, TaskStatus.DONE, result, None, 1,
                               time.perf_counter() - t0))  # fmt: skip


def _watch_parent(parent: int) -> None:
    """Exit this worker as soon as the process that started it is gone."""
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(0.5)


def _send(conn: Connection, message: tuple[Any, ...]) -> None:
    """Send ``message`` to the parent; exit quietly if the parent is gone (no traceback).

    Raises:
        Exception: ``message`` cannot be pickled (the caller sends an error instead).
    """
    data = ForkingPickler.dumps(message)
    try:
        conn.send_bytes(data)
    except (OSError, EOFError):  # the parent died (e.g. SIGKILL): nobody to tell
        os._exit(1)


def _worker_main(conn: Connection, func: Callable[[Any], Any], parent: int) -> None:
    """A local worker: prepare, then receive ``(index, item)`` and send back the outcome."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    try:
        prepare_task_function(func)
    except Exception as exc:
        _send(conn, ("unprepared", os.getpid(), describe_exception(exc)))
        return
    _send(conn, ("ready", os.getpid()))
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
            result = func(item)
        except Exception as exc:
            _send(conn, ("error", index, describe_exception(exc), time.perf_counter() - t0))
            continue
        elapsed = time.perf_counter() - t0
        try:
            _send(conn, ("done", index, result, elapsed))
        except Exception as exc:  # a result that cannot be pickled
            _send(conn, ("error", index, describe_exception(exc), elapsed))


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


def run_processes(
    func: Callable[[Any], Any],
    work: Work,
    n: int,
    opts: ExecutorOptions,
    record: Record,
    stats: BackendStats,
) -> None:
    """Run the tasks on ``n`` spawned worker processes (timeouts, retries, start failures).

    Raises:
        WorkerStartError: every worker slot failed to start more than ``retries`` times in
            a row.
    """
    t_start = time.perf_counter()
    attempts = Attempts(opts.retries, deque(work))
    start_failures = StartFailures(opts.retries)
    workers: list[_LocalWorker | None] = [_LocalWorker(func) for _ in range(n)]
    stats.workers = n
    remaining = len(work)

    def replace_worker(slot: int, fresh: bool = True) -> None:
        w = workers[slot]
        if w is not None:
            w.stop()
        workers[slot] = _LocalWorker(func) if fresh else None
        if fresh:
            stats.workers += 1

    def live() -> list[tuple[int, _LocalWorker]]:
        return [(slot, w) for slot, w in enumerate(workers) if w is not None]

    try:
        while remaining:
            start_failures.check(len(live()))
            now = time.perf_counter()
            for _, w in live():
                if w.ready and w.task is None and attempts.queue:
                    w.task = attempts.next()
                    w.started = now
                    w.conn.send((w.task[0], w.task[2]))
            timeout = None
            if opts.task_timeout is not None:
                deadlines = [w.started + opts.task_timeout for _, w in live() if w.task]
                timeout = max(min(deadlines) - now, 0.0) if deadlines else None
            waitables: list[Any] = [w.conn for _, w in live()]
            waitables += [w.process.sentinel for _, w in live()]
            ready = set(wait(waitables, timeout))
            now = time.perf_counter()
            for slot, w in live():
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
                    start_failures.started(slot)
                    if stats.startup_s is None and all(x.ready for _, x in live()):
                        stats.startup_s = time.perf_counter() - t_start
                elif message is not None and message[0] == "unprepared":
                    reason = f"a worker could not prepare the tasks: {message[2]}"
                    replace_worker(slot, start_failures.failed(slot, reason))
                elif message is not None and w.task is not None:
                    kind, index, payload, elapsed = message
                    finished, w.task = w.task, None
                    assert index == finished[0]
                    status = TaskStatus.DONE if kind == "done" else TaskStatus.FAILED
                    remaining -= 1
                    record(attempts.outcome(finished, status, payload, elapsed))
                elif died:
                    task = w.task
                    # The pipe closes before the process is reaped: wait for its exit code.
                    w.process.join(timeout=5.0)
                    code = w.process.exitcode
                    if task is not None:
                        reason = f"worker died (exit code {code})"
                        if not attempts.fault(task, reason, now - w.started, record):
                            remaining -= 1
                        replace_worker(slot)
                    elif w.ready:  # lost between two tasks: nothing to retry
                        replace_worker(slot)
                    else:
                        reason = f"a worker process exited while starting (exit code {code})"
                        replace_worker(slot, start_failures.failed(slot, reason))
                elif (
                    w.task is not None
                    and opts.task_timeout is not None
                    and now - w.started >= opts.task_timeout
                ):
                    task = w.task
                    reason = f"timed out after {opts.task_timeout:g} s"
                    if not attempts.fault(task, reason, now - w.started, record):
                        remaining -= 1
                    replace_worker(slot)
    finally:
        for _, w in live():
            with contextlib.suppress(Exception):
                if w.ready and w.process.is_alive() and w.task is None:
                    w.conn.send(None)
            w.stop()
    if stats.startup_s is None:
        stats.startup_s = time.perf_counter() - t_start
