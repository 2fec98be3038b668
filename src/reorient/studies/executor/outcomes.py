"""How tasks end (:class:`TaskOutcome`, :class:`ExecutionReport`), the retry rule, the errors."""

from __future__ import annotations

import enum
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

from reorient.errors import ReorientError

R = TypeVar("R")


class TaskFailedError(ReorientError):
    """One or more tasks of :func:`run_tasks` failed (the message names the first)."""


class WorkerStartError(ReorientError):
    """No worker could be started (each slot failed more than ``retries`` times in a row)."""


class RunAborted(ReorientError):
    """The run ended before every task was done: an I/O error, or no worker could start.

    The message is one line (the cause); :attr:`report` holds what finished (the unfinished
    tasks have status :attr:`TaskStatus.NOT_RUN`), so a command can print the table of the
    finished tasks before it exits. The results file holds only whole rows: a resume
    continues it.

    Attributes:
        report: the :class:`ExecutionReport` of the run up to the error.
    """

    def __init__(self, message: str, report: ExecutionReport[Any]) -> None:
        super().__init__(message)
        self.report = report


class TaskStatus(enum.Enum):
    """How a task ended."""

    DONE = "done"
    FAILED = "failed"
    NOT_RUN = "not run"  # the run was aborted first (see RunAborted)


@dataclass(frozen=True)
class TaskOutcome(Generic[R]):
    """How one task ended.

    Attributes:
        index: position of the item in ``items``.
        key: the task's identity in the results file (:func:`~reorient.studies.executor.task_key`).
        status: done, failed, or not run (the run was aborted first).
        result: ``func(item)`` when done, else None.
        error: why it failed (``"ValueError: ..."``, ``"timed out after 5 s"``, ...), else None.
        attempts: attempts made (0 for a task reused from the results file or not run).
        elapsed_s: wall time of the last attempt [s].
        resumed: read from the results file instead of run.
        faults: why each attempt that did not finish ended (timeouts, dead workers), in order:
            those of the first ``attempts - 1`` attempts caused the retries.
    """

    index: int
    key: str
    status: TaskStatus
    result: R | None
    error: str | None
    attempts: int
    elapsed_s: float
    resumed: bool = False
    faults: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        """Whether the task finished with a result."""
        return self.status is TaskStatus.DONE

    @property
    def retry_reasons(self) -> tuple[str, ...]:
        """The faults that made the executor try this task again."""
        return self.faults[: max(self.attempts - 1, 0)]


@dataclass(frozen=True)
class ExecutionReport(Generic[R]):
    """Everything :func:`execute` did.

    Attributes:
        outcomes: one per item, in the order of the items.
        backend: the backend used.
        workers: worker processes or Ray actors started for the run (0: ran in this process).
        elapsed_s: wall time of the whole call [s].
        startup_s: wall time until every first worker was ready to take tasks
            (Ray's start or connection, and each worker's ``prepare``, included) [s].
        retried: tasks that needed more than one attempt.
        notes: what the run said about its results file (rows it could not use, and why).
    """

    outcomes: tuple[TaskOutcome[R], ...]
    backend: str
    workers: int
    elapsed_s: float
    startup_s: float
    retried: int
    notes: tuple[str, ...] = ()

    @property
    def results(self) -> list[R | None]:
        """``func(item)`` per item (None where the task failed or did not run)."""
        return [o.result for o in self.outcomes]

    @property
    def done(self) -> list[TaskOutcome[R]]:
        """The tasks that finished with a result (run or resumed)."""
        return [o for o in self.outcomes if o.ok]

    @property
    def failed(self) -> list[TaskOutcome[R]]:
        """The failed tasks (raised, timed out or lost their worker too often)."""
        return [o for o in self.outcomes if o.status is TaskStatus.FAILED]

    @property
    def not_run(self) -> list[TaskOutcome[R]]:
        """The tasks an aborted run did not finish."""
        return [o for o in self.outcomes if o.status is TaskStatus.NOT_RUN]

    @property
    def resumed(self) -> int:
        """Tasks reused from the results file."""
        return sum(1 for o in self.outcomes if o.resumed)

    def retry_reasons(self) -> dict[str, int]:
        """How often each fault (``"timed out after 5 s"``, ``"worker died ..."``) made a retry."""
        counts: Counter[str] = Counter()
        for o in self.outcomes:
            counts.update(o.retry_reasons)
        return dict(counts.most_common())

    def summary(self) -> str:
        """One line: tasks done, resumed, retried (and why) and failed, and where they ran."""
        where = "this process" if self.workers == 0 else f"{self.workers} {self.backend} workers"
        reasons = self.retry_reasons()
        why = ""
        if reasons:
            why = ": " + ", ".join(f"{n} x {reason}" for reason, n in reasons.items())
        not_run = f", {len(self.not_run)} not run" if self.not_run else ""
        return (
            f"{len(self.done)}/{len(self.outcomes)} tasks done ({self.resumed} resumed, "
            f"{self.retried} retried{why}, {len(self.failed)} failed{not_run}) on {where} "
            f"in {self.elapsed_s:.1f} s"
        )


