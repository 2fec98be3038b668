"""Dynamics of CONNECT (paper eqs. (7)-(12)) against independent paths (issue 4, section 5).

Second paths: MuJoCo's own inverse and forward dynamics on a separate MjData (with the
contact forces applied as external wrenches on the plates), Newton-Euler for the sphere
written out here, and the angular-momentum balance about the vertical axis.

Tolerances: the wrench equation and the torques are sums of a few products of O(10 N)
forces with O(0.3 m) levers, computed in double precision (~1e-15 relative): 1e-8, the
issue's figure, is 1e-9 relative and far above round-off.

Facts about the model (docs/connect.md): the contacts are 30 deg BELOW the sphere's
equator, so the normal forces alone carry the weight (a static hold needs no friction;
issue 4 expected it to fail at mu = 0.05, it does not). The true friction limit is for
the hand upside down (the fingers must then pull the sphere toward the palm through
friction): it needs mu >= tan(30 deg).
"""

from __future__ import annotations

import copy
import math

import mujoco
import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from reorient.connect import contact_forces as cf
from reorient.connect.dynamics import (
    joint_torques,
    object_bias,
    object_mass_matrix,
    required_wrench,
)
from reorient.connect.local_planner import ConnectResult, ConnectSettings, connect
from reorient.model.configuration import Configuration, initial_configuration
from reorient.model.contact_kinematics import ContactMode, contact_frame
from reorient.model.hand_model import HandModel

FloatArray = NDArray[np.float64]

ROLL, SLIDE = ContactMode.ROLLING, ContactMode.SLIDING
G = 9.81
TOL = 1e-8


def rotvec(v: FloatArray | list[float]) -> FloatArray:
    return Rotation.from_rotvec(np.asarray(v, dtype=np.float64)).as_matrix()


def grasp_geometry(hand: HandModel, c: Configuration) -> tuple[FloatArray, FloatArray]:
    """(contact points (3, 3), contact frames {Oi} (3, 3, 3)) of a configuration."""
    hand.set_state(c.q, c.R_base_object, c.p_base_object)
    frames = [
        contact_frame(hand, p, c.eta[i], c.R_base_object, c.p_base_object)
        for i, p in enumerate(c.contacts)
    ]
    return np.array([f.p_base_object_point for f in frames]), np.array(
        [f.R_base_Oi for f in frames]
    )


def solve(
    points: FloatArray, frames: FloatArray, center: FloatArray, wrench: FloatArray, mu: float
) -> cf.ContactForceSolution:
    problem = cf.build_contact_force_problem(points, frames, center, wrench, [ROLL] * 3, mu)
    return cf.solve_contact_forces(problem)


def total_wrench(points: FloatArray, center: FloatArray, forces_base: FloatArray) -> FloatArray:
    """(sum f_i, sum (p_i - c) x f_i): eq. (9) written out."""
    return np.concatenate(
        (forces_base.sum(axis=0), np.cross(points - center, forces_base).sum(axis=0))
    )


# ------------------------------------------------------------------------ static hold


