"""Ellipsoid and capsule charts: compiled kernels against readable references, projections,
the inverse Gauss map, recharting near singular points and the nearest-point solve."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from reorient.errors import ReorientError
from reorient.model.surfaces import (
    Capsule,
    Cylinder,
    Ellipsoid,
    Sphere,
    Surface,
    SurfaceForms,
    chart_rates_kernel,
    ellipsoid_foot_kernel,
    needs_rechart_kernel,
)

FloatArray = NDArray[np.float64]


def _rot(seed: int) -> FloatArray:
    return Rotation.random(random_state=seed).as_matrix()


def _latlong_frame(u: FloatArray) -> FloatArray:
    cu, su, cv, sv = math.cos(u[0]), math.sin(u[0]), math.cos(u[1]), math.sin(u[1])
    return np.column_stack(([-su, cu, 0.0], [-sv * cu, -sv * su, cv], [cv * cu, cv * su, sv]))


def reference_ellipsoid_forms(e: Ellipsoid, u: FloatArray) -> SurfaceForms:
    """The ellipsoid's forms with matrices, as written in the class docstring."""
    F = e.R_surface_chart @ _latlong_frame(u)
    n = F[:, 2]
    D2 = np.diag(np.square(e.semi_axes))
    s = math.sqrt(n @ D2 @ n)
    P = F[:, 0:2]
    W = P.T @ (D2 - np.outer(D2 @ n, D2 @ n) / s**2) @ P / s
    M = W @ np.diag([math.cos(u[1]), 1.0])
    T = np.array([math.sin(u[1]), 0.0]) @ np.linalg.inv(M)
    return SurfaceForms(D2 @ n / s, F, M, np.linalg.inv(W), T)


def reference_capsule_forms(c: Capsule, u: FloatArray) -> SurfaceForms:
    """The capsule's meridian chart as the cylinder on its side, the sphere on its caps."""
    r, h, w = c.radius, c.half_length, float(u[1])
    if abs(w) <= h:
        f = Cylinder(r).forms(np.array([u[0], w]))
        return f
    top = w > h
    phi = (w - h) / r if top else (w + h) / r
    f = Sphere(r).forms(np.array([u[0], phi]))
    offset = np.array([0.0, 0.0, h if top else -h])
    # w = +-h + r phi: the metric's second column is the sphere's divided by r.
    return SurfaceForms(f.point + offset, f.frame, f.metric @ np.diag([1.0, 1.0 / r]),
                        f.curvature, f.torsion)  # fmt: skip


def _assert_forms_close(a: SurfaceForms, b: SurfaceForms, rel: float) -> None:
    for name in ("point", "frame", "metric", "curvature", "torsion"):
        want = getattr(b, name)
        atol = rel * float(np.abs(want).max()) + 1e-18
        np.testing.assert_allclose(getattr(a, name), want, rtol=0, atol=atol, err_msg=name)


def test_ellipsoid_kernel_equals_the_readable_reference() -> None:
    rng = np.random.default_rng(0)
    for seed in range(5):
        e = Ellipsoid(tuple(rng.uniform(0.005, 0.08, 3)), _rot(seed))
        for _ in range(20):
            u = np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-1.3, 1.3)])
            _assert_forms_close(e.forms(u), reference_ellipsoid_forms(e, u), 1e-12)


def test_capsule_kernel_equals_the_readable_reference() -> None:
    rng = np.random.default_rng(1)
    c = Capsule(0.012, 0.01)
    for w in np.concatenate((rng.uniform(-0.027, 0.027, 40), [0.01, -0.01, 0.0])):
        u = np.array([rng.uniform(-math.pi, math.pi), w])
        _assert_forms_close(c.forms(u), reference_capsule_forms(c, u), 1e-15)


def test_chart_rates_is_the_plain_division_for_a_diagonal_metric_bit_for_bit() -> None:
    rng = np.random.default_rng(2)
    for _ in range(200):
        M = np.diag(rng.uniform(0.001, 1.0, 2))
        a0, a1 = rng.normal(size=2)
        assert chart_rates_kernel(M, a0, a1) == (a0 / M[0, 0], a1 / M[1, 1])


