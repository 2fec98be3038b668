"""GENERATE_TRAJ: the object's trajectory between two subgoals (paper eq. (13)).

Orientation: ``R(t) = R_A exp(skew(k_E) phi_E d(t))`` with the cubic time scaling
``d(t) = -2 (t/dT)^3 + 3 (t/dT)^2``, so the object starts and stops at rest
("motions of the manipulation system are made to stop at each subgoal").
``(k_E, phi_E)`` is the equivalent axis-angle of ``R_A^T R_B`` taken with
:func:`reorient.so3.log_map`, which is accurate near ``phi_E = 0`` and near pi
(where the paper's ``1 / (2 sin phi_E)`` formula is not).

The axis ``k_E`` is expressed in the object frame, and ``R(t) k_E = R_A k_E`` for all
t: the axis is fixed in the base frame too, so the base-frame angular velocity and
acceleration are, in closed form,
``omega(t) = (R_A k_E) phi_E d'(t)`` and ``alpha(t) = (R_A k_E) phi_E d''(t)``.

Position: ``x(t) = x_A + (x_B - x_A) d(t)``, with the same time scaling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reorient import so3
from reorient.errors import ReorientError

FloatArray = NDArray[np.float64]


def time_scaling(t: float, duration: float) -> tuple[float, float, float]:
    """d(t), d'(t) [1/s] and d''(t) [1/s^2] of the cubic time scaling; t is clipped to [0, dT]."""
    s = min(max(t / duration, 0.0), 1.0)
    d = s * s * (3.0 - 2.0 * s)
    dd = 6.0 * s * (1.0 - s) / duration
    ddd = (6.0 - 12.0 * s) / (duration * duration)
    return d, dd, ddd


@dataclass(frozen=True)
class ObjectTrajectory:
    """The object's pose, twist and acceleration along one segment (GENERATE_TRAJ).

    Attributes:
        R_base_start: shape (3, 3), R_A.
        p_base_start: shape (3,), x_A [m].
        R_base_end: shape (3, 3), R_B.
        p_base_end: shape (3,), x_B [m].
        duration: dT [s].
    """

    R_base_start: FloatArray
    p_base_start: FloatArray
    R_base_end: FloatArray
    p_base_end: FloatArray
    duration: float
    rotvec_in_start: FloatArray = field(init=False, repr=False)
    axis_in_base: FloatArray = field(init=False, repr=False)
    angle: float = field(init=False)
    _RK: FloatArray = field(init=False, repr=False)
    _RK2: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ReorientError(f"segment time must be positive, got {self.duration!r}")
        R_A = so3.validate_rotation(self.R_base_start, "start orientation R_A")
        R_B = so3.validate_rotation(self.R_base_end, "end orientation R_B")
        for name, p in (("start position", self.p_base_start), ("end position", self.p_base_end)):
            arr = np.asarray(p, dtype=np.float64)
            if arr.shape != (3,) or not np.all(np.isfinite(arr)):
                raise ReorientError(f"{name} must be 3 finite numbers, got {p!r}")
        rotvec = so3.log_map(R_A.T @ R_B)
        angle = float(np.linalg.norm(rotvec))
        axis = R_A @ rotvec / angle if angle > 0.0 else np.zeros(3)
        object.__setattr__(self, "rotvec_in_start", rotvec)
        object.__setattr__(self, "axis_in_base", axis)
        object.__setattr__(self, "angle", angle)
        # Rodrigues with the axis fixed: R(t) = R_A + sin(a) R_A K + (1 - cos(a)) R_A K^2.
        K = so3.skew(rotvec / angle) if angle > 0.0 else np.zeros((3, 3))
        object.__setattr__(self, "_RK", R_A @ K)
        object.__setattr__(self, "_RK2", R_A @ K @ K)

    @classmethod
    def between(
        cls, R_A: ArrayLike, x_A: ArrayLike, R_B: ArrayLike, x_B: ArrayLike, duration: float
    ) -> ObjectTrajectory:
        """GENERATE_TRAJ(R_A, R_B) with positions x_A -> x_B over ``duration`` [s]."""
        return cls(
            np.asarray(R_A, dtype=np.float64),
            np.asarray(x_A, dtype=np.float64),
            np.asarray(R_B, dtype=np.float64),
            np.asarray(x_B, dtype=np.float64),
            float(duration),
        )

    def pose(self, t: float) -> tuple[FloatArray, FloatArray]:
        """(R_base_object (3, 3), p_base_object (3,) [m]) at time t [s]."""
        d, _, _ = time_scaling(t, self.duration)
        a = self.angle * d
        R = self.R_base_start + math.sin(a) * self._RK + (1.0 - math.cos(a)) * self._RK2
        p = self.p_base_start + (self.p_base_end - self.p_base_start) * d
        return R, p

    def twist(self, t: float) -> FloatArray:
        """V_O = (v [m/s], omega [rad/s]) of the object's centre in the base frame, shape (6,)."""
        _, dd, _ = time_scaling(t, self.duration)
        v = (self.p_base_end - self.p_base_start) * dd
        w = self.axis_in_base * (self.angle * dd)
        return np.concatenate((v, w))

    def packed(self) -> FloatArray:
        """The trajectory for compiled code, shape (38,): ``R_A`` (9, row-major), ``R_A K``
        (9), ``R_A K^2`` (9), ``x_A`` (3), ``x_B`` (3), the axis in {U} (3), ``phi_E``, ``dT``.

        :func:`reorient.connect.kinematic_kernel.object_pose` evaluates :meth:`pose` and
        :meth:`twist` from it with the same arithmetic.
        """
        return np.concatenate((
            np.ravel(self.R_base_start), np.ravel(self._RK), np.ravel(self._RK2),
            self.p_base_start, self.p_base_end, self.axis_in_base, (self.angle, self.duration),
        )).astype(np.float64)  # fmt: skip

    def acceleration(self, t: float) -> FloatArray:
        """dV_O/dt = (a [m/s^2], alpha [rad/s^2]) in the base frame, shape (6,)."""
        _, _, ddd = time_scaling(t, self.duration)
        a = (self.p_base_end - self.p_base_start) * ddd
        alpha = self.axis_in_base * (self.angle * ddd)
        return np.concatenate((a, alpha))
