"""``reorient validate`` against second paths: the object's motion differentiated from the
file's poses against eq. (13)'s closed form, the geoms' distance functions against
constructed points and finite differences, and plans edited to break one condition each."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from reorient import so3
from reorient.connect.trajectory import ObjectTrajectory
from reorient.plans import validation
from reorient.plans.plan_file import plan_from_dict
from reorient.plans.validation import CHECKS, object_motion, surface_distance, validate_plan_file

G = mujoco.mjtGeom


def test_fitted_twist_and_acceleration_equal_eq13_closed_form() -> None:
    """Eq. (13)'s cubic time law is reproduced by the fit: twist and acceleration to rounding,
    on an irregular grid (refined half steps), at the segment ends included."""
    rng = np.random.default_rng(3)
    R_A = so3.exp_map(rng.normal(size=3))
    R_B = R_A @ so3.exp_map(0.7 * rng.normal(size=3))
    x_A, x_B = rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.05
    dT = 1.3
    seg = ObjectTrajectory.between(R_A, x_A, R_B, x_B, dT)
    t = np.sort(np.r_[np.linspace(0.0, dT, 11), [0.05 * dT, 0.55 * dT]])
    poses = [seg.pose(float(tk)) for tk in t]
    R = np.array([p[0] for p in poses])
    x = np.array([p[1] for p in poses])
    motion = object_motion(t, R, x, np.zeros(t.size, dtype=np.int64), dT)
    twist = np.array([seg.twist(float(tk)) for tk in t])
    accel = np.array([seg.acceleration(float(tk)) for tk in t])
    np.testing.assert_allclose(motion.twist, twist, atol=1e-12)
    np.testing.assert_allclose(motion.acceleration, accel, atol=1e-11)
    assert motion.residual.max() < 1e-14


def test_fit_residual_exposes_a_motion_off_the_cubic_law() -> None:
    """A rotation whose angle is not cubic in time leaves a residual far above the bound."""
    t = np.linspace(0.0, 1.0, 11)
    axis = np.array([0.0, 0.6, 0.8])
    R = np.array([so3.exp_map(axis * 0.5 * math.sin(2.0 * tk)) for tk in t])
    x = np.zeros((t.size, 3))
    motion = object_motion(t, R, x, np.zeros(t.size, dtype=np.int64), 1.0)
    limit = next(c.tolerance for c in CHECKS if c.key == "trajectory_fit")
    assert motion.residual.max() > 1e3 * limit


SIZES = {
    int(G.mjGEOM_SPHERE): np.array([0.03, 0.0, 0.0]),
    int(G.mjGEOM_ELLIPSOID): np.array([0.03, 0.04, 0.02]),
    int(G.mjGEOM_CAPSULE): np.array([0.012, 0.02, 0.0]),
    int(G.mjGEOM_CYLINDER): np.array([0.012, 0.02, 0.0]),
    int(G.mjGEOM_BOX): np.array([0.03, 0.01, 0.002]),
}


def _points_on(geom_type: int, size: np.ndarray, rng: np.random.Generator) -> list[np.ndarray]:
    """Points on a geom's surface built from its geometry (not from surface_distance)."""
    out = []
    for _ in range(20):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        if geom_type == int(G.mjGEOM_SPHERE):
            out.append(size[0] * d)
        elif geom_type == int(G.mjGEOM_ELLIPSOID):
            out.append(size[:3] * d)  # (a dx, b dy, c dz) satisfies sum (p / a)^2 = 1
        elif geom_type == int(G.mjGEOM_CAPSULE):
            if rng.uniform() < 0.5:  # the side: horizontal offset from an axis point
                side = np.array([d[0], d[1], 0.0]) / math.hypot(d[0], d[1])
                out.append(np.array([0.0, 0.0, rng.uniform(-size[1], size[1])]) + size[0] * side)
            else:  # a hemispherical end, beyond its end point
                end = math.copysign(size[1], d[2])
                out.append(np.array([0.0, 0.0, end]) + size[0] * d)
        elif geom_type == int(G.mjGEOM_CYLINDER):
            phi, z = rng.uniform(0, 2 * np.pi), rng.uniform(-0.9, 0.9) * size[1]
            out.append(np.array([size[0] * math.cos(phi), size[0] * math.sin(phi), z]))
        else:
            out.append(np.array([rng.uniform(-1, 1) * size[0], rng.uniform(-1, 1) * size[1],
                                 size[2]]))  # fmt: skip
    return out


