"""Controllers that execute a plan on the simulated hand (``reorient simulate``, issue 13).

Frames: ``base`` is the palm frame {U} (MuJoCo's world frame); object poses are the
object frame {O} in {U}; every vector below is in {U}.

* ``ff``: the plan's joint torques (eq. (12)) as feedforward.
* ``pd``: joint PD tracking of the planned ``theta(t)``.
* ``ff+pd``: both (the executor of issue 7).
* ``ff+pd+object``: ``ff+pd`` whose joint reference is corrected from the object's measured
  pose. With the planned pose ``(R_p, x_p)`` and the measured one ``(R, x)``, the pose error
  is ``e_x = x_p - x`` and ``e_R = log(R_p R^T)`` (a rotation vector in {U}). Moving the
  object rigidly by ``(e_x, e_R)`` moves its material point at contact ``i`` (position
  ``c_i``) by ``d_i = e_x + e_R x (c_i - x)``; a rolling contact's plate point moves with it,
  so the fingers must move by ``J_i dq_i = d_i`` (``J_i`` the (3, 3) translational Jacobian
  of finger i's plate at ``c_i``, the rolling constraint of eq. (5)). The reference becomes
  ``q_ref + k dq`` with ``dq`` from damped least squares. Under a model error the object
  drifts from the plan (it slips under less friction, sags under more mass, starts
  displaced); the correction re-aims the fingers so that the grasp carries it back.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.errors import ReorientError
from reorient.model.hand_model import HandModel, contact_jacobian

FloatArray = NDArray[np.float64]

#: Controllers: feedforward torques only, PD tracking only, both, and both with the
#: object-pose correction of the joint reference.
CONTROLLERS = ("ff", "pd", "ff+pd", "ff+pd+object")
DEFAULT_CONTROLLER = "ff+pd"


@dataclass(frozen=True)
class ObjectGains:
    """Gains of the object-pose correction (``ff+pd+object``).

    Attributes:
        gain: ``k``, fraction of the pose error corrected in the joint reference, in (0, 2].
        integral: ``k_i`` [1/s], rate at which the correction is accumulated (integral
            action: ``I += k_i T dq`` every period ``T``; the reference is
            ``q_ref + k dq + I``), so that a persistent error (slip, a sagging heavier
            object) is removed rather than only reduced to ``e / (1 + k)``.
        damping: damping ``lambda`` [m] of the least-squares solve of ``J_i dq_i = d_i``
            (keeps ``dq`` bounded near a singular finger).
        period: the correction is recomputed every this many seconds [s] (a pose sensor's
            rate; 2 ms = 500 Hz); the joint PD runs at every step.
        max_correction: largest ``|dq|_inf`` [rad] applied (a bad measurement cannot fling
            the fingers).
        position: correct the position error as well (``e_x``); by default only the
            orientation (``e_x = 0``), whose displacements ``e_R x (c_i - x)`` are tangent to
            a sphere at its contacts, so the correction rolls the object without changing
            how hard the fingers squeeze it.
    """

    gain: float = 0.5
    integral: float = 10.0
    damping: float = 0.03
    period: float = 0.002
    max_correction: float = 0.05
    position: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.gain) and 0.0 < self.gain <= 2.0):
            raise ReorientError(f"object gain must be within (0, 2], got {self.gain!r}")
        if not (math.isfinite(self.integral) and self.integral >= 0.0):
            raise ReorientError(f"object integral gain must be >= 0, got {self.integral!r}")
        for name in ("damping", "period", "max_correction"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ReorientError(f"object {name} must be > 0, got {value!r}")


def control_torques(
    controller: str,
    ref_q: FloatArray,
    ref_qd: FloatArray,
    ref_tau: FloatArray,
    q: FloatArray,
    qd: FloatArray,
    kp: FloatArray,
    kd: FloatArray,
    torque_limit: FloatArray,
    torque_scale: float = 1.0,
) -> FloatArray:
    """Joint torques of one controller, clipped to the actuators' force range.

    Args:
        controller: one of :data:`CONTROLLERS` (``ff+pd+object`` is ``ff+pd`` here; its
            correction is already in ``ref_q``).
        ref_q, ref_qd, ref_tau: shape (n,), reference angles [rad], rates [rad/s], torques
            [N m].
        q, qd: shape (n,), measured angles [rad] and rates [rad/s].
        kp, kd: shape (n,), PD gains [N m/rad], [N m s/rad].
        torque_limit: shape (n,), symmetric limits [N m].
        torque_scale: factor on the feedforward torques (0 switches them off).

    Returns:
        shape (n,), the torques to apply [N m].
    """
    tau = np.zeros_like(q)
    if controller != "pd":
        tau += torque_scale * ref_tau
    if controller != "ff":
        tau += kp * (ref_q - q) + kd * (ref_qd - qd)
    return np.clip(tau, -torque_limit, torque_limit)


def object_correction(
    hand: HandModel,
    R_planned: FloatArray,
    p_planned: FloatArray,
    R_measured: FloatArray,
    p_measured: FloatArray,
    gains: ObjectGains,
) -> FloatArray:
    """Joint step ``dq`` that moves the grasped object from its measured pose to
    the planned one (module docstring), at the hand's current state.

    Args:
        hand: the simulation's model with its current state (joint angles and the object's
            TRUE pose: the plates' Jacobians are those of the real hand).
        R_planned, p_planned: shape (3, 3), (3,) [m], the planned object pose now.
        R_measured, p_measured: shape (3, 3), (3,) [m], the measured object pose (may
            carry sensor noise).
        gains: :class:`ObjectGains`.

    Returns:
        shape (n_joints,), ``dq`` [rad] (the controller scales it by ``k`` and integrates it).
    """
    e_x = p_planned - p_measured if gains.position else np.zeros(3)
    e_R = so3.log_map(R_planned @ R_measured.T)
    points, _ = hand.contact_points()
    J = contact_jacobian(hand, points)
    d = (e_x[None, :] + np.cross(e_R[None, :], points - p_measured[None, :])).ravel()
    lam2 = gains.damping**2
    dq = np.zeros(hand.n_joints)
    for f in range(hand.n_fingers):
        rows, joints = slice(3 * f, 3 * f + 3), hand.finger_joints[f]
        Jf = J[rows][:, joints]
        dq[joints] = Jf.T @ np.linalg.solve(Jf @ Jf.T + lam2 * np.eye(3), d[rows])
    return dq


class ObjectPoseCorrection:
    """The state of the ``ff+pd+object`` correction: ``k dq + I``, clipped.

    Call :meth:`update` every ``gains.period`` with the current poses; :attr:`value` is
    the correction of the joint reference [rad], shape (n_joints,).
    """

    def __init__(self, n_joints: int, gains: ObjectGains) -> None:
        """Zero correction and integral."""
        self.gains = gains
        self.integral = np.zeros(n_joints)
        self.value = np.zeros(n_joints)

    def update(
        self, hand: HandModel, R_planned: FloatArray, p_planned: FloatArray,
        R_measured: FloatArray, p_measured: FloatArray,
    ) -> FloatArray:  # fmt: skip
        """New correction from the pose error (:func:`object_correction`)."""
        g = self.gains
        dq = object_correction(hand, R_planned, p_planned, R_measured, p_measured, g)
        limit = g.max_correction
        if g.integral > 0.0:
            self.integral = np.clip(self.integral + g.integral * g.period * dq, -limit, limit)
        self.value = np.clip(g.gain * dq + self.integral, -limit, limit)
        return self.value