def test_required_wrench_at_rest_is_the_weight(hand: HandModel) -> None:
    R = rotvec([0.3, -0.2, 1.0])
    w = required_wrench(hand, R, np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(w, [0, 0, hand.object_mass * G, 0, 0, 0], rtol=0, atol=1e-14)
    assert hand.object_mass == 1.0


@pytest.mark.parametrize("mu", [0.8, 0.05, 0.0])
def test_static_hold_at_c_init(hand: HandModel, c_init: Configuration, mu: float) -> None:
    """Friction-feasible forces whose sum is m g upward, zero moment about the centre;
    feasible even without friction because the normals point 30 deg upward."""
    points, frames = grasp_geometry(hand, c_init)
    x = c_init.p_base_object
    sol = solve(points, frames, x, np.array([0, 0, G, 0, 0, 0]), mu)
    assert sol.feasible, sol.message
    np.testing.assert_allclose(
        total_wrench(points, x, sol.forces_in_base), [0, 0, G, 0, 0, 0], rtol=0, atol=TOL
    )
    f = sol.forces_in_contact
    assert np.all(np.hypot(f[:, 0], f[:, 1]) <= -mu * f[:, 2] + TOL)
    if mu == 0.0:  # only normal pushes are left: m g / (3 sin 30 deg) = 6.54 N each
        np.testing.assert_allclose(f[:, 2], -G / (3 * 0.5), rtol=0, atol=1e-7)
        np.testing.assert_allclose(f[:, 0:2], 0.0, atol=1e-7)
    else:  # friction lowers the least-norm push below that
        assert np.all(-f[:, 2] < G / (3 * 0.5))


@pytest.mark.parametrize(
    ("mu", "feasible"), [(0.8, True), (0.65, True), (0.55, False), (0.05, False)]
)
def test_upside_down_hold_needs_friction_tan_30(
    hand: HandModel, c_init: Configuration, mu: float, feasible: bool
) -> None:
    """Hand upside down (gravity +z in the base frame): the fingers must supply -m g z.
    Per contact the normal push f_n has an upward part f_n sin 30 and friction at most
    mu f_n cos 30 downward, so it is possible iff mu > tan 30 = 0.577 (the inscribed
    16-facet pyramid keeps at least cos(pi/16) mu = 0.638 of 0.65)."""
    points, frames = grasp_geometry(hand, c_init)
    x = c_init.p_base_object
    sol = solve(points, frames, x, np.array([0, 0, -G, 0, 0, 0]), mu)
    assert sol.feasible is feasible, sol.message
    if feasible:
        np.testing.assert_allclose(
            total_wrench(points, x, sol.forces_in_base), [0, 0, -G, 0, 0, 0], atol=TOL
        )


def test_rotating_the_whole_grasp_rotates_the_forces(
    hand: HandModel, c_init: Configuration
) -> None:
    """Rotate contact points (about the centre), contact frames and the wrench by Q: the
    forces in the base frame turn by Q, those in the contact frames do not change."""
    points, frames = grasp_geometry(hand, c_init)
    x = c_init.p_base_object
    w = np.array([0.3, -0.2, G, 0.01, 0.02, -0.005])
    base = solve(points, frames, x, w, 0.8)
    assert base.feasible
    for seed in range(3):
        Q = Rotation.random(random_state=seed).as_matrix()
        turned = solve(
            x + (points - x) @ Q.T, Q @ frames, x, np.concatenate((Q @ w[0:3], Q @ w[3:6])), 0.8
        )
        assert turned.feasible
        np.testing.assert_allclose(turned.forces_in_base, base.forces_in_base @ Q.T, atol=TOL)
        np.testing.assert_allclose(turned.forces_in_contact, base.forces_in_contact, atol=TOL)


def test_forces_follow_a_rigid_turn_of_the_grasp_in_connect(
    hand: HandModel, c_init: Configuration
) -> None:
    """On the real system: a 30 deg turn about the vertical (gravity) axis is a rigid turn
    of the whole grasp. Half-way (t = T/2) the angular acceleration is zero and the sphere's
    gyroscopic moment vanishes (isotropic inertia), so the required wrench is the static
    one and the forces are the static forces at C_init turned by 15 deg. (At the ends the
    object is at rest but accelerating: d''(0) = 6 / T^2.)"""
    Q = rotvec([0.0, 0.0, math.radians(30.0)])
    result = connect(hand, c_init, Q, c_init.p_base_object)
    assert result.success, result.failure
    s = result.samples
    assert s.forces_base is not None
    k = int(np.flatnonzero(np.isclose(s.t, 0.5))[0])
    points, frames = grasp_geometry(hand, c_init)
    static = solve(points, frames, c_init.p_base_object, np.array([0, 0, G, 0, 0, 0]), 0.8)
    half = rotvec([0.0, 0.0, math.radians(15.0)])
    np.testing.assert_allclose(s.forces_base[k], static.forces_in_base @ half.T, atol=TOL)
    # At t = 0 the same forces plus the moment I alpha about the axis.
    moment = np.cross(s.contact_points[0] - c_init.p_base_object, s.forces_base[0]).sum(axis=0)
    alpha = 6.0 * math.radians(30.0)
    np.testing.assert_allclose(moment, [0.0, 0.0, hand.object_inertia[2, 2] * alpha], atol=TOL)


# ------------------------------------------------------------------- object, eq. (11)


def aniso_hand(hand: HandModel) -> HandModel:
    """The same model with an anisotropic object inertia, so the gyroscopic term counts."""
    xml = hand.xml.replace(
        'mass="1.0" diaginertia="0.004 0.004 0.004"', 'mass="1.0" diaginertia="0.002 0.004 0.005"'
    )
    assert xml != hand.xml
    return HandModel.from_xml_string(xml)


def test_object_wrench_equals_mujoco_free_body_inverse_dynamics(hand: HandModel) -> None:
    """w = M_O Vdot + h_O against mj_inverse on the object's free joint (separate MjData).

    MuJoCo's free joint: qvel = (v world, omega body), qacc = (a world, R^T alpha), and
    qfrc_inverse = (force world, moment in the body frame)."""
    other = aniso_hand(hand)
    m = copy.deepcopy(other.model)
    m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    d = mujoco.MjData(m)
    jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "object_free")
    qa, da = int(m.jnt_qposadr[jid]), int(m.jnt_dofadr[jid])
    rng = np.random.default_rng(4)
    for _ in range(5):
        rot = Rotation.random(random_state=rng)
        R = rot.as_matrix()
        V = rng.normal(size=6)
        Vdot = rng.normal(size=6)
        d.qpos[:] = m.qpos0
        d.qpos[qa : qa + 3] = [0.0, 0.0, 0.3]
        d.qpos[qa + 3 : qa + 7] = np.roll(rot.as_quat(), 1)  # (w, x, y, z)
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        d.qvel[da : da + 3] = V[0:3]
        d.qvel[da + 3 : da + 6] = R.T @ V[3:6]
        d.qacc[da : da + 3] = Vdot[0:3]
        d.qacc[da + 3 : da + 6] = R.T @ Vdot[3:6]
        mujoco.mj_inverse(m, d)
        w = required_wrench(other, R, V, Vdot)
        np.testing.assert_allclose(w[0:3], d.qfrc_inverse[da : da + 3], rtol=0, atol=TOL)
        np.testing.assert_allclose(R.T @ w[3:6], d.qfrc_inverse[da + 3 : da + 6], rtol=0, atol=TOL)
    # The parts: M_O = diag(m I, R I R^T), h_O = (-m g, omega x (R I R^T) omega).
    I_base = R @ other.object_inertia @ R.T
    np.testing.assert_allclose(object_mass_matrix(other, R)[3:6, 3:6], I_base, atol=1e-15)
    np.testing.assert_allclose(
        object_bias(other, R, V[3:6])[3:6], np.cross(V[3:6], I_base @ V[3:6]), atol=1e-15
    )


