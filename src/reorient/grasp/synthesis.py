"""Initial grasp synthesis for any hand (issue 12, item 4).

Given a compiled model, its :class:`~reorient.model.hand_description.HandDescription` (object,
contact geoms, finger chains, joints, torque limits, friction) and a
:class:`numpy.random.Generator`, :func:`synthesize_grasp` finds joint angles ``q`` and an
object position ``x`` (the object keeps its initial orientation) such that

* every contact geom touches the object: signed distance ``|d_i| <= distance_tolerance``
  (MuJoCo's ``mj_geomDistance``; by default 1e-9 m, ``validate``'s tolerance of a contact on
  the finger surface, so that a plan from the grasp passes ``validate`` at its first sample);
* every other pair MuJoCo checks for collisions (links, palm, object, floor;
  :func:`checked_pairs`) is at least ``clearance`` apart;
* every joint is inside its range;
* contact forces exist that hold the object against gravity, inside friction cones of
  ``friction_safety * mu`` (the friction margin), with every normal force at least
  ``min_normal_force``, and the joint torques they need are within
  ``torque_safety`` times the joint's limits (:func:`solve_hold`);
* the grasp is force closure: internal (squeezing) forces exist in the same reduced cones
  with ``G f = 0`` and the grasp matrix has rank 6, so a single finger, or fingers that do
  not surround the object, never count as a grasp;
* it resists a disturbance of at least ``min_quality`` object weights (and weight times
  the object's radius as a moment) added to gravity in each of 12 directions, within the
  same cones and torque bounds (:func:`disturbance_quality`, one linear program each);
* it holds in MuJoCo's simulation for ``hold_seconds`` with the contact options of
  ``reorient simulate``, the actuators applying the planned torques plus a joint PD
  correction (:func:`simulate_hold`).

Frames and conventions:
    * ``{B}``, the world frame of the model: positions, normals, forces, wrenches.
    * ``{LOi}``, the contact frame (as in :mod:`reorient.connect.contact_forces`): ``z_i`` is the
      object's outward normal at contact ``i``; ``f_i`` is the force of the finger ON the
      object (``f_z < 0`` pushes).
    * Required wrench (eq. (11) at rest): ``w = -m g`` at the centre of mass ``c``.
    * Joint torques at rest (eqs. (10), (12) with ``theta_ddot = 0``):
      ``tau = h_H(q) + sum_i J_i(q)^T R_i f_i``, with ``h_H`` the hand's gravity torques
      (MuJoCo's ``qfrc_bias`` at zero velocity) and ``J_i`` the translational Jacobian of
      the finger's contact point (shape (3, n_joints)).

Method: random restarts drawn from the generator; each is a bounded nonlinear least squares
(``scipy.optimize.least_squares``, analytic Jacobians) over ``(q, x)`` in two phases:

1. residuals = contact distances ``d_i``, penalties ``max(0, 2 clearance - d_k)`` for every
   other checked pair, the object centre minus the centroid of the contact geoms' centres
   (so that the fingers surround the object) and a weak pull of ``q`` to the middle of its
   range;
2. from there, only the contact distances and the penalties, to tangency at machine level.

The candidate is then accepted or rejected by the static tests above (a failure reason per
rejection); the accepted ones are simulated best :attr:`Grasp.quality` first, and the first
that holds is returned. Its planned forces are the least-norm forces in the cone of 1.25
times the least friction that holds (:attr:`Grasp.friction_used`, by bisection), so that they
stay well inside the real cones.
"""

from __future__ import annotations

import copy
import enum
import math
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import mujoco
import numpy as np
import quadprog
from numpy.typing import NDArray
from scipy.optimize import least_squares, linprog

from reorient.connect.checks import validation_check
from reorient.connect.contact_forces import (
    build_contact_force_problem,
    solve_contact_forces,
)
from reorient.errors import ModelError, ReorientError
from reorient.execution.simulation import ContactParameters
from reorient.model.contact_kinematics import ContactMode
from reorient.model.hand_description import ActuatorKind, HandDescription, distal_fingertips

FloatArray = NDArray[np.float64]

_OBJ = mujoco.mjtObj
_GEOM = mujoco.mjtGeom
#: Object geom types whose outward normal is computed in closed form.
SUPPORTED_OBJECT_GEOMS = ("sphere", "ellipsoid", "capsule")
#: Tolerance of MuJoCo's convex collider while synthesizing (the model's own is 1e-6).
_CCD_TOLERANCE = 1e-11
_CCD_ITERATIONS = 200
#: Planned forces may use at least this share of mu (see ``_Synthesizer.evaluate``).
PLAN_FRICTION_FLOOR = 0.1
#: Planned forces lie in the cone of this many times the least friction that holds.
PLAN_FRICTION_FACTOR = 1.25
#: Disturbances beyond this many object weights are not looked for.
QUALITY_CAP = 10.0
#: Joint PD gains of :func:`simulate_hold` [N m/rad], [N m s/rad].
HOLD_GAIN_P = 2.0
HOLD_GAIN_D = 0.05
#: Distances beyond this are not computed exactly (only "far") [m].
_FAR = 1.0
#: Largest gap of a grasp's contact geom from the object [m]: ``validate``'s tolerance of a
#: contact point's distance from its finger surface (``on_finger``, 1e-9 m), so that a plan
#: starting from the grasp passes ``validate`` at its first sample (with 1e-6 m it could not).
GRASP_GAP_TOLERANCE = validation_check("on_finger").tolerance


class GraspFailure(enum.Enum):
    """Why a restart did not give an accepted grasp."""

    NO_CONTACT = "a contact geom does not reach the object"
    COLLISION = "another pair is closer than the clearance"
    JOINT_RANGE = "a joint is outside its range"
    NOT_FORCE_CLOSURE = "no squeezing forces inside the friction cones (not force closure)"
    NO_HOLD = "no contact forces within the friction cones and torque limits hold the object"
    WEAK = "resists too small a disturbance"
    SLIPS = "the object moves in MuJoCo's simulation"