Work = list[tuple[int, str, Any]]
Record = Callable[[TaskOutcome[Any]], None]


@dataclass
class BackendStats:
    """What a backend reports as it goes (kept when the run is aborted).

    Attributes:
        workers: worker processes or Ray actors started so far.
        startup_s: seconds until every first worker was ready (None until then).
    """

    workers: int = 0
    startup_s: float | None = None


def describe_exception(exc: BaseException) -> str:
    """``"Type: message"`` on one line (``"Type"`` alone when the message is empty)."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


@dataclass
class Attempts:
    """Retry bookkeeping shared by the process and the Ray backends."""

    retries: int
    queue: deque[tuple[int, str, Any]] = field(default_factory=deque)
    attempts: dict[int, int] = field(default_factory=dict)
    faults: dict[int, list[str]] = field(default_factory=dict)

    def next(self) -> tuple[int, str, Any]:
        """The next task to start (counted as one more attempt of it)."""
        task = self.queue.popleft()
        self.attempts[task[0]] = self.attempts.get(task[0], 0) + 1
        return task

    def outcome(
        self,
        task: tuple[int, str, Any],
        status: TaskStatus,
        payload: Any,
        elapsed: float,
    ) -> TaskOutcome[Any]:
        """The outcome of ``task``'s last attempt: ``payload`` is the result, or the error."""
        index, key, _ = task
        done = status is TaskStatus.DONE
        return TaskOutcome(
            index, key, status, payload if done else None, None if done else payload,
            self.attempts.get(index, 0), elapsed, faults=tuple(self.faults.get(index, ())),
        )  # fmt: skip

    def fault(
        self, task: tuple[int, str, Any], reason: str, elapsed: float, record: Record
    ) -> bool:
        """A timeout or a dead worker: queue the task again (True), or record it as failed."""
        index = task[0]
        self.faults.setdefault(index, []).append(reason)
        if self.attempts[index] <= self.retries:
            self.queue.appendleft(task)
            return True
        record(self.outcome(task, TaskStatus.FAILED, reason, elapsed))
        return False


@dataclass
class StartFailures:
    """Workers that died or failed while starting, per worker slot (both backends).

    A slot whose worker fails to start is given a fresh one, up to ``retries`` times in a
    row; then the slot is given up. :meth:`check` raises :class:`WorkerStartError` when no
    slot is left while tasks remain.
    """

    retries: int
    in_a_row: dict[int, int] = field(default_factory=dict)
    last: str = ""

    def failed(self, slot: int, reason: str) -> bool:
        """Slot ``slot``'s worker did not start: True when it gets a fresh worker."""
        self.in_a_row[slot] = self.in_a_row.get(slot, 0) + 1
        self.last = reason
        return self.in_a_row[slot] <= self.retries

    def started(self, slot: int) -> None:
        """Slot ``slot``'s worker is ready."""
        self.in_a_row[slot] = 0

    def check(self, live_slots: int) -> None:
        """Raise when no slot has a worker left.

        Raises:
            WorkerStartError: names the last reason and the attempts made.
        """
        if live_slots == 0:
            raise WorkerStartError(
                f"no worker could start ({self.retries + 1} attempt(s) per worker): {self.last}"
            )
