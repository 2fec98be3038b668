"""``reorient plan``: plan a re-orientation (GENERATE_SUBGOAL) and write the plan file."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from reorient import limits
from reorient.atomic_io import check_writable
from reorient.commands import _args
from reorient.commands._progress import ProgressLine, with_compile_notice
from reorient.connect.local_planner import PLAN_FRICTION_MARGIN, ConnectSettings, warm_up
from reorient.errors import ReorientError
from reorient.grasp.model_file import torque_limit_note
from reorient.model.hand_model import DEFAULT_NULLSPACE_GAIN, HandModel
from reorient.plans.plan_file import min_friction_margin, write_plan
from reorient.plans.plan_schema import check_model_values
from reorient.search.preflight import require_movable_start
from reorient.search.sampling import ROTATION_METHODS
from reorient.search.shortcut import COSTS
from reorient.search.strategies import DEFAULT_STRATEGY, GuidedSettings, best_of, default_sampler
from reorient.search.subgoal_planner import (
    DEFAULT_MAX_CANDIDATES,
    PAPER_GOAL_ANGLE,
    PAPER_GOAL_AXIS,
    STRATEGY_NAMES,
    Plan,
    PlannerParameters,
    connect_settings,
    paper_task,
)

EXIT_FOUND = 0
EXIT_NOT_FOUND = 1
#: Causes of failed goal attempts a NOT FOUND summary names, most frequent first.
SUMMARY_BLOCKERS = 3


def add_planner_arguments(parser: argparse.ArgumentParser) -> None:
    """The task and planner options shared by ``plan``, ``bench`` and ``run``."""
    parser.add_argument(
        "--goal-axis",
        nargs=3,
        type=_args.goal_axis_component,
        metavar=("X", "Y", "Z"),
        default=list(PAPER_GOAL_AXIS),
        help=_args.help_with("equivalent axis of the goal rotation, not all zero (default: the "
                             "paper's [-0.5, 0.5, sqrt(0.5)]); each component",
                             limits.GOAL_AXIS_COMPONENT),
    )
    parser.add_argument(
        "--goal-angle",
        type=_args.goal_angle_deg,
        metavar="DEG",
        default=math.degrees(PAPER_GOAL_ANGLE),
        help=_args.help_with("goal angle (default 30)", limits.GOAL_ANGLE_DEG),
    )
    parser.add_argument(
        "--phi-max",
        type=_args.phi_max_deg,
        metavar="DEG",
        default=30.0,
        help=_args.help_with("largest candidate rotation per subgoal (default 30)",
                             limits.PHI_MAX_DEG),
    )
    parser.add_argument(
        "--r-max",
        type=_args.r_max,
        metavar="M",
        default=0.03,
        help=_args.help_with("radius of the positional search ball (default 0.03 m)",
                             limits.R_MAX),
    )
    parser.add_argument(
        "--segment-time",
        type=_args.segment_time,
        metavar="S",
        default=1.0,
        help=_args.help_with("duration dT of each segment (default 1 s)", limits.SEGMENT_TIME),
    )
    parser.add_argument(
        "--max-candidates",
        type=_args.max_candidates,
        metavar="N",
        default=DEFAULT_MAX_CANDIDATES,
        help=_args.help_with(f"candidate limit (default {DEFAULT_MAX_CANDIDATES})",
                             limits.MAX_CANDIDATES),
    )
    parser.add_argument(
        "--sampler",
        choices=ROTATION_METHODS,
        default=None,
        help="orientation sampler (default: the strategy's own: paper for --strategy paper, "
        "haar for guided)",
    )
    add_strategy_arguments(parser, DEFAULT_STRATEGY)
    parser.add_argument(
        "--model",
        type=Path,
        metavar="FILE.xml",
        default=None,
        help="MJCF model; includes, meshdir and meshes resolve, and the plan file embeds "
        "what the model needs (default: the packaged model of the paper's hand)",
    )
    parser.add_argument(
        "--object",
        default=None,
        metavar="BODY",
        help="the object's body (default: the one body with a free joint)",
    )
    parser.add_argument(
        "--contacts",
        type=_contact_list,
        default=None,
        metavar="G1,G2,...",
        help="contact geoms, one per finger; a body stands for its fingertip (its only "
        "colliding geom, else the one named *tip*, else the one farthest from its last joint); "
        "default: the model's custom text 'reorient:contacts', else the geoms touching the "
        "object",
    )
    parser.add_argument(
        "--torque-limit",
        type=_args.positive_float,
        default=None,
        metavar="N_M",
        help="torque limit [N m] for joints whose model gives none (no forcerange); default: "
        "the limit a grasp file records (reorient grasp --torque-limit)",
    )
    parser.add_argument(
        "--keyframe",
        default=None,
        metavar="NAME",
        help="keyframe holding the initial grasp (default: 'init' if present, else qpos0)",
    )
    parser.add_argument(
        "--nullspace-gain",
        type=_args.bounded(limits.NULLSPACE_GAIN),
        default=None,
        metavar="K",
        help="gain of the joint-limit avoiding null-space motion of a redundant hand "
        f"(more joints than contact constraints), {limits.NULLSPACE_GAIN.describe()} "
        f"(default {DEFAULT_NULLSPACE_GAIN:g}; 0: the paper's pseudo-inverse solution; "
        "a hand without a null space, like the paper's, is unaffected)",
    )


def add_strategy_arguments(parser: argparse.ArgumentParser, default: str) -> None:
    """``--strategy``, ``--best-of``, ``--cost`` and ``--no-shortcut``."""
    parser.add_argument(
        "--strategy",
        choices=STRATEGY_NAMES,
        default=default,
        help=f"search strategy (default {default}; paper: the paper's Fig. 7 exactly)",
    )
    parser.add_argument(
        "--best-of",
        type=_args.positive_int,
        default=1,
        metavar="N",
        help="run N independent searches and keep the plan of least --cost (default 1)",
    )
    parser.add_argument(
        "--cost",
        choices=COSTS,
        default="duration",
        help="cost of --best-of and shortcutting: duration, torque (integral of the squared "
        "torques) or subgoals (default duration)",
    )
    parser.add_argument(
        "--stage-angle",
        type=_args.stage_angle,
        default=None,
        metavar="DEG",
        help="guided strategy: largest step between its stage goals on the way to the goal "
        "(default 10; inf: one tree for the whole goal; 5 finds more goals beyond 60 deg)",
    )
    parser.add_argument(
        "--no-shortcut",
        action="store_true",
        help="keep the plan as found (by default found plans are shortcut, except for "
        "--strategy paper with --best-of 1, which gives the paper's plan)",
    )
    add_margin_arguments(parser)


def friction_margin(text: str) -> float:
    """argparse type of ``--friction-margin``: a number in [0, 1)."""
    value = _args.finite_float(text)
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"must be within [0, 1), got {text!r}")
    return value


def add_margin_arguments(
    parser: argparse.ArgumentParser, default: float = PLAN_FRICTION_MARGIN
) -> None:
    """``--friction-margin`` and ``--normal-force-ratio`` (``plan``, ``run``, ``bench``).

    ``bench`` reproduces the paper and defaults to 0 (its planner); ``plan`` and ``run``
    default to :data:`reorient.connect.local_planner.PLAN_FRICTION_MARGIN`.
    """
    parser.add_argument(
        "--friction-margin",
        type=friction_margin,
        metavar="S",
        default=default,
        help="plan contact forces with |f_t| <= (1 - S) mu f_n; 0 is the paper's planner "
        f"(default {default:g})",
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


def guided_settings_from_args(args: argparse.Namespace) -> GuidedSettings | None:
    """The guided strategy's settings of ``--stage-angle`` (None: its defaults)."""
    value = getattr(args, "stage_angle", None)
    if value is None:
        return None
    if args.strategy != "guided":
        raise ReorientError(f"--stage-angle is a setting of --strategy guided, not {args.strategy}")
    return GuidedSettings(stage_angle=math.radians(value))


