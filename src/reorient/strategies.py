"""Search strategies of the subgoal tree, chosen by name, and the best of several searches.

``plan(task, rng)`` runs the strategy named by ``task.parameters.strategy``:

- ``"paper"``: GENERATE_SUBGOAL exactly as the paper's Fig. 7
  (:func:`reorient.subgoal_planner.generate_subgoal`), bit for bit.
- ``"guided"``: the same tree of rest-to-rest CONNECT segments, grown with three additions
  from sampling-based planning under differential constraints (each measured with
  ``reorient reach``, see the README):

  1. *Goal bias* (RRT's goal bias). A fraction ``goal_bias`` of the candidates draws a
     target pose near the goal (orientation Haar-uniform within ``goal_spread`` of
     R_goal, position uniform within ``r_max`` of x_goal), picks the tree node nearest to
     that target in the metric ``angle + (phi_max / r_max) * distance`` and steers from it
     towards the target by at most phi_max and r_max. The other candidates are the
     paper's NEW_SUBGOAL from a node chosen uniformly.
  2. *Extend on failure* (RRT's EXTEND instead of CONNECT). When a CONNECT to a candidate
     (or to the goal) fails at time t_f of its segment, the object's path up to the
     failure was valid. The pose at path fraction ``d(t_f) - backoff`` on the same
     geodesic (eq. (13)) is tried as a rest-to-rest CONNECT of its own; if it passes, it
     joins the tree. Rolling contacts make the hand's configuration depend on the
     object's path, not on its timing, so the shortened segment follows the same
     configurations and usually passes; it is a full CONNECT with every check, though.
  3. *Goal attempts* from every new node, as in the paper, except from nodes made by
     extending a failed goal attempt (the rest of that path is the one that failed).

  Every CONNECT that is not an attempt at the goal itself counts as a candidate, so the
  candidate limit bounds all the exploration.

:func:`best_of` runs N independent searches (generators spawned from ``rng``), shortcuts
each found plan (:mod:`reorient.shortcut`) and keeps the one of least cost.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.configuration import Configuration
from reorient.connect import ConnectResult, connect, warm_up
from reorient.errors import ReorientError
from reorient.sampling import HaarSampler, make_rotation_sampler, sample_ball
from reorient.subgoal_planner import (
    STRATEGY_NAMES,
    Plan,
    PlanStats,
    ProgressCallback,
    Task,
    TreeNode,
    blocker,
    chain_to,
    connect_settings,
    generate_subgoal,
)
from reorient.trajectory import time_scaling

FloatArray = NDArray[np.float64]

#: The strategy ``reorient plan`` uses unless told otherwise.
DEFAULT_STRATEGY = "guided"

#: The orientation sampler each strategy uses unless told otherwise.
DEFAULT_SAMPLERS = {"paper": "paper", "guided": "haar"}


def default_sampler(strategy: str) -> str:
    """The orientation sampler ``strategy`` uses unless told otherwise."""
    try:
        return DEFAULT_SAMPLERS[strategy]
    except KeyError:
        raise ReorientError(
            f"unknown strategy {strategy!r}; expected one of {', '.join(STRATEGY_NAMES)}"
        ) from None


@dataclass(frozen=True)
class GuidedSettings:
    """Settings of the ``guided`` strategy (defaults: the measured ones, see the README).

    Attributes:
        goal_bias: fraction of candidates steered towards a target near the goal, in [0, 1].
        goal_spread: largest angle [rad] of that target from R_goal.
        extend_on_failure: try the pose shortly before a failure as a subgoal of its own.
        backoff: path fraction given back before the failure point, in (0, 1).
        min_extension: smallest kept path fraction worth an extension, in [0, 1).
        nearest_goal_attempts: besides each new node, every this many candidates the goal
            is attempted from the not yet tried extension node nearest to it (0: never).
        margin_weight: node choice of the unbiased candidates: probability proportional
            to ``exp(margin_weight * m)``, m the node's smallest joint margin as a fraction
            of its joint's range (0 at a limit, 0.5 mid-range); 0: uniform (the paper's).
        tournament: node choice of the unbiased candidates: the node of least remaining
            distance among this many drawn uniformly (1: uniform). A node's remaining
            distance is the part of its distance to the goal that its goal attempt did
            not cover, ``(1 - d(t_f)) * (angle + (phi_max / r_max) * distance)``.
    """

    goal_bias: float = 0.3
    goal_spread: float = math.radians(15.0)
    extend_on_failure: bool = True
    backoff: float = 0.15
    min_extension: float = 0.2
    nearest_goal_attempts: int = 0
    margin_weight: float = 0.0
    tournament: int = 1

    def __post_init__(self) -> None:
        if not 0.0 <= self.goal_bias <= 1.0:
            raise ReorientError(f"goal_bias must be within [0, 1], got {self.goal_bias!r}")
        if not 0.0 <= self.goal_spread <= math.pi:
            raise ReorientError(f"goal_spread must be within [0, pi] rad, got {self.goal_spread!r}")
        if not 0.0 < self.backoff < 1.0:
            raise ReorientError(f"backoff must be within (0, 1), got {self.backoff!r}")
        if not 0.0 <= self.min_extension < 1.0:
            raise ReorientError(f"min_extension must be within [0, 1), got {self.min_extension!r}")
        if self.nearest_goal_attempts < 0:
            raise ReorientError(
                f"nearest_goal_attempts must be >= 0, got {self.nearest_goal_attempts}"
            )


def plan(
    task: Task,
    rng: np.random.Generator,
    progress: ProgressCallback | None = None,
    seed: int | None = None,
    guided: GuidedSettings | None = None,
) -> Plan:
    """Search a plan of ``task`` with the strategy of ``task.parameters.strategy``.

    Args:
        task: the task (its parameters name the strategy).
        rng: the only source of randomness; the same seed gives the same plan.
        progress: called as ``progress(candidates, tree_nodes, connect_calls)`` after
            every candidate.
        seed: recorded in the plan (informational).
        guided: settings of the ``guided`` strategy (the defaults when None).

    Returns:
        The plan (successful or not) with its statistics.
    """
    name = task.parameters.strategy
    if name == "paper":
        return generate_subgoal(task, rng, progress, seed)
    if name == "guided":
        return guided_search(task, rng, progress, seed, guided or GuidedSettings())
    raise ReorientError(f"unknown strategy {name!r}; expected one of {', '.join(STRATEGY_NAMES)}")


class _Tree:
    """The growing tree with its node poses as arrays, for nearest-node queries."""

    def __init__(
        self, root: Configuration, capacity: int, joint_range: FloatArray
    ) -> None:
        lo, span = joint_range[:, 0], joint_range[:, 1] - joint_range[:, 0]

        def margin(q: FloatArray) -> float:
            return float(np.min(np.minimum(q - lo, lo + span - q) / span))

        self._margin = margin
        self.nodes: list[TreeNode] = [TreeNode(-1, root, None)]
        self.R = np.empty((capacity, 3, 3))
        self.x = np.empty((capacity, 3))
        self.margin = np.empty(capacity)
        self.remaining = np.full(capacity, np.inf)
        self.R[0], self.x[0] = root.R_base_object, root.p_base_object
        self.margin[0] = margin(root.q)

    def add(self, parent: int, result: ConnectResult) -> int:
        assert result.end is not None
        n = len(self.nodes)
        if n == len(self.R):
            self.R = np.concatenate((self.R, np.empty_like(self.R)))
            self.x = np.concatenate((self.x, np.empty_like(self.x)))
            self.margin = np.concatenate((self.margin, np.empty_like(self.margin)))
            self.remaining = np.concatenate((self.remaining, np.full(n, np.inf)))
        self.nodes.append(TreeNode(parent, result.end, result))
        self.R[n], self.x[n] = result.end.R_base_object, result.end.p_base_object
        self.margin[n] = self._margin(result.end.q)
        return n

    def distances(self, R: FloatArray, x: FloatArray, position_weight: float) -> FloatArray:
        """``angle(R_i, R) + position_weight * |x_i - x|`` for every node, shape (n,)."""
        n = len(self.nodes)
        cos = 0.5 * (np.einsum("nij,ij->n", self.R[:n], R) - 1.0)
        angle = np.arccos(np.clip(cos, -1.0, 1.0))
        return angle + position_weight * np.linalg.norm(self.x[:n] - x, axis=1)


def _steer(
    R_from: FloatArray, x_from: FloatArray, R_to: FloatArray, x_to: FloatArray,
    phi_max: float, r_max: float,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """The pose from (R_from, x_from) towards (R_to, x_to), at most phi_max [rad] and
    r_max [m] away."""
    rotvec = so3.log_map(R_from.T @ R_to)
    angle = float(np.linalg.norm(rotvec))
    if angle > phi_max:
        rotvec = rotvec * (phi_max / angle)
    step = x_to - x_from
    dist = float(np.linalg.norm(step))
    if dist > r_max:
        step = step * (r_max / dist)
    return R_from @ so3.exp_map(rotvec), x_from + step


def _before_failure(
    start: Configuration, R_target: FloatArray, x_target: FloatArray, fraction: float
) -> tuple[FloatArray, FloatArray]:
    """The pose at path fraction ``fraction`` of GENERATE_TRAJ from ``start`` to the target
    (eq. (13): the geodesic and the straight line)."""
    rotvec = so3.log_map(start.R_base_object.T @ R_target)
    R = start.R_base_object @ so3.exp_map(rotvec * fraction)
    x = start.p_base_object + (x_target - start.p_base_object) * fraction
    return R, x


def guided_search(
    task: Task,
    rng: np.random.Generator,
    progress: ProgressCallback | None = None,
    seed: int | None = None,
    settings: GuidedSettings | None = None,
) -> Plan:
    """The ``guided`` strategy (module docstring): goal bias, extend on failure.

    Args:
        task: the task; its parameters give phi_max, r_max, the sampler and the limit.
        rng: the only source of randomness; the same seed gives the same plan.
        progress: called as ``progress(candidates, tree_nodes, connect_calls)`` after
            every candidate.
        seed: recorded in the plan (informational).
        settings: the strategy's settings.

    Returns:
        The plan (successful or not) with its statistics.
    """
    gs = settings or GuidedSettings()
    params = task.parameters
    connect_with = connect_settings(task)
    dT = connect_with.segment_time
    sampler = make_rotation_sampler(params.sampler, params.phi_max)
    goal_sampler = HaarSampler(gs.goal_spread)
    hand = task.hand
    warm_up(hand, task.start)
    started = time.perf_counter()
    failures: Counter[str] = Counter()
    blockers: Counter[str] = Counter()
    tree = _Tree(task.start, 256, np.asarray(hand.joint_range, dtype=np.float64))
    goal_R = np.asarray(task.R_base_goal, dtype=np.float64)
    goal_x = np.asarray(task.p_base_goal, dtype=np.float64)
    weight = params.phi_max / params.r_max if params.r_max > 0.0 else 0.0
    calls = 0
    candidates = 0
    untried: list[int] = []  # extension nodes of goal attempts, not tried at the goal

    def attempt(start: Configuration, R: FloatArray, x: FloatArray, to_goal: bool) -> ConnectResult:
        nonlocal calls
        calls += 1
        result = connect(hand, start, R, x, connect_with)
        if result.failure is not None:
            failures[result.failure.reason.value] += 1
            if to_goal:
                blockers[blocker(result)] += 1
        return result

    def finish(success: bool, direct: bool) -> Plan:
        chain = chain_to(tree.nodes, len(tree.nodes) - 1) if success else (0,)
        stats = PlanStats(
            candidates=candidates,
            tree_nodes=len(tree.nodes),
            intermediate_subgoals=max(len(chain) - 2, 0),
            connect_calls=calls,
            failures=dict(sorted(failures.items())),
            direct_connection=direct,
            wall_time_s=time.perf_counter() - started,
            goal_blockers=dict(sorted(blockers.items())),
        )
        return Plan(success, task, tuple(tree.nodes), chain, stats, seed)

    def extend(index: int, R: FloatArray, x: FloatArray, failed: ConnectResult) -> int | None:
        """The extension node before ``failed``'s failure (a candidate), or None."""
        nonlocal candidates
        if not gs.extend_on_failure or failed.failure is None:
            return None
        if candidates >= params.max_candidates:
            return None
        fraction = time_scaling(failed.failure.time, dT)[0] - gs.backoff
        if fraction < gs.min_extension:
            return None
        R_e, x_e = _before_failure(tree.nodes[index].config, R, x, fraction)
        candidates += 1
        result = attempt(tree.nodes[index].config, R_e, x_e, to_goal=False)
        if result.success and result.end is not None:
            return tree.add(index, result)
        return None

    def try_goal(index: int) -> bool:
        """Attempt the goal from node ``index``; True when reached (the goal joined)."""
        result = attempt(tree.nodes[index].config, goal_R, goal_x, to_goal=True)
        if result.success and result.end is not None:
            tree.add(index, result)
            return True
        assert result.failure is not None
        covered = time_scaling(result.failure.time, dT)[0]
        distance = float(tree.distances(goal_R, goal_x, weight)[index])
        tree.remaining[index] = (1.0 - covered) * distance
        new = extend(index, goal_R, goal_x, result)
        if new is not None:
            tree.remaining[new] = tree.remaining[index]
            untried.append(new)
        return False

    if try_goal(0):
        return finish(True, True)
    while candidates < params.max_candidates:
        if rng.random() < gs.goal_bias:
            R_t = goal_sampler.sample_around(rng, goal_R)
            x_t = sample_ball(rng, goal_x, params.r_max)
            index = int(np.argmin(tree.distances(R_t, x_t, weight)))
            near = tree.nodes[index].config
            R_new, x_new = _steer(
                near.R_base_object, near.p_base_object, R_t, x_t, params.phi_max, params.r_max
            )
        else:
            if gs.margin_weight > 0.0:
                w = np.exp(gs.margin_weight * tree.margin[: len(tree.nodes)])
                cdf = np.cumsum(w)
                index = int(np.searchsorted(cdf, rng.random() * cdf[-1], side="right"))
                index = min(index, len(tree.nodes) - 1)
            elif gs.tournament > 1:
                drawn = rng.integers(len(tree.nodes), size=gs.tournament)
                index = int(drawn[np.argmin(tree.remaining[drawn])])
            else:
                index = int(rng.integers(len(tree.nodes)))
            near = tree.nodes[index].config
            R_new = sampler.sample_around(rng, near.R_base_object)
            x_new = sample_ball(rng, near.p_base_object, params.r_max)
        candidates += 1
        result = attempt(near, R_new, x_new, to_goal=False)
        new = tree.add(index, result) if result.success else extend(index, R_new, x_new, result)
        if new is not None and try_goal(new):
            break
        if (
            gs.nearest_goal_attempts
            and untried
            and candidates % gs.nearest_goal_attempts == 0
        ):
            d = tree.distances(goal_R, goal_x, weight)
            best = min(untried, key=lambda i: d[i])
            untried.remove(best)
            if try_goal(best):
                break
        if progress is not None:
            progress(candidates, len(tree.nodes), calls)
    else:
        return finish(False, False)
    if progress is not None:
        progress(candidates, len(tree.nodes), calls)
    return finish(True, False)


