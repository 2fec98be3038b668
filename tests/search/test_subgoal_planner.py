"""Tests of GENERATE_SUBGOAL (paper IV-A, Fig. 7; positional subgoals of section V).

Real plans come from the session fixture ``paper_plan`` (seed 2) and a few cheap searches;
the statistical tests of RANDOM_SUBGOAL / NEW_SUBGOAL replace CONNECT by a stand-in that
always connects to the candidate, so that thousands of draws cost nothing.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy import stats as scipy_stats

from reorient import so3
from reorient.connect.local_planner import ConnectResult, Failure, FailureReason
from reorient.errors import ReorientError
from reorient.model.configuration import Configuration
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import plan_to_dict, read_plan, write_plan
from reorient.plans.validation import validate_plan_file
from reorient.search import subgoal_planner
from reorient.search.sampling import haar_ball_angle_cdf
from reorient.search.subgoal_planner import (
    Plan,
    PlannerParameters,
    Task,
    generate_subgoal,
    paper_task,
)

FloatArray = NDArray[np.float64]

#: Significance level of every statistical test here: the false-alarm rate for a correct
#: planner and a random seed (the seeds are fixed, so a pass is reproducible).
ALPHA = 1e-3


# ---------------------------------------------------------------- helpers


@dataclass
class ConnectCall:
    """One CONNECT call seen by a spy: its start, target and result."""

    start: Configuration
    R_target: FloatArray
    x_target: FloatArray
    settings: Any
    success: bool
    reason: str | None


@contextmanager
def spy_connect(fake: Any = None) -> Iterator[list[ConnectCall]]:
    """Record every CONNECT call made by GENERATE_SUBGOAL (the real one unless ``fake``)."""
    calls: list[ConnectCall] = []
    real = subgoal_planner.connect
    inner = fake if fake is not None else real

    def spy(hand: HandModel, start: Configuration, R: Any, x: Any, settings: Any) -> Any:
        result = inner(hand, start, R, x, settings)
        reason = None if result.failure is None else result.failure.reason.value
        calls.append(
            ConnectCall(start, np.array(R), np.array(x), settings, bool(result.success), reason)
        )
        return result

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(subgoal_planner, "connect", spy)
        yield calls


def always_to_candidate(goal_R: FloatArray) -> Any:
    """A stand-in CONNECT: every candidate is reached exactly, the goal never is."""

    def fake(hand: HandModel, start: Configuration, R: Any, x: Any, settings: Any) -> Any:
        if np.array_equal(np.asarray(R), goal_R):
            failure = Failure(FailureReason.JOINT_RANGE, 0.0, "stand-in")
            return SimpleNamespace(success=False, failure=failure, end=None)
        end = Configuration(
            np.array(R), np.array(x), start.q.copy(), start.eta.copy(), start.contacts
        )
        return SimpleNamespace(success=True, failure=None, end=end)

    return fake


def with_parameters(task: Task, **changes: Any) -> Task:
    """``task`` with some planner parameters changed."""
    return replace(task, parameters=replace(task.parameters, **changes))


def failing_seed(task: Task, seeds: range = range(20)) -> int:
    """The first seed for which ``task`` (a small candidate limit) finds no plan."""
    for seed in seeds:
        if not generate_subgoal(task, np.random.default_rng(seed)).success:
            return seed
    raise AssertionError(f"every seed in {seeds} found a plan")


def without_wall_time(plan: Plan) -> str:
    data = plan_to_dict(plan)
    del data["stats"]["wall_time_s"]
    return json.dumps(data, allow_nan=False)


def successful_connections(plan: Plan) -> int:
    """CONNECT calls that succeeded: one per tree node after C_init."""
    return len(plan.tree) - 1


def assert_stats_add_up(plan: Plan) -> None:
    s = plan.stats
    candidate_successes = len(plan.tree) - 1 - (1 if plan.success else 0)
    assert s.tree_nodes == len(plan.tree) == 1 + candidate_successes + (1 if plan.success else 0)
    # The direct attempt, one per candidate, and one goal attempt after each new subgoal.
    assert s.connect_calls == 1 + s.candidates + candidate_successes
    assert sum(s.failures.values()) == s.connect_calls - successful_connections(plan)
    assert all(isinstance(k, str) and v > 0 for k, v in s.failures.items())
    assert set(s.failures) <= {r.value for r in FailureReason}
    assert s.intermediate_subgoals == (len(plan.chain) - 2 if plan.success else 0)
    assert 0 <= s.candidates <= plan.task.parameters.max_candidates
    assert s.wall_time_s > 0.0


@pytest.fixture(scope="module")
def spied_plan(paper_task: Task, paper_plan: Plan) -> tuple[Plan, list[ConnectCall]]:
    """The fixture's search run again with the same seed, every CONNECT call recorded."""
    with spy_connect() as calls:
        plan = generate_subgoal(
            paper_task, np.random.default_rng(paper_plan.seed), seed=paper_plan.seed
        )
    return plan, calls


