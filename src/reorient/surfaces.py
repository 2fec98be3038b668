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

import numpy as np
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


class Surface(ABC):
    """A smooth surface with an orthogonal chart, in its own frame {S}."""

    @abstractmethod
    def point(self, u: FloatArray) -> FloatArray:
        """c(u) in {S}, shape (3,) [m], for chart coordinates u of shape (2,)."""

    @abstractmethod
    def forms(self, u: FloatArray) -> SurfaceForms:
        """Point, Gauss frame, M, K and T at chart coordinates u."""

    @abstractmethod
    def project(self, p_surface: FloatArray) -> FloatArray:
        """Chart coordinates (2,) of the surface point nearest to ``p_surface`` (in {S})."""

    def frame(self, u: FloatArray) -> FloatArray:
        """Normalised Gauss frame at u: shape (3, 3), columns (x, y, z = outward normal)."""
        return self.forms(u).frame

    def needs_rechart(self, u: FloatArray) -> bool:
        """True when u is near a singularity of the chart (default: never)."""
        return False

    def rechart(self, u: FloatArray) -> tuple[Surface, FloatArray]:
        """The same surface under a chart that is regular at the point u.

        Returns:
            (surface with the new chart, the point's coordinates in it).
        """
        return self, np.asarray(u, dtype=np.float64)

    def contains(self, u: FloatArray, margin: float = 0.0) -> bool:
        """True when u lies on the bounded part of the surface, ``margin`` [m] inside its edge."""
        return self.edge_distance(u) >= margin

    def edge_distance(self, u: FloatArray) -> float:
        """Distance [m] from u to the edge of the bounded part (inf when unbounded)."""
        return math.inf

    def align_to_normal(self, u_guess: FloatArray, normal_surface: FloatArray) -> FloatArray:
        """Chart point near ``u_guess`` whose outward normal is ``normal_surface`` (unit, in {S}).

        This inverts the Gauss map where it is invertible; where it is not (a plane, a
        cylinder along its axis) the free coordinates keep their guessed values.
        """
        return np.asarray(u_guess, dtype=np.float64)


