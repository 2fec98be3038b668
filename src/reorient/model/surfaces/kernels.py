"""Compiled surface kernels: one implementation of every surface formula.

Every surface is described by a kind code and a parameter vector of length
:data:`N_PARAMS`, so that CONNECT's compiled loop (:mod:`reorient.model.contact_kinematics`,
:mod:`reorient.connect.kinematic_kernel`) can evaluate it without Python objects. The classes in
:mod:`reorient.model.surfaces.charts` call these same kernels.

Parameter vectors (unused entries are 0):

* ``SPHERE``: radius r, then the chart rotation ``R_surface_chart`` row-major (9).
* ``PLANE``: half extents (a, b) of the rectangle |u| <= a, |v| <= b.
* ``CYLINDER``: radius r, half length h.
* ``ELLIPSOID``: semi-axes (a, b, c) along the x, y, z axes of {S}, then the first two
  columns of the chart rotation ``R_surface_chart`` (3 + 3); the third is their cross
  product (so the 12 numbers of axes and rotation fit in 9).
* ``CAPSULE``: radius r, half length h of the cylinder side (axis z), the chart code
  (0: the meridian chart; +1 / -1: the tip chart at z = +h / -h), the tip chart's angle
  alpha, the meridian chart's max latitude on the caps [rad], and cos of the tip chart's
  max angle from the tip.

The sphere, plane and cylinder branches are the original ones, unchanged (the paper's
plans are hash-tested); new kinds were added as new branches.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

SPHERE, PLANE, CYLINDER, ELLIPSOID, CAPSULE = 0, 1, 2, 3, 4
#: Length of every surface's parameter vector (the sphere's: radius and its 3x3 chart).
N_PARAMS = 10

#: Capsule chart codes (``params[2]``).
CAPSULE_MERIDIAN, CAPSULE_TIP_TOP, CAPSULE_TIP_BOTTOM = 0.0, 1.0, -1.0


@njit(cache=True)
def _contact_residual(
    kind_O: int, params_O: FloatArray, R_O: FloatArray, p_O: FloatArray,
    kind_F: int, params_F: FloatArray, R_F: FloatArray, p_F: FloatArray, e: FloatArray,
    u: FloatArray, c: FloatArray, fr: FloatArray, cO: FloatArray, FO: FloatArray,
    MO: FloatArray, KO: FloatArray, TO: FloatArray, cF: FloatArray, FF: FloatArray,
    MF: FloatArray, KF: FloatArray, TF: FloatArray, r: FloatArray,
) -> float:  # pragma: no cover - compiled  # fmt: skip
    """r (4,) := (r1, r2) of :func:`contact_newton_kernel` at eta = e, with both surfaces'
    forms left in the scratch arrays; returns the residual's size [m]."""
    u[0], u[1] = e[0], e[1]
    _placed_forms(kind_O, params_O, R_O, p_O, u, cO, FO, MO, KO, TO, c, fr)
    u[0], u[1] = e[2], e[3]
    _placed_forms(kind_F, params_F, R_F, p_F, u, cF, FF, MF, KF, TF, c, fr)
    rho = 1.0 / max(abs(KO[0, 0]) + abs(KO[1, 1]) + abs(KO[0, 1]), 1e-300)
    worst = 0.0
    for a in range(2):
        s1 = 0.0
        s2 = 0.0
        for k in range(3):
            s1 += FF[k, a] * (FO[k, 2] + FF[k, 2])
            s2 += FF[k, a] * (cO[k] - cF[k])
        r[a], r[2 + a] = s1, s2
        worst = max(worst, abs(s1) * rho, abs(s2))
    return worst


#: Newton iterations of the ellipsoid's closest-point solve (it converges in < 10 from the
#: safeguarded start for points within a semi-axis of the surface; the cap is for safety).
ELLIPSOID_NEWTON_MAX = 60


@njit(cache=True)
def _ellipsoid_rotation(params: FloatArray, R: FloatArray) -> None:  # pragma: no cover
    """R (3, 3) := the ellipsoid's chart rotation, its third column c0 x c1."""
    for i in range(3):
        R[i, 0] = params[3 + i]
        R[i, 1] = params[6 + i]
    R[0, 2] = R[1, 0] * R[2, 1] - R[2, 0] * R[1, 1]
    R[1, 2] = R[2, 0] * R[0, 1] - R[0, 0] * R[2, 1]
    R[2, 2] = R[0, 0] * R[1, 1] - R[1, 0] * R[0, 1]


