"""Closest points of two placed convex surfaces: the geometric contact between them.

CONNECT integrates the contact coordinates with Montana's equations (the predictor); this
module computes where the contact geometrically is, so that the prediction can be
re-projected and the mismatch measured (:func:`tangential_mismatch`).

Frames: each surface lives in its own frame {S}, placed in the base frame {U} by
``(R_base_surface, p_base_surface)`` (:class:`PlacedSurface`). All results are in {U}.

Method: every supported surface is a *core* swept by a ball of radius r:

* sphere: a point core, r its radius; capsule: its axis segment, r its radius;
* ellipsoid: itself (r = 0); plane (box face): the half-space below it (r = 0).

The signed distance of two such bodies is the signed distance of their cores minus the two
radii, with the same normal (exact while the cores are apart, i.e. down to a penetration
of the smaller radius). Core against core:

* point / segment pairs: closed form (segment-segment as in Ericson, *Real-Time Collision
  Detection*, 5.1.9);
* point against ellipsoid: the nearest-point Newton iteration
  (:func:`~reorient.model.surfaces.kernels.ellipsoid_foot_kernel`); segment against ellipsoid:
  the signed distance to a convex set is convex, so along the segment its derivative
  ``n(foot) . axis`` is increasing and its root is bracketed and found by Brent's method;
* ellipsoid against half-space: the ellipsoid's support point, closed form;
* ellipsoid against ellipsoid: the signed distance is ``max over unit n of
  sigma(n) = -h_A(n) - h_B(-n)`` (h the support functions; exact for separated and for
  overlapping convex bodies, where it is minus the penetration depth). Newton's method
  on the sphere of directions with the Riemannian gradient ``P (p_B - p_A)`` and Hessian
  ``-(W_A + W_B) - sigma P`` (W the Hessians of the support functions: the inverse shape
  operators at the support points), with a backtracking line search on sigma.

The result's ``normal`` points from surface a to surface b and is a's outward normal at
``point_a`` (b's outward normal at ``point_b`` is ``-normal``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from reorient.errors import ReorientError
from reorient.model.surfaces.charts import Capsule, Ellipsoid, Plane, Sphere, Surface
from reorient.model.surfaces.kernels import contact_newton_kernel, ellipsoid_foot_kernel

FloatArray = NDArray[np.float64]

#: Surfaces :func:`closest_points` supports.
SUPPORTED = (Sphere, Ellipsoid, Capsule, Plane)

#: Newton iterations of the ellipsoid-ellipsoid solve (quadratic convergence; ~6 used).
MAX_NEWTON = 50


@dataclass(frozen=True)
class PlacedSurface:
    """A surface and the pose of its frame {S} in {U}.

    Attributes:
        surface: the surface, in {S}.
        R_base_surface: shape (3, 3), rotation of {S} in {U}.
        p_base_surface: shape (3,), origin of {S} in {U} [m].
    """

    surface: Surface
    R_base_surface: FloatArray = field(default_factory=lambda: np.eye(3))
    p_base_surface: FloatArray = field(default_factory=lambda: np.zeros(3))

    def to_base(self, p_surface: FloatArray) -> FloatArray:
        """A point of {S} in {U}, shape (3,)."""
        return self.p_base_surface + self.R_base_surface @ p_surface

    def to_surface(self, p_base: FloatArray) -> FloatArray:
        """A point of {U} in {S}, shape (3,)."""
        return self.R_base_surface.T @ (np.asarray(p_base) - self.p_base_surface)


@dataclass(frozen=True)
class ClosestPoints:
    """The closest points of two placed surfaces (the deepest points when they overlap).

    Attributes:
        distance: signed distance [m]; < 0 when the surfaces interpenetrate.
        point_a, point_b: shape (3,), the points on surface a and b, in {U} [m].
        normal: shape (3,), unit, from a to b: a's outward normal at point_a.
        u_a, u_b: shape (2,), the points' chart coordinates on each surface.
    """

    distance: float
    point_a: FloatArray
    point_b: FloatArray
    normal: FloatArray
    u_a: FloatArray
    u_b: FloatArray


# ------------------------------------------------------------------------------- cores
# A core is (kind, data) in {U}: ("point", p), ("segment", (p0, p1)), ("ellipsoid",
# (axes, R, p)), ("halfspace", (n, p)); each with a sweep radius.


def _core(placed: PlacedSurface) -> tuple[str, tuple[FloatArray, ...], float]:
    s, R, p = placed.surface, placed.R_base_surface, placed.p_base_surface
    if isinstance(s, Sphere):
        return "point", (p,), s.radius
    if isinstance(s, Capsule):
        a = R[:, 2] * s.half_length
        return "segment", (p - a, p + a), s.radius
    if isinstance(s, Ellipsoid):
        return "ellipsoid", (np.array(s.semi_axes), R, p), 0.0
    if isinstance(s, Plane):
        return "halfspace", (R[:, 2], p), 0.0
    names = ", ".join(t.__name__ for t in SUPPORTED)
    raise ReorientError(
        f"closest points of a {type(s).__name__} are not supported (supported: {names})"
    )


def _unit(v: FloatArray, what: str) -> FloatArray:
    n = float(np.linalg.norm(v))
    if not n > 1e-15:
        raise ReorientError(f"no unique contact normal: {what} coincide")
    return v / n


def _segment_point(p0: FloatArray, p1: FloatArray, q: FloatArray) -> FloatArray:
    d = p1 - p0
    dd = float(d @ d)
    t = 0.0 if dd == 0.0 else min(max(float((q - p0) @ d) / dd, 0.0), 1.0)
    return p0 + t * d


def _segment_segment(
    p0: FloatArray, p1: FloatArray, q0: FloatArray, q1: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Closest points of segments [p0, p1] and [q0, q1] (Ericson 5.1.9)."""
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a, e, f = float(d1 @ d1), float(d2 @ d2), float(d2 @ r)
    if a <= 1e-30 and e <= 1e-30:
        return p0, q0
    if a <= 1e-30:
        return p0, q0 + min(max(f / e, 0.0), 1.0) * d2
    c = float(d1 @ r)
    if e <= 1e-30:
        return p0 + min(max(-c / a, 0.0), 1.0) * d1, q0
    b = float(d1 @ d2)
    denom = a * e - b * b
    s = min(max((b * f - c * e) / denom, 0.0), 1.0) if denom > 1e-30 * a * e else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        t, s = 0.0, min(max(-c / a, 0.0), 1.0)
    elif t > 1.0:
        t, s = 1.0, min(max((b - c) / a, 0.0), 1.0)
    return p0 + s * d1, q0 + t * d2


