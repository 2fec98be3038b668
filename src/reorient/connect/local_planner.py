"""CONNECT: the local planner between two subgoals (paper IV-B, Fig. 9).

``connect(hand, C_A, R_B, x_B)`` runs GENERATE_TRAJ (eq. (13)) and INVERSE_PROBLEM:

1. Kinematic pass. The state ``(theta, eta)`` is integrated over ``[0, dT]`` by
   classical RK4 at a fixed step, with ``theta_dot = J_A^# G_A^T V_O`` (eq. (6)) and
   ``eta_dot`` from Montana's equations (eq. (4)). After every step the contacts are
   re-projected onto the geometric contact and the joint angles are corrected by a
   minimum-norm step that closes the normal gap, so drift cannot accumulate. Each
   sample is checked; the pass stops at the first failure (that is where the
   planner spends its time, so failing early matters). The step loop runs compiled
   (:mod:`reorient.connect.kinematic_kernel`), calling MuJoCo's C functions on the hand's own
   model and data (:mod:`reorient.model.mujoco_native`).
2. Dynamic pass (only after the kinematic pass succeeds): object and hand
   equations of motion (eqs. (9)-(12)), friction-feasible contact forces and joint
   torques, see :mod:`reorient.connect.dynamics`.

Every failure carries a :class:`~reorient.connect.checks.FailureReason` and the time at which it
happened; the conditions, thresholds and reasons are the table
:data:`reorient.connect.checks.CONDITIONS`,
the result types are in :mod:`reorient.connect.segments`.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import NDArray

from reorient.connect import checks
from reorient.connect import kinematic_kernel as kk
from reorient.connect.checks import FailureReason
from reorient.connect.dynamics import dynamic_pass
from reorient.connect.segments import (
    PLAN_FRICTION_MARGIN,
    ConnectResult,
    ConnectSettings,
    Failure,
    Samples,
)
from reorient.model.configuration import Configuration
from reorient.model.contact_kinematics import (
    ContactPair,
    contact_system,
    rechart_if_needed,
)

__all__ = [
    "PLAN_FRICTION_MARGIN",
    "ConnectResult",
    "ConnectSettings",
    "Failure",
    "FailureReason",
    "Samples",
    "connect",
    "kinematic_pass",
    "warm_up",
]
from reorient.connect.trajectory import ObjectTrajectory
from reorient.model.hand_model import HandModel

FloatArray = NDArray[np.float64]


def connect(
    hand: HandModel,
    start: Configuration,
    R_base_goal: FloatArray,
    p_base_goal: FloatArray,
    settings: ConnectSettings | None = None,
) -> ConnectResult:
    """CONNECT(C_A, (R_B, x_B)): try to move the object from C_A to the pose (R_B, x_B).

    Args:
        hand: the model (its MjData is used as scratch space).
        start: C_A.
        R_base_goal: shape (3, 3), R_B.
        p_base_goal: shape (3,), x_B [m].
        settings: thresholds and integrator settings.

    Returns:
        The connection result; ``result.end`` is C_B on success.
    """
    settings = settings or ConnectSettings()
    trajectory = ObjectTrajectory.between(
        start.R_base_object, start.p_base_object, R_base_goal, p_base_goal, settings.segment_time
    )
    result = kinematic_pass(hand, start, trajectory, settings)
    if not result.success or not settings.dynamics:
        return result
    return dynamic_pass(hand, result, trajectory, settings)


def _failure_from_kernel(
    hand: HandModel, code: FloatArray, eta: FloatArray, collision_margin: float
) -> Failure:
    """The Failure for the kernel's (code, t, a, b); ``eta`` the state at the failing sample.

    A collision farther apart than ``collision_margin`` [m] is a pair the between-sample
    check could not prove clear (:func:`reorient.connect.kinematic_kernel.between_samples`).
    """
    reason = checks.reason_of_code(int(code[0]))
    t, a, b = float(code[1]), float(code[2]), float(code[3])
    if reason is FailureReason.JOINT_RANGE:
        detail = f"joint {hand.joint_names[int(a)]} at {math.degrees(b):.2f} deg"
    elif reason is FailureReason.CONTACT_LEFT_PLATE:
        i = int(a)
        detail = f"contact {i} at ({eta[i, 2]:.4f}, {eta[i, 3]:.4f}) m on its plate"
    elif reason is FailureReason.SINGULAR:
        detail = f"cond(J_A) = {a:.3g}"
    elif reason is FailureReason.UNSOLVABLE:
        detail = f"residual {a:.3g}"
    elif reason is FailureReason.CONTACT_LOST:
        when = "after the drift correction" if b == 1.0 else "before the drift correction"
        detail = f"normal gap {a:.3g} m {when}"
    elif reason is FailureReason.WORKSPACE:
        detail = f"object {a:.4f} m from the centre"
    elif reason is FailureReason.UNRESOLVED_STEP:
        detail = f"theta_dot changes by {a:.3g} rad/s over the finest step"
    else:
        g1, g2 = hand.checked_geom_pairs[int(a)]
        detail = f"{g1} and {g2} at distance {b:.4g} m"
        if b > collision_margin:
            detail += " (not proven clear between samples: unresolved)"
    return Failure(reason, t, detail)


#: The conditions the kernel records per sample (its metrics columns, in order).
_KERNEL_METRICS = checks.kernel_metrics()
assert [c.metric_column for c in _KERNEL_METRICS] == list(range(kk.N_METRICS))

_WARMED_UP = False


def warm_up(hand: HandModel, start: Configuration) -> float:
    """Compile CONNECT's kernels, or load them from numba's on-disk cache; once per process.

    The first run after installing compiles them (about 30 s on a 2-core machine); later
    processes load them in about a second. :func:`reorient.search.subgoal_planner.generate_subgoal`
    calls this before it starts its clock, so plan wall times never include compilation.

    Args:
        hand: the model; start: a valid configuration of it (e.g. the task's C_init).

    Returns:
        The seconds spent (0 when already done in this process).
    """
    global _WARMED_UP
    if _WARMED_UP:
        return 0.0
    started = time.perf_counter()
    # A small turn about the start: both passes run (their results do not matter).
    c, s = math.cos(0.01), math.sin(0.01)
    R_B = start.R_base_object @ np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    settings = ConnectSettings(dynamics=False)
    trajectory = ObjectTrajectory.between(
        start.R_base_object, start.p_base_object, R_B, start.p_base_object, settings.segment_time
    )
    dynamic_pass(hand, kinematic_pass(hand, start, trajectory, settings), trajectory, settings)
    _WARMED_UP = True
    return time.perf_counter() - started


def kinematic_pass(
    hand: HandModel, start: Configuration, trajectory: ObjectTrajectory, settings: ConnectSettings
) -> ConnectResult:
    """Integrate the kinematic inverse problem along ``trajectory`` and check every sample.

    RK4 at ``settings.steps`` steps; a step is redone as two half steps (at most
    ``max_halvings`` levels) when its end is farther than ``gap_tolerance`` from tangency
    (fast rolling near a singular finger pose) or theta_dot changes by more than
    ``max_qd_change`` over it, so that the recorded samples resolve the motion. Every
    accepted step end is re-charted, corrected, checked and recorded. The loop runs
    compiled (:mod:`reorient.connect.kinematic_kernel`); it returns here only to re-chart.
    """
    s = settings
    contacts = start.contacts
    system = contact_system(hand, contacts)
    native = hand.native()
    n, nq = len(contacts), hand.n_joints
    h = s.segment_time / s.steps
    stack = np.zeros((s.steps + s.max_halvings + 2, 3))
    for i, k in enumerate(reversed(range(s.steps))):
        stack[i] = (k * h, h, 0.0)
    io = np.array([s.steps, 0, kk.START, 0], dtype=np.int64)
    capacity = 1 + s.steps * 2**s.max_halvings
    rec_t = np.empty(capacity)
    rec_y = np.empty((capacity, nq + 5 * n))
    rec_out = np.empty((capacity, nq + 29 * n))
    rec_pose = np.empty((capacity, 18))
    rec_metrics = np.empty((capacity, kk.N_METRICS))
    code = np.zeros(4)
    y = np.concatenate((start.q, np.ravel(start.eta))).astype(np.float64)
    clock = np.zeros(1)
    center = s.workspace_center if s.workspace_center is not None else trajectory.p_base_start
    cfg = np.array([
        s.plate_margin, s.max_condition, s.residual_tolerance, s.gap_tolerance, s.max_qd_change,
        center[0], center[1], center[2], s.workspace_radius, s.collision_margin,
        s.between_resolution, s.tangency_tolerance,
    ], dtype=np.float64)  # fmt: skip
    icfg = np.array([s.max_halvings, s.collision_every, int(s.correct_drift),
                     int(s.between_samples), int(s.strict_steps)], dtype=np.int64)  # fmt: skip
    traj = trajectory.packed()
    lo = np.ascontiguousarray(hand.joint_range[:, 0])
    hi = np.ascontiguousarray(hand.joint_range[:, 1])
    charts: list[tuple[int, tuple[ContactPair, ...]]] = [(0, contacts)]
    while True:
        status = kk.run_kinematic_pass(
            native.model, native.data, native.qpos, native.hand_qpos, native.object_qpos,
            native.quat, native.geom_xmat, native.geom_xpos, native.xpos, native.geom_rbound,
            native.geom_swept, native.geom_levers, native.xanchor, native.xaxis,
            native.hand_joint_ids, native.hand_joint_hinge, native.checked_pairs,
            native.hand_dofs, system.jacp_body, system.jacr_body, lo, hi,
            system.kinds, system.static, system.finger_geoms, system.finger_bodies,
            system.chart_limits, traj, cfg, icfg,
            system.n_rows, y, clock, stack, io, rec_t, rec_y, rec_out, rec_pose, rec_metrics,
            code,
        )  # fmt: skip
        if status != kk.RECHART:
            break
        eta = y[nq:].reshape(n, 5)
        new = list(contacts)
        for i, pair in enumerate(contacts):
            new[i], eta[i] = rechart_if_needed(pair, eta[i])
        contacts = tuple(new)
        system = contact_system(hand, contacts)
        charts.append((int(io[1]), contacts))
    count = int(io[1])
    per_sample: list[tuple[ContactPair, ...]] = []
    for j, (first, pairs) in enumerate(charts):
        stop = charts[j + 1][0] if j + 1 < len(charts) else count
        per_sample.extend([pairs] * (stop - first))
    samples = _samples_from_records(
        count, nq, n, rec_t, rec_y, rec_out, rec_pose, tuple(per_sample)
    )
    metrics = rec_metrics[:count]
    worst = {}
    for c in _KERNEL_METRICS:
        column = metrics[:, c.metric_column]
        worst[str(c.worst)] = float(column.max() if c.worst_is_max else column.min())
    if status == kk.FAILED:
        failure = _failure_from_kernel(hand, code, samples.eta[-1], s.collision_margin)
        return ConnectResult(False, failure, samples, None, worst, int(io[3]))
    R_end, x_end = trajectory.pose(s.segment_time)
    end = Configuration(R_end, x_end, samples.q[-1].copy(), samples.eta[-1].copy(), contacts)
    return ConnectResult(True, None, samples, end, worst, int(io[3]))


def _samples_from_records(
    count: int, nq: int, n: int, rec_t: FloatArray, rec_y: FloatArray, rec_out: FloatArray,
    rec_pose: FloatArray, contacts: tuple[tuple[ContactPair, ...], ...],
) -> Samples:  # fmt: skip
    """The Samples of the first ``count`` recorded rows (copies)."""
    geo = rec_out[:count, nq + 5 * n :].reshape(count, n, 24)
    pose = rec_pose[:count]
    return Samples(
        t=rec_t[:count].copy(),
        R_base_object=pose[:, 0:9].reshape(count, 3, 3).copy(),
        p_base_object=pose[:, 9:12].copy(),
        q=rec_y[:count, :nq].copy(),
        qd=rec_out[:count, :nq].copy(),
        eta=rec_y[:count, nq:].reshape(count, n, 5).copy(),
        contact_points=geo[:, :, 0:3].copy(),
        contact_frames=geo[:, :, 3:12].reshape(count, n, 3, 3).copy(),
        V_object=pose[:, 12:18].copy(),
        slip=geo[:, :, 22:24].copy(),
        contacts=contacts,
    )
