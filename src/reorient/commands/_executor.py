"""The executor's command-line flags, the same for every command that runs many tasks.

Each command adds them with one line and reads them with another::

    add_executor_arguments(parser)               # --backend --address --task-timeout ...
    options = executor_options_from_args(args)   # an ExecutorOptions (checked: one-line errors)

The command keeps its own ``--jobs``: worker processes (local) or Ray actors (ray).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from reorient.atomic_io import check_writable
from reorient.commands import _args
from reorient.errors import ReorientError
from reorient.executor import (
    BACKENDS,
    ExecutorOptions,
    check_ray_address,
    check_ray_reachable,
    require_ray,
)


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
    args: argparse.Namespace, results_path: Path | None = None
) -> ExecutorOptions:
    """The :class:`ExecutorOptions` of the parsed flags, checked before any work starts.

    Args:
        args: parsed arguments of a parser that got :func:`add_executor_arguments`.
        results_path: the results file when the command chooses it (overrides --results).

    Raises:
        ReorientError: --address without --backend ray, --resume without a results file,
            an unwritable results file, --backend ray without the ray package, or a Ray
            address where nothing listens.
    """
    path = results_path if results_path is not None else getattr(args, "results", None)
    if path is not None:
        path = check_writable(path)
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
    )