@pytest.fixture(scope="module")
def rolling_success(hand: HandModel, c_init: Configuration) -> ConnectResult:
    """A successful segment (kinematic and dynamic) that rolls and translates."""
    result = connect(
        hand, c_init, rotvec([0.0, math.radians(20.0), 0.0]),
        c_init.p_base_object + [0.01, 0.005, -0.005], ConnectSettings(steps=40),
    )  # fmt: skip
    assert result.success, result.failure
    return result


def test_object_equation_of_motion_at_every_sample(
    hand: HandModel, rolling_success: ConnectResult
) -> None:
    """Eq. (11) with eq. (9): sum_i G_i f_i = M_O Vdot_O + h_O at every sample, written out
    with Newton-Euler here; Vdot_O is the trajectory's acceleration (checked against the
    difference quotient of V_O)."""
    s = rolling_success.samples
    assert s.forces_base is not None and s.Vdot_object is not None
    m, I_O = hand.object_mass, hand.object_inertia
    for k in range(len(s.t)):
        R, x, V, Vdot = s.R_base_object[k], s.p_base_object[k], s.V_object[k], s.Vdot_object[k]
        I = R @ I_O @ R.T
        expected = np.concatenate(
            (m * Vdot[0:3] - m * hand.gravity, I @ Vdot[3:6] + np.cross(V[3:6], I @ V[3:6]))
        )
        got = total_wrench(s.contact_points[k], x, s.forces_base[k])
        np.testing.assert_allclose(got, expected, rtol=0, atol=TOL)
    # Vdot_O = dV_O/dt (second-order differences over the 41 samples, h = 0.025 s: error
    # ~h^2/6 |V'''| with |V'''| = 12 phi / T^3 ~ 4: 4e-4).
    fd = np.gradient(s.V_object, s.t, axis=0)  # second order, also on uneven samples
    np.testing.assert_allclose(s.Vdot_object[1:-1], fd[1:-1], rtol=0, atol=1e-3)