@pytest.fixture(scope="module")
def failed_plan(paper_task: Task) -> Plan:
    """An unsuccessful search: the paper's task with a candidate limit of 1."""
    task = with_parameters(paper_task, max_candidates=1)
    seed = failing_seed(task)
    plan = generate_subgoal(task, np.random.default_rng(seed), seed=seed)
    assert not plan.success
    return plan


# ---------------------------------------------------------------- a real plan


def test_fixed_seed_finds_a_plan_that_passes_validate(paper_plan: Plan, tmp_path: Path) -> None:
    assert paper_plan.success
    assert not paper_plan.stats.direct_connection  # as in the paper: never direct
    path = write_plan(tmp_path / "plan.json", paper_plan)
    results = validate_plan_file(read_plan(path))
    assert len(results) >= 10
    failed = [(r.name, r.worst, r.limit) for r in results if not r.passed]
    assert failed == []


def test_chain_runs_from_c_init_to_the_goal_through_tree_parents(
    paper_plan: Plan, paper_task: Task
) -> None:
    tree, chain = paper_plan.tree, paper_plan.chain
    assert chain[0] == 0 and tree[0].parent == -1 and tree[0].segment is None
    assert tree[0].config is paper_task.start
    assert chain[-1] == len(tree) - 1  # the goal is the node added last
    assert len(set(chain)) == len(chain) >= 3  # not direct: at least one intermediate subgoal
    for parent, child in zip(chain[:-1], chain[1:], strict=True):
        assert tree[child].parent == parent
    for i, node in enumerate(tree[1:], start=1):
        assert 0 <= node.parent < i  # a tree: every parent was added before its child
        assert node.segment is not None and node.segment.success
        assert node.segment.end is node.config
    goal = tree[chain[-1]].config
    assert so3.geodesic_angle(goal.R_base_object, paper_task.R_base_goal) <= 1e-9
    np.testing.assert_allclose(goal.p_base_object, paper_task.p_base_goal, rtol=0, atol=1e-9)
    assert len(paper_plan.segments) == len(chain) - 1
    assert all(
        seg is tree[i].segment for seg, i in zip(paper_plan.segments, chain[1:], strict=True)
    )


def test_every_segment_starts_at_its_parent_and_ends_at_its_node(paper_plan: Plan) -> None:
    for node in paper_plan.tree[1:]:
        assert node.segment is not None
        s, start, end = node.segment.samples, paper_plan.tree[node.parent].config, node.config
        np.testing.assert_allclose(s.q[0], start.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s.R_base_object[0], start.R_base_object, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s.p_base_object[0], start.p_base_object, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s.q[-1], end.q, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s.R_base_object[-1], end.R_base_object, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s.p_base_object[-1], end.p_base_object, rtol=0, atol=1e-12)


