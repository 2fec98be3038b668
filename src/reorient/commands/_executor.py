"""The executor's command-line flags, the same for every command that runs many tasks.

Each command adds them with one line and reads them with another::

    add_executor_arguments(parser)               # --backend --address --task-timeout ...
    options = executor_options_from_args(args)   # an ExecutorOptions (checked: one-line errors)

The command keeps its own ``--jobs``: worker processes (local) or Ray actors (ray).

And what every such command does with the report (:func:`failed_tasks`,
:func:`failure_lines`, :func:`note_to_stderr`, :func:`io_errors_in_one_line`): failed tasks
are rows of its table and of its ``--json``, named by what they are, and it exits 1 when
any failed; an aborted run (:class:`~reorient.studies.executor.RunAborted`: the results file cannot
be written) prints the table of what finished, then one line, exit 2.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any, TypeVar

from reorient.atomic_io import check_writable
from reorient.commands import _args
from reorient.commands._progress import ProgressLine
from reorient.errors import ReorientError
from reorient.studies.executor import (
    BACKENDS,
    ExecutionReport,
    ExecutorOptions,
    check_ray_address,
    check_ray_reachable,
    require_ray,
)
from reorient.studies.executor.file_lock import FileLock
from reorient.studies.executor.outcomes import describe_exception

T = TypeVar("T")


def _nonnegative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def _address(text: str) -> str:
    try:
        return check_ray_address(text)
    except ReorientError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_executor_arguments(parser: argparse.ArgumentParser, results: bool = True) -> None:
    """Add --backend, --address, --task-timeout, --retries (and --results, --resume).

    Args:
        parser: the command's parser.
        results: also add ``--results FILE.jsonl`` and ``--resume`` (commands that keep
            their results file elsewhere, like ``sweep``, add only ``--resume`` themselves).
    """
    group = parser.add_argument_group("execution (local processes or a Ray cluster)")
    group.add_argument(
        "--backend",
        choices=BACKENDS,
        default="local",
        help="local: --jobs processes of this machine (default); ray: --jobs Ray workers "
        "(needs pip install 'reorient[ray]')",
    )
    group.add_argument(
        "--address",
        type=_address,
        default=None,
        metavar="ADDR",
        help="Ray cluster to use: auto (after `ray start --head`), HOST:PORT or "
        "ray://HOST:PORT; default: a new local Ray instance with --jobs CPUs",
    )
    group.add_argument(
        "--task-timeout",
        type=_args.positive_float,
        default=None,
        metavar="S",
        help="seconds one task may take before it is retried on a fresh worker",
    )
    group.add_argument(
        "--retries",
        type=_nonnegative_int,
        default=2,
        metavar="N",
        help="retries of a task that timed out or lost its worker, then recorded as failed "
        "(default 2)",
    )
    if results:
        group.add_argument(
            "--results",
            type=Path,
            default=None,
            metavar="FILE.jsonl",
            help="append every finished task to this JSON-lines file as it finishes",
        )
        group.add_argument(
            "--resume",
            action="store_true",
            help="reuse the finished tasks of --results instead of running them again",
        )


def executor_options_from_args(
    args: argparse.Namespace, results_path: Path | None = None, run_name: str | None = None
) -> ExecutorOptions:
    """The :class:`ExecutorOptions` of the parsed flags, checked before any work starts.

    Args:
        args: parsed arguments of a parser that got :func:`add_executor_arguments`.
        results_path: the results file when the command chooses it (overrides --results).
        run_name: what the run is, in the results file (default: the subcommand's name);
            a results file of another run is refused.

    Raises:
        ReorientError: --address without --backend ray, --resume without a results file,
            an unwritable results file or one that another run holds (checked here, before
            any work, and held from the run's start to its end), --backend ray without the
            ray package, or a Ray address where nothing listens.
    """
    path = results_path if results_path is not None else getattr(args, "results", None)
    if path is not None:
        path = check_writable(path)
        FileLock.acquire(path).release()  # fail fast when another run holds it (then again)
    if args.address is not None and args.backend != "ray":
        raise ReorientError("--address needs --backend ray")
    resume = bool(getattr(args, "resume", False))
    if resume and path is None:
        raise ReorientError("--resume needs --results FILE.jsonl")
    if args.backend == "ray":
        require_ray()
        if args.address is not None:
            check_ray_reachable(args.address)
    return ExecutorOptions(
        backend=args.backend,
        address=args.address,
        task_timeout=args.task_timeout,
        retries=args.retries,
        results_path=path,
        resume=resume,
        run_name=run_name if run_name is not None else str(getattr(args, "command", "") or ""),
    )


def note_to_stderr(command: str, progress: ProgressLine | None = None) -> Callable[[str], None]:
    """A ``note`` callback for :func:`~reorient.studies.executor.execute`: ``reorient CMD: note:
    ...``.

    Args:
        command: the subcommand's name.
        progress: the progress line to clear first (it shares stderr).
    """

    def note(text: str) -> None:
        if progress is not None:
            progress.close()
        sys.stderr.write(f"reorient {command}: note: {text}\n")
        sys.stderr.flush()

    return note


def failed_tasks(
    report: ExecutionReport[Any], items: Sequence[T], describe: Callable[[T], dict[str, Any]]
) -> list[dict[str, Any]]:
    """The failed tasks of a report, each named by what it is (its goal, seed, plan, ...).

    Returns:
        One JSON-ready dict per failed task: ``describe(item)`` and ``error``, ``attempts``,
        ``faults`` (why each attempt before the last ended: timeouts, dead workers).
    """
    return [
        {**describe(items[o.index]), "error": o.error, "attempts": o.attempts,
         "faults": list(o.faults)}  # fmt: skip
        for o in report.failed
    ]


def failure_lines(failed: list[dict[str, Any]], limit: int = 10) -> list[str]:
    """``failed: strategy guided, angle_deg 90, ...: timed out after 1 s (3 attempts)``."""
    lines = []
    for entry in failed[:limit]:
        what = ", ".join(
            f"{k} {_shown(v)}" for k, v in entry.items() if k not in ("error", "attempts", "faults")
        )
        lines.append(f"  failed: {what}: {entry['error']} ({entry['attempts']} attempt(s))")
    if len(failed) > limit:
        lines.append(f"  ... and {len(failed) - limit} more failed tasks")
    return lines


def _shown(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_shown(v) for v in value) + "]"
    return str(value)


@contextlib.contextmanager
def io_errors_in_one_line() -> Iterator[None]:
    """Turn an operating-system error of the block into a one-line ReorientError (exit 2).

    Also a decorator (``@io_errors_in_one_line()`` on a command's ``run``). A closed stdout
    (BrokenPipeError) is left to the CLI (exit 141, quietly).
    """
    try:
        yield
    except BrokenPipeError:
        raise
    except OSError as exc:
        where = f": {exc.filename}" if exc.filename else ""
        raise ReorientError(f"{exc.strerror or describe_exception(exc)}{where}") from None


def nan_as_null(value: Any) -> Any:
    """``value`` with every NaN float replaced by None (strict JSON has no NaN)."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: nan_as_null(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [nan_as_null(v) for v in value]
    return value
