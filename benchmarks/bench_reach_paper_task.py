"""The paper's task with a search strategy: found, mean candidates, median CPU and wall time.

Usage::

    python benchmarks/bench_reach_paper_task.py [--seeds 100] [--strategy guided]
        [--max-candidates 1000] [--jobs 1]

Plans the paper's section V task (30 deg about [-0.5, 0.5, sqrt(0.5)]) for seeds 0..N-1 as
``reorient reach`` plans its goals (:func:`reorient.studies.reach.plan_reach_item`, which records
the process's CPU time of each search, less inflated than the wall time on a shared
machine) and prints the success rate, the mean and median candidates of the found plans
and the median CPU and wall time per plan. ``reorient bench`` prints the rest (validation,
shortcutting). A benchmark, not a test.
"""

from __future__ import annotations

import argparse
import math
import statistics

from reorient.search.strategies import default_sampler
from reorient.search.subgoal_planner import STRATEGY_NAMES
from reorient.studies.executor import run_tasks
from reorient.studies.reach import ReachItem, plan_reach_item

PAPER_AXIS = (-0.5, 0.5, math.sqrt(0.5))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument("--strategy", choices=STRATEGY_NAMES, default="guided")
    parser.add_argument("--max-candidates", type=int, default=1000)
    parser.add_argument("--jobs", type=int, default=1)
    args = parser.parse_args()
    sampler = default_sampler(args.strategy)
    items = [
        ReachItem(0, PAPER_AXIS, 30.0, seed, args.strategy, sampler, args.max_candidates)
        for seed in range(args.seeds)
    ]
    rows = run_tasks(plan_reach_item, items, args.jobs, None)
    found = [r for r in rows if r["success"]]
    print(f"strategy {args.strategy}, sampler {sampler}, limit {args.max_candidates}, "
          f"{len(rows)} seeds, jobs {args.jobs}")  # fmt: skip
    print(f"found                  {len(found)}/{len(rows)} = {100 * len(found) / len(rows):.1f} %")
    if found:
        candidates = [r["candidates"] for r in found]
        print(f"mean candidates        {statistics.fmean(candidates):.1f} (paper: 111.4)")
        print(f"median candidates      {statistics.median(candidates):.1f}")
    print(f"median CPU per plan    {statistics.median(r['cpu_time_s'] for r in rows):.3f} s")
    print(f"median wall per plan   {statistics.median(r['wall_time_s'] for r in rows):.3f} s")


if __name__ == "__main__":
    main()
