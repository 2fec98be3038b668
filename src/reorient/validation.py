"""``reorient validate``: re-check a plan file against the model embedded in it.

Independent of how the plan was made: every check recomputes its quantity from the
file's samples and the embedded MJCF through MuJoCo. The object's twist and
acceleration at each sample come from eq. (13) between the file's consecutive
subgoals (the plan's definition), after checking that the file's object poses follow
it. Checks and thresholds:

========================  ===========================================================
start / goal poses        first / last sample = C_init / (R_goal, x_goal): 1e-9 rad, m
trajectory (eq. 13)       object poses between subgoals follow GENERATE_TRAJ: 1e-9
tangency                  MuJoCo's plate-object distance: |d| <= 1e-5 m
contact on the finger     a plate: within the face rectangle; a curved tip: on its surface
rolling                   relative velocity of the two material points: <= 1e-6 m/s
force balance (eq. 11)    sum of contact wrenches = M_O Vdot + h_O: <= 1e-6 (N, N m)
friction cones (eq. 7)    |f_t| <= (1 - s) mu f_n, f_n >= 0 along the plate normal: 1e-8 N
                          (s = the plan's friction margin, task.friction_margin; 0 = eq. 7)
normal force margin       f_n >= the plan's task.min_normal_force_N: 1e-8 N
torques (eq. 12)          file torques = MuJoCo's mj_inverse with the contact forces: 1e-6
sample grid               every multiple of the regular step dT/N present in each segment
q = integral of qd        cubic Hermite rule between samples: 1e-3 rad
torque limits             |tau| <= the actuators' force range
joint ranges              q within the joints' ranges
collisions                no contact other than the plate-object ones (MuJoCo)
========================  ===========================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.dynamics import object_bias
from reorient.errors import PlanFileError, ReorientError
from reorient.hand_model import HandModel
from reorient.plan_file import PlanFile
from reorient.trajectory import ObjectTrajectory

FloatArray = NDArray[np.float64]

POSE_TOLERANCE = 1e-9
TANGENCY_TOLERANCE = 1e-5
ROLLING_TOLERANCE = 1e-6
BALANCE_TOLERANCE = 1e-6
CONE_TOLERANCE = 1e-8
TORQUE_TOLERANCE = 1e-6
#: q = integral of qd between samples: the cubic Hermite rule errs by h^5 |q^(5)| / 720 plus
#: the planner's drift corrections (about 1e-8 rad per step); at the planner's 0.1 s samples
#: we measured up to 3e-4 rad on found plans. 1e-3 rad still exposes an edited joint angle or
#: velocity of a few milliradians.
HERMITE_TOLERANCE = 1e-3


@dataclass(frozen=True)
class CheckResult:
    """One validity check: its worst value over the samples and whether it passed."""

    name: str
    worst: float
    limit: float
    unit: str
    passed: bool
    detail: str = ""


def _check(name: str, worst: float, limit: float, unit: str, detail: str = "") -> CheckResult:
    passed = bool(np.isfinite(worst) and worst <= limit)
    return CheckResult(name, float(worst), float(limit), unit, passed, detail)


def _segment_trajectories(plan: PlanFile) -> list[ObjectTrajectory]:
    subgoals = plan.data["subgoals"]
    dT = float(plan.task["segment_time"])
    return [
        ObjectTrajectory.between(a["R"], a["x"], b["R"], b["x"], dT)
        for a, b in zip(subgoals[:-1], subgoals[1:], strict=True)
    ]


def _local_time(plan: PlanFile, k: int) -> float:
    dT = float(plan.task["segment_time"])
    return float(plan.t[k] - plan.segment[k] * dT)


def validate_plan_file(plan: PlanFile) -> list[CheckResult]:
    """Run every check on a successful plan file.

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
    segments = _segment_trajectories(plan)
    if int(plan.segment.max()) + 1 != len(segments):
        raise PlanFileError(
            f"the trajectory has {int(plan.segment.max()) + 1} segments "
            f"but the chain of subgoals has {len(segments)}"
        )
    results = [*_pose_checks(plan, segments), *_time_checks(plan)]
    results.extend(_sample_checks(plan, hand, segments))
    return results