def test_consecutive_segments_join(paper_plan: Plan) -> None:
    segments = paper_plan.segments
    assert len(segments) >= 2
    for before, after in zip(segments[:-1], segments[1:], strict=True):
        a, b = before.samples, after.samples
        assert a.t[0] == 0.0 and b.t[0] == 0.0
        assert a.t[-1] == pytest.approx(paper_plan.task.parameters.segment_time, abs=1e-12)
        np.testing.assert_allclose(b.q[0], a.q[-1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.R_base_object[0], a.R_base_object[-1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.p_base_object[0], a.p_base_object[-1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(b.eta[0], a.eta[-1], rtol=0, atol=1e-12)


def test_stats_add_up(paper_plan: Plan, failed_plan: Plan) -> None:
    assert paper_plan.stats.intermediate_subgoals == len(paper_plan.chain) - 2
    assert_stats_add_up(paper_plan)
    assert_stats_add_up(failed_plan)


def test_stats_agree_with_the_connect_calls_actually_made(
    spied_plan: tuple[Plan, list[ConnectCall]], paper_task: Task
) -> None:
    plan, calls = spied_plan
    s = plan.stats
    assert s.connect_calls == len(calls)
    assert s.failures == dict(Counter(c.reason for c in calls if not c.success))
    assert s.tree_nodes == 1 + sum(c.success for c in calls)
    # Step 1 is the direct attempt from C_init to the goal, and it failed.
    assert calls[0].start is paper_task.start and not calls[0].success
    np.testing.assert_array_equal(calls[0].R_target, paper_task.R_base_goal)
    # After each successful candidate comes exactly one attempt at the goal (step 6).
    goal_attempts = [np.array_equal(c.R_target, paper_task.R_base_goal) for c in calls]
    candidates = [c for c, to_goal in zip(calls, goal_attempts, strict=True) if not to_goal]
    assert len(candidates) == s.candidates
    for k, call in enumerate(calls[:-1]):
        if not goal_attempts[k] and call.success:
            assert goal_attempts[k + 1]
    assert goal_attempts[-1] and calls[-1].success
    # The goal attempt starts from the subgoal just reached.
    assert calls[-1].start is plan.tree[-2].config


def test_stats_of_a_failed_search_agree_with_the_connect_calls(paper_task: Task) -> None:
    task = with_parameters(paper_task, max_candidates=4)
    seed = failing_seed(task)
    with spy_connect() as calls:
        plan = generate_subgoal(task, np.random.default_rng(seed), seed=seed)
    assert not plan.success and plan.stats.candidates == 4
    assert plan.stats.connect_calls == len(calls)
    assert plan.stats.failures == dict(Counter(c.reason for c in calls if not c.success))
    assert plan.stats.tree_nodes == 1 + sum(c.success for c in calls)
    assert_stats_add_up(plan)


def test_progress_is_reported_after_every_candidate(paper_task: Task) -> None:
    seen: list[tuple[int, int, int]] = []
    task = with_parameters(paper_task, max_candidates=5)
    plan = generate_subgoal(task, np.random.default_rng(0), progress=lambda *a: seen.append(a))
    assert [c for c, _, _ in seen] == list(range(1, plan.stats.candidates + 1))
    assert seen[-1] == (plan.stats.candidates, plan.stats.tree_nodes, plan.stats.connect_calls)


def test_same_seed_same_plan_bit_for_bit(
    paper_plan: Plan, spied_plan: tuple[Plan, list[ConnectCall]]
) -> None:
    again, _ = spied_plan
    assert without_wall_time(again) == without_wall_time(paper_plan)
    assert again.chain == paper_plan.chain


def _tree_poses(plan: Plan) -> list[Any]:
    return [(n.parent, n.config.R_base_object.tolist(), n.config.p_base_object.tolist())
            for n in plan.tree]  # fmt: skip


def test_different_seed_different_tree(paper_task: Task, paper_plan: Plan) -> None:
    assert paper_plan.seed is not None
    task = with_parameters(paper_task, max_candidates=10)
    same = generate_subgoal(task, np.random.default_rng(paper_plan.seed))
    other = generate_subgoal(task, np.random.default_rng(paper_plan.seed + 1))
    # The first 10 candidates of the fixture's search grow the same tree ...
    assert len(same.tree) >= 2
    assert _tree_poses(same) == _tree_poses(paper_plan)[: len(same.tree)]
    # ... and another seed grows another one.
    assert len(other.tree) >= 2
    assert _tree_poses(other)[1:] != _tree_poses(same)[1 : len(other.tree)]


# ---------------------------------------------------------------- failure


def test_failed_search_returns_c_init_alone(failed_plan: Plan) -> None:
    assert failed_plan.success is False
    assert failed_plan.chain == (0,)
    assert failed_plan.segments == []
    assert failed_plan.stats.candidates == 1
    assert failed_plan.stats.intermediate_subgoals == 0
    assert not failed_plan.stats.direct_connection


def test_failed_search_writes_a_file_without_trajectory(failed_plan: Plan, tmp_path: Path) -> None:
    path = write_plan(tmp_path / "failed.json", failed_plan)
    data = json.loads(path.read_text())
    assert data["success"] is False
    start = failed_plan.task.start
    assert data["subgoals"] == [
        {"R": start.R_base_object.tolist(), "x": start.p_base_object.tolist(),
         "q": start.q.tolist()}
    ]  # fmt: skip
    assert len(data["tree"]) == failed_plan.stats.tree_nodes
    assert data["trajectory"] and all(v == [] for v in data["trajectory"].values())
    assert data["stats"]["candidates"] == 1
    assert read_plan(path).n_samples == 0


# ---------------------------------------------------------------- RANDOM_SUBGOAL, NEW_SUBGOAL


def test_every_new_subgoal_lies_within_phi_max_and_r_max_of_its_parent(paper_plan: Plan) -> None:
    params = paper_plan.task.parameters
    goal_index = paper_plan.chain[-1]
    checked = 0
    for i, node in enumerate(paper_plan.tree[1:], start=1):
        if i == goal_index:
            continue  # reached by CONNECT(C_new, goal), not drawn by NEW_SUBGOAL
        parent = paper_plan.tree[node.parent].config
        angle = so3.geodesic_angle(parent.R_base_object, node.config.R_base_object)
        distance = float(np.linalg.norm(node.config.p_base_object - parent.p_base_object))
        assert angle <= params.phi_max + 1e-9, (i, angle)
        assert distance <= params.r_max + 1e-12, (i, distance)
        checked += 1
    assert checked == len(paper_plan.tree) - 2


def _fake_search(task: Task, seed: int) -> tuple[Plan, list[ConnectCall]]:
    """A search where every candidate connects and the goal never does."""
    goal_R = np.asarray(task.R_base_goal, dtype=np.float64)
    with spy_connect(always_to_candidate(goal_R)) as calls:
        plan = generate_subgoal(task, np.random.default_rng(seed))
    return plan, calls


def test_random_subgoal_picks_an_existing_subgoal_uniformly(paper_task: Task) -> None:
    n = 600
    plan, calls = _fake_search(with_parameters(paper_task, max_candidates=n), seed=11)
    assert not plan.success and plan.stats.candidates == n and len(plan.tree) == n + 1
    assert plan.stats.connect_calls == 1 + 2 * n
    index_of = {id(node.config): i for i, node in enumerate(plan.tree)}
    picks = [index_of[id(c.start)] for c in calls[1::2]]  # the candidate calls
    assert [node.parent for node in plan.tree[1:]] == picks
    # Candidate k chooses among the k nodes present: a uniform index on 0..k-1. The
    # randomized probability integral transform makes all picks one U(0, 1) sample.
    jitter = np.random.default_rng(12).random(n)
    u = (np.asarray(picks) + jitter) / np.arange(1, n + 1)
    assert scipy_stats.kstest(u, "uniform").pvalue > ALPHA
    # The law is not just "any node": the root and the newest node are not favoured.
    assert picks.count(0) < 20
    assert sum(p == k for k, p in enumerate(picks)) < 20


@pytest.mark.parametrize("sampler", ["paper", "haar"])
def test_new_subgoal_draws_the_chosen_law_around_the_picked_subgoal(
    paper_task: Task, sampler: str
) -> None:
    phi_max, r_max, n = math.radians(20.0), 0.01, 600
    task = with_parameters(
        paper_task, max_candidates=n, phi_max=phi_max, r_max=r_max, sampler=sampler
    )
    plan, calls = _fake_search(task, seed=21)
    candidate_calls = calls[1::2]
    assert len(candidate_calls) == n
    angles = np.array(
        [so3.geodesic_angle(c.start.R_base_object, c.R_target) for c in candidate_calls]
    )
    offsets = np.array([c.x_target - c.start.p_base_object for c in candidate_calls])
    distances = np.linalg.norm(offsets, axis=1)
    assert angles.max() <= phi_max + 1e-12 and distances.max() <= r_max + 1e-15
    if sampler == "paper":  # |phi| uniform on [0, phi_max]
        assert scipy_stats.kstest(angles / phi_max, "uniform").pvalue > ALPHA
    else:  # Haar in the ball: density ~ 1 - cos(phi)
        pvalue = scipy_stats.kstest(angles, lambda a: haar_ball_angle_cdf(a, phi_max)).pvalue
        assert pvalue > ALPHA
    # x_new uniform in the ball: (r / r_max)^3 ~ U(0, 1) and the direction's z ~ U(-1, 1).
    assert scipy_stats.kstest((distances / r_max) ** 3, "uniform").pvalue > ALPHA
    z = offsets[:, 2] / distances
    assert scipy_stats.kstest((z + 1.0) / 2.0, "uniform").pvalue > ALPHA
    # CONNECT runs with the planner's segment time and a workspace centred on x_init.
    for c in calls[:3]:
        assert c.settings.segment_time == task.parameters.segment_time
        np.testing.assert_array_equal(c.settings.workspace_center, task.start.p_base_object)
        assert c.settings.workspace_radius == task.parameters.workspace_radius


def test_the_two_samplers_differ(paper_task: Task) -> None:
    """The --sampler option reaches NEW_SUBGOAL: the same seed gives other candidates."""
    n = 400
    paper, paper_calls = _fake_search(with_parameters(paper_task, max_candidates=n), seed=3)
    haar, haar_calls = _fake_search(
        with_parameters(paper_task, max_candidates=n, sampler="haar"), seed=3
    )
    a = [so3.geodesic_angle(c.start.R_base_object, c.R_target) for c in paper_calls[1::2]]
    b = [so3.geodesic_angle(c.start.R_base_object, c.R_target) for c in haar_calls[1::2]]
    # Haar puts more mass near phi_max than the paper's uniform angle does.
    assert scipy_stats.ks_2samp(a, b).pvalue < ALPHA
    assert np.mean(b) > np.mean(a)


def test_haar_sampler_finds_a_valid_plan(paper_task: Task, tmp_path: Path) -> None:
    task = with_parameters(paper_task, sampler="haar", max_candidates=400)
    plan = next(
        (p for seed in (4, 1, 6, 3) if (p := generate_subgoal(task, np.random.default_rng(seed),
                                                             seed=seed)).success),
        None,
    )  # fmt: skip
    assert plan is not None, "no haar plan within 400 candidates for seeds 4, 1, 6, 3"
    assert_stats_add_up(plan)
    params = plan.task.parameters
    for i, node in enumerate(plan.tree[1:-1], start=1):
        parent = plan.tree[node.parent].config
        assert so3.geodesic_angle(parent.R_base_object, node.config.R_base_object) <= (
            params.phi_max + 1e-9
        ), i
    path = write_plan(tmp_path / "haar.json", plan)
    pf = read_plan(path)
    assert pf.task["sampler"] == "haar"
    assert all(r.passed for r in validate_plan_file(pf))


# ---------------------------------------------------------------- bad parameters


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"phi_max": math.pi + 1e-6}, "phi_max"),
        ({"phi_max": -0.1}, "phi_max"),
        ({"phi_max": math.nan}, "phi_max"),
        ({"r_max": -0.001}, "r_max"),
        ({"r_max": math.inf}, "r_max"),
        ({"segment_time": 0.0}, "segment time"),
        ({"max_candidates": 0}, "max candidates"),
        ({"max_candidates": -5}, "max candidates"),
        ({"sampler": "uniform"}, "uniform"),
    ],
)
def test_bad_parameters_raise_reorient_error(changes: dict[str, Any], match: str) -> None:
    with pytest.raises(ReorientError, match=match):
        PlannerParameters(**changes)


