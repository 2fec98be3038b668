"""Throughput of the executor's backends on the paper's task, side by side in one run.

    .venv/bin/python benchmarks/bench_ray.py [--plans 40] [--json OUT.json]

Plans the paper's section V task with seeds 0..N-1 (the ``bench`` trial: GENERATE_SUBGOAL,
then ``validate``'s checks) four ways: Ray with 1 and with 2 workers on one local Ray
instance started with 2 CPUs, then local processes with ``--jobs`` 1 and 2. Prints, per way,
the elapsed time, the start-up (Ray's start, workers ready), the throughput in plans per
second, the speed-up over one worker of the same backend, and checks that every way found
the same plans (counts compared; times differ), and how busy the workers were.
This is not a test: it prints numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

from reorient.connect.local_planner import warm_up
from reorient.model.configuration import initial_configuration
from reorient.model.hand_model import HandModel
from reorient.studies.bench import SCENARIOS, TrialTask, trial_items
from reorient.studies.executor import ExecutionReport, ExecutorOptions, execute


def _counts(report: ExecutionReport[Any]) -> list[Any]:
    rows = [o.result for o in report.outcomes]
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plans", type=int, default=40)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    hand = HandModel.default()
    warm_up(hand, initial_configuration(hand))  # compile (or load) the kernels first
    items = trial_items(SCENARIOS["paper"], args.plans, False)
    t0 = time.perf_counter()
    ray.init(num_cpus=2, include_dashboard=False)
    ray_init_s = time.perf_counter() - t0
    rows: list[dict[str, Any]] = []
    reports: dict[str, ExecutionReport[Any]] = {}
    try:
        for backend, jobs in (("ray", 1), ("ray", 2), ("local", 1), ("local", 2)):
            name = f"{backend} x{jobs}"
            report = execute(TrialTask(), items, jobs, options=ExecutorOptions(backend=backend))
            assert not report.failed, report.failed[0].error
            reports[name] = report
            work_s = report.elapsed_s - report.startup_s
            rows.append({
                "way": name, "backend": backend, "workers": jobs, "plans": len(items),
                "elapsed_s": report.elapsed_s, "startup_s": report.startup_s,
                "throughput_plans_per_s": len(items) / work_s,
                "throughput_with_startup_plans_per_s": len(items) / report.elapsed_s,
                "sum_plan_wall_time_s": sum(o.result["wall_time_s"] for o in report.outcomes),
            })  # fmt: skip
            rows[-1]["busy"] = rows[-1]["sum_plan_wall_time_s"] / (jobs * work_s)
            print(f"{name}: {report.summary()}", flush=True)
    finally:
        ray.shutdown()
    base = {r["backend"]: r["throughput_plans_per_s"] for r in rows if r["workers"] == 1}
    for r in rows:
        r["speedup_over_1_worker"] = r["throughput_plans_per_s"] / base[r["backend"]]
    same = all(_counts(rep) == _counts(reports["local x1"]) for rep in reports.values())
    found = sum(1 for o in reports["local x1"].outcomes if o.result["success"])
    print()
    print(f"{args.plans} plans of the paper's task (seeds 0-{args.plans - 1}); {found} found; "
          f"same plans on every way: {'yes' if same else 'NO'}")  # fmt: skip
    print(f"ray.init(num_cpus=2): {ray_init_s:.2f} s")
    head = (f"{'way':10}{'elapsed':>10}{'start-up':>10}{'plans/s':>10}{'speed-up':>10}"
            f"{'sum of plan times':>19}{'busy':>7}")  # fmt: skip
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['way']:10}{r['elapsed_s']:>8.1f} s{r['startup_s']:>8.2f} s"
              f"{r['throughput_plans_per_s']:>10.2f}{r['speedup_over_1_worker']:>9.2f}x"
              f"{r['sum_plan_wall_time_s']:>17.1f} s{100 * r['busy']:>6.0f}%")  # fmt: skip
    print("plans/s excludes the start-up; speed-up is over 1 worker of the same backend;")
    print("busy: the share of the workers' time spent inside GENERATE_SUBGOAL (sum of plan")
    print("times over workers x elapsed); the rest is validating found plans, dispatch, model")
    print("set-up and the last plans' tail. On a machine shared with other work a plan itself")
    print("takes longer with 2 workers: compare the sums of plan times.")
    if args.json:
        args.json.write_text(json.dumps({"ray_init_s": ray_init_s, "same_plans": same,
                                         "rows": rows}, indent=1))  # fmt: skip


if __name__ == "__main__":
    main()
