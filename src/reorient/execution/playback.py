"""A plan, or its execution in MuJoCo's physics, as states at given times (issue 16).

``reorient video`` and ``reorient view`` both replay a plan: they need the system's state
(hand joint angles, object pose, contact points) at the times of their frames, not at the
plan's samples. This module gives those states as a :class:`Track`, for the plan itself
(:func:`plan_track`, by the interpolation ``reorient simulate`` uses as its reference) and for
its execution in MuJoCo's simulator (:func:`simulation_track`: the very run of
:func:`reorient.execution.simulation.simulate_plan`, whose step loop calls a recorder here that
keeps the states and contact points at the frame times).

Frames: ``base`` is the palm frame {U} = MuJoCo's world frame; contact points are in it.
Quaternions are (w, x, y, z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reorient import so3
from reorient.errors import ReorientError
from reorient.execution.simulation import (
    CONTROLLERS,
    DEFAULT_CONTROLLER,
    ContactParameters,
    PDGains,
    PhysicsRun,
    _intervals,
    check_playable,
    planned_orientation,
    planned_position,
    reference_at,
    simulate_plan,
    step_times,
)
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import PlanFile

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Track:
    """States of the hand and its object at K times.

    Attributes:
        source: ``"plan"`` or ``"simulation (<controller>)"``.
        t: shape (K,), times [s].
        segment: shape (K,), index of the plan's segment each time lies in (0-based; the
            segment ending at subgoal ``segment + 1``).
        q: shape (K, n_joints), hand joint angles [rad], in the order of the hand's
            ``joint_names``.
        object_quat: shape (K, 4), object orientation in the base frame (w, x, y, z).
        object_pos: shape (K, 3), object centre in the base frame [m].
        contact_points: shape (K, n_contacts, 3), contact points in the base frame [m]; NaN
            where a contact is absent (a simulated plate that does not touch the object).
        contact_fingers: shape (n_contacts,), the finger (plate) index of each contact.
        contact_forces: shape (K, n_contacts, 3), forces of the fingers ON the object in the
            base frame [N] (the plan's, linearly interpolated), or None (a simulation).
    """

    source: str
    t: FloatArray
    segment: NDArray[np.int64]
    q: FloatArray
    object_quat: FloatArray
    object_pos: FloatArray
    contact_points: FloatArray
    contact_fingers: tuple[int, ...]
    contact_forces: FloatArray | None = field(default=None, repr=False)

    @property
    def n_times(self) -> int:
        """Number of times K."""
        return int(self.t.size)

    def rotation(self, k: int) -> FloatArray:
        """``R_base_object`` at time index ``k``, shape (3, 3)."""
        return so3.quat_to_matrix(self.object_quat[k])


def contact_fingers(plan: PlanFile, hand: HandModel) -> tuple[int, ...]:
    """Finger index of each of the plan's contacts (``model.contact_geoms`` in plate order).

    Raises:
        ReorientError: a contact geom of the plan is not one of the hand's plates.
    """
    names = list(hand.contact_geom_names)
    out = []
    for g in plan.model["contact_geoms"]:
        if g not in names:
            raise ReorientError(
                f"plan contact geom {g!r} is not a plate of the model (plates: {', '.join(names)})"
            )
        out.append(names.index(g))
    return tuple(out)


def frame_times(t_start: float, t_end: float, fps: float, speed: float = 1.0) -> FloatArray:
    """Plan times shown by the frames of a replay at ``fps`` frames/s and ``speed``.

    Frame k shows plan time ``t_start + k speed / fps``, for every k that stays within
    ``t_end`` (up to a rounding tolerance of 1e-9 of a frame): ``floor((t_end - t_start)
    fps / speed) + 1`` frames.

    Args:
        t_start, t_end: first and last plan time [s], ``t_end >= t_start``.
        fps: frames per second of the replay, > 0.
        speed: plan seconds per replay second, > 0.

    Returns:
        shape (n_frames,), plan times [s].
    """
    if not (math.isfinite(fps) and fps > 0 and math.isfinite(speed) and speed > 0):
        raise ReorientError(f"fps and speed must be > 0, got fps={fps!r}, speed={speed!r}")
    n = int(math.floor((t_end - t_start) * fps / speed + 1e-9)) + 1
    return t_start + np.arange(n, dtype=np.float64) * (speed / fps)


def segment_at(plan: PlanFile, times: ArrayLike) -> NDArray[np.int64]:
    """Segment index of each time (a boundary time belongs to the later segment)."""
    i, _ = _intervals(plan.t, np.asarray(times, dtype=np.float64))
    return plan.segment[i + 1].astype(np.int64)


def plan_track(plan: PlanFile, hand: HandModel, times: ArrayLike) -> Track:
    """The plan's states at ``times`` (clamped to the plan's time span).

    q is the cubic Hermite interpolation of the planned q with its qd, exactly the reference
    :func:`reorient.execution.simulation.simulate_plan` tracks
    (:func:`~reorient.execution.simulation.reference_at`);
    the object's orientation is the geodesic and its centre the linear interpolation between
    samples (:func:`~reorient.execution.simulation.planned_orientation`, ``planned_position``);
    contact
    points and forces are interpolated linearly.

    Args:
        plan: a successful plan.
        hand: the plan's model (for the finger of each contact).
        times: shape (K,), times [s].
    """
    check_playable(plan)
    tk = np.asarray(times, dtype=np.float64)
    ref = reference_at(plan, tk)
    quat = np.array([so3.matrix_to_quat(planned_orientation(plan, float(t))) for t in tk])
    pos = np.array([planned_position(plan, float(t)) for t in tk]).reshape(-1, 3)
    i, s = _intervals(plan.t, tk)
    w = s[:, None, None]
    points = (1 - w) * plan.contact_points[i] + w * plan.contact_points[i + 1]
    forces = (1 - w) * plan.contact_forces[i] + w * plan.contact_forces[i + 1]
    return Track(
        source="plan",
        t=tk,
        segment=segment_at(plan, tk),
        q=ref.q,
        object_quat=quat.reshape(-1, 4),
        object_pos=pos,
        contact_points=points,
        contact_fingers=contact_fingers(plan, hand),
        contact_forces=forces,
    )


def simulation_track(
    plan: PlanFile,
    times: ArrayLike,
    controller: str = DEFAULT_CONTROLLER,
    *,
    gains: PDGains | None = None,
    contact: ContactParameters | None = None,
) -> Track:
    """The plan executed in MuJoCo's physics, its states at ``times``.

    The run is :func:`reorient.execution.simulation.simulate_plan`'s with the same controller,
    gains and contact options (no hold time), its loop recording the states here through its
    ``observer`` hook, so the track's states equal that function's recorded series bit for
    bit; the run ends at the last requested time. Each requested time is rounded to the
    nearest integration step (:func:`~reorient.execution.simulation.step_times`; times outside
    the plan are clamped to its ends); the plate-object contact points are MuJoCo's contact
    positions (midway between the surfaces) at that step
    (:meth:`~reorient.execution.simulation.PhysicsRun.contact_positions`), NaN for a plate
    without contact.

    Args:
        plan: a successful plan.
        times: shape (K,), non-decreasing times [s].
        controller: ``"ff"``, ``"pd"`` or ``"ff+pd"``.
        gains: PD gains (defaults if None).
        contact: MuJoCo contact options (defaults if None).

    Raises:
        ReorientError: an unsuccessful plan, an unknown controller, decreasing times.
    """
    if controller not in CONTROLLERS:
        raise ReorientError(f"controller {controller!r} unknown; expected one of {CONTROLLERS}")
    check_playable(plan)
    tk = np.asarray(times, dtype=np.float64)
    if tk.size > 1 and np.any(np.diff(tk) < 0):
        raise ReorientError("times must be non-decreasing")
    recorder = _TrackRecorder(plan, tk)
    simulate_plan(
        plan, controller, gains=gains, contact=contact, hold_time=0.0, observer=recorder
    )
    q_out, quat_out, pos_out, points = recorder.arrays()
    nf = points.shape[1]
    return Track(
        source=f"simulation ({controller})",
        t=tk,
        segment=segment_at(plan, tk),
        q=q_out,
        object_quat=quat_out,
        object_pos=pos_out,
        contact_points=points,
        contact_fingers=tuple(range(nf)),
        contact_forces=None,
    )


class _TrackRecorder:
    """``simulate_plan``'s observer for :func:`simulation_track` (a run without hold time):
    records the state at the integration step nearest each requested time; ends the run
    after the last one."""

    def __init__(self, plan: PlanFile, times: FloatArray) -> None:
        self.plan, self.times, self.next = plan, times, 0
        self.record_step: NDArray[np.int64] | None = None
        self.q = np.empty((0, 0))
        self.quat = np.empty((times.size, 4))
        self.pos = np.empty((times.size, 3))
        self.points = np.empty((0, 0, 3))

    def _start(self, run: PhysicsRun) -> NDArray[np.int64]:
        """At the first step: the run's steps and the hand's sizes are known."""
        grid = step_times(self.plan, run.timestep)
        steps = np.rint((self.times - grid[0]) / run.timestep)
        self.record_step = np.clip(steps, 0, grid.size - 1).astype(np.int64)
        self.q = np.empty((self.times.size, run.hand.n_joints))
        self.points = np.full((self.times.size, run.hand.n_fingers, 3), np.nan)
        return self.record_step

    def __call__(self, k: int, run: PhysicsRun) -> bool:
        steps = self.record_step if self.record_step is not None else self._start(run)
        n, j = self.times.size, self.next
        if j < n and steps[j] == k:
            q, _ = run.joint_state()
            quat, p = run.object_state()
            points = run.contact_positions()
            while j < n and steps[j] == k:
                self.q[j], self.quat[j], self.pos[j], self.points[j] = q, quat, p, points
                j += 1
            self.next = j
        return j == n

    def arrays(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """(q, object_quat, object_pos, contact_points) at the requested times."""
        return self.q, self.quat, self.pos, self.points
