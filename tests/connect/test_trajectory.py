"""GENERATE_TRAJ (paper eq. (13)): the object's pose, twist and acceleration along a segment.

The independent path is scipy's rotation code (``Rotation.from_rotvec``) for eq. (13) and
central differences in time for the closed-form twist and acceleration.

Finite-difference tolerances: with step ``h`` the central difference of a smooth f has
error ``h^2 |f'''| / 6 + eps |f| / h``. Along a segment of duration T and angle phi the
k-th time derivative of R is O(phi^k / T^k) (phi <= pi, T = 1 s here), so with
``h = 1e-5 s``: truncation <= 1e-10 * pi^3 / 6 ~ 5e-10, round-off ~ 1e-11. Tolerances
are 1e-8: a wrong factor or sign is off by O(phi / T) ~ 0.1-1.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from reorient.connect.trajectory import ObjectTrajectory, time_scaling
from reorient.errors import ReorientError

FloatArray = NDArray[np.float64]

H = 1e-5  # [s]
FD_TOL = 1e-8


def skew(w: FloatArray) -> FloatArray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def random_segment(seed: int, angle: float | None = None, duration: float = 1.0):
    """A random (R_A, x_A, R_B, x_B) and its trajectory; R_B = R_A exp(angle k) if given."""
    rng = np.random.default_rng(seed)
    R_A = Rotation.random(random_state=rng).as_matrix()
    if angle is None:
        R_B = Rotation.random(random_state=rng).as_matrix()
    else:
        k = rng.normal(size=3)
        k /= np.linalg.norm(k)
        R_B = R_A @ Rotation.from_rotvec(angle * k).as_matrix()
    x_A = rng.uniform(-0.1, 0.1, size=3)
    x_B = rng.uniform(-0.1, 0.1, size=3)
    return R_A, x_A, R_B, x_B, ObjectTrajectory.between(R_A, x_A, R_B, x_B, duration)


SEEDS = [0, 1, 2, 3]
TIMES = [0.0, 0.13, 0.5, 0.77, 1.0]


def test_time_scaling_is_the_cubic_and_its_derivatives() -> None:
    T = 1.7
    for t in np.linspace(0.0, T, 11):
        s = t / T
        d, dd, ddd = time_scaling(t, T)
        assert d == pytest.approx(-2 * s**3 + 3 * s**2, abs=1e-15)
        assert dd == pytest.approx((-6 * s**2 + 6 * s) / T, abs=1e-15)
        assert ddd == pytest.approx((-12 * s + 6) / T**2, abs=1e-15)
    assert time_scaling(0.0, T)[0:2] == (0.0, 0.0)
    assert time_scaling(T, T)[0:2] == (1.0, 0.0)


@pytest.mark.parametrize("seed", SEEDS)
def test_endpoints_are_exact_and_at_rest(seed: int) -> None:
    R_A, x_A, R_B, x_B, traj = random_segment(seed, duration=1.3)
    R0, p0 = traj.pose(0.0)
    R1, p1 = traj.pose(1.3)
    np.testing.assert_array_equal(R0, R_A)
    np.testing.assert_array_equal(p0, x_A)
    np.testing.assert_allclose(R1, R_B, rtol=0, atol=1e-14)
    np.testing.assert_allclose(p1, x_B, rtol=0, atol=1e-16)
    for t in (0.0, 1.3):
        np.testing.assert_array_equal(traj.twist(t), np.zeros(6))


@pytest.mark.parametrize("seed", SEEDS)
def test_orientation_is_eq_13(seed: int) -> None:
    """R(t) = R_A exp(skew(k_E) phi_E d(t)), with (k_E, phi_E) from the paper's formulas."""
    R_A, _, R_B, _, traj = random_segment(seed)
    R_AB = R_A.T @ R_B
    phi = math.acos((np.trace(R_AB) - 1.0) / 2.0)
    k = np.array([R_AB[2, 1] - R_AB[1, 2], R_AB[0, 2] - R_AB[2, 0], R_AB[1, 0] - R_AB[0, 1]])
    k /= 2.0 * math.sin(phi)
    assert traj.angle == pytest.approx(phi, abs=1e-12)
    for t in TIMES:
        d, _, _ = time_scaling(t, 1.0)
        expected = R_A @ Rotation.from_rotvec(k * phi * d).as_matrix()
        np.testing.assert_allclose(traj.pose(t)[0], expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_angular_velocity_is_the_finite_difference_of_R(seed: int) -> None:
    """skew(omega) = Rdot R^T (paper IV-B), omega in the base frame."""
    _, _, _, _, traj = random_segment(seed)
    for t in [0.05, 0.3, 0.5, 0.71, 0.95]:
        R = traj.pose(t)[0]
        Rdot = (traj.pose(t + H)[0] - traj.pose(t - H)[0]) / (2 * H)
        W = Rdot @ R.T
        np.testing.assert_allclose(W, -W.T, rtol=0, atol=FD_TOL)
        np.testing.assert_allclose(W, skew(traj.twist(t)[3:6]), rtol=0, atol=FD_TOL)


@pytest.mark.parametrize("seed", SEEDS)
def test_linear_velocity_is_the_finite_difference_of_x(seed: int) -> None:
    _, _, _, _, traj = random_segment(seed)
    for t in [0.05, 0.3, 0.5, 0.71, 0.95]:
        xdot = (traj.pose(t + H)[1] - traj.pose(t - H)[1]) / (2 * H)
        np.testing.assert_allclose(traj.twist(t)[0:3], xdot, rtol=0, atol=FD_TOL)


@pytest.mark.parametrize("seed", SEEDS)
def test_acceleration_is_the_finite_difference_of_the_twist(seed: int) -> None:
    _, _, _, _, traj = random_segment(seed, duration=0.8)
    for t in [0.04, 0.3, 0.4, 0.61, 0.79]:
        Vdot = (traj.twist(t + H) - traj.twist(t - H)) / (2 * H)
        # d''' = -12 / T^3 is the largest third derivative: truncation h^2 * 12 / T^3 * pi.
        np.testing.assert_allclose(traj.acceleration(t), Vdot, rtol=0, atol=FD_TOL)


@pytest.mark.parametrize("seed", SEEDS)
def test_the_rotation_axis_is_fixed_in_the_base_frame(seed: int) -> None:
    R_A, _, _, _, traj = random_segment(seed)
    axis = traj.axis_in_base
    assert np.linalg.norm(axis) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(axis, R_A @ traj.rotvec_in_start / traj.angle, atol=1e-14)
    for t in TIMES:
        R = traj.pose(t)[0]
        # The axis, carried by the object, points the same way in the base frame...
        np.testing.assert_allclose(R @ (R_A.T @ axis), axis, rtol=0, atol=1e-14)
        # ... and the angular velocity and acceleration lie along it.
        np.testing.assert_allclose(np.cross(traj.twist(t)[3:6], axis), 0.0, atol=1e-14)
        np.testing.assert_allclose(np.cross(traj.acceleration(t)[3:6], axis), 0.0, atol=1e-14)
    # Total rotation angle = integral of |omega|: the peak speed of the cubic is 1.5 phi / T.
    assert traj.twist(0.5)[3:6] @ axis == pytest.approx(1.5 * traj.angle, rel=1e-14)


@pytest.mark.parametrize("angle", [1e-9, 1e-6, math.pi - 1e-6, math.pi - 1e-9])
def test_near_zero_and_near_pi_angles(angle: float) -> None:
    """Regression: the paper's 1 / (2 sin phi_E) is singular at 0 and pi; no NaN, exact ends."""
    R_A, x_A, R_B, x_B, traj = random_segment(5, angle=angle)
    assert traj.angle == pytest.approx(angle, abs=1e-12)
    for t in TIMES:
        R, p = traj.pose(t)
        assert np.all(np.isfinite(R)) and np.all(np.isfinite(p))
        assert np.all(np.isfinite(traj.twist(t))) and np.all(np.isfinite(traj.acceleration(t)))
        np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-14)
    np.testing.assert_allclose(traj.pose(1.0)[0], R_B, rtol=0, atol=1e-12)
    # Angular velocity still equals the difference quotient of R (to the FD tolerance).
    t = 0.37
    R = traj.pose(t)[0]
    W = (traj.pose(t + H)[0] - traj.pose(t - H)[0]) / (2 * H) @ R.T
    np.testing.assert_allclose(W, skew(traj.twist(t)[3:6]), rtol=0, atol=FD_TOL)
    # The magnitude is phi d'(t), along a unit axis.
    _, dd, _ = time_scaling(t, 1.0)
    assert np.linalg.norm(traj.twist(t)[3:6]) == pytest.approx(angle * dd, rel=1e-9)


