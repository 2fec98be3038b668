"""CONNECT on a hand from MuJoCo Menagerie: Allegro's capsule fingertips on the ellipsoid.

The grasp comes from ``reorient grasp`` (a real synthesis, seed 0); the checks are against
geometry (MuJoCo's own ``mj_geomDistance``, the surfaces' implicit equations) and eq. (6).
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from model_paths import ALLEGRO_SCENE as SCENE  # noqa: E402
from reorient import cli, so3
from reorient.connect.local_planner import (
    PLAN_FRICTION_MARGIN,
    ConnectResult,
    ConnectSettings,
    connect,
)
from reorient.model.configuration import initial_configuration
from reorient.model.contact_kinematics import NULLSPACE_BAND, nullspace_motion
from reorient.model.hand_model import DEFAULT_NULLSPACE_GAIN, HandModel
from reorient.model.layouts import N_STATIC
from reorient.model.model_io import ModelSource
from reorient.plans.plan_file import plan_from_dict, plan_to_dict, read_plan, write_plan
from reorient.plans.validation import validate_plan_file
from reorient.search.subgoal_planner import PlannerParameters, generate_subgoal, paper_task

pytestmark = pytest.mark.skipif(not SCENE.is_file(), reason=f"{SCENE} not present")
SETTINGS = ConnectSettings(workspace_radius=0.03)


@pytest.fixture(scope="module")
def grasp_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("allegro") / "grasp.xml"
    argv = ["grasp", "--model", str(SCENE), "--torque-limit", "0.7", "--seed", "0"]
    assert cli.main([*argv, "--out", str(out)]) == 0
    return out


def _hand(grasp_file: Path, gain: float | None = None) -> HandModel:
    """The synthesized grasp's hand; ``gain`` None: the default null-space gain."""
    options = {} if gain is None else {"nullspace_gain": gain}
    return HandModel.from_xml_path(grasp_file, keyframe="grasp", torque_limit=0.7, **options)


def _turn(hand: HandModel, axis: tuple[float, float, float], deg: float) -> ConnectResult:
    c = initial_configuration(hand)
    R_B = c.R_base_object @ so3.exp_map(math.radians(deg) * np.asarray(axis, dtype=float))
    return connect(hand, c, R_B, c.p_base_object, SETTINGS)


def test_description_of_the_synthesized_grasp(grasp_file: Path) -> None:
    hand = _hand(grasp_file)
    desc = hand.description
    assert desc.contacts_from == "touching" and desc.n_fingers == 4 and desc.n_joints == 16
    assert [f.contact_geom_type for f in desc.fingers] == ["capsule"] * 4
    assert desc.object_geom_type == "ellipsoid"


def test_rolling_on_capsules_keeps_every_contact_on_both_surfaces(grasp_file: Path) -> None:
    hand = _hand(grasp_file)
    result = _turn(hand, (1.0, 0.0, 0.0), 15.0)
    assert result.success, result.failure
    s = result.samples
    m, d = hand.model, mujoco.MjData(hand.model)
    a, b, c = m.geom_size[hand.object_geom_id]
    for k in range(len(s.t)):
        hand.set_state(s.q[k], s.R_base_object[k], s.p_base_object[k])
        d.qpos[:] = hand.data.qpos
        mujoco.mj_kinematics(m, d)
        for i, g in enumerate(hand.contact_geom_ids):
            # MuJoCo's distance between the capsule and the ellipsoid: touching (the gap
            # tolerance of CONNECT's drift correction, 10 um).
            gap = mujoco.mj_geomDistance(m, d, int(g), hand.object_geom_id, 0.1, None)
            assert abs(gap) < SETTINGS.gap_tolerance, (k, i, gap)
            # The recorded point is on the ellipsoid (its implicit equation) ...
            p = s.R_base_object[k].T @ (s.contact_points[k, i] - s.p_base_object[k])
            assert abs((p[0] / a) ** 2 + (p[1] / b) ** 2 + (p[2] / c) ** 2 - 1.0) < 1e-9
            # ... and on the capsule: at distance r from its axis segment.
            R_g, p_g = d.geom_xmat[g].reshape(3, 3), d.geom_xpos[g]
            local = R_g.T @ (s.contact_points[k, i] - p_g)
            r, h = m.geom_size[g, 0], m.geom_size[g, 1]
            axis_point = np.array([0.0, 0.0, np.clip(local[2], -h, h)])
            assert abs(np.linalg.norm(local - axis_point) - r) < SETTINGS.gap_tolerance
    assert result.worst["eq6_residual"] < SETTINGS.residual_tolerance
    assert np.all(s.qd[0] == 0.0) and np.all(s.qd[-1] == 0.0)