def _check_positive(value: float, name: str) -> float:
    if not (math.isfinite(value) and value > 0.0):
        raise ReorientError(f"{name} must be a positive finite length, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class Sphere(Surface):
    """Sphere of ``radius`` centred at the origin of {S}, in latitude-longitude charts.

    Chart: ``c(u, v) = r R_chart (cos v cos u, cos v sin u, sin v)``, u the longitude,
    v the latitude about the chart's pole ``R_chart e_z``. Then
    ``M = diag(r cos v, r)``, ``K = I / r``, ``T = (tan v / r, 0)``. The chart is
    singular at the poles ``v = +-pi/2``; a point with ``|v| > max_latitude`` asks for a
    new chart with the point on its equator.
    """

    radius: float
    R_surface_chart: FloatArray = field(default_factory=lambda: np.eye(3))
    max_latitude: float = 1.0

    def __post_init__(self) -> None:
        _check_positive(self.radius, "sphere radius")

    def _unit(self, u: FloatArray) -> tuple[FloatArray, float, float, float, float]:
        cu, su = math.cos(u[0]), math.sin(u[0])
        cv, sv = math.cos(u[1]), math.sin(u[1])
        return np.array([cv * cu, cv * su, sv]), cu, su, cv, sv

    def point(self, u: FloatArray) -> FloatArray:
        n, *_ = self._unit(u)
        return self.radius * (self.R_surface_chart @ n)

    def forms(self, u: FloatArray) -> SurfaceForms:
        r = self.radius
        n, cu, su, cv, sv = self._unit(u)
        x = np.array([-su, cu, 0.0])
        y = np.array([-sv * cu, -sv * su, cv])
        frame = self.R_surface_chart @ np.column_stack((x, y, n))
        return SurfaceForms(
            point=r * frame[:, 2],
            frame=frame,
            metric=np.array([[r * cv, 0.0], [0.0, r]]),
            curvature=np.eye(2) / r,
            torsion=np.array([sv / (cv * r), 0.0]),
        )

    def project(self, p_surface: FloatArray) -> FloatArray:
        d = self.R_surface_chart.T @ np.asarray(p_surface, dtype=np.float64)
        norm = float(np.linalg.norm(d))
        if norm < 1e-15:
            raise ReorientError("cannot project the sphere's centre onto its surface")
        d /= norm
        return np.array([math.atan2(d[1], d[0]), math.asin(max(-1.0, min(1.0, d[2])))])

    def needs_rechart(self, u: FloatArray) -> bool:
        return abs(float(u[1])) > self.max_latitude

    def align_to_normal(self, u_guess: FloatArray, normal_surface: FloatArray) -> FloatArray:
        return self.project(normal_surface)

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

    half_extents: tuple[float, float] = (math.inf, math.inf)

    def __post_init__(self) -> None:
        for value in self.half_extents:
            if not (value > 0.0):
                raise ReorientError(f"plane half extents must be positive, got {self.half_extents}")

    def point(self, u: FloatArray) -> FloatArray:
        return np.array([float(u[0]), float(u[1]), 0.0])

    def forms(self, u: FloatArray) -> SurfaceForms:
        return SurfaceForms(
            point=self.point(u),
            frame=np.eye(3),
            metric=np.eye(2),
            curvature=np.zeros((2, 2)),
            torsion=np.zeros(2),
        )

    def project(self, p_surface: FloatArray) -> FloatArray:
        p = np.asarray(p_surface, dtype=np.float64)
        return np.array([p[0], p[1]])

    def edge_distance(self, u: FloatArray) -> float:
        a, b = self.half_extents
        return min(a - abs(float(u[0])), b - abs(float(u[1])))


@dataclass(frozen=True)
class Cylinder(Surface):
    """Circular cylinder of ``radius`` about the z axis of {S}, outward normal radial.

    Chart: ``c(u, v) = (r cos u, r sin u, v)``; ``M = diag(r, 1)``,
    ``K = diag(1/r, 0)``, ``T = 0``. ``half_length`` bounds |v|. The chart has no
    singular points (u is an angle, taken modulo 2 pi).
    """

    radius: float
    half_length: float = math.inf

    def __post_init__(self) -> None:
        _check_positive(self.radius, "cylinder radius")
        if not self.half_length > 0.0:
            raise ReorientError(f"cylinder half length must be positive, got {self.half_length}")

    def point(self, u: FloatArray) -> FloatArray:
        return np.array([self.radius * math.cos(u[0]), self.radius * math.sin(u[0]), float(u[1])])

    def forms(self, u: FloatArray) -> SurfaceForms:
        r = self.radius
        cu, su = math.cos(u[0]), math.sin(u[0])
        frame = np.array([[-su, 0.0, cu], [cu, 0.0, su], [0.0, 1.0, 0.0]])
        return SurfaceForms(
            point=np.array([r * cu, r * su, float(u[1])]),
            frame=frame,
            metric=np.array([[r, 0.0], [0.0, 1.0]]),
            curvature=np.array([[1.0 / r, 0.0], [0.0, 0.0]]),
            torsion=np.zeros(2),
        )

    def project(self, p_surface: FloatArray) -> FloatArray:
        p = np.asarray(p_surface, dtype=np.float64)
        if math.hypot(p[0], p[1]) < 1e-15:
            raise ReorientError("cannot project a point on the cylinder's axis onto its surface")
        return np.array([math.atan2(p[1], p[0]), p[2]])

    def edge_distance(self, u: FloatArray) -> float:
        return self.half_length - abs(float(u[1]))

    def align_to_normal(self, u_guess: FloatArray, normal_surface: FloatArray) -> FloatArray:
        n = np.asarray(normal_surface, dtype=np.float64)
        return np.array([math.atan2(n[1], n[0]), float(u_guess[1])])
