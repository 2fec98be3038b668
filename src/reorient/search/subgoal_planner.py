"""GENERATE_SUBGOAL: the randomized tree of subgoals (paper IV-A, Fig. 7).

Step 1 tries CONNECT(C_init, goal) directly. Otherwise each iteration
(steps 2-6) picks an existing subgoal C_rand uniformly (RANDOM_SUBGOAL), draws a
candidate ``R_new = R_rand Delta_R`` with the chosen orientation sampler and, at the
same time, a positional candidate ``x_new`` uniform in the ball of radius r_max around
``x_rand`` (section V) (NEW_SUBGOAL). If CONNECT(C_rand, (R_new, x_new)) succeeds the
new configuration joins the tree (ADD_NEW_SUBGOAL) and CONNECT(C_new, goal) is tried;
success ends the search. The search also ends when the number of candidates reaches
the limit.

Each subgoal has one parent and any number of children, so the plan is the unique
chain of subgoals from C_init to the goal.

This module holds the paper's strategy (``strategy="paper"``) and the types every
strategy shares (:class:`Task`, :class:`Plan`, ...). Other strategies, and the dispatch by
name, are in :mod:`reorient.search.strategies`.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.connect.local_planner import ConnectResult, ConnectSettings, connect, warm_up
from reorient.errors import ReorientError
from reorient.model.configuration import Configuration
from reorient.model.hand_model import HandModel
from reorient.search.sampling import make_rotation_sampler, sample_ball

FloatArray = NDArray[np.float64]

#: The paper's goal (section V): 30 degrees about [-0.5, 0.5, sqrt(0.5)] from the initial grasp.
PAPER_GOAL_AXIS = (-0.5, 0.5, math.sqrt(0.5))
PAPER_GOAL_ANGLE = math.radians(30.0)

#: Default candidate limit (the paper does not give its own "upper limit of iteration").
DEFAULT_MAX_CANDIDATES = 2000

#: Search strategies: the paper's Fig. 7 and the goal-guided tree of
#: :mod:`reorient.search.strategies`.
STRATEGY_NAMES = ("paper", "guided")


@dataclass(frozen=True)
class PlannerParameters:
    """Parameters of GENERATE_SUBGOAL (defaults: the paper's section V task).

    Attributes:
        phi_max: largest rotation angle of a candidate relative to its parent [rad].
        r_max: radius of the positional search ball around the parent's position [m].
        segment_time: dT of every segment [s].
        max_candidates: the candidate limit (NEW_SUBGOAL draws).
        sampler: "paper" (Lambert axis, uniform angle) or "haar".
        workspace_radius: the object's centre must stay within this distance [m] of x_init.
        connect: CONNECT's settings (segment time and workspace are set from the above).
        strategy: the search strategy, one of :data:`STRATEGY_NAMES` ("paper": Fig. 7).
    """

    phi_max: float = math.radians(30.0)
    r_max: float = 0.03
    segment_time: float = 1.0
    max_candidates: int = DEFAULT_MAX_CANDIDATES
    sampler: str = "paper"
    workspace_radius: float = 0.06
    connect: ConnectSettings = field(default_factory=ConnectSettings)
    strategy: str = "paper"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.phi_max) and 0.0 <= self.phi_max <= math.pi):
            raise ReorientError(
                f"phi_max must be within [0, 180] degrees, got {self.phi_max!r} rad"
            )
        if not (math.isfinite(self.r_max) and self.r_max >= 0.0):
            raise ReorientError(f"r_max must be >= 0 m, got {self.r_max!r}")
        if not (math.isfinite(self.segment_time) and self.segment_time > 0.0):
            raise ReorientError(f"segment time must be > 0 s, got {self.segment_time!r}")
        if self.max_candidates < 1:
            raise ReorientError(f"max candidates must be >= 1, got {self.max_candidates}")
        make_rotation_sampler(self.sampler, self.phi_max)  # validates the name
        if self.strategy not in STRATEGY_NAMES:
            raise ReorientError(
                f"unknown strategy {self.strategy!r}; expected one of {', '.join(STRATEGY_NAMES)}"
            )


@dataclass(frozen=True)
class Task:
    """A re-orientation task: the model, C_init, the goal pose and the planner's parameters.

    Attributes:
        hand: the manipulation system.
        start: C_init.
        R_base_goal: shape (3, 3), R_goal.
        p_base_goal: shape (3,), x_goal [m].
        parameters: GENERATE_SUBGOAL's parameters.
    """

    hand: HandModel
    start: Configuration
    R_base_goal: FloatArray
    p_base_goal: FloatArray
    parameters: PlannerParameters = field(default_factory=PlannerParameters)

    def __post_init__(self) -> None:
        so3.validate_rotation(self.R_base_goal, "goal orientation R_goal")
        p = np.asarray(self.p_base_goal, dtype=np.float64)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ReorientError(f"goal position must be 3 finite numbers, got {self.p_base_goal!r}")


@dataclass(frozen=True)
class TreeNode:
    """A subgoal: its configuration, its parent's index (-1 for C_init) and the segment
    that reached it from the parent (None for C_init)."""

    parent: int
    config: Configuration
    segment: ConnectResult | None


@dataclass(frozen=True)
class PlanStats:
    """Counts of one search (the paper's section V quantities and more).

    Attributes:
        candidates: NEW_SUBGOAL draws (the paper's 111.4 on average).
        tree_nodes: nodes of the tree, C_init and (on success) the goal included.
        intermediate_subgoals: subgoals strictly between C_init and the goal on the plan
            (the paper's 4.5).
        connect_calls: CONNECT calls, the direct one included.
        failures: failed CONNECT calls by failure reason.
        direct_connection: whether step 1 succeeded.
        wall_time_s: wall-clock time of the search [s].
        goal_blockers: failed attempts at the goal itself by what stopped them (the failure
            reason and the joint or the geom pair, without the numbers), see
            :func:`blocker`.
        cost_before: the plan's costs as the search found it (see
            :func:`reorient.search.shortcut.plan_costs`); empty when not computed.
        cost_after: its costs after shortcutting; empty when not shortcut.
        searches: independent searches made (``--best-of``); this plan is the best.
        stages: the stage goals the search went through, the goal included (the guided
            strategy's, :func:`reorient.search.strategies.stage_goals`); 1 for one tree and for
            the paper's strategy.
        shortcut_time_s: wall-clock time of shortcutting and choosing the best [s] (not
            written to plan files, which differ only in wall_time_s).
    """

    candidates: int
    tree_nodes: int
    intermediate_subgoals: int
    connect_calls: int
    failures: dict[str, int]
    direct_connection: bool
    wall_time_s: float
    goal_blockers: dict[str, int] = field(default_factory=dict)
    cost_before: dict[str, float] = field(default_factory=dict)
    cost_after: dict[str, float] = field(default_factory=dict)
    searches: int = 1
    shortcut_time_s: float = 0.0
    stages: int = 1


@dataclass(frozen=True)
class Plan:
    """The result of GENERATE_SUBGOAL.

    Attributes:
        success: a chain from C_init to the goal was found.
        task: the task planned.
        tree: every node of the search tree (index 0 is C_init).
        chain: node indices of the plan, C_init first and the goal last (just [0] on failure).
        stats: the counts.
        seed: the seed the generator was made from, when known.
    """

    success: bool
    task: Task
    tree: tuple[TreeNode, ...]
    chain: tuple[int, ...]
    stats: PlanStats
    seed: int | None = None

    @property
    def segments(self) -> list[ConnectResult]:
        """The connection results along the chain, in order."""
        return [seg for i in self.chain[1:] if (seg := self.tree[i].segment) is not None]


ProgressCallback = Callable[[int, int, int], None]


def blocker(result: ConnectResult) -> str:
    """What stopped a failed CONNECT, without numbers: e.g. ``"joint range exceeded: f2_j3"``.

    The failure's detail names the joint (joint range) or the two geoms (collision); the
    other reasons are kept as they are.
    """
    failure = result.failure
    if failure is None:
        return ""
    reason = failure.reason.value
    words = failure.detail.split()
    if reason == "joint range exceeded" and len(words) >= 2:
        return f"{reason}: {words[1]}"
    if reason == "collision" and len(words) >= 3:
        return f"{reason}: {words[0]} / {words[2]}"
    return reason


def chain_to(tree: list[TreeNode] | tuple[TreeNode, ...], index: int) -> tuple[int, ...]:
    """Node indices from C_init (index 0) to ``index`` through the parents."""
    return _chain_to(list(tree), index)


def _chain_to(tree: list[TreeNode], index: int) -> tuple[int, ...]:
    chain = [index]
    while tree[chain[-1]].parent >= 0:
        chain.append(tree[chain[-1]].parent)
    return tuple(reversed(chain))


def generate_subgoal(
    task: Task,
    rng: np.random.Generator,
    progress: ProgressCallback | None = None,
    seed: int | None = None,
) -> Plan:
    """Run GENERATE_SUBGOAL (Fig. 7) on ``task`` with random numbers from ``rng``.

    Args:
        task: the task.
        rng: the only source of randomness; the same seed gives the same plan.
        progress: called as ``progress(candidates, tree_nodes, connect_calls)`` after
            every candidate.
        seed: recorded in the plan (informational).

    Returns:
        The plan (successful or not) with its statistics.

    Raises:
        ReorientError: the task asks for another strategy (use
            :func:`reorient.search.strategies.plan`).
    """
    params = task.parameters
    if params.strategy != "paper":
        raise ReorientError(
            f"generate_subgoal runs the paper's strategy, the task asks for "
            f"{params.strategy!r}: use reorient.search.strategies.plan"
        )
    settings = connect_settings(task)
    sampler = make_rotation_sampler(params.sampler, params.phi_max)
    hand = task.hand
    warm_up(hand, task.start)  # compilation is not the planner's time
    started = time.perf_counter()
    failures: Counter[str] = Counter()
    blockers: Counter[str] = Counter()
    tree: list[TreeNode] = [TreeNode(-1, task.start, None)]
    calls = 0

    def attempt(
        start: Configuration, R: FloatArray, x: FloatArray, to_goal: bool = False
    ) -> ConnectResult:
        nonlocal calls
        calls += 1
        result = connect(hand, start, R, x, settings)
        if result.failure is not None:
            failures[result.failure.reason.value] += 1
            if to_goal:
                blockers[blocker(result)] += 1
        return result

    def finish(success: bool, candidates: int, direct: bool) -> Plan:
        chain = _chain_to(tree, len(tree) - 1) if success else (0,)
        stats = PlanStats(
            candidates=candidates,
            tree_nodes=len(tree),
            intermediate_subgoals=max(len(chain) - 2, 0),
            connect_calls=calls,
            failures=dict(sorted(failures.items())),
            direct_connection=direct,
            wall_time_s=time.perf_counter() - started,
            goal_blockers=dict(sorted(blockers.items())),
        )
        return Plan(success, task, tuple(tree), chain, stats, seed)

    goal_R = np.asarray(task.R_base_goal, dtype=np.float64)
    goal_x = np.asarray(task.p_base_goal, dtype=np.float64)
    direct = attempt(task.start, goal_R, goal_x, to_goal=True)
    if direct.success and direct.end is not None:
        tree.append(TreeNode(0, direct.end, direct))
        return finish(True, 0, True)
    candidates = 0
    while candidates < params.max_candidates:
        index = int(rng.integers(len(tree)))
        rand = tree[index].config
        R_new = sampler.sample_around(rng, rand.R_base_object)
        x_new = sample_ball(rng, rand.p_base_object, params.r_max)
        candidates += 1
        result = attempt(rand, R_new, x_new)
        if result.success and result.end is not None:
            tree.append(TreeNode(index, result.end, result))
            to_goal = attempt(result.end, goal_R, goal_x, to_goal=True)
            if to_goal.success and to_goal.end is not None:
                tree.append(TreeNode(len(tree) - 1, to_goal.end, to_goal))
                if progress is not None:
                    progress(candidates, len(tree), calls)
                return finish(True, candidates, False)
        if progress is not None:
            progress(candidates, len(tree), calls)
    return finish(False, candidates, False)


def connect_settings(task: Task) -> ConnectSettings:
    """CONNECT's settings for ``task``: the planner's segment time, a workspace ball
    of ``workspace_radius`` around x_init."""
    params = task.parameters
    return replace(
        params.connect,
        segment_time=params.segment_time,
        workspace_center=(
            float(task.start.p_base_object[0]),
            float(task.start.p_base_object[1]),
            float(task.start.p_base_object[2]),
        ),
        workspace_radius=params.workspace_radius,
    )


def paper_task(
    hand: HandModel,
    goal_axis: tuple[float, float, float] | FloatArray = PAPER_GOAL_AXIS,
    goal_angle: float = PAPER_GOAL_ANGLE,
    parameters: PlannerParameters | None = None,
    p_base_goal: FloatArray | None = None,
) -> Task:
    """The paper's section V task on ``hand``: R_goal = exp(angle * axis) R_init, x_goal = x_init.

    Args:
        hand: the model; C_init is its initial grasp.
        goal_axis: equivalent axis of the goal rotation (any non-zero length).
        goal_angle: its angle [rad], within [0, pi].
        parameters: the planner's parameters (the paper's by default).
        p_base_goal: x_goal [m]; x_init by default.
    """
    from reorient.model.configuration import initial_configuration

    if not (math.isfinite(goal_angle) and 0.0 <= goal_angle <= math.pi):
        raise ReorientError(f"goal angle must be within [0, 180] degrees, got {goal_angle!r} rad")
    start = initial_configuration(hand)
    delta = so3.equivalent_axis_matrix(so3.unit_axis(goal_axis, "goal axis"), goal_angle)
    R_goal = start.R_base_object @ delta
    x_goal = start.p_base_object.copy() if p_base_goal is None else np.asarray(p_base_goal)
    return Task(hand, start, R_goal, x_goal, parameters or PlannerParameters())
