"""CPU time of the paper's planner on the paper's task, seeds 0-5, for comparing versions.

    .venv/bin/python benchmarks/bench_paper_speed.py [--repeats 2] [--no-between-samples]
    PYTHONPATH=/path/to/old/checkout/src .venv/bin/python benchmarks/bench_paper_speed.py

Plans the paper's task (strategy ``paper``, its sampler, the paper's parameters) for seeds
0-5 ``--repeats`` times in one process after compiling the kernels, and prints each seed's
smallest CPU time (``time.process_time``: the least disturbed by other work on a shared
machine), the candidates (which must not change between versions: the plans are the same
bit for bit) and the total. ``--no-between-samples`` turns off the checks between samples
and the strict step check of issue 13 (the plans stay the same), to separate their cost
from the rest. Run two versions alternately, several times, to compare them; the numbers
are this machine's, not assertions.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import fields

import numpy as np

from reorient.connect.local_planner import ConnectSettings, warm_up
from reorient.model.configuration import initial_configuration
from reorient.model.hand_model import HandModel
from reorient.search.subgoal_planner import PlannerParameters, generate_subgoal, paper_task

SEEDS = range(6)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--no-between-samples", action="store_true")
    parser.add_argument("--json", action="store_true", help="print one JSON line instead")
    args = parser.parse_args()
    hand = HandModel.default()
    warm_up(hand, initial_configuration(hand))
    settings = ConnectSettings()
    if args.no_between_samples:
        names = {f.name for f in fields(ConnectSettings)}
        off = {k: False for k in ("between_samples", "strict_steps") if k in names}
        settings = ConnectSettings(**off)  # type: ignore[arg-type]
    parameters = PlannerParameters(connect=settings)
    best: dict[int, float] = {}
    candidates: dict[int, int] = {}
    for _ in range(args.repeats):
        for seed in SEEDS:
            task = paper_task(hand, parameters=parameters)
            started = time.process_time()
            plan = generate_subgoal(task, np.random.default_rng(seed), seed=seed)
            spent = time.process_time() - started
            best[seed] = min(best.get(seed, spent), spent)
            candidates[seed] = plan.stats.candidates
    total = sum(best.values())
    if args.json:
        print(json.dumps({"cpu_s": best, "candidates": candidates, "total_cpu_s": total}))
        return
    print(f"paper's task, strategy paper, best of {args.repeats} "
          f"({'without' if args.no_between_samples else 'with'} the between-sample checks)")
    print(f"{'seed':>4}{'candidates':>12}{'CPU s':>9}")
    for seed in SEEDS:
        print(f"{seed:>4}{candidates[seed]:>12}{best[seed]:>9.3f}")
    print(f"{'all':>4}{sum(candidates.values()):>12}{total:>9.3f}")


if __name__ == "__main__":
    main()