# --------------------------------------------------------------- hand, eqs. (10), (12)


class MujocoPath:
    """MuJoCo's inverse and forward dynamics of the hand on a separate MjData.

    The model copy has constraints disabled: the contacts are represented by the given
    forces, not by MuJoCo's soft contacts (and joint limits are CONNECT's business)."""

    def __init__(self, hand: HandModel) -> None:
        self.hand = hand
        self.m = copy.deepcopy(hand.model)
        self.m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        self.d = mujoco.MjData(self.m)
        ids = [mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in hand.joint_names]
        self.qadr = self.m.jnt_qposadr[ids]
        self.dadr = self.m.jnt_dofadr[ids]

    def _set(
        self,
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray,
        points: FloatArray,
        forces_on_object: FloatArray,
    ) -> None:
        m, d = self.m, self.d
        d.qpos[:] = m.qpos0
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        d.qfrc_applied[:] = 0.0
        d.ctrl[:] = 0.0
        d.qpos[self.qadr] = q
        d.qvel[self.dadr] = qd
        d.qacc[self.dadr] = qdd
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        # Each plate feels the reaction -f_i at p_i: as a wrench at the body's centre of mass.
        d.xfrc_applied[:] = 0.0
        for i, body in enumerate(self.hand.contact_body_ids):
            f = -forces_on_object[i]
            d.xfrc_applied[body, 0:3] += f
            d.xfrc_applied[body, 3:6] += np.cross(points[i] - d.xipos[body], f)

    def _xfrc_generalized(self) -> FloatArray:
        """J^T of every body's xfrc_applied (what MuJoCo's forward dynamics adds)."""
        m, d = self.m, self.d
        out = np.zeros(m.nv)
        for b in range(m.nbody):
            if d.xfrc_applied[b].any():
                mujoco.mj_applyFT(
                    m,
                    d,
                    d.xfrc_applied[b, 0:3].copy(),
                    d.xfrc_applied[b, 3:6].copy(),
                    d.xipos[b].copy(),
                    b,
                    out,
                )
        return out

    def inverse(
        self,
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray,
        points: FloatArray,
        forces_on_object: FloatArray,
    ) -> FloatArray:
        """Motor torques: mj_inverse's total generalized force less the plates' reactions.

        (mj_inverse does not subtract xfrc_applied itself: qfrc_inverse = M qacc + bias.)"""
        self._set(q, qd, qdd, points, forces_on_object)
        mujoco.mj_inverse(self.m, self.d)
        return (self.d.qfrc_inverse - self._xfrc_generalized())[self.dadr]

    def forward_residual(
        self,
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray,
        points: FloatArray,
        forces_on_object: FloatArray,
        tau: FloatArray,
    ) -> FloatArray:
        """M (qacc - qdd) [N m] when MuJoCo's forward dynamics is driven by tau and the
        plates' reactions (xfrc_applied): zero iff tau produces the planned qdd."""
        self._set(q, qd, qdd, points, forces_on_object)
        self.d.qfrc_applied[self.dadr] = tau
        mujoco.mj_forward(self.m, self.d)
        err = np.zeros(self.m.nv)
        diff = np.zeros(self.m.nv)
        diff[self.dadr] = self.d.qacc[self.dadr] - qdd
        mujoco.mj_mulM(self.m, self.d, err, diff)
        return err[self.dadr]


