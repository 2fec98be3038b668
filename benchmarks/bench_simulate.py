"""Simulate plans of the paper's task in MuJoCo's physics and print the measured numbers.

Usage::

    python benchmarks/bench_simulate.py [--seeds 0-19] [--controller ff+pd] [--plans a.json ...]

Without ``--plans`` it plans the paper's section V task for each seed (as ``reorient bench``
does, seeds 0..N-1), then simulates every plan that was found. Prints one row per plan and
the median / maximum over the plans; this is a benchmark, not a test.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from reorient import so3
from reorient.execution.simulation import CONTROLLERS, simulate_plan
from reorient.model.configuration import initial_configuration
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import PlanFile, read_plan, write_plan
from reorient.search.subgoal_planner import PlannerParameters, Task, generate_subgoal

PAPER_GOAL_AXIS = np.array([-0.5, 0.5, math.sqrt(0.5)])
PAPER_GOAL_ANGLE_DEG = 30.0


def _seeds(text: str) -> list[int]:
    if "-" in text:
        lo, hi = (int(x) for x in text.split("-"))
        return list(range(lo, hi + 1))
    return [int(x) for x in text.split(",")]


def plan_for_seed(seed: int, path: str) -> PlanFile | None:
    """Plan the paper's task with ``seed``; the plan read back from ``path``, or None."""
    hand = HandModel.default()
    start = initial_configuration(hand)
    R_goal = so3.equivalent_axis_matrix(PAPER_GOAL_AXIS, math.radians(PAPER_GOAL_ANGLE_DEG))
    task = Task(hand, start, R_goal, start.p_base_object.copy(), PlannerParameters())
    plan = generate_subgoal(task, np.random.default_rng(seed), seed=seed)
    if not plan.success:
        return None
    write_plan(path, plan)
    return read_plan(path)


def main() -> None:
    """Run the benchmark and print its table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--seeds", default="0-19", help="e.g. 0-19 or 0,2,5 (default 0-19)")
    parser.add_argument("--controller", choices=CONTROLLERS, default="ff+pd")
    parser.add_argument("--plans", nargs="*", default=None, help="plan files instead of seeds")
    parser.add_argument("--workdir", default="/tmp", help="where planned files are written")
    args = parser.parse_args()

    if args.plans:
        items = [(p, read_plan(p)) for p in args.plans]
    else:
        items = []
        for seed in _seeds(args.seeds):
            t0 = time.perf_counter()
            plan = plan_for_seed(seed, f"{args.workdir}/bench_sim_plan_{seed}.json")
            print(f"seed {seed}: {'planned' if plan else 'no plan'} in "
                  f"{time.perf_counter() - t0:.1f} s", flush=True)  # fmt: skip
            if plan is not None:
                items.append((f"seed {seed}", plan))

    header = (f"{'plan':>24s} {'segs':>4s} {'final deg':>9s} {'track deg':>9s} {'pos mm':>7s} "
              f"{'slip mm/s':>9s} {'pen um':>7s} {'mu use':>6s} {'lost':>5s} {'drop':>5s} "
              f"{'wall s':>6s}")  # fmt: skip
    print(header)
    finals, drops = [], 0
    for name, plan in items:
        r = simulate_plan(plan, args.controller)
        finals.append(r.final_orientation_error_deg)
        drops += int(r.dropped)
        print(f"{name:>24s} {int(plan.segment[-1]) + 1:4d} {r.final_orientation_error_deg:9.3f} "
              f"{r.max_tracking_error_deg:9.3f} {r.final_position_error_m * 1e3:7.3f} "
              f"{r.max_slip_speed_m_s * 1e3:9.2f} {r.max_penetration_m * 1e6:7.2f} "
              f"{r.max_friction_use:6.3f} "
              f"{str(r.contact_lost):>5s} {str(r.dropped):>5s} {r.wall_time_s:6.1f}",
              flush=True)  # fmt: skip
    if finals:
        print(
            f"{len(finals)} plans, controller {args.controller}: median final error "
            f"{statistics.median(finals):.3f} deg, max {max(finals):.3f} deg, dropped {drops}"
        )


if __name__ == "__main__":
    main()