def _ellipsoid_foot(
    axes: FloatArray, R: FloatArray, p: FloatArray, q: FloatArray
) -> tuple[float, FloatArray, FloatArray]:
    """(signed distance, foot in {U}, outward unit normal at the foot in {U}) of q."""
    local = R.T @ (q - p)
    foot = np.empty(3)
    dist = float(ellipsoid_foot_kernel(axes, local, foot))
    n_local = foot / np.square(axes)
    return dist, p + R @ foot, R @ (n_local / np.linalg.norm(n_local))


def _ellipsoid_support(
    axes: FloatArray, R: FloatArray, p: FloatArray, n: FloatArray
) -> tuple[FloatArray, FloatArray, float]:
    """(support point in {U}, Hessian of the support function (3, 3) in {U}, h(n))."""
    m = R.T @ n
    D2 = np.square(axes)
    s = math.sqrt(float(m @ (D2 * m)))
    x = D2 * m / s
    H = (np.diag(D2) - np.outer(D2 * m, D2 * m) / (s * s)) / s
    return p + R @ x, R @ H @ R.T, float(n @ p) + s


def _ellipsoid_ellipsoid(
    A: tuple[FloatArray, ...], B: tuple[FloatArray, ...]
) -> tuple[float, FloatArray, FloatArray, FloatArray]:
    n = _unit(B[2] - A[2], "the two ellipsoids' centres")

    def sigma(n: FloatArray) -> tuple[float, FloatArray, FloatArray, FloatArray]:
        pa, Ha, ha = _ellipsoid_support(A[0], A[1], A[2], n)
        pb, Hb, hb = _ellipsoid_support(B[0], B[1], B[2], -n)
        return -ha - hb, pa, pb, Ha + Hb

    value, pa, pb, H = sigma(n)
    scale = float(max(A[0].max(), B[0].max()))
    for _ in range(MAX_NEWTON):
        P = np.eye(3) - np.outer(n, n)
        grad = P @ (pb - pa)
        if float(np.linalg.norm(grad)) <= 1e-15 * scale:
            break
        hess = P @ H @ P + value * P + np.outer(n, n)
        step = np.linalg.solve(hess, grad)
        step = P @ step
        for _ in range(40):
            trial = n + step
            trial = trial / np.linalg.norm(trial)
            t_value, t_pa, t_pb, t_H = sigma(trial)
            if t_value >= value - 1e-15 * scale:
                break
            step = 0.5 * step
        n, value, pa, pb, H = trial, t_value, t_pa, t_pb, t_H
    return value, pa, pb, n


