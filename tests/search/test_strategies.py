"""Tests of the search strategies (issue 11): the paper's kept bit for bit, the guided one
finding plans where the paper's does not, best-of by cost, and shortcutting.

Every plan here is a real search with the real CONNECT; every plan a test keeps is
re-checked by ``reorient validate``'s checks.
"""

from __future__ import annotations

import hashlib
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import paper_reference
from reorient import so3
from reorient.connect.local_planner import ConnectResult, connect
from reorient.errors import ReorientError
from reorient.model.configuration import initial_configuration
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import plan_from_dict, plan_to_dict
from reorient.plans.validation import validate_plan_file
from reorient.search.shortcut import COSTS, plan_costs, segment_torque_cost, shortcut_plan
from reorient.search.strategies import (
    GuidedSettings,
    best_of,
    default_sampler,
    first_order_map,
    plan,
    stage_goals,
)
from reorient.search.subgoal_planner import (
    Plan,
    PlannerParameters,
    Task,
    connect_settings,
    generate_subgoal,
    paper_task,
)
from reorient.studies.reach import goal_axes

#: Candidate counts of the paper's plans, seeds 0-5 (recorded at commit 651fec3, before the
#: strategies were added; the reference file holds the rest of each plan).
PAPER_PLAN_CANDIDATES = {0: 383, 1: 1366, 2: 194, 3: 437, 4: 87, 5: 798}


def plan_hash(found: Plan) -> str:
    """SHA-256 of every float64 state array of a plan, in its exact bytes, and the chain:
    equal for equal plans on one machine (not across CPUs, see tests/paper_reference.py)."""
    h = hashlib.sha256()
    for node in found.tree:
        h.update(np.int64(node.parent).tobytes())
    for name, value in sorted(paper_reference.states(found).items()):
        h.update(name.encode())
        h.update(np.ascontiguousarray(value, dtype=np.float64).tobytes())
    h.update(np.asarray(found.chain, dtype=np.int64).tobytes())
    return h.hexdigest()


def all_checks_pass(found: Plan) -> list[tuple[str, float, float]]:
    """The failed checks of ``reorient validate`` on the plan's file (empty: valid)."""
    checks = validate_plan_file(plan_from_dict(plan_to_dict(found)))
    assert len(checks) >= 10
    return [(c.name, c.worst, c.limit) for c in checks if not c.passed]


def goal_task(hand: HandModel, axis: tuple[float, float, float], angle_deg: float,
              strategy: str, max_candidates: int) -> Task:  # fmt: skip
    params = PlannerParameters(
        max_candidates=max_candidates, sampler=default_sampler(strategy), strategy=strategy
    )
    return paper_task(hand, np.asarray(axis), math.radians(angle_deg), params)


# ---------------------------------------------------------------- the paper's strategy


@pytest.fixture(scope="module")
def reference() -> dict[str, Any]:
    return paper_reference.load_reference()


@pytest.mark.parametrize("seed", paper_reference.SEEDS)
def test_paper_strategy_gives_the_recorded_plans(
    hand: HandModel, reference: dict[str, Any], seed: int
) -> None:
    """The paper's search is the recorded one, decision for decision (every CONNECT call's
    outcome and failure reason, every tree parent, the chain), and its states are the
    recorded ones within the cross-CPU tolerance of tests/paper_reference.py."""
    task = paper_task(hand)
    assert task.parameters.strategy == "paper"
    found, log = paper_reference.paper_plan(hand, seed)
    assert found.success
    assert found.stats.candidates == PAPER_PLAN_CANDIDATES[seed]
    wanted = reference["seeds"][str(seed)]
    assert paper_reference.decisions(found, log) == wanted["decisions"]
    assert paper_reference.state_mismatches(found, wanted) == []


