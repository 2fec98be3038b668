"""Montana's forms of every surface type against finite differences of its own chart.

Second paths: the chart's point ``c(u)`` (for M), the frame (for K and T) by central
differences, and each surface's implicit function (for the normal), all in the general
definitions that hold for any chart (see :mod:`reorient.model.surfaces.charts`):
``M = [x y]^T dc``, ``K = [x y]^T dz M^-1``, ``T = y^T dx M^-1``.

Steps and tolerances: a central difference with step h has truncation error
``h^2 |f'''| / 6`` and round-off ``eps |f| / h``. Each chart coordinate gets a step of
1e-5 of its natural unit (1 rad for angles, the radius for the capsule's arc length), in
which the charts' derivatives are O(point scale) for points and O(1) for unit frame
vectors; both errors are then ~1e-11 relative, and the tolerances (1e-8 relative, divided
by the smallest singular value of M for K and T) leave three orders of margin while a
wrong form (a sign, a factor cos v, a transposed M) is off by O(1).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from reorient.model.surfaces import (
    Capsule,
    Cylinder,
    Ellipsoid,
    Plane,
    Sphere,
    Surface,
)

FloatArray = NDArray[np.float64]
REL_TOL = 1e-8


def implicit_gradient(surface: Surface, p: FloatArray) -> FloatArray:
    """Gradient of each surface's implicit function (outward), by its own formula."""
    if isinstance(surface, Sphere):
        return 2.0 * p
    if isinstance(surface, Plane):
        return np.array([0.0, 0.0, 1.0])
    if isinstance(surface, Cylinder):
        return np.array([2.0 * p[0], 2.0 * p[1], 0.0])
    if isinstance(surface, Ellipsoid):
        return 2.0 * p / np.square(surface.semi_axes)
    assert isinstance(surface, Capsule)
    q = np.array([0.0, 0.0, min(max(p[2], -surface.half_length), surface.half_length)])
    return (p - q) / np.linalg.norm(p - q)


def implicit_value(surface: Surface, p: FloatArray) -> float:
    """The implicit function, in metres (signed distance or its first-order equivalent)."""
    if isinstance(surface, Sphere):
        return float(np.linalg.norm(p)) - surface.radius
    if isinstance(surface, Plane):
        return float(p[2])
    if isinstance(surface, Cylinder):
        return math.hypot(p[0], p[1]) - surface.radius
    if isinstance(surface, Ellipsoid):
        axes = np.array(surface.semi_axes)
        return float(np.linalg.norm(p / axes) - 1.0) * float(axes.min())
    assert isinstance(surface, Capsule)
    q = np.array([0.0, 0.0, min(max(p[2], -surface.half_length), surface.half_length)])
    return float(np.linalg.norm(p - q)) - surface.radius


def _rot(seed: int) -> FloatArray:
    return Rotation.random(random_state=seed).as_matrix()


# name -> (surface, sampler of chart points, step per coordinate)
Sampler = Callable[[np.random.Generator], FloatArray]


def _latlong(rng: np.random.Generator) -> FloatArray:
    return np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-1.2, 1.2)])


def _capsule_side(c: Capsule) -> Sampler:
    # Points on the side and on the caps, kept 10 steps away from the seams |w| = h.
    def sample(rng: np.random.Generator) -> FloatArray:
        while True:
            w = rng.uniform(-c.half_length - 1.2 * c.radius, c.half_length + 1.2 * c.radius)
            if abs(abs(w) - c.half_length) > 1e-4 * c.radius:
                return np.array([rng.uniform(-math.pi, math.pi), w])

    return sample


def _capsule_tip(rng: np.random.Generator) -> FloatArray:
    # Within 1.1 rad of the tip (u, v of the tip chart).
    while True:
        u = np.array([rng.uniform(-1.1, 1.1), rng.uniform(-1.1, 1.1)])
        if math.cos(u[0]) * math.cos(u[1]) > math.cos(1.1):
            return u


