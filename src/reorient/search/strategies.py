"""Search strategies of the subgoal tree, chosen by name, and the best of several searches.

``plan(task, rng)`` runs the strategy named by ``task.parameters.strategy``:

- ``"paper"``: GENERATE_SUBGOAL exactly as the paper's Fig. 7
  (:func:`reorient.search.subgoal_planner.generate_subgoal`), bit for bit.
- ``"guided"``: the same tree of rest-to-rest CONNECT segments, the same goal attempt
  from every new subgoal, and the same NEW_SUBGOAL draws around the chosen node (with
  the Haar-uniform sampler by default), but RANDOM_SUBGOAL chooses the node to grow from
  by how far its own goal attempt got: a *tournament* of ``tournament`` nodes drawn
  uniformly, the one of least *remaining distance* wins. A node's goal attempt
  CONNECT(C, goal) fails at time t_f of its segment, after covering the path fraction
  ``d(t_f)`` of eq. (13); its remaining distance is
  ``(1 - d(t_f)) * (angle(R, R_goal) + (phi_max / r_max) * |x - x_goal|)``. Rolling
  makes the hand's configuration at a pose depend on the path to it, so the pose
  distance alone says little (choosing by it was measured far worse); how far the hand
  can actually move the object towards the goal from a node measures how good the
  node's hand configuration is for the goal. The tournament keeps the choice random
  (every node can win against smaller draws) and EST-like: it favours the promising
  end of the tree without starving the rest. Like EST's and KPIECE's weighting by past
  expansion failures, a node's score grows with the number of its candidates that
  failed (``failure_penalty``), so the search leaves a promising node whose
  neighbourhood is blocked.

  Candidate screening (``screen``): rolling makes theta_dot linear in the object's
  twist, theta_dot = A(C) V_O (eq. (6)), so the joint motion of a candidate segment is
  to first order A(C) (x_new - x, R log(R^T R_new)) (:func:`first_order_map`, six
  evaluations of eq. (6) per grown node, cached). NEW_SUBGOAL draws up to ``screen``
  poses around the chosen node and CONNECTs the first whose predicted joint angles keep
  ``screen_margin`` from every joint limit (else the one of the largest predicted
  margin). Most failed candidates run a joint out of its range, collide or stop at an
  unresolved step near a straightened finger; the screen spends CONNECT calls (and the
  candidate limit, which counts CONNECTed candidates) on the draws that do not head
  straight for a joint limit. The screened-out draws cost no CONNECT call.

  The dynamic pass deferred to the chain (``lazy_dynamics``): CONNECT's dynamic pass
  (contact forces by a QP per sample, torques) costs about twice its kinematic pass, as
  much as a goal attempt, and it almost never fails where the kinematic pass passed
  (well under 1 % of the candidates on the paper's hand), while most tree nodes never
  lie on the plan (a third are never even expanded). So a candidate joins the tree
  after the kinematic pass, and the dynamic pass runs on the chain's segments once a
  goal attempt passes; a segment that fails it is dropped with its subtree and the
  search goes on. The plans are exactly as valid; a search takes about a fifth less CPU
  (README, section Reach).

  Stage goals (``stage_angle``, 10 deg): a goal farther from C_init than the stage angle
  (rotation angle plus ``phi_max / r_max`` times the distance) is reached through
  ``n = ceil(distance / stage_angle)`` equally spaced poses on the straight path to it
  (:func:`stage_goals`; the last is the goal). After the direct CONNECT(C_init, goal)
  fails, one tree is grown (as above) from C_init to the first stage goal, the next from
  the configuration it reached to the second, and so on, within the one candidate limit;
  the plan is the chain through all the stages, and the plan's tree holds every stage's
  tree (a stage's root is the node the stage before reached). One tree for a far goal
  must find a node whose straight goal attempt over the last tens of degrees keeps every
  joint in range; a stage's tree only has to carry the object one stage further. On
  ``reorient reach --axes 32 --seeds 3`` it finds 99 % of the 45 deg and 100 % of the
  60 deg goals within 2000 candidates, against 92 % and 57 % for one tree (README).

  Ideas measured with ``reorient reach`` and not kept (README, section Reach): goal
  bias (a fraction of candidates steered from the nearest node towards a target near the
  goal), extension on failure (a rest-to-rest CONNECT to the pose shortly before a failed
  segment's failure joins the tree), node choice by joint-limit margin and by pose
  distance to the goal, restarts (fresh trees from C_init on Luby, doubling or fixed
  budgets within the same limit). Each found fewer plans at the same candidate limit.

:func:`best_of` runs N independent searches (generators spawned from ``rng``), shortcuts
each found plan (:mod:`reorient.search.shortcut`) and keeps the one of least cost.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.connect.dynamics import dynamic_pass
from reorient.connect.local_planner import ConnectResult, connect, kinematic_pass, warm_up
from reorient.connect.trajectory import ObjectTrajectory, time_scaling
from reorient.errors import ReorientError
from reorient.model.configuration import Configuration
from reorient.model.contact_kinematics import contact_system
from reorient.model.hand_model import HandModel
from reorient.model.surfaces.kernels import edge_kernel
from reorient.search.sampling import make_rotation_sampler, sample_ball
from reorient.search.subgoal_planner import (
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
    """Settings of the ``guided`` strategy (the default: the measured best, README).

    Attributes:
        tournament: RANDOM_SUBGOAL draws this many nodes uniformly (with replacement) and
            grows the one of least score; 1 is the paper's uniform choice.
        failure_penalty: a node's score is its remaining distance times
            ``1 + failure_penalty * (its failed expansions so far)``, so that a node whose
            candidates keep failing (a hand configuration near a joint limit) gives way.
        screen: NEW_SUBGOAL draws up to this many poses per candidate and CONNECTs the
            first that passes the first-order joint-limit screen (module docstring); 1 is
            the unscreened draw.
        screen_margin: the predicted distance [rad] every joint must keep from its limits
            for a draw to pass the screen (``inf``: always the draw of the largest margin).
        screen_plate: the screen also predicts the contact coordinates on the finger
            surfaces (eq. (4)) and asks each contact to keep CONNECT's ``plate_margin`` from
            its finger surface's edge (a box's face rectangle, the paper's plate; curved
            surfaces have none), its distance counted as rotation of the object rolled over
            it: metres / object radius. Measured within the noise (README), so off.
        lazy_dynamics: a candidate segment gets CONNECT's kinematic pass when it is
            drawn and CONNECT's dynamic pass (on the same trajectory and samples, exactly
            as :func:`reorient.connect.local_planner.connect` runs it) only once it lies on the
            chain to
            a reached goal; a chain segment that fails it takes its node and subtree out
            of the search, which goes on. Every segment of a returned plan has passed both
            passes; tree nodes off the chain may carry the kinematic pass only. Off: both
            passes on every candidate (the search before; the same plan whenever no
            candidate fails the dynamic pass).
        stage_angle: the largest step [rad] between *stage goals* (module docstring): a
            goal farther from C_init than this (its rotation angle plus ``phi_max /
            r_max`` times its distance) is reached through ``ceil(distance /
            stage_angle)`` equally spaced poses on the straight path to it, one tree per
            stage, each grown from the configuration the stage before reached; ``inf``:
            one tree for the whole goal (the search before).
    """

    tournament: int = 24
    failure_penalty: float = 0.2
    screen: int = 4
    screen_margin: float = 0.0
    screen_plate: bool = False
    lazy_dynamics: bool = True
    stage_angle: float = math.radians(10.0)

    def __post_init__(self) -> None:
        if self.tournament < 1:
            raise ReorientError(f"tournament must be >= 1, got {self.tournament}")
        if not (math.isfinite(self.failure_penalty) and self.failure_penalty >= 0.0):
            raise ReorientError(f"failure_penalty must be >= 0, got {self.failure_penalty!r}")
        if self.screen < 1:
            raise ReorientError(f"screen must be >= 1 poses per candidate, got {self.screen}")
        if math.isnan(self.screen_margin):
            raise ReorientError("screen_margin must be a number or inf, got nan")
        if not self.stage_angle > 0.0:
            raise ReorientError(
                f"stage_angle must be > 0 rad (inf: one stage), got {self.stage_angle!r}"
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
    """The growing tree with its node poses and remaining distances as arrays."""

    def __init__(self, root: Configuration, capacity: int) -> None:
        self.nodes: list[TreeNode] = [TreeNode(-1, root, None)]
        self.R = np.empty((capacity, 3, 3))
        self.x = np.empty((capacity, 3))
        self.remaining = np.full(capacity, np.inf)
        self.failed = np.zeros(capacity)
        self.dead = np.zeros(capacity, dtype=bool)
        self.maps: dict[int, tuple[FloatArray, FloatArray]] = {}
        self.R[0], self.x[0] = root.R_base_object, root.p_base_object

    def add(self, parent: int, result: ConnectResult) -> int:
        """Add the end of a passing segment as a child of ``parent``; its index."""
        assert result.end is not None
        n = len(self.nodes)
        if n == len(self.R):
            self.R = np.concatenate((self.R, np.empty_like(self.R)))
            self.x = np.concatenate((self.x, np.empty_like(self.x)))
            self.remaining = np.concatenate((self.remaining, np.full(n, np.inf)))
            self.failed = np.concatenate((self.failed, np.zeros(n)))
            self.dead = np.concatenate((self.dead, np.zeros(n, dtype=bool)))
        self.nodes.append(TreeNode(parent, result.end, result))
        self.R[n], self.x[n] = result.end.R_base_object, result.end.p_base_object
        return n

    def kill(self, index: int) -> None:
        """Take node ``index`` and its subtree out of the search (children follow their
        parents in index order)."""
        self.dead[index] = True
        for k in range(index + 1, len(self.nodes)):
            if self.dead[self.nodes[k].parent]:
                self.dead[k] = True
        self.remaining[: len(self.nodes)][self.dead[: len(self.nodes)]] = np.inf

    def alive(self, chain: tuple[int, ...]) -> tuple[tuple[TreeNode, ...], tuple[int, ...]]:
        """The tree without its dead nodes, and ``chain`` in its indices."""
        n = len(self.nodes)
        if not self.dead[:n].any():
            return tuple(self.nodes), chain
        new = np.cumsum(~self.dead[:n]) - 1
        nodes = tuple(
            TreeNode(int(new[node.parent]) if node.parent >= 0 else -1, node.config, node.segment)
            for k, node in enumerate(self.nodes)
            if not self.dead[k]
        )
        return nodes, tuple(int(new[k]) for k in chain)


def stage_goals(
    start: Configuration,
    R_goal: FloatArray,
    x_goal: FloatArray,
    stage_angle: float,
    weight: float,
) -> list[tuple[FloatArray, FloatArray]]:
    """The stage goals on the straight path from C_init's pose to the goal's.

    Args:
        start: C_init.
        R_goal, x_goal: the goal pose.
        stage_angle: the largest step between stage goals [rad] (``inf``: one stage).
        weight: metres counted as rotation, phi_max / r_max [rad/m].

    Returns:
        ``n = ceil(distance / stage_angle)`` poses (at least one), where distance is the
        goal's rotation angle from C_init plus ``weight`` times its distance: pose i is
        ``R_init exp((i / n) log(R_init^T R_goal))``, ``x_init + (i / n) (x_goal - x_init)``
        (the path a direct CONNECT would follow), and the last is the goal itself.
    """
    rotvec = so3.log_map(start.R_base_object.T @ R_goal)
    dx = np.asarray(x_goal, dtype=np.float64) - start.p_base_object
    distance = float(np.linalg.norm(rotvec)) + weight * float(np.linalg.norm(dx))
    n = 1 if math.isinf(stage_angle) else max(1, math.ceil(distance / stage_angle - 1e-9))
    poses = [
        (start.R_base_object @ so3.exp_map((i / n) * rotvec), start.p_base_object + (i / n) * dx)
        for i in range(1, n)
    ]
    poses.append((np.asarray(R_goal, dtype=np.float64), np.asarray(x_goal, dtype=np.float64)))
    return poses


def first_order_map(hand: HandModel, config: Configuration) -> tuple[FloatArray, FloatArray]:
    """d theta / d(x, rotation) and d eta / d(x, rotation) at ``config`` (eqs. (4), (6)).

    Args:
        hand: the model (its state is used as scratch space).
        config: the configuration.

    Returns:
        ``(A, B)``: A, shape (n_joints, 6), column i is theta_dot [rad/s] for the unit
        object twist e_i, V_O = (v [m/s], omega [rad/s]) in the base frame; B, shape
        (n_contacts, 5, 6), the contact coordinates' rates eta_dot for the same twists.
        Both rates are linear in V_O (a redundant hand's null-space motion, which does
        not scale with V_O, is taken out: the rates at V_O = 0 are subtracted).
    """
    system = contact_system(hand, config.contacts)
    A = np.empty((hand.n_joints, 6))
    B = np.empty((len(config.contacts), 5, 6))
    for i in range(-1, 6):
        V = np.zeros(6)
        if i >= 0:
            V[i] = 1.0
        rates = system.rates(
            hand, config.R_base_object, config.p_base_object, V, config.q, config.eta
        )
        if i < 0:
            qd0, eta_dot0 = rates.qd.copy(), rates.eta_dot.copy()
        else:
            A[:, i] = rates.qd - qd0
            B[:, :, i] = rates.eta_dot - eta_dot0
    return A, B


def guided_search(
    task: Task,
    rng: np.random.Generator,
    progress: ProgressCallback | None = None,
    seed: int | None = None,
    settings: GuidedSettings | None = None,
) -> Plan:
    """The ``guided`` strategy (module docstring).

    Args:
        task: the task; its parameters give phi_max, r_max, the sampler and the limit.
        rng: the only source of randomness; the same seed gives the same plan.
        progress: called as ``progress(candidates, tree_nodes, connect_calls)`` after
            every candidate.
        seed: recorded in the plan (informational).
        settings: the strategy's settings.

    Returns:
        The plan (successful or not) with its statistics; the counts mean what they mean
        for the paper's strategy (a candidate is one NEW_SUBGOAL draw).
    """
    gs = settings or GuidedSettings()
    params = task.parameters
    connect_with = connect_settings(task)
    dT = connect_with.segment_time
    sampler = make_rotation_sampler(params.sampler, params.phi_max)
    hand = task.hand
    warm_up(hand, task.start)  # compilation is not the planner's time
    started = time.perf_counter()
    failures: Counter[str] = Counter()
    blockers: Counter[str] = Counter()
    final_R = np.asarray(task.R_base_goal, dtype=np.float64)
    final_x = np.asarray(task.p_base_goal, dtype=np.float64)
    weight = params.phi_max / params.r_max if params.r_max > 0.0 else 0.0
    stages = stage_goals(task.start, final_R, final_x, gs.stage_angle, weight)
    # The stage being searched: its tree and goal (the closures below read these).
    tree = _Tree(task.start, 256)
    goal_R, goal_x = final_R, final_x
    # The stages searched so far, as one tree (each stage's root is the node the stage
    # before reached; C_init is the first) and the chain through them.
    all_nodes = [TreeNode(-1, task.start, None)]
    all_chain = [0]
    lo, hi = hand.joint_range[:, 0], hand.joint_range[:, 1]
    radius = float(hand.object_radius)
    calls = 0
    candidates = 0

    lazy = gs.lazy_dynamics and connect_with.dynamics
    pending: dict[int, ObjectTrajectory] = {}  # nodes whose dynamic pass has not run yet

    def attempt(start: Configuration, R: FloatArray, x: FloatArray) -> ConnectResult:
        nonlocal calls
        calls += 1
        result = connect(hand, start, R, x, connect_with)
        if result.failure is not None:
            failures[result.failure.reason.value] += 1
        return result

    def attempt_kinematic(
        start: Configuration, R: FloatArray, x: FloatArray
    ) -> tuple[ConnectResult, ObjectTrajectory]:
        """CONNECT's kinematic pass only (its first half, exactly as :func:`connect` runs
        it); the trajectory is kept for the dynamic pass."""
        nonlocal calls
        calls += 1
        trajectory = ObjectTrajectory.between(
            start.R_base_object, start.p_base_object, R, x, connect_with.segment_time
        )
        result = kinematic_pass(hand, start, trajectory, connect_with)
        if result.failure is not None:
            failures[result.failure.reason.value] += 1
        return result, trajectory

    def chain_is_dynamic(goal: int) -> bool:
        """Run the pending dynamic passes of the chain to ``goal`` (C_init first); True
        when every segment passes. A failing segment's node and its subtree (the goal
        with it) leave the search."""
        for k in chain_to(tree.nodes, goal)[1:]:
            trajectory = pending.pop(k, None)
            if trajectory is None:
                continue
            node = tree.nodes[k]
            assert node.segment is not None
            result = dynamic_pass(hand, node.segment, trajectory, connect_with)
            if not result.success:
                assert result.failure is not None
                failures[result.failure.reason.value] += 1
                tree.failed[node.parent] += 1.0
                tree.kill(k)
                return False
            tree.nodes[k] = TreeNode(node.parent, node.config, result)
        return True

    def absorb(success: bool) -> None:
        """Append the stage's tree (its live nodes) to the whole tree and, when the stage
        goal was reached, its chain to the whole chain."""
        chain = chain_to(tree.nodes, len(tree.nodes) - 1) if success else (0,)
        nodes, chain = tree.alive(chain)
        root, offset = all_chain[-1], len(all_nodes) - 1

        def index(k: int) -> int:
            return root if k == 0 else offset + k

        all_nodes.extend(TreeNode(index(n.parent), n.config, n.segment) for n in nodes[1:])
        if success:
            all_chain.extend(index(k) for k in chain[1:])

    def finish(success: bool, direct: bool) -> Plan:
        nodes = tuple(all_nodes)
        chain = tuple(all_chain) if success else (0,)
        stats = PlanStats(
            candidates=candidates,
            tree_nodes=len(nodes),
            intermediate_subgoals=max(len(chain) - 2, 0),
            connect_calls=calls,
            failures=dict(sorted(failures.items())),
            direct_connection=direct,
            wall_time_s=time.perf_counter() - started,
            goal_blockers=dict(sorted(blockers.items())),
            stages=len(stages),
        )
        return Plan(success, task, nodes, chain, stats, seed)

    def try_goal(index: int) -> bool:
        """CONNECT(node, goal); True when it passed (the goal joined the tree), else the
        node's remaining distance is recorded."""
        node = tree.nodes[index].config
        result = attempt(node, goal_R, goal_x)
        if result.success and result.end is not None:
            tree.add(index, result)
            return True
        assert result.failure is not None
        blockers[blocker(result)] += 1
        covered = time_scaling(result.failure.time, dT)[0]
        distance = so3.geodesic_angle(node.R_base_object, goal_R) + weight * float(
            np.linalg.norm(node.p_base_object - goal_x)
        )
        tree.remaining[index] = (1.0 - covered) * distance
        return False

    def draw_candidate(index: int, near: Configuration) -> tuple[FloatArray, FloatArray]:
        """NEW_SUBGOAL around ``near``: with ``screen`` > 1 the first of up to ``screen``
        draws whose first-order joint margin reaches ``screen_margin``, else the draw of
        the largest margin."""
        R_new = sampler.sample_around(rng, near.R_base_object)
        x_new = sample_ball(rng, near.p_base_object, params.r_max)
        if gs.screen == 1:
            return R_new, x_new
        maps = tree.maps.get(index)
        if maps is None:
            maps = tree.maps[index] = first_order_map(hand, near)
        A, B = maps
        best = -math.inf
        R_k, x_k = R_new, x_new
        for k in range(gs.screen):
            if k > 0:
                R_k = sampler.sample_around(rng, near.R_base_object)
                x_k = sample_ball(rng, near.p_base_object, params.r_max)
            twist = np.concatenate((
                x_k - near.p_base_object,
                near.R_base_object @ so3.log_map(near.R_base_object.T @ R_k),
            ))  # fmt: skip
            q_k = near.q + A @ twist
            margin = float(np.min(np.minimum(q_k - lo, hi - q_k)))
            if gs.screen_plate:
                eta_k = near.eta + B @ twist
                for i, pair in enumerate(near.contacts):
                    surface = pair.finger_surface
                    edge = edge_kernel(surface.kind, surface.params(), eta_k[i, 2:4])
                    margin = min(margin, (edge - connect_with.plate_margin) / radius)
            if margin > best:
                best, R_new, x_new = margin, R_k, x_k
            if margin >= gs.screen_margin:
                break
        return R_new, x_new

    def grow() -> bool:
        """Grow the stage's tree until it reaches the stage goal (True) or the candidate
        limit (False)."""
        if try_goal(0):
            return True
        while candidates < params.max_candidates:
            if search_stage():
                return True
        return False

    def search_stage() -> bool:
        """One candidate: choose a node, draw, CONNECT; True when the stage goal was
        reached through it."""
        nonlocal candidates
        n = len(tree.nodes)
        index = -1
        while index < 0 or tree.dead[index]:  # (dead nodes only after a failed chain)
            if gs.tournament > 1:
                drawn = rng.integers(n, size=gs.tournament)
                score = tree.remaining[drawn] * (1.0 + gs.failure_penalty * tree.failed[drawn])
                index = int(drawn[np.argmin(score)])
            else:
                index = int(rng.integers(n))
        near = tree.nodes[index].config
        R_new, x_new = draw_candidate(index, near)
        candidates += 1
        if lazy:
            result, trajectory = attempt_kinematic(near, R_new, x_new)
        else:
            result = attempt(near, R_new, x_new)
        if not result.success:
            tree.failed[index] += 1.0
        elif result.end is not None:
            child = tree.add(index, result)
            if lazy:
                pending[child] = trajectory
            if try_goal(child) and chain_is_dynamic(len(tree.nodes) - 1):
                report()
                return True
        report()
        return False

    def report() -> None:
        if progress is not None:
            progress(candidates, len(all_nodes) + len(tree.nodes) - 1, calls)

    if len(stages) > 1 and try_goal(0):  # C_init straight to the goal first
        absorb(True)
        return finish(True, True)
    for stage in stages:
        goal_R, goal_x = stage
        if len(stages) > 1:
            tree, pending = _Tree(all_nodes[all_chain[-1]].config, 256), {}
        reached = grow()
        absorb(reached)
        if not reached:
            return finish(False, False)
    return finish(True, len(stages) == 1 and len(all_chain) == 2)