def test_the_reference_sees_a_changed_state(hand: HandModel, reference: dict[str, Any]) -> None:
    """A change of one joint angle at one sample beyond the tolerance is caught, and so is a
    changed decision; a change within the tolerance (one ulp) is not."""
    found, log = paper_reference.paper_plan(hand, 4)
    wanted = reference["seeds"]["4"]
    index = found.chain[1]
    node = found.tree[index]
    assert node.segment is not None

    def with_q(q: np.ndarray) -> Plan:
        assert node.segment is not None
        segment = replace(node.segment, samples=replace(node.segment.samples, q=q))
        tree = list(found.tree)
        tree[index] = replace(node, segment=segment)
        return replace(found, tree=tuple(tree))

    q = node.segment.samples.q.copy()
    n = q.size
    scale = float(np.max(np.abs(q)))
    q[3, 2] = np.nextafter(q[3, 2], np.inf)
    assert paper_reference.state_mismatches(with_q(q), wanted) == []
    q[3, 2] += 2.0 * n * paper_reference.RTOL * scale
    assert paper_reference.state_mismatches(with_q(q), wanted) != []
    changed = log[:5] + ("." if log[5] != "." else "c") + log[6:]
    assert paper_reference.decisions(found, changed) != wanted["decisions"]


def test_same_seed_same_bytes_in_two_processes(hand: HandModel) -> None:
    """On one machine a seed gives the same plan bit for bit, in this process (twice) and
    in a fresh interpreter."""
    seed = 4
    here = plan_hash(paper_reference.paper_plan(hand, seed)[0])
    assert plan_hash(paper_reference.paper_plan(hand, seed)[0]) == here
    script = (
        "import sys; sys.path[:0] = sys.argv[1].split(':');"
        "import paper_reference, test_strategies;"
        "from reorient.model.hand_model import HandModel;"
        "print(test_strategies.plan_hash("
        "paper_reference.paper_plan(HandModel.default(), int(sys.argv[2]))[0]))"
    )
    tests = f"{Path(__file__).parents[1]}:{Path(__file__).parent}"
    out = subprocess.run(
        [sys.executable, "-c", script, tests, str(seed)],
        capture_output=True, text=True, check=True, timeout=600,
    )  # fmt: skip
    assert out.stdout.strip() == here


def test_generate_subgoal_refuses_another_strategy(paper_task: Task) -> None:
    task = replace(paper_task, parameters=replace(paper_task.parameters, strategy="guided"))
    with pytest.raises(ReorientError, match="strategies.plan"):
        generate_subgoal(task, np.random.default_rng(0))


@pytest.mark.parametrize(
    ("changes", "match"),
    [({"strategy": "rrt"}, "unknown strategy 'rrt'"), ({"strategy": ""}, "paper, guided")],
)
def test_unknown_strategy_is_refused(changes: dict[str, str], match: str) -> None:
    with pytest.raises(ReorientError, match=match):
        PlannerParameters(**changes)  # type: ignore[arg-type]


def test_bad_guided_settings_are_refused() -> None:
    with pytest.raises(ReorientError, match="tournament must be >= 1, got 0"):
        GuidedSettings(tournament=0)
    with pytest.raises(ReorientError, match="screen must be >= 1 poses per candidate, got 0"):
        GuidedSettings(screen=0)
    for bad in (0.0, -0.1, math.nan):
        with pytest.raises(ReorientError, match="stage_angle must be > 0 rad"):
            GuidedSettings(stage_angle=bad)


# ---------------------------------------------------------------- the guided strategy

#: Goals (axis, angle [deg]) for which the guided strategy finds a plan within
#: GUIDED_BUDGET candidates (seed 0: 350 candidates) and the paper's strategy, with either
#: sampler, finds none within the same budget (seed 0; with the haar sampler not even
#: within 2000): axis 3 of ``reorient reach``'s goal axes.
#: 30 deg goals (axes drawn from seed 7) that the paper's strategy misses within the budget
#: with either sampler, found by guided at 320 and 480 (with the dynamic pass on every
#: candidate: 204 and 529; before candidate screening: 331 and 258).
HARD_GOALS = [
    ((0.11251663010909582, -0.9931591773409472, -0.031222690664738276), 30.0),
    ((-0.17846471749248885, -0.9621565782328234, 0.2059248978963709), 30.0),
]
GUIDED_BUDGET = 600