@njit(cache=True)
def _capsule_tip_rotation(params: FloatArray, R: FloatArray) -> None:  # pragma: no cover
    """R (3, 3) := the capsule tip chart's rotation: columns (s e_z, s (sin a, -cos a, 0),
    (cos a, sin a, 0)) with s = +-1 the tip and a = alpha: the tip on the chart's equator at
    longitude 0, the chart's poles on the seam circle."""
    s = params[2]
    ca, sa = math.cos(params[3]), math.sin(params[3])
    R[0, 0], R[0, 1], R[0, 2] = 0.0, s * sa, ca
    R[1, 0], R[1, 1], R[1, 2] = 0.0, -s * ca, sa
    R[2, 0], R[2, 1], R[2, 2] = s, 0.0, 0.0


@njit(cache=True)
def _ellipsoid_latlong_frame(
    params: FloatArray, u: FloatArray, frame: FloatArray
) -> tuple[float, float]:  # pragma: no cover - compiled
    """frame := R F0(u) with the ellipsoid's chart rotation R read from params (no
    allocation); returns (cos v, sin v)."""
    cu, su = math.cos(u[0]), math.sin(u[0])
    cv, sv = math.cos(u[1]), math.sin(u[1])
    x0, x1 = -su, cu
    y0, y1, y2 = -sv * cu, -sv * su, cv
    z0, z1, z2 = cv * cu, cv * su, sv
    a0, a1, a2 = params[3], params[4], params[5]
    b0, b1, b2 = params[6], params[7], params[8]
    c0, c1, c2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    frame[0, 0] = a0 * x0 + b0 * x1
    frame[1, 0] = a1 * x0 + b1 * x1
    frame[2, 0] = a2 * x0 + b2 * x1
    frame[0, 1] = a0 * y0 + b0 * y1 + c0 * y2
    frame[1, 1] = a1 * y0 + b1 * y1 + c1 * y2
    frame[2, 1] = a2 * y0 + b2 * y1 + c2 * y2
    frame[0, 2] = a0 * z0 + b0 * z1 + c0 * z2
    frame[1, 2] = a1 * z0 + b1 * z1 + c1 * z2
    frame[2, 2] = a2 * z0 + b2 * z1 + c2 * z2
    return cv, sv


@njit(cache=True)
def _latlong_frame(
    R: FloatArray, u: FloatArray, frame: FloatArray
) -> tuple[float, float]:  # pragma: no cover - compiled
    """frame := R F0(u), F0 the unit sphere's lat-long Gauss frame; returns (cos v, sin v)."""
    cu, su = math.cos(u[0]), math.sin(u[0])
    cv, sv = math.cos(u[1]), math.sin(u[1])
    x0, x1, x2 = -su, cu, 0.0
    y0, y1, y2 = -sv * cu, -sv * su, cv
    z0, z1, z2 = cv * cu, cv * su, sv
    for i in range(3):
        a, b, c = R[i, 0], R[i, 1], R[i, 2]
        frame[i, 0] = a * x0 + b * x1 + c * x2
        frame[i, 1] = a * y0 + b * y1 + c * y2
        frame[i, 2] = a * z0 + b * z1 + c * z2
    return cv, sv


@njit(cache=True)
def _latlong_of(R: FloatArray, d: FloatArray, u: FloatArray) -> None:  # pragma: no cover
    """u := (longitude, latitude) of the direction R^T d (d need not be unit)."""
    m0 = R[0, 0] * d[0] + R[1, 0] * d[1] + R[2, 0] * d[2]
    m1 = R[0, 1] * d[0] + R[1, 1] * d[1] + R[2, 1] * d[2]
    m2 = R[0, 2] * d[0] + R[1, 2] * d[1] + R[2, 2] * d[2]
    n = math.sqrt(m0 * m0 + m1 * m1 + m2 * m2)
    u[0] = math.atan2(m1, m0)
    u[1] = math.asin(max(-1.0, min(1.0, m2 / n)))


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
    elif kind == CYLINDER:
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
    elif kind == ELLIPSOID:
        _ellipsoid_forms(params, u, point, frame, M, K, T)
    elif kind == CAPSULE:
        _capsule_forms(params, u, point, frame, M, K, T)


