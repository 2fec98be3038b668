"""What a simulated plan measured (:class:`SimulationResult`) and its figure."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.execution.simulation.physics import (
    NO_PERTURBATION,
    ContactParameters,
    PDGains,
    Perturbation,
)
from reorient.plans.plan_file import PlanFile

FloatArray = NDArray[np.float64]


# ---------------------------------------------------------------------------- results
@dataclass(frozen=True)
class SimulationResult:
    """What a simulated execution of a plan did.

    Scalars (final = at the end of the run, ``t_end`` of the plan plus ``hold_time``):
        final_orientation_error_deg: geodesic angle from the simulated orientation to
            R_goal [deg].
        final_planned_orientation_error_deg: the same for the plan's last sample [deg].
        final_position_error_m: distance of the simulated centre from x_goal [m].
        max_tracking_error_deg: largest angle between simulated and planned orientation [deg].
        max_position_deviation_m: largest distance of the simulated centre from the planned
            centre [m].
        max_slip_speed_m_s: largest tangential relative speed at a plate contact [m/s].
        max_penetration_m: largest penetration (-dist) of a plate contact [m].
        max_friction_use: largest ``|f_t| / (mu f_n)`` of a simulated plate contact force
            (1 = on the friction cone, i.e. sliding or about to).
        planned_max_friction_use: the same for the plan's contact forces.
        contact_lost: a plate lost contact for longer than ``contact_loss_time``.
        dropped: the object fell ``drop_distance`` below plan, or fewer than ``min_plates``
            plates touched it for longer than ``contact_loss_time``.
        longest_contact_gap_s: shape (n_fingers,), longest time without contact per plate [s].
        max_other_contacts: most simultaneous contacts other than plate-object ones.
        torque_saturation: fraction of steps with at least one torque at its limit.
        wall_time_s: wall time of the run [s].

    Series (recorded at ``record_rate``), K samples:
        t: (K,) [s]; object_quat: (K, 4) (w, x, y, z); object_pos: (K, 3) [m];
        q: (K, 9) [rad]; orientation_error_deg: (K,) simulated vs planned orientation [deg];
        goal_error_deg: (K,) simulated to R_goal [deg]; planned_goal_error_deg: (K,) planned
        to R_goal [deg]; slip_speed_m_s, penetration_m: (K,) maxima over the contacts and over
        the steps since the previous record; plates_in_contact: (K,) at the record.
    """

    controller: str
    torque_scale: float
    contact: ContactParameters
    gains: PDGains
    hold_time: float
    final_orientation_error_deg: float
    final_planned_orientation_error_deg: float
    final_position_error_m: float
    max_tracking_error_deg: float
    max_position_deviation_m: float
    max_slip_speed_m_s: float
    max_penetration_m: float
    max_friction_use: float
    planned_max_friction_use: float
    contact_lost: bool
    dropped: bool
    longest_contact_gap_s: tuple[float, ...]
    max_other_contacts: int
    torque_saturation: float
    wall_time_s: float
    t: FloatArray = field(repr=False)
    object_quat: FloatArray = field(repr=False)
    object_pos: FloatArray = field(repr=False)
    q: FloatArray = field(repr=False)
    orientation_error_deg: FloatArray = field(repr=False)
    goal_error_deg: FloatArray = field(repr=False)
    planned_goal_error_deg: FloatArray = field(repr=False)
    slip_speed_m_s: FloatArray = field(repr=False)
    penetration_m: FloatArray = field(repr=False)
    plates_in_contact: NDArray[np.int64] = field(repr=False)
    perturbation: Perturbation = NO_PERTURBATION

    def within(self, tolerance_deg: float) -> bool:
        """Whether the run reached the goal: final error <= tolerance and not dropped."""
        return (not self.dropped) and self.final_orientation_error_deg <= tolerance_deg

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: every scalar, the parameters, and the series as lists."""
        c = self.contact
        return {
            "format": "reorient-simulation",
            "version": 1,
            "controller": self.controller,
            "torque_scale": self.torque_scale,
            "hold_time_s": self.hold_time,
            "parameters": {
                "timestep": c.timestep,
                "integrator": c.integrator,
                "cone": c.cone,
                "condim": c.condim,
                "solref": list(c.solref),
                "solimp": list(c.solimp),
                "noslip_iterations": c.noslip_iterations,
                "impratio": c.impratio,
                "margin": c.margin,
                "friction": c.friction,
                "kp": self.gains.kp if np.isscalar(self.gains.kp) else list(self.gains.kp),  # type: ignore[arg-type]
                "kd": self.gains.kd if np.isscalar(self.gains.kd) else list(self.gains.kd),  # type: ignore[arg-type]
            },  # fmt: skip
            "final_orientation_error_deg": self.final_orientation_error_deg,
            "final_planned_orientation_error_deg": self.final_planned_orientation_error_deg,
            "final_position_error_m": self.final_position_error_m,
            "max_tracking_error_deg": self.max_tracking_error_deg,
            "max_position_deviation_m": self.max_position_deviation_m,
            "max_slip_speed_m_s": self.max_slip_speed_m_s,
            "max_penetration_m": self.max_penetration_m,
            "max_friction_use": self.max_friction_use,
            "planned_max_friction_use": self.planned_max_friction_use,
            "contact_lost": self.contact_lost,
            "dropped": self.dropped,
            "longest_contact_gap_s": list(self.longest_contact_gap_s),
            "max_other_contacts": self.max_other_contacts,
            "torque_saturation": self.torque_saturation,
            "wall_time_s": self.wall_time_s,
            "perturbation": self.perturbation.to_dict(),
            "t": self.t.tolist(),
            "object_quat": self.object_quat.tolist(),
            "object_pos": self.object_pos.tolist(),
            "q": self.q.tolist(),
            "orientation_error_deg": self.orientation_error_deg.tolist(),
            "goal_error_deg": self.goal_error_deg.tolist(),
            "planned_goal_error_deg": self.planned_goal_error_deg.tolist(),
            "slip_speed_m_s": self.slip_speed_m_s.tolist(),
            "penetration_m": self.penetration_m.tolist(),
            "plates_in_contact": self.plates_in_contact.tolist(),
        }

