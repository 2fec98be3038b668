"""Contact kinematics (paper eqs. (3)-(6)) against independent paths (issue 3, section 5).

Second paths used here, none of which goes through the code under test:

* finite differences of MuJoCo's forward kinematics (plate poses) for the Jacobians and
  for the material-point velocities of eq. (3);
* the geometric contact of sphere and plane (the foot of the perpendicular from the
  sphere's centre to the plate's face plane; on the sphere the point ``x - r n``), written
  out here, against the contact coordinates that Montana's equations (4) integrate;
* the motion of the same physical system under a second sphere chart (rechart).

Integration runs use ``correct_drift=False`` so that the integrated eta and theta are
never pulled back onto the geometry: the two paths agree only if eqs. (4) and (6) do.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.integrate import simpson
from scipy.spatial.transform import Rotation

from reorient.connect.local_planner import ConnectResult, ConnectSettings, connect
from reorient.model.configuration import (
    Configuration,
    configuration_from_pose,
    initial_configuration,
)
from reorient.model.contact_kinematics import (
    ContactFrame,
    ContactMode,
    ContactPair,
    constraint_matrices,
    constraint_rows,
    contact_frame,
    eta_from_geometry,
    montana_rates,
    psi_rotation,
    rechart_if_needed,
    relative_velocity,
)
from reorient.model.hand_model import HandModel
from reorient.model.surfaces import Sphere

FloatArray = NDArray[np.float64]

ROLL, SLIDE = ContactMode.ROLLING, ContactMode.SLIDING

#: A 1 s segment that rolls every contact (6-11 degrees over the sphere, 4-11 mm over
#: the plates) and translates the object: kinematically valid from C_init.
ROLL_AXIS_ANGLE = np.array([0.0, math.radians(20.0), 0.0])
ROLL_OFFSET = np.array([0.01, 0.005, -0.005])


def rotvec(v: FloatArray) -> FloatArray:
    return Rotation.from_rotvec(v).as_matrix()


def unskew(W: FloatArray) -> FloatArray:
    return 0.5 * np.array([W[2, 1] - W[1, 2], W[0, 2] - W[2, 0], W[1, 0] - W[0, 1]])


def plate_point(hand: HandModel, i: int, q: FloatArray, local: FloatArray) -> FloatArray:
    """Base-frame position of the point fixed at ``local`` in plate i's frame, at joints q."""
    hand.set_state(q, np.eye(3), np.zeros(3))
    R, p = hand.contact_geom_pose(i)
    return p + R @ local