@pytest.fixture(scope="module")
def guided_paper_plan(hand: HandModel) -> Plan:
    """The paper's task planned by the guided strategy, seed 0."""
    task = goal_task(hand, (-0.5, 0.5, math.sqrt(0.5)), 30.0, "guided", 1000)
    found = plan(task, np.random.default_rng(0), seed=0)
    assert found.success, found.stats
    return found


def test_guided_plan_of_the_paper_task_is_valid(guided_paper_plan: Plan) -> None:
    assert all_checks_pass(guided_paper_plan) == []
    goal = guided_paper_plan.tree[guided_paper_plan.chain[-1]].config
    assert so3.geodesic_angle(goal.R_base_object, guided_paper_plan.task.R_base_goal) < 1e-9


def test_guided_same_seed_same_plan(hand: HandModel, guided_paper_plan: Plan) -> None:
    again = plan(guided_paper_plan.task, np.random.default_rng(0), seed=0)
    assert plan_hash(again) == plan_hash(guided_paper_plan)
    other = plan(guided_paper_plan.task, np.random.default_rng(1), seed=1)
    assert plan_hash(other) != plan_hash(guided_paper_plan)


def test_guided_tree_is_a_tree_of_valid_segments_within_the_step_limits(
    guided_paper_plan: Plan,
) -> None:
    found = guided_paper_plan
    params = found.task.parameters
    s = found.stats
    assert s.tree_nodes == len(found.tree) and s.candidates <= params.max_candidates
    assert s.intermediate_subgoals == len(found.chain) - 2
    for i, node in enumerate(found.tree[1:], start=1):
        assert 0 <= node.parent < i and node.segment is not None and node.segment.success
        if i == found.chain[-1]:
            continue  # the goal, reached from its parent by CONNECT(C, goal)
        parent = found.tree[node.parent].config
        assert so3.geodesic_angle(parent.R_base_object, node.config.R_base_object) <= (
            params.phi_max + 1e-9
        )
        assert np.linalg.norm(node.config.p_base_object - parent.p_base_object) <= (
            params.r_max + 1e-12
        )


@pytest.mark.parametrize(("axis", "angle"), HARD_GOALS)
def test_guided_finds_plans_where_the_paper_strategy_does_not(
    hand: HandModel, axis: tuple[float, float, float], angle: float
) -> None:
    for sampler in ("paper", "haar"):
        task = goal_task(hand, axis, angle, "paper", GUIDED_BUDGET)
        task = replace(task, parameters=replace(task.parameters, sampler=sampler))
        assert not generate_subgoal(task, np.random.default_rng(0)).success, sampler
    found = plan(goal_task(hand, axis, angle, "guided", GUIDED_BUDGET), np.random.default_rng(0))
    assert found.success, found.stats
    assert all_checks_pass(found) == []


