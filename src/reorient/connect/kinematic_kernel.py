"""The compiled step loop of CONNECT's kinematic pass (paper IV-B, INVERSE_PROBLEM).

:func:`reorient.connect.local_planner.kinematic_pass` drives this kernel; the mathematics are the
ones documented there and in :mod:`reorient.model.contact_kinematics`. One call integrates a
segment with RK4, refines steps, corrects drift, checks every sample and records it,
all without returning to Python, and runs MuJoCo's kinematics, Jacobians and geom
distances through :mod:`reorient.model.mujoco_native`. It returns to Python only when it is
done, when a check failed, or when a contact needs a new chart (charts are Python
objects; the driver re-charts and calls again with ``mode = RESUME``).

Packed inputs (built by the driver):

* ``traj`` (38,): ``R_A`` (9, row-major), ``R_A K`` (9), ``R_A K^2`` (9), ``x_A`` (3),
  ``x_B`` (3), the rotation axis in {U} (3), ``phi_E``, ``dT`` (see
  :class:`reorient.connect.trajectory.ObjectTrajectory`, whose formulas these are).
* ``cfg`` (11,): plate margin, max condition, residual tolerance, gap tolerance,
  max theta_dot change, workspace centre (3), workspace radius, collision margin,
  between-sample resolution [rad].
* ``icfg`` (5,): max halvings, collision every n samples, correct drift (0/1), check
  between samples (0/1), a step still over the theta_dot change after the last halving
  fails (0/1).
* ``stack`` (S, 3): pending steps ``(t, dt, depth)``, the next one last; ``io`` (4,):
  stack size, number of recorded samples, mode, RK4 steps taken (accepted or redone).

Recorded per sample k (first ``io[1]`` rows): ``rec_t[k]``; ``rec_y[k]`` the corrected
state (theta, eta flat); ``rec_out[k]`` the evaluation of eqs. (3)-(6) at the step's end
before correction (see :class:`reorient.model.contact_kinematics.KinematicRates` for the
layout); ``rec_pose[k]`` R (9), x (3), V_O (6); ``rec_metrics[k]`` the checked values
(joint-range excess [rad], plate edge distance [m], cond(J_A), eq. (6) residual [m/s],
gap before correction [m]).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from reorient.connect import checks
from reorient.connect.clearance import (
    DISTANCE_ACCURACY,
    PROVEN,
    TOUCHING,
    geom_motion_bound,
    motion_bounds,
    prove_by_distance,
    prove_pair_at_state,
    proves_clear,
    unproven_pairs,
)
from reorient.model.contact_kinematics import (
    PLANE,
    condition_kernel,
    geometry_kernel,
    needs_rechart_at,
    rates_kernel,
)
from reorient.model.layouts import (
    S_FINGER,
    S_FINGER_END,
    TRAJ_ANGLE,
    TRAJ_AXIS,
    TRAJ_DURATION,
    TRAJ_R,
    TRAJ_RK,
    TRAJ_RK2,
    TRAJ_X_END,
    TRAJ_X_START,
)
from reorient.model.mujoco_native import (
    body_jacobians,
    closest_checked_pair,
    set_configuration,
    set_pose,
)
from reorient.model.surfaces import edge_kernel

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Kernel status codes.
DONE = 0
FAILED = 1
RECHART = 2

# Modes of a call.
START = 0  # evaluate and check the state at t = 0 (no correction), then integrate
RESUME = 1  # the state at io's time is an accepted step end after a chart change

# Failure codes, from the table of conditions (the driver maps them back to FailureReason).
F_JOINT_RANGE = checks.code("joint_range")
F_LEFT_PLATE = checks.code("finger_edge")
F_SINGULAR = checks.code("condition_J_A")
F_UNSOLVABLE = checks.code("eq6_residual")
F_CONTACT_LOST = checks.code("contact_gap")
F_WORKSPACE = checks.code("workspace")
F_COLLISION = checks.code("collision")
F_UNRESOLVED = checks.code("step_resolved")

#: Columns of the per-sample metrics record (the conditions with a metrics column).
N_METRICS = len(checks.kernel_metrics())

#: Newton steps of the drift correction after the first, for curved finger surfaces.
EXTRA_CORRECTIONS = 3
#: Below this largest normal gap [m] a curved contact's correction has converged.
CURVED_GAP = 1e-12

#: Most sub-samples of one step in the between-sample collision check.
MAX_SUBSAMPLES = 64
#: Most halvings of a window about its point, and most generations of the windows left
#: beside it, in the between-sample collision check (a window 2^-16 of a sub-sample's).
MAX_WINDOW_DEPTH = 16
#: Most windows one step may add to its sub-samples' own before its between-sample
#: collision check fails as unresolved.
MAX_WINDOW_REFINEMENTS = 1024


@njit(cache=True)
def object_pose(
    traj: FloatArray, t: float, R: FloatArray, x: FloatArray, V: FloatArray
) -> None:  # pragma: no cover - compiled
    """R, x, V_O of the object at t (eq. (13) with the cubic time scaling).

    The compiled twin of :meth:`reorient.connect.trajectory.ObjectTrajectory.pose` and ``twist``,
    which are the reference (readable; the oracle of tests/connect/test_kinematic_kernel.py).
    """
    duration = traj[TRAJ_DURATION]
    s = min(max(t / duration, 0.0), 1.0)
    d = s * s * (3.0 - 2.0 * s)
    dd = 6.0 * s * (1.0 - s) / duration
    a = traj[TRAJ_ANGLE] * d
    sa = math.sin(a)
    ca = 1.0 - math.cos(a)
    for i in range(3):
        for j in range(3):
            k = 3 * i + j
            R[i, j] = traj[TRAJ_R + k] + sa * traj[TRAJ_RK + k] + ca * traj[TRAJ_RK2 + k]
        x0, x1 = traj[TRAJ_X_START + i], traj[TRAJ_X_END + i]
        x[i] = x0 + (x1 - x0) * d
        V[i] = (x1 - x0) * dd
        V[3 + i] = traj[TRAJ_AXIS + i] * (traj[TRAJ_ANGLE] * dd)


@njit(cache=True)
def object_acceleration(traj: FloatArray, t: float, Vdot: FloatArray) -> None:  # pragma: no cover
    """dV_O/dt = (a, alpha) of the object at t [m/s^2, rad/s^2], into ``Vdot`` (6,).

    The compiled twin of :meth:`reorient.connect.trajectory.ObjectTrajectory.acceleration` (the
    reference): the cubic time scaling's second derivative times the path's extent.
    """
    duration = traj[TRAJ_DURATION]
    s = min(max(t / duration, 0.0), 1.0)
    ddd = (6.0 - 12.0 * s) / (duration * duration)
    for a in range(3):
        Vdot[a] = (traj[TRAJ_X_END + a] - traj[TRAJ_X_START + a]) * ddd
        Vdot[3 + a] = traj[TRAJ_AXIS + a] * (traj[TRAJ_ANGLE] * ddd)


@njit(cache=True)
def evaluate(
    model: np.uint64, data: np.uint64, qpos: FloatArray, hand_qpos: IntArray, object_qpos: int,
    quat: FloatArray, geom_xmat: FloatArray, geom_xpos: FloatArray, xpos: FloatArray,
    dofs: IntArray, jp: FloatArray, jr: FloatArray, kinds: IntArray, static: FloatArray,
    finger_geoms: IntArray, finger_bodies: IntArray, traj: FloatArray, t: float, y: FloatArray,
    out: FloatArray, J: FloatArray, jacp: FloatArray, R: FloatArray, x: FloatArray,
    V: FloatArray, want_condition: bool,
) -> tuple[float, float]:  # pragma: no cover - compiled  # fmt: skip
    """Eqs. (3)-(6) at (t, y): sets the hand's state, fills out / J / jacp and R, x, V."""
    nq = dofs.shape[0]
    n = kinds.shape[0]
    object_pose(traj, t, R, x, V)
    set_configuration(model, data, qpos, hand_qpos, object_qpos, quat, y[:nq], R, x)
    body_jacobians(model, data, finger_bodies, jp, jr)
    eta = y[nq:].reshape(n, 5)
    return rates_kernel(kinds, static, R, x, V, geom_xmat, geom_xpos, xpos, finger_geoms,
                        finger_bodies, jp, jr, dofs, eta, out, J, jacp, want_condition,
                        y[:nq])  # fmt: skip


