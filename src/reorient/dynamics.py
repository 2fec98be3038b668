"""The dynamic pass of CONNECT: eqs. (9)-(12) of the paper.

Frames and conventions: the object's twist ``V_O = (v_O, omega_O)`` is of its centre
of mass, in the base frame {U}; contact forces are the forces of the fingers ON the
object, in {U} and in each contact frame {Oi} (z = the object's outward normal, so a
pushing finger has ``f_z < 0``).

* Object, eq. (11): ``M_O Vdot_O = f_O - h_O`` with ``M_O = diag(m I, R I_O R^T)`` and
  ``h_O = (-m g, omega x (R I_O R^T) omega)``; so the fingers must supply the wrench
  ``w = M_O Vdot_O + h_O`` (force, moment about the centre).
* Contact forces, eqs. (7)-(9): the least-norm forces in the friction cones that make
  ``sum_i G_i f_i = w`` (:mod:`reorient.contact_forces`).
* Hand, eqs. (10), (12): ``tau = M_H theta_ddot + h_H - tau_H``, with
  ``tau_H = -sum_i J_p,i^T f_i`` (the reaction of the object on each plate) and
  M_H, h_H from MuJoCo.
* theta_ddot: the time derivative of eq. (6)'s solution along the integrated flow,
  by a central difference of ``theta_dot(t, theta, eta)`` along ``(1, theta_dot, eta_dot)``
  with step 1e-6 s (truncation ~1e-12 relative, round-off ~1e-10).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from reorient import contact_forces as cf
from reorient.connect import (
    ConnectResult,
    ConnectSettings,
    Failure,
    FailureReason,
    _KinematicPass,
)
from reorient.contact_kinematics import ContactMode, KinematicRates
from reorient.hand_model import HandModel
from reorient.trajectory import ObjectTrajectory

FloatArray = NDArray[np.float64]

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


def _qdd_along_flow(
    kp: _KinematicPass, t: float, q: FloatArray, eta: FloatArray, ev: KinematicRates
) -> FloatArray:
    """theta_ddot at a sample: d/dt of eq. (6)'s theta_dot along the flow; ``ev`` at (t, q, eta)."""
    h = DIFFERENCE_STEP
    T = kp.trajectory.duration
    if t - h < 0.0:
        f1 = kp.evaluate(t + h, q + h * ev.qd, eta + h * ev.eta_dot).qd
        f2 = kp.evaluate(t + 2 * h, q + 2 * h * ev.qd, eta + 2 * h * ev.eta_dot).qd
        return (-3.0 * ev.qd + 4.0 * f1 - f2) / (2 * h)
    if t + h > T:
        b1 = kp.evaluate(t - h, q - h * ev.qd, eta - h * ev.eta_dot).qd
        b2 = kp.evaluate(t - 2 * h, q - 2 * h * ev.qd, eta - 2 * h * ev.eta_dot).qd
        return (3.0 * ev.qd - 4.0 * b1 + b2) / (2 * h)
    fp = kp.evaluate(t + h, q + h * ev.qd, eta + h * ev.eta_dot).qd
    fm = kp.evaluate(t - h, q - h * ev.qd, eta - h * ev.eta_dot).qd
    return (fp - fm) / (2 * h)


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

    Returns:
        The result with ``qdd``, ``Vdot_object``, ``forces_base``, ``forces_contact`` and
        ``torques`` filled in; a failure "no friction-feasible contact forces" or "torque
        limit" with its time stops the pass.
    """
    s = kinematic.samples
    contacts = kinematic.end.contacts if kinematic.end is not None else ()
    modes = [c.mode for c in contacts]
    kp = _KinematicPass(hand, trajectory, contacts, settings)
    n, n_c, nq = len(s.t), s.eta.shape[1], s.q.shape[1]
    qdd = np.zeros((n, nq))
    qd = s.qd.copy()
    points = s.contact_points.copy()
    frames = s.contact_frames.copy()
    Vdot = np.zeros((n, 6))
    f_base = np.zeros((n, n_c, 3))
    f_contact = np.zeros((n, n_c, 3))
    tau = np.zeros((n, nq))
    worst = dict(kinematic.worst)
    limit = hand.torque_limit
    failure: Failure | None = None
    last = n
    for k in range(n):
        t = float(s.t[k])
        # The contact pairs' charts may have changed within the segment; eta was recorded
        # in the chart valid at that sample, so use the geometry recorded with it.
        if s.contacts and s.contacts[k] is not kp.contacts:
            kp.set_contacts(s.contacts[k])
        # The evaluation at the recorded (corrected) state gives the exact theta_dot, contact
        # points and frames of this sample; the kinematic pass recorded them one drift
        # correction earlier.
        ev = kp.evaluate(t, s.q[k], s.eta[k])
        qd[k] = ev.qd
        points[k] = ev.points
        frames[k] = ev.R_base_Oi
        qdd[k] = _qdd_along_flow(kp, t, s.q[k], s.eta[k], ev)
        Vdot[k] = trajectory.acceleration(t)
        R, x = s.R_base_object[k], s.p_base_object[k]
        wrench = required_wrench(hand, R, s.V_object[k], Vdot[k])
        problem = cf.build_contact_force_problem(
            points[k], frames[k], x, wrench, _force_modes(modes, ev.slip), hand.friction,
            slip_velocity_in_contact=ev.slip if ContactMode.SLIDING in modes else None,
        )  # fmt: skip
        sol = cf.solve_contact_forces(problem)
        if not sol.feasible:
            failure = Failure(FailureReason.NO_FORCES, t, sol.message)
            last = k + 1
            break
        f_base[k], f_contact[k] = sol.forces_in_base, sol.forces_in_contact
        hand.set_state(s.q[k], R, x, qd=qd[k], V_object=s.V_object[k])
        hand.update_dynamics()
        jacs = list(ev.jacp)
        tau[k] = joint_torques(hand, qdd[k], jacs, f_base[k])
        ratio = np.abs(tau[k]) / limit
        worst["torque_ratio"] = max(worst.get("torque_ratio", 0.0), float(np.max(ratio)))
        worst["min_normal_force_N"] = min(
            worst.get("min_normal_force_N", math.inf), sol.min_normal_force
        )
        if np.any(ratio > 1.0):
            j = int(np.argmax(ratio))
            failure = Failure(
                FailureReason.TORQUE_LIMIT,
                t,
                f"joint {hand.joint_names[j]} needs {tau[k, j]:.3f} N m, limit {limit[j]:.3f} N m",
            )
            last = k + 1
            break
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
    if failure is not None:
        return ConnectResult(False, failure, samples, None, worst)
    return ConnectResult(True, None, samples, kinematic.end, worst)
