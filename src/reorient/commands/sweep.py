"""``reorient sweep SPEC.toml``: a grid of planner parameters x seeds, on processes or Ray."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from reorient.atomic_io import atomic_open
from reorient.commands import _args
from reorient.commands._executor import (
    add_executor_arguments,
    executor_options_from_args,
    io_errors_in_one_line,
    nan_as_null,
    note_to_stderr,
)
from reorient.commands._progress import ProgressLine, bar, with_compile_notice
from reorient.connect.local_planner import warm_up
from reorient.errors import ReorientError
from reorient.model.configuration import initial_configuration
from reorient.model.hand_model import HandModel
from reorient.studies.executor import RunAborted, TaskStatus, execute, require_ray
from reorient.studies.sweep import (
    SweepTask,
    describe_point,
    expand,
    format_summary,
    load_models,
    load_spec,
    plot_parameters,
    summarize,
)

RESULTS_NAME = "results.jsonl"
SUMMARY_NAME = "summary.json"


@io_errors_in_one_line()
def run(args: argparse.Namespace) -> int:
    """Entry point of ``reorient sweep``; exit 0 when every task finished, 1 when some failed."""
    if args.backend == "ray":
        require_ray()  # before anything is read or written
    spec = load_spec(args.spec)
    out_dir = Path(args.out)
    if out_dir.exists() and not out_dir.is_dir():
        raise ReorientError(f"--out {out_dir} is not a folder")
    if not out_dir.parent.is_dir():
        raise ReorientError(f"--out {out_dir}: folder {out_dir.parent} does not exist")
    results = out_dir / RESULTS_NAME
    if results.exists() and not args.resume:
        raise ReorientError(
            f"{results} exists: pass --resume to continue that sweep, or choose another --out"
        )
    try:
        out_dir.mkdir(exist_ok=True)
    except OSError as exc:
        raise ReorientError(f"cannot create --out {out_dir}: {exc.strerror or exc}") from None
    options = executor_options_from_args(args, results_path=results,
                                         run_name=f"sweep {spec.name}")  # fmt: skip
    models = load_models(spec)
    points = expand(spec)
    # Compile (or load) CONNECT's kernels once here, before any worker needs them.
    hand = HandModel.default()
    with_compile_notice(lambda: warm_up(hand, initial_configuration(hand)))
    progress = ProgressLine()

    def show(done: int, total: int) -> None:
        progress.update(f"sweep {spec.name}: {bar(done, total)} tasks", force=True)

    try:
        try:
            report = execute(SweepTask(models), points, args.jobs, show, options=options,
                             note=note_to_stderr("sweep", progress))  # fmt: skip
        finally:
            progress.close()
    except RunAborted as exc:  # the results file cannot be written: what finished, one line
        if not args.json:
            ran = [o for o in exc.report.outcomes if o.status is not TaskStatus.NOT_RUN]
            partial = summarize(spec, [points[o.index] for o in ran], [o.result for o in ran])
            print(format_summary(spec, partial))
            print(exc.report.summary())
        raise
    rows = report.results
    summary = summarize(spec, points, rows)
    failures = [
        {"index": o.index, "point": describe_point(points[o.index]), "error": o.error,
         "attempts": o.attempts, "faults": list(o.faults)}  # fmt: skip
        for o in report.failed
    ]
    data = {
        "spec": spec.to_dict(),
        "backend": report.backend,
        "jobs": args.jobs,
        "tasks": len(points),
        "done": len(points) - len(failures),
        "resumed": report.resumed,
        "retried": report.retried,
        "retry_reasons": report.retry_reasons(),
        "failed": len(failures),
        "elapsed_s": report.elapsed_s,
        "startup_s": report.startup_s,
        "failures": failures,
        **summary,
    }
    if args.json:
        print(json.dumps(nan_as_null(data), indent=1))
    else:
        print(f"sweep {spec.name}: {len(points)} tasks ({len(points) // len(spec.seeds)} grid "
              f"points x {len(spec.seeds)} seeds)")  # fmt: skip
        print(format_summary(spec, summary))
        print(report.summary())
        for f in failures[:10]:
            print(f"  failed: {f['point']}: {f['error']} ({f['attempts']} attempt(s))")
        if len(failures) > 10:
            print(f"  ... and {len(failures) - 10} more in {out_dir / SUMMARY_NAME}")
    with atomic_open(out_dir / SUMMARY_NAME) as handle:
        json.dump(nan_as_null(data), handle, indent=1)
    plots = plot_parameters(spec, summary, out_dir)
    if not args.json:
        print(f"results: {results}; summary: {out_dir / SUMMARY_NAME}")
        for path in plots:
            print(f"plot: {path}")
    return 0 if not failures else 1


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``reorient sweep``."""
    parser = subparsers.add_parser(
        "sweep",
        help="plan a grid of parameters x seeds (locally or on a Ray cluster)",
        description="Expand SPEC.toml's grid (model, phi_max_deg, r_max, sampler, strategy, "
        "goal_angle_deg, goal_axis, max_candidates) x seeds into tasks, plan and validate each, "
        "write OUT/results.jsonl as tasks finish, OUT/summary.json and a plot per varied "
        "parameter. Exit 0 when every task finished, 1 when some failed (named in the output "
        "and in summary.json), 2 on bad input or an I/O error (after the table of what "
        "finished).",
    )
    parser.add_argument("spec", type=Path, metavar="SPEC.toml")
    parser.add_argument("--out", type=Path, default=Path("sweep"), metavar="DIR",
                        help="output folder (default ./sweep)")  # fmt: skip
    parser.add_argument("--jobs", type=_args.positive_int, default=1,
                        help="worker processes (local) or Ray workers (ray)")  # fmt: skip
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep of OUT/results.jsonl: skip finished tasks",
    )
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_executor_arguments(parser, results=False)
    parser.set_defaults(func=run)
