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
  of the items); it raises :class:`TaskFailedError` (one line naming the item) after the other
  tasks finished when any task failed.

Optional hooks of the task function (a callable object may define any of them; see
:class:`TaskHooks`): ``prepare()`` builds what every task needs (the model) once per worker
before the worker takes its first task, so neither the build nor the first task's warm-up
counts against ``task_timeout``; ``fingerprint(item)`` names what besides the item decides
its result (a hash of the model's content): it is part of the task's key, so a changed
model reruns; ``check_result(item, result)`` says what is wrong with a result read back from
a results file (None when it is usable).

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
model lazily and drops it when pickled (see :class:`reorient.studies.bench.TrialTask`) therefore
parses the model once per worker, never per task. Each worker runs one task at a time; the
results stream back as they finish (``progress(done, total)`` after each).

Faults: a task that takes longer than ``task_timeout`` seconds, or whose worker dies, is
retried on a fresh worker up to ``retries`` more times and then recorded as failed with the
reason; each outcome keeps the reasons (:attr:`TaskOutcome.faults`) and the report counts
them (:meth:`ExecutionReport.retry_reasons`). A worker that dies or fails while starting is
replaced up to ``retries`` times in a row; a task that *raises* is not retried (a task
carries its seed: it would raise again); it is recorded as failed with
``"ExceptionType: message"``. An error of the run itself (the results file cannot be
written: a full disk, an I/O error; no worker can start) ends it with :class:`RunAborted`,
a one-line :class:`~reorient.errors.ReorientError` that carries the report of what finished.

Results file (:mod:`~reorient.studies.executor.results_file`): with ``results_path`` every finished
task is appended to a JSON-lines file as it arrives, one whole line each, by the one run
that holds the file's lock. With ``resume`` the finished tasks of that file are reused and
only the others run; every row read back is checked, and a row that cannot be used is
reported (:attr:`ExecutionReport.notes`) and its task runs again. A task's key is a hash of
``repr(item)`` and of the task function's ``fingerprint(item)``, so the same items resume in
any order and a changed model does not. A killed run loses at most the tasks that were
running.

Wiring a command (one line each)::

    from reorient.commands._executor import add_executor_arguments, executor_options_from_args

    add_executor_arguments(parser)                        # in register(): --backend ...
    options = executor_options_from_args(args)            # in run()
    rows = run_tasks(func, items, args.jobs, progress, options=options)

Layout: :mod:`~reorient.studies.executor.options` (:class:`ExecutorOptions`),
:mod:`~reorient.studies.executor.outcomes` (outcomes, reports, the retry rule, the errors),
:mod:`~reorient.studies.executor.results_file` (the JSON-lines file, its one reader),
:mod:`~reorient.studies.executor.file_lock` (one owner per results file), and one module per
backend, :mod:`~reorient.studies.executor.local` and :mod:`~reorient.studies.executor.ray_backend`;
this
module schedules between them.

If a parent-side ``BaseException`` (KeyboardInterrupt, a ``Terminated`` raised from a SIGTERM
handler) interrupts :func:`execute`, the worker processes are terminated (and Ray actors
killed, and a Ray instance started for the run shut down) before it propagates; local
workers also exit by themselves when their parent dies, quietly.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, Protocol, TypeVar

from reorient.errors import ReorientError
from reorient.studies.executor.local import run_in_process, run_processes
from reorient.studies.executor.options import BACKENDS, ExecutorOptions, check_ray_address
from reorient.studies.executor.outcomes import (
    BackendStats,
    ExecutionReport,
    RunAborted,
    TaskFailedError,
    TaskOutcome,
    TaskStatus,
    describe_exception,
)
from reorient.studies.executor.ray_backend import check_ray_reachable, require_ray, run_ray
from reorient.studies.executor.results_file import (
    ResultsLog,
    check_fields,
    content_digest,
    describe_function,
    task_key,
)

__all__ = [
    "BACKENDS",
    "ExecutionReport",
    "ExecutorOptions",
    "Progress",
    "RunAborted",
    "TaskFailedError",
    "TaskHooks",
    "TaskOutcome",
    "TaskStatus",
    "check_fields",
    "check_ray_address",
    "check_ray_reachable",
    "content_digest",
    "describe_function",
    "execute",
    "item_keys",
    "require_ray",
    "run_tasks",
    "task_key",
]

T = TypeVar("T")
R = TypeVar("R")

#: ``progress(done, total)``, called after every finished task.
Progress = Callable[[int, int], None]


class TaskHooks(Protocol):
    """The optional hooks of a task function object (each looked up by name, each optional).

    ``prepare()``: called once in every worker (and in this process when the tasks run
    here) before its first task: build the model, compile what the tasks need. Its time
    counts in :attr:`ExecutionReport.startup_s`, never against ``task_timeout``.

    ``fingerprint(item) -> str``: what besides ``repr(item)`` decides the result (e.g. a
    hash of the model's content); part of the task's key in the results file.

    ``check_result(item, result) -> str | None``: what is wrong with a result read back
    from a results file (a field missing, of the wrong type, of another item), or None.
    """

    def __call__(self, item: Any) -> Any:
        """Run one task."""


def item_keys(func: Callable[[T], Any], items: Sequence[T]) -> list[str]:
    """The results-file key of every item (:func:`task_key` with ``func``'s fingerprint)."""
    fingerprint = getattr(func, "fingerprint", None)
    if fingerprint is None:
        return [task_key(item) for item in items]
    return [task_key(item, str(fingerprint(item))) for item in items]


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
            all other tasks finished (and were written to the results file); the message
            names the first failed item.
        RunAborted: the run itself failed (the results file cannot be written, ...).
    """
    report = execute(func, items, jobs, progress, options=options)
    failed = report.failed
    if failed:
        first = failed[0]
        more = f" (and {len(failed) - 1} more)" if len(failed) > 1 else ""
        shown = repr(items[first.index])
        shown = shown if len(shown) <= 100 else shown[:97] + "..."
        raise TaskFailedError(
            f"task {shown} failed after {first.attempts} attempt(s): {first.error}{more}"
        )
    return [o.result for o in report.outcomes]  # type: ignore[misc]


def execute(
    func: Callable[[T], R],
    items: Sequence[T],
    jobs: int = 1,
    progress: Progress | None = None,
    *,
    options: ExecutorOptions | None = None,
    order: Sequence[int] | None = None,
    note: Callable[[str], None] | None = None,
) -> ExecutionReport[R]:
    """Run ``func`` on every item; record each task's result or failure.

    Args:
        func: a module-level function or picklable callable object of one argument, with
            the optional hooks of :class:`TaskHooks`.
        items: the tasks' arguments.
        jobs: worker processes (local) or Ray actors (ray), >= 1.
        progress: called as ``progress(done, total)`` after each finished task (and once
            at the start when tasks were resumed).
        options: backend, timeout, retries, results file.
        order: the indices of ``items`` in the order their tasks are handed out (default:
            the items' order); the outcomes are in the items' order whatever it is.
        note: called with each line the run has to say about its results file (dropped
            rows), as soon as it is known; the lines are also in the report's ``notes``.

    Returns:
        The outcomes in the order of ``items``, with counts and times.

    Raises:
        ReorientError: bad options, ray missing or unreachable, a results file that is
            locked by another run, cannot be written, exists without ``resume`` or belongs
            to another run or task function; nothing ran.
        RunAborted: the run started but could not go on (the results file cannot be
            written: a full disk, an I/O error; no worker could start; Ray could not
            start); carries the report of what finished.
    """
    opts = options or ExecutorOptions()
    if jobs < 1:
        raise ReorientError(f"jobs must be >= 1, got {jobs}")
    started = time.perf_counter()
    keys = item_keys(func, items)
    total = len(items)
    sequence = list(range(total)) if order is None else list(order)
    if sorted(sequence) != list(range(total)):
        raise ReorientError(f"order must be a permutation of range({total})")
    outcomes: list[TaskOutcome[R] | None] = [None] * total
    notes: list[str] = []
    stats = BackendStats()
    log = _open_log(func, items, keys, opts) if opts.results_path is not None else None
    aborted: str | None = None
    try:
        for text in log.notes if log is not None else ():
            notes.append(text)
            if note is not None:
                note(text)
        if log is not None:
            for i, key in enumerate(keys):
                row = log.finished.get(key)
                if row is not None:
                    outcomes[i] = TaskOutcome(
                        i, key, TaskStatus.DONE, row["result"], None, 0,
                        float(row["elapsed_s"]), resumed=True,
                    )  # fmt: skip
        todo = [i for i in sequence if outcomes[i] is None]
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
        try:
            if opts.backend == "ray":
                run_ray(func, work, jobs, opts, record, stats)
            elif (min(jobs, len(work)) <= 1 and opts.task_timeout is None) or not work:
                run_in_process(func, work, record)
            else:
                run_processes(func, work, min(jobs, len(work)), opts, record, stats)
        except ReorientError as exc:
            aborted = str(exc)
        except OSError as exc:
            aborted = f"the run failed: {exc.strerror or describe_exception(exc)}"
    finally:
        if log is not None:
            log.close()
    final = tuple(
        o if o is not None else TaskOutcome(i, keys[i], TaskStatus.NOT_RUN, None, None, 0, 0.0)
        for i, o in enumerate(outcomes)
    )
    report = ExecutionReport(
        outcomes=final,
        backend=opts.backend,
        workers=stats.workers,
        elapsed_s=time.perf_counter() - started,
        startup_s=stats.startup_s if stats.startup_s is not None else 0.0,
        retried=sum(1 for o in final if o.attempts > 1),
        notes=tuple(notes),
    )
    if aborted is not None:
        raise RunAborted(aborted, report)
    return report


def _open_log(
    func: Callable[[Any], Any], items: Sequence[Any], keys: list[str], opts: ExecutorOptions
) -> ResultsLog:
    """Lock and open the results file; rows read back are checked by ``func.check_result``."""
    by_key = dict(zip(keys, items, strict=True))
    checker = getattr(func, "check_result", None)

    def check(key: str, result: Any) -> str | None:
        if checker is None or key not in by_key:
            return None
        try:
            problem = checker(by_key[key], result)
        except Exception as exc:  # a checker that trips on odd data: the row is unusable
            return f"result rejected ({describe_exception(exc)})"
        return None if problem is None else str(problem)

    assert opts.results_path is not None
    run = opts.run_name or describe_function(func).split(":")[-1]
    return ResultsLog.open(opts.results_path, opts.resume, run, func, check)
