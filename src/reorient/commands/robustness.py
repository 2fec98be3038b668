"""``reorient robustness``: execute plans many times under model errors.

``reorient robustness plan.json [more.json ...] [--trials N] [--seed S] [--mass 0.2]
[--friction 0.3] [--size 0.002] [--com 0.005] [--joint-noise 0.002] [--delay 0.005]
[--start-error 0.002] [--controller ...] [--jobs J] [--json OUT] [--report DIR]``

``--mass``, ``--friction`` and ``--size`` take one bound ``B`` (uniform in ``[-B, B]``) or two
``LOW HIGH`` (e.g. ``--friction -0.25 0``: up to 25 % less friction). Exit 0 after the runs
(whatever their outcome), 1 when some runs' tasks failed (raised, timed out, lost their worker
too often: named in the output and in ``--json``), 2 on bad input (negative or NaN bounds, a
friction, mass or radius that a bound makes non-positive, a missing or unsuccessful plan, an
unwritable output) or an I/O error during the run (after the summary of what finished).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path
from typing import Any

from reorient.atomic_io import atomic_open, check_writable
from reorient.commands import _args
from reorient.commands._executor import (
    add_executor_arguments,
    executor_options_from_args,
    failed_tasks,
    failure_lines,
    io_errors_in_one_line,
    nan_as_null,
    note_to_stderr,
)
from reorient.commands._progress import ProgressLine, bar
from reorient.errors import ReorientError
from reorient.execution.controllers import CONTROLLERS, DEFAULT_CONTROLLER
from reorient.studies.executor import RunAborted
from reorient.studies.robustness import (
    PerturbationBounds,
    bounds_to_dict,
    describe_trial,
    execute_robustness,
    format_summary,
    make_trials,
    plot_report,
    summarize,
)


def _interval(values: list[float] | None, name: str) -> tuple[float, float]:
    if not values:
        return (0.0, 0.0)
    if any(not math.isfinite(v) for v in values):
        raise ReorientError(f"--{name} must be finite, got {values}")
    if len(values) == 1:
        if values[0] < 0:
            raise ReorientError(
                f"--{name} {values[0]:g}: one bound B must be >= 0 (uniform in [-B, B]); "
                "give LOW HIGH for a one-sided interval"
            )
        return (-values[0], values[0])
    if len(values) == 2:
        return (values[0], values[1])
    raise ReorientError(f"--{name} takes one bound or LOW HIGH, got {len(values)} numbers")


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


def bounds_from_args(args: argparse.Namespace) -> PerturbationBounds:
    """The bounds of the command line (validated by :class:`PerturbationBounds`)."""
    return PerturbationBounds(
        mass=_interval(args.mass, "mass"),
        friction=_interval(args.friction, "friction"),
        size=_interval(args.size, "size"),
        com=args.com,
        joint_noise=args.joint_noise,
        delay=args.delay,
        start_error=args.start_error,
    )


@io_errors_in_one_line()
def run(args: argparse.Namespace) -> int:
    """Body of ``reorient robustness``; returns the exit code (1 when some runs' tasks failed)."""
    bounds = bounds_from_args(args)
    json_path = check_writable(args.json) if args.json is not None else None
    report_dir: Path | None = args.report
    if report_dir is not None and report_dir.exists() and not report_dir.is_dir():
        raise ReorientError(f"--report {report_dir} is not a folder")
    paths = [str(p) for p in args.plans]
    trials = make_trials(paths, bounds, args.trials, args.seed, args.controller, args.hold_time)
    options = executor_options_from_args(args)
    progress = ProgressLine()
    started = time.perf_counter()

    def show(done: int, total: int) -> None:
        progress.update(f"robustness: {bar(done, total)} runs", force=True)

    try:
        try:
            report = execute_robustness(trials, args.jobs, show, options,
                                        note_to_stderr("robustness", progress))  # fmt: skip
        finally:
            progress.close()
    except RunAborted as exc:  # the results file cannot be written: what finished, one line
        partial = [o.result for o in exc.report.done]
        print(format_summary(summarize(partial), bounds, args.controller))  # type: ignore[arg-type]
        print(exc.report.summary())
        raise
    elapsed = time.perf_counter() - started
    rows: list[dict[str, Any]] = [o.result for o in report.done]  # type: ignore[misc]
    failed = failed_tasks(report, trials, describe_trial)
    summary = summarize(rows)
    summary["failed_tasks"] = len(failed)
    data = {
        "format": "reorient-robustness",
        "version": 1,
        "plans": paths,
        "controller": args.controller,
        "seed": args.seed,
        "trials_per_plan": args.trials,
        "hold_time_s": args.hold_time,
        "bounds": bounds_to_dict(bounds),
        "summary": summary,
        "elapsed_s": elapsed,
        "jobs": args.jobs,
        "runs": rows,
        "failed_tasks": failed,
        "retried": report.retried,
        "retry_reasons": report.retry_reasons(),
    }
    print(format_summary(summary, bounds, args.controller))
    print(f"({len(rows)} runs in {elapsed:.1f} s on {args.jobs} process(es))")
    if failed or report.resumed or report.retried:
        print(report.summary())
    for line in failure_lines(failed):
        print(line)
    if json_path is not None:
        with atomic_open(json_path, "w") as handle:
            json.dump(nan_as_null(data), handle, allow_nan=False)
            handle.write("\n")
    if report_dir is not None and rows:
        report_dir.mkdir(parents=True, exist_ok=True)
        figure = plot_report(
            rows, report_dir / "robustness.png",
            f"{len(paths)} plan(s) x {args.trials} trials, controller {args.controller}",
        )  # fmt: skip
        print(f"report: {figure}")
    if json_path is not None:
        print(f"runs written to {json_path}")
    return 1 if failed else 0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``reorient robustness``."""
    parser = subparsers.add_parser(
        "robustness",
        help="execute plans many times with the object, friction, sensors and start perturbed",
        description="Run each plan in MuJoCo N times with the object's mass, friction, radius "
        "and centre of mass, the joint sensors, the actuation delay and the start position "
        "perturbed uniformly within the given bounds; print the success rate within 0.1 rad "
        "and 0.4 rad of the goal, drops, median and worst final error. Deterministic for a "
        "seed, whatever --jobs.",
    )
    parser.add_argument("plans", type=Path, nargs="+", help="plan files (reorient-plan v1)")
    parser.add_argument("--trials", type=_args.positive_int, default=20, help="per plan (20)")
    parser.add_argument("--seed", type=_args.seed, default=0, help="random seed (default 0)")
    parser.add_argument("--mass", type=_float, nargs="+", metavar="B", default=None,
                        help="relative mass error: B (uniform in [-B, B]) or LOW HIGH")  # fmt: skip
    parser.add_argument("--friction", type=_float, nargs="+", metavar="B", default=None,
                        help="relative friction error: B or LOW HIGH")  # fmt: skip
    parser.add_argument("--size", type=_float, nargs="+", metavar="M", default=None,
                        help="radius error [m]: B or LOW HIGH")  # fmt: skip
    parser.add_argument("--com", type=_float, default=0.0, metavar="M",
                        help="centre-of-mass offset within a ball of this radius [m]")  # fmt: skip
    parser.add_argument("--joint-noise", type=_float, default=0.0, metavar="RAD",
                        help="joint-sensor noise, uniform +-RAD per reading")  # fmt: skip
    parser.add_argument("--delay", type=_float, default=0.0, metavar="S",
                        help="actuation delay, uniform in [0, S] [s]")  # fmt: skip
    parser.add_argument("--start-error", type=_float, default=0.0, metavar="M",
                        help="object start offset within a ball of this radius [m]")  # fmt: skip
    parser.add_argument("--controller", choices=CONTROLLERS, default=DEFAULT_CONTROLLER,
                        help=f"default {DEFAULT_CONTROLLER}")  # fmt: skip
    parser.add_argument("--hold-time", type=_args.nonnegative_float, default=0.0, metavar="S",
                        help="hold the last sample this long after the plan")  # fmt: skip
    parser.add_argument("--jobs", type=_args.positive_int, default=1, help="processes")
    parser.add_argument("--json", type=Path, default=None, metavar="OUT.json")
    parser.add_argument("--report", type=Path, default=None, metavar="DIR")
    add_executor_arguments(parser)
    parser.set_defaults(func=run)