def test_exactly_half_turn_reaches_the_goal() -> None:
    """phi_E = pi exactly (trace = -1): the axis is defined up to sign; either reaches R_B."""
    R_A = np.eye(3)
    R_B = np.diag([1.0, -1.0, -1.0])  # pi about x
    traj = ObjectTrajectory.between(R_A, np.zeros(3), R_B, np.zeros(3), 1.0)
    assert traj.angle == pytest.approx(math.pi, abs=1e-12)
    np.testing.assert_allclose(abs(traj.axis_in_base), [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(traj.pose(1.0)[0], R_B, rtol=0, atol=1e-12)


def test_zero_rotation_is_a_pure_translation() -> None:
    R = Rotation.random(random_state=9).as_matrix()
    traj = ObjectTrajectory.between(R, np.zeros(3), R, np.array([0.0, 0.0, 0.03]), 1.0)
    assert traj.angle == 0.0
    for t in TIMES:
        np.testing.assert_array_equal(traj.pose(t)[0], R)
        np.testing.assert_array_equal(traj.twist(t)[3:6], np.zeros(3))
    assert traj.pose(0.5)[1][2] == pytest.approx(0.015, abs=1e-16)


@pytest.mark.parametrize("duration", [0.0, -1.0, math.nan, math.inf])
def test_bad_duration_is_rejected(duration: float) -> None:
    with pytest.raises(ReorientError, match="segment time"):
        ObjectTrajectory.between(np.eye(3), np.zeros(3), np.eye(3), np.zeros(3), duration)


def test_bad_rotation_is_rejected() -> None:
    with pytest.raises(ReorientError):
        ObjectTrajectory.between(2 * np.eye(3), np.zeros(3), np.eye(3), np.zeros(3), 1.0)
    with pytest.raises(ReorientError):
        ObjectTrajectory.between(np.eye(3), np.zeros(2), np.eye(3), np.zeros(3), 1.0)