def _pose_checks(plan: PlanFile, segments: list[ObjectTrajectory]) -> list[CheckResult]:
    task = plan.task
    R0 = so3.quat_to_matrix(plan.object_quat[0])
    Rn = so3.quat_to_matrix(plan.object_quat[-1])
    start = max(
        so3.geodesic_angle(R0, np.asarray(task["R_init"])),
        float(np.max(np.abs(plan.object_pos[0] - np.asarray(task["x_init"])))),
        float(np.max(np.abs(plan.q[0] - np.asarray(task["q_init"])))),
    )
    goal = max(
        so3.geodesic_angle(Rn, np.asarray(task["R_goal"])),
        float(np.max(np.abs(plan.object_pos[-1] - np.asarray(task["x_goal"])))),
    )
    traj_err = 0.0
    for k in range(plan.n_samples):
        R, x = segments[int(plan.segment[k])].pose(_local_time(plan, k))
        R_file = so3.quat_to_matrix(plan.object_quat[k])
        traj_err = max(
            traj_err, so3.geodesic_angle(R, R_file), float(np.max(np.abs(x - plan.object_pos[k])))
        )
    return [
        _check("start pose = C_init", start, POSE_TOLERANCE, "rad|m"),
        _check("goal pose reached", goal, POSE_TOLERANCE, "rad|m"),
        _check("object follows eq. (13)", traj_err, POSE_TOLERANCE, "rad|m"),
    ]


def _time_checks(plan: PlanFile) -> list[CheckResult]:
    """The samples' times and the joint trajectory between them.

    * Regular grid: within each segment the local times must increase strictly, start at 0,
      end at dT and contain every multiple of the regular step dT / N (N from the median
      spacing; refined steps add samples between them). A dropped sample leaves a hole.
    * q is the integral of qd: over every interval, the cubic Hermite rule
      ``q1 - q0 = h (qd0 + qd1) / 2 + h^2 (qdd0 - qdd1) / 12`` holds to ``HERMITE_TOLERANCE``
      (its own error is h^5 q^(5) / 720, up to ~3e-4 rad at the planner's 0.1 s samples).
    """
    dT = float(plan.task["segment_time"])
    grid_error = 0.0
    where = ""
    spacing = np.diff(plan.t)[plan.segment[1:] == plan.segment[:-1]]
    base = float(np.median(spacing)) if spacing.size else dT
    # The planner's regular steps per segment (recorded since the file format gained it;
    # older files: guessed from the median spacing, which refined half steps can halve).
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
    return [
        _check("sample times on the segment grid", grid_error, 1e-9, "s", where),
        _check("q = integral of qd (Hermite)", hermite, HERMITE_TOLERANCE, "rad", where_h),
    ]