# ---------------------------------------------------------------------------- figure
def plot_orientation_error(
    result: SimulationResult, planned: PlanFile, path: str | os.PathLike[str]
) -> Path:
    """Draw the orientation error to R_goal against time, planned beside simulated, as PNG.

    Self-contained: uses matplotlib's Agg canvas (no display, no global pyplot state) and
    writes ``path`` atomically.

    Args:
        result: a run of ``planned``.
        planned: the plan that was simulated (its samples are drawn as dots).
        path: output PNG file.

    Returns:
        The written path.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from reorient.atomic_io import atomic_write

    R_goal = so3.validate_rotation(planned.task["R_goal"], "task.R_goal")
    plan_err = [
        math.degrees(so3.geodesic_angle(so3.quat_to_matrix(qt), R_goal))
        for qt in planned.object_quat
    ]
    fig = Figure(figsize=(7.0, 3.6), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(planned.t, plan_err, "o", ms=3, color="0.45", label="planned (samples)")
    ax.plot(result.t, result.planned_goal_error_deg, "-", lw=1.0, color="0.45")
    ax.plot(result.t, result.goal_error_deg, "-", lw=1.6, color="C0",
            label=f"simulated ({result.controller})")  # fmt: skip
    ax.plot(result.t, result.orientation_error_deg, "--", lw=1.0, color="C3",
            label="simulated vs planned")  # fmt: skip
    for b in planned.t[1:][np.diff(planned.segment) != 0]:
        ax.axvline(float(b), color="0.85", lw=0.8, zorder=0)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("orientation error [deg]")
    ax.set_title(
        f"final error to R_goal: {result.final_orientation_error_deg:.2f} deg"
        + ("  (dropped)" if result.dropped else "")
    )
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    return atomic_write(path, lambda handle: fig.savefig(handle, format="png"), binary=True)