@pytest.mark.parametrize("geom_type", sorted(SIZES))
def test_surface_distance_on_offset_points_and_normal_by_finite_differences(
    geom_type: int,
) -> None:
    size = SIZES[geom_type]
    rng = np.random.default_rng(geom_type)
    for p in _points_on(geom_type, size, rng):
        d0, n = surface_distance(geom_type, size, p)
        assert abs(d0) < 1e-15 and abs(np.linalg.norm(n) - 1.0) < 1e-12
        # Offsetting along the normal moves the distance by the offset (to first order for
        # the ellipsoid's F / |grad F|, exact for the others).
        for delta in (1e-9, -1e-9, 1e-6):
            d, _ = surface_distance(geom_type, size, p + delta * n)
            assert abs(d - delta) < 1e-15 + 1e3 * delta**2, (p, delta, d)
        # The normal is the distance's gradient (central differences).
        h = 1e-7
        grad = np.array([(surface_distance(geom_type, size, p + h * e)[0]
                          - surface_distance(geom_type, size, p - h * e)[0]) / (2 * h)
                         for e in np.eye(3)])  # fmt: skip
        np.testing.assert_allclose(grad, n, atol=1e-5)


def test_an_unsupported_geom_type_is_named() -> None:
    from reorient.errors import ReorientError

    with pytest.raises(ReorientError, match="MESH"):
        surface_distance(int(G.mjGEOM_MESH), np.ones(3), np.zeros(3))


# ---------------------------------------------------------------- edited plans


def _failed(data: dict[str, Any]) -> list[str]:
    return [c.key for c in validate_plan_file(plan_from_dict(data)) if not c.passed]


