"""Contact surfaces: orthogonal charts with Montana's metric, curvature and torsion forms.

Each surface is described in its own frame {S} by an orthogonal chart
``c(u, v)``. At a point the *normalised Gauss frame* has columns

* ``x = c_u / |c_u|``, ``y = c_v / |c_v|`` (unit tangents),
* ``z = x cross y``, the outward unit normal,

and Montana's forms (Montana 1988, Murray-Li-Sastry ch. 5, paper eq. (4)) are

* metric ``M = diag(|c_u|, |c_v|)``,
* curvature ``K = [x y]^T [dz/du / |c_u|, dz/dv / |c_v|]`` (positive for a convex body),
* torsion ``T = y^T [dx/du / |c_u|, dx/dv / |c_v|]`` (a 1 x 2 row, stored with shape (2,)).

A chart has singular points (the sphere's poles); :meth:`Surface.needs_rechart`
says when a point comes near one and :meth:`Surface.rechart` returns the same
surface under a new chart in which the point is far from any singularity.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numba import njit
from numpy.typing import NDArray

from reorient.errors import ReorientError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SurfaceForms:
    """Everything eq. (4) needs at one chart point, in the surface frame {S}.

    Attributes:
        point: shape (3,), c(u) [m].
        frame: shape (3, 3), columns (x, y, z) of the normalised Gauss frame.
        metric: shape (2, 2), M [m].
        curvature: shape (2, 2), K [1/m].
        torsion: shape (2,), T [1/m].
    """

    point: FloatArray
    frame: FloatArray
    metric: FloatArray
    curvature: FloatArray
    torsion: FloatArray


# ---------------------------------------------------------------------------------------
# Compiled kernels. Every surface is also described by a kind code and a parameter vector
# so that CONNECT's inner loop (reorient.contact_kinematics) can evaluate it without Python
# objects. The classes below call these same kernels: one implementation of each formula.

SPHERE, PLANE, CYLINDER = 0, 1, 2
#: Length of every surface's parameter vector (the sphere's: radius and its 3x3 chart).
N_PARAMS = 10


@njit(cache=True)
def forms_kernel(
    kind: int,
    params: FloatArray,
    u: FloatArray,
    point: FloatArray,
    frame: FloatArray,
    M: FloatArray,
    K: FloatArray,
    T: FloatArray,
) -> None:  # pragma: no cover - compiled
    """Fill point (3,), frame (3, 3), M (2, 2), K (2, 2), T (2,) of a surface at u."""
    M[:, :] = 0.0
    K[:, :] = 0.0
    T[:] = 0.0
    if kind == SPHERE:
        r = params[0]
        cu, su = math.cos(u[0]), math.sin(u[0])
        cv, sv = math.cos(u[1]), math.sin(u[1])
        x0, x1, x2 = -su, cu, 0.0
        y0, y1, y2 = -sv * cu, -sv * su, cv
        z0, z1, z2 = cv * cu, cv * su, sv
        for i in range(3):
            a, b, c = params[1 + 3 * i], params[2 + 3 * i], params[3 + 3 * i]
            frame[i, 0] = a * x0 + b * x1 + c * x2
            frame[i, 1] = a * y0 + b * y1 + c * y2
            frame[i, 2] = a * z0 + b * z1 + c * z2
            point[i] = r * frame[i, 2]
        M[0, 0] = r * cv
        M[1, 1] = r
        K[0, 0] = 1.0 / r
        K[1, 1] = 1.0 / r
        T[0] = sv / (cv * r)
    elif kind == PLANE:
        point[0], point[1], point[2] = u[0], u[1], 0.0
        frame[:, :] = 0.0
        frame[0, 0] = frame[1, 1] = frame[2, 2] = 1.0
        M[0, 0] = M[1, 1] = 1.0
    else:  # CYLINDER
        r = params[0]
        cu, su = math.cos(u[0]), math.sin(u[0])
        point[0], point[1], point[2] = r * cu, r * su, u[1]
        frame[:, :] = 0.0
        frame[0, 0], frame[1, 0] = -su, cu
        frame[2, 1] = 1.0
        frame[0, 2], frame[1, 2] = cu, su
        M[0, 0] = r
        M[1, 1] = 1.0
        K[0, 0] = 1.0 / r


@njit(cache=True)
def project_kernel(
    kind: int, params: FloatArray, p: FloatArray, u: FloatArray
) -> None:  # pragma: no cover
    """u (2,) := chart coordinates of the surface point nearest to p (3,), in {S}."""
    if kind == SPHERE:
        d0 = params[1] * p[0] + params[4] * p[1] + params[7] * p[2]
        d1 = params[2] * p[0] + params[5] * p[1] + params[8] * p[2]
        d2 = params[3] * p[0] + params[6] * p[1] + params[9] * p[2]
        n = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        u[0] = math.atan2(d1, d0)
        u[1] = math.asin(max(-1.0, min(1.0, d2 / n)))
    elif kind == PLANE:
        u[0], u[1] = p[0], p[1]
    else:
        u[0], u[1] = math.atan2(p[1], p[0]), p[2]


@njit(cache=True)
def align_kernel(
    kind: int, params: FloatArray, n: FloatArray, u: FloatArray
) -> None:  # pragma: no cover
    """u (2,) := the chart point whose outward normal is n (unit, in {S}); u holds the guess.

    Where the Gauss map is not invertible (plane; cylinder along its axis) the free
    coordinates keep their guessed values.
    """
    if kind == SPHERE:
        project_kernel(kind, params, n, u)
    elif kind == CYLINDER:
        u[0] = math.atan2(n[1], n[0])


@njit(cache=True)
def edge_kernel(kind: int, params: FloatArray, u: FloatArray) -> float:  # pragma: no cover
    """Distance [m] from u to the edge of the surface's bounded part (inf when unbounded)."""
    if kind == PLANE:
        return min(params[0] - abs(u[0]), params[1] - abs(u[1]))
    if kind == CYLINDER:
        return params[1] - abs(u[1])
    return math.inf