def best_of(
    task: Task,
    rng: np.random.Generator,
    searches: int,
    cost: str = "duration",
    shortcut: bool = True,
    progress: ProgressCallback | None = None,
    seed: int | None = None,
) -> Plan:
    """The least-cost plan of ``searches`` independent searches, each shortcut first.

    With ``searches == 1`` the one search uses ``rng`` itself (the same plan as
    :func:`plan`); otherwise search i uses the i-th generator of ``rng.spawn(searches)``.

    Args:
        task: the task.
        rng: the only source of randomness.
        searches: number of independent searches N >= 1.
        cost: "duration", "torque" or "subgoals" (:data:`reorient.shortcut.COSTS`).
        shortcut: shortcut every found plan before comparing.
        progress: passed to each search.
        seed: recorded in the plan.

    Returns:
        The best found plan (ties: the earliest search), its stats with ``searches``,
        ``cost_before`` and ``cost_after``; or the last failed search when none found one.
    """
    from reorient.shortcut import COSTS, plan_costs, shortcut_plan

    if cost not in COSTS:
        raise ReorientError(f"unknown cost {cost!r}; expected one of {', '.join(COSTS)}")
    if searches < 1:
        raise ReorientError(f"best-of needs >= 1 searches, got {searches}")
    generators = [rng] if searches == 1 else rng.spawn(searches)
    best: Plan | None = None
    last: Plan | None = None
    extra_time = 0.0
    for generator in generators:
        found = plan(task, generator, progress, seed)
        last = found
        if not found.success:
            continue
        started = time.perf_counter()
        before = plan_costs(found)
        improved = shortcut_plan(found, cost) if shortcut else found
        after = plan_costs(improved)
        extra_time += time.perf_counter() - started
        improved = replace(
            improved, stats=replace(improved.stats, cost_before=before, cost_after=after)
        )
        if best is None or after[cost] < best.stats.cost_after[cost]:
            best = improved
    chosen = best if best is not None else last
    assert chosen is not None
    return replace(
        chosen,
        stats=replace(chosen.stats, searches=searches, shortcut_time_s=extra_time),
    )