def wants_shortcut(args: argparse.Namespace) -> bool:
    """Whether found plans are shortcut: not with --no-shortcut, nor for the paper's plain
    strategy (--strategy paper --best-of 1)."""
    if args.no_shortcut:
        return False
    return not (args.strategy == "paper" and args.best_of == 1)


def _contact_list(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"expected geom names separated by commas, got {text!r}")
    return names


def load_model(path: Path | None, args: argparse.Namespace | None = None) -> HandModel:
    """The model from ``--model`` (with ``--object``, ``--contacts``, ``--torque-limit``,
    ``--keyframe``, ``--nullspace-gain``) or the packaged one."""
    options = {
        key: value
        for key, value in (
            ("object_body", getattr(args, "object", None)),
            ("contacts", getattr(args, "contacts", None)),
            ("torque_limit", getattr(args, "torque_limit", None)),
            ("keyframe", getattr(args, "keyframe", None)),
            ("nullspace_gain", getattr(args, "nullspace_gain", None)),
        )
        if value is not None
    }
    if path is None:
        if not options:
            return HandModel.default()
        hand = HandModel.default()
        return HandModel.from_xml_string(hand.xml, hand.source, **options)
    hand = HandModel.from_xml_path(path, **options)
    check_model_values(hand.model, f"file {path}")  # no NaN gravity etc. before planning
    return hand