@dataclass(frozen=True)
class GraspSettings:
    """Parameters of :func:`synthesize_grasp`.

    Attributes:
        restarts: random restarts tried at most.
        enough: stop once this many grasps were accepted (the best of them is returned).
        distance_tolerance: largest ``|d_i|`` of a contact geom from the object [m]; by
            default :data:`GRASP_GAP_TOLERANCE`, ``validate``'s.
        clearance: least distance of every other checked pair [m]; the optimizer aims at
            twice this.
        joint_margin: the optimizer keeps joints this far inside their ranges [rad or m].
        friction_safety: planned forces lie in cones of ``friction_safety * mu`` (0.6: a
            40 % friction margin), in (0, 1].
        torque_safety: planned torques stay within ``torque_safety`` times each joint's
            limit (and, for a position actuator, within that share of the force its
            ``ctrlrange`` allows at ``q``), in (0, 1].
        min_normal_force: least normal force of every contact [N].
        centroid_weight: weight of "object centre = centroid of the contact geoms" in phase 1.
        posture_weight: weight of "q in the middle of its range" in phase 1 [m].
        penalty_weight: weight of the clearance penalties [1].
        max_evaluations: residual evaluations per least-squares phase.
        min_quality: least :attr:`Grasp.quality` (disturbance resisted, in object weights).
        hold_seconds: the best grasps are simulated in MuJoCo this long (0: not at all),
            with the contact options of ``reorient simulate`` (:func:`simulation_model`),
            position or motor actuators applying the planned torques plus a joint PD
            correction (:func:`simulate_hold`); one that
        hold_distance: moves the object more than this [m], or
        hold_angle_deg: turns it more than this [deg], is rejected.
    """

    restarts: int = 32
    enough: int = 4
    distance_tolerance: float = GRASP_GAP_TOLERANCE
    #: 4 mm: with 1 mm the Allegro's distal links touch the object after a few degrees of
    #: rolling (2 of 8 goals of 30 deg found, 1000 candidates); with 4 mm 8 of 8 (docs/hands.md).
    clearance: float = 4e-3
    joint_margin: float = 0.02
    friction_safety: float = 0.6
    torque_safety: float = 0.8
    min_normal_force: float = 0.2
    centroid_weight: float = 0.3
    posture_weight: float = 0.002
    penalty_weight: float = 3.0
    max_evaluations: int = 200
    min_quality: float = 0.2
    hold_seconds: float = 1.0
    hold_distance: float = 3e-3
    hold_angle_deg: float = 3.0

    def __post_init__(self) -> None:
        checks: list[tuple[str, bool]] = [
            ("restarts must be >= 1", self.restarts >= 1),
            ("enough must be >= 1", self.enough >= 1),
            ("distance_tolerance must be > 0 m", self.distance_tolerance > 0),
            ("clearance must be >= 0 m", self.clearance >= 0),
            ("joint_margin must be >= 0", self.joint_margin >= 0),
            ("friction_safety must be in (0, 1]", 0 < self.friction_safety <= 1),
            ("torque_safety must be in (0, 1]", 0 < self.torque_safety <= 1),
            ("min_normal_force must be >= 0 N", self.min_normal_force >= 0),
            ("max_evaluations must be >= 10", self.max_evaluations >= 10),
            ("min_quality must be >= 0", self.min_quality >= 0),
            ("hold_seconds must be >= 0 s", self.hold_seconds >= 0),
        ]
        for message, ok in checks:
            if not ok:
                raise ReorientError(f"grasp settings: {message}")


@dataclass(frozen=True)
class GraspContact:
    """One contact of a grasp, in {B}.

    Attributes:
        geom: the contact geom's name.
        distance: signed distance to the object (MuJoCo's ``mj_geomDistance``) [m].
        point_on_object: shape (3,), closest point on the object [m].
        point_on_finger: shape (3,), closest point on the contact geom [m].
        normal: shape (3,), the object's outward unit normal at ``point_on_object``.
        force: shape (3,), planned force of the finger on the object [N], {B}.
        force_in_contact: shape (3,), the same in {LOi} (``z`` = normal) [N].
        friction: MuJoCo's friction coefficient of the pair.
        friction_ratio: ``|f_t| / (mu |f_n|)`` of the planned force.
    """

    geom: str
    distance: float
    point_on_object: FloatArray
    point_on_finger: FloatArray
    normal: FloatArray
    force: FloatArray
    force_in_contact: FloatArray
    friction: float
    friction_ratio: float