def test_chart_rates_solves_a_full_metric() -> None:
    e = Ellipsoid((0.03, 0.04, 0.02), _rot(3))
    rng = np.random.default_rng(3)
    for _ in range(50):
        M = e.forms(np.array([rng.uniform(-3, 3), rng.uniform(-1.2, 1.2)])).metric
        a = rng.normal(size=2)
        got = np.array(chart_rates_kernel(M, a[0], a[1]))
        np.testing.assert_allclose(M @ got, a, rtol=0, atol=1e-14 * np.linalg.cond(M))


# --------------------------------------------------------------------------- projection

SURFACES: dict[str, Surface] = {
    "ellipsoid": Ellipsoid((0.03, 0.04, 0.02)),
    "ellipsoid_rotated": Ellipsoid((0.03, 0.04, 0.02), _rot(4)),
    "ellipsoid_flat": Ellipsoid((0.05, 0.03, 0.004), _rot(5)),
    "capsule": Capsule(0.012, 0.01),
    "capsule_tip_top": Capsule(0.012, 0.01, "tip+", 0.3),
    "capsule_tip_bottom": Capsule(0.012, 0.01, "tip-", 2.5),
}


def chart_points(surface: Surface, n: int, seed: int) -> list[FloatArray]:
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        if isinstance(surface, Ellipsoid):
            u = np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-1.2, 1.2)])
        elif isinstance(surface, Capsule) and surface.chart == "meridian":
            u = np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-0.02, 0.02)])
        else:
            u = rng.uniform(-1.1, 1.1, 2)
            if math.cos(u[0]) * math.cos(u[1]) < math.cos(1.1):
                continue
        out.append(u)
    return out


def _angle_diff(du: FloatArray) -> FloatArray:
    out = np.array(du, dtype=np.float64)
    out[0] = math.remainder(out[0], 2 * math.pi)
    return out


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_project_inverts_point(name: str) -> None:
    surface = SURFACES[name]
    for u in chart_points(surface, 30, seed=6):
        back = surface.project(surface.point(u))
        np.testing.assert_allclose(surface.point(back), surface.point(u), rtol=0, atol=1e-16)
        np.testing.assert_allclose(_angle_diff(back - u), 0.0, atol=1e-12)


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_project_finds_the_foot_of_the_normal(name: str) -> None:
    """Points pushed off along the normal (outward, and inward by half the smallest radius
    of curvature anywhere on the surface: by Blaschke's rolling theorem the ball of that
    radius about the point is inside, so the foot is the nearest point) project back."""
    surface = SURFACES[name]
    if isinstance(surface, Ellipsoid):
        rho_min = min(surface.semi_axes) ** 2 / max(surface.semi_axes)
    else:
        assert isinstance(surface, Capsule)
        rho_min = surface.radius
    for u in chart_points(surface, 15, seed=7):
        forms = surface.forms(u)
        for offset in (0.01, 0.001, -0.5 * rho_min):
            off = forms.point + offset * forms.frame[:, 2]
            np.testing.assert_allclose(
                surface.point(surface.project(off)), forms.point, rtol=0, atol=2e-16
            )


def _brute_force_distance(e: Ellipsoid, p: FloatArray) -> float:
    """min |p - c| over the surface: a dense grid of normals (vectorised, c = D^2 n / |D n|),
    then Nelder-Mead from the best grid point in a chart regular there (a second path)."""
    axes = np.array(e.semi_axes)
    lon, lat = np.meshgrid(np.linspace(-math.pi, math.pi, 721), np.linspace(-1.57, 1.57, 361))
    n = np.stack((np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)), axis=-1)
    c = axes**2 * n / np.linalg.norm(axes * n, axis=-1, keepdims=True)
    k = int(np.argmin(np.sum((c - p) ** 2, axis=-1)))
    chart = Ellipsoid(e.semi_axes)
    u0 = np.array([lon.ravel()[k], lat.ravel()[k]])
    chart, u0 = chart.rechart(u0)  # the best grid point on the chart's equator
    res = minimize(lambda u: float(np.sum((chart.point(u) - p) ** 2)), u0, method="Nelder-Mead",
                   options={"xatol": 1e-12, "fatol": 1e-30, "maxiter": 4000})  # fmt: skip
    return math.sqrt(res.fun)


