"""Tests of reorient.so3: eq. (2), exp/log, quaternions, geodesic angle, validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from reorient import so3
from reorient.errors import ReorientError

finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
vectors = st.tuples(finite, finite, finite).map(np.array)
axes = vectors.filter(lambda v: np.linalg.norm(v) > 1e-3)
angles = st.floats(-2 * math.pi, 2 * math.pi, allow_nan=False)
unit_quats = st.tuples(finite, finite, finite, finite).map(np.array).filter(
    lambda q: np.linalg.norm(q) > 1e-3
).map(lambda q: q / np.linalg.norm(q))


def _rotvec_with_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    return axis / np.linalg.norm(axis) * angle


def _assert_rotation(R: np.ndarray) -> None:
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


# ---------------------------------------------------------------- eq. (2)


@given(axes, angles)
def test_eq2_matches_scipy_from_rotvec(axis: np.ndarray, phi: float) -> None:
    expected = Rotation.from_rotvec(_rotvec_with_angle(axis, phi)).as_matrix()
    np.testing.assert_allclose(so3.equivalent_axis_matrix(axis, phi), expected, atol=1e-12)


def test_eq2_entries_as_printed_for_a_known_case() -> None:
    # 90 deg about +z maps x to y: the (1, 0) entry is kx ky v + kz s = 1.
    R = so3.equivalent_axis_matrix([0.0, 0.0, 2.0], math.pi / 2)
    np.testing.assert_allclose(R, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)


@given(axes, angles)
def test_eq2_equals_exp_map(axis: np.ndarray, phi: float) -> None:
    np.testing.assert_allclose(
        so3.equivalent_axis_matrix(axis, phi), so3.exp_map(_rotvec_with_angle(axis, phi)),
        atol=1e-12,
    )


# ---------------------------------------------------------------- exp / log


@given(vectors)
def test_exp_map_matches_scipy(w: np.ndarray) -> None:
    expected = Rotation.from_rotvec(w).as_matrix()
    np.testing.assert_allclose(so3.exp_map(w), expected, atol=1e-12)


@given(axes, st.floats(0.0, math.pi - 1e-6))
def test_log_of_exp_is_identity_below_pi(axis: np.ndarray, theta: float) -> None:
    w = _rotvec_with_angle(axis, theta)
    np.testing.assert_allclose(so3.log_map(so3.exp_map(w)), w, atol=1e-9)


@given(unit_quats)
def test_exp_of_log_is_identity(q: np.ndarray) -> None:
    R = so3.quat_to_matrix(q)
    np.testing.assert_allclose(so3.exp_map(so3.log_map(R)), R, atol=1e-12)


@pytest.mark.parametrize("theta", [0.0, 1e-15, 1e-12, 1e-9, 1e-6, 1e-4, 1.1e-4])
def test_log_exp_round_trip_near_zero(theta: float) -> None:
    w = _rotvec_with_angle(np.array([1.0, -2.0, 0.5]), theta)
    R = so3.exp_map(w)
    _assert_rotation(R)
    # Relative accuracy, not just absolute: the series branches must be right.
    np.testing.assert_allclose(so3.log_map(R), w, rtol=1e-9, atol=1e-300)
    assert so3.rotation_angle(R) == pytest.approx(theta, rel=1e-9, abs=1e-300)


@pytest.mark.parametrize("delta", [1e-9, 1e-7, 1e-5, 1e-3])
def test_log_exp_round_trip_near_pi(delta: float) -> None:
    w = _rotvec_with_angle(np.array([0.3, -0.4, 1.2]), math.pi - delta)
    R = so3.exp_map(w)
    np.testing.assert_allclose(so3.log_map(R), w, atol=1e-8)
    assert so3.rotation_angle(R) == pytest.approx(math.pi - delta, abs=1e-12)


@pytest.mark.parametrize(
    "axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [1, -1, 1], [0.01, 0.0, -1.0]]
)
def test_log_at_exactly_pi_gives_the_axis_up_to_sign(axis: list[float]) -> None:
    # pytransform3d-style 180-degree regression test: the sign is arbitrary, not the axis.
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    R = so3.equivalent_axis_matrix(k, math.pi)
    w = so3.log_map(R)
    assert np.linalg.norm(w) == pytest.approx(math.pi, abs=1e-12)
    assert min(np.linalg.norm(w - math.pi * k), np.linalg.norm(w + math.pi * k)) < 1e-9
    np.testing.assert_allclose(so3.exp_map(w), R, atol=1e-12)


def test_axis_angle_of_identity_is_zero_about_z() -> None:
    k, theta = so3.axis_angle(np.eye(3))
    assert theta == 0.0
    np.testing.assert_array_equal(k, [0.0, 0.0, 1.0])


# ---------------------------------------------------------------- skew


@given(vectors, vectors)
def test_skew_is_cross_product_and_unskew_inverts(v: np.ndarray, w: np.ndarray) -> None:
    np.testing.assert_allclose(so3.skew(v) @ w, np.cross(v, w), atol=1e-10)
    np.testing.assert_allclose(so3.unskew(so3.skew(v)), v, atol=0)


# ---------------------------------------------------------------- quaternions


@given(unit_quats)
def test_quaternion_double_cover(q: np.ndarray) -> None:
    np.testing.assert_allclose(so3.quat_to_matrix(q), so3.quat_to_matrix(-q), atol=1e-15)
    back = so3.matrix_to_quat(so3.quat_to_matrix(q))
    assert back[0] >= 0.0
    assert min(np.linalg.norm(back - q), np.linalg.norm(back + q)) < 1e-9


@given(unit_quats)
def test_quat_to_matrix_matches_scipy(q: np.ndarray) -> None:
    scipy_q = np.array([q[1], q[2], q[3], q[0]])  # scipy is scalar-last
    np.testing.assert_allclose(
        so3.quat_to_matrix(q), Rotation.from_quat(scipy_q).as_matrix(), atol=1e-12
    )


@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]])
def test_matrix_to_quat_at_pi_has_zero_w(axis: list[float]) -> None:
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    q = so3.matrix_to_quat(so3.equivalent_axis_matrix(k, math.pi))
    assert abs(q[0]) < 1e-12
    assert min(np.linalg.norm(q[1:] - k), np.linalg.norm(q[1:] + k)) < 1e-12


# ---------------------------------------------------------------- geodesic angle


@given(unit_quats, axes, st.floats(0.0, math.pi))
def test_geodesic_angle_of_a_known_offset(q: np.ndarray, axis: np.ndarray, theta: float) -> None:
    R = so3.quat_to_matrix(q)
    R_b = R @ so3.exp_map(_rotvec_with_angle(axis, theta))
    assert so3.geodesic_angle(R, R_b) == pytest.approx(theta, abs=1e-9)
    assert so3.geodesic_angle(R_b, R) == pytest.approx(theta, abs=1e-9)


@settings(max_examples=50)
@given(unit_quats, unit_quats, unit_quats)
def test_geodesic_angle_is_left_invariant_and_matches_scipy(
    q_left: np.ndarray, q_a: np.ndarray, q_b: np.ndarray
) -> None:
    L, A, B = (so3.quat_to_matrix(q) for q in (q_left, q_a, q_b))
    expected = (Rotation.from_matrix(A).inv() * Rotation.from_matrix(B)).magnitude()
    assert so3.geodesic_angle(A, B) == pytest.approx(expected, abs=1e-9)
    assert so3.geodesic_angle(L @ A, L @ B) == pytest.approx(expected, abs=1e-9)


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize("bad", [[0.0, 0.0, 0.0], [1e-13, 0.0, 0.0]])
def test_zero_axis_is_rejected(bad: list[float]) -> None:
    with pytest.raises(ReorientError, match="non-zero"):
        so3.equivalent_axis_matrix(bad, 0.5)
    with pytest.raises(ReorientError, match="non-zero"):
        so3.unit_axis(bad)


@pytest.mark.parametrize("bad", [[math.nan, 0.0, 1.0], [0.0, math.inf, 0.0]])
def test_non_finite_axis_is_rejected(bad: list[float]) -> None:
    with pytest.raises(ReorientError, match="finite"):
        so3.equivalent_axis_matrix(bad, 0.5)
    with pytest.raises(ReorientError, match="finite"):
        so3.exp_map(bad)


def test_non_finite_angle_is_rejected() -> None:
    with pytest.raises(ReorientError, match="angle must be finite"):
        so3.equivalent_axis_matrix([0.0, 0.0, 1.0], math.nan)


@pytest.mark.parametrize(
    "bad",
    [2.0 * np.eye(3), np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]),
     np.zeros((3, 3))],
)
def test_non_orthonormal_matrix_is_rejected(bad: np.ndarray) -> None:
    for func in (so3.validate_rotation, so3.log_map, so3.matrix_to_quat):
        with pytest.raises(ReorientError, match="not orthonormal"):
            func(bad)
    with pytest.raises(ReorientError, match="not orthonormal"):
        so3.geodesic_angle(np.eye(3), bad)


@pytest.mark.parametrize("bad", [np.diag([1.0, 1.0, -1.0]), -np.eye(3)])
def test_reflection_is_rejected(bad: np.ndarray) -> None:
    for func in (so3.validate_rotation, so3.log_map, so3.matrix_to_quat):
        with pytest.raises(ReorientError, match="determinant"):
            func(bad)


def test_wrong_shape_and_nan_matrix_are_rejected() -> None:
    with pytest.raises(ReorientError, match=r"shape \(3, 3\)"):
        so3.validate_rotation(np.eye(4))
    bad = np.eye(3)
    bad[0, 0] = math.nan
    with pytest.raises(ReorientError, match="finite"):
        so3.validate_rotation(bad)


def test_zero_quaternion_is_rejected() -> None:
    with pytest.raises(ReorientError, match="non-zero"):
        so3.quat_to_matrix([0.0, 0.0, 0.0, 0.0])


def test_orthonormalize_removes_drift() -> None:
    R = so3.exp_map([0.3, -1.0, 2.0])
    drifted = R + 1e-4 * np.arange(9.0).reshape(3, 3)
    fixed = so3.orthonormalize(drifted)
    _assert_rotation(fixed)
    np.testing.assert_allclose(fixed, R, atol=1e-3)


def test_roll_pitch_yaw_matches_scipy_extrinsic_xyz() -> None:
    R = so3.exp_map([0.3, -0.5, 1.1])
    expected = Rotation.from_matrix(R).as_euler("xyz")  # extrinsic x, then y, then z
    np.testing.assert_allclose(so3.roll_pitch_yaw(R), expected, atol=1e-12)
