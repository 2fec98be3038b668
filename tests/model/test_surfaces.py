"""Surfaces: Montana's metric, curvature and torsion forms against their parameterisations.

Every form is checked against central differences of the surface's own chart ``point(u)``
(the second, independent path): the metric and the Gauss frame from first differences of
``point``, then K and T from first differences of that (already verified) frame.

Step and tolerances: a central difference with step h has truncation error
``h^2 |f'''| / 6`` and round-off ``eps |f| / h``. The charts here have derivatives of order
``r`` (points, metric) and 1 (unit frame vectors) per unit of u, so with ``H = 1e-5`` both
errors are ~1e-11 relative; the tolerances below (1e-8 relative) leave three orders of
margin while a wrong form (a sign, a missing factor cos v) is off by O(1).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from reorient.errors import ReorientError
from reorient.model.surfaces import Cylinder, Plane, Sphere, Surface

FloatArray = NDArray[np.float64]

H = 1e-5  # finite-difference step in chart units [rad or m]
REL_TOL = 1e-8


def _sphere_chart(seed: int) -> Sphere:
    R = Rotation.random(random_state=seed).as_matrix()
    return Sphere(0.1, R)


SURFACES: dict[str, Surface] = {
    "sphere": Sphere(0.1),
    "sphere_rotated_chart": _sphere_chart(7),
    "sphere_r2": Sphere(2.0),
    "plane": Plane((0.075, 0.035)),
    "cylinder": Cylinder(0.05),
}


def chart_points(surface: Surface, n: int, seed: int) -> list[FloatArray]:
    """Random chart points away from singularities: |latitude| <= 1.2 rad on a sphere."""
    rng = np.random.default_rng(seed)
    if isinstance(surface, Sphere):
        return [
            np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-1.2, 1.2)]) for _ in range(n)
        ]
    if isinstance(surface, Cylinder):
        return [
            np.array([rng.uniform(-math.pi, math.pi), rng.uniform(-0.1, 0.1)]) for _ in range(n)
        ]
    return [rng.uniform(-0.05, 0.05, size=2) for _ in range(n)]


def numeric_tangents(surface: Surface, u: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(c_u, c_v) by central differences of the parameterisation."""
    e0, e1 = np.array([H, 0.0]), np.array([0.0, H])
    c_u = (surface.point(u + e0) - surface.point(u - e0)) / (2 * H)
    c_v = (surface.point(u + e1) - surface.point(u - e1)) / (2 * H)
    return c_u, c_v


