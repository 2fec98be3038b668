"""The plan as the reference a controller tracks: joint angles, rates and torques at any
time by the plan's own cubic Hermite interpolant, the planned object pose, and what a plan
needs to be played."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reorient import so3
from reorient.errors import ReorientError
from reorient.plans.plan_file import PlanFile

FloatArray = NDArray[np.float64]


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