@njit(cache=True)
def _ellipsoid_forms(
    params: FloatArray, u: FloatArray, point: FloatArray, frame: FloatArray, M: FloatArray,
    K: FloatArray, T: FloatArray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """The ellipsoid in its normal (Gauss-map) chart; see :class:`Ellipsoid` for the math."""
    cv, sv = _ellipsoid_latlong_frame(params, u, frame)
    d0, d1, d2 = params[0] * params[0], params[1] * params[1], params[2] * params[2]
    n0, n1, n2 = frame[0, 2], frame[1, 2], frame[2, 2]
    s2 = d0 * n0 * n0 + d1 * n1 * n1 + d2 * n2 * n2
    s = math.sqrt(s2)
    point[0], point[1], point[2] = d0 * n0 / s, d1 * n1 / s, d2 * n2 / s
    x0, x1, x2 = frame[0, 0], frame[1, 0], frame[2, 0]
    y0, y1, y2 = frame[0, 1], frame[1, 1], frame[2, 1]
    e00 = d0 * x0 * x0 + d1 * x1 * x1 + d2 * x2 * x2
    e01 = d0 * x0 * y0 + d1 * x1 * y1 + d2 * x2 * y2
    e11 = d0 * y0 * y0 + d1 * y1 * y1 + d2 * y2 * y2
    f0 = d0 * x0 * n0 + d1 * x1 * n1 + d2 * x2 * n2
    f1 = d0 * y0 * n0 + d1 * y1 * n1 + d2 * y2 * n2
    # W: the inverse of the shape operator in the (x, y) basis (principal radii).
    w00 = (e00 - f0 * f0 / s2) / s
    w01 = (e01 - f0 * f1 / s2) / s
    w11 = (e11 - f1 * f1 / s2) / s
    M[0, 0], M[0, 1] = w00 * cv, w01
    M[1, 0], M[1, 1] = w01 * cv, w11
    det = w00 * w11 - w01 * w01
    K[0, 0], K[0, 1] = w11 / det, -w01 / det
    K[1, 0], K[1, 1] = -w01 / det, w00 / det
    tv = sv / cv
    T[0], T[1] = tv * K[0, 0], tv * K[0, 1]


@njit(cache=True)
def _capsule_forms(
    params: FloatArray, u: FloatArray, point: FloatArray, frame: FloatArray, M: FloatArray,
    K: FloatArray, T: FloatArray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """The capsule in its meridian chart or a tip chart; see :class:`Capsule`."""
    r, h = params[0], params[1]
    if params[2] == CAPSULE_MERIDIAN:
        w = u[1]
        on_cap = True
        if w > h:
            phi, zc = (w - h) / r, h
        elif w < -h:
            phi, zc = (w + h) / r, -h
        else:
            phi, zc = 0.0, w
            on_cap = False
        cu, su = math.cos(u[0]), math.sin(u[0])
        cp, sp = math.cos(phi), math.sin(phi)
        point[0], point[1], point[2] = r * cp * cu, r * cp * su, zc + r * sp
        frame[0, 0], frame[1, 0], frame[2, 0] = -su, cu, 0.0
        frame[0, 1], frame[1, 1], frame[2, 1] = -sp * cu, -sp * su, cp
        frame[0, 2], frame[1, 2], frame[2, 2] = cp * cu, cp * su, sp
        M[0, 0] = r * cp
        M[1, 1] = 1.0
        K[0, 0] = 1.0 / r
        if on_cap:
            K[1, 1] = 1.0 / r
            T[0] = sp / (cp * r)
    else:
        # R = [[0, s sa, ca], [0, -s ca, sa], [s, 0, 0]] (see _capsule_tip_rotation)
        tip = params[2]
        ca, sa = math.cos(params[3]), math.sin(params[3])
        cu, su = math.cos(u[0]), math.sin(u[0])
        cv, sv = math.cos(u[1]), math.sin(u[1])
        x1 = cu
        y0, y1, y2 = -sv * cu, -sv * su, cv
        z0, z1, z2 = cv * cu, cv * su, sv
        frame[0, 0], frame[1, 0], frame[2, 0] = tip * sa * x1, -tip * ca * x1, -tip * su
        frame[0, 1] = tip * sa * y1 + ca * y2
        frame[1, 1] = -tip * ca * y1 + sa * y2
        frame[2, 1] = tip * y0
        frame[0, 2] = tip * sa * z1 + ca * z2
        frame[1, 2] = -tip * ca * z1 + sa * z2
        frame[2, 2] = tip * z0
        for i in range(3):
            point[i] = r * frame[i, 2]
        point[2] += tip * h
        M[0, 0] = r * cv
        M[1, 1] = r
        K[0, 0] = 1.0 / r
        K[1, 1] = 1.0 / r
        T[0] = sv / (cv * r)


@njit(cache=True)
def ellipsoid_foot_kernel(
    axes: FloatArray, p: FloatArray, foot: FloatArray
) -> float:  # pragma: no cover - compiled
    """foot (3,) := the point of the ellipsoid x^2/a^2 + y^2/b^2 + z^2/c^2 = 1 nearest to p.

    The foot is ``x_i = d_i p_i / (d_i + t)`` (d_i = axes_i^2), t the largest root of
    ``F(t) = sum (axes_i p_i / (d_i + t))^2 - 1`` (the Lagrange condition of the nearest
    point). F is convex and decreasing on t > -min d_i, so Newton from a start with
    F >= 0 (``t0 = max_i(axes_i |p_i| - d_i)``) climbs monotonically to the root; the
    iteration stops when a step no longer moves t (to round-off). Returns the signed
    distance [m] (> 0 outside). Deep inside, on the shortest axis' mid-plane, the foot
    is not unique; the one on the positive side of that axis is returned.
    """
    t = -math.inf
    for i in range(3):
        t = max(t, axes[i] * abs(p[i]) - axes[i] * axes[i])
    dmin = min(axes[0] * axes[0], min(axes[1] * axes[1], axes[2] * axes[2]))
    floor = -dmin * (1.0 - 1e-15)
    floored = not t > floor
    t = max(t, floor)
    g = 0.0
    for i in range(3):
        g += (p[i] / axes[i]) ** 2
    k = 0 if axes[0] <= min(axes[1], axes[2]) else (1 if axes[1] <= axes[2] else 2)
    F0 = -1.0
    for i in range(3):
        F0 += (axes[i] * p[i] / (axes[i] * axes[i] + t)) ** 2
    if floored and F0 < 0.0:
        # Deep inside, on the shortest axis' mid-plane (p_k = 0): the foot is not unique
        # (the medial sheet); take the one with x_k >= 0 (Eberly's degenerate case).
        acc = 0.0
        for i in range(3):
            if i != k:
                d = axes[i] * axes[i]
                foot[i] = d * p[i] / (d - dmin)
                acc += (foot[i] / axes[i]) ** 2
        foot[k] = axes[k] * math.sqrt(max(0.0, 1.0 - acc))
        return -math.sqrt((p[0] - foot[0]) ** 2 + (p[1] - foot[1]) ** 2 + (p[2] - foot[2]) ** 2)
    for _ in range(ELLIPSOID_NEWTON_MAX):
        F = -1.0
        dF = 0.0
        for i in range(3):
            q = axes[i] * p[i] / (axes[i] * axes[i] + t)
            F += q * q
            dF -= 2.0 * q * q / (axes[i] * axes[i] + t)
        if dF == 0.0:
            break
        t_new = t - F / dF
        if not t_new > t:  # monotone from the left: no progress means converged
            break
        t = t_new
    for i in range(3):
        d = axes[i] * axes[i]
        foot[i] = d * p[i] / (d + t)
    dist = math.sqrt((p[0] - foot[0]) ** 2 + (p[1] - foot[1]) ** 2 + (p[2] - foot[2]) ** 2)
    return dist if g >= 1.0 else -dist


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
    elif kind == CYLINDER:
        u[0], u[1] = math.atan2(p[1], p[0]), p[2]
    elif kind == ELLIPSOID:
        foot = np.empty(3)
        ellipsoid_foot_kernel(params[0:3], p, foot)
        for i in range(3):  # the outward normal at the foot, up to scale
            foot[i] = foot[i] / (params[i] * params[i])
        R = np.empty((3, 3))
        _ellipsoid_rotation(params, R)
        _latlong_of(R, foot, u)
    elif kind == CAPSULE:
        r, h = params[0], params[1]
        if params[2] == CAPSULE_MERIDIAN:
            qz = min(max(p[2], -h), h)
            dz = p[2] - qz
            u[0] = math.atan2(p[1], p[0])
            u[1] = qz + r * math.atan2(dz, math.hypot(p[0], p[1]))
        else:
            R = np.empty((3, 3))
            _capsule_tip_rotation(params, R)
            d = np.empty(3)
            d[0], d[1], d[2] = p[0], p[1], p[2] - params[2] * h
            _latlong_of(R, d, u)


@njit(cache=True)
def align_kernel(
    kind: int, params: FloatArray, n: FloatArray, u: FloatArray
) -> None:  # pragma: no cover
    """u (2,) := the chart point whose outward normal is n (unit, in {S}); u holds the guess.

    Where the Gauss map is not invertible (plane; cylinder and capsule side along the
    axis) the free coordinates keep their guessed values (clamped to the capsule's side).
    """
    if kind == SPHERE:
        project_kernel(kind, params, n, u)
    elif kind == CYLINDER:
        u[0] = math.atan2(n[1], n[0])
    elif kind == ELLIPSOID:
        R = np.empty((3, 3))
        _ellipsoid_rotation(params, R)
        _latlong_of(R, n, u)
    elif kind == CAPSULE:
        r, h = params[0], params[1]
        if params[2] == CAPSULE_MERIDIAN:
            u[0] = math.atan2(n[1], n[0])
            phi = math.atan2(n[2], math.hypot(n[0], n[1]))
            if phi > 0.0:
                u[1] = h + r * phi
            elif phi < 0.0:
                u[1] = -h + r * phi
            else:
                u[1] = min(max(u[1], -h), h)
        else:
            R = np.empty((3, 3))
            _capsule_tip_rotation(params, R)
            _latlong_of(R, n, u)


@njit(cache=True)
def edge_kernel(kind: int, params: FloatArray, u: FloatArray) -> float:  # pragma: no cover
    """Distance [m] from u to the edge of the surface's bounded part (inf when unbounded)."""
    if kind == PLANE:
        return min(params[0] - abs(u[0]), params[1] - abs(u[1]))
    if kind == CYLINDER:
        return params[1] - abs(u[1])
    return math.inf


@njit(cache=True)
def needs_rechart_kernel(
    kind: int, params: FloatArray, u: FloatArray, chart_limit: float
) -> bool:  # pragma: no cover - compiled
    """True when u is near a singular point of its chart (or off a capsule tip chart).

    For every chart except a capsule's tip chart this is ``|u[1]| > chart_limit`` (the
    test the compiled loop makes today; ``chart_limit`` is :meth:`Surface.chart_limit`).
    A capsule tip chart is left when the point is more than its max angle from the tip:
    ``cos u cos v < params[5]`` (the angle from the tip is acos(cos u cos v)).
    """
    if kind == CAPSULE and params[2] != CAPSULE_MERIDIAN:
        return math.cos(u[0]) * math.cos(u[1]) < params[5]
    return abs(u[1]) > chart_limit


@njit(cache=True)
def chart_rates_kernel(
    M: FloatArray, a0: float, a1: float
) -> tuple[float, float]:  # pragma: no cover - compiled
    """xi_dot := M^-1 a: chart rates from the tangent velocity a = M xi_dot (eq. (4)).

    For a diagonal M (every orthogonal chart) this is exactly ``(a0 / M00, a1 / M11)``,
    the division the compiled Montana kernel makes today, so orthogonal charts keep their
    numbers bit for bit; a full M (the ellipsoid's normal chart) is solved by Cramer's rule.
    """
    if M[0, 1] == 0.0 and M[1, 0] == 0.0:
        return a0 / M[0, 0], a1 / M[1, 1]
    det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
    return (M[1, 1] * a0 - M[0, 1] * a1) / det, (M[0, 0] * a1 - M[1, 0] * a0) / det


@njit(cache=True)
def _solve4(A: FloatArray, b: FloatArray, x: FloatArray) -> bool:  # pragma: no cover
    """x := A^-1 b for a 4 x 4 A (Gaussian elimination, partial pivoting); False if singular."""
    M = A.copy()
    y = b.copy()
    for col in range(4):
        piv = col
        for r in range(col + 1, 4):
            if abs(M[r, col]) > abs(M[piv, col]):
                piv = r
        if abs(M[piv, col]) < 1e-300:
            return False
        if piv != col:
            for k in range(4):
                M[col, k], M[piv, k] = M[piv, k], M[col, k]
            y[col], y[piv] = y[piv], y[col]
        for r in range(col + 1, 4):
            f = M[r, col] / M[col, col]
            for k in range(col, 4):
                M[r, k] -= f * M[col, k]
            y[r] -= f * y[col]
    for r in range(3, -1, -1):
        acc = y[r]
        for k in range(r + 1, 4):
            acc -= M[r, k] * x[k]
        x[r] = acc / M[r, r]
    return True


@njit(cache=True)
def _placed_forms(
    kind: int, params: FloatArray, R: FloatArray, p: FloatArray, u: FloatArray,
    point: FloatArray, frame: FloatArray, M: FloatArray, K: FloatArray, T: FloatArray,
    c: FloatArray, fr: FloatArray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """Forms at u with point and frame mapped to {U} by (R, p) (c, fr: scratch)."""
    forms_kernel(kind, params, u, c, fr, M, K, T)
    for a in range(3):
        acc = p[a]
        for b in range(3):
            acc += R[a, b] * c[b]
            f = 0.0
            for k in range(3):
                f += R[a, k] * fr[k, b]
            frame[a, b] = f
        point[a] = acc


#: Newton iterations of :func:`contact_newton_kernel` (quadratic: 3-5 from a predictor).
CONTACT_NEWTON_MAX = 30


@njit(cache=True)
def contact_newton_kernel(
    kind_O: int, params_O: FloatArray, R_O: FloatArray, p_O: FloatArray,
    kind_F: int, params_F: FloatArray, R_F: FloatArray, p_F: FloatArray,
    eta: FloatArray, tol: float,
) -> tuple[float, int]:  # pragma: no cover - compiled  # fmt: skip
    """Move eta (5,) in place to the geometric contact of two placed surfaces near it.

    The object's surface (kind_O, params_O) sits at (R_O, p_O) in {U}, the finger's at
    (R_F, p_F). Unknowns: the chart points xi_O = eta[0:2], xi_F = eta[2:4]. Equations, in
    the tangent coordinates P_F = [x_F y_F] of the finger's frame:

    * ``r1 = P_F^T (z_O + z_F) = 0`` (opposed normals),
    * ``r2 = P_F^T (c_O - c_F) = 0`` (the points' difference along the normal).

    Newton with the Jacobian from Montana's forms (``dc = P M dxi``, ``dz = P K M dxi``):
    ``J = [[Q K_O M_O, K_F M_F], [Q M_O, -(I + gap K_F) M_F]]``, ``Q = P_F^T P_O``, gap the
    signed normal distance (the derivative of P_F^T acting on ``gap z_F`` gives the
    ``gap K_F`` term; on ``z_O + z_F``, which vanishes at the solution, it is dropped, which
    keeps the convergence quadratic). A step that does not reduce the residual is halved
    (up to 30 times). Stops when the residual (in metres, r1 scaled by the object's
    smallest radius of curvature at the point) is below ``tol``. Then ``eta[4]`` := psi
    from the two frames.

    Returns (gap [m], iterations; -1 when J was singular, the residual did not fall below
    tol, or the normals found are parallel instead of opposed (r1 = 0 on the far side of a
    body, from a poor guess); eta then holds the best iterate).
    """
    cO = np.empty(3)
    cF = np.empty(3)
    FO = np.empty((3, 3))
    FF = np.empty((3, 3))
    MO = np.empty((2, 2))
    KO = np.empty((2, 2))
    TO = np.empty(2)
    MF = np.empty((2, 2))
    KF = np.empty((2, 2))
    TF = np.empty(2)
    c = np.empty(3)
    fr = np.empty((3, 3))
    J = np.empty((4, 4))
    r = np.empty(4)
    dx = np.empty(4)
    u = np.empty(2)
    trial = np.empty(5)
    best = np.empty(5)
    best[:] = eta

    res = _contact_residual(
        kind_O, params_O, R_O, p_O, kind_F, params_F, R_F, p_F, eta, u, c, fr,
        cO, FO, MO, KO, TO, cF, FF, MF, KF, TF, r,
    )  # fmt: skip
    iterations = 0
    converged = res <= tol
    while not converged and iterations < CONTACT_NEWTON_MAX:
        iterations += 1
        gap = 0.0
        for k in range(3):
            gap += (cO[k] - cF[k]) * FF[k, 2]
        # Q = P_F^T P_O (2 x 2)
        q00 = FF[0, 0] * FO[0, 0] + FF[1, 0] * FO[1, 0] + FF[2, 0] * FO[2, 0]
        q01 = FF[0, 0] * FO[0, 1] + FF[1, 0] * FO[1, 1] + FF[2, 0] * FO[2, 1]
        q10 = FF[0, 1] * FO[0, 0] + FF[1, 1] * FO[1, 0] + FF[2, 1] * FO[2, 0]
        q11 = FF[0, 1] * FO[0, 1] + FF[1, 1] * FO[1, 1] + FF[2, 1] * FO[2, 1]
        for a in range(2):
            qa0 = q00 if a == 0 else q10
            qa1 = q01 if a == 0 else q11
            for b in range(2):
                # (Q K_O M_O)[a, b], (Q M_O)[a, b]
                km0 = KO[0, 0] * MO[0, b] + KO[0, 1] * MO[1, b]
                km1 = KO[1, 0] * MO[0, b] + KO[1, 1] * MO[1, b]
                J[a, b] = qa0 * km0 + qa1 * km1
                J[2 + a, b] = qa0 * MO[0, b] + qa1 * MO[1, b]
                kmF = KF[a, 0] * MF[0, b] + KF[a, 1] * MF[1, b]
                J[a, 2 + b] = kmF
                J[2 + a, 2 + b] = -(MF[a, b] + gap * kmF)
        for a in range(4):
            r[a] = -r[a]
        if not _solve4(J, r, dx):
            eta[:] = best
            return gap, -1
        step = 1.0
        improved = False
        for _ in range(30):
            for a in range(4):
                trial[a] = best[a] + step * dx[a]
            trial[4] = best[4]
            new_res = _contact_residual(
                kind_O, params_O, R_O, p_O, kind_F, params_F, R_F, p_F, trial, u, c, fr,
                cO, FO, MO, KO, TO, cF, FF, MF, KF, TF, r,
            )  # fmt: skip
            if new_res < res:
                improved = True
                break
            step *= 0.5
        if not improved:
            _contact_residual(
                kind_O, params_O, R_O, p_O, kind_F, params_F, R_F, p_F, best, u, c, fr,
                cO, FO, MO, KO, TO, cF, FF, MF, KF, TF, r,
            )  # fmt: skip
            break
        best[:] = trial
        res = new_res
        converged = res <= tol
    eta[:] = best  # the scratch forms are those of best (the last accepted iterate)
    xy = FF[0, 0] * FO[0, 1] + FF[1, 0] * FO[1, 1] + FF[2, 0] * FO[2, 1]
    xx = FF[0, 0] * FO[0, 0] + FF[1, 0] * FO[1, 0] + FF[2, 0] * FO[2, 0]
    eta[4] = math.atan2(-xy, xx)
    gap = 0.0
    opposed = 0.0
    for k in range(3):
        gap += (cO[k] - cF[k]) * FF[k, 2]
        opposed += FO[k, 2] * FF[k, 2]
    # r1 = 0 also holds for parallel normals (the far side of a body): not a contact.
    return gap, iterations if converged and opposed < 0.0 else -1


@njit(cache=True)
def tangential_mismatch_kernel(
    kind: int, params: FloatArray, R: FloatArray, p: FloatArray, u_predicted: FloatArray,
    u_geometric: FloatArray,
) -> float:  # pragma: no cover - compiled  # fmt: skip
    """Tangential distance [m] between a surface's points at u_predicted and u_geometric.

    The surface sits at (R, p) in {U}; the difference of the two points is taken without
    its component along the normal at the geometric point. With eta before and after the
    re-projection (:func:`contact_newton_kernel`) this is the predictor's mismatch, the
    metric CONNECT records per step.
    """
    c = np.empty(3)
    fr = np.empty((3, 3))
    M = np.empty((2, 2))
    K = np.empty((2, 2))
    T = np.empty(2)
    pa = np.empty(3)
    fa = np.empty((3, 3))
    pb = np.empty(3)
    fb = np.empty((3, 3))
    _placed_forms(kind, params, R, p, u_predicted, pa, fa, M, K, T, c, fr)
    _placed_forms(kind, params, R, p, u_geometric, pb, fb, M, K, T, c, fr)
    dn = 0.0
    for k in range(3):
        dn += (pa[k] - pb[k]) * fb[k, 2]
    acc = 0.0
    for k in range(3):
        t = pa[k] - pb[k] - dn * fb[k, 2]
        acc += t * t
    return math.sqrt(acc)