def geometric_contact(
    hand: HandModel, i: int, R: FloatArray, x: FloatArray, q: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Sphere-plane contact by geometry: (point on sphere in {O}, point on plate in the
    plate frame, plate normal in {U}). Sets the hand's state."""
    hand.set_state(q, R, x)
    R_plate, p_plate = hand.contact_geom_pose(i)
    n = R_plate[:, 2]
    face = p_plate + hand.contact_box_half_size[2] * n
    foot = x - float((x - face) @ n) * n
    return R.T @ (-hand.object_radius * n), R_plate.T @ (foot - p_plate), n


def geometric_psi(
    pair: ContactPair, R: FloatArray, n_plate: FloatArray, R_plate: FloatArray, xi_O: FloatArray
) -> float:
    """psi from the object's chart frame at xi_O and the plate's frame (x_F = plate x)."""
    F_O = R @ pair.R_object_surface @ pair.object_surface.frame(xi_O)
    x_F = R_plate @ pair.R_contact_geom_surface[:, 0]
    return math.atan2(-float(x_F @ F_O[:, 1]), float(x_F @ F_O[:, 0]))


def wrap(a: float) -> float:
    return math.remainder(a, 2.0 * math.pi)


@pytest.fixture(scope="module")
def rolling_run(hand: HandModel, c_init: Configuration) -> ConnectResult:
    """All-rolling 1 s segment, 100 RK4 steps, no drift correction, kinematics only."""
    result = connect(
        hand,
        c_init,
        rotvec(ROLL_AXIS_ANGLE) @ c_init.R_base_object,
        c_init.p_base_object + ROLL_OFFSET,
        ConnectSettings(steps=100, correct_drift=False, dynamics=False),
    )
    assert result.success, result.failure
    return result


@pytest.fixture(scope="module")
def c_sliding(hand: HandModel) -> Configuration:
    """C_init with contact 0 sliding, contacts 1 and 2 rolling."""
    return initial_configuration(hand, (SLIDE, ROLL, ROLL))


# ----------------------------------------------------------------------- Jacobians


def test_plate_point_jacobians_match_finite_differences(hand: HandModel) -> None:
    """hand.point_jacobian (mj_jac) = d(point fixed to the plate)/dq and d(plate R)/dq.

    h = 1e-6 rad; link lengths ~0.5 m, so truncation ~h^2 * 0.5 = 5e-13, round-off
    ~eps * 0.5 / h = 1e-10: tolerance 1e-8 m/rad."""
    rng = np.random.default_rng(10)
    q0 = hand.initial_grasp().q
    h = 1e-6
    for _ in range(5):
        q = q0 + rng.uniform(-0.3, 0.3, size=9)
        for i in range(3):
            local = np.array([rng.uniform(-0.075, 0.075), rng.uniform(-0.035, 0.035), 0.005])
            p = plate_point(hand, i, q, local)
            R0 = hand.contact_geom_pose(i)[0]
            jacp, jacr = hand.point_jacobian(i, p)
            for j in range(9):
                dq = np.zeros(9)
                dq[j] = h
                col = plate_point(hand, i, q + dq, local) - plate_point(hand, i, q - dq, local)
                np.testing.assert_allclose(jacp[:, j], col / (2 * h), rtol=0, atol=1e-8)
                hand.set_state(q + dq, np.eye(3), np.zeros(3))
                Rp = hand.contact_geom_pose(i)[0]
                hand.set_state(q - dq, np.eye(3), np.zeros(3))
                Rm = hand.contact_geom_pose(i)[0]
                w = unskew((Rp - Rm) / (2 * h) @ R0.T)
                np.testing.assert_allclose(jacr[:, j], w, rtol=0, atol=1e-8)
                if j // 3 != i:  # other fingers' joints do not move plate i
                    assert not jacp[:, j].any() and not jacr[:, j].any()


# ---------------------------------------------------------------- eq. (3), eq. (5)


def random_state(
    hand: HandModel, c_init: Configuration, seed: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """(q, R, x, qd, V) near C_init; velocities random, not satisfying any constraint."""
    rng = np.random.default_rng(seed)
    q = c_init.q + rng.uniform(-0.05, 0.05, size=9)
    R = rotvec(rng.normal(scale=0.1, size=3))
    x = c_init.p_base_object + rng.uniform(-0.01, 0.01, size=3)
    qd = rng.normal(size=9)
    V = np.concatenate((rng.normal(scale=0.1, size=3), rng.normal(size=3)))
    return q, R, x, qd, V


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_relative_velocity_eq3_is_the_motion_of_the_two_material_points(
    hand: HandModel, c_init: Configuration, seed: int
) -> None:
    """Eq. (3) against central differences of the two coincident material points.

    The object's point moves with the rigid motion (v, omega) of the centre; the plate's
    with the joints. h = 1e-6 s; |v| ~ 1 m/s, so the error is ~1e-10: tolerance 1e-8."""
    q, R, x, qd, V = random_state(hand, c_init, seed)
    h = 1e-6
    for i, pair in enumerate(c_init.contacts):
        hand.set_state(q, R, x)  # plate_point below moves the hand
        frame = contact_frame(hand, pair, c_init.eta[i], R, x)
        p = frame.p_base_object_point
        hand.set_state(q, R, x)
        R_plate, p_plate = hand.contact_geom_pose(i)
        local = R_plate.T @ (p - p_plate)

        def obj_point(t: float, p: FloatArray = p) -> FloatArray:
            return x + V[0:3] * t + rotvec(V[3:6] * t) @ (p - x)

        v_base = (obj_point(h) - obj_point(-h)) / (2 * h) - (
            plate_point(hand, i, q + h * qd, local) - plate_point(hand, i, q - h * qd, local)
        ) / (2 * h)
        hand.set_state(q + h * qd, R, x)
        Rp = hand.contact_geom_pose(i)[0]
        hand.set_state(q - h * qd, R, x)
        Rm = hand.contact_geom_pose(i)[0]
        w_base = V[3:6] - unskew((Rp - Rm) / (2 * h) @ R_plate.T)
        R_Oi = frame.R_base_Oi
        v, w = relative_velocity(frame, x, V, qd)
        np.testing.assert_allclose(v, R_Oi.T @ v_base, rtol=0, atol=1e-8)
        np.testing.assert_allclose(w, R_Oi.T @ w_base, rtol=0, atol=1e-8)
        # Eq. (5): G_Ai^T V - J_Ai theta_dot is B_i (v_i, omega_i).
        GT, J = constraint_rows(frame, ROLL, x)
        np.testing.assert_allclose(GT @ V - J @ qd, R_Oi.T @ v_base, rtol=0, atol=1e-8)
        GT, J = constraint_rows(frame, SLIDE, x)
        assert GT.shape == (1, 6) and J.shape == (1, 9)
        np.testing.assert_allclose(GT @ V - J @ qd, (R_Oi.T @ v_base)[2:3], rtol=0, atol=1e-8)


def test_constraint_matrices_stack_the_contacts(hand: HandModel, c_init: Configuration) -> None:
    """Eq. (6): rows 3 per rolling, 1 per sliding contact, in contact order."""
    hand.set_state(c_init.q, c_init.R_base_object, c_init.p_base_object)
    frames = [
        contact_frame(hand, p, c_init.eta[i], c_init.R_base_object, c_init.p_base_object)
        for i, p in enumerate(c_init.contacts)
    ]
    GT, J = constraint_matrices(frames, [SLIDE, ROLL, ROLL], c_init.p_base_object)
    assert GT.shape == (7, 6) and J.shape == (7, 9)
    GT0, J0 = constraint_rows(frames[0], SLIDE, c_init.p_base_object)
    GT2, J2 = constraint_rows(frames[2], ROLL, c_init.p_base_object)
    np.testing.assert_array_equal(GT[0:1], GT0)
    np.testing.assert_array_equal(J[4:7], J2)
    np.testing.assert_array_equal(GT[4:7], GT2)
    # The contact of finger i depends on finger i's joints only.
    assert not J[0:1, 3:9].any() and not J[4:7, 0:6].any()


# ------------------------------------------------------------ eq. (4), one instant


def contacts_off_equator(c_init: Configuration, latitude: float) -> tuple[ContactPair, ...]:
    """The contact pairs with every sphere chart turned so the contact is at ``latitude``
    (then the torsion T = tan(v) / r of eq. (4) is not zero)."""
    Ry = rotvec(np.array([0.0, latitude, 0.0]))  # (1, 0, 0) -> (cos v, 0, sin v) in the chart
    out = []
    for pair in c_init.contacts:
        sphere = pair.object_surface
        assert isinstance(sphere, Sphere)
        out.append(replace(pair, object_surface=Sphere(sphere.radius, sphere.R_surface_chart @ Ry)))
    return tuple(out)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_montana_rates_eq4_match_the_rate_of_the_geometric_contact(
    hand: HandModel, c_init: Configuration, seed: int
) -> None:
    """eta_dot from eq. (4) = d/dt of the geometric contact coordinates, at one instant.

    The motion is random (rolling, sliding and spinning at once) but keeps v_z = 0 at
    every contact (Montana's equations assume the bodies stay in contact); the contact is
    at latitude 0.6 of its chart, so the torsion term of psi_dot matters. h = 1e-5 s; rates
    ~10 per s (1/r), truncation ~h^2 * 10^3 = 1e-7 relative at worst: tolerance 1e-6."""
    rng = np.random.default_rng(100 + seed)
    contacts = contacts_off_equator(c_init, 0.6)
    R = rotvec(rng.normal(scale=0.1, size=3))
    x = c_init.p_base_object.copy()
    config, gaps = configuration_from_pose(hand, contacts, R, x, c_init.q)
    # Put the object exactly on the plates: the three contacts' gaps are closed by moving
    # the joints along the plate normals (min-norm); then eta from geometry.
    q = c_init.q.copy()
    for _ in range(3):
        config, gaps = configuration_from_pose(hand, contacts, R, x, q, config.eta)
        hand.set_state(q, R, x)
        rows = []
        for i in range(3):
            jacp, _ = hand.point_jacobian(i, x)  # any point: only the normal row is used
            rows.append(hand.contact_geom_pose(i)[0][:, 2] @ jacp)
        A = np.array(rows)
        q = q + A.T @ np.linalg.solve(A @ A.T, gaps)
    config, gaps = configuration_from_pose(hand, contacts, R, x, q, config.eta)
    assert np.abs(gaps).max() < 1e-12
    # A random motion with v_z = 0 at every contact (normal rows of eq. (5)).
    V = np.concatenate((rng.normal(scale=0.05, size=3), rng.normal(scale=0.5, size=3)))
    hand.set_state(q, R, x)
    frames = [contact_frame(hand, p, config.eta[i], R, x) for i, p in enumerate(contacts)]
    GT, J = constraint_matrices(frames, [SLIDE] * 3, x)
    qd = rng.normal(scale=0.5, size=9)
    qd += np.linalg.pinv(J) @ (GT @ V - J @ qd)
    h = 1e-5

    def eta_at(t: float) -> FloatArray:
        R_t = rotvec(V[3:6] * t) @ R
        x_t = x + V[0:3] * t
        hand.set_state(q + qd * t, R_t, x_t)
        return np.array(
            [eta_from_geometry(hand, p, R_t, x_t, config.eta[i])[0] for i, p in enumerate(contacts)]
        )

    e_plus, e_minus = eta_at(h), eta_at(-h)
    hand.set_state(q, R, x)
    for i, frame in enumerate(frames):
        v, w = relative_velocity(frame, x, V, qd)
        assert abs(v[2]) < 1e-12
        assert np.hypot(v[0], v[1]) > 1e-3  # the contact really slides
        rate = montana_rates(frame.forms_object, frame.forms_finger, config.eta[i, 4], v, w)
        fd = (e_plus[i] - e_minus[i]) / (2 * h)
        fd[4] = wrap(e_plus[i, 4] - e_minus[i, 4]) / (2 * h)
        np.testing.assert_allclose(rate, fd, rtol=0, atol=1e-6 * max(1.0, np.abs(fd).max()))
        assert abs(frame.forms_object.torsion[0]) > 1.0  # the torsion term was exercised


def test_psi_rotation_is_a_symmetric_reflection() -> None:
    for psi in (-1.57, 0.3, 2.5):
        Rp = psi_rotation(psi)
        np.testing.assert_allclose(Rp, Rp.T, atol=0)
        np.testing.assert_allclose(Rp @ Rp, np.eye(2), atol=1e-15)
        assert np.linalg.det(Rp) == pytest.approx(-1.0)


# ---------------------------------------------------- eq. (4) integrated, 1 s segment


def assert_matches_geometry(hand: HandModel, result: ConnectResult, tol: float) -> float:
    """Every sample's integrated contact (eta, through the sample's chart) vs geometry."""
    s = result.samples
    worst = 0.0
    for k in range(len(s.t)):
        R, x, q = s.R_base_object[k], s.p_base_object[k], s.q[k]
        for i, pair in enumerate(s.contacts[k]):
            obj_geo, plate_geo, n = geometric_contact(hand, i, R, x, q)
            eta = s.eta[k, i]
            obj_int = pair.R_object_surface @ pair.object_surface.point(eta[0:2])
            on_finger = pair.finger_surface.point(eta[2:4])
            plate_int = pair.p_contact_geom_surface + pair.R_contact_geom_surface @ on_finger
            err = max(
                float(np.linalg.norm(obj_int - obj_geo)),
                float(np.linalg.norm(plate_int - plate_geo)),
            )
            R_plate = hand.contact_geom_pose(i)[0]
            xi_geo = pair.object_surface.project(pair.R_object_surface.T @ obj_geo)
            psi_err = abs(wrap(eta[4] - geometric_psi(pair, R, n, R_plate, xi_geo)))
            worst = max(worst, err, psi_err * hand.object_radius)
            assert err < tol, (k, i, err)
            assert psi_err * hand.object_radius < tol, (k, i, psi_err)
    return worst


def test_integrated_contacts_match_the_geometric_contact(
    hand: HandModel, rolling_run: ConnectResult
) -> None:
    """Issue 3: Montana's integrated contact points = the geometric contact, to 1e-6 m.

    RK4 at 100 steps over 1 s: local error ~(h/T)^5 * (rolling distance), measured ~1e-11 m
    (docs/connect.md), so 1e-6 m leaves five orders of margin; a sign error in eq. (4)
    moves the points by the rolling distance itself (~1 cm)."""
    s = rolling_run.samples
    # The segment really rolls: every contact moves over the plate and the sphere.
    moved = np.linalg.norm(s.eta[-1, :, 2:4] - s.eta[0, :, 2:4], axis=1)
    assert np.all(moved > 4e-3)
    assert_matches_geometry(hand, rolling_run, 1e-6)


def test_integrated_contacts_match_geometry_with_a_sliding_contact(
    hand: HandModel, c_sliding: Configuration
) -> None:
    """The same with contact 0 sliding: xi_F of a sliding contact from eq. (4) too."""
    result = connect(
        hand,
        c_sliding,
        rotvec(np.array([0.05, 0.15, 0.0])) @ c_sliding.R_base_object,
        c_sliding.p_base_object + np.array([0.004, 0.008, 0.0]),
        ConnectSettings(steps=100, correct_drift=False, dynamics=False),
    )
    assert result.success, result.failure
    assert np.abs(result.samples.slip[:, 0]).max() > 1e-3  # contact 0 does slide
    assert_matches_geometry(hand, result, 1e-6)


def test_rolling_contacts_do_not_slip(hand: HandModel, rolling_run: ConnectResult) -> None:
    """Issue 3: the material points at each contact move together: the integral over the
    segment of the relative speed of the two material points is below 1e-6 m.

    The speeds are from central differences (h = 1e-6 s) of the object's rigid motion and
    of the plate's forward kinematics along theta_dot, not from eq. (3). Simpson's rule on
    101 samples."""
    s = rolling_run.samples
    h = 1e-6
    speeds = np.zeros((len(s.t), 3))
    for k in range(len(s.t)):
        R, x, q, qd, V = s.R_base_object[k], s.p_base_object[k], s.q[k], s.qd[k], s.V_object[k]
        hand.set_state(q, R, x)
        for i in range(3):
            p = s.contact_points[k, i]
            hand.set_state(q, R, x)
            R_plate, p_plate = hand.contact_geom_pose(i)
            local = R_plate.T @ (p - p_plate)
            v_obj = (V[0:3] * 2 * h + (rotvec(V[3:6] * h) - rotvec(-V[3:6] * h)) @ (p - x)) / (
                2 * h
            )
            v_plate = (
                plate_point(hand, i, q + h * qd, local) - plate_point(hand, i, q - h * qd, local)
            ) / (2 * h)
            speeds[k, i] = np.linalg.norm(v_obj - v_plate)
    assert s.V_object[:, 3:6].max() > 0.3  # the object does move (peak 0.52 rad/s)
    slip = simpson(speeds, x=s.t, axis=0)
    assert np.all(slip < 1e-6), slip


def test_spinning_about_a_contact_normal_keeps_that_contact_fixed(
    hand: HandModel, c_init: Configuration
) -> None:
    """Rotating the sphere about contact 0's normal line (through the centre): contact 0's
    material point is on the axis, so it does not move; the rolling constraint keeps
    finger 0 still, the contact twists in place (psi turns by the angle) and the other two
    fingers roll. xi_O0 and xi_F0 stay constant (to round-off)."""
    R_A, x = c_init.R_base_object, c_init.p_base_object
    hand.set_state(c_init.q, R_A, x)
    frame = contact_frame(hand, c_init.contacts[0], c_init.eta[0], R_A, x)
    n = frame.R_base_Oi[:, 2]
    np.testing.assert_allclose(n, (frame.p_base_object_point - x) / hand.object_radius, atol=1e-12)
    angle = math.radians(10.0)
    result = connect(hand, c_init, rotvec(n * angle) @ R_A, x, ConnectSettings(dynamics=False))
    assert result.success, result.failure
    s = result.samples
    np.testing.assert_allclose(s.eta[:, 0, 0:4] - s.eta[0, 0, 0:4], 0.0, atol=1e-12)
    np.testing.assert_allclose(s.q[:, 0:3] - s.q[0, 0:3], 0.0, atol=1e-12)
    np.testing.assert_allclose(s.contact_points[:, 0] - s.contact_points[0, 0], 0.0, atol=1e-12)
    assert wrap(s.eta[-1, 0, 4] - s.eta[0, 0, 4]) == pytest.approx(angle, abs=1e-9)
    # The others roll: their contact points move over the plates.
    assert np.all(np.linalg.norm(s.eta[-1, 1:, 2:4] - s.eta[0, 1:, 2:4], axis=1) > 1e-3)


def test_a_sliding_contact_moves_over_the_plate_along_its_slip(
    hand: HandModel, c_sliding: Configuration
) -> None:
    """Translating the object across sliding contact 0 (no rotation): finger 0 needs no
    motion (its only constraint, v_z = 0, holds with the plate still), so the contact
    point travels over the plate exactly as the object's material point slides: the
    displacement on the plate = integral of the slip velocity (Simpson is exact for the
    cubic time scaling's quadratic speed), in its direction."""
    offset = np.array([0.0, 0.01, 0.0])  # along plate 0's width
    result = connect(
        hand,
        c_sliding,
        c_sliding.R_base_object,
        c_sliding.p_base_object + offset,
        ConnectSettings(dynamics=False),
    )
    assert result.success, result.failure
    s = result.samples
    np.testing.assert_allclose(s.q[:, 0:3] - s.q[0, 0:3], 0.0, atol=1e-12)
    hand.set_state(s.q[0], s.R_base_object[0], s.p_base_object[0])
    R_plate = hand.contact_geom_pose(0)[0]
    slip_base = np.einsum("kab,kb->ka", s.contact_frames[:, 0, :, 0:2], s.slip[:, 0])
    slip_distance = simpson(slip_base, x=s.t, axis=0)
    moved_on_plate = R_plate[:, 0:2] @ (s.eta[-1, 0, 2:4] - s.eta[0, 0, 2:4])
    np.testing.assert_allclose(moved_on_plate, slip_distance, rtol=0, atol=1e-9)
    np.testing.assert_allclose(slip_distance, offset, rtol=0, atol=1e-9)
    # Rolling contacts have no slip.
    assert not s.slip[:, 1:].any()


def test_sliding_slip_velocity_is_the_material_point_motion(
    hand: HandModel, c_sliding: Configuration
) -> None:
    """samples.slip of a sliding contact = tangential velocity of the object's material
    point relative to the plate's, in {Oi}, by central differences (h = 1e-6 s)."""
    result = connect(
        hand,
        c_sliding,
        rotvec(np.array([0.0, math.radians(10.0), 0.0])) @ c_sliding.R_base_object,
        c_sliding.p_base_object,
        ConnectSettings(dynamics=False),
    )
    assert result.success, result.failure
    s = result.samples
    h = 1e-6
    for k in range(0, len(s.t), 3):
        R, x, q, qd, V = s.R_base_object[k], s.p_base_object[k], s.q[k], s.qd[k], s.V_object[k]
        p = s.contact_points[k, 0]
        hand.set_state(q, R, x)
        R_plate, p_plate = hand.contact_geom_pose(0)
        local = R_plate.T @ (p - p_plate)
        v_obj = V[0:3] + (rotvec(V[3:6] * h) - rotvec(-V[3:6] * h)) @ (p - x) / (2 * h)
        v_plate = (
            plate_point(hand, 0, q + h * qd, local) - plate_point(hand, 0, q - h * qd, local)
        ) / (2 * h)
        rel = s.contact_frames[k, 0].T @ (v_obj - v_plate)
        np.testing.assert_allclose(s.slip[k, 0], rel[0:2], rtol=0, atol=1e-8)
        assert abs(rel[2]) < 1e-8  # and it stays on the plate
    assert np.abs(s.slip[:, 0]).max() > 0.02


# ----------------------------------------------------------------------- rechart


def chart_with_contact_at(
    sphere: Sphere, d_start: FloatArray, d_toward: FloatArray, latitude: float
) -> Sphere:
    """A chart of ``sphere`` in which the object-frame direction ``d_start`` is at
    ``latitude`` and moving toward ``d_toward`` raises the latitude."""
    e = d_toward - (d_toward @ d_start) * d_start
    e /= np.linalg.norm(e)
    pole = math.sin(latitude) * d_start + math.cos(latitude) * e
    x_axis = d_start - (d_start @ pole) * pole
    x_axis /= np.linalg.norm(x_axis)
    return Sphere(
        sphere.radius, np.column_stack((x_axis, np.cross(pole, x_axis), pole)), sphere.max_latitude
    )


def test_rechart_near_the_pole_keeps_the_integration_continuous(
    hand: HandModel, c_init: Configuration, rolling_run: ConnectResult
) -> None:
    """Contact 1 starts at latitude 0.95 rad of its chart and rolls 0.11 rad toward the
    pole, so its chart is changed mid-segment (max_latitude = 1). The physics must not
    notice: the joint angles and contact points equal those of the run in the regular
    chart (both RK4 at 100 steps: they differ by the integration error, ~1e-11), and the
    contact still matches the geometric one."""
    s_ref = rolling_run.samples
    x0 = c_init.p_base_object
    d_start = (s_ref.contact_points[0, 1] - x0) / hand.object_radius
    d_end = s_ref.R_base_object[-1].T @ (s_ref.contact_points[-1, 1] - s_ref.p_base_object[-1])
    d_end /= hand.object_radius
    pair = c_init.contacts[1]
    assert isinstance(pair.object_surface, Sphere)
    chart = chart_with_contact_at(pair.object_surface, d_start, d_end, 0.95)
    contacts = (c_init.contacts[0], replace(pair, object_surface=chart), c_init.contacts[2])
    start, gaps = configuration_from_pose(
        hand, contacts, c_init.R_base_object, x0, c_init.q, c_init.eta
    )
    assert np.abs(gaps).max() < 1e-12
    assert start.eta[1, 1] == pytest.approx(0.95, abs=1e-12)
    result = connect(
        hand,
        start,
        rotvec(ROLL_AXIS_ANGLE) @ c_init.R_base_object,
        x0 + ROLL_OFFSET,
        ConnectSettings(steps=100, correct_drift=False, dynamics=False),
    )
    assert result.success, result.failure
    s = result.samples
    charts = [c[1].object_surface for c in s.contacts]
    assert charts[0] is chart and charts[-1] is not chart  # the chart did change
    assert np.abs(s.eta[:, 1, 1]).max() <= chart.max_latitude  # never used near the pole
    np.testing.assert_allclose(s.q, s_ref.q, rtol=0, atol=1e-8)
    np.testing.assert_allclose(s.contact_points, s_ref.contact_points, rtol=0, atol=1e-8)
    assert_matches_geometry(hand, result, 1e-6)


def test_rechart_if_needed_keeps_point_and_frames(c_init: Configuration) -> None:
    pair = c_init.contacts[0]
    eta = np.array([0.4, 1.2, 0.01, -0.02, 0.7])
    new_pair, new_eta = rechart_if_needed(pair, eta)
    assert new_pair is not pair
    old, new = pair.object_surface, new_pair.object_surface
    np.testing.assert_allclose(new.point(new_eta[0:2]), old.point(eta[0:2]), atol=1e-15)
    np.testing.assert_array_equal(new_eta[2:4], eta[2:4])  # the plate's chart is untouched

    def finger_x(surface: Sphere | object, xi: FloatArray, psi: float) -> FloatArray:
        assert isinstance(surface, Sphere)
        F = surface.frame(xi)
        return math.cos(psi) * F[:, 0] - math.sin(psi) * F[:, 1]

    # x_Fi (fixed to the finger) is the same vector, so psi was re-expressed consistently.
    np.testing.assert_allclose(
        finger_x(new, new_eta[0:2], new_eta[4]), finger_x(old, eta[0:2], eta[4]), atol=1e-12
    )
    same_pair, same_eta = rechart_if_needed(pair, np.array([0.4, 0.5, 0.0, 0.0, 0.1]))
    assert same_pair is pair


def test_frames_at_c_init(hand: HandModel, c_init: Configuration) -> None:
    """At C_init: zero gaps, the object's normal opposes the plate's, and J_A (eq. (6))
    has the condition number stated in docs/model.md and docs/connect.md."""
    R, x = c_init.R_base_object, c_init.p_base_object
    hand.set_state(c_init.q, R, x)
    frames: list[ContactFrame] = [
        contact_frame(hand, p, c_init.eta[i], R, x) for i, p in enumerate(c_init.contacts)
    ]
    for f in frames:
        assert abs(f.gap) < 1e-12
        np.testing.assert_allclose(f.R_base_Fi[:, 2], -f.R_base_Oi[:, 2], atol=1e-12)
        np.testing.assert_allclose(f.p_base_object_point, f.p_base_finger_point, atol=1e-12)
        assert f.R_base_Oi[2, 2] == pytest.approx(-0.5, abs=1e-12)  # 30 deg below the equator
    _, J_A = constraint_matrices(frames, c_init.modes, x)
    assert np.linalg.cond(J_A) == pytest.approx(5.73796, abs=1e-5)
