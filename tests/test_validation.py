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
from reorient.plan_file import plan_from_dict
from reorient.trajectory import ObjectTrajectory
from reorient.validation import CHECKS, object_motion, surface_distance, validate_plan_file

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
