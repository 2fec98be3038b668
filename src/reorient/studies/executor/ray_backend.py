"""The Ray backend: one actor per worker on a local Ray instance or a cluster.

Signals: ``ray.init`` installs its own SIGTERM handler (it exits with code 15) and Ray's
core installs a crash handler that dumps a stack trace on SIGTERM; both are replaced by
the handlers that were in place before (the CLI's: one line, exit 143 / 130) right after
``ray.init``. Ray runs Python's signal handlers only while it waits with a timeout, and
hands their exception back wrapped in a ``SystemError``: the scheduler waits at most
:data:`WAIT_S` at a time and unwraps it. A SIGTERM during ``ray.init`` (Ray's handler exits
with code 15) is raised as :class:`~reorient.errors.Terminated` too.

Shutdown: a local instance started here is shut down on every way out (``ray.shutdown``),
and :mod:`~reorient.studies.executor.ray_reaper` stops whatever is left of it, also after a SIGKILL
of this process.
"""

from __future__ import annotations

import contextlib
import logging
import os
import select
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from reorient.errors import ReorientError, Terminated
from reorient.studies.executor.options import ExecutorOptions
from reorient.studies.executor.outcomes import (
    Attempts,
    BackendStats,
    Record,
    StartFailures,
    TaskStatus,
    Work,
    describe_exception,
)
from reorient.studies.executor.ray_reaper import GRACE_S, descendants

#: Longest single wait on Ray [s]: signal handlers run between two waits.
WAIT_S = 0.5
#: Longest wait for the reaper after ``ray.shutdown`` [s] (it stops what is left first).
REAPER_WAIT_S = GRACE_S + 2.0
#: Longest wait for the reaper's first look at the Ray processes [s].
REAPER_START_S = 30.0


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