@njit(cache=True)
def _max_abs_gap(out: FloatArray, nq: int, n: int) -> float:  # pragma: no cover - compiled
    base = nq + 5 * n
    g = 0.0
    for i in range(n):
        g = max(g, abs(out[base + 24 * i + 21]))
    return g


@njit(cache=True)
def _max_abs(values: FloatArray) -> float:  # pragma: no cover - compiled
    g = 0.0
    for v in values:
        g = max(g, abs(v))
    return g


@njit(cache=True)
def _gap_step(out: FloatArray, jacp: FloatArray, nq: int, n: int, q: FloatArray) -> None:
    """q += the minimum-norm joint step that closes the normal gaps to first order.

    Rows ``a_i = z_Fi^T J_p,i``: ``dq = A^T (A A^T)^-1 gaps``.
    """  # pragma: no cover - compiled
    base = nq + 5 * n
    A = np.empty((n, nq))
    gaps = np.empty(n)
    for i in range(n):
        o = base + 24 * i
        gaps[i] = out[o + 21]
        for k in range(nq):
            A[i, k] = (out[o + 14] * jacp[i, 0, k] + out[o + 17] * jacp[i, 1, k]
                       + out[o + 20] * jacp[i, 2, k])  # fmt: skip
    lam = np.linalg.solve(A @ A.T, gaps)
    for k in range(nq):
        acc = 0.0
        for i in range(n):
            acc += A[i, k] * lam[i]
        q[k] += acc


@njit(cache=True)
def hermite(q0: float, v0: float, q1: float, v1: float, h: float, s: float) -> float:
    """The cubic Hermite interpolant of (q0, v0) at s = 0 and (q1, v1) at s = 1, step h."""
    s2 = s * s
    s3 = s2 * s
    return ((2.0 * s3 - 3.0 * s2 + 1.0) * q0 + (s3 - 2.0 * s2 + s) * h * v0
            + (-2.0 * s3 + 3.0 * s2) * q1 + (s3 - s2) * h * v1)  # fmt: skip