class Surface(ABC):
    """A smooth surface with an orthogonal chart, in its own frame {S}.

    A concrete surface gives its kind code and parameter vector (:meth:`params`); the
    forms, projections and edge distances are computed by the compiled kernels above.
    """

    kind: ClassVar[int]

    @abstractmethod
    def params(self) -> FloatArray:
        """The parameter vector, shape (N_PARAMS,), read by the kernels."""

    def forms(self, u: FloatArray) -> SurfaceForms:
        """Point, Gauss frame, M, K and T at chart coordinates u (2,)."""
        point, frame = np.empty(3), np.empty((3, 3))
        M, K, T = np.empty((2, 2)), np.empty((2, 2)), np.empty(2)
        forms_kernel(
            self.kind, self.params(), np.asarray(u, dtype=np.float64), point, frame, M, K, T
        )
        return SurfaceForms(point, frame, M, K, T)

    def point(self, u: FloatArray) -> FloatArray:
        """c(u) in {S}, shape (3,) [m]."""
        return self.forms(u).point

    def frame(self, u: FloatArray) -> FloatArray:
        """Normalised Gauss frame at u: shape (3, 3), columns (x, y, z = outward normal)."""
        return self.forms(u).frame

    def project(self, p_surface: FloatArray) -> FloatArray:
        """Chart coordinates (2,) of the surface point nearest to ``p_surface`` (in {S})."""
        u = np.zeros(2)
        project_kernel(self.kind, self.params(), np.asarray(p_surface, dtype=np.float64), u)
        return u

    def align_to_normal(self, u_guess: FloatArray, normal_surface: FloatArray) -> FloatArray:
        """Chart point near ``u_guess`` whose outward normal is ``normal_surface`` (unit, in {S}).

        This inverts the Gauss map where it is invertible; where it is not (a plane, a
        cylinder along its axis) the free coordinates keep their guessed values.
        """
        u = np.array(u_guess, dtype=np.float64)
        align_kernel(self.kind, self.params(), np.asarray(normal_surface, dtype=np.float64), u)
        return u

    def edge_distance(self, u: FloatArray) -> float:
        """Distance [m] from u to the edge of the bounded part (inf when unbounded)."""
        return float(edge_kernel(self.kind, self.params(), np.asarray(u, dtype=np.float64)))

    def contains(self, u: FloatArray, margin: float = 0.0) -> bool:
        """True when u lies on the bounded part of the surface, ``margin`` [m] inside its edge."""
        return self.edge_distance(u) >= margin

    def chart_limit(self) -> float:
        """The chart is used only while ``|u[1]| <= chart_limit()`` (default: everywhere).

        Compiled code tests this bound; :meth:`needs_rechart` is the same test.
        """
        return math.inf

    def needs_rechart(self, u: FloatArray) -> bool:
        """True when u is near a singularity of the chart: ``|u[1]| > chart_limit()``."""
        return abs(float(u[1])) > self.chart_limit()

    def rechart(self, u: FloatArray) -> tuple[Surface, FloatArray]:
        """The same surface under a chart that is regular at the point u.

        Returns:
            (surface with the new chart, the point's coordinates in it).
        """
        return self, np.asarray(u, dtype=np.float64)