def _band_cost_in(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """The null-space motion's joint-limit cost h (nullspace_motion's docstring)."""
    r, mid = 0.5 * (hi - lo), 0.5 * (hi + lo)
    b = 2.0 * NULLSPACE_BAND * r
    m = r - np.abs(q - mid)
    return float(np.sum(r * np.clip(b - m, 0.0, None) ** 3 / (3.0 * b**3)))


def _band_cost(hand: HandModel, q: np.ndarray) -> float:
    return _band_cost_in(q, hand.joint_range[:, 0], hand.joint_range[:, 1])


def _margin(hand: HandModel, q: np.ndarray) -> float:
    lo, hi = hand.joint_range[:, 0], hand.joint_range[:, 1]
    return float(np.min(np.minimum(q - lo, hi - q)))


def test_nullspace_motion_is_the_projected_gradient_of_the_band_cost() -> None:
    """qd gains (I - J^+ J) z with z = -k s grad h: against a central difference of h, and
    nothing outside the band (the paper's pseudo-inverse solution there)."""
    rng = np.random.default_rng(3)
    nq, k, scale = 6, 1.5, 0.03
    lo, hi = -rng.uniform(0.5, 1.5, nq), rng.uniform(0.5, 1.5, nq)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    params = np.zeros(N_STATIC + 3 + 2 * nq)
    params[N_STATIC], params[N_STATIC + 1] = k, scale
    params[N_STATIC + 2 : N_STATIC + 2 + nq] = mid
    params[N_STATIC + 2 + nq : N_STATIC + 2 + 2 * nq] = half
    params[N_STATIC + 2 + 2 * nq] = NULLSPACE_BAND
    V = np.array([0.01, 0.0, -0.02, 0.3, -0.1, 0.2])
    speed = float(np.linalg.norm(V[3:]) + np.linalg.norm(V[:3]) / scale)
    J = rng.normal(size=(4, nq))

    def h(q: np.ndarray) -> float:
        return _band_cost_in(q, lo, hi)

    # near the limits (inside the band) and in the middle (outside it)
    for q in (lo + 0.1 * (hi - lo) * rng.uniform(0.2, 1.0, nq), mid + 0.05 * (hi - lo)):
        grad = np.array([(h(q + 1e-6 * e) - h(q - 1e-6 * e)) / 2e-6 for e in np.eye(nq)])
        z = -k * speed * grad
        expected = z - np.linalg.pinv(J) @ (J @ z)
        qd = np.zeros(nq)
        nullspace_motion(J, params, q, V, qd)
        np.testing.assert_allclose(qd, expected, rtol=0, atol=1e-7 * (1 + np.abs(z).max()))
        assert np.abs(J @ qd).max() < 1e-12 * (1 + np.abs(z).max())
    assert not np.any(qd)  # the middle: no motion
    qd = np.zeros(nq)
    nullspace_motion(J, params, lo + 0.01, np.zeros(6), qd)  # the object at rest: none
    assert not np.any(qd)


def test_nullspace_motion_keeps_eq6_and_moves_away_from_joint_limits(grasp_file: Path) -> None:
    """A 25 deg turn about y brings joints into the band; gain 2 keeps them farther from
    their limits than the pseudo-inverse solution, on the same object trajectory."""
    plain = _turn(_hand(grasp_file, 0.0), (0.0, 1.0, 0.0), 25.0)
    hand = _hand(grasp_file, 2.0)
    steered = _turn(hand, (0.0, 1.0, 0.0), 25.0)
    assert plain.success and steered.success
    # Both satisfy eq. (6) (the null-space term adds nothing to J_A theta_dot) ...
    assert steered.worst["eq6_residual"] < SETTINGS.residual_tolerance
    # ... and start and end at rest (the term is scaled by the object's speed) ...
    assert np.all(steered.samples.qd[0] == 0.0) and np.all(steered.samples.qd[-1] == 0.0)
    # ... but the steered hand ends farther from its joint limits.
    q_plain, q_steered = plain.samples.q[-1], steered.samples.q[-1]
    assert _band_cost(hand, q_plain) > 0.0
    assert _band_cost(hand, q_steered) < 0.8 * _band_cost(hand, q_plain)
    assert min(_margin(hand, q) for q in steered.samples.q) > min(
        _margin(hand, q) for q in plain.samples.q
    )
    # The object follows the same trajectory either way.
    assert np.allclose(plain.samples.R_base_object, steered.samples.R_base_object, atol=1e-12)


def test_a_30_degree_goal_is_planned_on_the_allegro_hand(
    grasp_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    hand = _hand(grasp_file)
    task = paper_task(
        hand,
        goal_axis=(0.29, 0.7, 0.66),
        goal_angle=math.radians(30.0),
        parameters=PlannerParameters(r_max=0.01, max_candidates=1000, workspace_radius=0.03),
    )
    plan = generate_subgoal(task, np.random.default_rng(0), seed=0)
    assert plan.success, plan.stats.failures
    final = plan.segments[-1].samples.R_base_object[-1]
    assert so3.rotation_angle(final.T @ task.R_base_goal) < 1e-9
    # The plan file alone, in a folder without the model or its meshes, validates: every
    # check, including the torques against MuJoCo's mj_inverse (Allegro's joints have
    # damping, which the planned torques must overcome) and the cones along the capsules'
    # normals.
    alone = tmp_path / "elsewhere"
    alone.mkdir()
    write_plan(alone / "plan.json", plan)
    monkeypatch.chdir(alone)
    checks = validate_plan_file(read_plan(alone / "plan.json"))
    assert [c.name for c in checks if not c.passed] == []
    assert len(read_plan(alone / "plan.json").model["assets"]) == 11  # the hand's meshes
    # The null-space gain of a redundant hand is recorded (the default: 1).
    assert read_plan(alone / "plan.json").task["nullspace_gain"] == DEFAULT_NULLSPACE_GAIN


def test_the_null_space_motion_changes_a_redundant_hands_plan_not_the_papers(
    grasp_file: Path,
) -> None:
    """A positive gain moves the Allegro hand's joints (16 joints, 12 rows) but leaves the
    paper's hand (9 joints, 9 rows: no null space) bit for bit as with gain 0."""
    allegro = _hand(grasp_file, 0.0)
    start = initial_configuration(allegro)
    R_goal = start.R_base_object @ so3.exp_map(math.radians(15.0) * np.array([0.0, 1.0, 0.0]))
    pinv = connect(allegro, start, R_goal, start.p_base_object, SETTINGS)
    allegro.set_nullspace_gain(1.0)  # the same hand and start: no stale contact system
    steered = connect(allegro, start, R_goal, start.p_base_object, SETTINGS)
    assert steered.success and pinv.success
    assert not np.allclose(steered.samples.q, pinv.samples.q)
    paper = HandModel.default()
    paper.set_nullspace_gain(1.0)
    c = initial_configuration(paper)
    R_B = c.R_base_object @ so3.exp_map(math.radians(20.0) * np.array([0.0, 0.6, 0.8]))
    with_gain = connect(paper, c, R_B, c.p_base_object)
    paper.set_nullspace_gain(0.0)
    without = connect(paper, c, R_B, c.p_base_object)
    assert with_gain.success and without.success
    assert np.array_equal(with_gain.samples.q, without.samples.q)
    assert np.array_equal(with_gain.samples.torques, without.samples.torques)


def test_position_servos_apply_the_planned_torques(grasp_file: Path) -> None:
    """ctrl from PhysicsRun's affine map: MuJoCo's own actuator force is the torque asked."""
    from reorient.execution.simulation import ContactParameters, PhysicsRun

    hand = _hand(grasp_file)
    run = PhysicsRun(
        {"xml": hand.xml, "assets": ModelSource(hand.xml, hand.assets).assets_to_json(),
         "contact_geoms": list(hand.description.contact_geoms), "keyframe": "grasp",
         "torque_limit": 0.7},
        ContactParameters(),
    )  # fmt: skip
    c = initial_configuration(hand)
    run.reset(c.q, c.R_base_object, c.p_base_object)
    tau = np.linspace(-0.05, 0.05, hand.n_joints)
    run.begin_step()
    run.end_step(tau)  # writes ctrl, then mj_step2: actuation at the step's start, integration
    # MuJoCo's own actuator forces of that step (mj_fwdActuation), in joint space.
    dofs = [j.dof_adr for j in run.hand.description.joints]
    np.testing.assert_allclose(run.hand.data.qfrc_actuator[dofs], tau, atol=1e-12)


def test_a_plan_executes_in_mujoco_on_the_allegro_hand(grasp_file: Path) -> None:
    from reorient.execution.simulation import simulate_plan

    hand = _hand(grasp_file)
    task = paper_task(
        hand,
        goal_axis=(0.0, 1.0, 0.0),
        goal_angle=math.radians(20.0),
        # With the planner's friction margin, as `reorient plan` plans: forces on the cone's
        # edge (margin 0) let the light ellipsoid slip out in MuJoCo.
        parameters=PlannerParameters(
            r_max=0.01, max_candidates=500, workspace_radius=0.03,
            connect=ConnectSettings(friction_margin=PLAN_FRICTION_MARGIN),
        ),
    )
    plan = generate_subgoal(task, np.random.default_rng(0), seed=0)
    assert plan.success, plan.stats.failures
    result = simulate_plan(plan_from_dict(plan_to_dict(plan)))
    assert not result.dropped
    assert result.final_orientation_error_deg < 2.0


def test_video_and_report_draw_any_hand(
    grasp_file: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from PIL import Image

    hand = _hand(grasp_file)
    task = paper_task(
        hand, goal_axis=(0.0, 1.0, 0.0), goal_angle=math.radians(20.0),
        parameters=PlannerParameters(r_max=0.01, max_candidates=500, workspace_radius=0.03),
    )  # fmt: skip
    plan = generate_subgoal(task, np.random.default_rng(0), seed=0)
    assert plan.success
    path = write_plan(tmp_path / "plan.json", plan)
    gif = tmp_path / "plan.gif"
    assert cli.main(["video", str(path), "--out", str(gif), "--size", "160x120", "--fps", "4"]) == 0
    with Image.open(gif) as image:
        assert image.size == (160, 120) and image.n_frames >= 4
    capsys.readouterr()
    # The report draws any hand too (tests/media/test_report.py checks its figures' data).
    assert cli.main(["report", str(path), "--out", str(tmp_path / "report"), "--no-simulate"]) == 0
    assert (tmp_path / "report" / "fig12_contact_paths.png").is_file()


def test_contact_points_and_object_correction_on_capsule_fingertips(grasp_file: Path) -> None:
    """``HandModel.contact_points`` finds each capsule contact on both surfaces, and the
    closed-loop object correction moves every contact point by the rigid-body displacement
    it asks for (to first order, with the damping's shrinkage), through each finger's own
    joints (4 per finger here, not the paper's 3)."""
    from reorient.execution.controllers import ObjectGains, object_correction
    from reorient.model.hand_model import contact_jacobian

    hand = _hand(grasp_file)
    c = initial_configuration(hand)
    hand.set_state(c.q, c.R_base_object, c.p_base_object)
    points, normals = hand.contact_points()
    for i in range(hand.n_fingers):
        assert abs(hand.contact_object_distance(i)) < 1e-4  # the synthesized grasp touches
        excess, normal = hand.finger_surface_at(i, points[i])
        assert excess < 2e-4
        assert float(normal @ normals[i]) > 1.0 - 1e-9
    gains = ObjectGains(damping=1e-4, position=True)
    dx = np.array([0.0005, -0.0003, 0.0002])
    dq = object_correction(hand, c.R_base_object, c.p_base_object + dx, c.R_base_object,
                           c.p_base_object, gains)  # fmt: skip
    J = contact_jacobian(hand, points)
    assert J.shape == (3 * hand.n_fingers, hand.n_joints)
    moved = (J @ dq).reshape(hand.n_fingers, 3)
    np.testing.assert_allclose(moved, np.tile(dx, (hand.n_fingers, 1)), atol=2e-6)
    for f in range(hand.n_fingers):  # each finger's point moves by its own joints only
        others = np.setdiff1d(np.arange(hand.n_joints), hand.finger_joints[f])
        assert np.all(J[3 * f : 3 * f + 3, others] == 0.0)


def test_curved_contacts_stay_on_both_surfaces_to_what_validate_checks(
    grasp_file: Path, tmp_path: Path
) -> None:
    """One linearized drift correction leaves a capsule contact about kappa gap^2 off the
    surfaces (9.4e-9 m measured on this goal, above validate's 1e-9 m); CONNECT iterates the
    correction and checks the gap after it, so `reorient plan`'s plan validates."""
    out = tmp_path / "plan.json"
    argv = ["plan", "--model", str(grasp_file), "--keyframe", "grasp", "--torque-limit", "0.7",
            "--goal-angle", "30", "--goal-axis", "0.38", "-0.84", "0.4", "--r-max", "0.01",
            "--out", str(out)]  # fmt: skip
    assert cli.main(argv) == 0
    checks = validate_plan_file(read_plan(out))
    assert [c.name for c in checks if not c.passed] == []
    worst = {c.key: c.worst for c in checks}
    assert worst["on_finger"] <= ConnectSettings().tangency_tolerance