def _sample_checks(
    plan: PlanFile, hand: HandModel, segments: list[ObjectTrajectory]
) -> list[CheckResult]:
    mu = (1.0 - plan.friction_margin) * hand.friction
    f_min = plan.min_normal_force
    half = hand.plate_half_size
    plates = [int(hand.model.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_BOX)
              for g in hand.plate_geom_ids]  # fmt: skip
    n_c = plan.contact_points.shape[1]
    worst = {k: -math.inf for k in (
        "tangency", "plate", "surface", "rolling", "balance", "cone", "normal", "f_min",
        "torque_err", "torque_ratio", "joint", "collision")}  # fmt: skip
    where: dict[str, str] = {}

    def note(key: str, value: float, k: int, extra: str = "") -> None:
        if value > worst[key]:
            worst[key] = value
            where[key] = f"t = {plan.t[k]:.3f} s{extra}"

    lo, hi = hand.joint_range[:, 0], hand.joint_range[:, 1]
    for k in range(plan.n_samples):
        seg = segments[int(plan.segment[k])]
        t = _local_time(plan, k)
        R = so3.quat_to_matrix(plan.object_quat[k])
        x = plan.object_pos[k]
        V = seg.twist(t)
        Vdot = seg.acceleration(t)
        q, qd = plan.q[k], plan.qd[k]
        hand.set_state(q, R, x, qd=qd)
        note("joint", float(np.max(np.maximum(lo - q, q - hi))), k)
        hits = hand.unexpected_contacts(0.0)
        note("collision", 1.0 if hits else 0.0, k, f" ({hits[0][0]}-{hits[0][1]})" if hits else "")
        wrench = np.zeros(6)
        for i in range(n_c):
            p = plan.contact_points[k, i]
            f = plan.contact_forces[k, i]
            note("tangency", abs(hand.plate_object_distance(i)), k, f", contact {i}")
            R_bp, p_bp = hand.plate_pose(i)
            if plates[i]:
                local = R_bp.T @ (p - p_bp)
                outside = max(abs(local[0]) - half[0], abs(local[1]) - half[1],
                              abs(local[2] - half[2]))  # fmt: skip
                normal = R_bp[:, 2]  # the plate face's outward normal: the push direction
                note("plate", outside, k, f", contact {i}")
            else:  # a curved fingertip: on its surface, pushing along its normal there
                off, normal = hand.finger_surface_at(i, p)
                note("surface", off, k, f", contact {i}")
            jacp, _ = hand.point_jacobian(i, p)
            v_obj = V[0:3] + np.cross(V[3:6], p - x)
            note("rolling", float(np.linalg.norm(v_obj - jacp @ qd)), k, f", contact {i}")
            f_n = float(f @ normal)
            f_t = float(np.linalg.norm(f - f_n * normal))
            note("cone", f_t - mu * f_n, k, f", contact {i}")
            note("normal", -f_n, k, f", contact {i}")
            note("f_min", f_min - f_n, k, f", contact {i}")
            wrench[0:3] += f
            wrench[3:6] += np.cross(p - x, f)
        inertia = R @ hand.object_inertia @ R.T
        required = np.concatenate((hand.object_mass * Vdot[0:3], inertia @ Vdot[3:6]))
        required += object_bias(hand, R, V[3:6])
        note("balance", float(np.max(np.abs(wrench - required))), k)
        tau = hand.inverse_dynamics(
            q, qd, plan.qdd[k], plan.contact_points[k], plan.contact_forces[k]
        )
        note("torque_err", float(np.max(np.abs(tau - plan.torques[k]))), k)
        ratio = np.abs(plan.torques[k]) / hand.torque_limit
        note(
            "torque_ratio",
            float(np.max(ratio)),
            k,
            f", joint {hand.joint_names[int(np.argmax(ratio))]}",
        )
    for key in ("plate", "surface"):  # a hand without plates, or without curved tips
        if worst[key] == -math.inf:
            worst[key], where[key] = 0.0, "no such contact"
    table = (
        ("plate tangency |distance|", "tangency", TANGENCY_TOLERANCE, "m"),
        ("contact inside plate (excess)", "plate", 1e-9, "m"),
        ("contact on the curved fingertip |distance|", "surface", TANGENCY_TOLERANCE, "m"),
        ("rolling: material points move together", "rolling", ROLLING_TOLERANCE, "m/s"),
        ("object force balance eq. (11)", "balance", BALANCE_TOLERANCE, "N|N m"),
        (f"friction cone |f_t| - {mu / hand.friction:.3g} mu f_n", "cone", CONE_TOLERANCE, "N"),
        ("pushing contact -f_n", "normal", 0.0, "N"),
        (f"normal force margin {f_min:.3g} N - f_n", "f_min", CONE_TOLERANCE, "N"),
        ("torques = MuJoCo inverse dynamics", "torque_err", TORQUE_TOLERANCE, "N m"),
        ("torque / limit", "torque_ratio", 1.0, ""),
        ("joint range excess", "joint", 0.0, "rad"),
        ("other collisions", "collision", 0.0, ""),
    )
    return [_check(name, worst[key], limit, unit, where[key]) for name, key, limit, unit in table]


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