def test_joint_torques_equal_mujoco_inverse_dynamics(
    hand: HandModel, c_init: Configuration
) -> None:
    """dynamics.joint_torques (eqs. (10), (12)) = mj_inverse with the contact forces applied
    to the plates, at random states, velocities, accelerations and forces."""
    mj = MujocoPath(hand)
    rng = np.random.default_rng(8)
    for _ in range(5):
        q = c_init.q + rng.uniform(-0.2, 0.2, size=9)
        qd, qdd = rng.normal(size=9), rng.normal(size=9)
        forces = rng.normal(scale=5.0, size=(3, 3))
        hand.set_state(q, c_init.R_base_object, c_init.p_base_object, qd=qd)
        hand.update_dynamics()
        points, jacs = [], []
        for i in range(3):
            R_plate, p_plate = hand.contact_geom_pose(i)
            p = p_plate + R_plate @ np.array(
                [rng.uniform(-0.07, 0.07), rng.uniform(-0.03, 0.03), 0.005]
            )
            points.append(p)
            jacs.append(hand.point_jacobian(i, p)[0].copy())
        tau = joint_torques(hand, qdd, jacs, forces)
        pts = np.array(points)
        np.testing.assert_allclose(tau, mj.inverse(q, qd, qdd, pts, forces), rtol=0, atol=TOL)
        np.testing.assert_allclose(mj.forward_residual(q, qd, qdd, pts, forces, tau), 0.0, atol=TOL)


def test_connect_torques_equal_mujoco_inverse_dynamics(
    hand: HandModel, rolling_success: ConnectResult
) -> None:
    """Every sample of a successful segment: its torques are MuJoCo's inverse dynamics of
    its (q, qd, qdd) with its contact forces on the plates, and driving MuJoCo's forward
    dynamics with them reproduces its qdd."""
    mj = MujocoPath(hand)
    s = rolling_success.samples
    assert s.torques is not None and s.qdd is not None and s.forces_base is not None
    for k in range(len(s.t)):
        args = (s.q[k], s.qd[k], s.qdd[k], s.contact_points[k], s.forces_base[k])
        np.testing.assert_allclose(s.torques[k], mj.inverse(*args), rtol=0, atol=TOL)
        np.testing.assert_allclose(mj.forward_residual(*args, s.torques[k]), 0.0, atol=TOL)


def test_theta_ddot_is_the_rate_of_theta_dot(rolling_success: ConnectResult) -> None:
    """qdd (differentiated eq. (6)) = d(qd)/dt along the samples: second-order differences
    (np.gradient) at h = 0.025 s, error ~h^2/6 |qd'''|, and |qd'''| = O(10) rad/s^4 here."""
    s = rolling_success.samples
    assert s.qdd is not None
    fd = np.gradient(s.qd, s.t, axis=0)[1:-1]
    scale = float(np.abs(s.qdd).max())
    assert scale > 0.1
    np.testing.assert_allclose(s.qdd[1:-1], fd, rtol=0, atol=5e-3 * scale)


def test_joint1_torques_balance_the_vertical_angular_momentum(
    hand: HandModel, c_init: Configuration
) -> None:
    """The 30 deg turn about the vertical axis is rigid, and gravity has no moment about
    that axis: the three joint-1 torques together equal (I_hand,zz + I_object,zz) alpha_z,
    with the fingers' inertia about the axis summed here from MuJoCo's body data."""
    result = connect(hand, c_init, rotvec([0.0, 0.0, math.radians(30.0)]), c_init.p_base_object)
    assert result.success, result.failure
    s = result.samples
    assert s.torques is not None and s.Vdot_object is not None
    m = hand.model
    hand.set_state(c_init.q, c_init.R_base_object, c_init.p_base_object)
    I_zz = hand.object_inertia[2, 2]
    for b in range(1, m.nbody):
        if b == hand.object_body_id:
            continue
        xi = hand.data.xipos[b]
        R_i = hand.data.ximat[b].reshape(3, 3)
        I_zz += (R_i @ np.diag(m.body_inertia[b]) @ R_i.T)[2, 2] + m.body_mass[b] * (
            xi[0] ** 2 + xi[1] ** 2
        )
    np.testing.assert_allclose(
        s.torques[:, 0::3].sum(axis=1), I_zz * s.Vdot_object[:, 5], rtol=0, atol=TOL
    )
    assert np.abs(s.Vdot_object[:, 5]).max() > 3.0  # 6 phi / T^2 = 3.14 rad/s^2


