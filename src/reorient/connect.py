"""CONNECT: the local planner between two subgoals (paper IV-B, Fig. 9).

``connect(hand, C_A, R_B, x_B)`` runs GENERATE_TRAJ (eq. (13)) and INVERSE_PROBLEM:

1. Kinematic pass. The state ``(theta, eta)`` is integrated over ``[0, dT]`` by
   classical RK4 at a fixed step, with ``theta_dot = J_A^# G_A^T V_O`` (eq. (6)) and
   ``eta_dot`` from Montana's equations (eq. (4)). After every step the contacts are
   re-projected onto the geometric contact and the joint angles are corrected by a
   minimum-norm step that closes the normal gap, so drift cannot accumulate. Each
   sample is checked; the pass stops at the first failure (that is where the
   planner spends its time, so failing early matters).
2. Dynamic pass (only after the kinematic pass succeeds): object and hand
   equations of motion (eqs. (9)-(12)), friction-feasible contact forces and joint
   torques, see :mod:`reorient.dynamics`.

Every failure carries a :class:`FailureReason` and the time at which it happened.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit
from numpy.typing import NDArray

from reorient.configuration import Configuration
from reorient.contact_kinematics import (
    ContactPair,
    ContactSystem,
    KinematicRates,
    rechart_if_needed,
)
from reorient.errors import ReorientError
from reorient.hand_model import HandModel
from reorient.surfaces import edge_kernel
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

    def __post_init__(self) -> None:
        if not (math.isfinite(self.segment_time) and self.segment_time > 0):
            raise ReorientError(f"segment time must be positive, got {self.segment_time!r}")
        if self.steps < 1:
            raise ReorientError(f"steps must be >= 1, got {self.steps}")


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
    """

    success: bool
    failure: Failure | None
    samples: Samples
    end: Configuration | None
    worst: dict[str, float] = field(default_factory=dict)


@njit(cache=True)
def gap_step(R_base_Fi: FloatArray, jacp: FloatArray, gaps: FloatArray) -> FloatArray:
    """The minimum-norm joint step that closes the normal gaps to first order.

    Rows ``a_i = z_Fi^T J_p,i`` (how joint motion moves plate i along its normal):
    ``dq = A^T (A A^T)^-1 gaps``. Shapes: (n_c, 3, 3), (n_c, 3, n_joints), (n_c,).
    """  # pragma: no cover - compiled
    n, nq = jacp.shape[0], jacp.shape[2]
    A = np.empty((n, nq))
    for i in range(n):
        for k in range(nq):
            A[i, k] = (R_base_Fi[i, 0, 2] * jacp[i, 0, k] + R_base_Fi[i, 1, 2] * jacp[i, 1, k]
                       + R_base_Fi[i, 2, 2] * jacp[i, 2, k])  # fmt: skip
    return A.T @ np.linalg.solve(A @ A.T, gaps)


@njit(cache=True)
def condition_number(J: FloatArray) -> float:
    """2-norm condition number of J (ratio of its extreme singular values)."""  # pragma: no cover
    sv = np.linalg.svd(J)[1]
    return sv[0] / sv[-1] if sv[-1] > 0.0 else np.inf


