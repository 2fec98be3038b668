"""The Ray backend: one actor per worker on a local Ray instance or a cluster."""

from __future__ import annotations

import contextlib
import os
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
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
        raise ReorientError(f"cannot start Ray ({where}): {describe_exception(exc)}") from None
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


def run_ray(
    func: Callable[[Any], Any], work: Work, jobs: int, opts: ExecutorOptions, record: Record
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
        attempts = Attempts(opts.retries, deque(work))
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
                                    f"a Ray worker failed to start: {describe_exception(exc)}"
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
                            kind, payload, elapsed = "error", describe_exception(cause), 0.0
                        except RayError as exc:  # the actor died (or was lost with its node)
                            reason = f"worker died ({type(exc).__name__})"
                            elapsed = now - slot.started
                            if not retry_or_fail(attempts, task, reason, elapsed, record):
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
                        if not retry_or_fail(attempts, task, reason, now - slot.started, record):
                            remaining -= 1
                        kill(slot)
                        slots[i] = new_slot()
        finally:
            for slot in slots:
                kill(slot)
    return started, startup if startup is not None else time.perf_counter() - t_start

