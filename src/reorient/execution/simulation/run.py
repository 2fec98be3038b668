"""``simulate_plan``: run a plan in MuJoCo with a controller, monitor it, measure it."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.errors import ReorientError
from reorient.execution.controllers import (
    CONTROLLERS,
    DEFAULT_CONTROLLER,
    ObjectGains,
    ObjectPoseCorrection,
    control_torques,
)
from reorient.execution.simulation.physics import (
    NO_PERTURBATION,
    ContactParameters,
    ContactSnapshot,
    PDGains,
    Perturbation,
    PhysicsRun,
    stable_gains,
)
from reorient.execution.simulation.reference import (
    check_playable,
    planned_orientation,
    planned_position,
    reference_at,
)
from reorient.execution.simulation.result import SimulationResult
from reorient.plans.plan_file import PlanFile

FloatArray = NDArray[np.float64]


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


def step_times(plan: PlanFile, timestep: float, hold_time: float = 0.0) -> FloatArray:
    """Times of the integration steps of :func:`simulate_plan`'s run of ``plan``.

    Step k is at ``t_0 + k dt``, for k = 0 .. n with ``n = round((t_end - t_0 + hold) / dt)``
    (the state of step k is the one before its control; the last step is not integrated).

    Args:
        plan: the plan (its first and last sample times t_0, t_end [s]).
        timestep: the integration step dt [s] (:attr:`PhysicsRun.timestep`).
        hold_time: the time the last sample is held after t_end [s].

    Returns:
        shape (n + 1,), the step times [s].
    """
    t0 = float(plan.t[0])
    n_steps = int(round((float(plan.t[-1]) - t0 + hold_time) / timestep))
    return t0 + timestep * np.arange(n_steps + 1, dtype=np.float64)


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
        plan: a successful plan read by :func:`reorient.plans.plan_file.read_plan`.
        controller: ``"ff"`` (planned torques only), ``"pd"`` (joint PD tracking of the
            planned q, qd only), ``"ff+pd"`` (both; default) or ``"ff+pd+object"`` (both,
            the PD reference corrected from the object's measured pose,
            :mod:`reorient.execution.controllers`).
        torque_scale: factor on the feedforward torques (1 = as planned, 0 = none).
        gains: PD gains; if None, :class:`PDGains` defaults capped for the hand's inertia
            (:func:`stable_gains`).
        contact: MuJoCo contact and integrator options; :class:`ContactParameters` if None.
        monitor: failure thresholds and the recording rate; defaults if None.
        hold_time: extra time at the end with the last sample held [s], >= 0.
        perturbation: model errors of the simulated world (none by default).
        object_gains: gains of ``ff+pd+object``; :class:`ObjectGains` defaults if None.
        observer: called as ``observer(k, run)`` at every integration step k, after
            ``mj_step1`` (the state of step k at ``step_times(plan, run.timestep,
            hold_time)[k]``, before its control); returning True ends the run there (the
            result then covers the steps run). It must not change the state: it is the
            loop's recording hook, :func:`reorient.execution.playback.simulation_track`
            records the states of its track with it.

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
    times = step_times(plan, dt, hold_time)
    n_steps = times.size - 1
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