class _KinematicPass:
    """The kinematic part of INVERSE_PROBLEM for one segment."""

    def __init__(
        self,
        hand: HandModel,
        trajectory: ObjectTrajectory,
        contacts: tuple[ContactPair, ...],
        settings: ConnectSettings,
    ) -> None:
        self.hand = hand
        self.trajectory = trajectory
        self.settings = settings
        self._poses: dict[float, tuple[FloatArray, FloatArray, FloatArray]] = {}
        self._lo = np.ascontiguousarray(hand.joint_range[:, 0])
        self._hi = np.ascontiguousarray(hand.joint_range[:, 1])
        center = settings.workspace_center
        self._workspace_center = tuple(
            float(v) for v in (center if center is not None else trajectory.p_base_start)
        )
        self.set_contacts(contacts)

    def set_contacts(self, contacts: tuple[ContactPair, ...]) -> None:
        """Use these contact pairs (e.g. after a chart change)."""
        self.contacts = contacts
        self.modes = [c.mode for c in contacts]
        self.system = ContactSystem(self.hand, contacts)

    def pose(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(R, x, V_O) of the object at t; each time is computed once per segment."""
        cached = self._poses.get(t)
        if cached is None:
            R, x = self.trajectory.pose(t)
            cached = (R, x, self.trajectory.twist(t))
            self._poses[t] = cached
        return cached

    def evaluate(
        self, t: float, q: FloatArray, eta: FloatArray, want_condition: bool = False
    ) -> KinematicRates:
        """theta_dot (eq. (6)) and eta_dot (eq. (4)) at one state."""
        R, x, V = self.pose(t)
        return self.system.rates(self.hand, R, x, V, q, eta, want_condition)

    def rk4_step(
        self, t: float, h: float, q: FloatArray, eta: FloatArray, k1: KinematicRates
    ) -> tuple[FloatArray, FloatArray]:
        """One classical RK4 step of y = (theta, eta) from t to t + h; ``k1`` at (t, q, eta)."""
        nq = q.size
        shape = eta.shape
        y = np.concatenate((q, eta.ravel()))

        def rates(tt: float, yy: FloatArray) -> FloatArray:
            return self.evaluate(tt, yy[:nq], yy[nq:].reshape(shape)).ydot

        d1 = k1.ydot
        d2 = rates(t + 0.5 * h, y + (0.5 * h) * d1)
        d3 = rates(t + 0.5 * h, y + (0.5 * h) * d2)
        d4 = rates(t + h, y + h * d3)
        y = y + (h / 6.0) * (d1 + 2.0 * (d2 + d3) + d4)
        return y[:nq].copy(), y[nq:].reshape(shape).copy()

    def correct(
        self, t: float, q: FloatArray, eta: FloatArray, ev: KinematicRates
    ) -> tuple[FloatArray, FloatArray, float]:
        """Close the normal gaps by a minimum-norm joint step, then re-project the contacts.

        ``ev`` is the evaluation at (t, q, eta): its gaps and plate Jacobians give the
        step. The step is of the size of one step's integration error, so the rates in
        ``ev`` stay valid for the corrected state to that order.

        Returns:
            (corrected q, corrected eta, the largest |gap| [m] before correction).
        """
        gaps = np.ascontiguousarray(ev.gaps)
        q = q + gap_step(np.ascontiguousarray(ev.R_base_Fi), ev.jacp, gaps)
        R, x, _ = self.pose(t)
        eta, _ = self.system.project(self.hand, R, x, q, eta)
        return q, eta, float(np.max(np.abs(gaps)))

    def check(
        self,
        t: float,
        q: FloatArray,
        eta: FloatArray,
        ev: KinematicRates,
        gap: float,
        step: int,
        worst: dict[str, float],
    ) -> Failure | None:
        """The kinematic validity conditions at one sample (first failure wins)."""
        s = self.settings
        over = np.maximum(self._lo - q, q - self._hi)
        j = int(np.argmax(over))
        worst["joint_range_excess_rad"] = max(
            worst.get("joint_range_excess_rad", -math.inf), float(over[j])
        )
        if over[j] > 0.0:
            return Failure(
                FailureReason.JOINT_RANGE,
                t,
                f"joint {self.hand.joint_names[j]} at {math.degrees(q[j]):.2f} deg",
            )
        for i, pair in enumerate(self.contacts):
            edge = float(
                edge_kernel(pair.finger_surface.kind, pair.finger_surface.params(), eta[i, 2:4])
            )
            worst["plate_edge_distance_m"] = min(worst.get("plate_edge_distance_m", math.inf), edge)
            if edge < s.plate_margin:
                return Failure(
                    FailureReason.CONTACT_LEFT_PLATE,
                    t,
                    f"contact {i} at ({eta[i, 2]:.4f}, {eta[i, 3]:.4f}) m on its plate",
                )
        cond = ev.condition if ev.condition > 0.0 else float(np.linalg.cond(ev.J_A))
        worst["condition_J_A"] = max(worst.get("condition_J_A", 0.0), cond)
        if not cond < s.max_condition:
            return Failure(FailureReason.SINGULAR, t, f"cond(J_A) = {cond:.3g}")
        worst["eq6_residual"] = max(worst.get("eq6_residual", 0.0), ev.residual)
        if ev.residual > s.residual_tolerance:
            return Failure(FailureReason.UNSOLVABLE, t, f"residual {ev.residual:.3g}")
        worst["gap_before_correction_m"] = max(worst.get("gap_before_correction_m", 0.0), gap)
        if gap > s.gap_tolerance:
            return Failure(FailureReason.CONTACT_LOST, t, f"normal gap {gap:.3g} m")
        _, x, _ = self.pose(t)
        dist = math.dist(x, self._workspace_center)
        if dist > s.workspace_radius:
            return Failure(FailureReason.WORKSPACE, t, f"object {dist:.4f} m from the centre")
        if step % s.collision_every == 0 or t >= self.trajectory.duration:
            hits = self.hand.unexpected_contacts(s.collision_margin)
            if hits:
                g1, g2, d = hits[0]
                return Failure(FailureReason.COLLISION, t, f"{g1} and {g2} at distance {d:.4g} m")
        return None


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


def kinematic_pass(
    hand: HandModel, start: Configuration, trajectory: ObjectTrajectory, settings: ConnectSettings
) -> ConnectResult:
    """Integrate the kinematic inverse problem along ``trajectory`` and check every sample."""
    contacts = start.contacts
    kp = _KinematicPass(hand, trajectory, contacts, settings)
    h = settings.segment_time / settings.steps
    q = start.q.copy()
    eta = start.eta.copy()
    rec: dict[str, list[FloatArray]] = {
        k: [] for k in ("t", "R", "x", "q", "qd", "eta", "points", "frames", "V", "slip")
    }
    worst: dict[str, float] = {}
    charts: list[tuple[ContactPair, ...]] = []

    def record(t: float, ev: KinematicRates) -> None:
        R, x, V = kp.pose(t)
        rec["t"].append(np.array(t))
        rec["R"].append(R)
        rec["x"].append(x)
        rec["q"].append(q.copy())
        rec["qd"].append(ev.qd)
        rec["eta"].append(eta.copy())
        rec["points"].append(ev.points)
        rec["frames"].append(ev.R_base_Oi)
        rec["V"].append(V)
        rec["slip"].append(ev.slip)
        charts.append(contacts)

    def samples() -> Samples:
        return Samples(
            t=np.array(rec["t"]),
            R_base_object=np.array(rec["R"]),
            p_base_object=np.array(rec["x"]),
            q=np.array(rec["q"]),
            qd=np.array(rec["qd"]),
            eta=np.array(rec["eta"]),
            contact_points=np.array(rec["points"]),
            contact_frames=np.array(rec["frames"]),
            V_object=np.array(rec["V"]),
            slip=np.array(rec["slip"]),
            contacts=tuple(charts),
        )

    ev = kp.evaluate(0.0, q, eta, want_condition=True)
    failure = kp.check(0.0, q, eta, ev, 0.0, 0, worst)
    record(0.0, ev)

    def integrate(t: float, dt: float, depth: int) -> Failure | None:
        """RK4 from t to t + dt, in halves where one step is not accurate enough.

        A step is redone as two half steps (at most ``max_halvings`` levels) when its end
        is farther than ``gap_tolerance`` from tangency (fast rolling near a singular
        finger pose) or theta_dot changes by more than ``max_qd_change`` over it, so that
        the recorded samples resolve the motion. Every accepted step end is re-charted,
        corrected, checked and recorded.
        """
        nonlocal q, eta, ev, contacts
        q1, eta1 = kp.rk4_step(t, dt, q, eta, ev)
        end = kp.evaluate(t + dt, q1, eta1)
        if depth < settings.max_halvings and (
            float(np.max(np.abs(end.gaps))) > settings.gap_tolerance
            or float(np.max(np.abs(end.qd - ev.qd))) > settings.max_qd_change
        ):
            return integrate(t, 0.5 * dt, depth + 1) or integrate(t + 0.5 * dt, 0.5 * dt, depth + 1)
        q, eta, ev = q1, eta1, end
        ev.condition = condition_number(ev.J_A)
        t_end = t + dt
        changed = False
        for i, pair in enumerate(contacts):
            new_pair, eta[i] = rechart_if_needed(pair, eta[i])
            if new_pair is not pair:
                contacts = contacts[:i] + (new_pair,) + contacts[i + 1 :]
                changed = True
        if changed:
            kp.set_contacts(contacts)
            ev = kp.evaluate(t_end, q, eta, want_condition=True)
        gap = float(np.max(np.abs(ev.gaps)))
        if settings.correct_drift:
            q, eta, gap = kp.correct(t_end, q, eta, ev)
        found = kp.check(t_end, q, eta, ev, gap, len(rec["t"]), worst)
        record(t_end, ev)
        return found

    for k in range(settings.steps):
        if failure is not None:
            break
        failure = integrate(k * h, h, 0)
    if failure is not None:
        return ConnectResult(False, failure, samples(), None, worst)
    R_end, x_end = trajectory.pose(settings.segment_time)
    end = Configuration(R_end, x_end, q.copy(), eta.copy(), contacts)
    return ConnectResult(True, None, samples(), end, worst)