def numeric_frame_derivatives(surface: Surface, u: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(d frame / du, d frame / dv), each (3, 3), by central differences of ``frame``."""
    e0, e1 = np.array([H, 0.0]), np.array([0.0, H])
    d_u = (surface.frame(u + e0) - surface.frame(u - e0)) / (2 * H)
    d_v = (surface.frame(u + e1) - surface.frame(u - e1)) / (2 * H)
    return d_u, d_v


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_point_and_metric_match_the_parameterisation(name: str) -> None:
    surface = SURFACES[name]
    for u in chart_points(surface, 20, seed=1):
        forms = surface.forms(u)
        c_u, c_v = numeric_tangents(surface, u)
        scale = max(float(np.linalg.norm(c_u)), float(np.linalg.norm(c_v)))
        np.testing.assert_allclose(forms.point, surface.point(u), rtol=0, atol=1e-15)
        # Montana's forms assume an orthogonal chart.
        assert abs(float(c_u @ c_v)) <= REL_TOL * scale**2
        M_numeric = np.diag([np.linalg.norm(c_u), np.linalg.norm(c_v)])
        np.testing.assert_allclose(forms.metric, M_numeric, rtol=0, atol=REL_TOL * scale)


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_gauss_frame_is_the_normalised_tangents_and_outward(name: str) -> None:
    surface = SURFACES[name]
    for u in chart_points(surface, 20, seed=2):
        F = surface.forms(u).frame
        np.testing.assert_allclose(F.T @ F, np.eye(3), rtol=0, atol=1e-12)
        assert np.linalg.det(F) == pytest.approx(1.0, abs=1e-12)  # right-handed
        c_u, c_v = numeric_tangents(surface, u)
        np.testing.assert_allclose(F[:, 0], c_u / np.linalg.norm(c_u), rtol=0, atol=REL_TOL)
        np.testing.assert_allclose(F[:, 1], c_v / np.linalg.norm(c_v), rtol=0, atol=REL_TOL)
        p = surface.point(u)
        if isinstance(surface, Sphere):
            outward = p / np.linalg.norm(p)
        elif isinstance(surface, Cylinder):
            outward = np.array([p[0], p[1], 0.0]) / math.hypot(p[0], p[1])
        else:
            outward = np.array([0.0, 0.0, 1.0])
        np.testing.assert_allclose(F[:, 2], outward, rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_curvature_and_torsion_match_differences_of_the_frame(name: str) -> None:
    """K = [x y]^T [z_u / |c_u|, z_v / |c_v|] and T = y^T [x_u / |c_u|, x_v / |c_v|]."""
    surface = SURFACES[name]
    for u in chart_points(surface, 20, seed=3):
        forms = surface.forms(u)
        F = forms.frame
        c_u, c_v = numeric_tangents(surface, u)
        a, b = float(np.linalg.norm(c_u)), float(np.linalg.norm(c_v))
        d_u, d_v = numeric_frame_derivatives(surface, u)
        K = F[:, 0:2].T @ np.column_stack((d_u[:, 2] / a, d_v[:, 2] / b))
        T = F[:, 1] @ np.column_stack((d_u[:, 0] / a, d_v[:, 0] / b))
        # The frame's derivative is O(1) per chart unit; dividing by the metric (>= r cos 1.2)
        # scales the absolute error by at most 1 / (0.036 r).
        tol = REL_TOL / min(a, b)
        np.testing.assert_allclose(forms.curvature, K, rtol=0, atol=tol)
        np.testing.assert_allclose(forms.torsion, T, rtol=0, atol=tol)


def test_sphere_forms_closed_form_values() -> None:
    """Named regression values: K = I / r, T = (tan v / r, 0) on the sphere's chart."""
    s = Sphere(0.1)
    v = 0.7
    forms = s.forms(np.array([0.3, v]))
    np.testing.assert_allclose(forms.curvature, np.eye(2) / 0.1, rtol=1e-15)
    np.testing.assert_allclose(forms.torsion, [math.tan(v) / 0.1, 0.0], rtol=1e-14)
    np.testing.assert_allclose(forms.metric, np.diag([0.1 * math.cos(v), 0.1]), rtol=1e-15)


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_project_inverts_point(name: str) -> None:
    surface = SURFACES[name]
    for u in chart_points(surface, 20, seed=4):
        back = surface.project(surface.point(u))
        np.testing.assert_allclose(surface.point(back), surface.point(u), rtol=0, atol=1e-14)
        du = back - u
        if isinstance(surface, (Sphere, Cylinder)):
            du[0] = math.remainder(du[0], 2 * math.pi)  # longitude is an angle
        np.testing.assert_allclose(du, 0.0, atol=1e-12)


@pytest.mark.parametrize("name", sorted(SURFACES))
def test_project_finds_the_nearest_surface_point(name: str) -> None:
    """A point pushed off the surface along the normal projects back to the foot point."""
    surface = SURFACES[name]
    for u in chart_points(surface, 10, seed=5):
        forms = surface.forms(u)
        for offset in (0.01, -0.005):
            off = forms.point + offset * forms.frame[:, 2]
            np.testing.assert_allclose(
                surface.point(surface.project(off)), forms.point, rtol=0, atol=1e-14
            )


@pytest.mark.parametrize("name", ["sphere", "sphere_rotated_chart", "cylinder"])
def test_align_to_normal_inverts_the_gauss_map(name: str) -> None:
    surface = SURFACES[name]
    for u in chart_points(surface, 10, seed=6):
        n = surface.frame(u)[:, 2]
        u_found = surface.align_to_normal(u + 0.3, n)
        np.testing.assert_allclose(surface.frame(u_found)[:, 2], n, rtol=0, atol=1e-12)


@pytest.mark.parametrize("latitude", [1.05, -1.3, 1.5, math.pi / 2 - 1e-6])
def test_sphere_rechart_keeps_point_and_normal_and_leaves_the_pole(latitude: float) -> None:
    s = _sphere_chart(11)
    u = np.array([2.1, latitude])
    assert s.needs_rechart(u)
    new, u_new = s.rechart(u)
    np.testing.assert_allclose(new.point(u_new), s.point(u), rtol=0, atol=1e-15)
    np.testing.assert_allclose(new.frame(u_new)[:, 2], s.frame(u)[:, 2], rtol=0, atol=1e-12)
    # The point lands on the new chart's equator, pi/2 from its poles.
    assert abs(float(u_new[1])) <= 1e-12
    assert not new.needs_rechart(u_new)
    assert isinstance(new, Sphere) and new.radius == s.radius
    R = new.R_surface_chart
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


def test_sphere_needs_rechart_only_near_the_poles() -> None:
    s = Sphere(0.1, max_latitude=1.0)
    assert not s.needs_rechart(np.array([0.4, 0.99]))
    assert s.needs_rechart(np.array([0.4, 1.01]))
    assert s.needs_rechart(np.array([0.4, -1.01]))
    assert not Plane().needs_rechart(np.array([1e6, 1e6]))


def test_plate_edge_distance() -> None:
    plate = Plane((0.075, 0.035))
    assert plate.edge_distance(np.zeros(2)) == pytest.approx(0.035)
    assert plate.edge_distance(np.array([0.07, 0.0])) == pytest.approx(0.005)
    assert plate.edge_distance(np.array([0.0, -0.04])) == pytest.approx(-0.005)
    assert plate.contains(np.array([0.0, 0.03]), margin=0.002)
    assert not plate.contains(np.array([0.0, 0.034]), margin=0.002)


@pytest.mark.parametrize("radius", [0.0, -0.1, math.nan, math.inf])
def test_bad_radius_is_rejected(radius: float) -> None:
    with pytest.raises(ReorientError, match="radius"):
        Sphere(radius)
    with pytest.raises(ReorientError, match="radius"):
        Cylinder(radius)


def test_bad_extents_are_rejected() -> None:
    with pytest.raises(ReorientError):
        Plane((0.0, 0.035))
    with pytest.raises(ReorientError):
        Cylinder(0.1, half_length=-1.0)
    with pytest.raises(ReorientError, match="centre"):
        Sphere(0.1).project(np.zeros(3))
