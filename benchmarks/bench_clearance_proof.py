"""The clearance proof (reorient.connect.clearance) against dense sampling, over many random steps.

Run: ``.venv/bin/python benchmarks/bench_clearance_proof.py [--intervals 10000] [--seed 0]
[--json] [--clearance-from FILE]``

Random hands (chains of hinge and slide joints with random refs, ranges and anchors, held
joints, geoms of every type on or off their joints, a free, fixed or attached object; see
``random_proof_case`` in tests/connect/test_clearance.py), 10 random Hermite steps each. Each half
of
a step is proven as CONNECT proves it (``between_samples``: swept spheres, then the exact
distance at the half's nearer end), then every pair it clears is sampled densely with
``mj_geomDistance`` (spaced so that no point moves more than ``MISS_TOL`` to its nearest
sample). Prints the pairs checked (per half step), the violations (a cleared pair sampled
closer than the margin; must be 0: the exit status is 1 otherwise), and what the proof saves:
the fractions of pairs cleared by the swept spheres and by the exact distance, and of steps
with every pair cleared (no sub-sample at all).

``--clearance-from FILE`` proves with another version of the module, e.g. the one before
issue 22's fix::

    git show 7924744~1:src/reorient/connect/clearance.py > /tmp/clearance_old.py
    .venv/bin/python benchmarks/bench_clearance_proof.py --clearance-from /tmp/clearance_old.py
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path
from types import ModuleType

import numpy as np

sys.path[:0] = [str(Path(__file__).resolve().parents[1] / "tests" / d) for d in ("", "connect")]
from test_clearance import DIST_TOL, MISS_TOL, compare_with_sampling  # noqa: E402

from reorient import clearance  # noqa: E402


def load_module(path: str) -> ModuleType:
    """The clearance module of ``path`` (another version of reorient.connect.clearance), imported
    under the file's stem (numba's cache of its compiled functions finds it by that name)."""
    name = Path(path).stem
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"--clearance-from {path}: not a Python file")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--intervals", type=int, default=10000, help="random steps (10000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the cases and steps (0)")
    parser.add_argument("--json", action="store_true", help="print the totals as JSON")
    parser.add_argument("--clearance-from", metavar="FILE",
                        help="prove with this version of reorient/clearance.py")  # fmt: skip
    args = parser.parse_args()
    if args.intervals < 1:
        raise SystemExit(f"--intervals must be >= 1, got {args.intervals}")
    module = load_module(args.clearance_from) if args.clearance_from else clearance
    compare_with_sampling(10, np.random.default_rng(args.seed + 1), module)  # compile
    t0 = time.perf_counter()
    totals = compare_with_sampling(args.intervals, np.random.default_rng(args.seed), module)
    elapsed = time.perf_counter() - t0
    result = {
        "module": args.clearance_from or "reorient.connect.clearance",
        "seed": args.seed,
        "intervals": totals.intervals,
        "pairs_checked": totals.pairs,
        "violations": totals.violations,
        "deepest_violation_m": totals.deepest if totals.violations else None,
        "cleared_by_swept_spheres": totals.by_swept / totals.pairs,
        "cleared_by_exact_distance": totals.by_distance / totals.pairs,
        "intervals_all_cleared": totals.all_cleared / totals.intervals,
        "samples": totals.samples,
        "miss_tolerance_m": MISS_TOL,
        "distance_tolerance_m": DIST_TOL,
        "seconds": elapsed,
    }
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(f"clearance proof vs dense sampling ({result['module']}, seed {args.seed})")
        by_distance = result["cleared_by_exact_distance"]
        rows = [
            ("intervals (random Hermite steps)", f"{totals.intervals}"),
            ("pairs checked (per half step)", f"{totals.pairs}"),
            ("violations (cleared, sampled below margin)", f"{totals.violations}"),
        ]
        if totals.violations:
            rows.append(("deepest violation below the margin", f"{-1e3 * totals.deepest:.3f} mm"))
        rows += [
            ("pairs cleared by swept spheres", f"{100 * result['cleared_by_swept_spheres']:.1f} %"),
            ("pairs cleared by exact distance", f"{100 * by_distance:.1f} %"),
            ("steps with every pair cleared", f"{100 * result['intervals_all_cleared']:.1f} %"),
            ("instants sampled", f"{totals.samples}"),
            ("sampling misses nothing deeper than", f"{1e3 * (MISS_TOL + DIST_TOL):.4f} mm"),
            ("time", f"{elapsed:.1f} s"),
        ]
        for name, value in rows:
            print(f"  {name:44} {value:>12}")
    sys.exit(1 if totals.violations else 0)


if __name__ == "__main__":
    main()