@dataclass(frozen=True)
class Grasp:
    """A synthesized grasp (see the module docstring for what it guarantees).

    Attributes:
        qpos: shape (nq,), the model's full ``qpos`` (hand joints and object pose).
        ctrl: shape (nu,), actuator controls that apply ``torques`` at rest: position
            actuators ``gear q + tau / (gear kp)``, motors ``tau / (gear gain)``, others
            the model's ``qpos0``-time zero.
        q: shape (n_joints,), joint angles in the order of the description [rad, m].
        object_position: shape (3,), {B} [m]; object_quaternion: shape (4,), (w, x, y, z).
        contacts: one per finger.
        torques: shape (n_joints,), planned joint torques [N m] (``h_H + sum J^T f``).
        gravity_torques: shape (n_joints,), ``h_H`` alone [N m].
        torque_lower, torque_upper: shape (n_joints,), the bounds the torques had to
            satisfy (limits times ``torque_safety``, and the position servos' reach) [N m].
        object_weight: shape (6,), gravity wrench on the object (force; moment about c).
        object_center: shape (3,), the object's centre of mass [m].
        wrench_residual: ``|sum G_i f_i + w_gravity|_inf`` [N, N m].
        friction_used: least share of ``mu`` with which the object can be held (bisection,
            torque bounds included); lower is a more robust grasp.
        torque_ratio: ``max_j |tau_j| / limit_j`` of the planned torques.
        quality: the least, over the 12 directions of force (scale ``m |g|``) and moment
            about c (scale ``m |g| r``, ``r`` the object geom's bounding radius), of the
            largest disturbance added to gravity that forces in the reduced cones and
            within the torque bounds still balance (a linear program per direction); in
            object weights, capped at :data:`QUALITY_CAP`.
        held: (distance [m], angle [deg]) the object moved in :func:`simulate_hold`
            (NaN when not simulated).
        min_clearance: least distance of any other checked pair [m], and
        closest_pair: the names of that pair.
        restarts: restarts tried; accepted: how many were accepted;
        failures: rejection reason -> count; wall_time_s: synthesis time [s].
    """

    qpos: FloatArray
    ctrl: FloatArray
    q: FloatArray
    object_position: FloatArray
    object_quaternion: FloatArray
    contacts: tuple[GraspContact, ...]
    torques: FloatArray
    gravity_torques: FloatArray
    torque_lower: FloatArray
    torque_upper: FloatArray
    object_weight: FloatArray
    object_center: FloatArray
    wrench_residual: float
    friction_used: float
    torque_ratio: float
    quality: float
    min_clearance: float
    closest_pair: tuple[str, str]
    restarts: int
    accepted: int
    held: tuple[float, float] = (math.nan, math.nan)
    failures: dict[str, int] = field(default_factory=dict)
    wall_time_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (lists of floats; SI units)."""
        return {
            "qpos": self.qpos.tolist(),
            "ctrl": self.ctrl.tolist(),
            "q": self.q.tolist(),
            "object_position": self.object_position.tolist(),
            "object_quaternion": self.object_quaternion.tolist(),
            "contacts": [
                {
                    "geom": c.geom,
                    "distance": c.distance,
                    "point_on_object": c.point_on_object.tolist(),
                    "point_on_finger": c.point_on_finger.tolist(),
                    "normal": c.normal.tolist(),
                    "force": c.force.tolist(),
                    "force_in_contact": c.force_in_contact.tolist(),
                    "friction": c.friction,
                    "friction_ratio": c.friction_ratio,
                }
                for c in self.contacts
            ],
            "torques": self.torques.tolist(),
            "gravity_torques": self.gravity_torques.tolist(),
            "torque_lower": self.torque_lower.tolist(),
            "torque_upper": self.torque_upper.tolist(),
            "object_weight": self.object_weight.tolist(),
            "wrench_residual": self.wrench_residual,
            "friction_used": self.friction_used,
            "torque_ratio": self.torque_ratio,
            "quality": self.quality,
            "held_distance": self.held[0],
            "held_angle_deg": self.held[1],
            "min_clearance": self.min_clearance,
            "closest_pair": list(self.closest_pair),
            "restarts": self.restarts,
            "accepted": self.accepted,
            "failures": dict(self.failures),
            "wall_time_s": self.wall_time_s,
        }


class GraspNotFound(Exception):
    """No restart gave an accepted grasp (not bad input: the CLI exits 1).

    Attributes:
        restarts: restarts tried; failures: rejection reason -> count.
    """

    def __init__(self, message: str, restarts: int, failures: dict[str, int]) -> None:
        super().__init__(message)
        self.restarts = restarts
        self.failures = failures


# ----------------------------------------------------------------------------- geometry


def _geom_name(model: mujoco.MjModel, g: int) -> str:
    name = mujoco.mj_id2name(model, _OBJ.mjOBJ_GEOM, g)
    if name:
        return str(name)
    b = int(model.geom_bodyid[g])
    body = mujoco.mj_id2name(model, _OBJ.mjOBJ_BODY, b) or ("world" if b == 0 else f"<body {b}>")
    return f"body:{body}#{int(g - model.body_geomadr[b])}"


def checked_pairs(model: mujoco.MjModel) -> list[tuple[int, int]]:
    """The geom pairs MuJoCo's collision detection checks, ``(g1, g2)`` with ``g1 < g2``.

    MuJoCo's filters, applied as its collision driver does: contype/conaffinity
    compatibility, not on the same weld body, not weld parent and child (unless the
    ``filterparent`` flag is disabled or one of them is the world), not excluded by
    ``<contact><exclude>``, and a collision function exists for the two types; plus every
    explicit ``<pair>``. ``tests/grasp/test_grasp.py`` checks this against MuJoCo's own
    ``mj_collision`` with large margins.

    Args:
        model: the compiled model.

    Returns:
        Sorted list of geom id pairs.
    """
    m = model
    excluded = {int(s) for s in m.exclude_signature}
    filterparent = not (int(m.opt.disableflags) & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT))
    no_function = {
        (int(_GEOM.mjGEOM_PLANE), int(_GEOM.mjGEOM_PLANE)),
        (int(_GEOM.mjGEOM_PLANE), int(_GEOM.mjGEOM_HFIELD)),
        (int(_GEOM.mjGEOM_HFIELD), int(_GEOM.mjGEOM_HFIELD)),
    }
    pairs: set[tuple[int, int]] = set()
    for g1 in range(m.ngeom):
        for g2 in range(g1 + 1, m.ngeom):
            c1, a1 = int(m.geom_contype[g1]), int(m.geom_conaffinity[g1])
            c2, a2 = int(m.geom_contype[g2]), int(m.geom_conaffinity[g2])
            if not ((c1 & a2) or (c2 & a1)):
                continue
            b1, b2 = int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])
            w1, w2 = int(m.body_weldid[b1]), int(m.body_weldid[b2])
            if w1 == w2:
                continue
            p1 = int(m.body_weldid[m.body_parentid[w1]])
            p2 = int(m.body_weldid[m.body_parentid[w2]])
            if filterparent and w1 != 0 and w2 != 0 and (w1 == p2 or w2 == p1):
                continue
            lo, hi = min(b1, b2), max(b1, b2)
            if (lo << 16) + hi in excluded:
                continue
            t = tuple(sorted((int(m.geom_type[g1]), int(m.geom_type[g2]))))
            if t in no_function:
                continue
            pairs.add((g1, g2))
    for p in range(m.npair):
        g1, g2 = int(m.pair_geom1[p]), int(m.pair_geom2[p])
        pairs.add((min(g1, g2), max(g1, g2)))
    return sorted(pairs)


def object_normal(
    model: mujoco.MjModel, data: mujoco.MjData, geom: int, point: FloatArray
) -> FloatArray:
    """The outward unit normal of an object geom at (or near) a surface point, {B}.

    Sphere: ``(p - c) / |p - c|``; ellipsoid with semi-axes ``a``: the gradient of
    ``sum (u_k / a_k)^2`` at ``u = R^T (p - c)``, normalized; capsule: from the closest
    point of its axis segment.

    Raises:
        ModelError: the geom's type has no closed-form normal here.
    """
    t = int(model.geom_type[geom])
    c = data.geom_xpos[geom]
    R = data.geom_xmat[geom].reshape(3, 3)
    u = R.T @ (point - c)
    size = model.geom_size[geom]
    if t == int(_GEOM.mjGEOM_SPHERE):
        n_local = u
    elif t == int(_GEOM.mjGEOM_ELLIPSOID):
        n_local = u / (size * size)
    elif t == int(_GEOM.mjGEOM_CAPSULE):
        n_local = u - np.array([0.0, 0.0, min(max(u[2], -size[1]), size[1])])
    else:
        names = {int(v): k.removeprefix("mjGEOM_").lower() for k, v in _GEOM.__members__.items()}
        raise ModelError(
            f"object geom '{_geom_name(model, geom)}' is a {names.get(t, t)}: the grasp "
            f"synthesis supports {', '.join(SUPPORTED_OBJECT_GEOMS)} objects"
        )
    n = R @ n_local
    norm = float(np.linalg.norm(n))
    if not norm > 0.0:
        raise ReorientError("contact point at the object's centre: its normal is undefined")
    result: FloatArray = n / norm
    return result


def contact_frame(normal: FloatArray) -> FloatArray:
    """A right-handed frame whose third column is ``normal`` (shape (3, 3))."""
    z = normal / np.linalg.norm(normal)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return np.column_stack((x, y, z))


def default_contact_geoms(model: mujoco.MjModel, object_body: int) -> list[str]:
    """The fingertip of every finger: the default contacts of a grasp.

    The geoms of :func:`reorient.model.hand_description.distal_fingertips` (for every leaf of
    the kinematic tree that some joint moves, outside the object's subtree, the deepest body
    on the way to the world with colliding geoms, and its fingertip by the fingertip rule),
    ordered by geom id; each named by the geom's name, or by the body's name when the geom is
    unnamed and the body's only colliding geom, else by its ``body:<body>#<k>`` label.

    Raises:
        ModelError: no finger is found, or the fingertip rule cannot decide.
    """
    names = []
    for choice in distal_fingertips(model, object_body):
        g = choice.geom_id
        name = mujoco.mj_id2name(model, _OBJ.mjOBJ_GEOM, g)
        if not name and not choice.decided:
            name = mujoco.mj_id2name(model, _OBJ.mjOBJ_BODY, choice.body_id)
        names.append(str(name) if name else _geom_name(model, g))
    return names


# ------------------------------------------------------------------------------ torques


def torque_bounds(
    model: mujoco.MjModel, desc: HandDescription, q: FloatArray, safety: float
) -> tuple[FloatArray, FloatArray]:
    """Lower and upper bounds of each joint's planned torque at ``q`` [N m].

    ``safety`` times the description's symmetric limit; for a position actuator (force
    ``kp (ctrl - gear q)``, joint torque ``gear`` times that) also ``safety`` times the
    torque its ``ctrlrange`` reaches at rest at ``q``, so that the keyframe's ``ctrl`` lies
    inside ``ctrlrange`` with room for a feedback correction.

    Returns:
        ``(lower, upper)``, each shape (n_joints,).
    """
    n = desc.n_joints
    lower = np.empty(n)
    upper = np.empty(n)
    for j, jd in enumerate(desc.joints):
        lo, hi = -jd.torque_limit, jd.torque_limit
        a = jd.actuator_id
        if jd.actuator_kind is ActuatorKind.POSITION and model.actuator_ctrllimited[a]:
            kp = float(model.actuator_gainprm[a, 0])
            gear = jd.gear
            c_lo, c_hi = (float(v) for v in model.actuator_ctrlrange[a])
            ends = sorted((gear * kp * (c_lo - gear * q[j]), gear * kp * (c_hi - gear * q[j])))
            lo, hi = max(lo, ends[0]), min(hi, ends[1])
        lower[j] = safety * lo
        upper[j] = safety * hi
    return lower, upper


def controls_for(
    model: mujoco.MjModel, desc: HandDescription, q: FloatArray, tau: FloatArray
) -> FloatArray:
    """Actuator controls that apply the joint torques ``tau`` at rest at ``q``.

    Position actuator (force ``kp (ctrl - gear q)``): ``ctrl = gear q + tau / (gear kp)``;
    motor (force ``gain ctrl``): ``ctrl = tau / (gear gain)``; clipped to ``ctrlrange``.
    Other actuators keep 0.

    Returns:
        shape (nu,).
    """
    ctrl = np.zeros(model.nu)
    for j, jd in enumerate(desc.joints):
        a = jd.actuator_id
        if a < 0:
            continue
        gain = float(model.actuator_gainprm[a, 0])
        if jd.actuator_kind is ActuatorKind.POSITION:
            ctrl[a] = jd.gear * q[j] + tau[j] / (jd.gear * gain)
        elif jd.actuator_kind is ActuatorKind.MOTOR:
            ctrl[a] = tau[j] / (jd.gear * gain)
        if model.actuator_ctrllimited[a]:
            lo, hi = model.actuator_ctrlrange[a]
            ctrl[a] = min(max(ctrl[a], lo), hi)
    return ctrl


# ------------------------------------------------------------------- the hold QP


@dataclass(frozen=True)
class HoldProblem:
    """Contact forces that hold the object at rest with bounded joint torques (a QP).

    Unknowns: ``x`` = stacked contact-frame forces (3 per contact, all rolling)::

        minimise    1/2 x^T x
        subject to  G x = w                           (eq. (9), w = -m g at c)
                    pyramid of eq. (7) with mu_k = kappa * mu, -f_z >= f_min
                    lower <= tau0 + J_t x <= upper    (joint torques, eqs. (10), (12))

    Attributes:
        forces: the force problem of
        :func:`reorient.connect.contact_forces.build_contact_force_problem`.
        torque_map: shape (n_joints, 3 n_c), ``J_t = [J_1^T R_1, ...]``.
        tau0: shape (n_joints,), gravity torques of the hand [N m].
        lower, upper: shape (n_joints,), torque bounds [N m].
    """

    forces: Any
    torque_map: FloatArray
    tau0: FloatArray
    lower: FloatArray
    upper: FloatArray


def build_hold_problem(
    points: FloatArray,
    frames: FloatArray,
    center: FloatArray,
    wrench: FloatArray,
    mu: FloatArray,
    f_min: float,
    jacobians: FloatArray,
    tau0: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
) -> HoldProblem:
    """Assemble :class:`HoldProblem`.

    Args:
        points: shape (n_c, 3), contact points [m]; frames: shape (n_c, 3, 3), {LOi} in {B};
        center: shape (3,), centre of mass [m]; wrench: shape (6,), the fingers' wrench;
        mu: shape (n_c,), friction used (already reduced by any safety factor);
        f_min: least normal force [N];
        jacobians: shape (n_c, 3, n_joints), contact-point Jacobians of the fingers;
        tau0: shape (n_joints,) [N m]; lower, upper: shape (n_joints,) [N m].
    """
    forces = build_contact_force_problem(
        points, frames, center, wrench, (ContactMode.ROLLING,) * len(points), mu, f_min=f_min
    )
    torque_map = np.concatenate([jacobians[i].T @ frames[i] for i in range(len(points))], axis=1)
    return HoldProblem(forces, torque_map, tau0, lower, upper)


@dataclass(frozen=True)
class HoldSolution:
    """Result of :func:`solve_hold`.

    Attributes:
        feasible: verified forces exist.
        forces_in_contact: shape (n_c, 3) [N] (NaN if infeasible).
        torques: shape (n_joints,) [N m] (NaN if infeasible).
        wrench_residual: ``|G x - w|_inf``; message: why not, when infeasible.
    """

    feasible: bool
    forces_in_contact: FloatArray
    torques: FloatArray
    wrench_residual: float
    message: str


def solve_hold(problem: HoldProblem, atol: float = 1e-8) -> HoldSolution:
    """Solve :class:`HoldProblem` with quadprog and verify it on the exact cone.

    Verification: ``|G x - w|_inf``, the exact cones ``|f_t| <= mu |f_z|``, the margin and
    the torque bounds all hold to ``atol`` (scaled by ``max(1, |w|, |f|)``).
    """
    fp = problem.forces
    n = fp.P.shape[0]
    G_rows = [fp.G_ineq, problem.torque_map, -problem.torque_map]
    h_rows = [fp.h_ineq, problem.upper - problem.tau0, problem.tau0 - problem.lower]
    G = np.vstack(G_rows)
    h = np.concatenate(h_rows)
    C = np.vstack((fp.A_eq, -G)).T
    d = np.concatenate((fp.b_eq, -h))
    nan_f = np.full((n // 3, 3), np.nan)
    nan_t = np.full(problem.tau0.shape, np.nan)
    try:
        x = quadprog.solve_qp(fp.P, np.zeros(n), C, d, fp.A_eq.shape[0])[0]
    except ValueError as exc:
        return HoldSolution(False, nan_f, nan_t, math.inf, f"quadprog: {exc}")
    f = x.reshape(-1, 3)
    residual = float(np.abs(fp.wrench_matrix @ x - fp.b_eq).max())
    tau = problem.tau0 + problem.torque_map @ x
    tol = atol * max(1.0, float(np.abs(fp.b_eq).max()), float(np.abs(x).max()))
    cone = float((np.hypot(f[:, 0], f[:, 1]) + fp.mu * f[:, 2]).max())
    reasons = []
    if not residual <= tol:
        reasons.append(f"wrench residual {residual:.3g}")
    if not cone <= tol:
        reasons.append(f"cone violated by {cone:.3g} N")
    if not -float(f[:, 2].max()) >= fp.f_min - tol:
        reasons.append("normal force below f_min")
    if not (bool(np.all(tau <= problem.upper + tol)) and bool(np.all(tau >= problem.lower - tol))):
        reasons.append("torque bound exceeded")
    if reasons:
        return HoldSolution(False, nan_f, nan_t, residual, "; ".join(reasons))
    return HoldSolution(True, f, tau, residual, "solved")


def disturbance_quality(problem: HoldProblem, scale: tuple[float, float]) -> float:
    """The least disturbance, over 12 directions, that the grasp balances on top of ``w``.

    For each direction ``e`` (plus and minus each force axis, scaled by ``scale[0]`` [N],
    and each moment axis, scaled by ``scale[0] * scale[1]`` [N m]) the linear program

        maximise eps  subject to  G x = w + eps e,  pyramid and margin rows,
                                  lower <= tau0 + J_t x <= upper,  0 <= eps <= QUALITY_CAP

    is solved with HiGHS (``scipy.optimize.linprog``); the result is the least ``eps``
    (0 when the hold itself is infeasible).

    Args:
        problem: from :func:`build_hold_problem` (its cone is the one used).
        scale: (weight [N], lever [m]).
    """
    fp = problem.forces
    n = fp.P.shape[0]
    A_ub = np.vstack(
        (
            np.hstack((fp.G_ineq, np.zeros((fp.G_ineq.shape[0], 1)))),
            np.hstack((problem.torque_map, np.zeros((problem.tau0.size, 1)))),
            np.hstack((-problem.torque_map, np.zeros((problem.tau0.size, 1)))),
        )
    )
    b_ub = np.concatenate((fp.h_ineq, problem.upper - problem.tau0, problem.tau0 - problem.lower))
    cost = np.zeros(n + 1)
    cost[-1] = -1.0
    bounds = [(None, None)] * n + [(0.0, QUALITY_CAP)]
    weight, lever = scale
    best = QUALITY_CAP
    for axis in range(6):
        for sign in (1.0, -1.0):
            e = np.zeros(6)
            e[axis] = sign * (weight if axis < 3 else weight * lever)
            A_eq = np.hstack((fp.wrench_matrix, -e[:, None]))
            result = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=fp.b_eq,
                             bounds=bounds, method="highs")  # fmt: skip
            if result.status != 0:
                return 0.0
            best = min(best, float(result.x[-1]))
    return best


def simulation_model(
    model: mujoco.MjModel, desc: HandDescription, contact: ContactParameters | None = None
) -> mujoco.MjModel:
    """A copy of ``model`` with the contact and integrator options ``reorient simulate`` uses.

    :class:`reorient.execution.simulation.ContactParameters` (defaults: stiff, critically damped
    contacts, elliptic cones, no-slip iterations, 0.5 ms implicitfast steps) applied to the
    options and to the contact geoms and the object geom.
    """
    c = contact or ContactParameters()
    m = copy.deepcopy(model)
    m.opt.timestep = c.timestep
    m.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{c.integrator.upper()}")
    m.opt.cone = getattr(mujoco.mjtCone, f"mjCONE_{c.cone.upper()}")
    m.opt.noslip_iterations = c.noslip_iterations
    m.opt.impratio = c.impratio
    for g in [*(f.contact_geom_id for f in desc.fingers), desc.object_geom_id]:
        m.geom_condim[g] = c.condim
        m.geom_solref[g] = c.solref
        m.geom_solimp[g] = c.solimp
        m.geom_margin[g] = c.margin
        if c.friction is not None:
            m.geom_friction[g, 0] = c.friction
    return m


def simulate_hold(
    model: mujoco.MjModel,
    desc: HandDescription,
    grasp: Grasp,
    seconds: float,
    gain_p: float = HOLD_GAIN_P,
    gain_d: float = HOLD_GAIN_D,
) -> tuple[float, float]:
    """Hold the grasp in MuJoCo's simulation; how far the object moved and turned.

    From the grasp's ``qpos`` at rest, every step commands the actuators
    (:func:`controls_for`) to apply ``tau + gain_p (q_grasp - q) - gain_d qdot``: the
    planned torques plus a joint PD correction [N m/rad], [N m s/rad].

    Args:
        model: the model to simulate, e.g. from :func:`simulation_model`.
        desc, grasp: the hand and its grasp; seconds: simulated time [s].

    Returns:
        (distance the object's position moved [m], angle it turned [deg]).
    """
    d = mujoco.MjData(model)
    d.qpos[:] = grasp.qpos
    mujoco.mj_forward(model, d)
    qadr = np.array([j.qpos_adr for j in desc.joints], dtype=int)
    dadr = np.array([j.dof_adr for j in desc.joints], dtype=int)
    adr = int(model.jnt_qposadr[desc.object_joint_id])
    x0 = d.qpos[adr : adr + 3].copy()
    quat0 = d.qpos[adr + 3 : adr + 7].copy()
    for _ in range(int(round(seconds / model.opt.timestep))):
        force = grasp.torques + gain_p * (grasp.q - d.qpos[qadr]) - gain_d * d.qvel[dadr]
        d.ctrl[:] = controls_for(model, desc, grasp.q, force)
        mujoco.mj_step(model, d)
    err = np.zeros(3)
    mujoco.mju_subQuat(err, d.qpos[adr + 3 : adr + 7], quat0)
    moved = float(np.linalg.norm(d.qpos[adr : adr + 3] - x0))
    return moved, math.degrees(float(np.linalg.norm(err)))


# ----------------------------------------------------------------------- the synthesizer


@dataclass
class _State:
    """Contact geometry at one ``(q, x)``: distances, points, normals."""

    dist: FloatArray
    p_finger: FloatArray
    p_object: FloatArray
    normal: FloatArray  # object's outward normal at p_object


class _Synthesizer:
    """Owns a private copy of the model and data; evaluates residuals and Jacobians."""

    def __init__(self, model: mujoco.MjModel, desc: HandDescription, settings: GraspSettings):
        self.m = copy.deepcopy(model)
        self.m.opt.ccd_tolerance = _CCD_TOLERANCE
        self.m.opt.ccd_iterations = _CCD_ITERATIONS
        self.d = mujoco.MjData(self.m)
        self.desc = desc
        self.s = settings
        m = self.m
        self.n_q = desc.n_joints
        self.qadr = np.array([j.qpos_adr for j in desc.joints], dtype=int)
        self.dadr = np.array([j.dof_adr for j in desc.joints], dtype=int)
        obj_joint = desc.object_joint_id
        self.obj_qadr = int(m.jnt_qposadr[obj_joint])
        self.obj_dadr = int(m.jnt_dofadr[obj_joint])
        self.obj_body = desc.object_body_id
        self.obj_geom = desc.object_geom_id
        mujoco.mj_kinematics(m, self.d)
        probe = self.d.geom_xpos[self.obj_geom] + 1.0
        object_normal(m, self.d, self.obj_geom, probe)  # raises for an unsupported geom type
        self.contact_geoms = [f.contact_geom_id for f in desc.fingers]
        self.contact_bodies = [f.link_body_id for f in desc.fingers]
        contact_pairs = {(min(g, self.obj_geom), max(g, self.obj_geom)) for g in self.contact_geoms}
        self.pairs = [p for p in checked_pairs(m) if p not in contact_pairs]
        self.pair_g1 = np.array([p[0] for p in self.pairs], dtype=int)
        self.pair_g2 = np.array([p[1] for p in self.pairs], dtype=int)
        self.pair_rbound = m.geom_rbound[self.pair_g1] + m.geom_rbound[self.pair_g2]
        plane = int(_GEOM.mjGEOM_PLANE)
        self.pair_rbound_plane = (m.geom_type[self.pair_g1] == plane) | (
            m.geom_type[self.pair_g2] == plane
        )
        lo = np.array([j.range[0] for j in desc.joints])
        hi = np.array([j.range[1] for j in desc.joints])
        # Unlimited joints: the optimizer still needs a box (one turn, or 1 m for slides).
        span = np.array([math.pi if j.kind == "hinge" else 1.0 for j in desc.joints])
        lo = np.where(np.isfinite(lo), lo, -span)
        hi = np.where(np.isfinite(hi), hi, span)
        self.q_lo, self.q_hi = lo, hi
        margin = np.minimum(settings.joint_margin, 0.25 * (hi - lo))
        self.opt_lo, self.opt_hi = lo + margin, hi - margin
        self.qpos_init = m.qpos0.copy()
        if desc.keyframe is not None:
            k = int(mujoco.mj_name2id(m, _OBJ.mjOBJ_KEY, desc.keyframe))
            self.qpos_init = m.key_qpos[k].copy()
        self.quat = self.qpos_init[self.obj_qadr + 3 : self.obj_qadr + 7].copy()
        self.quat /= np.linalg.norm(self.quat)
        self.mass = float(m.body_subtreemass[self.obj_body])
        self.weight = np.concatenate((self.mass * m.opt.gravity, np.zeros(3)))
        self.jac = np.zeros((3, m.nv))
        self.ft = np.zeros(6)
        self.reach = self._reach()
        self._cache_key: bytes | None = None
        self._cache: tuple[FloatArray, FloatArray] | None = None

    # ------------------------------------------------------------------ state
    def _reach(self) -> float:
        """A length scale of the hand: distance of the contacts from the palm at qpos0 [m]."""
        m, d = self.m, self.d
        d.qpos[:] = self.qpos_init
        mujoco.mj_kinematics(m, d)
        tips = np.array([d.geom_xpos[g] for g in self.contact_geoms])
        return float(max(np.linalg.norm(tips - tips.mean(axis=0), axis=1).max(), 0.01))

    def set_state(self, z: FloatArray) -> None:
        m, d = self.m, self.d
        d.qpos[:] = self.qpos_init
        d.qpos[self.qadr] = z[: self.n_q]
        d.qpos[self.obj_qadr : self.obj_qadr + 3] = z[self.n_q :]
        d.qpos[self.obj_qadr + 3 : self.obj_qadr + 7] = self.quat
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)  # cdof and subtree_com, for mj_jac

    def distance(self, g1: int, g2: int, distmax: float) -> tuple[float, FloatArray]:
        dist = float(mujoco.mj_geomDistance(self.m, self.d, g1, g2, distmax, self.ft))
        return dist, self.ft.copy()

    def near_pairs(self, distmax: float) -> list[tuple[int, int]]:
        """The checked pairs whose bounding spheres are closer than ``distmax``."""
        if not self.pairs:
            return []
        xpos = self.d.geom_xpos
        gap = np.linalg.norm(xpos[self.pair_g1] - xpos[self.pair_g2], axis=1) - self.pair_rbound
        # A plane's rbound is 0: always check it.
        near = np.flatnonzero((gap < distmax) | (self.pair_rbound_plane))
        return [self.pairs[k] for k in near.tolist()]

    def point_jacobian(self, point: FloatArray, body: int) -> FloatArray:
        """d(point velocity)/dz: shape (3, n_q + 3); the point moves with ``body``."""
        mujoco.mj_jac(self.m, self.d, self.jac, None, point, body)
        out = np.empty((3, self.n_q + 3))
        out[:, : self.n_q] = self.jac[:, self.dadr]
        out[:, self.n_q :] = self.jac[:, self.obj_dadr : self.obj_dadr + 3]
        return out

    def contacts(self) -> _State:
        n = len(self.contact_geoms)
        st = _State(np.empty(n), np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)))
        for i, g in enumerate(self.contact_geoms):
            dist, ft = self.distance(g, self.obj_geom, _FAR)
            st.dist[i] = dist
            st.p_finger[i] = ft[:3]
            st.p_object[i] = ft[3:]
            st.normal[i] = object_normal(self.m, self.d, self.obj_geom, ft[3:])
        return st

    # ------------------------------------------------------------------ residuals
    def residuals(self, z: FloatArray, phase: int) -> tuple[FloatArray, FloatArray]:
        key = z.tobytes() + bytes([phase])
        if key == self._cache_key and self._cache is not None:
            return self._cache
        s = self.s
        self.set_state(z)
        st = self.contacts()
        rows: list[float] = []
        jrows: list[FloatArray] = []
        obj_body = self.obj_body
        for i, b in enumerate(self.contact_bodies):
            # d = n_out . (p_f - p_o): moving the finger point outward increases it.
            J = self.point_jacobian(st.p_finger[i], b) - self.point_jacobian(
                st.p_object[i], obj_body
            )
            rows.append(st.dist[i])
            jrows.append(st.normal[i] @ J)
        target = 2.0 * s.clearance
        w_pen = s.penalty_weight
        for g1, g2 in self.near_pairs(target):
            dist, ft = self.distance(g1, g2, target)
            if dist >= target:
                continue
            delta = ft[3:] - ft[:3]
            length = float(np.linalg.norm(delta))
            if length < 1e-12:
                continue
            n12 = delta / length if dist >= 0 else -delta / length
            J = self.point_jacobian(ft[3:], int(self.m.geom_bodyid[g2])) - self.point_jacobian(
                ft[:3], int(self.m.geom_bodyid[g1])
            )
            rows.append(w_pen * (target - dist))
            jrows.append(-w_pen * (n12 @ J))
        n_z = self.n_q + 3
        if phase == 1:
            w_c = s.centroid_weight
            n_c = len(self.contact_bodies)
            Jc = np.zeros((3, n_z))
            for i, b in enumerate(self.contact_bodies):
                Jc += self.point_jacobian(self.d.geom_xpos[self.contact_geoms[i]], b) / n_c
            Jx = np.zeros((3, n_z))
            Jx[:, self.n_q :] = np.eye(3)
            center = self.d.xipos[obj_body]
            r_c = w_c * (center - self.d.geom_xpos[self.contact_geoms].mean(axis=0))
            rows.extend(r_c.tolist())
            jrows.extend(list(w_c * (Jx - Jc)))
            w_q = s.posture_weight
            mid = 0.5 * (self.q_lo + self.q_hi)
            half = 0.5 * (self.q_hi - self.q_lo)
            rows.extend((w_q * (z[: self.n_q] - mid) / half).tolist())
            Jq = np.zeros((self.n_q, n_z))
            Jq[:, : self.n_q] = np.diag(w_q / half)
            jrows.extend(list(Jq))
        r = np.asarray(rows, dtype=np.float64)
        Jm = np.vstack(jrows) if jrows else np.zeros((0, n_z))
        self._cache_key, self._cache = key, (r, Jm)
        return r, Jm

    def solve(self, z0: FloatArray, phase: int) -> FloatArray:
        lo = np.concatenate((self.opt_lo, np.full(3, -np.inf)))
        hi = np.concatenate((self.opt_hi, np.full(3, np.inf)))
        n_res = self.residuals(z0, phase)[0].size

        def fun(z: FloatArray) -> FloatArray:
            r = self.residuals(z, phase)[0]
            # least_squares needs a fixed length: pad the inactive penalties with zeros.
            out = np.zeros(max(n_res_max, r.size))
            out[: r.size] = r
            return out

        def jac(z: FloatArray) -> FloatArray:
            J = self.residuals(z, phase)[1]
            out = np.zeros((max(n_res_max, J.shape[0]), J.shape[1]))
            out[: J.shape[0]] = J
            return out

        n_res_max = max(n_res, len(self.contact_geoms) + len(self.pairs) + 3 + self.n_q)
        result = least_squares(
            fun, np.clip(z0, lo, hi), jac=jac, bounds=(lo, hi), method="trf",
            x_scale="jac", xtol=1e-12, ftol=1e-10 if phase == 1 else 1e-14, gtol=1e-14,
            max_nfev=self.s.max_evaluations // (3 if phase == 1 else 4),
        )  # fmt: skip
        z: FloatArray = result.x
        self.last = result
        return z

    # ------------------------------------------------------------------ restarts
    def initial_guess(self, rng: np.random.Generator) -> FloatArray:
        u = rng.uniform(0.15, 0.85, self.n_q)
        q = self.q_lo + u * (self.q_hi - self.q_lo)
        z = np.concatenate((q, np.zeros(3)))
        self.set_state(z)
        tips = np.array([self.d.geom_xpos[g] for g in self.contact_geoms])
        x = tips.mean(axis=0) + rng.normal(0.0, 0.1 * self.reach, 3)
        # the geom's offset from the body's origin
        x -= self.d.geom_xpos[self.obj_geom] - self.d.qpos[self.obj_qadr : self.obj_qadr + 3]
        z[self.n_q :] = x
        return z

    def evaluate(self, z: FloatArray) -> Grasp | GraspFailure:
        """Accept or reject the candidate ``z`` (see the module docstring)."""
        s, m, d, desc = self.s, self.m, self.d, self.desc
        q = z[: self.n_q]
        if bool(np.any(q < self.q_lo)) or bool(np.any(q > self.q_hi)):
            return GraspFailure.JOINT_RANGE
        self.set_state(z)
        st = self.contacts()
        if float(np.abs(st.dist).max()) > s.distance_tolerance:
            return GraspFailure.NO_CONTACT
        min_clear, closest = math.inf, (-1, -1)
        for g1, g2 in self.near_pairs(max(4.0 * s.clearance, 0.01)):
            dist, _ = self.distance(g1, g2, max(4.0 * s.clearance, 0.01))
            if dist < min_clear:
                min_clear, closest = dist, (g1, g2)
        if min_clear < s.clearance:
            return GraspFailure.COLLISION
        n_c = len(self.contact_geoms)
        frames = np.array([contact_frame(n) for n in st.normal])
        mu = np.array([f.friction for f in desc.fingers])
        center = d.xipos[self.obj_body].copy()
        closure = build_contact_force_problem(
            st.p_object, frames, center, np.zeros(6), (ContactMode.ROLLING,) * n_c,
            s.friction_safety * mu, f_min=max(s.min_normal_force, 1e-3),
        )  # fmt: skip
        G = closure.wrench_matrix.copy()
        G[3:] /= self.reach
        sv = np.linalg.svd(G, compute_uv=False)
        if sv.size < 6 or sv[5] < 1e-6 * sv[0] or not solve_contact_forces(closure).feasible:
            return GraspFailure.NOT_FORCE_CLOSURE
        # Gravity torques of the hand at rest and the contact Jacobians.
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        tau0 = d.qfrc_bias[self.dadr].copy()
        jacs = np.array(
            [self.point_jacobian(st.p_finger[i], b)[:, : self.n_q]
             for i, b in enumerate(self.contact_bodies)]
        )  # fmt: skip
        lower, upper = torque_bounds(m, desc, q, s.torque_safety)
        wrench = -self.weight

        def hold(kappa: float) -> HoldSolution:
            problem = build_hold_problem(
                st.p_object, frames, center, wrench, kappa * mu, s.min_normal_force, jacs,
                tau0, lower, upper,
            )  # fmt: skip
            return solve_hold(problem)

        if not hold(s.friction_safety).feasible:
            return GraspFailure.NO_HOLD
        rbound = float(m.geom_rbound[self.obj_geom])
        quality = disturbance_quality(
            build_hold_problem(
                st.p_object, frames, center, wrench, s.friction_safety * mu,
                s.min_normal_force, jacs, tau0, lower, upper,
            ),
            scale=(self.mass * float(np.linalg.norm(m.opt.gravity)), rbound),
        )  # fmt: skip
        if quality < s.min_quality:
            return GraspFailure.WEAK
        lo_k, hi_k = 0.0, s.friction_safety
        for _ in range(12):
            mid = 0.5 * (lo_k + hi_k)
            if hold(mid).feasible:
                hi_k = mid
            else:
                lo_k = mid
        # The least-norm forces lie on their cone's boundary: plan them in the cone of
        # PLAN_FRICTION_FACTOR times the least friction that holds (at least
        # PLAN_FRICTION_FLOOR of mu, at most the safety share), so that they use little
        # more of the friction than the grasp must.
        kappa_plan = min(s.friction_safety, max(PLAN_FRICTION_FACTOR * hi_k, PLAN_FRICTION_FLOOR))
        planned = hold(kappa_plan)
        if not planned.feasible:
            return GraspFailure.NO_HOLD
        f_c = planned.forces_in_contact
        f_b = np.einsum("ijk,ik->ij", frames, f_c)
        residual = float(np.abs(closure.wrench_matrix @ f_c.reshape(-1) + self.weight).max())
        limits = np.array([j.torque_limit for j in desc.joints])
        contacts = tuple(
            GraspContact(
                geom=desc.fingers[i].contact_geom,
                distance=float(st.dist[i]),
                point_on_object=st.p_object[i].copy(),
                point_on_finger=st.p_finger[i].copy(),
                normal=st.normal[i].copy(),
                force=f_b[i],
                force_in_contact=f_c[i].copy(),
                friction=float(mu[i]),
                friction_ratio=float(math.hypot(f_c[i, 0], f_c[i, 1]) / (mu[i] * -f_c[i, 2])),
            )
            for i in range(n_c)
        )
        qpos = d.qpos.copy()
        return Grasp(
            qpos=qpos,
            ctrl=controls_for(m, desc, q, planned.torques),
            q=q.copy(),
            object_position=qpos[self.obj_qadr : self.obj_qadr + 3].copy(),
            object_quaternion=self.quat.copy(),
            contacts=contacts,
            torques=planned.torques,
            gravity_torques=tau0,
            torque_lower=lower,
            torque_upper=upper,
            object_weight=self.weight.copy(),
            object_center=center,
            wrench_residual=residual,
            friction_used=hi_k,
            torque_ratio=float(np.max(np.abs(planned.torques) / limits)),
            quality=quality,
            min_clearance=float(min_clear),
            closest_pair=(_geom_name(m, closest[0]), _geom_name(m, closest[1]))
            if closest[0] >= 0
            else ("", ""),
            restarts=0,
            accepted=0,
        )


def synthesize_grasp(
    model: mujoco.MjModel,
    desc: HandDescription,
    rng: np.random.Generator,
    settings: GraspSettings | None = None,
    progress: Callable[[int, int, int], None] | None = None,
) -> Grasp:
    """Synthesize a grasp of the description's object by its contact geoms.

    Restarts run until ``settings.enough`` candidates pass the static tests (or the
    restarts run out); the candidates are then simulated in MuJoCo (when
    ``hold_seconds > 0``), best :attr:`Grasp.quality` first, and the first that holds is
    returned.

    Args:
        model: the compiled model (not modified: the synthesis works on a copy).
        desc: its hand description (contacts, joints, limits, friction).
        rng: the only source of randomness (same state, same grasp, bit for bit).
        settings: see :class:`GraspSettings`.
        progress: called as ``progress(restart, restarts, accepted)`` after each restart.

    Returns:
        The grasp (with ``restarts``, ``accepted``, ``failures``, ``held``, ``wall_time_s``).

    Raises:
        GraspNotFound: no restart gave a grasp that passes (with the rejection counts).
        ModelError: the object's geom type is not supported.
    """
    s = settings or GraspSettings()
    started = time.perf_counter()
    syn = _Synthesizer(model, desc, s)
    candidates: list[Grasp] = []
    failures: Counter[str] = Counter()
    tried = 0
    for k in range(s.restarts):
        tried = k + 1
        z = syn.initial_guess(rng)
        z = syn.solve(z, phase=1)
        z = syn.solve(z, phase=2)
        outcome = syn.evaluate(z)
        if isinstance(outcome, GraspFailure):
            failures[outcome.value] += 1
        else:
            candidates.append(outcome)
        if progress is not None:
            progress(tried, s.restarts, len(candidates))
        if len(candidates) >= s.enough:
            break
    candidates.sort(key=lambda g: (-g.quality, g.friction_used))
    best: Grasp | None = None
    held = (math.nan, math.nan)
    physics = simulation_model(model, desc) if s.hold_seconds > 0 and candidates else model
    for candidate in candidates:
        if s.hold_seconds <= 0:
            best = candidate
            break
        held = simulate_hold(physics, desc, candidate, s.hold_seconds)
        if held[0] <= s.hold_distance and held[1] <= s.hold_angle_deg:
            best = candidate
            break
        failures[GraspFailure.SLIPS.value] += 1
    if best is None:
        reasons = ", ".join(f"{v}x {k}" for k, v in failures.most_common())
        raise GraspNotFound(
            f"no grasp of '{desc.object_body}' by {', '.join(desc.contact_geoms)} found in "
            f"{tried} restarts ({reasons})",
            tried,
            dict(failures),
        )
    return replace(
        best,
        restarts=tried,
        accepted=len(candidates),
        held=held,
        failures=dict(failures),
        wall_time_s=time.perf_counter() - started,
    )


def find_object(
    model: mujoco.MjModel, object_body: str | None, source: str
) -> tuple[int, int, int]:
    """``(body, free joint, colliding geom)`` ids of the object, found as the hand
    description finds it (the body with a free joint, or the one named).

    Raises:
        ModelError: naming what the model has.
    """
    from reorient.model.hand_description import _Reader  # the one reader of model names

    return _Reader(model, source).find_object(object_body)


def describe_for_grasp(
    model: mujoco.MjModel,
    source: str,
    object_body: str | None = None,
    contacts: Sequence[str] | None = None,
    torque_limit: float | None = None,
) -> HandDescription:
    """The hand description a grasp is synthesized for.

    Contacts: ``contacts`` if given (a body named there stands for its fingertip); else the
    model's custom text or the geoms touching the object in its initial state (as
    :meth:`HandDescription.from_model` finds them); else, when none touches, the fingertip of
    every finger (:func:`reorient.model.hand_description.distal_fingertips`), with
    ``contacts_from = "distal"`` and each finger's :attr:`FingerDescription.fingertip_rule`
    saying how its geom was chosen.

    Raises:
        ModelError: as :meth:`HandDescription.from_model`.
    """
    if contacts:
        return HandDescription.from_model(model, source, object_body, contacts, torque_limit)
    try:
        return HandDescription.from_model(model, source, object_body, None, torque_limit)
    except ModelError as first:
        if "no geom touches the object" not in str(first):
            raise
    body = find_object(model, object_body, source)[0]
    choices = distal_fingertips(model, body, source)
    names = [_geom_name(model, c.geom_id) for c in choices]
    desc = HandDescription.from_model(model, source, object_body, names, torque_limit)
    fingers = tuple(
        replace(f, fingertip_rule=c.rule if c.decided else "")
        for f, c in zip(desc.fingers, choices, strict=True)
    )
    return replace(desc, fingers=fingers, contacts_from="distal")
