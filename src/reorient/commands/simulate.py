"""``reorient simulate``: execute a plan in MuJoCo's physics and measure how well it works.

``reorient simulate plan.json [--controller ff|pd|ff+pd] [--out sim.json]
[--tolerance-deg 2] [--hold-time S] [--json]``

Exit 0 when the run ends within ``--tolerance-deg`` of R_goal and the object was not
dropped, 1 when not, 2 on bad input (a missing, truncated or unsuccessful plan, an
unwritable ``--out``) with one line on stderr and no file written.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from reorient import limits
from reorient.atomic_io import atomic_open, check_writable
from reorient.commands import _args
from reorient.errors import ReorientError
from reorient.execution.simulation import (
    CONTROLLERS,
    DEFAULT_CONTROLLER,
    SimulationResult,
    simulate_plan,
)
from reorient.plans.plan_file import read_plan

DEFAULT_TOLERANCE_DEG = 2.0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``reorient simulate`` to the ``reorient`` parser."""
    parser = subparsers.add_parser(
        "simulate",
        help="execute a plan in MuJoCo's physics and measure the outcome",
        description="Run the plan's model in MuJoCo's simulator from the plan's initial "
        "state, with the planned torques as feedforward and/or joint PD tracking of the "
        "planned joint trajectory; report the final orientation and position errors, slip, "
        "penetration, contact loss and drops. Exit 0 when the final orientation error is "
        "within the tolerance and the object was not dropped, 1 when not, 2 on bad input.",
    )
    parser.add_argument("plan", type=Path, help="plan file (reorient-plan v1 JSON)")
    parser.add_argument(
        "--controller",
        choices=CONTROLLERS,
        default=DEFAULT_CONTROLLER,
        help="ff: planned torques only; pd: joint PD tracking only; ff+pd: both "
        f"(default {DEFAULT_CONTROLLER})",
    )
    parser.add_argument("--out", type=Path, default=None, help="write the results as JSON here")
    parser.add_argument(
        "--tolerance-deg",
        type=_args.tolerance_deg,
        default=DEFAULT_TOLERANCE_DEG,
        metavar="DEG",
        help=_args.help_with(f"largest final orientation error that counts as reached "
                             f"(default {DEFAULT_TOLERANCE_DEG:g})", limits.TOLERANCE_DEG),
    )
    parser.add_argument(
        "--hold-time",
        type=_args.hold_time,
        default=0.0,
        metavar="S",
        help=_args.help_with("keep holding the last sample this long after the plan ends "
                             "(default 0); plan duration + hold time at most "
                             f"{limits.SIMULATED_TIME.hi:g} s", limits.HOLD_TIME),
    )
    parser.add_argument("--json", action="store_true", help="print the result dict as JSON")
    parser.set_defaults(func=run)


def format_summary(result: SimulationResult, tolerance_deg: float) -> str:
    """A readable multi-line summary of a run."""
    ok = result.within(tolerance_deg)
    gaps = ", ".join(f"{g * 1e3:.1f}" for g in result.longest_contact_gap_s)
    lines = [
        f"controller {result.controller} (torque scale {result.torque_scale:g}), "
        f"{result.t[-1]:.2f} s simulated at {result.contact.timestep * 1e3:g} ms steps "
        f"in {result.wall_time_s:.1f} s",
        f"  final orientation error  {result.final_orientation_error_deg:9.3f} deg "
        f"(plan: {result.final_planned_orientation_error_deg:.3f} deg)",
        f"  final position error     {result.final_position_error_m * 1e3:9.3f} mm",
        f"  max tracking error       {result.max_tracking_error_deg:9.3f} deg, "
        f"{result.max_position_deviation_m * 1e3:.3f} mm",
        f"  max slip speed           {result.max_slip_speed_m_s * 1e3:9.3f} mm/s",
        f"  max penetration          {result.max_penetration_m * 1e6:9.3f} um",
        f"  max friction use         {result.max_friction_use:9.3f} "
        f"(plan: {result.planned_max_friction_use:.3f}; 1 = on the cone)",
        f"  longest contact gaps     {gaps} ms (per plate)",
        f"  contact lost {'yes' if result.contact_lost else 'no'}, "
        f"dropped {'yes' if result.dropped else 'no'}",
        f"{'REACHED' if ok else 'MISSED'}: final error "
        f"{result.final_orientation_error_deg:.3f} deg "
        f"{'<=' if result.final_orientation_error_deg <= tolerance_deg else '>'} "
        f"tolerance {tolerance_deg:g} deg" + ("; object dropped" if result.dropped else ""),
    ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Body of ``reorient simulate``; returns the exit code."""
    out = check_writable(args.out) if args.out is not None else None
    plan = read_plan(args.plan)
    duration = float(plan.t[-1] - plan.t[0]) + args.hold_time if plan.n_samples else 0.0
    if plan.n_samples and not limits.SIMULATED_TIME.contains(duration):
        raise ReorientError(
            f"the plan lasts {duration - args.hold_time:g} s and --hold-time adds "
            f"{args.hold_time:g} s; simulate runs {limits.SIMULATED_TIME.describe()}"
        )
    result = simulate_plan(plan, args.controller, hold_time=args.hold_time)
    data = result.to_dict()
    data["plan"] = str(args.plan)
    data["tolerance_deg"] = args.tolerance_deg
    data["reached"] = result.within(args.tolerance_deg)
    if out is not None:
        with atomic_open(out, "w") as handle:
            json.dump(data, handle, allow_nan=False)
            handle.write("\n")
    if args.json:
        print(json.dumps(data, allow_nan=False))
    else:
        print(format_summary(result, args.tolerance_deg))
    return 0 if result.within(args.tolerance_deg) else 1