def test_first_order_map_is_the_derivative_of_the_joints_along_a_segment(
    hand: HandModel, paper_task: Task
) -> None:
    """theta(end) - theta(start) (and eta's) of a real CONNECT segment is A (dx, R log(R^T
    R_B)) (and B (...)) to first order: the rates are linear in V_O and a segment moves
    along one constant twist direction, so the error is O(step^2): it falls 4x when the
    step halves."""
    start = paper_task.start
    A, B = first_order_map(hand, start)
    assert A.shape == (hand.n_joints, 6) and B.shape == (len(start.contacts), 5, 6)
    axis = np.array([0.3, -0.8, 0.52]) / np.linalg.norm([0.3, -0.8, 0.52])
    shift = np.array([1.0, -2.0, 0.5]) * 2e-2  # [m] per rad of rotation
    errors = []
    for step in (0.08, 0.04):  # rotation [rad]
        R_B = start.R_base_object @ so3.equivalent_axis_matrix(axis, step)
        x_B = start.p_base_object + shift * step
        result = connect(hand, start, R_B, x_B, connect_settings(paper_task))
        assert result.success and result.end is not None, result.failure
        twist = np.concatenate((x_B - start.p_base_object, start.R_base_object @ axis * step))
        for actual, predicted in (
            (result.end.q - start.q, A @ twist),
            (np.ravel(result.end.eta - start.eta), np.ravel(B @ twist)),
        ):
            assert np.linalg.norm(predicted) > 0.1 * step  # the joints (contacts) do move
            errors.append(float(np.linalg.norm(actual - predicted) / np.linalg.norm(actual)))
    assert max(errors) < 0.15
    assert errors[2] < 0.7 * errors[0] and errors[3] < 0.7 * errors[1]  # relative: ~ 0.5


#: 45 deg goals (axes 12 and 17 of ``reorient reach``'s goal axes) that the guided
#: strategy before candidate screening (tournament 16, no screen) misses within
#: SCREEN_BUDGET candidates (and still at 500; seed 0), found by the default settings
#: (screen 4, tournament 24) at 153 and 101.
SCREEN_GOALS = [
    ((0.9392901928606858, -0.2093546638850306, 0.271853928250672), 45.0),
    ((-0.4658670691833994, 0.31469027321367044, -0.8270053843810057), 45.0),
]
SCREEN_BUDGET = 200
UNSCREENED = GuidedSettings(tournament=16, failure_penalty=0.2, screen=1)


@pytest.mark.parametrize(("axis", "angle"), SCREEN_GOALS)
def test_screening_finds_plans_the_unscreened_search_misses(
    hand: HandModel, axis: tuple[float, float, float], angle: float
) -> None:
    task = goal_task(hand, axis, angle, "guided", SCREEN_BUDGET)
    unscreened = plan(task, np.random.default_rng(0), guided=UNSCREENED)
    assert not unscreened.success and unscreened.stats.candidates == SCREEN_BUDGET
    found = plan(task, np.random.default_rng(0))
    assert found.success, found.stats
    assert found.stats.candidates <= SCREEN_BUDGET
    assert all_checks_pass(found) == []
    again = plan(task, np.random.default_rng(0))
    assert plan_hash(again) == plan_hash(found)


# ---------------------------------------------------------------- stage goals


def test_stage_goals_are_equally_spaced_on_the_direct_path(hand: HandModel) -> None:
    start = initial_configuration(hand)
    R0, x0 = start.R_base_object, start.p_base_object
    axis = np.array([1.0, 2.0, -2.0]) / 3.0
    R_goal = R0 @ so3.equivalent_axis_matrix(axis, math.radians(45.0))
    x_goal = x0 + np.array([0.004, 0.0, 0.0])
    weight = math.radians(30.0) / 0.03  # 4 mm count as 4 deg: 49 deg in all
    poses = stage_goals(start, R_goal, x_goal, math.radians(10.0), weight)
    assert len(poses) == 5
    assert np.array_equal(poses[-1][0], R_goal)
    assert np.array_equal(poses[-1][1], x_goal)
    for i, (R, x) in enumerate(poses, start=1):
        so3.validate_rotation(R, "stage")
        rotvec = so3.log_map(R0.T @ R)  # on the geodesic: the goal's axis, i/5 of its angle
        np.testing.assert_allclose(rotvec, (i / 5) * math.radians(45.0) * axis, atol=1e-12)
        np.testing.assert_allclose(x, x0 + (i / 5) * (x_goal - x0), atol=1e-15)
    # One stage: within a stage angle, an exact multiple of it, or an infinite stage angle.
    assert len(stage_goals(start, R_goal, x_goal, math.radians(50.0), weight)) == 1
    assert len(stage_goals(start, R_goal, x_goal, math.inf, weight)) == 1
    R30 = R0 @ so3.equivalent_axis_matrix(axis, math.radians(30.0))
    assert len(stage_goals(start, R30, x0, math.radians(10.0), weight)) == 3