CAPSULE = Capsule(0.012, 0.01)
SURFACES: dict[str, tuple[Surface, Sampler, tuple[float, float]]] = {
    "sphere": (Sphere(0.1, _rot(3)), _latlong, (1e-5, 1e-5)),
    "plane": (Plane((0.075, 0.035)), lambda r: r.uniform(-0.05, 0.05, 2), (1e-7, 1e-7)),
    "cylinder": (
        Cylinder(0.05),
        lambda r: np.array([r.uniform(-math.pi, math.pi), r.uniform(-0.1, 0.1)]),
        (1e-5, 5e-7),
    ),
    "ellipsoid": (Ellipsoid((0.03, 0.04, 0.02)), _latlong, (1e-5, 1e-5)),
    "ellipsoid_rotated_chart": (Ellipsoid((0.03, 0.04, 0.02), _rot(5)), _latlong, (1e-5, 1e-5)),
    "ellipsoid_prolate": (Ellipsoid((0.01, 0.01, 0.05), _rot(6)), _latlong, (1e-5, 1e-5)),
    "ellipsoid_flat": (Ellipsoid((0.05, 0.03, 0.004), _rot(8)), _latlong, (1e-5, 1e-5)),
    "capsule_meridian": (CAPSULE, _capsule_side(CAPSULE), (1e-5, 1e-5 * CAPSULE.radius)),
    "capsule_tip_top": (Capsule(0.012, 0.01, "tip+", 0.4), _capsule_tip, (1e-5, 1e-5)),
    "capsule_tip_bottom": (Capsule(0.012, 0.01, "tip-", -2.0), _capsule_tip, (1e-5, 1e-5)),
    "capsule_short": (
        Capsule(0.02, 0.0),
        _capsule_side(Capsule(0.02, 0.0)),
        (1e-5, 1e-5 * 0.02),
    ),
}
NAMES = sorted(SURFACES)


def points(name: str, n: int, seed: int) -> list[FloatArray]:
    _, sample, _ = SURFACES[name]
    rng = np.random.default_rng(seed)
    return [sample(rng) for _ in range(n)]


def differences(
    surface: Surface, u: FloatArray, steps: tuple[float, float]
) -> tuple[FloatArray, FloatArray]:
    """(dc (3, 2), dF (2, 3, 3)): central differences of the point and the frame."""
    dc = np.empty((3, 2))
    dF = np.empty((2, 3, 3))
    for k in range(2):
        e = np.zeros(2)
        e[k] = steps[k]
        fp, fm = surface.forms(u + e), surface.forms(u - e)
        dc[:, k] = (fp.point - fm.point) / (2 * steps[k])
        dF[k] = (fp.frame - fm.frame) / (2 * steps[k])
    return dc, dF


@pytest.mark.parametrize("name", NAMES)
def test_point_lies_on_the_surface(name: str) -> None:
    surface = SURFACES[name][0]
    for u in points(name, 30, seed=1):
        p = surface.point(u)
        assert abs(implicit_value(surface, p)) <= 1e-15 + 1e-14 * float(np.linalg.norm(p))


@pytest.mark.parametrize("name", NAMES)
def test_frame_is_orthonormal_right_handed_with_z_the_implicit_gradient(name: str) -> None:
    surface = SURFACES[name][0]
    for u in points(name, 30, seed=2):
        forms = surface.forms(u)
        F = forms.frame
        np.testing.assert_allclose(F.T @ F, np.eye(3), rtol=0, atol=1e-14)
        assert np.linalg.det(F) == pytest.approx(1.0, abs=1e-14)
        g = implicit_gradient(surface, forms.point)
        np.testing.assert_allclose(F[:, 2], g / np.linalg.norm(g), rtol=0, atol=1e-13)


