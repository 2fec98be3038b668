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

Layout: :mod:`~reorient.executor.options` (:class:`ExecutorOptions`),
:mod:`~reorient.executor.outcomes` (outcomes, reports, the retry rule),
:mod:`~reorient.executor.results_file` (the JSON-lines file), and one module per backend,
:mod:`~reorient.executor.local` and :mod:`~reorient.executor.ray_backend`; this module
schedules between them.

If a parent-side ``BaseException`` (KeyboardInterrupt, a ``Terminated`` raised from a SIGTERM
handler) interrupts :func:`execute`, the worker processes are terminated (and Ray actors
killed) before it propagates; local workers also exit by themselves when their parent dies.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import TypeVar

from reorient.errors import ReorientError
from reorient.executor.local import run_in_process, run_processes
from reorient.executor.options import BACKENDS, ExecutorOptions, check_ray_address
from reorient.executor.outcomes import (
    ExecutionReport,
    TaskFailedError,
    TaskOutcome,
    TaskStatus,
)
from reorient.executor.ray_backend import check_ray_reachable, require_ray, run_ray
from reorient.executor.results_file import ResultsLog, describe_function, task_key

__all__ = [
    "BACKENDS",
    "ExecutionReport",
    "ExecutorOptions",
    "Progress",
    "TaskFailedError",
    "TaskOutcome",
    "TaskStatus",
    "check_ray_address",
    "check_ray_reachable",
    "describe_function",
    "execute",
    "require_ray",
    "run_tasks",
    "task_key",
]

T = TypeVar("T")
R = TypeVar("R")

#: ``progress(done, total)``, called after every finished task.
Progress = Callable[[int, int], None]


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
    log = ResultsLog.open(opts, func, keys) if opts.results_path is not None else None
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
            workers, startup = run_ray(func, work, jobs, opts, record)
        elif (min(jobs, len(work)) <= 1 and opts.task_timeout is None) or not work:
            workers, startup = 0, 0.0
            run_in_process(func, work, record)
        else:
            workers, startup = run_processes(func, work, min(jobs, len(work)), opts, record)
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