class _RayWorker:
    """A Ray actor's body: holds ``func`` (deserialized once) and runs one item per call."""

    def __init__(self, func: Callable[[Any], Any]) -> None:
        self.func = func

    def ready(self) -> int:
        """Prepare the task function (build its model) and say so: the actor is ready."""
        prepare = getattr(self.func, "prepare", None)
        if prepare is not None:
            prepare()
        return os.getpid()

    def run(self, item: Any) -> tuple[str, Any, float]:
        t0 = time.perf_counter()
        try:
            return "done", self.func(item), time.perf_counter() - t0
        except Exception as exc:
            return "error", describe_exception(exc), time.perf_counter() - t0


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
def _signal_handlers_kept() -> Iterator[None]:
    """Put SIGINT's and SIGTERM's handlers back as they were after the block (main thread)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    kept = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

    def restore() -> None:
        for signum, handler in kept.items():
            if handler is not None:
                signal.signal(signum, handler)

    try:
        yield
    finally:
        restore()


@contextlib.contextmanager
def _ray_session(ray: Any, opts: ExecutorOptions, jobs: int) -> Iterator[None]:
    """Use the running Ray instance, or connect/start one for the call and shut it down.

    A caller that initialized Ray itself (``ray.init(...)``) keeps its instance: the address
    of the options is then not used. The signal handlers in place before ``ray.init`` are
    put back right after it, and after ``ray.shutdown``. A local instance started here is
    watched by :mod:`~reorient.studies.executor.ray_reaper`, which stops its processes (agents
    included) when this process is gone, however it ends (SIGKILL included).
    """
    if ray.is_initialized():
        yield
        return
    # No usage reports to Ray's servers from an instance started here (a user's own setting
    # of the variable wins).
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True,
                              "logging_level": logging.WARNING}  # fmt: skip
    if opts.address is None:
        kwargs["num_cpus"] = jobs
    before = descendants(os.getpid()) if opts.address is None else {}
    reaper: subprocess.Popen[bytes] | None = None
    with _signal_handlers_kept():
        try:
            with _signal_handlers_kept():
                try:
                    if opts.address is None:
                        ray.init(**kwargs)
                        reaper = _start_reaper(before)
                    else:
                        check_ray_reachable(opts.address)
                        ray.init(address=opts.address, log_to_driver=True,
                                 logging_level=logging.WARNING)  # fmt: skip
                except SystemExit as exc:  # Ray's own SIGTERM handler, during ray.init
                    if exc.code == int(signal.SIGTERM):
                        raise Terminated(signal.SIGTERM) from None
                    raise
        except ReorientError:
            _shutdown(ray, reaper)
            raise
        except Exception as exc:
            where = opts.address or "a new local instance"
            _shutdown(ray, reaper)
            raise ReorientError(
                f"cannot start Ray ({where}): {describe_exception(exc)}"
            ) from None
        except BaseException:
            _shutdown(ray, reaper)
            raise
        try:
            yield
        finally:
            _shutdown(ray, reaper)


def _start_reaper(before: dict[int, int]) -> subprocess.Popen[bytes] | None:
    """Start the watcher of this process's new descendants (see ray_reaper) and wait until
    it has seen them; None if it cannot start."""
    try:
        reaper = subprocess.Popen(
            [sys.executable, "-m", "reorient.studies.executor.ray_reaper", str(os.getpid()),
             *(str(p) for p in before)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
            start_new_session=True,
        )  # fmt: skip
    except OSError:
        return None
    assert reaper.stdout is not None
    with contextlib.suppress(OSError, ValueError):
        if select.select([reaper.stdout], [], [], REAPER_START_S)[0]:
            reaper.stdout.read(1)
    reaper.stdout.close()
    return reaper


def _shutdown(ray: Any, reaper: subprocess.Popen[bytes] | None) -> None:
    """Shut Ray down, then let the reaper stop what is left of a local instance."""
    try:
        with contextlib.suppress(Exception):
            ray.shutdown()
    finally:
        if reaper is not None:
            with contextlib.suppress(OSError):
                if reaper.stdin is not None:
                    reaper.stdin.close()
            with contextlib.suppress(subprocess.TimeoutExpired):
                reaper.wait(REAPER_WAIT_S)


def _unwrapped(exc: SystemError) -> BaseException:
    """The KeyboardInterrupt or Terminated that Ray wrapped (raised by a signal handler)."""
    cause = exc.__cause__ or exc.__context__
    if cause is not None and not isinstance(cause, Exception):
        return cause
    return exc


@dataclass
class _RaySlot:
    """One Ray actor and what it is doing: starting (``ready_ref``) or running ``task``."""

    actor: Any
    ready_ref: Any
    task: tuple[int, str, Any] | None = None
    ref: Any = None
    started: float = 0.0


def run_ray(
    func: Callable[[Any], Any],
    work: Work,
    jobs: int,
    opts: ExecutorOptions,
    record: Record,
    stats: BackendStats,
) -> None:
    """Run the tasks on ``min(jobs, len(work))`` Ray actors (timeouts, retries, start failures).

    Raises:
        ReorientError: Ray cannot be started or reached.
        WorkerStartError: every worker slot failed to start more than ``retries`` times in
            a row.
    """
    ray = require_ray()
    from ray.exceptions import RayError, RayTaskError

    t_start = time.perf_counter()
    if not work:
        return
    n = min(jobs, len(work))
    with _ray_session(ray, opts, jobs):
        actor_class = ray.remote(num_cpus=1, max_restarts=0)(_RayWorker)
        func_ref = ray.put(func)  # one copy in the object store, for every actor
        attempts = Attempts(opts.retries, deque(work))
        start_failures = StartFailures(opts.retries)
        remaining = len(work)
        slots: list[_RaySlot | None] = []

        def new_slot() -> _RaySlot:
            stats.workers += 1
            actor = actor_class.remote(func_ref)
            return _RaySlot(actor, actor.ready.remote())

        def kill(slot: _RaySlot) -> None:
            with contextlib.suppress(Exception):
                ray.kill(slot.actor, no_restart=True)

        def replace(i: int, fresh: bool = True) -> None:
            slot = slots[i]
            if slot is not None:
                kill(slot)
            slots[i] = new_slot() if fresh else None

        def live() -> list[tuple[int, _RaySlot]]:
            return [(i, s) for i, s in enumerate(slots) if s is not None]

        try:
            slots = [new_slot() for _ in range(n)]
            while remaining:
                start_failures.check(len(live()))
                now = time.perf_counter()
                for _, slot in live():
                    if slot.ready_ref is None and slot.task is None and attempts.queue:
                        slot.task = attempts.next()
                        slot.started = now
                        slot.ref = slot.actor.run.remote(slot.task[2])
                refs = [s.ready_ref if s.ready_ref is not None else s.ref for _, s in live()]
                refs = [r for r in refs if r is not None]
                timeout = WAIT_S
                if opts.task_timeout is not None:
                    deadlines = [s.started + opts.task_timeout for _, s in live() if s.task]
                    if deadlines:
                        timeout = min(timeout, max(min(deadlines) - now, 0.0))
                try:
                    ready, _ = ray.wait(refs, num_returns=1, timeout=timeout)
                except SystemError as exc:  # a signal handler raised inside Ray's wait
                    raise _unwrapped(exc) from None
                ready_set = set(ready)
                now = time.perf_counter()
                for i, slot in live():
                    if slot.ready_ref is not None:
                        if slot.ready_ref in ready_set:
                            try:
                                ray.get(slot.ready_ref)
                            except RayTaskError as exc:  # its prepare raised
                                cause = getattr(exc, "cause", None) or exc
                                reason = (
                                    "a worker could not prepare the tasks: "
                                    f"{describe_exception(cause)}"
                                )
                                replace(i, start_failures.failed(i, reason))
                                continue
                            except RayError as exc:  # died while starting
                                reason = f"a Ray worker died while starting ({type(exc).__name__})"
                                replace(i, start_failures.failed(i, reason))
                                continue
                            slot.ready_ref = None
                            start_failures.started(i)
                            if stats.startup_s is None and all(
                                s.ready_ref is None for _, s in live()
                            ):
                                stats.startup_s = time.perf_counter() - t_start
                        continue
                    task = slot.task
                    if task is None:
                        continue
                    if slot.ref in ready_set:
                        try:
                            kind, payload, elapsed = ray.get(slot.ref)
                        except RayTaskError as exc:  # e.g. a result Ray cannot serialize
                            cause = getattr(exc, "cause", None) or exc
                            kind, payload, elapsed = "error", describe_exception(cause), 0.0
                        except RayError as exc:  # the actor died (or was lost with its node)
                            reason = f"worker died ({type(exc).__name__})"
                            if not attempts.fault(task, reason, now - slot.started, record):
                                remaining -= 1
                            replace(i)
                            continue
                        slot.task, slot.ref = None, None
                        remaining -= 1
                        status = TaskStatus.DONE if kind == "done" else TaskStatus.FAILED
                        record(attempts.outcome(task, status, payload, elapsed))
                    elif opts.task_timeout is not None and now - slot.started >= opts.task_timeout:
                        reason = f"timed out after {opts.task_timeout:g} s"
                        if not attempts.fault(task, reason, now - slot.started, record):
                            remaining -= 1
                        replace(i)
        except SystemError as exc:  # a signal handler raised inside a Ray call (get, put, ...)
            raise _unwrapped(exc) from None
        finally:
            for _, slot in live():
                kill(slot)
    if stats.startup_s is None:
        stats.startup_s = time.perf_counter() - t_start