def test_ellipsoid_foot_is_the_nearest_point() -> None:
    rng = np.random.default_rng(8)
    axes = np.array([0.03, 0.04, 0.02])
    e = Ellipsoid(tuple(axes))
    for k in range(8):
        p = rng.normal(size=3) * (0.05 if k % 2 else 0.012)
        foot = np.empty(3)
        d = ellipsoid_foot_kernel(axes, p, foot)
        assert abs(float(np.sum((foot / axes) ** 2)) - 1.0) <= 1e-14
        inside = float(np.sum((p / axes) ** 2)) < 1.0
        assert (d < 0) == inside
        # The foot is a critical point: p - foot is along the normal there.
        n = foot / axes**2
        n /= np.linalg.norm(n)
        r = p - foot
        np.testing.assert_allclose(r - (r @ n) * n, 0.0, atol=1e-15)
        # And the nearest: the global search finds the same distance (Nelder-Mead's optimum
        # is within (xatol |dc|)^2 of the local one, far below the 1e-12 m tolerance).
        assert abs(d) == pytest.approx(_brute_force_distance(e, p), abs=1e-12)


def test_ellipsoid_foot_deep_inside_on_the_medial_sheet() -> None:
    """p on the shortest axis' mid-plane, deep inside: no unique foot; one is returned."""
    axes = np.array([0.03, 0.04, 0.02])
    p = np.array([0.004, -0.003, 0.0])
    foot = np.empty(3)
    d = ellipsoid_foot_kernel(axes, p, foot)
    assert d < 0.0
    assert abs(float(np.sum((foot / axes) ** 2)) - 1.0) <= 1e-14
    assert abs(d) == pytest.approx(_brute_force_distance(Ellipsoid(tuple(axes)), p), abs=1e-12)


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_align_to_normal_inverts_the_gauss_map(name: str) -> None:
    surface = SURFACES[name]
    for u in chart_points(surface, 15, seed=9):
        forms = surface.forms(u)
        if isinstance(surface, Capsule) and abs(forms.frame[2, 2]) < 1e-12:
            continue  # the side's normals do not fix the point (tested below)
        u_found = surface.align_to_normal(u + 0.2, forms.frame[:, 2])
        np.testing.assert_allclose(surface.point(u_found), forms.point, rtol=0, atol=1e-16)