def test_boundary_parameters_are_accepted() -> None:
    PlannerParameters(phi_max=math.pi, r_max=0.0, max_candidates=1, sampler="haar")
    PlannerParameters(phi_max=0.0)


@pytest.mark.parametrize(
    ("axis", "angle"),
    [((0.0, 0.0, 0.0), 0.5), ((math.nan, 0.0, 1.0), 0.5), ((0.0, 0.0, 1.0), math.pi + 1e-6),
     ((0.0, 0.0, 1.0), -0.1)],
)  # fmt: skip
def test_bad_goal_raises_reorient_error(
    hand: HandModel, axis: tuple[float, float, float], angle: float
) -> None:
    with pytest.raises(ReorientError):
        paper_task(hand, goal_axis=axis, goal_angle=angle)


def test_bad_goal_pose_in_task_raises(paper_task: Task) -> None:
    with pytest.raises(ReorientError):
        replace(paper_task, R_base_goal=2.0 * np.eye(3))
    with pytest.raises(ReorientError):
        replace(paper_task, p_base_goal=np.array([0.0, math.nan, 0.3]))


def test_connect_results_are_real_connect_results(paper_plan: Plan) -> None:
    """The tree stores CONNECT's own results (samples with forces and torques)."""
    for node in paper_plan.tree[1:]:
        assert isinstance(node.segment, ConnectResult)
        assert node.segment.samples.torques is not None
