"""``reorient view``: replay a plan in MuJoCo's interactive viewer.

``reorient view plan.json [--sim [CONTROLLER]] [--speed 1.0]``

Opens ``mujoco.viewer.launch_passive`` and plays the plan (or, with ``--sim``, its execution
in MuJoCo's physics) at real time; space pauses, the arrow keys scrub, Home/End jump, -/=
change the speed. Exit 0 when the window is closed; where no display exists, one line on
stderr saying so and exit 2 (as for any bad input).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from reorient.commands import _args
from reorient.execution.simulation import CONTROLLERS, DEFAULT_CONTROLLER
from reorient.media.viewer import KEYS_HELP, view_plan
from reorient.plans.plan_file import read_plan


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``reorient view`` to the ``reorient`` parser."""
    parser = subparsers.add_parser(
        "view",
        help="replay a plan in MuJoCo's interactive viewer",
        description="Replay the plan (or its execution in MuJoCo's physics) in MuJoCo's "
        f"viewer at real time. Keys: {KEYS_HELP}. Needs a display; without one, exit 2.",
    )
    parser.add_argument("plan", type=Path, help="plan file (reorient-plan v1 JSON)")
    parser.add_argument("--sim", nargs="?", const=DEFAULT_CONTROLLER, default=None,
                        choices=CONTROLLERS, metavar="CONTROLLER",
                        help="show the execution in MuJoCo's physics with this controller "
                        f"(default {DEFAULT_CONTROLLER})")  # fmt: skip
    parser.add_argument("--speed", type=_args.positive_float, default=1.0,
                        help="plan seconds per second (default 1)")  # fmt: skip
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Body of ``reorient view``; returns the exit code."""
    plan = read_plan(args.plan)
    view_plan(plan, simulation=args.sim, speed=args.speed)
    return 0
