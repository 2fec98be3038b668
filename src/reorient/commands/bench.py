"""``reorient bench``: the paper's experiment, trials side by side with the paper's table."""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

from reorient import limits
from reorient.atomic_io import atomic_folder, atomic_open, check_writable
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
from reorient.commands.plan import add_margin_arguments
from reorient.connect.local_planner import warm_up
from reorient.errors import ReorientError
from reorient.model.configuration import initial_configuration
from reorient.model.hand_model import HandModel
from reorient.search.sampling import ROTATION_METHODS
from reorient.search.shortcut import COSTS
from reorient.search.strategies import default_sampler
from reorient.search.subgoal_planner import STRATEGY_NAMES
from reorient.studies.bench import (
    PAPER_RESULTS,
    SCENARIOS,
    Scenario,
    describe_trial,
    execute_trials,
    format_table,
    scenario_to_dict,
    summarize,
    trial_items,
)
from reorient.studies.executor import ExecutionReport, RunAborted


def _scenarios(args: argparse.Namespace) -> list[Scenario]:
    if args.all_scenarios:
        return [
            Scenario(s.name, s.r_max, s.sampler, s.phi_max_deg, args.max_candidates,
                     s.strategy, args.best_of, args.cost, args.friction_margin,
                     args.normal_force_ratio)  # fmt: skip
            for s in SCENARIOS.values()
        ]
    sampler = args.sampler or default_sampler(args.strategy)
    name = args.strategy  # "paper": the paper's scenario, named as before the strategies
    if args.r_max != 0.03 or sampler != default_sampler(args.strategy):
        detail = f"r_max={args.r_max:g},{sampler}"
        name = detail if args.strategy == "paper" else f"{name}:{detail}"
    if args.best_of > 1:
        name = f"{name}:best-of-{args.best_of}-{args.cost}"
    return [Scenario(name, args.r_max, sampler, 30.0, args.max_candidates, args.strategy,
                     args.best_of, args.cost, args.friction_margin,
                     args.normal_force_ratio)]  # fmt: skip