def _core_pair(
    ka: str, A: tuple[FloatArray, ...], kb: str, B: tuple[FloatArray, ...]
) -> tuple[float, FloatArray, FloatArray, FloatArray]:
    """(signed core distance, core point a, core point b, unit normal from a to b)."""
    order = ("point", "segment", "ellipsoid", "halfspace")
    if order.index(ka) > order.index(kb):
        d, pb, pa, n = _core_pair(kb, B, ka, A)
        return d, pa, pb, -n
    if kb in ("point", "segment"):
        if ka == "point" and kb == "point":
            pa, pb = A[0], B[0]
        elif ka == "point":
            pa, pb = A[0], _segment_point(B[0], B[1], A[0])
        else:
            pa, pb = _segment_segment(A[0], A[1], B[0], B[1])
        d = float(np.linalg.norm(pb - pa))
        return d, pa, pb, _unit(pb - pa, "the two cores' closest points")
    if kb == "ellipsoid":
        axes, R, p = B
        if ka == "point":
            d, foot, nb = _ellipsoid_foot(axes, R, p, A[0])
            return d, A[0], foot, -nb
        if ka == "segment":
            p0, p1 = A

            def slope(s: float) -> float:
                _, _, nb = _ellipsoid_foot(axes, R, p, p0 + s * (p1 - p0))
                return float(nb @ (p1 - p0))

            g0, g1 = slope(0.0), slope(1.0)
            if g0 >= 0.0:
                s = 0.0
            elif g1 <= 0.0:
                s = 1.0
            else:
                # Imported here: scipy.optimize costs a noticeable share of the CLI's start.
                from scipy.optimize import brentq

                s = float(brentq(slope, 0.0, 1.0, xtol=1e-15, rtol=1e-15, maxiter=200))
            q = p0 + s * (p1 - p0)
            d, foot, nb = _ellipsoid_foot(axes, R, p, q)
            return d, q, foot, -nb
        return _ellipsoid_ellipsoid(A, B)
    if kb == "halfspace":
        nh, ph = B
        if ka == "point":
            pa = A[0]
        elif ka == "segment":
            pa = A[0] if float((A[0] - A[1]) @ nh) <= 0.0 else A[1]
        elif ka == "ellipsoid":
            pa, _, _ = _ellipsoid_support(A[0], A[1], A[2], -nh)
        else:
            raise ReorientError("closest points of two planes are not defined")
        d = float((pa - ph) @ nh)
        return d, pa, pa - d * nh, -nh
    raise AssertionError(kb)  # pragma: no cover


def closest_points(a: PlacedSurface, b: PlacedSurface) -> ClosestPoints:
    """The closest (or, overlapping, deepest) points of two placed convex surfaces.

    Supported: :class:`Sphere`, :class:`Ellipsoid`, :class:`Capsule` and :class:`Plane`
    (its whole plane: compare ``u`` with :meth:`Plane.contains` for the rectangle), in
    any pairing except plane-plane. Exact to round-off while the cores (the sphere's
    centre, the capsule's axis segment) are outside the other body.

    Raises:
        ReorientError: an unsupported surface type, two planes, or coinciding cores.
    """
    ka, A, ra = _core(a)
    kb, B, rb = _core(b)
    d, pa, pb, n = _core_pair(ka, A, kb, B)
    point_a = pa + ra * n
    point_b = pb - rb * n
    u_a = a.surface.project(a.to_surface(point_a))
    u_b = b.surface.project(b.to_surface(point_b))
    return ClosestPoints(d - ra - rb, point_a, point_b, n, u_a, u_b)


def tangential_mismatch(
    placed: PlacedSurface, u_predicted: FloatArray, point_geometric: FloatArray
) -> float:
    """Tangential distance [m] of the predicted contact from the geometric one.

    The predicted point ``c(u_predicted)`` and the geometric contact point (from
    :func:`closest_points`) are compared in the tangent plane at the geometric point:
    the component of their difference orthogonal to the surface normal there. This is
    the error Montana's integration made between two re-projections.
    """
    p_pred = placed.to_base(placed.surface.point(u_predicted))
    u_geo = placed.surface.project(placed.to_surface(point_geometric))
    n = placed.R_base_surface @ placed.surface.frame(u_geo)[:, 2]
    d = p_pred - np.asarray(point_geometric, dtype=np.float64)
    return float(np.linalg.norm(d - (d @ n) * n))


@dataclass(frozen=True)
class ContactSolution:
    """The geometric contact found from a guess by :func:`contact_from_guess`.

    Attributes:
        eta: shape (5,), (xi_O, xi_F, psi) of the geometric contact.
        gap: signed normal distance [m] of the object's point above the finger's surface.
        iterations: Newton iterations taken; -1 when it did not converge (eta is then the
            best iterate).
    """

    eta: FloatArray
    gap: float
    iterations: int


def contact_from_guess(
    obj: PlacedSurface, finger: PlacedSurface, eta_guess: FloatArray, tol: float = 1e-13
) -> ContactSolution:
    """The geometric contact of two placed surfaces near ``eta_guess`` (5,), by Newton.

    Works for any pair of charts (it needs only Montana's forms), so it is the re-projection
    for pairs whose alternating projections do not converge (a finger more curved than the
    object: the alternation's error grows by about rho_O / rho_F per pass). See
    :func:`reorient.model.surfaces.kernels.contact_newton_kernel`; ``tol`` [m].
    """
    eta = np.array(eta_guess, dtype=np.float64)
    gap, iterations = contact_newton_kernel(
        obj.surface.kind, obj.surface.params(), np.ascontiguousarray(obj.R_base_surface),
        np.ascontiguousarray(obj.p_base_surface, dtype=np.float64),
        finger.surface.kind, finger.surface.params(), np.ascontiguousarray(finger.R_base_surface),
        np.ascontiguousarray(finger.p_base_surface, dtype=np.float64), eta, float(tol),
    )  # fmt: skip
    return ContactSolution(eta, float(gap), int(iterations))