def _check_positive(value: float, name: str) -> float:
    if not (math.isfinite(value) and value > 0.0):
        raise ReorientError(f"{name} must be a positive finite length, got {value!r}")
    return float(value)


def _packed(*values: float, chart: FloatArray | None = None) -> FloatArray:
    out = np.zeros(N_PARAMS)
    out[: len(values)] = values
    if chart is not None:
        out[1:10] = np.asarray(chart, dtype=np.float64).reshape(9)
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class Sphere(Surface):
    """Sphere of ``radius`` centred at the origin of {S}, in latitude-longitude charts.

    Chart: ``c(u, v) = r R_chart (cos v cos u, cos v sin u, sin v)``, u the longitude,
    v the latitude about the chart's pole ``R_chart e_z``. Then
    ``M = diag(r cos v, r)``, ``K = I / r``, ``T = (tan v / r, 0)``. The chart is
    singular at the poles ``v = +-pi/2``; a point with ``|v| > max_latitude`` asks for a
    new chart with the point on its equator.
    """

    kind: ClassVar[int] = SPHERE
    radius: float
    R_surface_chart: FloatArray = field(default_factory=lambda: np.eye(3))
    max_latitude: float = 1.0
    _params: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check_positive(self.radius, "sphere radius")
        object.__setattr__(self, "_params", _packed(self.radius, chart=self.R_surface_chart))

    def params(self) -> FloatArray:
        return self._params

    def project(self, p_surface: FloatArray) -> FloatArray:
        if float(np.linalg.norm(p_surface)) < 1e-15:
            raise ReorientError("cannot project the sphere's centre onto its surface")
        return super().project(p_surface)

    def chart_limit(self) -> float:
        return self.max_latitude

    def rechart(self, u: FloatArray) -> tuple[Sphere, FloatArray]:
        frame = self.forms(u).frame
        # New chart: the point on the equator at longitude 0, the old tangent x as new +y
        # (so the new pole is the old tangent y direction, 90 degrees from the point).
        R_new = np.column_stack((frame[:, 2], frame[:, 0], frame[:, 1]))
        return Sphere(self.radius, R_new, self.max_latitude), np.zeros(2)


@dataclass(frozen=True)
class Plane(Surface):
    """The plane z = 0 of {S}, outward normal +z, bounded to a rectangle.

    Chart: ``c(u, v) = (u, v, 0)``; ``M = I``, ``K = 0``, ``T = 0``.
    ``half_extents`` (a, b) bound the rectangle |u| <= a, |v| <= b (the finger plate).
    """

    kind: ClassVar[int] = PLANE
    half_extents: tuple[float, float] = (math.inf, math.inf)
    _params: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for value in self.half_extents:
            if not (value > 0.0):
                raise ReorientError(f"plane half extents must be positive, got {self.half_extents}")
        object.__setattr__(self, "_params", _packed(*self.half_extents))

    def params(self) -> FloatArray:
        return self._params


@dataclass(frozen=True)
class Cylinder(Surface):
    """Circular cylinder of ``radius`` about the z axis of {S}, outward normal radial.

    Chart: ``c(u, v) = (r cos u, r sin u, v)``; ``M = diag(r, 1)``,
    ``K = diag(1/r, 0)``, ``T = 0``. ``half_length`` bounds |v|. The chart has no
    singular points (u is an angle, taken modulo 2 pi).
    """

    kind: ClassVar[int] = CYLINDER
    radius: float
    half_length: float = math.inf
    _params: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _check_positive(self.radius, "cylinder radius")
        if not self.half_length > 0.0:
            raise ReorientError(f"cylinder half length must be positive, got {self.half_length}")
        object.__setattr__(self, "_params", _packed(self.radius, self.half_length))

    def params(self) -> FloatArray:
        return self._params

    def project(self, p_surface: FloatArray) -> FloatArray:
        if math.hypot(float(p_surface[0]), float(p_surface[1])) < 1e-15:
            raise ReorientError("cannot project a point on the cylinder's axis onto its surface")
        return super().project(p_surface)
