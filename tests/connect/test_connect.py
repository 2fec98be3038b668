"""CONNECT (paper IV-B, Fig. 9): failure reasons with their times, and successful segments.

Each failure is checked against an independent measurement at the samples around it
(geometry of the plate, the joint ranges, MuJoCo's ``mj_geomDistance`` on a separate
MjData, the trajectory's own position), so that a check that fired at the wrong time or
for the wrong reason would fail the test.

Facts about the model these tests rely on (see docs/connect.md):

* every joint 1 turns about the vertical line through the palm origin and the sphere's
  centre, so a rotation of the object about that line is made by turning all three
  fingers rigidly with it: no rolling at all (issue 3 expected a 30 deg turn to roll the
  contacts off the plates; it does not);
* contacts leave the plates by sideways translations (the plate is 0.035 m half-wide).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from reorient.connect.local_planner import ConnectResult, ConnectSettings, FailureReason, connect
from reorient.connect.trajectory import time_scaling
from reorient.model.configuration import Configuration, configuration_from_pose
from reorient.model.hand_model import HandModel

FloatArray = NDArray[np.float64]

STEPS = ConnectSettings().steps


def rotvec(v: FloatArray | list[float]) -> FloatArray:
    return Rotation.from_rotvec(np.asarray(v, dtype=np.float64)).as_matrix()


def plate_coordinates(hand: HandModel, result: ConnectResult, k: int) -> FloatArray:
    """Geometric contact points (foot of the perpendicular from the centre) in each plate
    frame at sample k, shape (3, 3)."""
    s = result.samples
    x = s.p_base_object[k]
    hand.set_state(s.q[k], s.R_base_object[k], x)
    out = np.empty((3, 3))
    for i in range(3):
        R_plate, p_plate = hand.contact_geom_pose(i)
        n = R_plate[:, 2]
        face = p_plate + hand.plate_half_size[2] * n
        out[i] = R_plate.T @ (x - float((x - face) @ n) * n - p_plate)
    return out


def geometric_gaps(hand: HandModel, q: FloatArray, R: FloatArray, x: FloatArray) -> FloatArray:
    """Signed distance of the sphere from each plate's face plane [m]."""
    hand.set_state(q, R, x)
    gaps = np.empty(3)
    for i in range(3):
        R_plate, p_plate = hand.contact_geom_pose(i)
        n = R_plate[:, 2]
        gaps[i] = float((x - p_plate) @ n) - hand.plate_half_size[2] - hand.object_radius
    return gaps


def assert_stopped_at_failure(result: ConnectResult, reason: FailureReason) -> float:
    """The result failed for ``reason``, the samples stop at the failure (the last sample,
    or between it and the one before when the check between samples found it), no C_B."""
    assert not result.success
    assert result.failure is not None
    assert result.failure.reason is reason, result.failure
    assert result.end is None
    t = result.samples.t
    assert result.failure.time <= float(t[-1]) + 1e-12
    if len(t) > 1:
        assert result.failure.time > float(t[-2])
    # Samples every dT / steps, or closer where a step was halved (max_halvings).
    assert t[0] == 0.0
    assert np.all(np.diff(t) > 0.0)
    assert np.all(np.diff(t) <= ConnectSettings().segment_time / STEPS + 1e-12)
    return result.failure.time


def test_sideways_translation_fails_with_contact_left_plate(
    hand: HandModel, c_init: Configuration
) -> None:
    """Moving the object 0.04 m sideways (more than the plate's 0.035 m half-width) carries
    contact 1 across its plate's width; it fails when the geometric contact comes within
    plate_margin (2 mm) of the edge, not before."""
    result = connect(hand, c_init, c_init.R_base_object, c_init.p_base_object + [0.04, 0, 0])
    t_fail = assert_stopped_at_failure(result, FailureReason.CONTACT_LEFT_PLATE)
    assert 0.5 < t_fail < 1.0
    margin = ConnectSettings().plate_margin
    a, b = hand.plate_half_size[0:2]

    def edge(k: int) -> float:
        p = plate_coordinates(hand, result, k)
        return float(np.min(np.minimum(a - np.abs(p[:, 0]), b - np.abs(p[:, 1]))))

    assert edge(-1) < margin < edge(-2)
    # It is the width that is exhausted (|y| -> 0.035), by contact 1, as the detail says.
    p = plate_coordinates(hand, result, -1)
    assert abs(p[1, 1]) > b - margin
    assert "contact 1" in result.failure.detail if result.failure else False


