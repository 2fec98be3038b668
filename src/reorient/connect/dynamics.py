"""The dynamic pass of CONNECT: eqs. (9)-(12) of the paper.

Frames and conventions: the object's twist ``V_O = (v_O, omega_O)`` is of its centre
of mass, in the base frame {U}; contact forces are the forces of the fingers ON the
object, in {U} and in each contact frame {Oi} (z = the object's outward normal, so a
pushing finger has ``f_z < 0``).

* Object, eq. (11): ``M_O Vdot_O = f_O - h_O`` with ``M_O = diag(m I, R I_O R^T)`` and
  ``h_O = (-m g, omega x (R I_O R^T) omega)``; so the fingers must supply the wrench
  ``w = M_O Vdot_O + h_O`` (force, moment about the centre).
* Contact forces, eqs. (7)-(9): the least-norm forces in the friction cones that make
  ``sum_i G_i f_i = w`` (:mod:`reorient.connect.contact_forces`).
* Hand, eqs. (10), (12): ``tau = M_H theta_ddot + h_H - tau_H``, with
  ``tau_H = -sum_i J_p,i^T f_i`` (the reaction of the object on each finger's contact
  link, ``J_p,i`` its point Jacobian at contact i) and
  M_H, h_H from MuJoCo.
* theta_ddot: the time derivative of eq. (6)'s solution along the integrated flow,
  by a central difference of ``theta_dot(t, theta, eta)`` along ``(1, theta_dot, eta_dot)``
  with step 1e-6 s (truncation ~1e-12 relative, round-off ~1e-10).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numba import njit
from numpy.typing import NDArray

from reorient.connect import contact_forces as cf
from reorient.connect import kinematic_kernel
from reorient.connect.checks import FailureReason
from reorient.connect.segments import ConnectResult, ConnectSettings, Failure
from reorient.connect.trajectory import ObjectTrajectory
from reorient.model import mujoco_native
from reorient.model.contact_kinematics import ContactMode, ContactSystem, contact_system
from reorient.model.hand_model import HandModel
from reorient.model.layouts import TRAJ_DURATION

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Time step [s] of the central difference that gives theta_ddot.
DIFFERENCE_STEP = 1e-6


def object_mass_matrix(hand: HandModel, R_base_object: FloatArray) -> FloatArray:
    """M_O of eq. (11), shape (6, 6): mass and the inertia about the centre in {U}."""
    M = np.zeros((6, 6))
    M[0:3, 0:3] = hand.object_mass * np.eye(3)
    M[3:6, 3:6] = R_base_object @ hand.object_inertia @ R_base_object.T
    return M


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def object_bias(hand: HandModel, R_base_object: FloatArray, omega_base: FloatArray) -> FloatArray:
    """h_O of eq. (11), shape (6,): gravity and the gyroscopic moment."""
    inertia_base = R_base_object @ hand.object_inertia @ R_base_object.T
    out = np.empty(6)
    out[0:3] = -hand.object_mass * np.asarray(hand.gravity)
    out[3:6] = _cross(omega_base, inertia_base @ omega_base)
    return out


def required_wrench(
    hand: HandModel, R_base_object: FloatArray, V_object: FloatArray, Vdot_object: FloatArray
) -> FloatArray:
    """w = M_O Vdot_O + h_O: the wrench the contact forces must supply, shape (6,)."""
    inertia_base = R_base_object @ hand.object_inertia @ R_base_object.T
    omega = V_object[3:6]
    out = np.empty(6)
    out[0:3] = hand.object_mass * (Vdot_object[0:3] - np.asarray(hand.gravity))
    out[3:6] = inertia_base @ Vdot_object[3:6] + _cross(omega, inertia_base @ omega)
    return out


def joint_torques(
    hand: HandModel, qdd: FloatArray, jacobians_p: list[FloatArray], forces_base: FloatArray
) -> FloatArray:
    """Eqs. (10), (12): tau = M_H qdd + h_H + sum_i J_p,i^T f_i (after ``update_dynamics``)."""
    tau = hand.hand_mass_matrix() @ qdd + hand.hand_bias_forces()
    for J, f in zip(jacobians_p, forces_base, strict=True):
        tau += J.T @ f
    return tau


@njit(cache=True)
def _sample_dynamics(
    model: np.uint64, data: np.uint64, qpos: FloatArray, qvel: FloatArray, qacc: FloatArray,
    hand_qpos: IntArray, object_qpos: int, object_dof: int, quat: FloatArray,
    geom_xmat: FloatArray, geom_xpos: FloatArray, xpos: FloatArray, dofs: IntArray,
    armature: FloatArray, rne: FloatArray, jp: FloatArray, jr: FloatArray, kinds: IntArray,
    statics: FloatArray, finger_geoms: IntArray, finger_bodies: IntArray, traj: FloatArray,
    n_rows: int, body: FloatArray, h: float, t_s: FloatArray, Y: FloatArray, out_all: FloatArray,
    jacp_all: FloatArray, qdd: FloatArray, Vdot: FloatArray, wrench: FloatArray,
    tau0: FloatArray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """Per sample k at the recorded state (t_s[k], Y[k]): eqs. (3)-(6) (``out_all[k]``,
    ``jacp_all[k]``), theta_ddot by differences along the flow, Vdot_O, the wrench
    ``w = M_O Vdot_O + h_O`` of eq. (11) and ``tau0 = M_H theta_ddot + h_H`` (eq. (12)
    without the contact forces). ``body`` = (mass, I_O row-major (9), gravity (3)).
    """
    N = t_s.shape[0]
    nq = dofs.shape[0]
    n = kinds.shape[0]
    ny = Y.shape[1]
    nout = out_all.shape[1]
    duration = traj[TRAJ_DURATION]
    J = np.empty((n_rows, nq))
    tmp_out = np.empty(nout)
    tmp_jacp = np.empty((n, 3, nq))
    yy = np.empty(ny)
    f1 = np.empty(nq)
    f2 = np.empty(nq)
    R = np.empty((3, 3))
    x = np.empty(3)
    V = np.empty(6)
    Ib = np.empty((3, 3))
    RI = np.empty((3, 3))
    for k in range(N):
        t = t_s[k]
        y = Y[k]
        static = statics[k]
        out = out_all[k]
        kinematic_kernel.evaluate(
            model, data, qpos, hand_qpos, object_qpos, quat, geom_xmat, geom_xpos, xpos, dofs,
            jp, jr, kinds, static, finger_geoms, finger_bodies, traj, t, y, out, J, jacp_all[k],
            R, x, V, False,
        )  # fmt: skip
        # theta_ddot: differences of theta_dot along (1, theta_dot, eta_dot), one-sided at
        # the ends of the segment.
        one_sided = t - h < 0.0 or t + h > duration
        sign = 1.0 if t - h < 0.0 else -1.0
        for j in range(2):  # one-sided: t +- h, t +- 2h; central: t + h, t - h
            if one_sided:
                step = sign * h * (j + 1.0)
            else:
                step = h if j == 0 else -h
            for a in range(ny):
                yy[a] = y[a] + step * out[a]
            kinematic_kernel.evaluate(
                model, data, qpos, hand_qpos, object_qpos, quat, geom_xmat, geom_xpos, xpos,
                dofs, jp, jr, kinds, static, finger_geoms, finger_bodies, traj, t + step, yy,
                tmp_out, J, tmp_jacp, R, x, V, False,
            )  # fmt: skip
            if j == 0:
                f1[:] = tmp_out[:nq]
            else:
                f2[:] = tmp_out[:nq]
        for a in range(nq):
            if one_sided:
                qdd[k, a] = sign * (-3.0 * out[a] + 4.0 * f1[a] - f2[a]) / (2.0 * h)
            else:
                qdd[k, a] = (f1[a] - f2[a]) / (2.0 * h)
        # the object: eq. (11)
        kinematic_kernel.object_pose(traj, t, R, x, V)
        kinematic_kernel.object_acceleration(traj, t, Vdot[k])
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for c in range(3):
                    acc += R[a, c] * body[1 + 3 * c + b]
                RI[a, b] = acc
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for c in range(3):
                    acc += RI[a, c] * R[b, c]
                Ib[a, b] = acc
        w = V[3:6]
        Iw0 = Ib[0, 0] * w[0] + Ib[0, 1] * w[1] + Ib[0, 2] * w[2]
        Iw1 = Ib[1, 0] * w[0] + Ib[1, 1] * w[1] + Ib[1, 2] * w[2]
        Iw2 = Ib[2, 0] * w[0] + Ib[2, 1] * w[1] + Ib[2, 2] * w[2]
        gyro = (w[1] * Iw2 - w[2] * Iw1, w[2] * Iw0 - w[0] * Iw2, w[0] * Iw1 - w[1] * Iw0)
        for a in range(3):
            wrench[k, a] = body[0] * (Vdot[k, a] - body[10 + a])
            wrench[k, 3 + a] = (Ib[a, 0] * Vdot[k, 3] + Ib[a, 1] * Vdot[k, 4]
                                + Ib[a, 2] * Vdot[k, 5] + gyro[a])  # fmt: skip
        # the hand without contact forces: eq. (12) by MuJoCo's recursive Newton-Euler
        mujoco_native.set_configuration(model, data, qpos, hand_qpos, object_qpos, quat, y[:nq],
                                        R, x)  # fmt: skip
        mujoco_native.hand_inverse_dynamics(
            model, data, qvel, qacc, dofs, object_dof, armature, rne, out[:nq], qdd[k], R, V,
            tau0[k],
        )


#: Below this slip speed [m/s] a sliding contact is treated as sticking (eq. (8) needs a
#: slip direction; the object is at rest at both ends of every segment).
MIN_SLIP_SPEED = 1e-9


def _force_modes(modes: list[ContactMode], slip: FloatArray) -> list[ContactMode]:
    """Contact modes for the force problem: a sliding contact that does not slip sticks."""
    return [
        ContactMode.ROLLING
        if m is ContactMode.SLIDING and float(np.hypot(*slip[i])) < MIN_SLIP_SPEED
        else m
        for i, m in enumerate(modes)
    ]


def dynamic_pass(
    hand: HandModel,
    kinematic: ConnectResult,
    trajectory: ObjectTrajectory,
    settings: ConnectSettings,
) -> ConnectResult:
    """Check the dynamic validity of a kinematically valid segment (eqs. (9)-(12)).

    At every sample, at the recorded (drift-corrected) state: theta_dot, the contact points
    and frames are re-evaluated (the kinematic pass recorded them one correction earlier),
    theta_ddot comes from differences along the flow, then the required wrench, the
    contact forces and the joint torques. The compiled part runs in
    :func:`_sample_dynamics`; the forces come from quadprog, sample by sample.

    Returns:
        The result with ``qdd``, ``Vdot_object``, ``forces_base``, ``forces_contact`` and
        ``torques`` filled in; a failure "no friction-feasible contact forces" or "torque
        limit" with its time stops the pass (the samples end at the failing one).
    """
    s = kinematic.samples
    contacts = kinematic.end.contacts if kinematic.end is not None else ()
    modes = [c.mode for c in contacts]
    n, n_c, nq = len(s.t), s.eta.shape[1], s.q.shape[1]
    # The contact pairs' charts may change within the segment; eta was recorded in the
    # chart valid at that sample, so evaluate with the geometry recorded with it.
    systems: dict[int, ContactSystem] = {}
    chart_of = s.contacts or (contacts,) * n
    for pairs in chart_of:
        if id(pairs) not in systems:
            systems[id(pairs)] = contact_system(hand, pairs)
    statics = np.stack([systems[id(pairs)].static for pairs in chart_of])
    system = systems[id(chart_of[0])]
    native = hand.native()
    body = np.concatenate(
        ([hand.object_mass], np.ravel(hand.object_inertia), np.asarray(hand.gravity))
    ).astype(np.float64)
    Y = np.concatenate((s.q, s.eta.reshape(n, -1)), axis=1)
    out = np.empty((n, nq + 29 * n_c))
    jacp = np.empty((n, n_c, 3, nq))
    qdd = np.empty((n, nq))
    Vdot = np.empty((n, 6))
    wrench = np.empty((n, 6))
    tau = np.empty((n, nq))
    _sample_dynamics(
        native.model, native.data, native.qpos, native.qvel, native.qacc, native.hand_qpos,
        native.object_qpos, native.object_dof, native.quat, native.geom_xmat, native.geom_xpos,
        native.xpos, native.hand_dofs, native.armature, native.rne, system.jacp_body,
        system.jacr_body, system.kinds,
        statics, system.finger_geoms, system.finger_bodies, trajectory.packed(),
        system.n_rows, body, DIFFERENCE_STEP, np.ascontiguousarray(s.t), Y, out, jacp, qdd,
        Vdot, wrench, tau,
    )  # fmt: skip
    geo = out[:, nq + 5 * n_c :].reshape(n, n_c, 24)
    qd = out[:, :nq].copy()
    passive = hand.passive_torques(s.q, qd)  # joint damping and springs (None: there are none)
    if passive is not None:
        tau += passive
    points = geo[:, :, 0:3].copy()
    frames = geo[:, :, 3:12].reshape(n, n_c, 3, 3).copy()
    slip = geo[:, :, 22:24]
    mu = settings.planning_friction(hand.friction)
    weight = hand.object_mass * float(np.linalg.norm(hand.gravity))
    f_min = settings.normal_force_bound(weight)
    forces = _contact_forces(hand, modes, points, frames, s.p_base_object, wrench, slip, mu, f_min)
    count = forces.count
    f_base = np.zeros((n, n_c, 3))
    f_contact = np.zeros((n, n_c, 3))
    f_base[:count] = forces.forces_in_base
    f_contact[:count] = forces.forces_in_contact
    # eqs. (10), (12): tau = M_H qdd + h_H + sum_i J_p,i^T f_i
    tau[:count] += np.einsum("kicj,kic->kj", jacp[:count], f_base[:count])
    tau[count:] = 0.0
    ratio = np.abs(tau[:count]) / hand.torque_limit
    over = np.flatnonzero((ratio > 1.0).any(axis=1))
    # q = integral of qd between samples (the cubic Hermite rule, as validate checks it)
    h = np.diff(s.t)[:, None]
    rule = np.abs(s.q[1:] - s.q[:-1] - 0.5 * h * (qd[1:] + qd[:-1])
                  - h * h * (qdd[:-1] - qdd[1:]) / 12.0)  # fmt: skip
    hermite = rule.max(axis=1, initial=0.0)
    unresolved = np.flatnonzero(hermite > settings.hermite_tolerance)
    failure: Failure | None = None
    last = count
    if unresolved.size and int(unresolved[0]) + 1 < min(count, over[0] if over.size else n):
        k = int(unresolved[0])
        j = int(np.argmax(rule[k]))
        failure = Failure(
            FailureReason.UNRESOLVED_STEP,
            float(s.t[k + 1]),
            f"q = integral of qd off by {hermite[k]:.2e} rad at joint {hand.joint_names[j]} "
            f"between t = {s.t[k]:.3f} s and {s.t[k + 1]:.3f} s (the samples do not resolve "
            f"the motion)",
        )
        last = k + 2
    elif over.size:
        k = int(over[0])
        j = int(np.argmax(ratio[k]))
        failure = Failure(
            FailureReason.TORQUE_LIMIT,
            float(s.t[k]),
            f"joint {hand.joint_names[j]} needs {tau[k, j]:.3f} N m, "
            f"limit {hand.torque_limit[j]:.3f} N m",
        )
        last = k + 1
    elif forces.failure is not None:
        failure = Failure(FailureReason.NO_FORCES, float(s.t[count]), forces.failure.message)
        last = count + 1
    worst = dict(kinematic.worst)
    processed = min(last, count)
    if processed:
        worst["torque_ratio"] = float(ratio[:processed].max())
        worst["min_normal_force_N"] = float(forces.min_normal_force[:processed].min())
    if last > 1:
        worst["hermite_residual_rad"] = float(hermite[: last - 1].max())
    samples = replace(
        s,
        t=s.t[:last],
        R_base_object=s.R_base_object[:last],
        p_base_object=s.p_base_object[:last],
        q=s.q[:last],
        eta=s.eta[:last],
        V_object=s.V_object[:last],
        slip=s.slip[:last],
        contacts=s.contacts[:last],
        qd=qd[:last],
        contact_points=points[:last],
        contact_frames=frames[:last],
        qdd=qdd[:last],
        Vdot_object=Vdot[:last],
        forces_base=f_base[:last],
        forces_contact=f_contact[:last],
        torques=tau[:last],
    )
    steps = kinematic.integration_steps
    if failure is not None:
        return ConnectResult(False, failure, samples, None, worst, steps)
    return ConnectResult(True, None, samples, kinematic.end, worst, steps)


def _contact_forces(
    hand: HandModel, modes: list[ContactMode], points: FloatArray, frames: FloatArray,
    centers: FloatArray, wrench: FloatArray, slip: FloatArray, mu: float, f_min: float,
) -> cf.RollingForceSequence:  # fmt: skip
    """Forces of eqs. (7)-(9) at every sample, up to the first without feasible forces.

    ``mu`` is the planning friction (the model's, less the margin), ``f_min`` [N] the least
    normal force.
    """
    if all(m is ContactMode.ROLLING for m in modes):
        return cf.solve_rolling_sequence(points, frames, centers, wrench, mu, f_min)
    n, n_c = points.shape[0], points.shape[1]
    f_contact = np.zeros((n, n_c, 3))
    f_base = np.zeros((n, n_c, 3))
    min_normal = np.zeros(n)
    for k in range(n):
        problem = cf.build_contact_force_problem(
            points[k], frames[k], centers[k], wrench[k], _force_modes(modes, slip[k]),
            mu, slip_velocity_in_contact=slip[k], f_min=f_min,
        )  # fmt: skip
        sol = cf.solve_contact_forces(problem)
        if not sol.feasible:
            return cf.RollingForceSequence(k, f_contact[:k], f_base[:k], min_normal[:k], sol)
        f_contact[k], f_base[k], min_normal[k] = (
            sol.forces_in_contact, sol.forces_in_base, sol.min_normal_force,
        )  # fmt: skip
    return cf.RollingForceSequence(n, f_contact, f_base, min_normal, None)
