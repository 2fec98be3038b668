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
from typing import Any

from reorient.errors import ReorientError
from reorient.executor.options import ExecutorOptions
from reorient.executor.outcomes import (
    Attempts,
    Record,
    TaskOutcome,
    TaskStatus,
    Work,
    describe_exception,
    retry_or_fail,
)

#: Seconds a terminated local worker gets before it is killed.
_TERMINATE_GRACE_S = 1.0


def run_in_process(func: Callable[[Any], Any], work: Work, record: Record) -> None:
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
            conn.send(("error", index, describe_exception(exc), time.perf_counter() - t0))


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
    func: Callable[[Any], Any], work: Work, n: int, opts: ExecutorOptions, record: Record
) -> tuple[int, float]:
    t_start = time.perf_counter()
    startup: float | None = None
    attempts = Attempts(opts.retries, deque(work))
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
                        if not retry_or_fail(attempts, task, f"worker died (exit code {code})",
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
                    if not retry_or_fail(attempts, task, f"timed out after {opts.task_timeout:g} s",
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


