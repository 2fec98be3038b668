"""``reorient export``: a plan's trajectory resampled at a controller's rate, as CSV or NPZ.

``reorient export plan.json --out traj.csv|traj.npz [--rate 500] [--frame base|palm] [--json]``
``reorient export --check traj.csv plan.json [--json]``

The first form writes q, qd, qdd (the cubic Hermite interpolation ``reorient simulate``
tracks), torques, actuator controls, contact forces and points, and the object's pose, with a
header naming every column and its unit and the model's actuators with their control type.
The second compares such a file with the plan at the file's own times: exit 0 when they
match, 1 when not. Bad input (a missing or unsuccessful plan, ``--rate -1``, an unwritable
``--out``, an unknown extension) gives one line on stderr, exit 2 and no file.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from reorient.atomic_io import check_writable
from reorient.commands import _args
from reorient.errors import ReorientError
from reorient.media.export import (
    DEFAULT_RATE,
    EXTENSIONS,
    FRAMES,
    CheckResult,
    check_file,
    export_times,
    resample,
    write_trajectory,
)
from reorient.plans.plan_file import read_plan


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``reorient export`` to the ``reorient`` parser."""
    parser = subparsers.add_parser(
        "export",
        help="resample a plan's trajectory at a controller's rate (CSV/NPZ), or check a file",
        description="Write the plan's joint trajectory (q, qd, qdd, torques, actuator "
        "controls), contact forces and points and the object's pose at --rate samples per "
        "second, with a header naming every column and unit and the model's actuators and "
        "control type. With --check TRAJ PLAN, confirm that a file written so matches the "
        "plan at its samples (exit 0 match, 1 mismatch, 2 bad input).",
    )
    parser.add_argument("plan", type=Path, nargs="?", default=None,
                        help="plan file (reorient-plan v1 JSON)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=None,
                        help=f"output file, {' or '.join(EXTENSIONS)}")  # fmt: skip
    parser.add_argument("--rate", type=_args.positive_float, default=DEFAULT_RATE, metavar="HZ",
                        help=f"samples per second (default {DEFAULT_RATE:g})")  # fmt: skip
    parser.add_argument("--frame", choices=FRAMES, default="base",
                        help="frame of positions, forces and the object pose: base (MuJoCo's "
                        "world, default) or palm (the hand's palm body)")  # fmt: skip
    parser.add_argument("--check", nargs=2, type=Path, default=None,
                        metavar=("TRAJ", "PLAN"),
                        help="compare trajectory file TRAJ with plan file PLAN")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.set_defaults(func=run)


def format_check(result: CheckResult, traj: Path, plan: Path) -> str:
    """A readable summary of a check."""
    lines = [f"{traj} against {plan}: {result.samples} samples compared"]
    for g, w in result.worst.items():
        lines.append(f"  {g:12s} max difference {w:.3g} (tolerance {result.tolerance[g]:.3g})")
    lines += [f"  {p}" for p in result.problems]
    lines.append("MATCH" if result.ok else "MISMATCH")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Body of ``reorient export``; returns the exit code."""
    if args.check is not None:
        if args.plan is not None or args.out is not None:
            raise ReorientError("--check TRAJ PLAN takes no other plan or --out")
        traj_path, plan_path = args.check
        result = check_file(traj_path, read_plan(plan_path))
        if args.json:
            print(json.dumps(result.to_dict(), allow_nan=False))
        else:
            print(format_check(result, traj_path, plan_path))
        return 0 if result.ok else 1
    if args.plan is None or args.out is None:
        raise ReorientError("expected a plan file and --out (or --check TRAJ PLAN)")
    out = check_writable(args.out)
    if out.suffix.lower() not in EXTENSIONS:
        raise ReorientError(
            f"cannot tell the trajectory format of {str(out)!r}: expected one of "
            f"{', '.join(EXTENSIONS)} as its extension"
        )
    plan = read_plan(args.plan)
    traj = resample(plan, export_times(plan, args.rate), frame=args.frame)
    write_trajectory(out, traj, str(args.plan), args.rate)
    summary = {
        "out": str(out), "samples": int(traj.t.size), "rate_hz": args.rate,
        "frame": traj.frame, "frame_body": traj.frame_body,
        "duration_s": float(traj.t[-1] - traj.t[0]), "columns": len(traj.columns()),
        "actuators": [{"name": a.name, "joint": a.joint, "control": a.control}
                      for a in traj.actuators],
    }  # fmt: skip
    if args.json:
        print(json.dumps(summary, allow_nan=False))
    else:
        controls = sorted({a.control for a in traj.actuators})
        print(f"{summary['samples']} samples at {args.rate:g} Hz over "
              f"{summary['duration_s']:.3f} s, {summary['columns']} columns, frame "
              f"{traj.frame} ({traj.frame_body!r}); actuators: {len(traj.actuators)} "
              f"({', '.join(controls)} control)\n  written to {out}")  # fmt: skip
    return 0
