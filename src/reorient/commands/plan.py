"""``reorient plan``: plan a re-orientation (GENERATE_SUBGOAL) and write the plan file."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from reorient.atomic_io import check_writable
from reorient.commands import _args
from reorient.commands._progress import ProgressLine, with_compile_notice
from reorient.connect import PLAN_FRICTION_MARGIN, ConnectSettings, warm_up
from reorient.hand_model import HandModel
from reorient.plan_file import min_friction_margin, write_plan
from reorient.sampling import ROTATION_METHODS
from reorient.subgoal_planner import (
    DEFAULT_MAX_CANDIDATES,
    PAPER_GOAL_ANGLE,
    PAPER_GOAL_AXIS,
    Plan,
    PlannerParameters,
    generate_subgoal,
    paper_task,
)

EXIT_FOUND = 0
EXIT_NOT_FOUND = 1


def add_planner_arguments(parser: argparse.ArgumentParser) -> None:
    """The task and planner options shared by ``plan``, ``bench`` and ``run``."""
    parser.add_argument(
        "--goal-axis",
        nargs=3,
        type=_args.finite_float,
        metavar=("X", "Y", "Z"),
        default=list(PAPER_GOAL_AXIS),
        help="equivalent axis of the goal rotation (default: the paper's [-0.5, 0.5, sqrt(0.5)])",
    )
    parser.add_argument(
        "--goal-angle",
        type=_args.angle_deg,
        metavar="DEG",
        default=math.degrees(PAPER_GOAL_ANGLE),
        help="goal angle (default 30)",
    )
    parser.add_argument(
        "--phi-max",
        type=_args.angle_deg,
        metavar="DEG",
        default=30.0,
        help="largest candidate rotation per subgoal (default 30)",
    )
    parser.add_argument(
        "--r-max",
        type=_args.nonnegative_float,
        metavar="M",
        default=0.03,
        help="radius of the positional search ball (default 0.03 m)",
    )
    parser.add_argument(
        "--segment-time",
        type=_args.positive_float,
        metavar="S",
        default=1.0,
        help="duration dT of each segment (default 1 s)",
    )
    parser.add_argument(
        "--max-candidates",
        type=_args.positive_int,
        metavar="N",
        default=DEFAULT_MAX_CANDIDATES,
        help=f"candidate limit (default {DEFAULT_MAX_CANDIDATES})",
    )
    parser.add_argument(
        "--sampler",
        choices=ROTATION_METHODS,
        default="paper",
        help="orientation sampler (default: the paper's)",
    )
    parser.add_argument(
        "--model",
        type=Path,
        metavar="FILE.xml",
        default=None,
        help="MJCF model (default: the packaged model of the paper's hand)",
    )
    add_margin_arguments(parser)


def friction_margin(text: str) -> float:
    """argparse type of ``--friction-margin``: a number in [0, 1)."""
    value = _args.finite_float(text)
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"must be within [0, 1), got {text!r}")
    return value


def add_margin_arguments(parser: argparse.ArgumentParser) -> None:
    """``--friction-margin`` and ``--normal-force-ratio`` (``plan``, ``run``, ``bench``)."""
    parser.add_argument(
        "--friction-margin",
        type=friction_margin,
        metavar="S",
        default=PLAN_FRICTION_MARGIN,
        help="plan contact forces with |f_t| <= (1 - S) mu f_n; 0 is the paper's planner "
        f"(default {PLAN_FRICTION_MARGIN:g})",
    )
    parser.add_argument(
        "--normal-force-ratio",
        type=_args.nonnegative_float,
        metavar="R",
        default=0.0,
        help="least planned normal force of every finger, as a fraction of the object's "
        "weight (default 0: 0.1 N)",
    )


def connect_settings_from_args(args: argparse.Namespace) -> ConnectSettings:
    """CONNECT's settings with the margins of ``args`` (defaults when absent)."""
    return ConnectSettings(
        friction_margin=getattr(args, "friction_margin", PLAN_FRICTION_MARGIN),
        normal_force_ratio=getattr(args, "normal_force_ratio", 0.0),
    )