def parameters_from_args(args: argparse.Namespace) -> PlannerParameters:
    """PlannerParameters from the shared options."""
    return PlannerParameters(
        phi_max=math.radians(args.phi_max),
        r_max=args.r_max,
        segment_time=args.segment_time,
        max_candidates=args.max_candidates,
        sampler=args.sampler or default_sampler(args.strategy),
        strategy=args.strategy,
        connect=connect_settings_from_args(args),
    )


def summary(plan: Plan, out: Path | None) -> str:
    """A readable summary of a search."""
    s = plan.stats
    hand = plan.task.hand
    lines = [
        f"plan {'FOUND' if plan.success else 'NOT FOUND'} (seed {plan.seed})",
        f"  candidates            {s.candidates} (limit {plan.task.parameters.max_candidates})",
        f"  intermediate subgoals {s.intermediate_subgoals}",
        f"  tree nodes            {s.tree_nodes}",
        f"  CONNECT calls         {s.connect_calls}",
        f"  direct connection     {'feasible' if s.direct_connection else 'infeasible'}",
        f"  wall time             {s.wall_time_s:.3f} s",
        f"  strategy              {plan.task.parameters.strategy} "
        f"(sampler {plan.task.parameters.sampler})",
        f"  contacts              {hand.description.contacts_line()}",
        f"  torque limits         {torque_limit_note(hand.model, hand.description)}",
    ]
    if s.searches > 1:
        lines.append(f"  searches (best of)    {s.searches}")
    if s.stages > 1:
        lines.append(f"  stage goals           {s.stages} (the goal included)")
    if s.cost_before and s.cost_after:
        for key in s.cost_before:
            lines.append(
                f"  cost {key:<16} {s.cost_before[key]:.4g} found, {s.cost_after[key]:.4g} "
                "after shortcutting"
            )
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
    if not plan.success and s.goal_blockers:
        lines.append(f"  goal blocked by       {goal_blockers(s.goal_blockers)}")
    if out is not None:
        lines.append(f"  written to            {out}")
    return "\n".join(lines)


def goal_blockers(counts: dict[str, int], top: int = SUMMARY_BLOCKERS) -> str:
    """The most frequent causes of failed goal attempts (``PlanStats.goal_blockers``), e.g.
    ``collision: f0_link2 / object (12 of 20 failed goal attempts), joint range exceeded:
    f2_j3 (8)``; ties in the order of the names."""
    ranked = sorted(counts.items(), key=lambda item: (-item[1], item[0]))
    total = sum(counts.values())
    parts = [f"{cause} ({n})" for cause, n in ranked[:top]]
    if parts:
        parts[0] = f"{ranked[0][0]} ({ranked[0][1]} of {total} failed goal attempts)"
    if len(ranked) > top:
        parts.append(f"... ({len(ranked)} causes in all)")
    return ", ".join(parts)


def plan_once(args: argparse.Namespace, out: Path | None) -> Plan:
    """Plan the task described by ``args`` (and write it to ``out``)."""
    guided = guided_settings_from_args(args)
    hand = load_model(args.model, args)
    task = paper_task(
        hand, np.asarray(args.goal_axis), math.radians(args.goal_angle), parameters_from_args(args)
    )
    # A pair that stops every motion from C_init fails here, in milliseconds, not after the
    # whole candidate limit of CONNECTs failing "collision" (issue 22).
    require_movable_start(hand, task.start, connect_settings(task).collision_margin)
    with_compile_notice(lambda: warm_up(hand, task.start))
    progress = ProgressLine()
    limit = task.parameters.max_candidates

    def report(candidates: int, nodes: int, calls: int) -> None:
        progress.update(f"planning: candidate {candidates}/{limit}, tree {nodes}, CONNECT {calls}")

    try:
        rng = np.random.default_rng(args.seed)
        plan = best_of(task, rng, args.best_of, args.cost, wants_shortcut(args), report,
                       seed=args.seed, guided=guided)  # fmt: skip
    finally:
        progress.close()
    if out is not None:
        write_plan(out, plan, timing=not getattr(args, "no_timing", False))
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
    parser.add_argument("--seed", type=_args.seed, default=0,
                        help=_args.help_with("random seed (default 0)", limits.SEED))
    add_planner_arguments(parser)
    parser.add_argument(
        "--out", type=Path, default=Path("plan.json"), help="plan file (default plan.json)"
    )
    parser.add_argument(
        "--no-timing",
        action="store_true",
        help="write stats.wall_time_s as null, so that the same seed gives the same file "
        "byte for byte",
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.set_defaults(func=run)
