"""Montana's equations with the new surfaces' forms against the geometric contact.

An object rolls without slipping on a fixed finger surface under a prescribed angular
velocity. Two paths to the contact at the end:

* the predictor: the contact coordinates eta integrated with Montana's equations (eq. (4),
  in the convention of :func:`reorient.model.contact_kinematics.montana_kernel`, with the chart
  rates ``xi_dot = M^-1 a`` of a general metric) together with the object's pose;
* the geometry: :func:`reorient.model.surfaces.closest_points` of the two surfaces at the
  integrated pose.

If the forms (M, K, T) and the chart rates are right, the two agree to RK4's error, which
falls 16-fold when the step is halved; a wrong form leaves an O(1) error that does not
fall. The test asserts both: the mismatch is small and it converges at order ~4.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from reorient.model.contact_kinematics import montana_rates, psi_from_frames
from reorient.model.surfaces import (
    Capsule,
    ClosestPoints,
    Ellipsoid,
    PlacedSurface,
    Plane,
    Sphere,
    Surface,
    SurfaceForms,
    closest_points,
)

FloatArray = NDArray[np.float64]


def montana_reference(
    fO: SurfaceForms, fF: SurfaceForms, psi: float, v: FloatArray, w: FloatArray,
    general_metric: bool = True,
) -> FloatArray:  # fmt: skip
    """eq. (4), readable: (xi_O_dot, xi_F_dot, psi_dot) for any chart.

    ``general_metric=False`` divides by M's diagonal, as the compiled kernel does today.
    """
    c, s = math.cos(psi), math.sin(psi)
    R_psi = np.array([[c, -s], [-s, -c]])
    K_F = R_psi @ fF.curvature @ R_psi
    a = np.linalg.solve(fO.curvature + K_F, np.array([-w[1], w[0]]) - K_F @ v[0:2])
    b = R_psi @ (v[0:2] + a)
    if general_metric:
        xi_O, xi_F = np.linalg.solve(fO.metric, a), np.linalg.solve(fF.metric, b)
    else:
        xi_O, xi_F = a / np.diag(fO.metric), b / np.diag(fF.metric)
    return np.concatenate((xi_O, xi_F, [w[2] + fO.torsion @ a + fF.torsion @ b]))


def _skew(w: FloatArray) -> FloatArray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def omega(t: float) -> FloatArray:
    """The object's angular velocity in {U} [rad/s]: smooth, tangential and spin parts."""
    return np.array([0.5 * math.cos(1.3 * t), 0.35, 0.3 * math.sin(2.0 * t)])


def _rates(
    obj: Surface, finger: PlacedSurface, t: float, y: FloatArray, general: bool
) -> FloatArray:
    R, x, eta = y[0:9].reshape(3, 3), y[9:12], y[12:17]
    fO, fF = obj.forms(eta[0:2]), finger.surface.forms(eta[2:4])
    w_base = omega(t)
    p_contact = x + R @ fO.point
    R_Oi = R @ fO.frame
    # Rolling: the object's material point at the contact is at rest (the finger is fixed).
    x_dot = np.cross(w_base, x - p_contact)
    eta_dot = montana_reference(fO, fF, eta[4], np.zeros(3), R_Oi.T @ w_base, general)
    return np.concatenate(((_skew(w_base) @ R).ravel(), x_dot, eta_dot))


def _initial_state(
    obj: Surface, finger: PlacedSurface, u_O: FloatArray, u_F: FloatArray, spin: float
) -> FloatArray:
    """The object posed so that c_O(u_O) touches c_F(u_F), normals opposed."""
    fO, fF = obj.forms(u_O), finger.surface.forms(u_F)
    F_F = finger.R_base_surface @ fF.frame
    # Object contact frame in {U}: z = -z_F, x rotated by `spin` in the tangent plane.
    c, s = math.cos(spin), math.sin(spin)
    x_O = c * F_F[:, 0] + s * F_F[:, 1]
    z_O = -F_F[:, 2]
    R_Oi = np.column_stack((x_O, np.cross(z_O, x_O), z_O))
    R = R_Oi @ fO.frame.T
    p = finger.to_base(fF.point)
    x = p - R @ fO.point
    psi = psi_from_frames(R_Oi, F_F)
    return np.concatenate((R.ravel(), x, u_O, u_F, [psi]))


