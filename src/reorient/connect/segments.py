"""The types of one CONNECT segment: its settings, samples, failure and result.

They are their own module so that :mod:`reorient.connect.local_planner` (the kinematic pass) and
:mod:`reorient.connect.dynamics` (the dynamic pass) share them without importing each other.
The validity conditions and their failure reasons are the table of :mod:`reorient.connect.checks`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from reorient.connect.checks import Condition, FailureReason, for_reason
from reorient.connect.contact_forces import DEFAULT_MIN_NORMAL_FORCE
from reorient.errors import ReorientError

if TYPE_CHECKING:
    from reorient.model.configuration import Configuration
    from reorient.model.contact_kinematics import ContactPair

FloatArray = NDArray[np.float64]

__all__ = [
    "PLAN_FRICTION_MARGIN",
    "ConnectResult",
    "ConnectSettings",
    "Failure",
    "FailureReason",
    "Samples",
]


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
            (theta, theta_dot), collisions at every instant, each sub-sample (no joint moves
            more than ``between_resolution`` [rad] between two) proving the stretch to its
            neighbours by the geoms' motion bounds, narrowed where it cannot (``validate``
            and ``simulate`` follow the same interpolant). On the paper's task (seeds 0-5)
            the plans are the same bit for bit with and without; only the reasons some
            rejected candidates fail under change (docs/connect.md).
        between_resolution: see ``between_samples`` [rad]; the spacing of the sub-samples,
            not a limit on what is proven between them.
        tangency_tolerance: largest normal gap [m] of a curved fingertip's contact after the
            drift correction (iterated to convergence; a plate's is exact to first order and
            not checked), so that every sample lies on both surfaces to what ``validate``
            checks ("contact lost").
        strict_steps: a step over which theta_dot still changes by more than
            ``max_qd_change`` after ``max_halvings`` halvings fails ("step unresolved after
            the last halving") instead of being accepted.
        hermite_tolerance: largest error [rad] of the cubic Hermite rule ``q1 - q0 = h (qd0
            + qd1) / 2 + h^2 (qdd0 - qdd1) / 12`` between consecutive samples (the dynamic
            pass, once theta_ddot is known); a larger one fails ("step unresolved after the
            last halving"): the samples do not resolve the motion. ``validate`` checks the
            same rule with the same tolerance.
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
    tangency_tolerance: float = 1e-9
    hermite_tolerance: float = 1e-3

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
        if not (math.isfinite(self.hermite_tolerance) and self.hermite_tolerance > 0.0):
            raise ReorientError(
                f"Hermite tolerance must be > 0 rad, got {self.hermite_tolerance!r}"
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

    @property
    def condition(self) -> Condition:
        """The row of :data:`reorient.connect.checks.CONDITIONS` that failed."""
        return for_reason(self.reason)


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
