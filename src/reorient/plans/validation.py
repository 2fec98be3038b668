"""``reorient validate``: re-check a plan file against the model embedded in it.

Independent of how the plan was made: every quantity is recomputed from the file's samples
and the embedded MJCF through MuJoCo and the contact surfaces' own geometry; nothing of the
planner (its trajectory code, Montana's integration, its force solution, its clearance proof)
is called.

Frames: ``base`` (MuJoCo's world, the palm frame), ``object`` (the object body frame at its
centre of mass), ``geom`` (a finger's contact geom frame, ``geom_xmat`` / ``geom_xpos``).

The object's twist and acceleration are not taken from eq. (13) but differentiated from the
file's own poses (:func:`object_motion`): within each segment, in the chart
``theta_j = log(R_k^T R_j)`` centred at each sample k and for the positions, a least-squares
cubic in the local time is fitted to every sample of the segment and differentiated at t_k
(at ``theta = 0`` the body angular velocity is ``theta_dot`` and its derivative
``theta_ddot``, since the right Jacobian of SO(3) is ``I - skew(theta) / 2 + O(theta^2)``).
Eq. (13) moves the object with the cubic time law ``d(t) = 3 s^2 - 2 s^3`` about a fixed
axis, so in every such chart the samples lie on a cubic: the fit is exact up to rounding, its
residual is a check (any edited pose breaks it), and the derivatives' error is the residual
propagated through the fit (far below every force tolerance, see :data:`FIT_TOLERANCE`).

Every check, its tolerance and why (one table, :data:`reorient.connect.checks.VALIDATION`; the
report shows the same results, :mod:`reorient.media.report`):

* start / goal poses, segment ends at the subgoals: the planner copies these poses, so they
  agree to the rounding of a quaternion written with 17 digits: 1e-12 rad, m.
* the cubic fit's residual: rounding only (measured <= 4e-15 on the paper's and Allegro
  plans): 1e-12 rad, m; at rest at every subgoal (eq. (13): d'(0) = d'(dT) = 0): the fit's
  velocity at the segment ends, rounding propagated through the fit: 1e-10 m/s, rad/s.
* contact on the object and on the finger: each contact point's distance to the object
  geom's surface and to the finger geom's surface (closest point of the surface, its
  implicit equation); boxes (the paper's plates): the face plane and the face rectangle. The
  planner re-projects every contact geometrically to 1e-12 m (``NEWTON_TOLERANCE``), so 1e-9 m.
* tangency: MuJoCo's own distance between the two geoms (``mj_geomDistance``): |d| <= 1e-9 m
  for a plate on a sphere (exact there); MuJoCo's convex solver for curved pairs stops at its
  own tolerance (``opt.ccd_tolerance``, 1e-6 m), so 1e-6 m there. And the two surfaces'
  normals at the point are opposite: the angle between them <= 1e-6 rad (a contact point
  1e-9 m off a 12 mm tip tilts its normal by 1e-7 rad).
* rolling, velocity form: the material points of object and finger at the contact move
  together, ``|v_O + omega_O x (p - x_O) - J_p qd| <= 1e-8 m/s`` (the planner enforces
  eq. (6) to ``residual_tolerance`` = 1e-8 m/s; the fitted twist adds < 1e-12 m/s; measured
  <= 5e-15 m/s).
* rolling, arc lengths: over each sample interval the contact path's length on the object
  (object frame) and on the finger (geom frame) agree. Rolling makes the two paths' speeds
  equal at every instant (``R_O d/dt c_O = R_F d/dt c_F``), so their arc lengths are equal.
  Each length is integrated along the cubic in time through the interval's samples and its
  neighbours (the chord alone errs by ``L^3 kappa^2 / 24``, which differs between a curved
  and a flat surface: 1e-5 m on the paper's plans). What remains is that the file's joint
  path between two samples is the planner's RK4 step, known here only as well as the
  Hermite check bounds it (1e-3 rad); its image at the contact bounds the difference:
  ``|J_p| * 1e-3 rad + 1e-9 m`` per interval (|J_p| the spectral norm of the contact's
  point Jacobian; about 1e-4 m on the paper's hand; measured differences <= 1.5e-5 m there,
  2.5e-7 m on Allegro's). A sliding contact leaves the slip distance.
* spin about the contact normal: reported (rad/s), not bounded: eq. (5)'s rolling contact
  constrains the relative velocity only, and CONNECT plans no torsional torque.
* force balance (eq. 11) with the fitted twist and acceleration, friction cones, normal force
  margin: 1e-8 N, N m times ``max(1, largest |f|)``, the planner's acceptance of a force
  solution (the fit's contribution is below 1e-10); torques vs MuJoCo's ``mj_inverse``:
  1e-9 N m (two paths through one model: rounding);
  sample grid; q = integral of qd (cubic Hermite rule, 1e-3 rad, see
  :data:`HERMITE_TOLERANCE`); torque limits; joint ranges; collisions other than the contacts.
* joint accelerations, qdd = d^2 q / dt^2 (:func:`_acceleration_check`). The planner's qdd is
  the derivative of eq. (6)'s solution along its flow at each sample
  (:mod:`reorient.connect.dynamics`);
  it enters the Hermite rule above only as ``qdd_k - qdd_k+1``, so an offset cancels there,
  and the torques and their limits rest on it. Here the file's own joint path is
  differentiated instead, qdd itself unused: at every sample the quintic Hermite interpolant
  of (q, qd) at the sample and its two neighbours in the segment (the first or last three at
  a segment's end) twice differentiated (:func:`hermite_second_derivative_weights`). Its error
  is ``q^(6)(xi) w''(t_k) / 720``, ``w`` the squared node polynomial: ``h^4 |q^(6)| / 360`` at
  an interior sample with spacing h, ``h^4 |q^(6)| / 90`` at a segment's end. The planner
  refines its steps where qd changes fast (by more than ``max_qd_change`` = 0.5 rad/s over a
  step), which keeps this error about level in rad/s^2 across step sizes; it is largest on a
  coarse 0.1 s step that ends a segment while qdd climbs (2.5 -> 7 rad/s^2 over Allegro's
  last step) and where Allegro's null-space band sets in. Measured: <= 0.19 rad/s^2 on the
  paper's task (seeds 0-19 with both strategies, and the 136 plans of ``reach`` at 30, 45,
  60 deg on 32 axes), <= 0.47 rad/s^2 on 30 Allegro plans (30-60 deg). Tolerance 1 rad/s^2
  (:data:`ACCELERATION_TOLERANCE`): an offset of +2 rad/s^2 on one segment or +5 on all fails
  at every sample; one sample changed by more than 1 rad/s^2 plus its reference's own error
  (about 1e-3 rad/s^2 mid-segment; so 1.5 rad/s^2 anywhere measured) fails. What it leaves
  open is small for the torque verdict: ``||M_H|| * 1 rad/s^2`` <= 0.05 N m on the paper's hand
  (2.5 % of its smallest limit), 5e-4 N m on Allegro's (the check's detail gives it per plan).
* between samples (:func:`_between_checks`), on the curve the Hermite rule integrates and
  CONNECT checks between samples: the joints on the cubic Hermite interpolant of (q, qd) over
  each interval, the object on eq. (13) between its segment's end samples, restated here
  (``R_A exp(d(t) log(R_A^T R_B))``, ``x_A + d(t) (x_B - x_A)``, ``d`` the cubic time law;
  the fit check confirms the samples lie on it). Joint ranges: the cubic's exact extrema
  over each interval, at its ends or the roots of its derivative (a quadratic)
  (:func:`joint_path_extrema`); tolerance 0 as at the samples. Collisions: conservative
  advancement, a proof of its own (:mod:`reorient.connect.clearance`, CONNECT's, is not used). Every
  point of geom g moves at most at ``v_g = sum_j L_jg max|qd_j| (+ |v_O| + |omega_O| r_g on
  the object)`` within an interval, with configuration-independent levers ``L_jg`` bounded
  along the kinematic chain (:func:`geom_speed_levers`, tested against MuJoCo's point
  Jacobians) and ``max|qd_j|`` the interpolant's exact largest speed
  (:func:`joint_speed_bound`); so a checked pair at distance d stays farther apart than
  :data:`CLEARANCE` = 1e-6 m (MuJoCo's convex solver tolerance) for ``(d - CLEARANCE) / (v_1 +
  v_2)``, when it is measured again (``mj_geomDistance``; the bounding spheres where they
  clear it). The check's value is CLEARANCE minus the smallest distance measured: at least
  0.26 mm on the paper's task (seeds 0-19), 7.5 um on the reach plans (two links grazing),
  12 um on Allegro's. A touching pair is approached by ever shorter steps that never reach
  it: every :data:`PROBE_EVERY` sub-samples of an interval the nearest pair is scanned for a
  penetration, and :data:`MAX_SUBSAMPLES` in one interval fail as unresolved. A pair without
  a motion bound (a moving geom without a bounding radius; none on the paper's or Allegro's
  hands) is sampled at :data:`UNBOUNDED_SUBSAMPLES` per interval instead: not proven.
  Cost: a few hundred sub-samples on a plan of the paper's task, a few thousand on a long
  Allegro plan; with the qdd check 0.04-0.16 s and 0.01-0.5 s of CPU (docs/validate.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.connect.checks import (
    VALIDATION,
    VALIDATION_CLEARANCE,
    VALIDATION_EXACT_TANGENCY,
    ValidationCheck,
    validation_check,
)
from reorient.errors import PlanFileError, ReorientError
from reorient.model.hand_description import geom_label
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import PlanFile

FloatArray = NDArray[np.float64]


#: The rows of :data:`reorient.connect.checks.VALIDATION`: every check of ``reorient validate``, in
#: the order printed (names and tolerances live there; their derivation is above).
CHECKS: tuple[ValidationCheck, ...] = VALIDATION
_SPEC = {s.key: s for s in CHECKS}

POSE_TOLERANCE = validation_check("start_pose").tolerance
FIT_TOLERANCE = validation_check("trajectory_fit").tolerance
REST_TOLERANCE = validation_check("rest").tolerance
SURFACE_TOLERANCE = validation_check("on_object").tolerance
#: MuJoCo's geom distance of a touching pair with an exact distance (plate on a sphere) [m].
TANGENCY_TOLERANCE = VALIDATION_EXACT_TANGENCY
#: ... and for pairs MuJoCo solves iteratively: its convex solver's default tolerance
#: (``opt.ccd_tolerance``) [m]; measured <= 4e-11 m on Allegro's capsules and ellipsoid.
CCD_TANGENCY_TOLERANCE = validation_check("tangency").tolerance
NORMAL_TOLERANCE = validation_check("normals").tolerance
ROLLING_TOLERANCE = validation_check("rolling").tolerance
#: Arc length on the object minus on the finger over one sample interval: the joint path
#: between samples is known to the Hermite check's accuracy [rad]; its image at the contact
#: (times ``|J_p|`` [m/rad]) bounds the difference.
ARC_TOLERANCE = validation_check("arc_length").tolerance
#: Force balance and friction cones: the planner accepts a force solution whose wrench
#: residual and cone violation are within 1e-8 (N, N m), relative above 1 N
#: (``contact_forces.VERIFY_ATOL``); the limit is scaled by ``max(1, largest |f|)``. The fitted
#: twist adds < 1e-10 N. Measured <= 9e-15 N on the paper's and Allegro's plans.
BALANCE_TOLERANCE = validation_check("balance").tolerance
CONE_TOLERANCE = validation_check("cone").tolerance
#: The file's torques against MuJoCo's ``mj_inverse``: two paths through the same model, so
#: rounding only (measured <= 5e-16 N m) [N m].
TORQUE_TOLERANCE = validation_check("torque_err").tolerance
#: q = integral of qd between samples: the cubic Hermite rule errs by h^5 |q^(5)| / 720 plus
#: the planner's drift corrections (about 1e-8 rad per step); at the planner's 0.1 s samples
#: we measured up to 3e-4 rad on found plans. 1e-3 rad still exposes an edited joint angle or
#: velocity of a few milliradians.
HERMITE_TOLERANCE = validation_check("hermite").tolerance
#: qdd against the second derivative of the Hermite interpolant of (q, qd) [rad/s^2]
#: (module docstring).
ACCELERATION_TOLERANCE = validation_check("qdd").tolerance
#: Every checked geom pair must stay farther apart than this between samples [m]: MuJoCo's
#: convex solver's tolerance (``opt.ccd_tolerance``), so that its distance's error cannot
#: turn a touching pair into a clear one.
CLEARANCE = VALIDATION_CLEARANCE
#: The between-sample collision check measures MuJoCo's distance of every pair nearer than
#: this [m] (to report the smallest distance; farther pairs are cleared by bounds).
REPORT_REACH = 0.01
#: Most sub-samples of one sample interval in the between-sample collision check (a pair
#: grazing at 7 um needed 2800 on a reach plan); beyond, the check fails as unresolved.
MAX_SUBSAMPLES = 20000
#: Every this many sub-samples of an interval, the nearest pair is scanned for a penetration.
PROBE_EVERY = 256
#: Sub-samples per interval of a pair without a motion bound (a geom without a bounding
#: radius on a moving body; none on the paper's or Allegro's hands): sampled, not proven.
UNBOUNDED_SUBSAMPLES = 64
#: Sub-samples of the scan for a penetration (:func:`_scan`).
SCAN_POINTS = 65


@dataclass(frozen=True)
class CheckResult:
    """One validity check: its worst value over the samples and whether it passed.

    Attributes:
        name: the check's name (:attr:`reorient.connect.checks.ValidationCheck.name`).
        worst: the worst value found, in ``unit`` (NaN when not computable).
        limit: the largest allowed value.
        unit: unit of ``worst``.
        passed: whether ``worst <= limit``.
        detail: where the worst value is (sample time, contact).
        key: the check's key (:attr:`reorient.connect.checks.ValidationCheck.key`).
        description: what is measured.
    """

    name: str
    worst: float
    limit: float
    unit: str
    passed: bool
    detail: str = ""
    key: str = ""
    description: str = ""


def _result(key: str, worst: float, detail: str = "", limit: float | None = None,
            **fields: str) -> CheckResult:
    spec = _SPEC[key]
    bound = spec.tolerance if limit is None else limit
    passed = bool(np.isfinite(worst) and worst <= bound)
    name = spec.name.format(**fields) if fields else spec.name
    return CheckResult(name, float(worst), float(bound), spec.unit, passed, detail,
                       spec.key, spec.how)


# ============================================================================ object motion
@dataclass(frozen=True)
class ObjectMotion:
    """The object's motion differentiated from the file's poses (:func:`object_motion`).

    Attributes:
        twist: shape (N, 6), ``(v [m/s], omega [rad/s])`` in the base frame.
        acceleration: shape (N, 6), ``(a [m/s^2], alpha [rad/s^2])`` in the base frame.
        residual: shape (N,), the largest residual of the fits centred at each sample
            [rad, m].
    """

    twist: FloatArray
    acceleration: FloatArray
    residual: FloatArray


def segment_rows(segment: NDArray[np.int64]) -> list[NDArray[np.intp]]:
    """Sample indices of each segment, in order of the segments."""
    return [np.flatnonzero(segment == s) for s in np.unique(segment)]


def object_motion(
    t_local: FloatArray, R_base_object: FloatArray, p_base_object: FloatArray,
    segment: NDArray[np.int64], duration: float,
) -> ObjectMotion:
    """Twist and acceleration of the object from its sampled poses (see the module docstring).

    Args:
        t_local: shape (N,), time since the segment's start [s].
        R_base_object: shape (N, 3, 3); p_base_object: shape (N, 3) [m].
        segment: shape (N,), each sample's segment index.
        duration: dT, the segment time [s] (scales the fit's time variable).

    Returns:
        The base-frame twist and acceleration at every sample and the fits' residuals.
    """
    n = t_local.size
    twist = np.zeros((n, 6))
    accel = np.zeros((n, 6))
    residual = np.zeros(n)
    for rows in segment_rows(segment):
        tau = t_local[rows] / duration
        degree = min(3, rows.size - 1)
        A = np.vander(tau, degree + 1, increasing=True)
        P = np.linalg.pinv(A)  # (degree + 1, n_s): coefficients from samples
        x = p_base_object[rows]
        cx = P @ x
        residual_x = float(np.max(np.abs(A @ cx - x)))
        for j, k in enumerate(rows):
            powers = np.arange(degree + 1)
            d1 = np.where(powers >= 1, powers * tau[j] ** np.maximum(powers - 1, 0), 0.0)
            d2 = np.where(powers >= 2, powers * (powers - 1) * tau[j] ** np.maximum(powers - 2, 0),
                          0.0)  # fmt: skip
            R_k = R_base_object[k]
            theta = np.array([so3.log_map(R_k.T @ R_base_object[i]) for i in rows])
            c = P @ theta
            residual[k] = max(residual_x, float(np.max(np.abs(A @ c - theta))))
            twist[k, 0:3] = d1 @ cx / duration
            accel[k, 0:3] = d2 @ cx / duration**2
            twist[k, 3:6] = R_k @ (d1 @ c) / duration
            accel[k, 3:6] = R_k @ (d2 @ c) / duration**2
    return ObjectMotion(twist, accel, residual)


# ============================================================================ entry point
def _local_time(plan: PlanFile) -> FloatArray:
    dT = float(plan.task["segment_time"])
    return np.asarray(plan.t - plan.segment * dT, dtype=np.float64)


def validate_plan_file(plan: PlanFile) -> list[CheckResult]:
    """Run every check of :data:`CHECKS` on a successful plan file, in that order.

    Raises:
        PlanFileError: the plan has no trajectory (an unsuccessful search) or its model
            cannot be loaded.
    """
    if not plan.success or plan.n_samples == 0:
        raise PlanFileError("the plan file holds no trajectory (the search was unsuccessful)")
    try:
        hand = plan.hand()
    except ReorientError as exc:
        raise PlanFileError(f"the plan's embedded model cannot be loaded: {exc}") from None
    if list(hand.joint_names) != list(plan.model["hand_joints"]):
        raise PlanFileError("the plan's hand_joints do not match its embedded model")
    n_segments = len(plan.data["subgoals"]) - 1
    if int(plan.segment.max()) + 1 != n_segments:
        raise PlanFileError(
            f"the trajectory has {int(plan.segment.max()) + 1} segments "
            f"but the chain of subgoals has {n_segments}"
        )
    R = np.array([so3.quat_to_matrix(q) for q in plan.object_quat]).reshape(-1, 3, 3)
    motion = object_motion(_local_time(plan), R, plan.object_pos, plan.segment,
                           float(plan.task["segment_time"]))  # fmt: skip
    results = {r.key: r for r in _pose_checks(plan, R, motion)}
    results.update((r.key, r) for r in _time_checks(plan))
    results.update((r.key, r) for r in _sample_checks(plan, hand, R, motion))
    results["qdd"] = _acceleration_check(plan, hand, R)
    results.update((r.key, r) for r in _between_checks(plan, hand, R))
    return [results[spec.key] for spec in CHECKS]


def _pose_error(R_a: FloatArray, x_a: FloatArray, R_b: FloatArray, x_b: FloatArray) -> float:
    return max(so3.geodesic_angle(R_a, R_b), float(np.max(np.abs(x_a - x_b))))


def _pose_checks(plan: PlanFile, R: FloatArray, motion: ObjectMotion) -> list[CheckResult]:
    task = plan.task
    start = max(
        _pose_error(R[0], plan.object_pos[0], np.asarray(task["R_init"]),
                    np.asarray(task["x_init"])),
        float(np.max(np.abs(plan.q[0] - np.asarray(task["q_init"])))),
    )  # fmt: skip
    goal = _pose_error(R[-1], plan.object_pos[-1], np.asarray(task["R_goal"]),
                       np.asarray(task["x_goal"]))  # fmt: skip
    chain = plan.data["subgoals"]
    ends, where_ends = 0.0, ""
    rest, where_rest = 0.0, ""
    for s, rows in enumerate(segment_rows(plan.segment)):
        for k, node in ((rows[0], chain[s]), (rows[-1], chain[s + 1])):
            error = _pose_error(R[k], plan.object_pos[k], np.asarray(node["R"]),
                                np.asarray(node["x"]))  # fmt: skip
            if error > ends:
                ends, where_ends = error, f"segment {s}, t = {plan.t[k]:.3f} s"
            speed = float(np.max(np.abs(motion.twist[k])))
            if speed > rest:
                rest, where_rest = speed, f"segment {s}, t = {plan.t[k]:.3f} s"
    k_fit = int(np.argmax(motion.residual))
    return [
        _result("start_pose", start),
        _result("goal_pose", goal),
        _result("subgoals", ends, where_ends),
        _result("trajectory_fit", float(motion.residual[k_fit]), f"t = {plan.t[k_fit]:.3f} s"),
        _result("rest", rest, where_rest),
    ]


def _time_checks(plan: PlanFile) -> list[CheckResult]:
    """The samples' times and the joint trajectory between them.

    * Regular grid: within each segment the local times must increase strictly, start at 0,
      end at dT and contain every multiple of the regular step dT / N (N from the file's
      ``integration_steps``, else the median spacing; refined steps add samples between
      them). A dropped sample leaves a hole.
    * q is the integral of qd: over every interval, the cubic Hermite rule
      ``q1 - q0 = h (qd0 + qd1) / 2 + h^2 (qdd0 - qdd1) / 12`` holds to ``HERMITE_TOLERANCE``
      (its own error is h^5 q^(5) / 720, up to ~3e-4 rad at the planner's 0.1 s samples).
    """
    dT = float(plan.task["segment_time"])
    grid_error = 0.0
    where = ""
    spacing = np.diff(plan.t)[plan.segment[1:] == plan.segment[:-1]]
    base = float(np.median(spacing)) if spacing.size else dT
    steps = plan.task.get("integration_steps")
    n_regular = int(steps) if isinstance(steps, int) and steps >= 1 else max(1, round(dT / base))
    for seg in np.unique(plan.segment):
        local = plan.t[plan.segment == seg] - seg * dT
        error = max(abs(float(local[0])), abs(float(local[-1]) - dT))
        if local.size > 1 and float(np.min(np.diff(local))) <= 0.0:
            error = max(error, dT)
        missing = [k for k in range(n_regular + 1)
                   if np.min(np.abs(local - k * dT / n_regular)) > 1e-9]  # fmt: skip
        if missing:
            error = max(error, dT / n_regular)
        if error > grid_error:
            grid_error = error
            where = f"segment {int(seg)}" + (f", no sample at {missing[0] * dT / n_regular:.3f} s"
                                             if missing else "")  # fmt: skip
    hermite = 0.0
    where_h = ""
    for k in range(plan.n_samples - 1):
        if plan.segment[k] != plan.segment[k + 1]:
            continue
        h = float(plan.t[k + 1] - plan.t[k])
        r = plan.q[k + 1] - plan.q[k] - 0.5 * h * (plan.qd[k] + plan.qd[k + 1])
        r -= h * h / 12.0 * (plan.qdd[k] - plan.qdd[k + 1])
        value = float(np.max(np.abs(r)))
        if value > hermite:
            hermite, where_h = value, f"t = {plan.t[k]:.3f} s"
    return [_result("grid", grid_error, where), _result("hermite", hermite, where_h)]


def hermite_second_derivative_weights(tau: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Weights of the second derivative at 0 of the Hermite interpolant through given nodes.

    The polynomial P of degree ``2 m - 1`` with ``P(tau_i) = q_i`` and ``P'(tau_i) = qd_i``
    at the ``m`` distinct nodes ``tau`` has ``P''(0) = w_q @ q + w_qd @ qd``. Its error is
    ``q''(0) - P''(0) = q^(2m)(xi) w''(0) / (2m)!`` for some xi in the nodes' span, with
    ``w(t) = prod_i (t - tau_i)^2``; at a node (0 among ``tau``) ``w''(0) = 2 prod_{tau_i !=
    0} tau_i^2``.

    Args:
        tau: shape (m,), distinct node times relative to the evaluation point [s].

    Returns:
        ``(w_q [1/s^2], w_qd [1/s])``, each shape (m,).
    """
    tau = np.asarray(tau, dtype=np.float64)
    m = tau.size
    span = float(np.max(np.abs(tau))) or 1.0
    u = tau / span  # well-conditioned powers on [-1, 1]
    powers = np.arange(2 * m)
    A = np.empty((2 * m, 2 * m))
    A[:m] = u[:, None] ** powers
    A[m:] = powers * u[:, None] ** np.maximum(powers - 1, 0)
    rhs = np.zeros(2 * m)
    rhs[2] = 2.0
    w = np.linalg.solve(A.T, rhs)
    return np.asarray(w[:m] / span**2, dtype=np.float64), np.asarray(w[m:] / span,
                                                                    dtype=np.float64)


def _acceleration_check(plan: PlanFile, hand: HandModel, R_all: FloatArray) -> CheckResult:
    """The joint accelerations against the joint path: qdd = d^2/dt^2 of (q, qd).

    At every sample k, the quintic Hermite interpolant of (q, qd) at three consecutive
    samples of its segment (k and its neighbours; the first or last three at a segment's
    ends) differentiated twice at t_k (:func:`hermite_second_derivative_weights`): qdd
    itself is not used, so no edit of qdd can move its own reference (see the module
    docstring for the bound). The detail gives what the tolerance means for the torques:
    ``||M_H|| * tolerance`` [N m] at the worst sample.
    """
    worst, where, k_worst = 0.0, "", 0
    names = plan.model["hand_joints"]
    for rows in segment_rows(plan.segment):
        n = rows.size
        if n < 2:
            continue
        m = min(3, n)
        for j, k in enumerate(rows):
            stencil = rows[min(max(0, j - 1), n - m): min(max(0, j - 1), n - m) + m]
            w_q, w_qd = hermite_second_derivative_weights(plan.t[stencil] - plan.t[k])
            error = np.abs(w_q @ plan.q[stencil] + w_qd @ plan.qd[stencil] - plan.qdd[k])
            a = int(np.argmax(error))
            if error[a] > worst:
                worst, where = float(error[a]), f"t = {plan.t[k]:.3f} s, joint {names[a]}"
                k_worst = int(k)
    hand.set_state(plan.q[k_worst], R_all[k_worst], plan.object_pos[k_worst])
    effect = float(np.linalg.norm(hand.hand_mass_matrix(), 2)) * ACCELERATION_TOLERANCE
    return _result("qdd", worst, f"{where}; the tolerance moves a torque by <= {effect:.2g} N m")


# ============================================================================ between samples
def hermite_path(
    q0: FloatArray, qd0: FloatArray, q1: FloatArray, qd1: FloatArray, h: float, s: float
) -> FloatArray:
    """The cubic Hermite interpolant of (q0, qd0) at s = 0 and (q1, qd1) at s = 1.

    Args:
        q0, q1: shape (n,), the values at the interval's ends; qd0, qd1: their rates [1/s].
        h: the interval's length [s]; s: the fraction of it, in [0, 1].

    Returns:
        shape (n,), the interpolant at time ``s h`` after the interval's start.
    """
    s2, s3 = s * s, s * s * s
    return ((2.0 * s3 - 3.0 * s2 + 1.0) * q0 + (s3 - 2.0 * s2 + s) * h * qd0
            + (3.0 * s2 - 2.0 * s3) * q1 + (s3 - s2) * h * qd1)  # fmt: skip


def _hermite_stationary(
    q0: FloatArray, qd0: FloatArray, q1: FloatArray, qd1: FloatArray, h: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The interpolant's power coefficients and the roots of its derivative.

    ``P(s) = q0 + h qd0 s + c2 s^2 + c3 s^3`` with ``c2 = 3 dq - h (2 qd0 + qd1)``, ``c3 =
    -2 dq + h (qd0 + qd1)``; ``P'(s) = h qd0 + 2 c2 s + 3 c3 s^2``. Arrays of one shape.

    Returns:
        ``(c2, c3, roots)``, roots shape (2,) + the inputs' shape (NaN where there is none).
    """
    dq = q1 - q0
    c2 = 3.0 * dq - h * (2.0 * qd0 + qd1)
    c3 = -2.0 * dq + h * (qd0 + qd1)
    a, b, c = 3.0 * c3, 2.0 * c2, h * qd0
    disc = b * b - 4.0 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        root = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
        # The numerically stable pair: q = -(b + sign(b) root) / 2, roots q / a and c / q.
        half = -0.5 * (b + np.copysign(root, b))
        r1 = np.where(np.abs(a) > 0.0, half / a, np.nan)
        r2 = np.where(half != 0.0, c / half, np.nan)
        linear = np.abs(a) <= 1e-300
        r1 = np.where(linear, np.where(np.abs(b) > 0.0, -c / b, np.nan), r1)
        r2 = np.where(linear, np.nan, r2)
    return c2, c3, np.stack((r1, r2))


def joint_path_extrema(
    q0: FloatArray, qd0: FloatArray, q1: FloatArray, qd1: FloatArray, h: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Exact least and largest values of the cubic Hermite interpolant over each interval.

    The extrema of a cubic on [0, 1] are at the ends or at the roots of its derivative
    (a quadratic) inside; broadcastable arrays (h in [s]).

    Returns:
        ``(smallest, s of it, largest, s of it)``, with s the fraction of the interval.
    """
    c2, c3, roots = _hermite_stationary(q0, qd0, q1, qd1, h)
    s = np.concatenate((np.zeros((1,) + roots.shape[1:]), np.ones((1,) + roots.shape[1:]),
                        roots))  # fmt: skip
    inside = np.isfinite(s) & (s >= 0.0) & (s <= 1.0)
    s = np.where(inside, s, 0.0)
    value = q0 + h * qd0 * s + c2 * s * s + c3 * s * s * s
    value[0], value[1] = q0, q1  # the samples themselves, not re-rounded
    low = np.where(inside, value, np.inf)
    high = np.where(inside, value, -np.inf)
    i_lo, i_hi = np.argmin(low, axis=0), np.argmax(high, axis=0)
    take = np.take_along_axis
    return (take(low, i_lo[None], 0)[0], take(s, i_lo[None], 0)[0],
            take(high, i_hi[None], 0)[0], take(s, i_hi[None], 0)[0])  # fmt: skip


def joint_speed_bound(
    q0: FloatArray, qd0: FloatArray, q1: FloatArray, qd1: FloatArray, h: float
) -> FloatArray:
    """The largest |d/dt| of the cubic Hermite interpolant over the interval [rad/s], exact.

    Its derivative is a quadratic in s: the largest magnitude is at an end (|qd0|, |qd1|) or
    at the vertex ``s = -c2 / (3 c3)`` inside.
    """
    c2, c3, _ = _hermite_stationary(q0, qd0, q1, qd1, np.full_like(q0, h))
    best = np.maximum(np.abs(qd0), np.abs(qd1))
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(c3 != 0.0, -c2 / (3.0 * c3), -1.0)
    inside = (s > 0.0) & (s < 1.0)
    vertex = np.abs(h * qd0 + 2.0 * c2 * s + 3.0 * c3 * s * s) / h
    return np.where(inside, np.maximum(best, vertex), best)


def geom_speed_levers(
    model: mujoco.MjModel, joint_ids: list[int], object_body: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Configuration-independent bounds on how fast any point of each geom can move.

    A hinge j turning at ``qd_j`` moves a point p at ``|qd_j| dist(p, axis_j) <= |qd_j| |p -
    anchor_j|``; a slide joint at ``|qd_j|``. ``|p - anchor_j|`` is bounded along the chain
    from the geom up to the joint's body by the triangle inequality: the geom's offset and
    bounding radius (``geom_pos``, ``geom_rbound``), every body offset (``body_pos``) and,
    for the joints of the bodies in between, how far each moves its body's origin (a hinge or
    ball by twice its anchor offset, a limited slide by its range, else unbounded), then the
    joint's own anchor offset (``jnt_pos``). The object's geoms move with its free joint at
    ``|v_O| + |omega_O| r`` with ``r`` their points' largest distance from its origin.

    Args:
        model: the compiled model; joint_ids: the hand joints' ids, in the plan's order;
        object_body: the object's body id.

    Returns:
        ``(levers (ngeom, n_joints) [m/rad, or 1 for a slide], on_object (ngeom,) 0/1,
        radius (ngeom,) [m])``; ``inf`` where no bound exists (a geom without a bounding
        radius on a moving body, an unlimited slide or free joint between).
    """
    J = mujoco.mjtJoint
    column = {j: c for c, j in enumerate(joint_ids)}
    levers = np.zeros((model.ngeom, len(joint_ids)))
    on_object = np.zeros(model.ngeom)
    radius = np.zeros(model.ngeom)

    def moves_origin(j: int) -> float:
        kind = int(model.jnt_type[j])
        if kind in (J.mjJNT_HINGE, J.mjJNT_BALL):
            return 2.0 * float(np.linalg.norm(model.jnt_pos[j]))
        if kind == J.mjJNT_SLIDE and model.jnt_limited[j]:
            return float(np.max(np.abs(model.jnt_range[j])))
        return math.inf

    for g in range(model.ngeom):
        bound = float(model.geom_rbound[g])
        extent = float(np.linalg.norm(model.geom_pos[g])) + (bound if bound > 0.0 else math.inf)
        b = int(model.geom_bodyid[g])
        while b > 0:
            joints = range(int(model.body_jntadr[b]),
                           int(model.body_jntadr[b]) + int(model.body_jntnum[b]))  # fmt: skip
            for j in joints:
                if j in column:
                    slide = int(model.jnt_type[j]) == J.mjJNT_SLIDE
                    levers[g, column[j]] = 1.0 if slide else (
                        float(np.linalg.norm(model.jnt_pos[j])) + extent)
            if b == object_body:
                on_object[g], radius[g] = 1.0, extent
            extent += float(np.linalg.norm(model.body_pos[b])) + sum(moves_origin(j)
                                                                      for j in joints)
            b = int(model.body_parentid[b])
    return levers, on_object, radius


@dataclass(frozen=True)
class _SegmentPath:
    """The object's motion of one segment between its end samples, eq. (13) restated.

    ``R(tau) = R_A exp(d(tau) rotvec)``, ``x(tau) = x_A + d(tau) (x_B - x_A)`` with
    ``rotvec = log(R_A^T R_B)`` (object frame) and the cubic time law ``d``
    (:func:`_time_law`); tau the time since the segment's start [s].
    """

    R_A: FloatArray
    x_A: FloatArray
    rotvec: FloatArray
    dx: FloatArray
    duration: float

    @classmethod
    def between(cls, R_A: FloatArray, x_A: FloatArray, R_B: FloatArray, x_B: FloatArray,
                duration: float) -> _SegmentPath:  # fmt: skip
        return cls(R_A, x_A, so3.log_map(R_A.T @ R_B), x_B - x_A, duration)

    def pose(self, tau: float) -> tuple[FloatArray, FloatArray]:
        """(R_base_object (3, 3), p_base_object (3,) [m]) at tau [s]."""
        d = _time_law(tau, self.duration)
        return self.R_A @ so3.exp_map(d * self.rotvec), self.x_A + d * self.dx

    def speed_bounds(self, tau_a: float, tau_b: float) -> tuple[float, float]:
        """The largest ``|v_O|`` [m/s] and ``|omega_O|`` [rad/s] over [tau_a, tau_b]."""
        rate = _time_law_rate_bound(tau_a, tau_b, self.duration)
        return rate * float(np.linalg.norm(self.dx)), rate * float(np.linalg.norm(self.rotvec))


def _time_law(tau: float, duration: float) -> float:
    """d(tau) = 3 s^2 - 2 s^3 with s = tau / dT clipped to [0, 1] (eq. (13))."""
    s = min(max(tau / duration, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


def _time_law_rate_bound(tau_a: float, tau_b: float, duration: float) -> float:
    """The largest d'(tau) = 6 s (1 - s) / dT over [tau_a, tau_b] [1/s] (a parabola)."""
    s = min(max(0.5, tau_a / duration), tau_b / duration)
    s = min(max(s, 0.0), 1.0)
    return 6.0 * s * (1.0 - s) / duration


@dataclass
class _Clearance:
    """The between-sample collision check's running worst (:func:`_between_checks`)."""

    shortfall: float = -math.inf  # CLEARANCE - the smallest distance (or bound) found [m]
    where: str = ""
    substeps: int = 0


def _between_checks(plan: PlanFile, hand: HandModel, R_all: FloatArray) -> list[CheckResult]:
    """Joint ranges and collisions between consecutive samples (module docstring).

    The joints follow the cubic Hermite interpolant of (q, qd) over each interval, the
    object eq. (13) between its segment's end samples. Joint ranges: the interpolant's exact
    extrema (:func:`joint_path_extrema`). Collisions: conservative advancement of every
    checked geom pair (:func:`_advance_pairs`).
    """
    lo, hi = hand.joint_range[:, 0], hand.joint_range[:, 1]
    dT = float(plan.task["segment_time"])
    t_local = _local_time(plan)
    m = hand.model
    joint_ids = [int(j.joint_id) for j in hand.description.joints]
    levers, on_object, radius = geom_speed_levers(m, joint_ids, hand.object_body_id)
    label = {geom_label(m, g): g for g in range(m.ngeom)}
    pairs = np.array([(label[a], label[b]) for a, b in hand.checked_geom_pairs],
                     dtype=np.intp).reshape(-1, 2)  # fmt: skip
    excess, where_joint = -math.inf, ""
    clearance = _Clearance()
    for rows in segment_rows(plan.segment):
        if rows.size < 2:
            continue
        A, B = int(rows[0]), int(rows[-1])
        path = _SegmentPath.between(R_all[A], plan.object_pos[A], R_all[B], plan.object_pos[B],
                                    dT)  # fmt: skip
        a_rows, b_rows = rows[:-1], rows[1:]
        h = (plan.t[b_rows] - plan.t[a_rows])[:, None]
        q0, q1, qd0, qd1 = plan.q[a_rows], plan.q[b_rows], plan.qd[a_rows], plan.qd[b_rows]
        low, s_low, high, s_high = joint_path_extrema(q0, qd0, q1, qd1, h)
        for value, s, end in ((lo - low, s_low, "lower"), (high - hi, s_high, "upper")):
            r, c = np.unravel_index(int(np.argmax(value)), value.shape)
            if value[r, c] > excess:
                excess = float(value[r, c])
                t = float(plan.t[a_rows[r]] + s[r, c] * h[r, 0])
                where_joint = f"t = {t:.4f} s, joint {hand.joint_names[c]}, {end} end"
        for i in range(rows.size - 1):
            a, b = int(a_rows[i]), int(b_rows[i])
            if not h[i, 0] > 0.0:
                continue
            qd_max = joint_speed_bound(q0[i], qd0[i], q1[i], qd1[i], float(h[i, 0]))
            v_O, omega_O = path.speed_bounds(float(t_local[a]), float(t_local[b]))
            with np.errstate(invalid="ignore"):
                moved = np.where((levers == 0.0) | (qd_max == 0.0), 0.0, levers * qd_max)
            speed = moved.sum(axis=1) + np.where(on_object > 0.0, v_O + omega_O * radius, 0.0)
            _advance_pairs(plan, hand, pairs, speed, a, b, path, t_local, clearance)
    where_clear = clearance.where + f"; {clearance.substeps} sub-samples"
    collision = _result("collision_between", clearance.shortfall, where_clear,
                        clearance=f"{CLEARANCE:.0e}")  # fmt: skip
    if clearance.shortfall == -math.inf:  # no pair moves: the samples' check is the check
        collision = replace(collision, passed=True, detail="no pair moves between samples")
    return [_result("joint_between", excess, where_joint), collision]


def _advance_pairs(
    plan: PlanFile, hand: HandModel, pairs: NDArray[np.intp], speed: FloatArray, a: int,
    b: int, path: _SegmentPath, t_local: FloatArray, clearance: _Clearance,
) -> None:  # fmt: skip
    """Conservative advancement of every checked pair over the interval from sample a to b.

    A pair at distance d whose points approach at most at ``V = speed[g1] + speed[g2]``
    stays farther than :data:`CLEARANCE` for ``(d - CLEARANCE) / V`` more seconds; the next
    sub-sample of that pair is then. Each sub-sample sets the interpolated state (Hermite
    joints, eq. (13) object) and takes the bounding spheres' distance (``|x_1 - x_2| -
    rbound_1 - rbound_2``, a lower bound) for every pair due, MuJoCo's ``mj_geomDistance``
    only where that does not already clear the pair for the rest of the interval. A pair at
    or below :data:`CLEARANCE` fails the check; so does an interval that needs more than
    :data:`MAX_SUBSAMPLES` sub-samples. ``speed`` (ngeom,): each geom's speed bound over the
    interval [m/s]; ``a``, ``b``: the interval's sample rows.
    """
    m, d = hand.model, hand.data
    g1, g2 = pairs[:, 0], pairs[:, 1]
    rbound = m.geom_rbound
    spheres = (rbound[g1] > 0.0) & (rbound[g2] > 0.0)
    V = speed[g1] + speed[g2]
    t_a, t_b = float(plan.t[a]), float(plan.t[b])
    h = t_b - t_a
    due_at = np.where(V > 0.0, t_a, math.inf)  # pairs fixed relative to each other: at samples
    last = np.full(pairs.shape[0], math.inf)  # each pair's last distance [m]

    def set_state(t: float) -> None:
        q = hermite_path(plan.q[a], plan.qd[a], plan.q[b], plan.qd[b], h, (t - t_a) / h)
        hand.set_state(q, *path.pose(float(t_local[a]) + (t - t_a)))

    steps = 0
    while True:
        t = float(np.min(due_at)) if due_at.size else math.inf
        if not t < t_b:
            break
        steps += 1
        if steps % PROBE_EVERY == 0 or steps > MAX_SUBSAMPLES:
            # Slow progress: a pair approaches the clearance. If it reaches it, a scan of the
            # rest of the interval shows the penetration; if not, advancement goes on.
            near = int(np.argmin(last))
            closest, when = _scan(hand, pairs[near], t, t_b, set_state)
            if closest <= CLEARANCE or steps > MAX_SUBSAMPLES:
                names = hand.checked_geom_pairs[near]
                clearance.shortfall = CLEARANCE - closest if closest <= CLEARANCE else math.inf
                clearance.where = (f"t = {when:.4f} s, {names[0]} - {names[1]} at "
                                   f"{closest:.3g} m (scanned after {steps - 1} sub-samples)")
                break
        set_state(t)
        due = np.flatnonzero(due_at <= t)
        xpos = d.geom_xpos
        rest = V[due] * (t_b - t)
        with np.errstate(invalid="ignore"):
            gap = (np.linalg.norm(xpos[g1[due]] - xpos[g2[due]], axis=1)
                   - rbound[g1[due]] - rbound[g2[due]])  # fmt: skip
        distance = np.where(spheres[due], gap, -math.inf)
        reach = np.maximum(CLEARANCE + rest + 1e-9, REPORT_REACH)
        for k in np.flatnonzero(~(distance > reach)):
            p = int(due[k])
            # MuJoCo returns its distmax for a pair farther apart (then a lower bound).
            distance[k] = mujoco.mj_geomDistance(m, d, int(g1[p]), int(g2[p]), float(reach[k]),
                                                 None)  # fmt: skip
        last[due] = distance
        near = int(np.argmin(distance))
        if CLEARANCE - distance[near] > clearance.shortfall:
            clearance.shortfall = float(CLEARANCE - distance[near])
            names = hand.checked_geom_pairs[int(due[near])]
            far = " (or farther)" if distance[near] >= reach[near] else ""
            clearance.where = f"t = {t:.4f} s, {names[0]} - {names[1]}{far}"
        # Pairs at or below the clearance fail the check and are not followed further.
        with np.errstate(invalid="ignore"):
            step = np.where(V[due] < math.inf, (distance - CLEARANCE) / V[due],
                            h / UNBOUNDED_SUBSAMPLES)  # fmt: skip
        after = t + step
        due_at[due] = np.where((distance > CLEARANCE) & (after < t_b), after, math.inf)
    clearance.substeps += steps


def _scan(
    hand: HandModel, pair: NDArray[np.intp], t: float, t_b: float,
    set_state: Callable[[float], None],
) -> tuple[float, float]:  # fmt: skip
    """The smallest distance [m] of one pair at :data:`SCAN_POINTS` sub-samples over [t, t_b]
    and its time [s]: finds the penetration of a pair the advancement approaches ever more
    slowly (it never reaches a touching pair)."""
    m, d = hand.model, hand.data
    closest, when = math.inf, t
    for tau in np.linspace(t, t_b, SCAN_POINTS):
        set_state(float(tau))
        value = float(mujoco.mj_geomDistance(m, d, int(pair[0]), int(pair[1]), REPORT_REACH,
                                             None))  # fmt: skip
        if value < closest:
            closest, when = value, float(tau)
    return closest, when


# ============================================================================ per sample
@dataclass(frozen=True)
class _Contact:
    """One contact of one sample, from the file's point and the model's geometry."""

    in_object: FloatArray  # the point in the object frame [m]
    in_geom: FloatArray  # the point in the finger geom's frame [m]
    off_object: float  # distance to the object's surface [m]
    off_finger: float  # distance to the finger surface (a box: its face plane) [m]
    outside_face: float  # beyond a box's face rectangle [m] (-inf for a curved finger)
    normal_object: FloatArray  # the object's outward normal, base frame
    normal_finger: FloatArray  # the finger's outward normal (the push direction), base frame
    R_base_geom: FloatArray  # the finger geom's orientation


class _Geometry:
    """The contact geoms of the plan's hand, in the current state of ``hand``.

    Distances and normals come from each geom's own implicit equation in its frame
    (:func:`surface_distance`), not from the planner's charts.
    """

    def __init__(self, hand: HandModel) -> None:
        m = hand.model
        self.hand = hand
        G = mujoco.mjtGeom
        self.object_type = int(m.geom_type[hand.object_geom_id])
        self.object_size = m.geom_size[hand.object_geom_id].astype(np.float64)
        self.types = [int(m.geom_type[g]) for g in hand.contact_geom_ids]
        self.sizes = [m.geom_size[g].astype(np.float64) for g in hand.contact_geom_ids]
        self.boxes = [t == int(G.mjGEOM_BOX) for t in self.types]
        # MuJoCo's distance is closed-form for a box face on a sphere; else its convex solver.
        exact = self.object_type == int(G.mjGEOM_SPHERE) and all(self.boxes)
        self.tangency_limit = TANGENCY_TOLERANCE if exact else CCD_TANGENCY_TOLERANCE

    def contact(self, i: int, p: FloatArray) -> _Contact:
        d = self.hand.data
        go = self.hand.object_geom_id
        R_o, x_o = d.geom_xmat[go].reshape(3, 3), d.geom_xpos[go]
        off_object, n_o = surface_distance(self.object_type, self.object_size, R_o.T @ (p - x_o))
        R_b, x_b = self.hand.object_pose()
        g = int(self.hand.contact_geom_ids[i])
        R_g, x_g = d.geom_xmat[g].reshape(3, 3).copy(), d.geom_xpos[g]
        in_geom = R_g.T @ (p - x_g)
        off_finger, n_f = surface_distance(self.types[i], self.sizes[i], in_geom)
        outside = -math.inf
        if self.boxes[i]:
            half = self.sizes[i]
            outside = float(max(abs(in_geom[0]) - half[0], abs(in_geom[1]) - half[1]))
        return _Contact(R_b.T @ (p - x_b), in_geom, abs(off_object), abs(off_finger), outside,
                        R_o @ n_o, R_g @ n_f, R_g)


def surface_distance(geom_type: int, size: FloatArray, p: FloatArray) -> tuple[float, FloatArray]:
    """Signed distance of a point to a geom's surface and the outward normal there.

    From the geom's implicit equation in its own frame (MuJoCo's sizes): sphere ``|p| = r``;
    ellipsoid ``sum (p_k / a_k)^2 = 1`` (first-order distance ``F / |grad F|``, exact to
    O(d^2 kappa)); capsule: distance ``r`` from its axis segment ``|z| <= h``; cylinder:
    its side and caps; box: the contact face ``z = size[2]`` (the plate convention of
    :func:`reorient.model.surfaces.surface_from_geom` with face ``+z``).

    Args:
        geom_type: MuJoCo's geom type.
        size: the geom's size, shape (3,) [m].
        p: shape (3,), the point in the geom frame [m].

    Returns:
        ``(distance [m], unit outward normal (3,))``, distance negative inside.

    Raises:
        ReorientError: a geom type without a contact surface.
    """
    G = mujoco.mjtGeom
    p = np.asarray(p, dtype=np.float64)
    if geom_type == int(G.mjGEOM_SPHERE):
        r = float(np.linalg.norm(p))
        return r - float(size[0]), p / max(r, 1e-300)
    if geom_type == int(G.mjGEOM_ELLIPSOID):
        a = size[:3]
        F = float(np.sum((p / a) ** 2)) - 1.0
        grad = 2.0 * p / a**2
        g = float(np.linalg.norm(grad))
        return F / g, grad / max(g, 1e-300)
    if geom_type == int(G.mjGEOM_CAPSULE):
        foot = np.array([0.0, 0.0, float(np.clip(p[2], -size[1], size[1]))])
        r = float(np.linalg.norm(p - foot))
        return r - float(size[0]), (p - foot) / max(r, 1e-300)
    if geom_type == int(G.mjGEOM_CYLINDER):
        rho = float(math.hypot(p[0], p[1]))
        radial = np.array([p[0], p[1], 0.0]) / max(rho, 1e-300)
        side, cap = rho - float(size[0]), abs(float(p[2])) - float(size[1])
        axial = np.array([0.0, 0.0, math.copysign(1.0, float(p[2]))])
        if side > 0.0 and cap > 0.0:
            v = side * radial + cap * axial
            return float(np.linalg.norm(v)), v / float(np.linalg.norm(v))
        return (side, radial) if side >= cap else (cap, axial)
    if geom_type == int(G.mjGEOM_BOX):
        return float(p[2] - size[2]), np.array([0.0, 0.0, 1.0])
    raise ReorientError(f"geom type {G(geom_type).name} has no contact surface")


def _circle_curvature(a: FloatArray, b: FloatArray, c: FloatArray) -> float:
    """Curvature [1/m] of the circle through three points (0 when they are collinear)."""
    ab, bc, ca = np.linalg.norm(b - a), np.linalg.norm(c - b), np.linalg.norm(a - c)
    if min(ab, bc, ca) == 0.0:
        return 0.0
    return float(2.0 * np.linalg.norm(np.cross(b - a, c - a)) / (ab * bc * ca))


def _sample_checks(
    plan: PlanFile, hand: HandModel, R_all: FloatArray, motion: ObjectMotion
) -> list[CheckResult]:
    mu = (1.0 - plan.friction_margin) * hand.friction
    f_min = plan.min_normal_force
    geometry = _Geometry(hand)
    force_scale = max(1.0, float(np.max(np.abs(plan.contact_forces))))
    n_c = plan.contact_points.shape[1]
    keys = ("on_object", "on_finger", "plate", "tangency", "normals", "rolling", "balance",
            "cone", "normal", "f_min", "torque_err", "torque_ratio", "joint", "collision")
    worst = {k: -math.inf for k in keys}
    where: dict[str, str] = {}

    def note(key: str, value: float, k: int, extra: str = "") -> None:
        if value > worst[key]:
            worst[key] = value
            where[key] = f"t = {plan.t[k]:.3f} s{extra}"

    lo, hi = hand.joint_range[:, 0], hand.joint_range[:, 1]
    in_object = np.zeros((plan.n_samples, n_c, 3))
    in_geom = np.zeros((plan.n_samples, n_c, 3))
    R_geom = np.zeros((plan.n_samples, n_c, 3, 3))
    normals = np.zeros((plan.n_samples, n_c, 3))
    reach = np.zeros((plan.n_samples, n_c))
    inertia_body = hand.object_inertia
    for k in range(plan.n_samples):
        R, x = R_all[k], plan.object_pos[k]
        V, Vdot = motion.twist[k], motion.acceleration[k]
        q, qd = plan.q[k], plan.qd[k]
        hand.set_state(q, R, x, qd=qd)
        note("joint", float(np.max(np.maximum(lo - q, q - hi))), k)
        hits = hand.unexpected_contacts(0.0)
        note("collision", 1.0 if hits else 0.0, k, f" ({hits[0][0]}-{hits[0][1]})" if hits else "")
        wrench = np.zeros(6)
        for i in range(n_c):
            p = plan.contact_points[k, i]
            f = plan.contact_forces[k, i]
            c = geometry.contact(i, p)
            in_object[k, i], in_geom[k, i], R_geom[k, i] = c.in_object, c.in_geom, c.R_base_geom
            normals[k, i] = c.normal_object
            at = f", contact {i}"
            note("on_object", c.off_object, k, at)
            note("on_finger", c.off_finger, k, at)
            if c.outside_face > -math.inf:
                note("plate", c.outside_face, k, at)
            note("tangency", abs(hand.contact_object_distance(i)), k, at)
            cos = float(np.clip(-c.normal_object @ c.normal_finger, -1.0, 1.0))
            note("normals", math.acos(cos) if cos < 1.0 - 1e-15 else
                 float(np.linalg.norm(np.cross(c.normal_object, c.normal_finger))), k, at)
            jacp, _ = hand.point_jacobian(i, p)
            reach[k, i] = float(np.linalg.norm(jacp, 2))
            v_obj = V[0:3] + np.cross(V[3:6], p - x)
            note("rolling", float(np.linalg.norm(v_obj - jacp @ qd)), k, at)
            normal = c.normal_finger  # the finger pushes along its outward normal
            f_n = float(f @ normal)
            f_t = float(np.linalg.norm(f - f_n * normal))
            note("cone", f_t - mu * f_n, k, at)
            note("normal", -f_n, k, at)
            note("f_min", f_min - f_n, k, at)
            wrench[0:3] += f
            wrench[3:6] += np.cross(p - x, f)
        # Eq. (11) restated: M_O Vdot + h_O, h_O = (-m g, omega x (I omega)), base frame.
        inertia = R @ inertia_body @ R.T
        omega = V[3:6]
        required = np.concatenate((
            hand.object_mass * (Vdot[0:3] - hand.gravity),
            inertia @ Vdot[3:6] + np.cross(omega, inertia @ omega),
        ))  # fmt: skip
        note("balance", float(np.max(np.abs(wrench - required))), k)
        tau = hand.inverse_dynamics(
            q, qd, plan.qdd[k], plan.contact_points[k], plan.contact_forces[k]
        )
        note("torque_err", float(np.max(np.abs(tau - plan.torques[k]))), k)
        ratio = np.abs(plan.torques[k]) / hand.torque_limit
        note("torque_ratio", float(np.max(ratio)), k,
             f", joint {hand.joint_names[int(np.argmax(ratio))]}")  # fmt: skip
    if worst["plate"] == -math.inf:  # a hand without box contact geoms
        worst["plate"], where["plate"] = 0.0, "no plate contact"
    arc, arc_limit, where_arc, spin, where_spin = _interval_checks(
        plan, R_all, in_object, in_geom, R_geom, normals, reach
    )
    out = [
        _result(key, worst[key], where.get(key, ""))
        for key in ("on_object", "on_finger", "plate")
    ]
    out.append(_result("tangency", worst["tangency"], where.get("tangency", ""),
                       limit=geometry.tangency_limit))
    out += [_result(key, worst[key], where.get(key, "")) for key in ("normals", "rolling")]
    out += [_result("arc_length", arc, where_arc, limit=arc_limit),
            _result("spin", spin, where_spin)]
    names = {"reserve": f"{1.0 - plan.friction_margin:.3g}", "f_min": f"{f_min:.3g}"}
    out += [
        _result(key, worst[key], where.get(key, ""),
                limit=_SPEC[key].tolerance * force_scale if key in ("balance", "cone", "f_min")
                else None, **(names if key in ("cone", "f_min") else {}))
        for key in ("balance", "cone", "normal", "f_min", "torque_err", "torque_ratio", "joint",
                    "collision")
    ]
    return out


#: Gauss-Legendre nodes and weights on [-1, 1] for the arc length integrals (exact for
#: polynomial speeds of degree 11).
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(6)


def _interval_arcs(path: FloatArray, t: FloatArray, rows: NDArray[np.intp]) -> FloatArray:
    """Arc length [m] of a sampled path over each interval of one segment, shape (n - 1,).

    Over ``[t_a, t_b]`` the path is the polynomial in time through the interval's samples
    and one neighbour on each side (a cubic; a quadratic at the segment's ends), and its
    length ``int |gamma'(t)| dt`` is integrated by 6-point Gauss-Legendre: O(h^4) where the
    chord errs by ``L^3 kappa^2 / 24`` (which differs between a curved and a flat surface).
    """
    n = rows.size
    out = np.empty(n - 1)
    for j in range(n - 1):
        idx = rows[max(0, j - 1): min(n, j + 3)]
        a, b = float(t[rows[j]]), float(t[rows[j + 1]])
        centre, half = 0.5 * (a + b), 0.5 * (b - a)
        if half <= 0.0:
            out[j] = float(np.linalg.norm(path[rows[j + 1]] - path[rows[j]]))
            continue
        degree = idx.size - 1
        V = np.vander((t[idx] - centre) / half, degree + 1, increasing=True)
        coef = np.linalg.lstsq(V, path[idx], rcond=None)[0]  # (degree + 1, 3)
        k = np.arange(1, degree + 1)
        D = k * _GL_NODES[:, None] ** (k - 1)  # d/ds of s^k at the nodes, s in [-1, 1]
        out[j] = float(_GL_WEIGHTS @ np.linalg.norm(D @ coef[1:], axis=1))
    return out


def _interval_checks(
    plan: PlanFile, R_all: FloatArray, in_object: FloatArray, in_geom: FloatArray,
    R_geom: FloatArray, normals: FloatArray, reach: FloatArray,
) -> tuple[float, float, str, float, str]:
    """Arc lengths on both surfaces and the spin, over every sample interval of a segment.

    Args:
        reach: shape (N, n_c), the spectral norm of each contact's point Jacobian [m/rad].

    Returns:
        ``(|arc on the object - arc on the finger| [m] at the interval where it is largest
        against its bound, that bound [m], where, worst spin [rad/s], where)``; the bound is
        ``|J_p| * tolerance + 1e-9 m`` (module docstring).
    """
    tolerance = _SPEC["arc_length"].tolerance
    arc, arc_limit, ratio, where_arc = 0.0, tolerance, -1.0, ""
    spin, where_spin = 0.0, ""
    n_c = in_object.shape[1]
    for rows in segment_rows(plan.segment):
        if rows.size < 2:
            continue
        for i in range(n_c):
            arcs_o = _interval_arcs(in_object[:, i], plan.t, rows)
            arcs_f = _interval_arcs(in_geom[:, i], plan.t, rows)
            gap = np.abs(arcs_o - arcs_f)
            bound = np.maximum(reach[rows[:-1], i], reach[rows[1:], i]) * tolerance + 1e-9
            j = int(np.argmax(gap / bound))
            if gap[j] / bound[j] > ratio:
                ratio, arc, arc_limit = float(gap[j] / bound[j]), float(gap[j]), float(bound[j])
                where_arc = (f"t = {plan.t[rows[j]]:.3f} s, contact {i}: arcs "
                             f"{arcs_o[j]:.4e} / {arcs_f[j]:.4e} m")
        for a, b in zip(rows[:-1], rows[1:], strict=True):
            h = float(plan.t[b] - plan.t[a])
            for i in range(n_c):
                # The relative rotation of object and finger over the interval, about the
                # object's normal (object frame), per unit time.
                rel_a = R_geom[a, i].T @ R_all[a]
                rel_b = R_geom[b, i].T @ R_all[b]
                turn = so3.log_map(rel_a.T @ rel_b)
                n_obj = R_all[a].T @ (0.5 * (normals[a, i] + normals[b, i]))
                n_obj /= max(float(np.linalg.norm(n_obj)), 1e-300)
                rate = abs(float(turn @ n_obj)) / h if h > 0 else 0.0
                if rate > spin:
                    spin, where_spin = rate, f"t = {plan.t[a]:.3f} s, contact {i}"
    return arc, arc_limit, where_arc, spin, where_spin


def format_checks(results: list[CheckResult]) -> str:
    """A readable table of the checks, one per line."""
    width = max(len(r.name) for r in results)
    lines = []
    for r in results:
        mark = "ok  " if r.passed else "FAIL"
        unit = f" {r.unit}" if r.unit else ""
        value = f"worst {r.worst:11.3e}{unit:7} limit {r.limit:9.2e}"
        lines.append(f"{mark} {r.name:<{width}}  {value}  {r.detail}")
    return "\n".join(lines)