def test_rotation_about_the_vertical_axis_turns_the_fingers_rigidly(
    hand: HandModel, c_init: Configuration
) -> None:
    """Issue 3 expected 30 deg about the vertical axis to fail with "contact left plate";
    in this layout it is a rigid turn of the whole grasp: every joint 1 turns by exactly
    the angle, joints 2 and 3 and every contact coordinate stay as they are."""
    angle = math.radians(30.0)
    R_B = rotvec([0.0, 0.0, angle]) @ c_init.R_base_object
    result = connect(hand, c_init, R_B, c_init.p_base_object)
    assert result.success, result.failure
    s = result.samples
    for k in range(len(s.t)):
        d, _, _ = time_scaling(float(s.t[k]), 1.0)
        expected = c_init.q.copy()
        expected[0::3] += angle * d
        np.testing.assert_allclose(s.q[k], expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(s.eta[k] - c_init.eta, 0.0, atol=1e-12)
    assert result.end is not None
    np.testing.assert_allclose(result.end.q[0::3], angle, atol=1e-12)


def test_joint_range_failure(hand: HandModel, c_init: Configuration) -> None:
    """20 deg about the x axis folds finger 1's joint 3 below its 10 deg lower limit."""
    result = connect(hand, c_init, rotvec([math.radians(20.0), 0, 0]), c_init.p_base_object)
    t_fail = assert_stopped_at_failure(result, FailureReason.JOINT_RANGE)
    assert 0.5 < t_fail < 1.0
    lo, hi = hand.joint_range[:, 0], hand.joint_range[:, 1]
    q = result.samples.q
    assert np.all((q[:-1] >= lo) & (q[:-1] <= hi))
    outside = np.flatnonzero((q[-1] < lo) | (q[-1] > hi))
    assert outside.size > 0
    assert result.failure is not None
    assert hand.joint_names[int(outside[0])] in result.failure.detail


def test_collision_failure(hand: HandModel, c_init: Configuration) -> None:
    """Lowering the object 0.03 m brings link 2 of a finger into the sphere; checked with
    mj_geomDistance on a separate MjData over the pairs CONNECT is meant to check."""
    result = connect(hand, c_init, c_init.R_base_object, c_init.p_base_object + [0, 0, -0.03])
    t_fail = assert_stopped_at_failure(result, FailureReason.COLLISION)
    assert 0.0 < t_fail < 1.0
    m = hand.model
    data = mujoco.MjData(m)
    s = result.samples
    pairs = [
        (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g1),
         mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g2))
        for g1, g2 in hand.checked_geom_pairs
    ]  # fmt: skip

    def closest(k: int) -> float:
        hand.set_state(s.q[k], s.R_base_object[k], s.p_base_object[k])
        data.qpos[:] = hand.data.qpos
        mujoco.mj_kinematics(m, data)
        return min(mujoco.mj_geomDistance(m, data, g1, g2, 0.1, None) for g1, g2 in pairs)

    assert closest(-1) <= 0.0 < closest(-2)


def test_workspace_failure(hand: HandModel, c_init: Configuration) -> None:
    """A ball of 0.01 m about x_init: moving 0.02 m leaves it when d(t) > 1/2, i.e. at the
    first sample after t = 0.5 s."""
    x0 = c_init.p_base_object
    settings = ConnectSettings(workspace_center=tuple(x0), workspace_radius=0.01)
    result = connect(hand, c_init, c_init.R_base_object, x0 + [0.02, 0, 0], settings)
    t_fail = assert_stopped_at_failure(result, FailureReason.WORKSPACE)
    h = settings.segment_time / settings.steps
    first_out = min(
        k * h for k in range(settings.steps + 1) if 0.02 * time_scaling(k * h, 1)[0] > 0.01
    )
    assert t_fail == pytest.approx(first_out, abs=1e-12)
    # A ball of 0.03 m about the same centre contains the whole segment.
    ok = connect(
        hand,
        c_init,
        c_init.R_base_object,
        x0 + [0.02, 0, 0],
        ConnectSettings(workspace_center=tuple(x0), workspace_radius=0.03, dynamics=False),
    )
    assert ok.success, ok.failure


def test_default_workspace_is_a_ball_about_the_start(
    hand: HandModel, c_init: Configuration
) -> None:
    x0 = c_init.p_base_object
    result = connect(
        hand,
        c_init,
        c_init.R_base_object,
        x0 + [0.02, 0, 0],
        ConnectSettings(workspace_radius=0.01, dynamics=False),
    )
    assert result.failure is not None and result.failure.reason is FailureReason.WORKSPACE