def roll(
    obj: Surface, finger: PlacedSurface, y0: FloatArray, steps: int, general: bool = True,
    duration: float = 1.0,
) -> FloatArray:  # fmt: skip
    """RK4 over ``duration`` [s] in ``steps`` steps; returns the final state."""
    h = duration / steps
    y = y0.copy()
    for k in range(steps):
        t = k * h
        k1 = _rates(obj, finger, t, y, general)
        k2 = _rates(obj, finger, t + h / 2, y + h / 2 * k1, general)
        k3 = _rates(obj, finger, t + h / 2, y + h / 2 * k2, general)
        k4 = _rates(obj, finger, t + h, y + h * k3, general)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return y


def mismatch(obj: Surface, finger: PlacedSurface, y: FloatArray) -> dict[str, float]:
    """Integrated vs geometric contact: gap, point errors on both surfaces [m], psi [rad]."""
    _, m, _ = _geometric(obj, finger, y)
    return m


def _geometric(
    obj: Surface, finger: PlacedSurface, y: FloatArray
) -> tuple[ClosestPoints, dict[str, float], float]:
    """(closest points at the state's pose, the mismatch metrics, the geometric psi)."""
    U, _, Vt = np.linalg.svd(y[0:9].reshape(3, 3))
    R, x, eta = U @ Vt, y[9:12], y[12:17]
    placed = PlacedSurface(obj, R, x)
    cp = closest_points(placed, finger)
    p_O = placed.to_base(obj.point(eta[0:2]))
    p_F = finger.to_base(finger.surface.point(eta[2:4]))
    F_O = R @ obj.frame(cp.u_a)
    F_F = finger.R_base_surface @ finger.surface.frame(cp.u_b)
    return (
        cp,
        {
            "gap": abs(cp.distance),
            "object_point": float(np.linalg.norm(p_O - cp.point_a)),
            "finger_point": float(np.linalg.norm(p_F - cp.point_b)),
            "psi": abs(math.remainder(eta[4] - psi_from_frames(F_O, F_F), 2 * math.pi)),
        },
        psi_from_frames(F_O, F_F),
    )