# ------------------------------------------------------------------ sliding, eq. (8)


def test_sliding_force_lies_on_the_cone_boundary_opposite_the_slip(hand: HandModel) -> None:
    """Contact 0 slides while the object turns 10 deg about y: wherever it slips, its
    force is on the friction cone's boundary (|f_t| = -mu f_z) and its tangential part
    points against the slip; where the slip vanishes (the ends, at rest) it sticks."""
    start = initial_configuration(hand, (SLIDE, ROLL, ROLL))
    result = connect(
        hand, start, rotvec([0.0, math.radians(10.0), 0.0]), start.p_base_object,
        ConnectSettings(),
    )  # fmt: skip
    assert result.success, result.failure
    s = result.samples
    f = s.forces_contact
    assert f is not None
    mu = hand.friction
    speed = np.hypot(s.slip[:, 0, 0], s.slip[:, 0, 1])
    slipping = speed > 1e-9
    assert slipping.sum() >= len(s.t) - 2
    for k in np.flatnonzero(slipping):
        f_t, f_z = f[k, 0, 0:2], f[k, 0, 2]
        assert f_z < 0.0
        assert np.hypot(*f_t) == pytest.approx(-mu * f_z, abs=TOL)
        np.testing.assert_allclose(f_t / np.hypot(*f_t), -s.slip[k, 0] / speed[k], atol=1e-9)
    for k in np.flatnonzero(~slipping):
        assert np.hypot(*f[k, 0, 0:2]) <= -mu * f[k, 0, 2] + TOL
    # The rolling contacts stay within their cones.
    assert np.all(np.hypot(f[:, 1:, 0], f[:, 1:, 1]) <= -mu * f[:, 1:, 2] + TOL)


def test_connect_checks_the_hermite_rule_as_validate_does(
    hand: HandModel, c_init: Configuration, rolling_success: ConnectResult
) -> None:
    """CONNECT's dynamic pass measures q = integral of qd by the cubic Hermite rule between
    consecutive samples (validate's check): its worst value is that rule's residual computed
    here from the samples, and a tolerance below it fails the segment, by name, at the end
    sample of the first interval over it."""
    from reorient.connect.checks import FailureReason

    s = rolling_success.samples
    assert s.qdd is not None
    h = np.diff(s.t)[:, None]
    residual = np.abs(s.q[1:] - s.q[:-1] - 0.5 * h * (s.qd[1:] + s.qd[:-1])
                      - h * h * (s.qdd[:-1] - s.qdd[1:]) / 12.0).max(axis=1)  # fmt: skip
    worst = rolling_success.worst["hermite_residual_rad"]
    assert worst == pytest.approx(float(residual.max()), rel=1e-12)
    assert 0.0 < worst < ConnectSettings().hermite_tolerance
    strict = connect(
        hand, c_init, rotvec([0.0, math.radians(20.0), 0.0]),
        c_init.p_base_object + [0.01, 0.005, -0.005],
        ConnectSettings(steps=40, hermite_tolerance=0.5 * worst),
    )  # fmt: skip
    assert strict.failure is not None
    assert strict.failure.reason is FailureReason.UNRESOLVED_STEP
    first = int(np.flatnonzero(residual > 0.5 * worst)[0])
    assert strict.failure.time == pytest.approx(float(s.t[first + 1]))
    assert "q = integral of qd" in strict.failure.detail