def test_capsule_side_normal_keeps_the_guessed_height() -> None:
    c = Capsule(0.012, 0.01)
    u = c.align_to_normal(np.array([0.0, 0.004]), np.array([0.0, 1.0, 0.0]))
    np.testing.assert_allclose(u, [math.pi / 2, 0.004], atol=1e-15)
    u = c.align_to_normal(np.array([0.0, 0.03]), np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(u, [0.0, 0.01], atol=1e-15)  # clamped to the side


# ---------------------------------------------------------------------------- recharting


@pytest.mark.parametrize("latitude", [1.05, -1.3, 1.5, math.pi / 2 - 1e-6])
def test_ellipsoid_rechart_keeps_point_and_normal_and_leaves_the_pole(latitude: float) -> None:
    e = Ellipsoid((0.03, 0.04, 0.02), _rot(11))
    u = np.array([2.1, latitude])
    assert e.needs_rechart(u)
    new, u_new = e.rechart(u)
    np.testing.assert_allclose(new.point(u_new), e.point(u), rtol=0, atol=1e-17)
    np.testing.assert_allclose(new.frame(u_new)[:, 2], e.frame(u)[:, 2], rtol=0, atol=1e-15)
    assert not new.needs_rechart(u_new)
    assert new.semi_axes == e.semi_axes


def test_ellipsoid_needs_rechart_only_near_the_poles() -> None:
    e = Ellipsoid((0.03, 0.04, 0.02), max_latitude=1.0)
    assert not e.needs_rechart(np.array([0.4, 0.99]))
    assert e.needs_rechart(np.array([0.4, 1.01]))
    assert e.needs_rechart(np.array([0.4, -1.01]))


@pytest.mark.parametrize("w", [0.0225, 0.028, -0.0225, -0.02884])
def test_capsule_near_a_tip_moves_to_the_tip_chart(w: float) -> None:
    c = Capsule(0.012, 0.01)
    u = np.array([0.7, w])
    assert c.needs_rechart(u)  # |w| > h + r * 1.0
    new, u_new = c.rechart(u)
    assert new.chart == ("tip+" if w > 0 else "tip-")
    np.testing.assert_allclose(new.point(u_new), c.point(u), rtol=0, atol=1e-17)
    np.testing.assert_allclose(new.frame(u_new)[:, 2], c.frame(u)[:, 2], rtol=0, atol=1e-14)
    assert abs(float(u_new[1])) <= 1e-14  # on the tip chart's equator
    assert not new.needs_rechart(u_new)


def test_capsule_tip_chart_returns_to_the_meridian_chart_away_from_the_tip() -> None:
    c = Capsule(0.012, 0.01, "tip+", 0.3)
    near, far = np.array([1.15, 0.0]), np.array([0.3, 1.25])
    assert not c.needs_rechart(near)
    assert c.needs_rechart(far)  # acos(cos 0.3 cos 1.25) > 1.2
    new, u_new = c.rechart(far)
    assert new.chart == "meridian"
    np.testing.assert_allclose(new.point(u_new), c.point(far), rtol=0, atol=1e-17)
    np.testing.assert_allclose(new.frame(u_new)[:, 2], c.frame(far)[:, 2], rtol=0, atol=1e-14)
    assert not new.needs_rechart(u_new)


def test_capsule_chart_switch_has_hysteresis() -> None:
    """A point between the two thresholds needs no change in either chart."""
    c = Capsule(0.012, 0.01)
    theta = 0.8  # angle from the tip: between 0.57 and 1.2
    u = np.array([0.4, 0.01 + 0.012 * (math.pi / 2 - theta)])
    assert not c.needs_rechart(u)
    tip = Capsule(0.012, 0.01, "tip+", 0.4 + math.pi / 2)
    u_tip = tip.project(c.point(u))
    assert not tip.needs_rechart(u_tip)
    assert math.acos(math.cos(u_tip[0]) * math.cos(u_tip[1])) == pytest.approx(theta)


def test_needs_rechart_kernel_is_the_compiled_loops_test_for_the_old_charts() -> None:
    s = Sphere(0.1)
    rng = np.random.default_rng(12)
    for _ in range(100):
        u = rng.uniform(-1.6, 1.6, 2)
        limit = s.chart_limit()
        assert needs_rechart_kernel(s.kind, s.params(), u, limit) == (abs(u[1]) > limit)


# -------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("axes", [(0.0, 0.1, 0.1), (0.1, -0.1, 0.1), (0.1, math.nan, 0.1)])
def test_bad_semi_axes_are_rejected(axes: tuple[float, float, float]) -> None:
    with pytest.raises(ReorientError, match="semi-axis"):
        Ellipsoid(axes)


def test_bad_ellipsoid_chart_is_rejected() -> None:
    with pytest.raises(ReorientError, match="3 semi-axes"):
        Ellipsoid((0.1, 0.1))  # type: ignore[arg-type]
    with pytest.raises(ReorientError, match="not a rotation"):
        Ellipsoid((0.1, 0.1, 0.1), np.diag([1.0, 1.0, -1.0]))


def test_bad_capsules_are_rejected() -> None:
    with pytest.raises(ReorientError, match="radius"):
        Capsule(-0.01, 0.01)
    with pytest.raises(ReorientError, match="half length"):
        Capsule(0.01, -0.01)
    with pytest.raises(ReorientError, match="charts: meridian, tip\\+, tip-"):
        Capsule(0.01, 0.01, "side")
    with pytest.raises(ReorientError, match="overlap"):
        Capsule(0.01, 0.01, max_latitude=0.2, tip_max_angle=1.0)
    with pytest.raises(ReorientError, match="axis segment"):
        Capsule(0.01, 0.01).project(np.array([0.0, 0.0, 0.005]))
