"""CONNECT: the local planner between two subgoals (paper IV-B, Fig. 9).

``connect(hand, C_A, R_B, x_B)`` runs GENERATE_TRAJ (eq. (13)) and INVERSE_PROBLEM:

1. Kinematic pass. The state ``(theta, eta)`` is integrated over ``[0, dT]`` by
   classical RK4 at a fixed step, with ``theta_dot = J_A^# G_A^T V_O`` (eq. (6)) and
   ``eta_dot`` from Montana's equations (eq. (4)). After every step the contacts are
   re-projected onto the geometric contact and the joint angles are corrected by a
   minimum-norm step that closes the normal gap, so drift cannot accumulate. Each
   sample is checked; the pass stops at the first failure (that is where the
   planner spends its time, so failing early matters). The step loop runs compiled
   (:mod:`reorient.kinematic_kernel`), calling MuJoCo's C functions on the hand's own
   model and data (:mod:`reorient.mujoco_native`).
2. Dynamic pass (only after the kinematic pass succeeds): object and hand
   equations of motion (eqs. (9)-(12)), friction-feasible contact forces and joint
   torques, see :mod:`reorient.dynamics`.

Every failure carries a :class:`FailureReason` and the time at which it happened.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from reorient import kinematic_kernel as kk
from reorient.configuration import Configuration
from reorient.contact_forces import DEFAULT_MIN_NORMAL_FORCE
from reorient.contact_kinematics import (
    ContactPair,
    contact_system,
    rechart_if_needed,
)
from reorient.errors import ReorientError
from reorient.hand_model import HandModel
from reorient.trajectory import ObjectTrajectory

FloatArray = NDArray[np.float64]


class FailureReason(enum.Enum):
    """Why a connection failed (the value is the text used in reports and plan files)."""

    CONTACT_LEFT_PLATE = "contact left plate"
    JOINT_RANGE = "joint range exceeded"
    SINGULAR = "J_A near singular"
    UNSOLVABLE = "eq. (6) not solvable"
    CONTACT_LOST = "contact lost"
    COLLISION = "collision"
    WORKSPACE = "object outside workspace"
    NO_FORCES = "no friction-feasible contact forces"
    TORQUE_LIMIT = "torque limit"
    UNRESOLVED_STEP = "step unresolved after the last halving"


#: The friction margin ``reorient plan`` and ``reorient bench`` use by default (chosen by
#: measurement, docs/contact_forces.md); ConnectSettings' own default stays 0 (the paper).
PLAN_FRICTION_MARGIN = 0.4


@dataclass(frozen=True)
class ConnectSettings:
    """Numerical settings and validity thresholds of CONNECT (documented in docs/connect.md).

    Attributes:
        segment_time: dT [s].
        steps: RK4 steps per segment (samples are taken at every step, and at the
            half steps where a step is refined).
        plate_margin: the contact must stay this far [m] inside the plate's edge.
        max_condition: largest allowed condition number of J_A.
        residual_tolerance: largest allowed residual of eq. (6) [m/s].
        gap_tolerance: largest normal gap/penetration [m] before correction ("contact lost").
        collision_margin: other geoms closer than this [m] count as a collision.
        collision_every: check collisions every this many steps (and at the end).
        workspace_center: centre of the object's positional workspace (ball) [m]; None:
            the segment's start position (the planner passes x_init).
        workspace_radius: its radius [m].
        correct_drift: re-project contacts and close gaps after every step.
        max_halvings: a step that drifts off the contact by more than ``gap_tolerance``, or
            over which theta_dot changes by more than ``max_qd_change`` [rad/s], is redone
            in halves, at most this many times (down to dT / steps / 2^max_halvings); the
            samples then follow the finer steps.
        max_qd_change: see ``max_halvings``.
        dynamics: run the dynamic pass after a successful kinematic pass.
        friction_margin: fraction ``s`` of the friction cone held in reserve, in [0, 1): the
            planned contact forces satisfy ``|f_t| <= (1 - s) mu f_n`` (the contact-force QP
            is solved with ``mu_plan = (1 - s) mu``). 0 is the paper's planner.
        min_normal_force: the least push of every finger into the object [N] (the QP's
            ``f_min``).
        normal_force_ratio: a further lower bound on every normal force, relative to the
            object's weight: ``f_n >= normal_force_ratio * m |g|``; the larger of the two
            bounds applies.
        between_samples: check joint ranges and collisions between consecutive samples
            too: the joint ranges on the exact extrema of the cubic Hermite interpolant of
            (theta, theta_dot), collisions at sub-samples no joint moves more than
            ``between_resolution`` [rad] apart (``validate`` and ``simulate`` follow the
            same interpolant). On the paper's task (seeds 0-5) the plans are the same bit
            for bit with and without; only the reasons some rejected candidates fail
            under change (docs/connect.md).
        between_resolution: see ``between_samples`` [rad].
        strict_steps: a step over which theta_dot still changes by more than
            ``max_qd_change`` after ``max_halvings`` halvings fails ("step unresolved after
            the last halving") instead of being accepted.
    """

    segment_time: float = 1.0
    steps: int = 10
    plate_margin: float = 0.002
    max_condition: float = 200.0
    residual_tolerance: float = 1e-8
    gap_tolerance: float = 1e-5
    collision_margin: float = 0.0
    collision_every: int = 1
    workspace_center: tuple[float, float, float] | None = None
    workspace_radius: float = 0.06
    correct_drift: bool = True
    dynamics: bool = True
    max_halvings: int = 4
    max_qd_change: float = 0.5
    friction_margin: float = 0.0
    min_normal_force: float = DEFAULT_MIN_NORMAL_FORCE
    normal_force_ratio: float = 0.0
    between_samples: bool = True
    between_resolution: float = 0.01
    strict_steps: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.segment_time) and self.segment_time > 0):
            raise ReorientError(f"segment time must be positive, got {self.segment_time!r}")
        if self.steps < 1:
            raise ReorientError(f"steps must be >= 1, got {self.steps}")
        if not (math.isfinite(self.friction_margin) and 0.0 <= self.friction_margin < 1.0):
            raise ReorientError(
                f"friction margin must be within [0, 1), got {self.friction_margin!r}"
            )
        if not (math.isfinite(self.between_resolution) and self.between_resolution > 0.0):
            raise ReorientError(
                f"between-sample resolution must be > 0 rad, got {self.between_resolution!r}"
            )
        for name in ("min_normal_force", "normal_force_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ReorientError(f"{name.replace('_', ' ')} must be >= 0, got {value!r}")

    def planning_friction(self, mu: float) -> float:
        """The friction coefficient the contact-force QP uses: ``(1 - s) mu``."""
        return mu if self.friction_margin == 0.0 else (1.0 - self.friction_margin) * mu

    def normal_force_bound(self, weight: float) -> float:
        """The least normal force [N] for an object of ``weight`` [N]."""
        return max(self.min_normal_force, self.normal_force_ratio * weight)


@dataclass(frozen=True)
class Failure:
    """A failed validity condition: reason, time [s] within the segment and detail text."""

    reason: FailureReason
    time: float
    detail: str


@dataclass(frozen=True)
class Samples:
    """The time samples of one segment (N samples, first at t = 0, last at t = dT).

    Attributes:
        t: (N,) [s]; R_base_object: (N, 3, 3); p_base_object: (N, 3) [m];
        q, qd, qdd: (N, n_joints) [rad, rad/s, rad/s^2]; eta: (N, n_c, 5);
        contact_points: (N, n_c, 3) base frame [m]; contact_frames: (N, n_c, 3, 3) {Oi};
        V_object: (N, 6), Vdot_object: (N, 6);
        slip: (N, n_c, 2) tangential slip velocity of sliding contacts in {Oi} [m/s];
        forces_base, forces_contact: (N, n_c, 3) [N] force of finger on object (dynamic pass);
        torques: (N, n_joints) [N m] (dynamic pass).
    """

    t: FloatArray
    R_base_object: FloatArray
    p_base_object: FloatArray
    q: FloatArray
    qd: FloatArray
    eta: FloatArray
    contact_points: FloatArray
    contact_frames: FloatArray
    V_object: FloatArray
    slip: FloatArray
    qdd: FloatArray | None = None
    Vdot_object: FloatArray | None = None
    forces_base: FloatArray | None = None
    forces_contact: FloatArray | None = None
    torques: FloatArray | None = None
    contacts: tuple[tuple[ContactPair, ...], ...] = ()


@dataclass(frozen=True)
class ConnectResult:
    """What a connection attempt returns.

    Attributes:
        success: True when the whole segment is kinematically (and, when enabled,
            dynamically) valid.
        failure: the first failed condition, or None.
        samples: the samples up to the failure (all of them on success).
        end: the end configuration C_B (None on failure).
        worst: worst value of every checked quantity over the samples, by name.
        integration_steps: RK4 steps the kinematic pass took, including steps it redid
            in halves (the refinement).
    """

    success: bool
    failure: Failure | None
    samples: Samples
    end: Configuration | None
    worst: dict[str, float] = field(default_factory=dict)
    integration_steps: int = 0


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
    from reorient.dynamics import dynamic_pass  # the dynamic pass needs the kinematic samples

    return dynamic_pass(hand, result, trajectory, settings)


_FAILURE_CODES = {
    kk.F_JOINT_RANGE: FailureReason.JOINT_RANGE,
    kk.F_LEFT_PLATE: FailureReason.CONTACT_LEFT_PLATE,
    kk.F_SINGULAR: FailureReason.SINGULAR,
    kk.F_UNSOLVABLE: FailureReason.UNSOLVABLE,
    kk.F_CONTACT_LOST: FailureReason.CONTACT_LOST,
    kk.F_WORKSPACE: FailureReason.WORKSPACE,
    kk.F_COLLISION: FailureReason.COLLISION,
    kk.F_UNRESOLVED: FailureReason.UNRESOLVED_STEP,
}


def _failure_from_kernel(hand: HandModel, code: FloatArray, eta: FloatArray) -> Failure:
    """The Failure for the kernel's (code, t, a, b); ``eta`` the state at the failing sample."""
    reason = _FAILURE_CODES[int(code[0])]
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
        detail = f"normal gap {a:.3g} m"
    elif reason is FailureReason.WORKSPACE:
        detail = f"object {a:.4f} m from the centre"
    elif reason is FailureReason.UNRESOLVED_STEP:
        detail = f"theta_dot changes by {a:.3g} rad/s over the finest step"
    else:
        g1, g2 = hand.checked_geom_pairs[int(a)]
        detail = f"{g1} and {g2} at distance {b:.4g} m"
    return Failure(reason, t, detail)


_WARMED_UP = False


def warm_up(hand: HandModel, start: Configuration) -> float:
    """Compile CONNECT's kernels, or load them from numba's on-disk cache; once per process.

    The first run after installing compiles them (about 30 s on a 2-core machine); later
    processes load them in about a second. :func:`reorient.subgoal_planner.generate_subgoal`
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
    from reorient.dynamics import dynamic_pass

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
    compiled (:mod:`reorient.kinematic_kernel`); it returns here only to re-chart.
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
        s.between_resolution,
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
            native.checked_pairs, native.hand_dofs, system.jacp_body, system.jacr_body, lo, hi,
            system.kinds, system.static, system.plate_geoms, system.plate_bodies,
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
    worst = {
        "joint_range_excess_rad": float(metrics[:, 0].max()),
        "plate_edge_distance_m": float(metrics[:, 1].min()),
        "condition_J_A": float(metrics[:, 2].max()),
        "eq6_residual": float(metrics[:, 3].max()),
        "gap_before_correction_m": float(metrics[:, 4].max()),
    }
    if status == kk.FAILED:
        failure = _failure_from_kernel(hand, code, samples.eta[-1])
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
