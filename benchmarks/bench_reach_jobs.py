"""Throughput of ``reorient reach`` on 1 and on J processes, side by side in one run.

Usage::

    python benchmarks/bench_reach_jobs.py [--axes 16] [--angles 30,45] [--seeds 1]
        [--strategy guided] [--max-candidates 2000] [--jobs 2] [--repeat 1]

Runs the same reach items (the same plans: results do not depend on the number of
processes, which is checked) with ``jobs = 1`` and with ``jobs = J``, alternately
``--repeat`` times, and prints plans per second of each and their ratio. The elapsed times
include starting the worker processes. A benchmark, not a test; on a shared machine the
ratio also measures the other load.
"""

from __future__ import annotations

import argparse
import time

from reorient.search.strategies import default_sampler
from reorient.studies.reach import make_items, run_reach


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--axes", type=int, default=16)
    parser.add_argument("--angles", default="30,45")
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--strategy", default="guided")
    parser.add_argument("--max-candidates", type=int, default=2000)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    angles = [float(a) for a in args.angles.split(",")]
    items = make_items(angles, args.axes, args.seeds, [args.strategy],
                       default_sampler(args.strategy), args.max_candidates)  # fmt: skip
    reference = None
    for k in range(args.repeat):
        rates = {}
        for jobs in (1, args.jobs):
            started = time.perf_counter()
            rows = run_reach(items, jobs)
            elapsed = time.perf_counter() - started
            rates[jobs] = len(rows) / elapsed
            key = [(r["success"], r["candidates"]) for r in rows]
            if reference is None:
                reference = key
            assert key == reference, "results depend on the number of processes"
            cpu = sum(r["cpu_time_s"] for r in rows)
            print(f"round {k}: jobs {jobs}: {len(rows)} plans in {elapsed:.1f} s, "
                  f"{rates[jobs]:.3f} plans/s; the searches' CPU time {cpu:.1f} s "
                  f"({cpu / elapsed / jobs:.0%} of {jobs} core{'s' if jobs > 1 else ''})",
                  flush=True)
        print(f"round {k}: throughput ratio jobs {args.jobs} / jobs 1 = "
              f"{rates[args.jobs] / rates[1]:.2f}", flush=True)


if __name__ == "__main__":
    main()