R_FINGER = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
CASES: dict[str, tuple[Surface, PlacedSurface, FloatArray, FloatArray]] = {
    "ellipsoid_on_plane": (
        Ellipsoid((0.03, 0.04, 0.02), Rotation.random(random_state=1).as_matrix()),
        PlacedSurface(Plane(), R_FINGER, np.array([0.01, 0.0, 0.02])),
        np.array([0.4, 0.2]),
        np.array([0.005, -0.002]),
    ),
    "ellipsoid_on_capsule_cap": (
        Ellipsoid((0.03, 0.04, 0.02), Rotation.random(random_state=2).as_matrix()),
        PlacedSurface(Capsule(0.012, 0.01, "tip+", 0.2), R_FINGER),
        np.array([-0.3, 0.1]),
        np.array([0.1, -0.2]),
    ),
    "sphere_on_capsule_meridian": (
        Sphere(0.035, Rotation.random(random_state=3).as_matrix()),
        PlacedSurface(Capsule(0.012, 0.01), R_FINGER),
        np.array([0.3, -0.2]),
        np.array([0.5, 0.013]),
    ),
    "capsule_on_plane": (
        Capsule(0.012, 0.02),
        PlacedSurface(Plane(), R_FINGER),
        np.array([0.3, 0.026]),
        np.array([0.0, 0.0]),
    ),
    "ellipsoid_on_ellipsoid": (
        Ellipsoid((0.03, 0.04, 0.02), Rotation.random(random_state=4).as_matrix()),
        PlacedSurface(
            Ellipsoid((0.02, 0.012, 0.015), Rotation.random(random_state=5).as_matrix()), R_FINGER
        ),  # fmt: skip
        np.array([0.2, 0.3]),
        np.array([-0.4, 0.1]),
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_integrated_contact_converges_to_the_geometric_contact(name: str) -> None:
    obj, finger, u_O, u_F = CASES[name]
    y0 = _initial_state(obj, finger, u_O, u_F, spin=0.7)
    start = mismatch(obj, finger, y0)
    assert max(start["gap"], start["object_point"], start["finger_point"]) <= 1e-15
    coarse = mismatch(obj, finger, roll(obj, finger, y0, 20))
    y_end = roll(obj, finger, y0, 40)
    fine = mismatch(obj, finger, y_end)
    travel = finger.surface.point(y_end[14:16]) - finger.surface.point(y0[14:16])
    assert float(np.linalg.norm(travel)) > 0.001  # the contact moved a millimetre or more
    for key in ("gap", "object_point", "finger_point", "psi"):
        # Small, and falling at RK4's order when the step halves (>= 2^3.3 = 10x, unless
        # already at round-off).
        assert fine[key] <= 1e-7, (key, fine)
        assert fine[key] <= coarse[key] / 10 or fine[key] <= 1e-13, (key, coarse, fine)


def test_dividing_by_the_metrics_diagonal_is_wrong_for_the_ellipsoid_chart() -> None:
    """The compiled Montana kernel divides by diag(M); the ellipsoid's normal chart has a
    full M, so it needs xi_dot = M^-1 a (reorient.model.surfaces.chart_rates_kernel)."""
    obj, finger, u_O, u_F = CASES["ellipsoid_on_plane"]
    y0 = _initial_state(obj, finger, u_O, u_F, spin=0.7)
    wrong = mismatch(obj, finger, roll(obj, finger, y0, 40, general=False))
    assert wrong["object_point"] > 1e-4


def test_reference_is_the_compiled_kernels_equation_for_orthogonal_charts() -> None:
    """For diagonal M the reference above and contact_kinematics.montana_rates agree."""
    rng = np.random.default_rng(0)
    sphere, cap = Sphere(0.1), Capsule(0.012, 0.01)
    for _ in range(20):
        fO = sphere.forms(rng.uniform(-1, 1, 2))
        fF = cap.forms(np.array([rng.uniform(-3, 3), rng.uniform(-0.02, 0.02)]))
        psi, v, w = rng.uniform(-3, 3), rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(
            montana_reference(fO, fF, psi, v, w), montana_rates(fO, fF, psi, v, w),
            rtol=1e-12, atol=1e-12,
        )  # fmt: skip


def test_rolling_across_the_capsule_seam_with_re_projection() -> None:
    """A sphere rolls from the capsule's side over the seam onto its cap and back.

    The meridian chart is C^1 across the seam but the finger's curvature jumps there, so
    eq. (4)'s rates jump: a step that straddles the seam has a local error up to
    ``|jump of the rates| h`` (RK4 integrates a discontinuous right-hand side to first
    order), every other step RK4's ``O(h^5)``. CONNECT re-projects after every step; here
    too: the predictor's tangential mismatch is recorded per step and checked against
    these two bounds, and the re-projected contact is exactly the geometric one.
    """
    obj = Sphere(0.035, Rotation.random(random_state=3).as_matrix())
    finger = PlacedSurface(Capsule(0.012, 0.01), R_FINGER)
    h_seam = 0.01
    y = _initial_state(obj, finger, np.array([0.3, -0.2]), np.array([0.5, 0.006]), spin=0.0)
    steps = 40
    dt = 1.0 / steps
    sides = []
    for k in range(steps):
        t = k * dt
        k1 = _rates(obj, finger, t, y, True)
        k2 = _rates(obj, finger, t + dt / 2, y + dt / 2 * k1, True)
        k3 = _rates(obj, finger, t + dt / 2, y + dt / 2 * k2, True)
        k4 = _rates(obj, finger, t + dt, y + dt * k3, True)
        y_pred = y + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        cp, m, psi = _geometric(obj, finger, y_pred)
        crossed = (y[15] > h_seam) != (y_pred[15] > h_seam)
        if crossed:
            # The rates on either side of the seam at the step's end, for the bound.
            below, above = y_pred.copy(), y_pred.copy()
            below[15], above[15] = h_seam - 1e-12, h_seam + 1e-12
            jump = float(np.linalg.norm(
                _rates(obj, finger, t + dt, above, True)[14:16]
                - _rates(obj, finger, t + dt, below, True)[14:16]
            ))  # fmt: skip
            assert m["finger_point"] <= jump * dt, (k, m, jump)
        else:
            assert m["finger_point"] <= 1e-9, (k, m)
        sides.append(y_pred[15] > h_seam)
        # Re-project: the contact coordinates of the geometric contact.
        y = y_pred.copy()
        y[12:14], y[14:16], y[16] = cp.u_a, cp.u_b, psi
        assert _geometric(obj, finger, y)[1]["finger_point"] <= 1e-15
    assert not sides[0] and any(sides) and not sides[-1]  # over the seam and back