@pytest.mark.parametrize("name", NAMES)
def test_metric_is_the_chart_jacobian_in_the_frame(name: str) -> None:
    surface, _, steps = SURFACES[name]
    for u in points(name, 20, seed=3):
        forms = surface.forms(u)
        dc, _ = differences(surface, u, steps)
        scale = float(np.abs(dc).max())
        # The chart's tangents lie in the tangent plane ...
        np.testing.assert_allclose(forms.frame[:, 2] @ dc, 0.0, rtol=0, atol=REL_TOL * scale)
        # ... and M is their components along (x, y).
        M_numeric = forms.frame[:, 0:2].T @ dc
        np.testing.assert_allclose(forms.metric, M_numeric, rtol=0, atol=REL_TOL * scale)


@pytest.mark.parametrize("name", NAMES)
def test_curvature_and_torsion_match_differences_of_the_frame(name: str) -> None:
    surface, _, steps = SURFACES[name]
    for u in points(name, 20, seed=4):
        forms = surface.forms(u)
        F, M = forms.frame, forms.metric
        _, dF = differences(surface, u, steps)
        Minv = np.linalg.inv(M)
        dz = np.column_stack((dF[0][:, 2], dF[1][:, 2]))
        dx = np.column_stack((dF[0][:, 0], dF[1][:, 0]))
        K = F[:, 0:2].T @ dz @ Minv
        T = F[:, 1] @ dx @ Minv
        # dF has O(1) entries per step unit; M^-1 scales the error by 1 / sigma_min(M) in
        # step units (steps are 1e-5 of each coordinate's natural unit).
        sigma = float(np.linalg.svd(M / np.array(steps) * 1e-5, compute_uv=False).min())
        tol = REL_TOL / sigma
        np.testing.assert_allclose(forms.curvature, K, rtol=0, atol=tol)
        np.testing.assert_allclose(forms.torsion, T, rtol=0, atol=tol)
        np.testing.assert_allclose(forms.curvature, forms.curvature.T, rtol=0, atol=1e-9 * tol)


def test_sphere_cylinder_and_capsule_principal_curvatures() -> None:
    s, cyl, cap = Sphere(0.1), Cylinder(0.05), Capsule(0.012, 0.01)
    np.testing.assert_allclose(s.forms(np.array([0.2, 0.3])).curvature, np.eye(2) / 0.1)
    np.testing.assert_allclose(cyl.forms(np.array([0.2, 0.3])).curvature, np.diag([20.0, 0.0]))
    side = cap.forms(np.array([0.7, 0.004])).curvature
    np.testing.assert_allclose(side, np.diag([1 / 0.012, 0.0]), rtol=1e-15)
    on_cap = cap.forms(np.array([0.7, 0.015])).curvature
    np.testing.assert_allclose(on_cap, np.eye(2) / 0.012, rtol=1e-15)


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_ellipsoid_principal_curvatures_at_the_axis_points(axis: int, sign: float) -> None:
    """At s e_k the principal curvatures are d_k / d_j^2 for the two other axes j."""
    axes = (0.03, 0.04, 0.02)
    e = Ellipsoid(axes, _rot(9))
    n = np.zeros(3)
    n[axis] = sign
    u = e.align_to_normal(np.zeros(2), n)
    if e.needs_rechart(u):
        e, u = e.rechart(u)
    forms = e.forms(u)
    np.testing.assert_allclose(forms.point, sign * axes[axis] * np.eye(3)[axis], atol=1e-15)
    others = [axes[j] for j in range(3) if j != axis]
    expected = sorted(axes[axis] / r**2 for r in others)
    np.testing.assert_allclose(np.linalg.eigvalsh(forms.curvature), expected, rtol=1e-13)


