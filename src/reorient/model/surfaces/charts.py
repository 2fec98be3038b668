"""Contact surfaces: charts with Montana's metric, curvature and torsion forms.

Each surface is described in its own frame {S} by a chart ``c(u, v)`` and an
orthonormal frame field on it, the *contact frame* ``(x, y, z)`` with z the outward unit
normal. Montana's forms (Montana 1988; Murray, Li and Sastry 1994, ch. 5; the paper's
eq. (4)) are, with ``dc = [c_u c_v]`` the chart's Jacobian:

* metric ``M = [x y]^T dc`` (2 x 2): the tangent velocity of the contact point in the
  frame's coordinates is ``M xi_dot``;
* curvature ``K = [x y]^T [z_u z_v] M^-1`` (symmetric, positive for a convex body);
* torsion ``T = y^T [x_u x_v] M^-1`` (a 1 x 2 row, stored with shape (2,)).

For an orthogonal chart with ``x = c_u / |c_u|``, ``y = c_v / |c_v|`` (the sphere,
plane, cylinder and capsule here) M is diagonal and these are the textbook forms
``K = [x y]^T [z_u / |c_u|, z_v / |c_v|]``, ``T = y^T [x_u / |c_u|, x_v / |c_v|]``.
The ellipsoid uses its normal (Gauss-map) chart, which is not orthogonal: its M is a
full 2 x 2 matrix and eq. (4) needs ``xi_dot = M^-1 a``
(:func:`reorient.model.surfaces.kernels.chart_rates_kernel`). The derivation of Montana's
equations uses only ``dc = [x y] M``, ``dz = [x y] K M`` and ``y . dx = T M``, so it holds
for any chart and frame field with these definitions.

A chart has singular points (the sphere's poles, a capsule's tips);
:meth:`Surface.needs_rechart` says when a point comes near one and :meth:`Surface.rechart`
returns the same surface under a new chart in which the point is far from any
singularity.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from reorient.errors import ReorientError
from reorient.model.surfaces.kernels import (
    CAPSULE,
    CYLINDER,
    ELLIPSOID,
    N_PARAMS,
    PLANE,
    SPHERE,
    align_kernel,
    edge_kernel,
    forms_kernel,
    needs_rechart_kernel,
    project_kernel,
)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SurfaceForms:
    """Everything eq. (4) needs at one chart point, in the surface frame {S}.

    Attributes:
        point: shape (3,), c(u) [m].
        frame: shape (3, 3), columns (x, y, z) of the contact frame, z the outward normal.
        metric: shape (2, 2), M [m per chart unit]; diagonal for orthogonal charts, full
            for the ellipsoid's normal chart.
        curvature: shape (2, 2), K [1/m].
        torsion: shape (2,), T [1/m].
    """

    point: FloatArray
    frame: FloatArray
    metric: FloatArray
    curvature: FloatArray
    torsion: FloatArray


class Surface(ABC):
    """A smooth surface with a chart and a contact frame field, in its own frame {S}.

    A concrete surface gives its kind code and parameter vector (:meth:`params`); the
    forms, projections and edge distances are computed by the compiled kernels of
    :mod:`reorient.model.surfaces.kernels`.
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
        """Contact frame at u: shape (3, 3), columns (x, y, z = outward normal)."""
        return self.forms(u).frame

    def project(self, p_surface: FloatArray) -> FloatArray:
        """Chart coordinates (2,) of the surface point nearest to ``p_surface`` (in {S})."""
        u = np.zeros(2)
        project_kernel(self.kind, self.params(), np.asarray(p_surface, dtype=np.float64), u)
        return u

    def align_to_normal(self, u_guess: FloatArray, normal_surface: FloatArray) -> FloatArray:
        """Chart point near ``u_guess`` whose outward normal is ``normal_surface`` (unit, in {S}).

        This inverts the Gauss map where it is invertible; where it is not (a plane, a
        cylinder or the capsule's side along the axis) the free coordinates keep their
        guessed values.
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

        Compiled code tests this bound (through
        :func:`~reorient.model.surfaces.kernels.needs_rechart_kernel`, which also knows the
        capsule tip chart's own test); :meth:`needs_rechart` is the same test.
        """
        return math.inf

    def needs_rechart(self, u: FloatArray) -> bool:
        """True when u is near a singularity of the chart (``|u[1]| > chart_limit()`` for
        every chart but a capsule's tip chart)."""
        return bool(
            needs_rechart_kernel(
                self.kind, self.params(), np.asarray(u, dtype=np.float64), self.chart_limit()
            )
        )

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
    ``half_extents`` (a, b) bound the rectangle |u| <= a, |v| <= b (a box contact geom's face,
    the paper's plate).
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


def _check_rotation(R: FloatArray, name: str) -> FloatArray:
    R = np.array(R, dtype=np.float64)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise ReorientError(f"{name} must be a finite 3x3 rotation matrix, got shape {R.shape}")
    if not (np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.linalg.det(R) > 0.0):
        raise ReorientError(f"{name} is not a rotation (R^T R != I or det R <= 0)")
    return R


@dataclass(frozen=True)
class Ellipsoid(Surface):
    """Ellipsoid ``x^2/a^2 + y^2/b^2 + z^2/c^2 = 1`` of {S}, in its normal (Gauss-map) chart.

    Chart: the outward normal is the lat-long direction
    ``n(u, v) = R_chart (cos v cos u, cos v sin u, sin v)`` and the point is the inverse of
    the Gauss map, ``c(u, v) = D^2 n / s`` with ``D = diag(a, b, c)`` and
    ``s = |D n| = sqrt(n^T D^2 n)`` (the gradient of the implicit function
    ``g = x^T D^-2 x - 1`` at c is ``2 n / s``, parallel to n). The contact frame is the
    sphere's lat-long frame of n: ``x = n_u / cos v``, ``y = n_v``, ``z = n``, so z is the
    outward normal by construction and the frame is orthonormal and right-handed.

    Forms: differentiating ``c = D^2 n / s`` gives ``dc = W (dn in frame coordinates)``,
    ``W = (E - f f^T / s^2) / s``, ``E = [x y]^T D^2 [x y]``, ``f = [x y]^T D^2 n``: W is
    the inverse of the shape operator (the Weingarten map ``dn = S dc``), symmetric
    positive definite, its eigenvalues the principal radii of curvature. With
    ``[n_u n_v] = [x y] diag(cos v, 1)``:

    * ``M = W diag(cos v, 1)`` (a full 2 x 2 matrix: this chart is not orthogonal),
    * ``K = [x y]^T [n_u n_v] M^-1 = W^-1`` (the shape operator),
    * ``T = y^T [x_u x_v] M^-1 = (sin v, 0) M^-1 = tan v K[0, :]`` (``y . x_u = sin v``,
      ``y . x_v = 0`` for the lat-long frame).

    At the axis point (a, 0, 0) this gives ``K = diag(a / b^2, a / c^2)`` (and cyclically),
    the classical principal curvatures; ``det K`` is Gauss's curvature
    ``1 / (a^2 b^2 c^2 (x^2/a^4 + y^2/b^4 + z^2/c^4)^2)`` everywhere. For a = b = c the
    forms are the sphere's.

    The chart is singular where ``cos v = 0`` (the directions ``+-R_chart e_z``); a point
    with ``|v| > max_latitude`` asks for a new chart with the point's normal on its
    equator (:meth:`rechart`), exactly as the :class:`Sphere` does.
    """

    kind: ClassVar[int] = ELLIPSOID
    semi_axes: tuple[float, float, float]
    R_surface_chart: FloatArray = field(default_factory=lambda: np.eye(3))
    max_latitude: float = 1.0
    _params: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if len(self.semi_axes) != 3:
            raise ReorientError(f"an ellipsoid needs 3 semi-axes, got {self.semi_axes!r}")
        axes = tuple(_check_positive(float(v), "ellipsoid semi-axis") for v in self.semi_axes)
        R = _check_rotation(self.R_surface_chart, "ellipsoid chart rotation")
        object.__setattr__(self, "semi_axes", axes)
        out = np.zeros(N_PARAMS)
        out[0:3] = axes
        out[3:6] = R[:, 0]
        out[6:9] = R[:, 1]
        out.flags.writeable = False
        object.__setattr__(self, "_params", out)

    def params(self) -> FloatArray:
        return self._params

    def implicit_gradient(self, p_surface: FloatArray) -> FloatArray:
        """Gradient of ``g(p) = p^T D^-2 p - 1`` at p (3,) [1/m]; outward on the surface."""
        return 2.0 * np.asarray(p_surface, dtype=np.float64) / np.square(self.semi_axes)

    def chart_limit(self) -> float:
        return self.max_latitude

    def rechart(self, u: FloatArray) -> tuple[Ellipsoid, FloatArray]:
        frame = self.forms(u).frame
        # New chart: the normal on the equator at longitude 0 (the frame's z as the new
        # chart x axis, its x as the new y; the new pole is the old y, 90 deg away).
        R_new = np.column_stack((frame[:, 2], frame[:, 0], frame[:, 1]))
        return Ellipsoid(self.semi_axes, R_new, self.max_latitude), np.zeros(2)


@dataclass(frozen=True)
class Capsule(Surface):
    """Capsule of ``radius`` r about the z axis of {S}: the cylinder side ``|z| <= h``
    (``half_length`` h) closed by two hemispheres centred at ``z = +-h``.

    Two charts (``chart``):

    * ``"meridian"`` (the default): u the azimuth about z, v = w the arc length along the
      meridian, ``w in [-h - r pi/2, h + r pi/2]``. With the cap latitude
      ``phi = (|w| - h)_+ / r sign(w)``: ``c = (r cos phi cos u, r cos phi sin u,
      z_c + r sin phi)``, ``z_c = clamp(w, -h, h)``. Frame ``x = (-sin u, cos u, 0)``,
      ``y = (-sin phi cos u, -sin phi sin u, cos phi)``, ``z`` the outward normal
      ``(cos phi cos u, cos phi sin u, sin phi)``. ``M = diag(r cos phi, 1)``; on the side
      ``K = diag(1/r, 0)``, ``T = 0`` (the cylinder's forms); on a cap ``K = I / r``,
      ``T = (tan phi / r, 0)`` (the sphere's, phi its latitude). The chart is C^1 across
      the two seams ``|w| = h`` (point, frame and metric are continuous, the curvature
      jumps as the capsule's own curvature does), so rolling across a seam needs no chart
      change. It is singular at the tips (``|phi| = pi/2``): a point with
      ``|w| > h + r max_latitude`` asks for a tip chart.
    * ``"tip+"`` / ``"tip-"``: the lat-long chart of the hemisphere at z = +h / -h with
      the tip on the chart's equator at longitude 0 and the chart's poles on the seam
      circle, at azimuth ``alpha`` and ``alpha + pi`` (``R_chart`` columns ``s e_z``,
      ``s (sin alpha, -cos alpha, 0)``, ``(cos alpha, sin alpha, 0)``, s = +-1). Its forms
      are the sphere's. A point more than ``tip_max_angle`` from the tip (``cos u cos v <
      cos tip_max_angle``) asks for the meridian chart again. With the defaults
      (max_latitude 1.0 rad, tip_max_angle 1.2 rad) the switch has hysteresis, the tip
      chart stays 0.37 rad from its own poles and from the seam, and the meridian chart
      0.57 rad from the tips.

    ``edge_distance`` is inf: the capsule is closed and both seams are inside a chart.
    """

    kind: ClassVar[int] = CAPSULE
    radius: float
    half_length: float
    chart: str = "meridian"
    alpha: float = 0.0
    max_latitude: float = 1.0
    tip_max_angle: float = 1.2
    _params: FloatArray = field(init=False, repr=False, compare=False)

    _CHARTS: ClassVar[dict[str, float]] = {"meridian": 0.0, "tip+": 1.0, "tip-": -1.0}

    def __post_init__(self) -> None:
        _check_positive(self.radius, "capsule radius")
        if not (math.isfinite(self.half_length) and self.half_length >= 0.0):
            raise ReorientError(
                f"capsule half length must be finite and >= 0, got {self.half_length!r}"
            )
        if self.chart not in self._CHARTS:
            raise ReorientError(
                f"unknown capsule chart {self.chart!r} (charts: {', '.join(self._CHARTS)})"
            )
        if not (0.0 < self.max_latitude < math.pi / 2 and 0.0 < self.tip_max_angle < math.pi / 2):
            raise ReorientError("capsule chart limits must lie in (0, pi/2) rad")
        if math.pi / 2 - self.max_latitude >= self.tip_max_angle:
            raise ReorientError(
                "capsule tip_max_angle must exceed pi/2 - max_latitude (the charts must overlap)"
            )
        object.__setattr__(
            self,
            "_params",
            _packed(
                self.radius,
                self.half_length,
                self._CHARTS[self.chart],
                self.alpha,
                self.max_latitude,
                math.cos(self.tip_max_angle),
            ),  # fmt: skip
        )

    def params(self) -> FloatArray:
        return self._params

    def implicit_gradient(self, p_surface: FloatArray) -> FloatArray:
        """Gradient of the signed distance ``|p - clamp_axis(p)| - r`` (unit, outward)."""
        p = np.asarray(p_surface, dtype=np.float64)
        q = np.array([0.0, 0.0, min(max(float(p[2]), -self.half_length), self.half_length)])
        d = p - q
        return d / np.linalg.norm(d)

    def chart_limit(self) -> float:
        if self.chart == "meridian":
            return self.half_length + self.radius * self.max_latitude
        return math.inf

    def _with_chart(self, chart: str, alpha: float) -> Capsule:
        return Capsule(
            self.radius, self.half_length, chart, alpha, self.max_latitude, self.tip_max_angle
        )

    def rechart(self, u: FloatArray) -> tuple[Capsule, FloatArray]:
        point = self.point(u)
        if self.chart == "meridian":
            if abs(float(u[1])) <= self.half_length:
                return self, np.asarray(u, dtype=np.float64)
            # The tip chart whose equator is the point's meridian: poles along the
            # meridian frame's x, the point on the equator at angle (pi/2 - |phi|) from
            # the tip.
            new = self._with_chart("tip+" if u[1] > 0 else "tip-", float(u[0]) + math.pi / 2)
        else:
            new = self._with_chart("meridian", 0.0)
        return new, new.project(point)

    def project(self, p_surface: FloatArray) -> FloatArray:
        p = np.asarray(p_surface, dtype=np.float64)
        if self.chart == "meridian":
            q = min(max(float(p[2]), -self.half_length), self.half_length)
            if math.hypot(float(p[0]), float(p[1]), float(p[2]) - q) < 1e-15:
                raise ReorientError("cannot project a point on the capsule's axis segment")
        return super().project(p)