def _middle(data: dict[str, Any]) -> int:
    rows = np.flatnonzero(np.asarray(data["trajectory"]["segment"]) == 1)
    return int(rows[len(rows) // 2])


@pytest.fixture(scope="module")
def paper_data(paper_plan_path: Path) -> dict[str, Any]:
    return json.loads(paper_plan_path.read_text())  # type: ignore[no-any-return]


def _copy(data: dict[str, Any]) -> dict[str, Any]:
    return json.loads(json.dumps(data))  # type: ignore[no-any-return]


def test_the_paper_plan_passes_every_check(paper_data: dict[str, Any]) -> None:
    checks = validate_plan_file(plan_from_dict(paper_data))
    assert [c.key for c in checks] == [c.key for c in CHECKS]
    assert [c.name for c in checks if not c.passed] == []


def test_a_perturbed_object_sample_fails_the_trajectory_fit(paper_data: dict[str, Any]) -> None:
    data = _copy(paper_data)
    data["trajectory"]["object_pos"][_middle(data)][2] += 1e-6  # one micrometre
    assert "trajectory_fit" in _failed(data)


def test_a_contact_off_the_surfaces_fails_the_surface_checks(paper_data: dict[str, Any]) -> None:
    data = _copy(paper_data)
    k = _middle(data)
    p = np.asarray(data["trajectory"]["contact_points"][k][0])
    outward = p - np.asarray(data["trajectory"]["object_pos"][k])
    p += 1e-6 * outward / np.linalg.norm(outward)  # one micrometre off, along the normal
    data["trajectory"]["contact_points"][k][0] = p.tolist()
    failed = _failed(data)
    assert "on_object" in failed and "on_finger" in failed


def test_a_sliding_contact_fails_both_rolling_checks(paper_data: dict[str, Any]) -> None:
    """The last segment turns the sphere 10 % farther about its own axis, with the fingers'
    motion unchanged: every contact stays on both surfaces (the sphere is symmetric) and the
    time law stays cubic, but the object slides on the plates."""
    data = _copy(paper_data)
    traj = data["trajectory"]
    rows = np.flatnonzero(np.asarray(traj["segment"]) == max(traj["segment"]))
    R_A = so3.quat_to_matrix(traj["object_quat"][rows[0]])
    for k in rows:
        rotvec = so3.log_map(R_A.T @ so3.quat_to_matrix(traj["object_quat"][k]))
        traj["object_quat"][k] = so3.matrix_to_quat(R_A @ so3.exp_map(1.1 * rotvec)).tolist()
    R_end = so3.quat_to_matrix(traj["object_quat"][rows[-1]])
    data["subgoals"][-1]["R"] = R_end.tolist()
    data["task"]["R_goal"] = R_end.tolist()
    failed = _failed(data)
    assert "rolling" in failed and "arc_length" in failed
    for key in ("on_object", "on_finger", "trajectory_fit", "goal_pose", "subgoals"):
        assert key not in failed, (key, failed)


# ---------------------------------------------------------------- the Allegro hand


@pytest.fixture(scope="module")
def allegro_data() -> dict[str, Any]:
    from allegro_plans import allegro_plan_file

    return json.loads(allegro_plan_file().read_text())  # type: ignore[no-any-return]


def test_the_allegro_plan_passes_every_check(allegro_data: dict[str, Any]) -> None:
    checks = validate_plan_file(plan_from_dict(allegro_data))
    assert [c.name for c in checks if not c.passed] == []
    by_key = {c.key: c for c in checks}
    assert by_key["plate"].detail == "no plate contact"  # capsule tips, no plates
    assert by_key["tangency"].limit == 1e-6  # MuJoCo's convex solver for capsule-ellipsoid


def test_allegro_edits_fail_their_checks(allegro_data: dict[str, Any]) -> None:
    """On capsules and an ellipsoid: a perturbed object sample fails the fit, a contact
    moved off the ellipsoid along its normal fails both surface checks, a joint velocity
    changed fails rolling."""
    rows = np.flatnonzero(np.asarray(allegro_data["trajectory"]["segment"]) == 0)
    k = int(rows[len(rows) // 2])
    data = _copy(allegro_data)
    data["trajectory"]["object_pos"][k][0] += 1e-6
    assert "trajectory_fit" in _failed(data)
    data = _copy(allegro_data)
    traj = data["trajectory"]
    R = so3.quat_to_matrix(traj["object_quat"][k])
    x = np.asarray(traj["object_pos"][k])
    hand = plan_from_dict(allegro_data).hand()
    a = np.asarray(hand.model.geom_size[hand.object_geom_id])
    p = np.asarray(traj["contact_points"][k][2])
    local = R.T @ (p - x)
    normal = R @ (local / a**2) / np.linalg.norm(local / a**2)
    traj["contact_points"][k][2] = (p + 1e-6 * normal).tolist()
    failed = _failed(data)
    assert "on_object" in failed and "on_finger" in failed
    data = _copy(allegro_data)
    data["trajectory"]["qd"][k][5] += 1e-3
    assert "rolling" in _failed(data)


# ---------------------------------------------------------------- joint accelerations


def test_second_derivative_weights_are_exact_to_degree_five_with_the_stated_error() -> None:
    """The quintic Hermite rule is exact for polynomials of degree <= 5 (centred and at a
    segment's end, on irregular nodes), and for t^6 (q^(6) = 720) it errs by w''(0) / 720 *
    720 with w(t) = prod (t - tau_i)^2: 2 h^4 centred, 8 h^4 at an end (h^4 / 360 and
    h^4 / 90 times q^(6))."""
    rng = np.random.default_rng(5)
    for tau in (np.array([-0.1, 0.0, 0.1]), np.array([0.0, 0.05, 0.1]),
                np.array([-0.025, 0.0, 0.1]), np.array([-0.2, -0.1, 0.0])):
        w_q, w_qd = validation.hermite_second_derivative_weights(tau)
        for _ in range(5):
            c = rng.normal(size=6)
            q = np.polynomial.polynomial.polyval(tau, c)
            qd = np.polynomial.polynomial.polyval(tau, np.polynomial.polynomial.polyder(c))
            assert w_q @ q + w_qd @ qd == pytest.approx(2.0 * c[2], abs=1e-9)
        node = 2.0 * np.prod([x * x for x in tau if x != 0.0])  # w''(0)
        assert w_q @ tau**6 + w_qd @ (6.0 * tau**5) == pytest.approx(-node, rel=1e-9)


def _recompute_torques(data: dict[str, Any]) -> None:
    """The file's torques from its own (edited) qdd through MuJoCo's mj_inverse, as the planner
    would have written them: then only a check of qdd itself can catch the edit."""
    plan = plan_from_dict(data)
    hand = plan.hand()
    traj = data["trajectory"]
    traj["torques"] = [
        hand.inverse_dynamics(plan.q[k], plan.qd[k], plan.qdd[k], plan.contact_points[k],
                              plan.contact_forces[k]).tolist()
        for k in range(plan.n_samples)
    ]  # fmt: skip


def _with_qdd(data: dict[str, Any], rows: np.ndarray, delta: float, joint: int | None = None
              ) -> dict[str, Any]:  # fmt: skip
    out = _copy(data)
    qdd = np.asarray(out["trajectory"]["qdd"])
    if joint is None:
        qdd[rows] += delta
    else:
        qdd[rows, joint] += delta
    out["trajectory"]["qdd"] = qdd.tolist()
    _recompute_torques(out)
    return out


def _qdd_tampers(data: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The edits of issue 22: +5 rad/s^2 on every sample, +2 on one segment (the second
    when there is one), and one mid-segment sample of one joint by +-1.5 rad/s^2: the
    tolerance (1 rad/s^2) plus more than the largest error of the reference measured on
    real plans (0.47 rad/s^2)."""
    seg = np.asarray(data["trajectory"]["segment"])
    rows = np.flatnonzero(seg == min(1, int(seg.max())))
    k = np.array([rows[rows.size // 2]])
    return {
        "all +5": _with_qdd(data, np.arange(seg.size), 5.0),
        "one segment +2": _with_qdd(data, rows, 2.0),
        "one sample +1.5": _with_qdd(data, k, 1.5, joint=1),
        "one sample -1.5": _with_qdd(data, k, -1.5, joint=2),
    }


@pytest.mark.parametrize("which", ["paper", "allegro"])
def test_edited_accelerations_with_consistent_torques_fail_the_qdd_check(
    which: str, request: pytest.FixtureRequest
) -> None:
    """qdd enters the Hermite rule only through qdd0 - qdd1, so an offset cancels there: with
    the torques recomputed from the wrong qdd, an offset passes every other check (it passed
    all 23 before the qdd check). One sample's edit shows in the Hermite rule too where it
    exceeds 12 * 1e-3 rad / h^2 (1.2 rad/s^2 at the planner's 0.1 s)."""
    data = request.getfixturevalue(f"{which}_data")
    for label, edited in _qdd_tampers(data).items():
        failed = _failed(edited)
        if "sample" in label:
            assert "qdd" in failed and set(failed) <= {"qdd", "hermite"}, (label, failed)
        else:
            assert failed == ["qdd"], (label, failed)


def test_an_edit_within_the_tolerance_is_not_the_checks_business(
    paper_data: dict[str, Any],
) -> None:
    """The check's resolution is its tolerance: half of it on one mid-segment sample passes
    (the reference's own error there is far below the rest)."""
    edited = _with_qdd(paper_data, np.array([_middle(paper_data)]), 0.5, joint=1)
    assert _failed(edited) == []


# ---------------------------------------------------------------- between samples


def _bulge(data: dict[str, Any], k: int, joint: int, delta: float) -> dict[str, Any]:
    """qd of one sample changed: the samples' q stay (so do the checks at the samples), the
    Hermite interpolant over the two intervals at k bulges by up to 4/27 h |delta|."""
    out = _copy(data)
    out["trajectory"]["qd"][k][joint] += delta
    return out


def test_a_bulge_between_clear_samples_fails_the_collision_check(
    paper_data: dict[str, Any],
) -> None:
    """Joint 2 of finger 0 swung by 40 rad/s at one sample: its plate sweeps through finger 1's
    second link between two samples whose own states are clear (mm-deep, found by the scan
    after the advancement stalls on the touching pair)."""
    edited = _bulge(paper_data, _middle(paper_data), 1, 40.0)
    by_key = {c.key: c for c in validate_plan_file(plan_from_dict(edited))}
    assert not by_key["collision_between"].passed
    assert by_key["collision"].passed and by_key["joint"].passed
    assert "f1_link2" in by_key["collision_between"].detail


def test_a_bulge_beyond_a_joint_limit_fails_the_between_sample_range_check(
    paper_data: dict[str, Any],
) -> None:
    """At the mid-segment sample nearest to a joint limit, qd pushed towards the limit so
    that the Hermite interpolant overshoots it by about the sample's margin: every sample is
    inside its range, the path between them is not."""
    plan = plan_from_dict(paper_data)
    lo, hi = plan.hand().joint_range.T
    seg = plan.segment
    interior = np.flatnonzero((seg[1:-1] == seg[:-2]) & (seg[1:-1] == seg[2:])) + 1
    margin = np.minimum(plan.q[interior] - lo, hi - plan.q[interior])
    r, joint = np.unravel_index(int(np.argmin(margin)), margin.shape)
    k = int(interior[r])
    towards = 1.0 if hi[joint] - plan.q[k, joint] < plan.q[k, joint] - lo[joint] else -1.0
    h = float(plan.t[k + 1] - plan.t[k])
    delta = towards * 2.0 * float(margin[r, joint]) / (4.0 / 27.0 * h) + towards * 0.5
    edited = _bulge(paper_data, k, int(joint), delta)
    by_key = {c.key: c for c in validate_plan_file(plan_from_dict(edited))}
    assert not by_key["joint_between"].passed
    assert by_key["joint"].passed
    assert plan.model["hand_joints"][joint] in by_key["joint_between"].detail


def test_between_sample_extrema_and_speeds_against_dense_sampling() -> None:
    """joint_path_extrema and joint_speed_bound are exact: no dense sample of the cubic lies
    beyond them, and the densest samples come within the sampling's resolution."""
    rng = np.random.default_rng(11)
    q0, q1 = rng.normal(size=200), rng.normal(size=200)
    qd0, qd1 = 5.0 * rng.normal(size=200), 5.0 * rng.normal(size=200)
    h = 0.1
    s = np.linspace(0.0, 1.0, 20001)[:, None]
    path = validation.hermite_path(q0, qd0, q1, qd1, h, s)
    rate = np.gradient(path, s[:, 0] * h, axis=0)
    low, s_low, high, s_high = validation.joint_path_extrema(q0, qd0, q1, qd1, np.full(200, h))
    assert np.all(low <= path.min(axis=0) + 1e-12) and np.all(high >= path.max(axis=0) - 1e-12)
    np.testing.assert_allclose(low, path.min(axis=0), atol=1e-7)
    np.testing.assert_allclose(high, path.max(axis=0), atol=1e-7)
    np.testing.assert_allclose(validation.hermite_path(q0, qd0, q1, qd1, h, s_low), low,
                               atol=1e-12)  # fmt: skip
    speed = validation.joint_speed_bound(q0, qd0, q1, qd1, h)
    assert np.all(speed >= np.abs(rate).max(axis=0) - 1e-4)
    np.testing.assert_allclose(speed, np.abs(rate).max(axis=0), rtol=1e-3)
    del s_high


@pytest.mark.parametrize("which", ["paper", "allegro"])
def test_geom_speed_levers_bound_every_point_velocity(
    which: str, request: pytest.FixtureRequest
) -> None:
    """The configuration-independent levers against MuJoCo's point Jacobians: at random
    configurations, every point within a geom's bounding sphere moves by at most the lever
    per unit rate of each joint (mj_jac)."""
    hand = plan_from_dict(request.getfixturevalue(f"{which}_data")).hand()
    m, d = hand.model, hand.data
    ids = [int(j.joint_id) for j in hand.description.joints]
    levers, on_object, radius = validation.geom_speed_levers(m, ids, hand.object_body_id)
    dofs = [int(m.jnt_dofadr[j]) for j in ids]
    rng = np.random.default_rng(2)
    jacp = np.zeros((3, m.nv))
    for _ in range(10):
        q = rng.uniform(hand.joint_range[:, 0], hand.joint_range[:, 1])
        R = so3.exp_map(rng.normal(size=3))
        hand.set_state(q, R, np.zeros(3))
        for g in range(m.ngeom):
            body = int(m.geom_bodyid[g])
            for _ in range(4):
                u = rng.normal(size=3)
                p = d.geom_xpos[g] + m.geom_rbound[g] * rng.uniform() * u / np.linalg.norm(u)
                mujoco.mj_jac(m, d, jacp, None, p, body)
                column_speed = np.linalg.norm(jacp[:, dofs], axis=0)
                assert np.all(column_speed <= levers[g] + 1e-12), (g, column_speed, levers[g])
        assert np.all(radius[on_object > 0] > 0.0)


def _hermite(q0: np.ndarray, qd0: np.ndarray, q1: np.ndarray, qd1: np.ndarray, h: float,
             s: float) -> np.ndarray:  # fmt: skip
    """The cubic Hermite interpolant, written out here (not validate's)."""
    return ((2 * s**3 - 3 * s**2 + 1) * q0 + (s**3 - 2 * s**2 + s) * h * qd0
            + (3 * s**2 - 2 * s**3) * q1 + (s**3 - s**2) * h * qd1)  # fmt: skip


def _with_probe(data: dict[str, Any], centre: np.ndarray, radius: float) -> dict[str, Any]:
    out = _copy(data)
    x, y, z = (f"{c:.12f}" for c in centre)
    out["model"]["xml"] = out["model"]["xml"].replace(
        "<worldbody>",
        f'<worldbody>\n<geom name="probe" type="sphere" size="{radius}" pos="{x} {y} {z}"/>', 1)
    return out


def _probe_distance(hand: Any, q: np.ndarray, R: np.ndarray, x: np.ndarray,
                    geoms: list[int]) -> float:  # fmt: skip
    """The probe's (geom "probe") smallest MuJoCo distance to ``geoms`` in a state [m]."""
    m, d = hand.model, hand.data
    probe = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "probe")
    hand.set_state(q, R, x)
    return min(mujoco.mj_geomDistance(m, d, probe, g, 0.01, None) for g in geoms)


def _probe_between_samples(data: dict[str, Any]) -> tuple[dict[str, Any], str]:
    """A sphere fixed in the world beside a capsule link of the paper's hand, 0.2 mm into the
    link at the middle of one interval (on the side square to its axis and its motion) and
    clear of every geom at every sample: the first such place, from the plan's start."""
    plan = plan_from_dict(data)
    hand = plan.hand()
    m, d = hand.model, hand.data
    R = [so3.quat_to_matrix(q) for q in plan.object_quat]
    radius, depth = 0.002, 2e-4
    links = [g for g in range(m.ngeom) if m.geom_type[g] == G.mjGEOM_CAPSULE]
    for k in np.flatnonzero(plan.segment[:-1] == plan.segment[1:]):
        h = float(plan.t[k + 1] - plan.t[k])
        ends = (plan.q[k], plan.qd[k], plan.q[k + 1], plan.qd[k + 1], h)
        q_mid, q_later = _hermite(*ends, 0.5), _hermite(*ends, 0.51)
        for g in links:
            for along in (0.5, 0.0, -0.5):
                points = []
                for q in (q_mid, q_later):
                    hand.set_state(q, R[k], plan.object_pos[k])
                    axis = d.geom_xmat[g].reshape(3, 3)[:, 2].copy()
                    points.append(d.geom_xpos[g] + along * m.geom_size[g, 1] * axis)
                velocity = points[1] - points[0]
                if np.linalg.norm(velocity) < 3e-5:  # under 3 mm over the interval
                    continue
                side = np.cross(axis, velocity)
                side /= np.linalg.norm(side)
                for sign in (1.0, -1.0):
                    centre = points[0] + sign * side * (m.geom_size[g, 0] + radius - depth)
                    probed = _with_probe(data, centre, radius)
                    other = plan_from_dict(probed).hand()
                    name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)
                    link = [mujoco.mj_name2id(other.model, mujoco.mjtObj.mjOBJ_GEOM, name)]
                    if _probe_distance(other, q_mid, R[k], plan.object_pos[k], link) > -depth / 2:
                        continue
                    others = [b for b in range(other.model.ngeom)
                              if other.model.geom_bodyid[b] != 0]  # fmt: skip
                    if all(_probe_distance(other, plan.q[j], R[j], plan.object_pos[j], others)
                           > 1e-4 for j in range(plan.n_samples)):  # fmt: skip
                        return probed, name
    raise AssertionError("no place for the probe")


def test_an_obstacle_met_only_between_samples_fails_only_the_between_sample_check(
    paper_data: dict[str, Any],
) -> None:
    """A plan whose every sample is clear and whose interpolated motion is not: a small
    sphere added to the world where a link passes between two samples. Only the
    between-sample collision check sees it, and names the pair."""
    probed, link = _probe_between_samples(paper_data)
    checks = validate_plan_file(plan_from_dict(probed))
    failed = [c for c in checks if not c.passed]
    assert [c.key for c in failed] == ["collision_between"]
    assert "probe" in failed[0].detail and link in failed[0].detail
    assert failed[0].worst > 1e-4  # about the 0.2 mm it dips in, found by the scan