def test_singular_threshold(hand: HandModel, c_init: Configuration) -> None:
    """cond(J_A) = 5.74 at C_init and grows while the object moves sideways; a threshold
    of 6 fails when it is crossed, with the condition number at that sample."""
    result = connect(
        hand,
        c_init,
        c_init.R_base_object,
        c_init.p_base_object + [0.02, 0, 0],
        ConnectSettings(max_condition=6.0, dynamics=False),
    )
    assert_stopped_at_failure(result, FailureReason.SINGULAR)
    assert result.worst["condition_J_A"] >= 6.0


def test_contact_lost_threshold(hand: HandModel, c_init: Configuration) -> None:
    """The normal gap before the drift correction (RK4 error, ~3e-10 m per step of 0.05 s
    here) against gap_tolerance. Without step halving, 1e-12 m fails at the first step;
    with halving (default 4 levels: error / 2^20) the steps that drift are redone and the
    same segment stays within 1e-12 m; the default 1e-5 m is never approached."""
    R_B = rotvec([0.0, 0.3, 0.0])
    result = connect(
        hand,
        c_init,
        R_B,
        c_init.p_base_object,
        ConnectSettings(gap_tolerance=1e-12, max_halvings=0, dynamics=False),
    )
    t_fail = assert_stopped_at_failure(result, FailureReason.CONTACT_LOST)
    assert t_fail == pytest.approx(1.0 / STEPS)
    assert result.failure is not None and "gap" in result.failure.detail
    halved = connect(
        hand,
        c_init,
        R_B,
        c_init.p_base_object,
        ConnectSettings(gap_tolerance=1e-12, dynamics=False),
    )
    assert halved.success, halved.failure
    assert halved.worst["gap_before_correction_m"] <= 1e-12
    ok = connect(hand, c_init, R_B, c_init.p_base_object, ConnectSettings(dynamics=False))
    assert ok.success and ok.worst["gap_before_correction_m"] < 1e-5


SUCCESS_R = rotvec([0.0, math.radians(20.0), 0.0])
SUCCESS_OFFSET = np.array([0.01, 0.005, -0.005])


@pytest.fixture(scope="module")
def success(hand: HandModel, c_init: Configuration) -> ConnectResult:
    """A successful (kinematic and dynamic) segment that rolls every contact."""
    result = connect(hand, c_init, SUCCESS_R, c_init.p_base_object + SUCCESS_OFFSET)
    assert result.success, result.failure
    return result


def test_end_configuration_is_consistent(hand: HandModel, success: ConnectResult) -> None:
    """C_B: the goal pose exactly, each plate tangent to the sphere (geometric gap below
    1e-9 m) and eta equal to the geometric contact coordinates."""
    end = success.end
    assert end is not None
    R_B, x_B = SUCCESS_R, success.samples.p_base_object[0] + SUCCESS_OFFSET
    np.testing.assert_allclose(end.R_base_object, R_B, rtol=0, atol=1e-14)
    np.testing.assert_allclose(end.p_base_object, x_B, rtol=0, atol=1e-15)
    assert np.abs(geometric_gaps(hand, end.q, end.R_base_object, end.p_base_object)).max() < 1e-9
    config, gaps = configuration_from_pose(
        hand, end.contacts, end.R_base_object, end.p_base_object, end.q, end.eta
    )
    assert np.abs(gaps).max() < 1e-9
    np.testing.assert_allclose(config.eta, end.eta, rtol=0, atol=1e-9)
    # The last sample is C_B.
    np.testing.assert_array_equal(success.samples.q[-1], end.q)
    np.testing.assert_array_equal(success.samples.eta[-1], end.eta)


def test_success_samples_carry_forces_and_torques(hand: HandModel, success: ConnectResult) -> None:
    s = success.samples
    n = len(s.t)
    assert n == STEPS + 1
    assert s.forces_base is not None and s.forces_contact is not None
    assert s.torques is not None and s.qdd is not None and s.Vdot_object is not None
    assert s.forces_base.shape == (n, 3, 3) and s.forces_contact.shape == (n, 3, 3)
    assert s.torques.shape == (n, 9) and s.qdd.shape == (n, 9)
    assert np.all(np.isfinite(s.forces_base)) and np.all(np.isfinite(s.torques))
    # Forces in {Oi} and {U} are the same vectors; every finger pushes (f_z < 0) inside
    # the friction cone, and no torque is over its limit.
    np.testing.assert_allclose(
        np.einsum("kiab,kib->kia", s.contact_frames, s.forces_contact), s.forces_base, atol=1e-12
    )
    f = s.forces_contact
    assert np.all(-f[..., 2] >= 0.1 - 1e-9)  # the grasp margin (contact_forces default)
    assert np.all(np.hypot(f[..., 0], f[..., 1]) <= -hand.friction * f[..., 2] + 1e-8)
    assert np.all(np.abs(s.torques) <= hand.torque_limit)
    assert 0.0 < success.worst["torque_ratio"] <= 1.0