@njit(cache=True)
def hermite_extrema(
    q0: float, v0: float, q1: float, v1: float, h: float
) -> tuple[float, float]:  # pragma: no cover - compiled
    """The stationary points s of the Hermite interpolant, (-1, -1) where there are none.

    The roots of its derivative ``a s^2 + b s + c`` with ``a = 6 (q0 - q1) + 3 h (v0 + v1)``,
    ``b = -6 (q0 - q1) - h (4 v0 + 2 v1)``, ``c = h v0`` (the smaller first when
    quadratic); callers keep those in their interval.
    """
    a = 6.0 * (q0 - q1) + 3.0 * h * (v0 + v1)
    b = -6.0 * (q0 - q1) - h * (4.0 * v0 + 2.0 * v1)
    c = h * v0
    if abs(a) < 1e-300:
        if abs(b) > 1e-300:
            return -c / b, -1.0
        return -1.0, -1.0
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return -1.0, -1.0
    r = math.sqrt(disc)
    return (-b - r) / (2.0 * a), (-b + r) / (2.0 * a)


@njit(cache=True)
def hermite_range_excess(
    q0: float, v0: float, q1: float, v1: float, h: float, lo: float, hi: float
) -> tuple[float, float]:  # pragma: no cover - compiled
    """Largest ``max(lo - q(s), q(s) - hi)`` of the Hermite interpolant over s in (0, 1).

    Exact: the extrema of the cubic are at its stationary points (:func:`hermite_extrema`).
    Returns ``(excess, s)`` (``-inf, 0`` when the cubic has no interior extremum).
    """
    best = -np.inf
    s_best = 0.0
    for s in hermite_extrema(q0, v0, q1, v1, h):
        if 0.0 < s < 1.0:
            q = hermite(q0, v0, q1, v1, h, s)
            e = max(lo - q, q - hi)
            if e > best:
                best = e
                s_best = s
    return best, s_best


@njit(cache=True)
def hermite_deviation(
    q0: float, v0: float, q1: float, v1: float, h: float, s_lo: float, s_hi: float, ref: float
) -> float:  # pragma: no cover - compiled
    """Largest ``|q(s) - ref|`` of the Hermite interpolant over s in [s_lo, s_hi].

    At the interval's ends or at a stationary point inside it (:func:`hermite_extrema`).
    """
    best = max(abs(hermite(q0, v0, q1, v1, h, s_lo) - ref),
               abs(hermite(q0, v0, q1, v1, h, s_hi) - ref))  # fmt: skip
    for s in hermite_extrema(q0, v0, q1, v1, h):
        if s_lo < s < s_hi:
            best = max(best, abs(hermite(q0, v0, q1, v1, h, s) - ref))
    return best


@njit(cache=True)
def _time_scaling_span(traj: FloatArray, ta: float, tb: float) -> float:  # pragma: no cover
    """d(tb) - d(ta) of the cubic time scaling (>= 0 for ta <= tb: it is monotone)."""
    duration = traj[TRAJ_DURATION]
    sa = min(max(ta / duration, 0.0), 1.0)
    sb = min(max(tb / duration, 0.0), 1.0)
    return sb * sb * (3.0 - 2.0 * sb) - sa * sa * (3.0 - 2.0 * sa)


@njit(cache=True)
def _window_deviation(
    traj: FloatArray, t: float, h: float, y0: FloatArray, qd0: FloatArray, y1: FloatArray,
    qd1: FloatArray, q: FloatArray, a: float, b: float, c: float, deviation: FloatArray,
) -> float:  # pragma: no cover - compiled  # fmt: skip
    """``deviation`` (nq,) := each joint's largest deviation from ``q`` (nq,), its value at
    fraction ``c`` of the step, over the fractions [a, b] around it [rad or m]; returns the
    most the object's time scaling moves from ``c`` within [a, b] (a fraction of its path)."""
    for j in range(q.shape[0]):
        deviation[j] = hermite_deviation(y0[j], qd0[j], y1[j], qd1[j], h, a, b, q[j])
    return max(_time_scaling_span(traj, t + a * h, t + c * h),
               _time_scaling_span(traj, t + c * h, t + b * h))  # fmt: skip


@njit(cache=True)
def _narrowed(
    geom_levers: FloatArray, geom_xpos: FloatArray, geom_rbound: FloatArray,
    xanchor: FloatArray, xaxis: FloatArray, joint_ids: IntArray, hinge: FloatArray,
    traj: FloatArray, t: float, h: float, y0: FloatArray, qd0: FloatArray, y1: FloatArray,
    qd1: FloatArray, q: FloatArray, span: float, angle: float, c: float, half_width: float,
    g1: int, g2: int, dist: float, margin: float, deviation: FloatArray,
) -> float:  # pragma: no cover - compiled  # fmt: skip
    """The widest window ``[c - r, c + r]``, ``r = half_width / 2^i`` (i = 1, ...,
    :data:`MAX_WINDOW_DEPTH`), over which the pair (g1, g2) at ``dist`` [m] at fraction
    ``c`` is proven clear from MuJoCo's state there (joints at ``q``); -1 when none is.

    None is when ``dist`` is within ``DISTANCE_ACCURACY`` of the margin: the pair moves
    (else its whole window was proven), so no window about ``c`` can be proven at all.
    """
    if dist <= margin + DISTANCE_ACCURACY:
        return -1.0
    r = half_width
    for _ in range(MAX_WINDOW_DEPTH):
        r *= 0.5
        dd = _window_deviation(traj, t, h, y0, qd0, y1, qd1, q, c - r, c + r, c, deviation)
        moved = (geom_motion_bound(geom_levers, geom_xpos, geom_rbound, xanchor, xaxis,
                                   joint_ids, hinge, deviation, span * dd, angle * dd, g1)
                 + geom_motion_bound(geom_levers, geom_xpos, geom_rbound, xanchor, xaxis,
                                     joint_ids, hinge, deviation, span * dd, angle * dd,
                                     g2))  # fmt: skip
        if proves_clear(dist, moved, margin):
            return r
    return -1.0


