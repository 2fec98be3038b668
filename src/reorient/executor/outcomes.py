"""How tasks end (:class:`TaskOutcome`, :class:`ExecutionReport`) and the retry rule."""

from __future__ import annotations

import enum
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from reorient.errors import ReorientError

R = TypeVar("R")


class TaskFailedError(ReorientError):
    """One or more tasks of :func:`run_tasks` failed (the message names the first)."""


class TaskStatus(enum.Enum):
    """How a task ended."""

    DONE = "done"
    FAILED = "failed"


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


Work = list[tuple[int, str, Any]]
Record = Callable[[TaskOutcome[Any]], None]


def describe_exception(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


@dataclass
class Attempts:
    """Retry bookkeeping shared by the process and the Ray backends."""

    retries: int
    queue: deque[tuple[int, str, Any]] = field(default_factory=deque)
    attempts: dict[int, int] = field(default_factory=dict)

    def next(self) -> tuple[int, str, Any]:
        task = self.queue.popleft()
        self.attempts[task[0]] = self.attempts.get(task[0], 0) + 1
        return task

    def fault(
        self, task: tuple[int, str, Any], reason: str, elapsed: float, record: Record
    ) -> None:
        """A timeout or a dead worker: queue the task again, or record it as failed."""
        index, key, _ = task
        if self.attempts[index] <= self.retries:
            self.queue.appendleft(task)
        else:
            n = self.attempts[index]
            record(TaskOutcome(index, key, TaskStatus.FAILED, None, reason, n, elapsed))



def retry_or_fail(
    attempts: Attempts, task: tuple[int, str, Any], reason: str, elapsed: float, record: Record
) -> bool:
    """Retry ``task`` (True) or record it as failed (False)."""
    before = len(attempts.queue)
    attempts.fault(task, reason, elapsed, record)
    return len(attempts.queue) > before