def test_a_staged_plan_reaches_every_stage_goal_and_is_valid(hand: HandModel) -> None:
    task = goal_task(hand, tuple(goal_axes(32)[16]), 60.0, "guided", 1000)  # type: ignore[arg-type]
    found = plan(task, np.random.default_rng(0))
    assert found.success, found.stats
    weight = task.parameters.phi_max / task.parameters.r_max
    poses = stage_goals(task.start, task.R_base_goal, task.p_base_goal, math.radians(10.0), weight)
    assert len(poses) == 6
    on_chain = [found.tree[k].config for k in found.chain]
    reached = [
        next(i for i, c in enumerate(on_chain)
             if so3.geodesic_angle(c.R_base_object, R) < 1e-9
             and float(np.linalg.norm(c.p_base_object - x)) < 1e-12)  # fmt: skip
        for R, x in poses
    ]
    assert reached == sorted(reached) and reached[-1] == len(on_chain) - 1
    # One tree of all the stages: parents first, the chain linked through them.
    assert all(n.parent < k for k, n in enumerate(found.tree))
    links = zip(found.chain[:-1], found.chain[1:], strict=True)
    assert all(found.tree[b].parent == a for a, b in links)
    assert all_checks_pass(found) == []
    assert plan_hash(plan(task, np.random.default_rng(0))) == plan_hash(found)


def test_stages_find_a_plan_the_one_tree_search_misses(hand: HandModel) -> None:
    """Axis 16 of ``reorient reach`` at 60 deg: the one-tree search misses it within 2000
    candidates for seeds 0-2; in stages of 10 deg seed 0 finds it at 835."""
    task = goal_task(hand, tuple(goal_axes(32)[16]), 60.0, "guided", 1000)  # type: ignore[arg-type]
    one_tree = plan(task, np.random.default_rng(0), guided=GuidedSettings(stage_angle=math.inf))
    assert not one_tree.success and one_tree.stats.candidates == 1000
    staged = plan(task, np.random.default_rng(0))
    assert staged.success and staged.stats.candidates <= 1000


# ---------------------------------------------------------------- costs and shortcutting


def test_torque_cost_is_the_integral_of_the_squared_torques(paper_plan: Plan) -> None:
    """Against the plan file's own samples, integrated with numpy's trapezoid rule."""
    data = plan_to_dict(paper_plan)
    t = np.asarray(data["trajectory"]["t"])
    tau = np.asarray(data["trajectory"]["torques"])
    segment = np.asarray(data["trajectory"]["segment"])
    expected = sum(
        float(np.trapezoid(np.sum(tau[segment == k] ** 2, axis=1), t[segment == k]))
        for k in range(int(segment.max()) + 1)
    )
    costs = plan_costs(paper_plan)
    assert costs["torque"] == pytest.approx(expected, rel=1e-12)
    assert costs["torque"] > 0.0
    n = len(paper_plan.segments)
    assert costs["duration"] == n * paper_plan.task.parameters.segment_time
    assert costs["subgoals"] == paper_plan.stats.intermediate_subgoals == n - 1
    assert segment_torque_cost(paper_plan.segments[0]) < costs["torque"]


@pytest.fixture(scope="module")
def shortcut_of_paper_plan(paper_plan: Plan) -> Plan:
    return shortcut_plan(paper_plan)