@njit(cache=True)
def between_samples(
    model: np.uint64, data: np.uint64, qpos: FloatArray, hand_qpos: IntArray, object_qpos: int,
    quat: FloatArray, geom_xmat: FloatArray, geom_xpos: FloatArray, geom_rbound: FloatArray,
    geom_swept: FloatArray, geom_levers: FloatArray, xanchor: FloatArray, xaxis: FloatArray,
    joint_ids: IntArray, hinge: FloatArray, checked_pairs: NDArray[np.int32],
    lo: FloatArray, hi: FloatArray, traj: FloatArray,
    t: float, h: float, y0: FloatArray, qd0: FloatArray, y1: FloatArray, qd1: FloatArray,
    resolution: float, collision_margin: float, collisions: bool, result: FloatArray,
    start_xpos: FloatArray, start_xmat: FloatArray, start_xanchor: FloatArray,
    start_xaxis: FloatArray, deviation: FloatArray, motion: FloatArray,
    active: NDArray[np.bool_],
) -> int:  # pragma: no cover - compiled  # fmt: skip
    """Joint ranges and collisions strictly between two accepted samples.

    The joints follow the cubic Hermite interpolant of (theta, theta_dot) at both ends (the
    curve ``validate`` integrates), the object eq. (13). Joint ranges: the interpolant's
    exact extrema (:func:`hermite_range_excess`). Collisions (when ``collisions``): proven
    for every instant of the step, by :mod:`reorient.connect.clearance`'s bounds:

    1. Each half of the step is proven from its nearer end for the pairs whose distance
       there exceeds both geoms' motion over the half: the first half from the start
       sample's geometry (``start_*``: geom_xpos, geom_xmat, xanchor, xaxis at y0), the
       second from MuJoCo's state, which must be the step's end y1.
    2. The pairs a half leaves are proven window by window. The step has ``n - 1``
       interior sub-samples at ``s = m / n`` with ``n = ceil(max_j max(|dq_j|, h |qd_j|) /
       resolution)`` (at most :data:`MAX_SUBSAMPLES`, at least 1), so that no joint moves
       more than ``resolution`` [rad] between two of them; each stands for the window to
       the midpoints with its neighbours, and two windows at the ends, ``[0, 1 / 2n]`` and
       ``[1 - 1 / 2n, 1]``, stand for themselves at their midpoints. A pair is proven over a
       window when its distance at the window's point exceeds the margin plus both geoms'
       motion bounds over the window from there
       (:func:`~reorient.connect.clearance.prove_pair_at_state`); a pair at or below the
       margin there is a collision. A window its point does not prove is narrowed about
       the point (its half-width halved until the point proves it: no engine call), and
       each of the two stretches left beside it becomes a window proven the same way from
       its midpoint, until every stretch is proven or a collision is found. A pair within
       ``DISTANCE_ACCURACY`` of the margin at a window's point, or not proven after
       :data:`MAX_WINDOW_DEPTH` halvings or generations of windows, or after
       :data:`MAX_WINDOW_REFINEMENTS` added windows in the step, fails unresolved (a
       collision whose distance is above the margin). A sub-sample's distance above the
       margin therefore never stands for more than it proves: a graze shallower than the
       motion between sub-samples is found.

    ``deviation`` (2, nq), ``motion`` (2, ngeom), ``active`` (2, n_pairs) are scratch.
    MuJoCo's state is left at a sub-sample: the caller restores it.

    Returns:
        0 when clear, else F_JOINT_RANGE (``result`` = t, joint, angle) or F_COLLISION
        (``result`` = t, pair, distance: at or below the margin for a collision, above it
        for a pair left unresolved).
    """
    nq = hand_qpos.shape[0]
    for j in range(nq):
        e, s = hermite_range_excess(y0[j], qd0[j], y1[j], qd1[j], h, lo[j], hi[j])
        if e > 0.0:
            result[0] = t + s * h
            result[1] = j
            result[2] = hermite(y0[j], qd0[j], y1[j], qd1[j], h, s)
            return F_JOINT_RANGE
    if not collisions:
        return 0
    travel = 0.0
    for j in range(nq):
        travel = max(travel, abs(y1[j] - y0[j]), h * abs(qd0[j]), h * abs(qd1[j]))
    n = max(1, min(MAX_SUBSAMPLES, int(math.ceil(travel / resolution))))
    # 1. Each half of the step is proven clear from its nearer end (reorient.connect.clearance):
    # the first from the start sample's geometry (the caller's snapshot), the second from
    # MuJoCo's state (the step's end). What can move within a half: the joints' Hermite
    # deviations from that end, the object's travel and turn (the time scaling is monotone).
    span = 0.0
    for i in range(3):
        span += (traj[TRAJ_X_END + i] - traj[TRAJ_X_START + i]) ** 2
    span = math.sqrt(span)
    angle = abs(traj[TRAJ_ANGLE])
    unproven = np.zeros(2, dtype=np.int64)
    for half in range(2):
        lo_s, hi_s = 0.5 * half, 0.5 + 0.5 * half
        for j in range(nq):
            ref = y0[j] if half == 0 else y1[j]
            deviation[half, j] = hermite_deviation(y0[j], qd0[j], y1[j], qd1[j], h, lo_s, hi_s,
                                                   ref)  # fmt: skip
        dd = _time_scaling_span(traj, t + lo_s * h, t + hi_s * h)
        at_end = half == 1
        ref_xpos = geom_xpos if at_end else start_xpos
        ref_xmat = geom_xmat if at_end else start_xmat
        ref_xanchor = xanchor if at_end else start_xanchor
        ref_xaxis = xaxis if at_end else start_xaxis
        motion_bounds(geom_levers, ref_xpos, geom_rbound, ref_xanchor, ref_xaxis, joint_ids,
                      hinge, deviation[half], span * dd, angle * dd, motion[half])  # fmt: skip
        unproven[half] = unproven_pairs(ref_xpos, ref_xmat, geom_swept, checked_pairs,
                                        motion[half], collision_margin, active[half])  # fmt: skip
        if unproven[half]:
            unproven[half] = prove_by_distance(model, data, geom_xpos, geom_xmat, ref_xpos,
                                               ref_xmat, at_end, checked_pairs, motion[half],
                                               collision_margin, active[half])  # fmt: skip
    if unproven[0] == 0 and unproven[1] == 0:
        return 0
    # 2. The pairs left, window by window: n + 1 windows, the interior ones about the
    # sub-samples m / n, the two at the ends about their midpoints; each window checks the
    # pairs of the halves it overlaps.
    n_pairs = checked_pairs.shape[0]
    q = np.empty(nq)
    R = np.empty((3, 3))
    x = np.empty(3)
    V = np.empty(6)
    window_deviation = np.empty(nq)
    window_motion = np.empty(geom_levers.shape[0])
    bounded_at = np.full(geom_levers.shape[0], -1, dtype=np.int64)  # window of each bound
    undecided = np.empty(n_pairs, dtype=np.int64)
    undecided_dist = np.empty(n_pairs)
    stack = np.empty((2 * MAX_WINDOW_DEPTH + 4, 3))
    added = 0
    for m in range(n + 1):
        a = 0.0 if m == 0 else (m - 0.5) / n
        b = 1.0 if m == n else (m + 0.5) / n
        c = m / n if 0 < m < n else 0.5 * (a + b)
        first = unproven[0] > 0 and a < 0.5
        second = unproven[1] > 0 and b > 0.5
        if not (first or second):
            continue
        for j in range(nq):
            q[j] = hermite(y0[j], qd0[j], y1[j], qd1[j], h, c)
        object_pose(traj, t + c * h, R, x, V)
        set_pose(model, data, qpos, hand_qpos, object_qpos, quat, q, R, x)  # poses suffice
        dd = _window_deviation(traj, t, h, y0, qd0, y1, qd1, q, a, b, c, window_deviation)
        count = 0
        for k in range(n_pairs):
            if not ((first and active[0, k]) or (second and active[1, k])):
                continue
            for g in (checked_pairs[k, 0], checked_pairs[k, 1]):  # the geoms' bounds, once
                if bounded_at[g] != m:
                    bounded_at[g] = m
                    window_motion[g] = geom_motion_bound(
                        geom_levers, geom_xpos, geom_rbound, xanchor, xaxis, joint_ids, hinge,
                        window_deviation, span * dd, angle * dd, g)  # fmt: skip
            status, dist = prove_pair_at_state(model, data, geom_xpos, geom_xmat, geom_swept,
                                               checked_pairs[k, 0], checked_pairs[k, 1],
                                               window_motion, collision_margin)  # fmt: skip
            if status == TOUCHING:
                result[0] = t + c * h
                result[1] = k
                result[2] = dist
                return F_COLLISION
            if status != PROVEN:
                undecided[count] = k
                undecided_dist[count] = dist
                count += 1
        # Each pair left undecided: the window narrowed about c (MuJoCo's state is c's for
        # all of them), then the stretches beside it, depth first, the earlier one first.
        for i in range(count):
            k = undecided[i]
            g1, g2 = checked_pairs[k, 0], checked_pairs[k, 1]
            r = _narrowed(geom_levers, geom_xpos, geom_rbound, xanchor, xaxis, joint_ids, hinge,
                          traj, t, h, y0, qd0, y1, qd1, q, span, angle, c, 0.5 * (b - a), g1,
                          g2, undecided_dist[i], collision_margin, window_deviation)  # fmt: skip
            if r < 0.0:
                result[0] = t + c * h
                result[1] = k
                result[2] = undecided_dist[i]
                return F_COLLISION
            undecided_dist[i] = r
        for i in range(count):
            k = undecided[i]
            g1, g2 = checked_pairs[k, 0], checked_pairs[k, 1]
            r = undecided_dist[i]
            stack[0, 0], stack[0, 1], stack[0, 2] = c + r, b, 1.0
            stack[1, 0], stack[1, 1], stack[1, 2] = a, c - r, 1.0
            top = 2
            while top > 0:
                top -= 1
                wa, wb, depth = stack[top, 0], stack[top, 1], stack[top, 2]
                wc = 0.5 * (wa + wb)
                for j in range(nq):
                    q[j] = hermite(y0[j], qd0[j], y1[j], qd1[j], h, wc)
                object_pose(traj, t + wc * h, R, x, V)
                set_pose(model, data, qpos, hand_qpos, object_qpos, quat, q, R, x)
                dd = _window_deviation(traj, t, h, y0, qd0, y1, qd1, q, wa, wb, wc,
                                       window_deviation)  # fmt: skip
                for g in (g1, g2):
                    bounded_at[g] = -1
                    window_motion[g] = geom_motion_bound(
                        geom_levers, geom_xpos, geom_rbound, xanchor, xaxis, joint_ids, hinge,
                        window_deviation, span * dd, angle * dd, g)  # fmt: skip
                status, dist = prove_pair_at_state(model, data, geom_xpos, geom_xmat,
                                                   geom_swept, g1, g2, window_motion,
                                                   collision_margin)  # fmt: skip
                added += 1
                if status == PROVEN:
                    continue
                r = -1.0
                if (status != TOUCHING and depth < MAX_WINDOW_DEPTH
                        and added < MAX_WINDOW_REFINEMENTS):  # fmt: skip
                    r = _narrowed(geom_levers, geom_xpos, geom_rbound, xanchor, xaxis,
                                  joint_ids, hinge, traj, t, h, y0, qd0, y1, qd1, q, span,
                                  angle, wc, 0.5 * (wb - wa), g1, g2, dist, collision_margin,
                                  window_deviation)  # fmt: skip
                if r < 0.0:  # a collision (at or below the margin) or unresolved
                    result[0] = t + wc * h
                    result[1] = k
                    result[2] = dist
                    return F_COLLISION
                stack[top, 0], stack[top, 1], stack[top, 2] = wc + r, wb, depth + 1.0
                stack[top + 1, 0], stack[top + 1, 1], stack[top + 1, 2] = wa, wc - r, depth + 1.0
                top += 2
    return 0