def test_ellipsoid_gauss_and_mean_curvature_everywhere() -> None:
    """det K = 1 / (a b c)^2 / |D^-2 p|^4 (Gauss); tr K against the classical formula."""
    a, b, c = axes = np.array([0.03, 0.04, 0.02])
    e = Ellipsoid(tuple(axes), _rot(10))
    for u in points("ellipsoid", 30, seed=5):
        forms = e.forms(u)
        x, y, z = forms.point
        w = x**2 / a**4 + y**2 / b**4 + z**2 / c**4
        gauss = 1.0 / ((a * b * c) ** 2 * w**2)
        assert np.linalg.det(forms.curvature) == pytest.approx(gauss, rel=1e-12)
        # The classical mean curvature H = (|p|^2 - a^2 - b^2 - c^2) / (2 (abc)^2 w^(3/2))
        # (negative for the outward normal; at (a, 0, 0) it is -(a/b^2 + a/c^2) / 2).
        mean = (x**2 + y**2 + z**2 - a**2 - b**2 - c**2) / (2 * (a * b * c) ** 2 * w**1.5)
        assert 0.5 * np.trace(forms.curvature) == pytest.approx(-mean, rel=1e-12)


def test_ellipsoid_with_equal_axes_has_the_spheres_forms() -> None:
    R = _rot(12)
    e, s = Ellipsoid((0.05, 0.05, 0.05), R), Sphere(0.05, R)
    for u in points("sphere", 20, seed=6):
        fe, fs = e.forms(u), s.forms(u)
        for name in ("point", "frame", "metric", "curvature", "torsion"):
            want = getattr(fs, name)
            atol = 1e-13 * float(np.abs(want).max()) + 1e-16
            np.testing.assert_allclose(getattr(fe, name), want, rtol=0, atol=atol, err_msg=name)


def test_capsule_tip_chart_is_the_cap_spheres_chart() -> None:
    """The tip chart's forms are a rotated sphere's, centred at the tip's cap."""
    cap = Capsule(0.012, 0.01, "tip+", 0.4)
    for u in points("capsule_tip_top", 20, seed=7):
        f = cap.forms(u)
        R = np.column_stack(
            (
                [0.0, 0.0, 1.0],
                [math.sin(0.4), -math.cos(0.4), 0.0],
                [math.cos(0.4), math.sin(0.4), 0],
            )
        )
        fs = Sphere(0.012, R).forms(u)
        np.testing.assert_allclose(f.point, fs.point + [0.0, 0.0, 0.01], atol=1e-16)
        for name in ("frame", "metric", "curvature", "torsion"):
            np.testing.assert_allclose(getattr(f, name), getattr(fs, name), rtol=1e-14, atol=1e-15)
        assert f.point[2] >= 0.01 - 1e-15  # on the top hemisphere


@pytest.mark.parametrize("w_seam", [0.01, -0.01])
def test_capsule_seam_is_crossed_with_continuous_point_frame_and_metric(w_seam: float) -> None:
    """Across |w| = h the chart is C^1; the curvature jumps from the side's to the cap's."""
    cap = Capsule(0.012, 0.01)
    eps = 1e-12
    inside = cap.forms(np.array([1.1, w_seam - math.copysign(eps, w_seam)]))
    outside = cap.forms(np.array([1.1, w_seam + math.copysign(eps, w_seam)]))
    np.testing.assert_allclose(inside.point, outside.point, rtol=0, atol=3 * eps)
    np.testing.assert_allclose(inside.frame, outside.frame, rtol=0, atol=3 * eps / 0.012)
    np.testing.assert_allclose(inside.metric, outside.metric, rtol=0, atol=3 * eps)
    np.testing.assert_allclose(inside.curvature, np.diag([1 / 0.012, 0.0]), rtol=1e-15)
    np.testing.assert_allclose(outside.curvature, np.eye(2) / 0.012, rtol=1e-15)
    # One-sided differences on each side agree with the forms of that side: the jump is
    # the capsule's, not the chart's.
    h = 1e-7
    sgn = math.copysign(1.0, w_seam)
    f_out = cap.forms(np.array([1.1, w_seam + sgn * 2 * h]))
    dz = (cap.frame(np.array([1.1, w_seam + sgn * 3 * h]))[:, 2]
          - cap.frame(np.array([1.1, w_seam + sgn * h]))[:, 2]) / (sgn * 2 * h)  # fmt: skip
    np.testing.assert_allclose(f_out.frame[:, 1] @ dz, 1 / 0.012, rtol=1e-6)
