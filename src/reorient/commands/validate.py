"""``reorient validate``: re-check a plan file against the model embedded in it."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from reorient.plans.plan_file import read_plan
from reorient.plans.validation import format_checks, validate_plan_file


def run(args: argparse.Namespace) -> int:
    """Print every check with its worst value; exit 0 only if all pass."""
    plan = read_plan(args.plan)
    results = validate_plan_file(plan)
    ok = all(r.passed for r in results)
    if args.json:
        checks = [
            {**r.__dict__, "limit": r.limit if math.isfinite(r.limit) else None}
            for r in results
        ]  # an unbounded check (the spin) has limit null: JSON has no infinity
        print(json.dumps({"valid": ok, "checks": checks}))
    else:
        print(format_checks(results))
        print(
            f"{args.plan}: {'VALID' if ok else 'INVALID'} "
            f"({sum(r.passed for r in results)}/{len(results)} checks passed)"
        )
    return 0 if ok else 1


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``reorient validate``."""
    parser = subparsers.add_parser(
        "validate",
        help="re-check a plan file against its embedded model",
        description="Re-check a plan independently of how it was made: poses and the "
        "object's motion differentiated from them, contacts on both surfaces and tangency, "
        "rolling (material points and arc lengths), force balance, friction cones, torques "
        "from MuJoCo's inverse dynamics and their limits, joint ranges, collisions (the rows "
        "of reorient.connect.checks.VALIDATION). Exit 0 when every check passes, 1 when one fails, "
        "2 on a bad file.",
    )
    parser.add_argument("plan", type=Path, help="plan file (reorient-plan v1 JSON)")
    parser.add_argument("--json", action="store_true", help="print the checks as JSON")
    parser.set_defaults(func=run)
