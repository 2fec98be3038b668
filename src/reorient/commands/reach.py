"""``reorient reach``: success, time and effort of the planner over goals all over SO(3)."""

from __future__ import annotations

import argparse
import dataclasses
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
    note_to_stderr,
)
from reorient.commands._progress import ProgressLine, bar, with_compile_notice
from reorient.connect.local_planner import warm_up
from reorient.errors import ReorientError
from reorient.model.configuration import initial_configuration
from reorient.model.hand_model import HandModel
from reorient.search.sampling import ROTATION_METHODS
from reorient.search.strategies import GuidedSettings, default_sampler
from reorient.search.subgoal_planner import DEFAULT_MAX_CANDIDATES, STRATEGY_NAMES
from reorient.studies.executor import RunAborted
from reorient.studies.reach import (
    AXES_SEED,
    DEFAULT_ANGLES_DEG,
    describe_reach_item,
    execute_reach,
    format_budget_table,
    format_reach_table,
    make_items,
    reach_figure_png,
    summarize_reach,
)


def angle_list(text: str) -> list[float]:
    """Comma-separated goal angles in degrees, each within (0, 180]."""
    values = []
    for part in text.split(","):
        value = _args.finite_float(part.strip())
        if not 0.0 < value <= 180.0:
            raise argparse.ArgumentTypeError(
                f"goal angles must be within (0, 180] degrees, got {value:g}"
            )
        values.append(value)
    return values


def strategy_list(text: str) -> list[str]:
    """Comma-separated strategy names."""
    names = [p.strip() for p in text.split(",")]
    for name in names:
        if name not in STRATEGY_NAMES:
            raise argparse.ArgumentTypeError(
                f"unknown strategy {name!r}; expected one of {', '.join(STRATEGY_NAMES)}"
            )
    return names