def test_shortcut_plan_is_valid_and_never_longer(
    paper_plan: Plan, shortcut_of_paper_plan: Plan
) -> None:
    short = shortcut_of_paper_plan
    assert short.success
    assert len(short.segments) <= len(paper_plan.segments)
    assert all_checks_pass(short) == []
    # Same start and goal; the chain is a chain of the (grown) tree.
    assert short.chain[0] == 0
    for parent, child in zip(short.chain[:-1], short.chain[1:], strict=True):
        assert short.tree[child].parent == parent
    goal = short.tree[short.chain[-1]].config
    assert so3.geodesic_angle(goal.R_base_object, paper_plan.task.R_base_goal) < 1e-9
    np.testing.assert_allclose(goal.p_base_object, paper_plan.task.p_base_goal, atol=1e-12)
    # The original tree is kept as it was; the new segments are appended.
    assert short.tree[: len(paper_plan.tree)] == paper_plan.tree
    assert short.stats.connect_calls >= paper_plan.stats.connect_calls


def test_shortcut_shortens_the_fixture_plan(
    paper_plan: Plan, shortcut_of_paper_plan: Plan
) -> None:
    """The seed-2 plan of the paper's task has runs that one segment can replace."""
    assert len(paper_plan.segments) >= 4
    assert len(shortcut_of_paper_plan.segments) < len(paper_plan.segments)


def test_shortcut_segments_join(shortcut_of_paper_plan: Plan) -> None:
    segments = shortcut_of_paper_plan.segments
    for before, after in zip(segments[:-1], segments[1:], strict=True):
        a, b = before.samples, after.samples
        np.testing.assert_array_equal(b.q[0], a.q[-1])
        np.testing.assert_array_equal(b.eta[0], a.eta[-1])
        np.testing.assert_allclose(b.R_base_object[0], a.R_base_object[-1], atol=1e-12)


def test_shortcut_with_torque_cost_does_not_raise_the_torque(paper_plan: Plan) -> None:
    short = shortcut_plan(paper_plan, "torque")
    assert plan_costs(short)["torque"] <= plan_costs(paper_plan)["torque"]
    assert len(short.segments) <= len(paper_plan.segments)


def test_unknown_cost_is_refused(paper_plan: Plan, paper_task: Task) -> None:
    with pytest.raises(ReorientError, match="unknown cost 'energy'"):
        shortcut_plan(paper_plan, "energy")
    with pytest.raises(ReorientError, match="duration, torque, subgoals"):
        best_of(paper_task, np.random.default_rng(0), 2, "energy")


@pytest.mark.parametrize("cost", COSTS)
def test_best_of_picks_the_least_cost_plan(hand: HandModel, cost: str) -> None:
    task = goal_task(hand, (0.0, 0.0, 1.0), 20.0, "guided", 300)
    best = best_of(task, np.random.default_rng(7), 3, cost, seed=7)
    assert best.success and best.stats.searches == 3
    # The three searches, made independently from the same spawned generators.
    costs = []
    for generator in np.random.default_rng(7).spawn(3):
        found = plan(task, generator)
        if found.success:
            costs.append(plan_costs(shortcut_plan(found, cost))[cost])
    assert costs, "no search found a plan"
    assert best.stats.cost_after[cost] == min(costs)
    assert plan_costs(best)[cost] == best.stats.cost_after[cost]
    assert best.stats.cost_after[cost] <= best.stats.cost_before[cost]
    assert all_checks_pass(best) == []


def test_best_of_one_is_the_plain_search(hand: HandModel) -> None:
    task = goal_task(hand, (0.0, 0.0, 1.0), 20.0, "guided", 300)
    plain = plan(task, np.random.default_rng(3))
    one = best_of(task, np.random.default_rng(3), 1, shortcut=False)
    assert plan_hash(one) == plan_hash(plain)
    assert one.stats.cost_before == one.stats.cost_after == {}
    shortcut = best_of(task, np.random.default_rng(3), 1)
    assert shortcut.stats.cost_before == plan_costs(plain)
    assert len(shortcut.segments) <= len(plain.segments)