def test_too_fast_segment_fails_with_torque_limit(hand: HandModel, c_init: Configuration) -> None:
    """The same motion that is fine in 1 s needs 4x the acceleration per halving of dT:
    in 0.05 s it is still kinematically valid (kinematics scale with time) but a joint
    torque exceeds its limit."""
    R_B, x_B = rotvec([0.0, 0.0, 0.5]), c_init.p_base_object
    fast = ConnectSettings(segment_time=0.05)
    kin = connect(hand, c_init, R_B, x_B, ConnectSettings(segment_time=0.05, dynamics=False))
    assert kin.success, kin.failure
    slow = connect(hand, c_init, R_B, x_B)
    assert slow.success and slow.worst["torque_ratio"] < 1.0
    result = connect(hand, c_init, R_B, x_B, fast)
    assert not result.success and result.failure is not None
    assert result.failure.reason is FailureReason.TORQUE_LIMIT
    s = result.samples
    assert s.torques is not None
    # The samples stop at the failing sample (all arrays: see the next test).
    k_fail = len(s.torques) - 1
    assert result.failure.time == pytest.approx(float(s.t[k_fail]))
    over = np.abs(s.torques[-1]) > hand.torque_limit
    assert over.any()
    assert hand.joint_names[int(np.argmax(np.abs(s.torques[-1]) / hand.torque_limit))] in (
        result.failure.detail
    )
    assert np.all(np.abs(s.torques[:-1]) <= hand.torque_limit)


def test_samples_of_a_dynamic_failure_stop_at_the_failure(
    hand: HandModel, c_init: Configuration
) -> None:
    """ConnectResult.samples are "the samples up to the failure": every array alike.

    Regression: the dynamic pass used to truncate only the arrays it computed (qd, points,
    frames, qdd, Vdot, forces, torques) and keep all kinematic samples of t, q, eta, ..."""
    result = connect(
        hand,
        c_init,
        rotvec([0.0, 0.0, 0.5]),
        c_init.p_base_object,
        ConnectSettings(segment_time=0.05),
    )
    assert result.failure is not None and result.failure.reason is FailureReason.TORQUE_LIMIT
    s = result.samples
    assert s.torques is not None
    n = len(s.torques)
    lengths = {
        name: len(getattr(s, name))
        for name in (
            "t",
            "R_base_object",
            "p_base_object",
            "q",
            "qd",
            "eta",
            "contact_points",
            "contact_frames",
            "V_object",
            "slip",
            "qdd",
            "Vdot_object",
            "forces_base",
            "forces_contact",
            "contacts",
        )
    }
    assert set(lengths.values()) == {n}, lengths
    assert s.t[-1] == pytest.approx(result.failure.time)


# ------------------------------------------------------------- checks between samples


def test_hermite_range_excess_is_the_exact_extremum() -> None:
    """Against a dense grid: the grid's maximum is below the exact one by at most
    max|q''| ds^2 / 8 (ds = 1e-5), and never above it."""
    from reorient.connect.kinematic_kernel import hermite, hermite_range_excess

    rng = np.random.default_rng(3)
    s = np.linspace(0.0, 1.0, 100_001)[1:-1]
    for _ in range(200):
        q0, q1 = rng.uniform(-1.0, 1.0, 2)
        v0, v1 = rng.uniform(-20.0, 20.0, 2)
        h = float(rng.uniform(0.005, 0.1))
        lo, hi = -0.5, 0.5
        exact, s_best = hermite_range_excess(q0, v0, q1, v1, h, lo, hi)
        q = np.array([hermite(q0, v0, q1, v1, h, float(x)) for x in s[::50]])
        qs = (2 * s**3 - 3 * s**2 + 1) * q0 + (s**3 - 2 * s**2 + s) * h * v0 \
            + (-2 * s**3 + 3 * s**2) * q1 + (s**3 - s**2) * h * v1
        np.testing.assert_allclose(q, qs[::50], atol=1e-14)
        grid = float(np.max(np.maximum(lo - qs, qs - hi)))
        interior_max = grid > max(lo - q0, q0 - hi, lo - q1, q1 - hi) + 1e-9
        if interior_max:  # the interpolant's extremum is inside (0, 1): found exactly
            bound = (abs(6 * (q0 - q1)) * 2 + 6 * h * (abs(v0) + abs(v1))) * 1e-10 / 8
            assert grid - 1e-15 <= exact <= grid + bound + 1e-15
            assert 0.0 < s_best < 1.0