def _print_tables(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Print the reach table (and the budget table) of ``rows``; return the summaries."""
    summaries = summarize_reach(rows)
    print(format_reach_table(summaries))
    budget = format_budget_table(summaries)
    if budget:
        print(budget)
    return summaries


@io_errors_in_one_line()
def run(args: argparse.Namespace) -> int:
    """Entry point of ``reorient reach``: exit 0, or 1 when some plans' tasks failed."""
    json_path = check_writable(args.json) if args.json else None
    plot_path = check_writable(args.plot) if args.plot else None
    if plot_path is not None and plot_path.suffix.lower() != ".png":
        raise ReorientError(f"--plot {plot_path} must be a .png file")
    options = executor_options_from_args(args)
    items = []
    for strategy in args.strategy:
        sampler = args.sampler or default_sampler(strategy)
        items.extend(
            make_items(args.angles, args.axes, args.seeds, [strategy], sampler,
                       args.max_candidates, args.validate)  # fmt: skip
        )
    if args.stage_angle is not None:
        guided = GuidedSettings(stage_angle=math.radians(args.stage_angle))
        items = [dataclasses.replace(i, guided=guided) if i.strategy == "guided" else i
                 for i in items]  # fmt: skip
    hand = HandModel.default()
    with_compile_notice(lambda: warm_up(hand, initial_configuration(hand)))
    progress = ProgressLine()

    def show(done: int, total: int) -> None:
        progress.update(f"reach: {bar(done, total)} plans", force=True)

    started = time.perf_counter()
    try:
        try:
            report = execute_reach(items, args.jobs, show, options, note_to_stderr("reach"))
        finally:
            progress.close()
    except RunAborted as exc:  # the results file cannot be written: what finished, one line
        _print_tables([o.result for o in exc.report.done])  # type: ignore[misc]
        print(exc.report.summary())
        raise
    elapsed = time.perf_counter() - started
    rows: list[dict[str, Any]] = [o.result for o in report.done]  # type: ignore[misc]
    failed = failed_tasks(report, items, describe_reach_item)
    summaries = _print_tables(rows)
    print(
        f"({args.axes} goal axes from seed {AXES_SEED}, planner seeds 0..{args.seeds - 1}, "
        f"limit {args.max_candidates} candidates; {len(rows)} plans in {elapsed:.1f} s on "
        f"{args.jobs} process{'es' if args.jobs > 1 else ''}, "
        f"{len(rows) / elapsed:.2f} plans/s; times are per plan in one process)"
    )
    if failed or report.resumed or report.retried:
        print(report.summary())
    for line in failure_lines(failed):
        print(line)
    if json_path is not None:
        data: dict[str, Any] = {
            "axes_seed": AXES_SEED,
            "angles_deg": args.angles,
            "axes": args.axes,
            "seeds": args.seeds,
            "max_candidates": args.max_candidates,
            "jobs": args.jobs,
            "elapsed_s": elapsed,
            "summaries": summaries,
            "plans": rows,
            "failed_tasks": failed,
            "retried": report.retried,
            "retry_reasons": report.retry_reasons(),
        }
        with atomic_open(json_path) as handle:
            json.dump(data, handle, indent=1, allow_nan=True)
        print(f"plans written to {json_path}")
    if plot_path is not None and rows:
        png = reach_figure_png(rows)
        with atomic_open(plot_path, "wb") as handle:
            handle.write(png)
        print(f"figure written to {plot_path}")
    return 1 if failed else 0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``reorient reach``."""
    parser = subparsers.add_parser(
        "reach",
        help="success and time of the planner over goal axes all over the sphere",
        description="Plan R_goal = R_init exp(angle * axis) for every goal angle, every goal "
        "axis (uniform on the sphere, from a fixed seed independent of the planner's) and "
        "every planner seed 0..K-1, with each strategy; print success rate, median and 90th "
        "percentile plan time, candidates and subgoals per angle. Exit 0 when every plan's "
        "task finished, 1 when some failed (named in the output and in --json), 2 on bad "
        "input or an I/O error (after the table of what finished).",
    )
    parser.add_argument(
        "--angles",
        type=angle_list,
        default=list(DEFAULT_ANGLES_DEG),
        metavar="DEG,DEG,...",
        help="goal angles (default 15,30,45,60,90)",
    )
    parser.add_argument("--axes", type=_args.positive_int, default=16, metavar="N",
                        help="number of goal axes (default 16)")  # fmt: skip
    parser.add_argument("--seeds", type=_args.positive_int, default=1, metavar="K",
                        help="planner seeds 0..K-1 per goal (default 1)")  # fmt: skip
    parser.add_argument(
        "--max-candidates",
        type=_args.positive_int,
        default=DEFAULT_MAX_CANDIDATES,
        metavar="N",
        help=f"candidate limit (default {DEFAULT_MAX_CANDIDATES})",
    )
    parser.add_argument(
        "--strategy",
        type=strategy_list,
        default=list(STRATEGY_NAMES),
        metavar="NAME[,NAME]",
        help=f"strategies to compare (default {','.join(STRATEGY_NAMES)})",
    )
    parser.add_argument(
        "--sampler",
        choices=ROTATION_METHODS,
        default=None,
        help="orientation sampler (default: each strategy's own, see reorient plan --help)",
    )
    parser.add_argument(
        "--stage-angle",
        type=_args.stage_angle,
        default=None,
        metavar="DEG",
        help="largest step between the guided strategy's stage goals (default 10; inf: one "
        "tree for the whole goal, the search before the stage goals)",
    )
    parser.add_argument("--jobs", type=_args.positive_int, default=1, help="processes")
    parser.add_argument(
        "--validate", action="store_true",
        help="re-check every found plan with reorient validate's checks",
    )  # fmt: skip
    parser.add_argument("--json", type=Path, default=None, metavar="OUT.json")
    parser.add_argument("--plot", type=Path, default=None, metavar="FIG.png")
    add_executor_arguments(parser)
    parser.set_defaults(func=run)