@njit(cache=True)
def run_kinematic_pass(
    model: np.uint64, data: np.uint64, qpos: FloatArray, hand_qpos: IntArray, object_qpos: int,
    quat: FloatArray, geom_xmat: FloatArray, geom_xpos: FloatArray, xpos: FloatArray,
    geom_rbound: FloatArray, geom_swept: FloatArray, geom_levers: FloatArray,
    xanchor: FloatArray, xaxis: FloatArray, joint_ids: IntArray, hinge: FloatArray,
    checked_pairs: NDArray[np.int32], dofs: IntArray, jp: FloatArray,
    jr: FloatArray, lo: FloatArray, hi: FloatArray, kinds: IntArray, static: FloatArray,
    finger_geoms: IntArray, finger_bodies: IntArray, chart_limit: FloatArray, traj: FloatArray,
    cfg: FloatArray, icfg: IntArray, n_rows: int, y: FloatArray, clock: FloatArray,
    stack: FloatArray, io: IntArray, rec_t: FloatArray, rec_y: FloatArray, rec_out: FloatArray,
    rec_pose: FloatArray, rec_metrics: FloatArray, failure: FloatArray,
) -> int:  # pragma: no cover - compiled  # fmt: skip
    """Integrate, correct, check and record until done, failed or a chart change is due.

    ``y`` holds the state at ``clock[0]``; on RECHART it holds the uncorrected accepted
    state at ``clock[0]`` (the driver re-charts it and calls again in RESUME mode). On
    FAILED, ``failure`` = (code, t, detail a, detail b).
    """
    nq = dofs.shape[0]
    n = kinds.shape[0]
    ny = nq + 5 * n
    nout = nq + 29 * n
    duration = traj[TRAJ_DURATION]
    plate_margin, max_condition, residual_tol, gap_tol = cfg[0], cfg[1], cfg[2], cfg[3]
    max_qd_change, ws_radius, collision_margin = cfg[4], cfg[8], cfg[9]
    max_halvings, collision_every, correct_drift = icfg[0], icfg[1], icfg[2] != 0
    check_between, strict_steps, resolution = icfg[3] != 0, icfg[4] != 0, cfg[10]
    tangency_tol = cfg[11]
    curved = False  # a curved finger surface: its correction is iterated (below)
    for i in range(kinds.shape[0]):
        if kinds[i, 1] != PLANE:
            curved = True
    out = np.empty(nout)
    J = np.empty((n_rows, nq))
    jacp = np.empty((n, 3, nq))
    end_out = np.empty(nout)
    end_J = np.empty((n_rows, nq))
    end_jacp = np.empty((n, 3, nq))
    scratch = np.empty(nout)
    sJ = np.empty((n_rows, nq))
    sjacp = np.empty((n, 3, nq))
    R = np.empty((3, 3))
    x = np.empty(3)
    V = np.empty(6)
    y1 = np.empty(ny)
    ytmp = np.empty(ny)
    d2 = np.empty(ny)
    d3 = np.empty(ny)
    gaps = np.empty(n)
    between = np.zeros(3)
    between_code = 0
    between_deviation = np.empty((2, nq))
    between_motion = np.empty((2, geom_levers.shape[0]))
    between_active = np.empty((2, checked_pairs.shape[0]), dtype=np.bool_)
    start_xpos = np.empty_like(geom_xpos)
    start_xmat = np.empty_like(geom_xmat)
    start_xanchor = np.empty_like(xanchor)
    start_xaxis = np.empty_like(xaxis)
    unresolved = 0.0
    residual = 0.0
    cond = 0.0
    gap = 0.0
    post_gap = 0.0
    mode = io[2]
    t_end = clock[0]
    pending = True  # the state in y at t_end is to be (corrected,) checked and recorded
    first = mode == START
    residual, cond = evaluate(
        model, data, qpos, hand_qpos, object_qpos, quat, geom_xmat, geom_xpos, xpos, dofs, jp,
        jr, kinds, static, finger_geoms, finger_bodies, traj, t_end, y, out, J, jacp, R, x, V, True,
    )  # fmt: skip
    while True:
        if pending:
            # The last evaluation was at (t_end, y): out, J, jacp and R, x, V belong to it.
            pending = False
            post_gap = 0.0
            if first:
                gap = 0.0
                first = False
            else:
                gap = _max_abs_gap(out, nq, n)
                if correct_drift:
                    _gap_step(out, jacp, nq, n, y)
                    set_configuration(model, data, qpos, hand_qpos, object_qpos, quat, y[:nq],
                                      R, x)  # fmt: skip
                    geometry_kernel(kinds, static, R, x, geom_xmat, geom_xpos, finger_geoms,
                                    y[nq:].reshape(n, 5), gaps, 1)  # fmt: skip
                    # A curved fingertip's gap after one linearized step is second order
                    # (about kappa gap^2: 8e-9 m for a 12 mm capsule at a 1e-5 m gap); a few
                    # Newton steps more make it converge quadratically.
                    extra = 0
                    while curved and extra < EXTRA_CORRECTIONS and _max_abs(gaps) > CURVED_GAP:
                        extra += 1
                        evaluate(model, data, qpos, hand_qpos, object_qpos, quat, geom_xmat,
                                 geom_xpos, xpos, dofs, jp, jr, kinds, static, finger_geoms,
                                 finger_bodies, traj, t_end, y, out, J, jacp, R, x, V,
                                 False)  # fmt: skip
                        _gap_step(out, jacp, nq, n, y)
                        set_configuration(model, data, qpos, hand_qpos, object_qpos, quat,
                                          y[:nq], R, x)  # fmt: skip
                        geometry_kernel(kinds, static, R, x, geom_xmat, geom_xpos,
                                        finger_geoms, y[nq:].reshape(n, 5), gaps, 1)  # fmt: skip
                    if curved:
                        post_gap = _max_abs(gaps)
            if check_between:
                # MuJoCo's state is this sample's: the start of the next step's interpolant.
                start_xpos[:, :] = geom_xpos
                start_xmat[:, :] = geom_xmat
                start_xanchor[:, :] = xanchor
                start_xaxis[:, :] = xaxis
            # --- checks (the first failure in this order wins) and metrics
            k = io[1]
            code = 0
            fa = 0.0
            fb = 0.0
            over_max = -np.inf
            j_arg = 0
            for j in range(nq):
                o = max(lo[j] - y[j], y[j] - hi[j])
                if o > over_max:
                    over_max = o
                    j_arg = j
            if over_max > 0.0:
                code, fa, fb = F_JOINT_RANGE, j_arg, y[j_arg]
            edge_min = np.inf
            for i in range(n):
                e = edge_kernel(kinds[i, 1], static[i, S_FINGER:S_FINGER_END],
                                y[nq + 5 * i + 2 : nq + 5 * i + 4])  # fmt: skip
                edge_min = min(edge_min, e)
                if code == 0 and e < plate_margin:
                    code, fa, fb = F_LEFT_PLATE, i, e
            if code == 0 and not cond < max_condition:
                code, fa = F_SINGULAR, cond
            if code == 0 and residual > residual_tol:
                code, fa = F_UNSOLVABLE, residual
            if code == 0 and gap > gap_tol:
                code, fa = F_CONTACT_LOST, gap
            if code == 0 and post_gap > tangency_tol:
                code, fa, fb = F_CONTACT_LOST, post_gap, 1.0
            if code == 0:
                dist = math.sqrt((x[0] - cfg[5]) ** 2 + (x[1] - cfg[6]) ** 2 + (x[2] - cfg[7]) ** 2)
                if dist > ws_radius:
                    code, fa = F_WORKSPACE, dist
            if code == 0 and (k % collision_every == 0 or t_end >= duration):
                pair, dist = closest_checked_pair(model, data, geom_xpos, geom_rbound,
                                                  checked_pairs, collision_margin)  # fmt: skip
                if pair >= 0:
                    code, fa, fb = F_COLLISION, pair, dist
            if code == 0 and unresolved > 0.0:
                code, fa, fb = F_UNRESOLVED, unresolved, 0.0
            t_fail = t_end
            if between_code != 0:  # it happened before this sample
                code, t_fail, fa, fb = between_code, between[0], between[1], between[2]
            between_code = 0
            unresolved = 0.0
            # --- record
            rec_t[k] = t_end
            rec_y[k, :] = y
            rec_out[k, :] = out
            for a in range(3):
                for b in range(3):
                    rec_pose[k, 3 * a + b] = R[a, b]
                rec_pose[k, 9 + a] = x[a]
            for a in range(6):
                rec_pose[k, 12 + a] = V[a]
            rec_metrics[k, 0] = over_max
            rec_metrics[k, 1] = edge_min
            rec_metrics[k, 2] = cond
            rec_metrics[k, 3] = residual
            rec_metrics[k, 4] = gap
            io[1] = k + 1
            if code != 0:
                failure[0], failure[1], failure[2], failure[3] = code, t_fail, fa, fb
                clock[0] = t_end
                return FAILED
        # --- the next step
        top = io[0]
        if top == 0:
            clock[0] = t_end
            return DONE
        top -= 1
        io[0] = top
        t, dt, depth = stack[top, 0], stack[top, 1], int(stack[top, 2])
        io[3] += 1
        # RK4 from t to t1 = t + dt; d1 is the current evaluation. The segment's last step
        # ends exactly at dT (k h + h can fall an ulp short of it).
        t1 = duration if top == 0 else t + dt
        for stage in range(3):  # k2, k3 at t + dt/2, k4 at t1
            slope = out if stage == 0 else (d2 if stage == 1 else d3)
            scale = dt if stage == 2 else 0.5 * dt
            for a in range(ny):
                ytmp[a] = y[a] + scale * slope[a]
            evaluate(model, data, qpos, hand_qpos, object_qpos, quat, geom_xmat, geom_xpos, xpos,
                     dofs, jp, jr, kinds, static, finger_geoms, finger_bodies, traj,
                     t1 if stage == 2 else t + 0.5 * dt, ytmp, scratch, sJ, sjacp, R, x, V,
                     False)  # fmt: skip
            if stage == 0:
                d2[:] = scratch[:ny]
            elif stage == 1:
                d3[:] = scratch[:ny]
        for a in range(ny):
            y1[a] = y[a] + (dt / 6.0) * (out[a] + 2.0 * (d2[a] + d3[a]) + scratch[a])
        end_res, _ = evaluate(model, data, qpos, hand_qpos, object_qpos, quat, geom_xmat,
                              geom_xpos, xpos, dofs, jp, jr, kinds, static, finger_geoms,
                              finger_bodies, traj, t1, y1, end_out, end_J, end_jacp, R, x, V,
                              False)  # fmt: skip
        qd_change = 0.0
        for a in range(nq):
            qd_change = max(qd_change, abs(end_out[a] - out[a]))
        if depth < max_halvings:
            refine = _max_abs_gap(end_out, nq, n) > gap_tol or qd_change > max_qd_change
            if refine:
                stack[top, 0], stack[top, 1], stack[top, 2] = t + 0.5 * dt, 0.5 * dt, depth + 1
                stack[top + 1, 0], stack[top + 1, 1], stack[top + 1, 2] = t, 0.5 * dt, depth + 1
                io[0] = top + 2
                continue
        elif strict_steps and qd_change > max_qd_change:
            unresolved = qd_change  # fails at this step's end sample (named, not accepted)
        if check_between:
            k = io[1]
            collide_between = k % collision_every == 0 or t1 >= duration
            between_code = between_samples(
                model, data, qpos, hand_qpos, object_qpos, quat, geom_xmat, geom_xpos,
                geom_rbound, geom_swept, geom_levers, xanchor, xaxis, joint_ids, hinge,
                checked_pairs, lo, hi, traj, t, t1 - t, y, out, y1, end_out, resolution,
                collision_margin, collide_between, between, start_xpos, start_xmat,
                start_xanchor, start_xaxis, between_deviation, between_motion, between_active,
            )  # fmt: skip
            # Back to the step's end state (R, x are still those of t1). With the drift
            # correction the next thing done is the corrected state's set_configuration (or,
            # on RECHART, the RESUME call's evaluation), which overwrites MuJoCo's state.
            if not correct_drift:
                set_configuration(model, data, qpos, hand_qpos, object_qpos, quat, y1[:nq],
                                  R, x)  # fmt: skip
        # accept the step
        y[:] = y1
        out[:] = end_out
        J[:, :] = end_J
        jacp[:, :, :] = end_jacp
        residual = end_res
        cond = condition_kernel(J)
        t_end = t1
        pending = True
        for i in range(n):
            if needs_rechart_at(kinds, static, y[nq + 5 * i : nq + 5 * i + 5], chart_limit, i):
                clock[0] = t_end
                io[2] = RESUME
                return RECHART
