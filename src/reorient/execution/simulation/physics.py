"""MuJoCo's side of a simulated plan: contact options, perturbations, PD gains and
:class:`PhysicsRun`, the one owner of the simulation's model and data (the contact model
chosen is in the package docstring, :mod:`reorient.execution.simulation`)."""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from reorient.errors import ModelError, ReorientError
from reorient.model.hand_model import HandModel, contact_jacobian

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
        """Per plate, ``|f_t| / (mu f_n)`` of its contact force from the last step.

        Call after :meth:`end_step` (the contacts are those of the preceding
        :meth:`begin_step`, their forces the ones the step applied); 0 without contact.

        Returns:
            shape (n_fingers,), the ratio per plate (its largest over its contacts).
        """
        use = np.zeros(self.hand.n_fingers)
        for k, finger, con in self._object_contacts():
            if finger < 0:
                continue
            mujoco.mj_contactForce(self.hand.model, self.hand.data, k, self._wrench)
            f_n = float(self._wrench[0])
            if f_n > 0:
                ratio = math.hypot(self._wrench[1], self._wrench[2]) / (float(con.mu) * f_n)
                use[finger] = max(use[finger], ratio)
        return use

    def _object_contacts(self) -> Iterator[tuple[int, int, Any]]:
        """``(k, finger, contact)`` for each of MuJoCo's current contacts ``d.contact[k]``:
        ``finger`` is the index of the plate it joins to the object, -1 for any other contact
        (``contact`` is MuJoCo's struct view, with ``pos``, ``frame``, ``dist``, ``mu``)."""
        d, obj_geom = self.hand.data, self.hand.object_geom_id
        for k in range(d.ncon):
            con = d.contact[k]
            g1, g2 = int(con.geom1), int(con.geom2)
            plate_geom = g2 if g1 == obj_geom else g1 if g2 == obj_geom else -1
            yield k, self._finger_of_geom.get(plate_geom, -1), con

    def contact_positions(self) -> FloatArray:
        """Per plate, where it touches the object in the base frame [m], shape (n_fingers, 3).

        MuJoCo's contact position (midway between the two surfaces) of the plate's first
        contact with the object; NaN for a plate without one. Valid after :meth:`begin_step`.
        """
        points = np.full((self.hand.n_fingers, 3), np.nan)
        for _, finger, con in self._object_contacts():
            if finger >= 0 and np.isnan(points[finger, 0]):
                points[finger] = con.pos
        return points

    def contacts(self) -> ContactSnapshot:
        """The plate-object contacts of the current state (after :meth:`begin_step`)."""
        hand = self.hand
        n = hand.n_fingers
        in_contact = np.zeros(n, dtype=bool)
        slip = np.zeros(n)
        depth = np.zeros(n)
        others = 0
        obj_body = hand.object_body_id
        for _, finger, con in self._object_contacts():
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