@io_errors_in_one_line()
def run(args: argparse.Namespace) -> int:
    """Entry point of ``reorient bench``: exit 0, or 1 when some trials' tasks failed."""
    json_path = check_writable(args.json) if args.json else None
    report_dir = Path(args.report) if args.report else None
    if report_dir is not None and report_dir.exists() and not report_dir.is_dir():
        raise ReorientError(f"--report {report_dir} is not a folder")
    options = executor_options_from_args(args)
    # Compile (or load) CONNECT's kernels here, once, before any worker process needs them.
    hand = HandModel.default()
    with_compile_notice(lambda: warm_up(hand, initial_configuration(hand)))
    progress = ProgressLine()
    rows: list[dict[str, Any]] = []
    summaries: dict[str, dict[str, Any]] = {}
    elapsed: dict[str, float] = {}
    failed: list[dict[str, Any]] = []
    reports: list[ExecutionReport[dict[str, Any]]] = []
    note = note_to_stderr("bench", progress)
    for number, scenario in enumerate(_scenarios(args)):
        if number > 0 and options.results_path is not None:  # later scenarios: the same file
            options = dataclasses.replace(options, resume=True)
        started = time.perf_counter()
        label = scenario.name

        def show(done: int, total: int, label: str = label) -> None:
            progress.update(f"bench {label}: {bar(done, total)} trials", force=True)

        items = trial_items(scenario, args.trials, args.simulate)
        try:
            try:
                report = execute_trials(scenario, args.trials, args.jobs, args.simulate, show,
                                        options=options, note=note)  # fmt: skip
            finally:
                progress.close()
        except RunAborted as exc:  # the results file cannot be written: what finished, one line
            result = [o.result for o in exc.report.done]
            summaries[scenario.name] = summarize(result)  # type: ignore[arg-type]
            elapsed[scenario.name] = time.perf_counter() - started
            print(format_table(summaries, elapsed))
            print(f"{scenario.name}: {exc.report.summary()}")
            raise
        elapsed[scenario.name] = time.perf_counter() - started
        done: list[dict[str, Any]] = [o.result for o in report.done]  # type: ignore[misc]
        rows.extend(done)
        failed.extend(failed_tasks(report, items, describe_trial))
        summaries[scenario.name] = summarize(done, len(report.failed))
        reports.append(report)
    print(format_table(summaries, elapsed))
    print(
        f"(jobs = {args.jobs}, backend {args.backend}; wall times are per plan in one process, "
        "elapsed is for all trials)"
    )
    for name, report in zip(summaries, reports, strict=True):
        if report.failed or report.resumed or report.retried:
            print(f"{name}: {report.summary()}")
    for line in failure_lines(failed):
        print(line)
    if json_path is not None:
        data = {
            "paper": PAPER_RESULTS,
            "scenarios": {s.name: scenario_to_dict(s) for s in _scenarios(args)},
            "summaries": summaries,
            "elapsed_s": elapsed,
            "jobs": args.jobs,
            "backend": args.backend,
            "trials": rows,
            "failed_tasks": failed,
            "retried": sum(r.retried for r in reports),
            "retry_reasons": {f"{n}: {reason}": k for n, r in zip(summaries, reports, strict=True)
                              for reason, k in r.retry_reasons().items()},
        }
        with atomic_open(json_path) as handle:
            json.dump(data, handle, indent=1, allow_nan=True)
        print(f"trials written to {json_path}")
    if report_dir is not None and rows:
        from reorient.media.report import bench_report

        with atomic_folder(report_dir) as folder:  # complete, or not at all
            bench_report(rows, folder)
        print(f"report: {report_dir / 'index.html'}")
    return 1 if failed else 0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``reorient bench``."""
    parser = subparsers.add_parser(
        "bench",
        help="the paper's experiment: trials beside the paper's table",
        description="Trials of the paper's section V task with seeds 0..N-1; prints a table "
        "beside the paper's numbers (success rate, wall time, candidates, intermediate "
        "subgoals, direct connection). Exit 0 when every trial's task finished, 1 when some "
        "failed (named in the output and in --json), 2 on bad input or an I/O error (after "
        "the table of what finished).",
    )
    parser.add_argument("--trials", type=_args.trials, default=20,
                        help=_args.help_with("default 20", limits.TRIALS))
    parser.add_argument("--r-max", type=_args.r_max, default=0.03, metavar="M",
                        help=_args.help_with("default 0.03 m", limits.R_MAX))
    parser.add_argument(
        "--sampler", choices=ROTATION_METHODS, default=None,
        help="orientation sampler (default: the strategy's own)",
    )  # fmt: skip
    parser.add_argument("--strategy", choices=STRATEGY_NAMES, default="paper",
                        help="search strategy (default paper: the paper's Fig. 7)")  # fmt: skip
    parser.add_argument("--best-of", type=_args.positive_int, default=1, metavar="N",
                        help="keep the least-cost plan of N searches per trial")  # fmt: skip
    parser.add_argument("--cost", choices=COSTS, default="duration",
                        help="cost of --best-of and shortcutting (default duration)")  # fmt: skip
    parser.add_argument("--max-candidates", type=_args.max_candidates, default=2000, metavar="N",
                        help=_args.help_with("default 2000", limits.MAX_CANDIDATES))
    parser.add_argument(
        "--all-scenarios",
        action="store_true",
        help="run the paper's task, the paper's r_max = 0.005 m scenario and the haar sampler",
    )
    add_margin_arguments(parser, default=0.0)  # the paper's planner, as the table compares
    parser.add_argument("--jobs", type=_args.jobs, default=1,
                        help=_args.help_with("processes (default 1)", limits.JOBS))
    parser.add_argument("--simulate", action="store_true", help="execute found plans in MuJoCo")
    parser.add_argument("--json", type=Path, default=None, metavar="OUT.json")
    parser.add_argument("--report", type=Path, default=None, metavar="DIR")
    add_executor_arguments(parser)
    parser.set_defaults(func=run)