def load_model(path: Path | None) -> HandModel:
    """The model from ``--model`` or the packaged one."""
    return HandModel.default() if path is None else HandModel.from_xml_path(path)


def parameters_from_args(args: argparse.Namespace) -> PlannerParameters:
    """PlannerParameters from the shared options."""
    return PlannerParameters(
        phi_max=math.radians(args.phi_max),
        r_max=args.r_max,
        segment_time=args.segment_time,
        max_candidates=args.max_candidates,
        sampler=args.sampler,
        connect=connect_settings_from_args(args),
    )


def summary(plan: Plan, out: Path | None) -> str:
    """A readable summary of a search."""
    s = plan.stats
    lines = [
        f"plan {'FOUND' if plan.success else 'NOT FOUND'} (seed {plan.seed})",
        f"  candidates            {s.candidates} (limit {plan.task.parameters.max_candidates})",
        f"  intermediate subgoals {s.intermediate_subgoals}",
        f"  tree nodes            {s.tree_nodes}",
        f"  CONNECT calls         {s.connect_calls}",
        f"  direct connection     {'feasible' if s.direct_connection else 'infeasible'}",
        f"  wall time             {s.wall_time_s:.3f} s",
    ]
    settings = plan.task.parameters.connect
    if plan.success:
        lines.append(
            f"  friction margin       planned {settings.friction_margin:g}, smallest over the"
            f" plan {min_friction_margin(plan):.4f} (1 - |f_t| / (mu f_n))"
        )
    if s.failures:
        lines.append(
            "  failed CONNECTs       " + ", ".join(f"{k}: {v}" for k, v in s.failures.items())
        )
    if out is not None:
        lines.append(f"  written to            {out}")
    return "\n".join(lines)


def plan_once(args: argparse.Namespace, out: Path | None) -> Plan:
    """Plan the task described by ``args`` (and write it to ``out``)."""
    hand = load_model(args.model)
    task = paper_task(
        hand, np.asarray(args.goal_axis), math.radians(args.goal_angle), parameters_from_args(args)
    )
    with_compile_notice(lambda: warm_up(hand, task.start))
    progress = ProgressLine()
    limit = task.parameters.max_candidates

    def report(candidates: int, nodes: int, calls: int) -> None:
        progress.update(f"planning: candidate {candidates}/{limit}, tree {nodes}, CONNECT {calls}")

    try:
        plan = generate_subgoal(task, np.random.default_rng(args.seed), report, seed=args.seed)
    finally:
        progress.close()
    if out is not None:
        write_plan(out, plan)
    return plan


def run(args: argparse.Namespace) -> int:
    """Entry point of ``reorient plan``."""
    out = check_writable(args.out)
    plan = plan_once(args, out)
    if args.json:
        stats = plan.stats
        print(
            json.dumps(
                {
                    "success": plan.success,
                    "out": str(out),
                    "seed": plan.seed,
                    "stats": {**stats.__dict__, "min_friction_margin": min_friction_margin(plan)},
                    "friction_margin": plan.task.parameters.connect.friction_margin,
                }
            )
        )
    else:
        print(summary(plan, out))
    sys.stdout.flush()
    return EXIT_FOUND if plan.success else EXIT_NOT_FOUND


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``reorient plan``."""
    parser = subparsers.add_parser(
        "plan",
        help="plan a re-orientation and write the plan file",
        description="Plan the re-orientation of the grasped object (GENERATE_SUBGOAL, paper "
        "IV-A). Exit 0 with a plan, 1 when none was found within the candidate limit (the "
        "file is still written), 2 on bad input.",
    )
    parser.add_argument("--seed", type=_args.seed, default=0, help="random seed (default 0)")
    add_planner_arguments(parser)
    parser.add_argument(
        "--out", type=Path, default=Path("plan.json"), help="plan file (default plan.json)"
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.set_defaults(func=run)