def _candidates(hand: HandModel, c_init: Configuration, n: int):  # type: ignore[no-untyped-def]
    """(R, x) drawn as GENERATE_SUBGOAL draws them from C_init (seed 0)."""
    from reorient.search.sampling import make_rotation_sampler, sample_ball

    sampler = make_rotation_sampler("paper", math.radians(30.0))
    rng = np.random.default_rng(0)
    for _ in range(n):
        yield sampler.sample_around(rng, c_init.R_base_object), sample_ball(
            rng, c_init.p_base_object, 0.03
        )


def test_collisions_between_samples_are_found_and_real(
    hand: HandModel, c_init: Configuration
) -> None:
    """A candidate whose sampled states are clear until 0.1 s later than a penetration that
    the continuous check reports between them; the binding path (MuJoCo's contacts at the
    Hermite-interpolated state) confirms the penetration."""
    from reorient.connect.kinematic_kernel import hermite
    from reorient.connect.trajectory import ObjectTrajectory

    centre = tuple(float(v) for v in c_init.p_base_object)
    on = ConnectSettings(dynamics=False, workspace_center=centre)  # type: ignore[arg-type]
    off = ConnectSettings(dynamics=False, workspace_center=centre,  # type: ignore[arg-type]
                          between_samples=False, strict_steps=False)  # fmt: skip
    found = 0
    for R, x in _candidates(hand, c_init, 400):
        a, b = connect(hand, c_init, R, x, off), connect(hand, c_init, R, x, on)
        if not (b.failure and b.failure.reason is FailureReason.COLLISION and a.failure):
            continue
        if not b.failure.time < a.failure.time - 1e-9:
            continue
        # the sampled states at and before the between-sample failure were clear
        s = a.samples
        k = int(np.searchsorted(s.t, b.failure.time))  # s.t[k - 1] < t_f < s.t[k]
        assert s.t[k - 1] < b.failure.time < s.t[k]
        h = float(s.t[k] - s.t[k - 1])
        u = (b.failure.time - s.t[k - 1]) / h
        q = np.array([hermite(s.q[k - 1, j], s.qd[k - 1, j], s.q[k, j], s.qd[k, j], h, u)
                      for j in range(hand.n_joints)])  # fmt: skip
        traj = ObjectTrajectory.between(c_init.R_base_object, c_init.p_base_object, R, x, 1.0)
        R_t, x_t = traj.pose(b.failure.time)
        hand.set_state(q, R_t, x_t)
        hits = hand.unexpected_contacts(0.0)
        assert hits, b.failure.detail
        assert any(f"{g1} and {g2}" in b.failure.detail for g1, g2, _ in hits)
        found += 1
        if found == 3:
            break
    assert found == 3


def test_a_step_still_too_coarse_after_the_last_halving_is_a_named_failure(
    hand: HandModel, c_init: Configuration
) -> None:
    """With strict steps, a step over which theta_dot changes by more than max_qd_change at
    the finest step fails by name at that step; without, the same step is accepted (its
    change is measured in the accepted samples)."""
    centre = tuple(float(v) for v in c_init.p_base_object)
    on = ConnectSettings(dynamics=False, workspace_center=centre)  # type: ignore[arg-type]
    off = ConnectSettings(dynamics=False, workspace_center=centre,  # type: ignore[arg-type]
                          strict_steps=False)  # fmt: skip
    finest = on.segment_time / on.steps / 2**on.max_halvings
    for R, x in _candidates(hand, c_init, 400):
        b = connect(hand, c_init, R, x, on)
        if b.failure is None or b.failure.reason is not FailureReason.UNRESOLVED_STEP:
            continue
        a = connect(hand, c_init, R, x, off)
        s = a.samples
        k = int(np.flatnonzero(np.isclose(s.t, b.failure.time, rtol=0, atol=1e-12))[0])
        assert s.t[k] - s.t[k - 1] == pytest.approx(finest, abs=1e-12)
        change = float(np.abs(s.qd[k] - s.qd[k - 1]).max())
        assert change > on.max_qd_change
        assert f"{change:.3g}" in b.failure.detail
        return
    raise AssertionError("no unresolved step among 400 candidates")
