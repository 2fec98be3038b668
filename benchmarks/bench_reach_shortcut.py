"""Shortcutting and best-of on the paper's task: segments and costs before and after.

Usage::

    python benchmarks/bench_reach_shortcut.py [--seeds 20] [--strategy guided]
        [--max-candidates 1000] [--cost duration] [--jobs 2]

Plans the paper's section V task for seeds 0..N-1 with the strategy, shortcuts every found
plan (:func:`reorient.search.shortcut.shortcut_plan`), re-checks the shortcut plan with
``reorient validate``'s checks and prints, per seed and on average, the segments and the
torque cost before and after, and the time shortcutting took. A benchmark, not a test.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import numpy as np

from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import plan_from_dict, plan_to_dict
from reorient.plans.validation import validate_plan_file
from reorient.search.shortcut import COSTS, plan_costs, shortcut_plan
from reorient.search.strategies import default_sampler, plan
from reorient.search.subgoal_planner import STRATEGY_NAMES, PlannerParameters, paper_task
from reorient.studies.executor import run_tasks


class _Hand:
    hand: HandModel | None = None


def one(args: tuple[int, str, int, str]) -> dict[str, Any]:
    """Plan, shortcut and validate one seed."""
    seed, strategy, max_candidates, cost = args
    if _Hand.hand is None:
        _Hand.hand = HandModel.default()
    params = PlannerParameters(
        max_candidates=max_candidates, sampler=default_sampler(strategy), strategy=strategy
    )
    task = paper_task(_Hand.hand, parameters=params)
    found = plan(task, np.random.default_rng(seed), seed=seed)
    if not found.success:
        return {"seed": seed, "success": False}
    started = time.perf_counter()
    short = shortcut_plan(found, cost)
    elapsed = time.perf_counter() - started
    checks = validate_plan_file(plan_from_dict(plan_to_dict(short)))
    before, after = plan_costs(found), plan_costs(short)
    return {
        "seed": seed,
        "success": True,
        "segments_before": len(found.segments),
        "segments_after": len(short.segments),
        "torque_before": before["torque"],
        "torque_after": after["torque"],
        "shortcut_s": elapsed,
        "extra_calls": short.stats.connect_calls - found.stats.connect_calls,
        "valid": all(c.passed for c in checks),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--strategy", choices=STRATEGY_NAMES, default="guided")
    parser.add_argument("--max-candidates", type=int, default=1000)
    parser.add_argument("--cost", choices=COSTS, default="duration")
    parser.add_argument("--jobs", type=int, default=1)
    args = parser.parse_args()
    items = [(s, args.strategy, args.max_candidates, args.cost) for s in range(args.seeds)]
    rows = run_tasks(one, items, args.jobs)
    print(f"{'seed':>5}{'segments':>16}{'torque cost':>26}{'shortcut':>11}{'calls':>7}  valid")
    for r in rows:
        if not r["success"]:
            print(f"{r['seed']:>5}  not found")
            continue
        print(f"{r['seed']:>5}{r['segments_before']:>8} -> {r['segments_after']:<4}"
              f"{r['torque_before']:>12.4g} -> {r['torque_after']:<10.4g}"
              f"{r['shortcut_s']:>9.3f} s{r['extra_calls']:>7}  {r['valid']}")
    found = [r for r in rows if r["success"]]
    before = statistics.fmean(r["segments_before"] for r in found)
    after = statistics.fmean(r["segments_after"] for r in found)
    print(f"{len(found)}/{len(rows)} found; mean segments {before:.2f} -> {after:.2f} "
          f"({100 * (1 - after / before):.1f} % fewer); mean torque cost "
          f"{statistics.fmean(r['torque_before'] for r in found):.4g} -> "
          f"{statistics.fmean(r['torque_after'] for r in found):.4g}; median shortcut time "
          f"{statistics.median(r['shortcut_s'] for r in found):.3f} s; all valid: "
          f"{all(r['valid'] for r in found)}")


if __name__ == "__main__":
    main()