def best_of(
    task: Task,
    rng: np.random.Generator,
    searches: int,
    cost: str = "duration",
    shortcut: bool = True,
    progress: ProgressCallback | None = None,
    seed: int | None = None,
    guided: GuidedSettings | None = None,
) -> Plan:
    """The least-cost plan of ``searches`` independent searches, each shortcut first.

    With ``searches == 1`` the one search uses ``rng`` itself (the same search as
    :func:`plan`; without ``shortcut`` the very same plan, stats untouched); otherwise
    search i uses the i-th generator of ``rng.spawn(searches)``.

    Args:
        task: the task.
        rng: the only source of randomness.
        searches: number of independent searches N >= 1.
        cost: "duration", "torque" or "subgoals" (:data:`reorient.search.shortcut.COSTS`).
        shortcut: shortcut every found plan before comparing.
        progress: passed to each search.
        seed: recorded in the plan.
        guided: settings of the ``guided`` strategy (its defaults when None).

    Returns:
        The best found plan (ties: the earliest search), its stats with ``searches``,
        ``cost_before`` and ``cost_after``; or the last failed search when none found one.
    """
    from reorient.search.shortcut import COSTS, plan_costs, shortcut_plan

    if cost not in COSTS:
        raise ReorientError(f"unknown cost {cost!r}; expected one of {', '.join(COSTS)}")
    if searches < 1:
        raise ReorientError(f"best-of needs >= 1 searches, got {searches}")
    if searches == 1 and not shortcut:
        return plan(task, rng, progress, seed, guided)
    generators = [rng] if searches == 1 else rng.spawn(searches)
    best: Plan | None = None
    last: Plan | None = None
    extra_time = 0.0
    for generator in generators:
        found = plan(task, generator, progress, seed, guided)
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
