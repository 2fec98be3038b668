"""Execute a plan in MuJoCo's physics and measure how well it works (issue 7).

The planner (paper section IV-B) solves an *inverse* problem with a quasi-exact rigid model:
rolling contacts (eq. (5) with ``B_i = [E_3 0]``), Coulomb cones (eq. (7)) and the joint
torques of eq. (12). Here the *forward* problem is solved by an independent engine: MuJoCo's
simulator with its own (soft, convex-optimisation) contact model, driven by the plan's
torques as feedforward and, optionally, joint PD tracking of the planned ``theta(t)``.

Frames: ``base`` is the palm frame {U} = MuJoCo's world frame (z up, gravity along -z);
``object`` is the object frame {O} at the sphere's centre. Quaternions are (w, x, y, z).
A MuJoCo *contact frame* has its first axis along the contact normal and the other two
spanning the tangent plane; the contact position is midway between the two surfaces.

Contact model chosen (see docs/simulation.md for the evidence):

* ``condim = 3`` -- point contact with Coulomb friction: normal force plus a 2-D tangential
  force, no torsional or rolling moment. This is exactly the paper's rolling contact: the
  relative *translational* velocity is zero (``v_x = v_y = v_z = 0``), the relative angular
  velocity is free (no rolling resistance, and the spin ``omega_z`` is not resisted either;
  the planner's forces contain no contact moments). ``condim = 4`` would add torsional
  friction the planner never budgeted for, ``condim = 6`` rolling resistance as well. Spin
  is not a free motion of the grasp: three non-collinear point contacts fix the sphere.
* ``cone = elliptic`` -- the circular cone of eq. (7) rather than MuJoCo's default pyramid.
* ``solref = (0.002, 1.0)``, ``solimp = (0.99, 0.999, 0.001)`` -- stiff, critically damped
  contacts: MuJoCo's constraints are soft, and the planner assumes rigid bodies.
* ``noslip_iterations = 20`` -- MuJoCo's soft friction lets tangential creep through; the
  no-slip post-processor removes it, so sticking contacts stick as in the paper.
* ``timestep = 0.5 ms``, ``integrator = implicitfast`` -- a time step 4x smaller than the
  contact time constant keeps the stiff contacts stable.

Nothing here calls ``mj_*`` except :class:`PhysicsRun`, which owns the simulation's
:class:`~reorient.hand_model.HandModel` (a separate model compiled from the plan's XML, with
the options above written into its ``MjModel``).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from reorient import so3
from reorient.controllers import (
    CONTROLLERS,
    DEFAULT_CONTROLLER,
    ObjectGains,
    ObjectPoseCorrection,
    control_torques,
)
from reorient.errors import ModelError, ReorientError
from reorient.hand_model import HandModel, contact_jacobian
from reorient.plan_file import PlanFile

__all__ = [
    "CONTROLLERS",
    "DEFAULT_CONTROLLER",
    "ContactParameters",
    "MonitorParameters",
    "ObjectGains",
    "PDGains",
    "Perturbation",
    "PhysicsRun",
    "SimulationResult",
    "control_torques",
    "planned_friction_use",
    "reference_at",
    "simulate_plan",
]

FloatArray = NDArray[np.float64]


_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
_CONES = {"pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL, "elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC}


# ---------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class ContactParameters:
    """MuJoCo options for the plate-object contacts and the integrator.

    Attributes:
        timestep: integration step [s].
        integrator: ``"implicitfast"`` (default), ``"implicit"`` or ``"euler"`` (RK4 is not
            available with the split ``mj_step1``/``mj_step2`` the run needs).
        cone: friction cone, ``"elliptic"`` (eq. (7)) or ``"pyramidal"``.
        condim: contact dimensionality of the plate and object geoms: 3 (point contact with
            friction, the paper's model), 4 (adds torsional friction) or 6 (adds rolling).
        solref: MuJoCo ``solref`` (time constant [s], damping ratio) of those geoms.
        solimp: MuJoCo ``solimp`` (dmin, dmax, width [m], midpoint, power).
        noslip_iterations: iterations of MuJoCo's no-slip post-processor (0 = off).
        impratio: ratio of frictional to normal constraint impedance (elliptic cones only).
        margin: contact margin of the plate and object geoms [m]: a contact is active (can
            push) once the surfaces are closer than this, so the plan's initial forces act
            from the first step although the planned contacts are exactly tangent.
        friction: if not None, overrides the sliding friction coefficient of the plate and
            object geoms (for studies of the planner's friction margin; None = the model's).
    """

    timestep: float = 0.0005
    integrator: str = "implicitfast"
    cone: str = "elliptic"
    condim: int = 3
    solref: tuple[float, float] = (0.002, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.99, 0.999, 0.001, 0.5, 2.0)
    noslip_iterations: int = 20
    impratio: float = 1.0
    margin: float = 0.0
    friction: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.timestep) and 0.0 < self.timestep <= 0.01):
            raise ReorientError(f"timestep must be in (0, 0.01] s, got {self.timestep!r}")
        if self.integrator not in _INTEGRATORS:
            raise ReorientError(
                f"integrator {self.integrator!r} unknown; expected one of {sorted(_INTEGRATORS)}"
            )
        if self.cone not in _CONES:
            raise ReorientError(f"cone {self.cone!r} unknown; expected one of {sorted(_CONES)}")
        if self.condim not in (1, 3, 4, 6):
            raise ReorientError(f"condim must be 1, 3, 4 or 6, got {self.condim!r}")
        if self.noslip_iterations < 0:
            raise ReorientError(f"noslip_iterations must be >= 0, got {self.noslip_iterations}")


@dataclass(frozen=True)
class PDGains:
    """Joint PD gains: ``tau_pd = kp (q_ref - q) + kd (qd_ref - qd)``.

    Attributes:
        kp: proportional gain [N m/rad], a scalar or shape (n_joints,).
        kd: derivative gain [N m s/rad], a scalar or shape (n_joints,).

    The defaults (kp = 20, kd = 0.5) give a joint-3 link (about 5e-3 kg m^2 about its axis)
    a natural frequency near 60 rad/s, well inside the explicit stability bound of a
    0.5 ms step; a 1 degree error costs 0.35 N m, about an eighth of the torque limits.
    """

    kp: float | tuple[float, ...] = 20.0
    kd: float | tuple[float, ...] = 0.5

    def arrays(self, n_joints: int) -> tuple[FloatArray, FloatArray]:
        """``(kp, kd)`` broadcast to shape (n_joints,)."""
        kp = np.broadcast_to(np.asarray(self.kp, dtype=np.float64), (n_joints,)).copy()
        kd = np.broadcast_to(np.asarray(self.kd, dtype=np.float64), (n_joints,)).copy()
        if (
            not (np.all(np.isfinite(kp)) and np.all(np.isfinite(kd)))
            or kp.min() < 0
            or (kd.min() < 0)
        ):
            raise ReorientError(f"PD gains must be finite and >= 0, got kp={self.kp}, kd={self.kd}")
        return kp, kd


@dataclass(frozen=True)
class MonitorParameters:
    """Thresholds of the failure flags and the recording rate.

    Attributes:
        contact_loss_time: a plate without contact for longer than this counts as contact
            lost [s].
        drop_distance: the object counts as dropped when its centre falls this far below the
            planned centre [m] ...
        min_plates: ... or when fewer plates than this touch it for longer than
            ``contact_loss_time``.
        record_rate: rate of the recorded time series [Hz].
    """

    contact_loss_time: float = 0.02
    drop_distance: float = 0.05
    min_plates: int = 2
    record_rate: float = 200.0


@dataclass(frozen=True)
class Perturbation:
    """Model errors of one simulated execution (``reorient robustness``): the simulated
    world differs from the model the plan was made for.

    Attributes:
        mass_scale: the object's mass AND inertia are multiplied by this (> 0).
        friction_scale: the plate-object friction coefficient is multiplied by this (> 0).
        radius_offset: added to the sphere's radius [m] (the radius stays > 0).
        com_offset: shape (3,), the centre of mass moves by this in the object frame [m]
            (the geometry stays where it is).
        joint_noise: the controller reads every joint angle with an independent error
            uniform in ``[-joint_noise, joint_noise]`` [rad], new at every step (joint
            velocities are read without noise).
        delay: the torques act this long after they are computed [s] (rounded to steps).
        start_offset: shape (3,), the object starts this far from the plan's initial
            position, in {U} [m]; the fingers are closed onto it (each finger's joints move
            by the least-norm step to tangency) and start there.
        pose_noise: the measured object pose (``ff+pd+object``) has position errors
            uniform in ``[-pose_noise, pose_noise]`` [m] per axis, and rotation-vector
            errors of ``pose_noise / radius`` [rad] per axis, new at every measurement.
        noise_seed: seed of the generator of the sensor noises.
    """

    mass_scale: float = 1.0
    friction_scale: float = 1.0
    radius_offset: float = 0.0
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    joint_noise: float = 0.0
    delay: float = 0.0
    start_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pose_noise: float = 0.0
    noise_seed: int = 0

    def __post_init__(self) -> None:
        values = (self.mass_scale, self.friction_scale, self.radius_offset, *self.com_offset,
                  self.joint_noise, self.delay, *self.start_offset, self.pose_noise)  # fmt: skip
        if not all(math.isfinite(v) for v in values):
            raise ReorientError(f"perturbation values must be finite, got {self}")
        if self.mass_scale <= 0.0:
            raise ReorientError(f"the perturbed mass must be > 0 (scale {self.mass_scale:g})")
        if self.friction_scale <= 0.0:
            raise ReorientError(
                f"the perturbed friction must be > 0 (scale {self.friction_scale:g})"
            )
        for name in ("joint_noise", "delay", "pose_noise"):
            if getattr(self, name) < 0.0:
                value = getattr(self, name)
                raise ReorientError(f"{name.replace('_', ' ')} must be >= 0, got {value}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return {
            "mass_scale": self.mass_scale,
            "friction_scale": self.friction_scale,
            "radius_offset_m": self.radius_offset,
            "com_offset_m": list(self.com_offset),
            "joint_noise_rad": self.joint_noise,
            "delay_s": self.delay,
            "start_offset_m": list(self.start_offset),
            "pose_noise_m": self.pose_noise,
            "noise_seed": self.noise_seed,
        }


NO_PERTURBATION = Perturbation()


# ---------------------------------------------------------------------------- reference
@dataclass(frozen=True)
class Reference:
    """The planned joint trajectory sampled at given times.

    Attributes:
        t: shape (K,), times [s].
        q: shape (K, n_joints), cubic Hermite interpolation of the planned q with its qd [rad].
        qd: shape (K, n_joints), the derivative of that interpolant [rad/s].
        torques: shape (K, n_joints), linear interpolation of the planned torques [N m].
    """

    t: FloatArray
    q: FloatArray
    qd: FloatArray
    torques: FloatArray


def _intervals(t_samples: FloatArray, times: FloatArray) -> tuple[NDArray[np.intp], FloatArray]:
    """Index ``i`` of the sample interval [t_i, t_{i+1}] holding each time, and ``s`` in [0, 1].

    A segment's first sample repeats the previous segment's last time; searching with
    ``side="right"`` always lands on an interval of positive length, so a boundary time
    belongs to the later segment. Times outside the plan are clamped to its ends.
    """
    n = t_samples.size
    i = np.clip(np.searchsorted(t_samples, times, side="right") - 1, 0, n - 2)
    h = t_samples[i + 1] - t_samples[i]
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(h > 0, (times - t_samples[i]) / np.where(h > 0, h, 1.0), 0.0)
    return i.astype(np.intp), np.clip(s, 0.0, 1.0)


def reference_at(plan: PlanFile, times: ArrayLike) -> Reference:
    """Planned q, qd (cubic Hermite) and torques (linear) at ``times``.

    Args:
        plan: a successful plan with at least two samples.
        times: shape (K,), times [s]; clamped to [t_0, t_end].

    Returns:
        The :class:`Reference` at those times.
    """
    tk = np.asarray(times, dtype=np.float64)
    i, s = _intervals(plan.t, tk)
    h = (plan.t[i + 1] - plan.t[i])[:, None]
    s2 = s[:, None]
    q0, q1, v0, v1 = plan.q[i], plan.q[i + 1], plan.qd[i], plan.qd[i + 1]
    h00 = 2 * s2**3 - 3 * s2**2 + 1
    h10 = s2**3 - 2 * s2**2 + s2
    h01 = -2 * s2**3 + 3 * s2**2
    h11 = s2**3 - s2**2
    q = h00 * q0 + h10 * h * v0 + h01 * q1 + h11 * h * v1
    with np.errstate(divide="ignore", invalid="ignore"):
        dq = ((6 * s2**2 - 6 * s2) * (q0 - q1)) / np.where(h > 0, h, 1.0)
    qd = dq + (3 * s2**2 - 4 * s2 + 1) * v0 + (3 * s2**2 - 2 * s2) * v1
    tau = (1 - s2) * plan.torques[i] + s2 * plan.torques[i + 1]
    return Reference(t=tk, q=q, qd=qd, torques=tau)


def planned_orientation(plan: PlanFile, t: float) -> FloatArray:
    """Planned object orientation at time ``t`` (geodesic interpolation between samples).

    Returns:
        shape (3, 3), ``R_base_object``.
    """
    i_arr, s_arr = _intervals(plan.t, np.array([t]))
    i, s = int(i_arr[0]), float(s_arr[0])
    R0 = so3.quat_to_matrix(plan.object_quat[i])
    R1 = so3.quat_to_matrix(plan.object_quat[i + 1])
    return R0 @ so3.exp_map(s * so3.log_map(R0.T @ R1))


def planned_position(plan: PlanFile, t: float) -> FloatArray:
    """Planned object centre at time ``t`` (linear between samples), shape (3,) [m]."""
    i_arr, s_arr = _intervals(plan.t, np.array([t]))
    i, s = int(i_arr[0]), float(s_arr[0])
    return (1 - s) * plan.object_pos[i] + s * plan.object_pos[i + 1]


# ---------------------------------------------------------------------------- physics
@dataclass(frozen=True)
class ContactSnapshot:
    """The plate-object contacts at one instant.

    Attributes:
        in_contact: shape (n_fingers,), whether plate i touches the object.
        slip_speed: shape (n_fingers,), tangential speed of the object's material point
            relative to the plate's at the contact [m/s] (0 without contact).
        penetration: shape (n_fingers,), ``-dist`` of the contact [m] (0 without contact).
        other_contacts: number of contacts that are not plate-object contacts.
    """

    in_contact: NDArray[np.bool_]
    slip_speed: FloatArray
    penetration: FloatArray
    other_contacts: int


class PhysicsRun:
    """A simulation of one plan's model: owns its :class:`HandModel` and every engine call.

    The model is compiled from the plan's XML, then the options of
    :class:`ContactParameters` are written into its ``MjModel`` (integrator, cone, no-slip,
    and condim / solref / solimp of the plate and object geoms).

    A step is split as MuJoCo allows: :meth:`begin_step` (``mj_step1``: positions, contacts,
    velocities at the current time), then measurements and the control, then
    :meth:`end_step` (``mj_step2``: forces, constraint solve, integration).
    """

    def __init__(
        self,
        xml: str | Mapping[str, Any],
        contact: ContactParameters,
        perturbation: Perturbation = NO_PERTURBATION,
    ) -> None:
        """Compile ``xml`` (MJCF text, or a plan file's ``model`` section with its assets),
        apply ``contact``, then the model errors of ``perturbation``.

        Raises:
            ModelError: the XML does not compile or is not the hand-and-sphere model.
            ReorientError: the perturbed radius is not positive.
        """
        if isinstance(xml, str):
            self.hand = HandModel.from_xml_string(xml, source="of the plan")
        else:  # the plan file's model section: its XML, assets and description
            self.hand = HandModel.from_plan_model(xml, "of the plan")
        self.contact = contact
        self.perturbation = perturbation
        m = self.hand.model
        m.opt.timestep = contact.timestep
        m.opt.integrator = _INTEGRATORS[contact.integrator]
        m.opt.cone = _CONES[contact.cone]
        m.opt.noslip_iterations = contact.noslip_iterations
        m.opt.impratio = contact.impratio
        geoms = [*self.hand.contact_geom_ids.tolist(), self.hand.object_geom_id]
        for g in geoms:
            m.geom_condim[g] = contact.condim
            m.geom_solref[g] = contact.solref
            m.geom_solimp[g] = contact.solimp
            m.geom_margin[g] = contact.margin
            if contact.friction is not None:
                m.geom_friction[g, 0] = contact.friction
            m.geom_friction[g, 0] *= perturbation.friction_scale
        self._perturb_object(perturbation)
        self._finger_of_geom = {int(g): i for i, g in enumerate(self.hand.contact_geom_ids)}
        # Each joint's actuator (HandDescription), and how its ctrl becomes a joint torque:
        # MuJoCo's affine actuator, tau = gear (gain ctrl + b0 + b1 gear q + b2 gear qd), which
        # covers motors (b = 0) and position servos (b1 = -kp, b2 = -kv).
        joints = self.hand.description.joints
        missing = [j.name for j in joints if j.actuator_id < 0]
        if missing:
            raise ModelError(f"model of the plan: no actuator drives joint(s) {missing}")
        self._actuators = np.array([j.actuator_id for j in joints], dtype=np.intp)
        acts = self._actuators
        self._gear = m.actuator_gear[acts, 0].astype(np.float64)
        self._gain = m.actuator_gainprm[acts, 0].astype(np.float64)
        affine = m.actuator_biastype[acts] == int(mujoco.mjtBias.mjBIAS_AFFINE)
        self._bias = np.where(affine[:, None], m.actuator_biasprm[acts, 0:3], 0.0)
        self._ctrl_range = np.where(
            m.actuator_ctrllimited[acts][:, None].astype(bool),
            m.actuator_ctrlrange[acts],
            np.array([-np.inf, np.inf]),
        )
        self._torque_motors = bool(not np.any(self._bias) and np.all(self._gain == 1.0)
                                   and np.all(self._gear == 1.0))  # fmt: skip
        self._jac_a = np.zeros((3, m.nv))
        self._jac_b = np.zeros((3, m.nv))
        self._wrench = np.zeros(6)

    def _perturb_object(self, perturbation: Perturbation) -> None:
        """Mass, inertia, radius and centre of mass of the simulated object."""
        m, g, b = self.hand.model, self.hand.object_geom_id, self.hand.object_body_id
        m.body_mass[b] *= perturbation.mass_scale
        m.body_inertia[b] *= perturbation.mass_scale
        m.body_ipos[b] += np.asarray(perturbation.com_offset, dtype=np.float64)
        offset = perturbation.radius_offset
        if offset == 0.0:
            return  # the model's own size, bounding sphere and box
        sphere = int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_SPHERE)
        axes = slice(0, 1) if sphere else slice(0, 3)  # a sphere's radius, else semi-axes
        size = m.geom_size[g, axes] + offset
        if not np.all(size > 0.0):
            raise ReorientError(
                f"the perturbed radius must be > 0 m, got {float(size.min()):g} "
                f"({float(m.geom_size[g, axes].min()):g} + {offset:g})"
            )
        m.geom_size[g, axes] = size
        m.geom_rbound[g] += offset
        m.geom_aabb[g, 3:6] += offset

    def close_grasp(
        self, q: FloatArray, R_base_object: FloatArray, p_base_object: FloatArray,
        iterations: int = 8,
    ) -> FloatArray:  # fmt: skip
        """Joint angles near ``q`` whose contact geoms touch the object at the given pose.

        Per finger, Newton steps on its contact geom - object distance ``d(q)`` (MuJoCo's
        ``mj_geomDistance``): a plate's material point moving by ``J_i dq`` changes ``d`` by
        ``-n^T J_i dq`` (``n`` the face normal), so the least-norm step is
        ``dq = d J_i^T n / |J_i^T n|^2``.

        Returns:
            shape (n_joints,), the closed grasp [rad] (the state is left set to it).
        """
        hand = self.hand
        q = np.array(q, dtype=np.float64)
        for _ in range(iterations):
            hand.set_state(q, R_base_object, p_base_object)
            gaps = np.array([hand.contact_object_distance(i) for i in range(hand.n_fingers)])
            if float(np.abs(gaps).max()) < 1e-9:
                break
            points, normals = hand.contact_points()
            J = contact_jacobian(hand, points)
            for f in range(hand.n_fingers):
                joints = hand.finger_joints[f]
                g = J[3 * f : 3 * f + 3][:, joints].T @ normals[f]
                q[joints] += gaps[f] * g / float(g @ g)
        hand.set_state(q, R_base_object, p_base_object)
        return q

    @property
    def object_radius(self) -> float:
        """The simulated (perturbed) sphere radius [m]."""
        return float(self.hand.model.geom_size[self.hand.object_geom_id, 0])

    @property
    def timestep(self) -> float:
        """The integration step [s]."""
        return float(self.hand.model.opt.timestep)

    def reset(self, q: ArrayLike, R_base_object: ArrayLike, p_base_object: ArrayLike) -> None:
        """Start at rest: hand angles ``q`` (9,) [rad], object pose (3, 3) and (3,) [m]."""
        mujoco.mj_resetData(self.hand.model, self.hand.data)
        self.hand.set_state(q, R_base_object, p_base_object)

    def begin_step(self) -> None:
        """``mj_step1``: kinematics, collision and velocities of the current state."""
        mujoco.mj_step1(self.hand.model, self.hand.data)

    def end_step(self, torques: FloatArray) -> None:
        """``mj_step2`` with joint ``torques`` (n_joints,) [N m]; advances one step.

        Each actuator gets the ctrl that makes it apply the torque (for a position servo,
        ``q + tau / kp``, clipped to its ctrlrange).
        """
        d = self.hand.data
        if self._torque_motors:  # the paper's motors: ctrl is the torque
            d.ctrl[self._actuators] = torques
        else:
            q, qd = self.hand.joint_positions(), self.hand.joint_velocities()
            g = self._gear
            force = np.asarray(torques) / g
            b = self._bias
            ctrl = (force - b[:, 0] - b[:, 1] * g * q - b[:, 2] * g * qd) / self._gain
            d.ctrl[self._actuators] = np.clip(ctrl, self._ctrl_range[:, 0], self._ctrl_range[:, 1])
        mujoco.mj_step2(self.hand.model, d)

    def time(self) -> float:
        """Simulated time [s]."""
        return float(self.hand.data.time)

    def joint_state(self) -> tuple[FloatArray, FloatArray]:
        """``(q (9,) [rad], qd (9,) [rad/s])``, copies."""
        return self.hand.joint_positions().copy(), self.hand.joint_velocities().copy()

    def object_state(self) -> tuple[FloatArray, FloatArray]:
        """``(quat (4,) (w, x, y, z), p (3,) [m])`` of the object in the base frame.

        Valid after :meth:`begin_step` (which brings the body poses up to date).
        """
        b = self.hand.object_body_id
        return self.hand.data.xquat[b].copy(), self.hand.data.xpos[b].copy()

    def _point_velocity(self, body: int, point: FloatArray, jac: FloatArray) -> FloatArray:
        """Velocity of the material point of ``body`` at ``point`` (base frame) [m/s]."""
        d = self.hand.data
        mujoco.mj_jac(self.hand.model, d, jac, None, point, body)
        return jac @ d.qvel

    def friction_use(self) -> FloatArray:
        """Per plate, ``|f_t| / (mu f_n)`` of its contact force from the last step, shape (3,).

        Call after :meth:`end_step` (the contacts are those of the preceding
        :meth:`begin_step`, their forces the ones the step applied); 0 without contact.
        """
        hand, d = self.hand, self.hand.data
        use = np.zeros(hand.n_fingers)
        for k in range(d.ncon):
            con = d.contact[k]
            g1, g2 = int(con.geom1), int(con.geom2)
            other = g2 if g1 == hand.object_geom_id else g1 if g2 == hand.object_geom_id else -1
            finger = self._finger_of_geom.get(other, -1)
            if finger < 0:
                continue
            mujoco.mj_contactForce(self.hand.model, d, k, self._wrench)
            f_n = float(self._wrench[0])
            if f_n > 0:
                ratio = math.hypot(self._wrench[1], self._wrench[2]) / (float(con.mu) * f_n)
                use[finger] = max(use[finger], ratio)
        return use

    def contacts(self) -> ContactSnapshot:
        """The plate-object contacts of the current state (after :meth:`begin_step`)."""
        hand, d = self.hand, self.hand.data
        n = hand.n_fingers
        in_contact = np.zeros(n, dtype=bool)
        slip = np.zeros(n)
        depth = np.zeros(n)
        others = 0
        obj_geom, obj_body = hand.object_geom_id, hand.object_body_id
        for k in range(d.ncon):
            con = d.contact[k]
            g1, g2 = int(con.geom1), int(con.geom2)
            plate_geom = g2 if g1 == obj_geom else g1 if g2 == obj_geom else -1
            finger = self._finger_of_geom.get(plate_geom, -1)
            if finger < 0:
                others += 1
                continue
            point = np.array(con.pos, dtype=np.float64)
            normal = np.array(con.frame[:3], dtype=np.float64)
            v_rel = self._point_velocity(obj_body, point, self._jac_a) - self._point_velocity(
                int(hand.contact_body_ids[finger]), point, self._jac_b
            )
            v_tan = v_rel - float(v_rel @ normal) * normal
            in_contact[finger] = True
            slip[finger] = max(slip[finger], float(np.linalg.norm(v_tan)))
            depth[finger] = max(depth[finger], -float(con.dist))
        return ContactSnapshot(in_contact, slip, depth, others)


# ---------------------------------------------------------------------------- results
@dataclass(frozen=True)
class SimulationResult:
    """What a simulated execution of a plan did.

    Scalars (final = at the end of the run, ``t_end`` of the plan plus ``hold_time``):
        final_orientation_error_deg: geodesic angle from the simulated orientation to
            R_goal [deg].
        final_planned_orientation_error_deg: the same for the plan's last sample [deg].
        final_position_error_m: distance of the simulated centre from x_goal [m].
        max_tracking_error_deg: largest angle between simulated and planned orientation [deg].
        max_position_deviation_m: largest distance of the simulated centre from the planned
            centre [m].
        max_slip_speed_m_s: largest tangential relative speed at a plate contact [m/s].
        max_penetration_m: largest penetration (-dist) of a plate contact [m].
        max_friction_use: largest ``|f_t| / (mu f_n)`` of a simulated plate contact force
            (1 = on the friction cone, i.e. sliding or about to).
        planned_max_friction_use: the same for the plan's contact forces.
        contact_lost: a plate lost contact for longer than ``contact_loss_time``.
        dropped: the object fell ``drop_distance`` below plan, or fewer than ``min_plates``
            plates touched it for longer than ``contact_loss_time``.
        longest_contact_gap_s: shape (n_fingers,), longest time without contact per plate [s].
        max_other_contacts: most simultaneous contacts other than plate-object ones.
        torque_saturation: fraction of steps with at least one torque at its limit.
        wall_time_s: wall time of the run [s].

    Series (recorded at ``record_rate``), K samples:
        t: (K,) [s]; object_quat: (K, 4) (w, x, y, z); object_pos: (K, 3) [m];
        q: (K, 9) [rad]; orientation_error_deg: (K,) simulated vs planned orientation [deg];
        goal_error_deg: (K,) simulated to R_goal [deg]; planned_goal_error_deg: (K,) planned
        to R_goal [deg]; slip_speed_m_s, penetration_m: (K,) maxima over the contacts and over
        the steps since the previous record; plates_in_contact: (K,) at the record.
    """

    controller: str
    torque_scale: float
    contact: ContactParameters
    gains: PDGains
    hold_time: float
    final_orientation_error_deg: float
    final_planned_orientation_error_deg: float
    final_position_error_m: float
    max_tracking_error_deg: float
    max_position_deviation_m: float
    max_slip_speed_m_s: float
    max_penetration_m: float
    max_friction_use: float
    planned_max_friction_use: float
    contact_lost: bool
    dropped: bool
    longest_contact_gap_s: tuple[float, ...]
    max_other_contacts: int
    torque_saturation: float
    wall_time_s: float
    t: FloatArray = field(repr=False)
    object_quat: FloatArray = field(repr=False)
    object_pos: FloatArray = field(repr=False)
    q: FloatArray = field(repr=False)
    orientation_error_deg: FloatArray = field(repr=False)
    goal_error_deg: FloatArray = field(repr=False)
    planned_goal_error_deg: FloatArray = field(repr=False)
    slip_speed_m_s: FloatArray = field(repr=False)
    penetration_m: FloatArray = field(repr=False)
    plates_in_contact: NDArray[np.int64] = field(repr=False)
    perturbation: Perturbation = NO_PERTURBATION

    def within(self, tolerance_deg: float) -> bool:
        """Whether the run reached the goal: final error <= tolerance and not dropped."""
        return (not self.dropped) and self.final_orientation_error_deg <= tolerance_deg

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: every scalar, the parameters, and the series as lists."""
        c = self.contact
        return {
            "format": "reorient-simulation",
            "version": 1,
            "controller": self.controller,
            "torque_scale": self.torque_scale,
            "hold_time_s": self.hold_time,
            "parameters": {
                "timestep": c.timestep,
                "integrator": c.integrator,
                "cone": c.cone,
                "condim": c.condim,
                "solref": list(c.solref),
                "solimp": list(c.solimp),
                "noslip_iterations": c.noslip_iterations,
                "impratio": c.impratio,
                "margin": c.margin,
                "friction": c.friction,
                "kp": self.gains.kp if np.isscalar(self.gains.kp) else list(self.gains.kp),  # type: ignore[arg-type]
                "kd": self.gains.kd if np.isscalar(self.gains.kd) else list(self.gains.kd),  # type: ignore[arg-type]
            },  # fmt: skip
            "final_orientation_error_deg": self.final_orientation_error_deg,
            "final_planned_orientation_error_deg": self.final_planned_orientation_error_deg,
            "final_position_error_m": self.final_position_error_m,
            "max_tracking_error_deg": self.max_tracking_error_deg,
            "max_position_deviation_m": self.max_position_deviation_m,
            "max_slip_speed_m_s": self.max_slip_speed_m_s,
            "max_penetration_m": self.max_penetration_m,
            "max_friction_use": self.max_friction_use,
            "planned_max_friction_use": self.planned_max_friction_use,
            "contact_lost": self.contact_lost,
            "dropped": self.dropped,
            "longest_contact_gap_s": list(self.longest_contact_gap_s),
            "max_other_contacts": self.max_other_contacts,
            "torque_saturation": self.torque_saturation,
            "wall_time_s": self.wall_time_s,
            "perturbation": self.perturbation.to_dict(),
            "t": self.t.tolist(),
            "object_quat": self.object_quat.tolist(),
            "object_pos": self.object_pos.tolist(),
            "q": self.q.tolist(),
            "orientation_error_deg": self.orientation_error_deg.tolist(),
            "goal_error_deg": self.goal_error_deg.tolist(),
            "planned_goal_error_deg": self.planned_goal_error_deg.tolist(),
            "slip_speed_m_s": self.slip_speed_m_s.tolist(),
            "penetration_m": self.penetration_m.tolist(),
            "plates_in_contact": self.plates_in_contact.tolist(),
        }


class _Monitor:
    """Accumulates the measurements of a run, step by step."""

    def __init__(self, plan: PlanFile, n_fingers: int, monitor: MonitorParameters) -> None:
        self.plan = plan
        self.params = monitor
        self.R_goal = so3.validate_rotation(plan.task["R_goal"], "task.R_goal")
        self.gap = np.zeros(n_fingers)
        self.longest_gap = np.zeros(n_fingers)
        self.few_plates_time = 0.0
        self.fell = False
        self.few_plates = False
        self.max_slip = 0.0
        self.max_depth = 0.0
        self.window_slip = 0.0
        self.window_depth = 0.0
        self.max_others = 0
        self.max_friction_use = 0.0
        self.saturated_steps = 0
        self.steps = 0
        self.max_tracking = 0.0
        self.max_deviation = 0.0
        self.rows: dict[str, list[Any]] = {
            k: []
            for k in ("t", "object_quat", "object_pos", "q", "orientation_error_deg",
                      "goal_error_deg", "planned_goal_error_deg", "slip_speed_m_s",
                      "penetration_m", "plates_in_contact")
        }  # fmt: skip

    def step(self, t: float, dt: float, p: FloatArray, snap: ContactSnapshot, sat: bool) -> None:
        """Contacts, drop check and torque saturation of one step at time ``t``."""
        self.steps += 1
        self.saturated_steps += int(sat)
        self.gap = np.where(snap.in_contact, 0.0, self.gap + dt)
        self.longest_gap = np.maximum(self.longest_gap, self.gap)
        n_touch = int(snap.in_contact.sum())
        self.few_plates_time = (
            0.0 if n_touch >= self.params.min_plates else (self.few_plates_time + dt)
        )
        self.few_plates |= self.few_plates_time > self.params.contact_loss_time
        p_plan = planned_position(self.plan, t)
        self.fell |= bool(p_plan[2] - p[2] > self.params.drop_distance)
        self.max_deviation = max(self.max_deviation, float(np.linalg.norm(p - p_plan)))
        self.window_slip = max(self.window_slip, float(snap.slip_speed.max(initial=0.0)))
        self.window_depth = max(self.window_depth, float(snap.penetration.max(initial=0.0)))
        self.max_others = max(self.max_others, snap.other_contacts)

    def record(
        self, t: float, quat: FloatArray, p: FloatArray, q: FloatArray, n_touch: int
    ) -> None:
        """Append one sample of the series (and close the slip/penetration window)."""
        R = so3.quat_to_matrix(quat)
        R_plan = planned_orientation(self.plan, t)
        tracking = math.degrees(so3.geodesic_angle(R, R_plan))
        self.max_tracking = max(self.max_tracking, tracking)
        r = self.rows
        r["t"].append(t)
        r["object_quat"].append(quat)
        r["object_pos"].append(p)
        r["q"].append(q)
        r["orientation_error_deg"].append(tracking)
        r["goal_error_deg"].append(math.degrees(so3.geodesic_angle(R, self.R_goal)))
        r["planned_goal_error_deg"].append(math.degrees(so3.geodesic_angle(R_plan, self.R_goal)))
        r["slip_speed_m_s"].append(self.window_slip)
        r["penetration_m"].append(self.window_depth)
        r["plates_in_contact"].append(n_touch)
        self.max_slip = max(self.max_slip, self.window_slip)
        self.max_depth = max(self.max_depth, self.window_depth)
        self.window_slip = self.window_depth = 0.0


def planned_friction_use(plan: PlanFile, friction: float) -> float:
    """Largest ``|f_t| / (mu f_n)`` over the plan's contact forces (sphere contacts).

    The normal at contact i is the unit vector from the contact point to the object's
    centre (the sphere's normal), so ``f_n = f . n`` and ``f_t = f - f_n n``.

    Args:
        plan: the plan (forces of the fingers ON the object, base frame).
        friction: the Coulomb coefficient mu.
    """
    normal = plan.object_pos[:, None, :] - plan.contact_points
    normal /= np.linalg.norm(normal, axis=2, keepdims=True)
    f_n = np.einsum("nci,nci->nc", plan.contact_forces, normal)
    f_t = np.linalg.norm(plan.contact_forces - f_n[..., None] * normal, axis=2)
    with np.errstate(divide="ignore", invalid="ignore"):
        use = np.where(f_n > 0, f_t / (friction * np.where(f_n > 0, f_n, 1.0)), np.inf)
    return float(use.max(initial=0.0))


# ---------------------------------------------------------------------------- the run
def check_playable(plan: PlanFile) -> None:
    """Raise a one-line ReorientError unless ``plan`` has a trajectory to replay."""
    if not plan.success or plan.n_samples < 2:
        raise ReorientError(
            f"the plan has no trajectory (success={plan.success}, {plan.n_samples} samples); "
            "expected a successful plan"
        )
    if np.any(np.diff(plan.t) < 0):
        raise ReorientError("trajectory.t decreases; expected non-decreasing sample times")


#: The fastest joint mode the default PD gains may set [rad/s]: a fifth of the explicit
#: stability bound 2 / dt at the 0.5 ms step (see :func:`stable_gains`).
MAX_PD_FREQUENCY = 400.0


def stable_gains(hand: HandModel, kp: FloatArray, kd: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The default PD gains, capped per joint for the hand's own inertia (current state).

    ``kp_j <= M_jj w^2`` and ``kd_j <= 2 M_jj w`` with ``w`` = :data:`MAX_PD_FREQUENCY` and
    ``M_jj`` the joint's diagonal inertia (armature included). The paper's hand (``M_jj``
    of 1e-3 to 5e-2 kg m^2) keeps kp = 20 and kd = 0.5 unchanged; a small hand such as the
    Allegro (``M_jj`` about 1e-5 kg m^2) gets gains its links can follow without the
    explicit PD loop going unstable.
    """
    M = np.diag(hand.hand_mass_matrix()) + hand.model.dof_armature[hand.hand_dof_indices]
    w = MAX_PD_FREQUENCY
    return np.minimum(kp, M * w * w), np.minimum(kd, 2.0 * M * w)


def simulate_plan(
    plan: PlanFile,
    controller: str = DEFAULT_CONTROLLER,
    *,
    torque_scale: float = 1.0,
    gains: PDGains | None = None,
    contact: ContactParameters | None = None,
    monitor: MonitorParameters | None = None,
    hold_time: float = 0.0,
    perturbation: Perturbation = NO_PERTURBATION,
    object_gains: ObjectGains | None = None,
    observer: Callable[[int, PhysicsRun], bool] | None = None,
) -> SimulationResult:
    """Execute ``plan`` in MuJoCo's physics from its initial state and measure the outcome.

    The run starts at rest at the plan's first sample (q_init, the object's pose at t = 0)
    and lasts until the plan's last sample time plus ``hold_time``, during which the last
    sample is held (its q, zero qd, its torques). With a ``perturbation`` the simulated
    object, its friction, the joint sensors, the actuation and the start differ from the
    plan's model (:class:`Perturbation`); the controller still uses the plan as made.

    Args:
        plan: a successful plan read by :func:`reorient.plan_file.read_plan`.
        controller: ``"ff"`` (planned torques only), ``"pd"`` (joint PD tracking of the
            planned q, qd only), ``"ff+pd"`` (both; default) or ``"ff+pd+object"`` (both,
            the PD reference corrected from the object's measured pose,
            :mod:`reorient.controllers`).
        torque_scale: factor on the feedforward torques (1 = as planned, 0 = none).
        gains: PD gains; if None, :class:`PDGains` defaults capped for the hand's inertia
            (:func:`stable_gains`).
        contact: MuJoCo contact and integrator options; :class:`ContactParameters` if None.
        monitor: failure thresholds and the recording rate; defaults if None.
        hold_time: extra time at the end with the last sample held [s], >= 0.
        perturbation: model errors of the simulated world (none by default).
        object_gains: gains of ``ff+pd+object``; :class:`ObjectGains` defaults if None.
        observer: called as ``observer(k, run)`` at every integration step k, after
            ``mj_step1`` (the state of step k, before its control); returning True ends the
            run there (the result then covers the steps run). It must not change the state
            (:func:`reorient.playback.simulation_track` records states with it).

    Returns:
        The :class:`SimulationResult`.

    Raises:
        ReorientError: an unsuccessful plan (no trajectory), an unknown controller, bad gains
            or options, or a model that does not compile.
    """
    if controller not in CONTROLLERS:
        raise ReorientError(f"controller {controller!r} unknown; expected one of {CONTROLLERS}")
    if not (math.isfinite(torque_scale) and math.isfinite(hold_time) and hold_time >= 0):
        raise ReorientError(
            f"torque_scale must be finite and hold_time >= 0, got {torque_scale}, {hold_time}"
        )
    check_playable(plan)
    auto_gains = gains is None
    gains = gains or PDGains()
    contact = contact or ContactParameters()
    monitor = monitor or MonitorParameters()
    wall0 = time.perf_counter()

    object_gains = object_gains or ObjectGains()
    run = PhysicsRun(plan.model, contact, perturbation)
    hand = run.hand
    kp, kd = gains.arrays(hand.n_joints)
    dt = run.timestep
    t0 = float(plan.t[0])
    n_steps = int(round((float(plan.t[-1]) - t0 + hold_time) / dt))
    times = t0 + dt * np.arange(n_steps + 1)
    ref = reference_at(plan, times)
    ref_qd = np.where((times > plan.t[-1])[:, None], 0.0, ref.qd)
    record_every = max(1, int(round(1.0 / (monitor.record_rate * dt))))

    R0 = so3.quat_to_matrix(plan.object_quat[0])
    run.reset(plan.q[0], R0, plan.object_pos[0])
    if auto_gains:
        kp, kd = stable_gains(run.hand, kp, kd)
    pert = perturbation
    if any(pert.start_offset) or pert.radius_offset != 0.0:
        run.close_grasp(plan.q[0], R0, plan.object_pos[0] + np.asarray(pert.start_offset))
    noise = np.random.default_rng(pert.noise_seed)
    delay_steps = int(round(pert.delay / dt))
    pending: list[FloatArray] = []  # torques computed, not yet acting (actuation delay)
    correct_every = max(1, int(round(object_gains.period / dt)))
    correction = np.zeros(hand.n_joints)
    corrector = ObjectPoseCorrection(hand.n_joints, object_gains)
    closed_loop = controller == "ff+pd+object"
    mon = _Monitor(plan, hand.n_fingers, monitor)
    limit = hand.torque_limit
    for k in range(n_steps + 1):
        run.begin_step()
        stop = observer is not None and observer(k, run)
        t = float(times[k])
        q_true, qd = run.joint_state()
        q = q_true
        if pert.joint_noise > 0.0:
            q = q_true + noise.uniform(-pert.joint_noise, pert.joint_noise, q_true.shape)
        quat, p = run.object_state()
        snap = run.contacts()
        if closed_loop and k % correct_every == 0:
            R_meas, p_meas = so3.quat_to_matrix(quat), p
            if pert.pose_noise > 0.0:
                p_meas = p + noise.uniform(-pert.pose_noise, pert.pose_noise, 3)
                tilt = noise.uniform(-1.0, 1.0, 3) * (pert.pose_noise / run.object_radius)
                R_meas = so3.exp_map(tilt) @ R_meas
            correction = corrector.update(
                hand, planned_orientation(plan, t), planned_position(plan, t), R_meas, p_meas
            )
        tau = control_torques(
            controller, ref.q[k] + correction, ref_qd[k], ref.torques[k], q, qd, kp, kd, limit,
            torque_scale,
        )  # fmt: skip
        mon.step(t, dt, p, snap, bool(np.any(np.abs(tau) >= limit * (1 - 1e-9))))
        if k % record_every == 0 or k == n_steps or stop:
            mon.record(t, quat, p, q_true, int(snap.in_contact.sum()))
        if stop:
            break
        if k < n_steps:
            if delay_steps:
                pending.append(tau)
                tau = pending.pop(0) if len(pending) > delay_steps else pending[0]
            run.end_step(tau)
            mon.max_friction_use = max(mon.max_friction_use, float(run.friction_use().max()))
    friction = contact.friction if contact.friction is not None else hand.friction
    friction *= pert.friction_scale
    result = _result(plan, mon, controller, torque_scale, gains, contact, hold_time, friction,
                     time.perf_counter() - wall0)  # fmt: skip
    return replace(result, perturbation=pert) if pert != NO_PERTURBATION else result


def _result(
    plan: PlanFile,
    mon: _Monitor,
    controller: str,
    torque_scale: float,
    gains: PDGains,
    contact: ContactParameters,
    hold_time: float,
    friction: float,
    wall_time: float,
) -> SimulationResult:
    rows = {k: np.asarray(v) for k, v in mon.rows.items()}
    R_plan_end = so3.quat_to_matrix(plan.object_quat[-1])
    x_goal = np.asarray(plan.task["x_goal"], dtype=np.float64)
    return SimulationResult(
        controller=controller,
        torque_scale=float(torque_scale),
        contact=contact,
        gains=gains,
        hold_time=float(hold_time),
        final_orientation_error_deg=float(rows["goal_error_deg"][-1]),
        final_planned_orientation_error_deg=math.degrees(
            so3.geodesic_angle(R_plan_end, mon.R_goal)
        ),
        final_position_error_m=float(np.linalg.norm(rows["object_pos"][-1] - x_goal)),
        max_tracking_error_deg=mon.max_tracking,
        max_position_deviation_m=mon.max_deviation,
        max_slip_speed_m_s=mon.max_slip,
        max_penetration_m=mon.max_depth,
        max_friction_use=mon.max_friction_use,
        planned_max_friction_use=planned_friction_use(plan, friction),
        contact_lost=bool(mon.longest_gap.max() > mon.params.contact_loss_time),
        dropped=bool(mon.fell or mon.few_plates),
        longest_contact_gap_s=tuple(float(g) for g in mon.longest_gap),
        max_other_contacts=mon.max_others,
        torque_saturation=mon.saturated_steps / max(mon.steps, 1),
        wall_time_s=wall_time,
        t=rows["t"].astype(np.float64),
        object_quat=rows["object_quat"].astype(np.float64),
        object_pos=rows["object_pos"].astype(np.float64),
        q=rows["q"].astype(np.float64),
        orientation_error_deg=rows["orientation_error_deg"].astype(np.float64),
        goal_error_deg=rows["goal_error_deg"].astype(np.float64),
        planned_goal_error_deg=rows["planned_goal_error_deg"].astype(np.float64),
        slip_speed_m_s=rows["slip_speed_m_s"].astype(np.float64),
        penetration_m=rows["penetration_m"].astype(np.float64),
        plates_in_contact=rows["plates_in_contact"].astype(np.int64),
    )


# ---------------------------------------------------------------------------- figure
def plot_orientation_error(
    result: SimulationResult, planned: PlanFile, path: str | os.PathLike[str]
) -> Path:
    """Draw the orientation error to R_goal against time, planned beside simulated, as PNG.

    Self-contained: uses matplotlib's Agg canvas (no display, no global pyplot state) and
    writes ``path`` atomically.

    Args:
        result: a run of ``planned``.
        planned: the plan that was simulated (its samples are drawn as dots).
        path: output PNG file.

    Returns:
        The written path.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from reorient.atomic_io import atomic_write

    R_goal = so3.validate_rotation(planned.task["R_goal"], "task.R_goal")
    plan_err = [
        math.degrees(so3.geodesic_angle(so3.quat_to_matrix(qt), R_goal))
        for qt in planned.object_quat
    ]
    fig = Figure(figsize=(7.0, 3.6), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(planned.t, plan_err, "o", ms=3, color="0.45", label="planned (samples)")
    ax.plot(result.t, result.planned_goal_error_deg, "-", lw=1.0, color="0.45")
    ax.plot(result.t, result.goal_error_deg, "-", lw=1.6, color="C0",
            label=f"simulated ({result.controller})")  # fmt: skip
    ax.plot(result.t, result.orientation_error_deg, "--", lw=1.0, color="C3",
            label="simulated vs planned")  # fmt: skip
    for b in planned.t[1:][np.diff(planned.segment) != 0]:
        ax.axvline(float(b), color="0.85", lw=0.8, zorder=0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("orientation error [deg]")
    ax.set_title(
        f"final error to R_goal: {result.final_orientation_error_deg:.2f} deg"
        + ("  (dropped)" if result.dropped else "")
    )
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return atomic_write(path, lambda handle: fig.savefig(handle, format="png"), binary=True)