# ---------------------------------------------------------------- the deferred dynamic pass


@pytest.mark.parametrize("seed", [1, 3])
def test_deferred_dynamics_gives_the_plan_of_full_connect_calls(hand: HandModel, seed: int) -> None:
    """Seeds 1 and 3 of the paper's task: no candidate fails CONNECT's dynamic pass, so
    running it only on the chain (the default) gives the very same plan, bit for bit
    (torques and contact forces included), as running it on every candidate."""
    task = goal_task(hand, (-0.5, 0.5, math.sqrt(0.5)), 30.0, "guided", 1000)
    deferred = plan(task, np.random.default_rng(seed))
    full = plan(task, np.random.default_rng(seed), guided=GuidedSettings(lazy_dynamics=False))
    assert deferred.success and full.success
    assert plan_hash(deferred) == plan_hash(full)
    for segment in deferred.segments:
        assert segment.samples.torques is not None and segment.samples.forces_base is not None
    assert all_checks_pass(deferred) == []
    # Nodes off the chain keep the kinematic pass only: CONNECT's dynamic pass ran fewer times.
    off_chain = [n.segment for k, n in enumerate(deferred.tree) if k not in deferred.chain]
    assert any(s is not None and s.samples.torques is None for s in off_chain)


def test_a_killed_node_leaves_the_tree_with_its_subtree(hand: HandModel) -> None:
    """The tree without the subtree of a node whose dynamic pass failed: parents and the
    chain re-indexed, nothing of the subtree left."""
    from reorient.search.strategies import _Tree

    start = paper_task(hand).start
    turn = start.R_base_object @ so3.equivalent_axis_matrix(np.array([0.0, 0.0, 1.0]), 0.05)
    step = connect(hand, start, turn, start.p_base_object)
    assert step.success
    tree = _Tree(start, 2)  # grows past its capacity below
    a = tree.add(0, step)  # 1
    b = tree.add(a, step)  # 2
    c = tree.add(0, step)  # 3
    d = tree.add(b, step)  # 4
    e = tree.add(c, step)  # 5
    tree.remaining[: len(tree.nodes)] = 1.0
    tree.kill(a)
    assert tree.dead[: len(tree.nodes)].tolist() == [False, True, True, False, True, False]
    assert np.isinf(tree.remaining[[a, b, d]]).all() and tree.remaining[c] == 1.0
    nodes, chain = tree.alive((0, c, e))
    assert [n.parent for n in nodes] == [-1, 0, 1] and chain == (0, 1, 2)
    assert nodes[2].config is tree.nodes[e].config


def test_a_chain_whose_dynamic_pass_fails_is_dropped_and_the_search_goes_on(
    hand: HandModel, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Segments of 0.175 s (fast enough for the torque limits to bind): the chain of a
    reached (stage) goal fails CONNECT's dynamic pass and leaves the tree; the search goes
    on to a plan, and it passes every check of ``validate``."""
    import reorient.search.strategies as strategies

    outcomes: list[bool] = []
    real = strategies.dynamic_pass

    def observed(*args: object) -> ConnectResult:
        result = real(*args)  # type: ignore[arg-type]
        outcomes.append(result.success)
        return result

    monkeypatch.setattr(strategies, "dynamic_pass", observed)
    params = PlannerParameters(
        max_candidates=200, sampler="haar", strategy="guided", segment_time=0.175
    )
    task = paper_task(hand, goal_angle=math.radians(30.0), parameters=params)
    found = plan(task, np.random.default_rng(5))
    assert found.success, found.stats
    assert outcomes.count(False) == 1 and outcomes[-1]
    assert all(n.segment is None or n.segment.success for n in found.tree)
    assert all(n.parent < k for k, n in enumerate(found.tree))
    for segment in found.segments:
        assert segment.samples.torques is not None
    assert all_checks_pass(found) == []
