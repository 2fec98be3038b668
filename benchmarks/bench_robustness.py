"""The robustness table of issue 13: the paper's task, seeds 0-19, 20 perturbed runs each.

``.venv/bin/python benchmarks/bench_robustness.py [--plans 20] [--trials 20] [--jobs 2]
[--out out/robustness]`` plans the paper's task for every seed without and with the default
friction margin, then runs ``reorient robustness``'s trials (mass +-20 %, friction -25 %,
radius +-1 mm, joint noise 0.002 rad, start error 1 mm) with ``ff+pd`` on both and with the
closed-loop ``ff+pd+object`` on the plans with margin, and prints the table. Heavy: about
1200 simulations of 5-6 s each.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from reorient.connect.local_planner import PLAN_FRICTION_MARGIN, ConnectSettings
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import write_plan
from reorient.search.subgoal_planner import PlannerParameters, generate_subgoal, paper_task
from reorient.studies.executor import run_tasks
from reorient.studies.robustness import (
    PerturbationBounds,
    format_summary,
    make_trials,
    plot_report,
    run_robustness,
    summarize,
)

BOUNDS = PerturbationBounds(
    mass=(-0.2, 0.2), friction=(-0.25, -0.25), size=(-0.001, 0.001), joint_noise=0.002,
    start_error=0.001,
)  # fmt: skip


def _plan(args: tuple[int, float, str]) -> str | None:
    seed, margin, path = args
    if Path(path).exists():  # planned by an earlier run (plans are deterministic)
        return path
    hand = HandModel.default()
    task = paper_task(hand, parameters=PlannerParameters(
        connect=ConnectSettings(friction_margin=margin)))  # fmt: skip
    plan = generate_subgoal(task, np.random.default_rng(seed), seed=seed)
    if not plan.success:
        return None
    write_plan(path, plan)
    return path


def main() -> None:
    """Plan, run, print."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--plans", type=int, default=20)
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--margin", type=float, default=PLAN_FRICTION_MARGIN)
    parser.add_argument("--out", type=Path, default=Path("out/robustness"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {}
    configs = ((args.margin, ("ff+pd+object",)), (0.0, ("ff+pd",)), (args.margin, ("ff+pd",)))
    for margin, controllers in configs:
        items = [(s, margin, str(args.out / f"plan_m{margin:g}_s{s}.json"))
                 for s in range(args.plans)]  # fmt: skip
        paths = [p for p in run_tasks(_plan, items, args.jobs) if p is not None]
        for controller in controllers:
            name = f"margin {margin:g}, {controller}"
            started = time.perf_counter()
            rows = run_robustness(
                make_trials(paths, BOUNDS, args.trials, args.seed, controller), args.jobs,
                lambda done, total: print(f"  {done}/{total}", file=sys.stderr, flush=True)
                if done % 10 == 0 else None,
            )  # fmt: skip
            summary = summarize(rows)
            summary["elapsed_s"] = time.perf_counter() - started
            summary["plans"] = len(paths)
            results[name] = {"summary": summary, "runs": rows}
            print(f"== {name}: {len(paths)} plans")
            print(format_summary(summary, BOUNDS, controller), flush=True)
            tag = f"m{margin:g}_{controller.replace('+', '_')}"
            plot_report(rows, args.out / f"robustness_{tag}.png", name)
    (args.out / "robustness.json").write_text(json.dumps(results))
    print("\n| | " + " | ".join(results) + " |")
    print("|---|" + "---|" * len(results))
    keys = (("runs", "runs", "{:d}"), ("within 0.1 rad", "success_rate_0.1rad", "{:.1%}"),
            ("within 0.4 rad", "success_rate_0.4rad", "{:.1%}"), ("dropped", "dropped", "{:d}"),
            ("median error [deg]", "median_error_deg", "{:.3f}"),
            ("worst error [deg]", "worst_error_deg", "{:.3f}"))  # fmt: skip
    for label, key, fmt in keys:
        cells = " | ".join(fmt.format(r["summary"][key]) for r in results.values())
        print(f"| {label} | {cells} |")


if __name__ == "__main__":
    main()
