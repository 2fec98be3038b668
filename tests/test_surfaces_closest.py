"""Closest points of two placed surfaces against MuJoCo's ``mj_geomDistance`` on the same
geoms (a second, independent path: MuJoCo's convex collision, GJK/EPA), separated and
interpenetrating, plus the optimality conditions of the result itself.

Tolerances: MuJoCo's convex solver stops at about ``ccd_tolerance`` (1e-12 in the model
below; observed errors up to 1.1e-11 m, so the distances are compared to 1e-10 m and,
for separated bodies, ours must be the smaller); its witness points are then accurate to about
``sqrt(2 rho ccd_tolerance)`` (the distance is stationary in the points' tangential error,
rho ~ 0.1 m the largest radius of curvature involved): 5e-7 m. Sphere and capsule pairs
go through MuJoCo's closed-form colliders and agree to round-off.
"""

from __future__ import annotations

import math
import zlib

import mujoco
import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from reorient.errors import ReorientError
from reorient.surfaces import (
    Capsule,
    Cylinder,
    Ellipsoid,
    PlacedSurface,
    Plane,
    Sphere,
    closest_points,
    surface_from_geom,
    tangential_mismatch,
)

FloatArray = NDArray[np.float64]

CCD_TOL = 1e-12
#: MuJoCo's GJK/EPA stops near, not always within, ccd_tolerance: up to 1.1e-11 m observed
#: on these pairs (ours is then the smaller distance, see below).
MJ_DIST_TOL = 1e-10
POINT_TOL = math.sqrt(2 * 0.1 * CCD_TOL) * 0.5 + 1e-12  # 5e-7 m (see the module docstring)

XML = """<mujoco><option ccd_tolerance="{tol}" ccd_iterations="1000"/><worldbody>
<body name="a" mocap="true"><geom name="a" type="{ta}" size="{sa}"/></body>
<body name="b" mocap="true"><geom name="b" type="{tb}" size="{sb}"/></body>
</worldbody></mujoco>"""

GEOMS = {
    "ellipsoid": "0.03 0.04 0.02",
    "ellipsoid2": "0.02 0.012 0.008",
    "capsule": "0.012 0.01",
    "capsule2": "0.008 0.02",
    "sphere": "0.035",
    "box": "0.04 0.03 0.005",
}
PAIRS = [
    ("ellipsoid", "capsule"),
    ("capsule", "ellipsoid"),
    ("ellipsoid", "ellipsoid2"),
    ("sphere", "ellipsoid"),
    ("ellipsoid", "sphere"),
    ("sphere", "capsule"),
    ("capsule", "capsule2"),
    ("sphere", "sphere"),
]


def _type(name: str) -> str:
    return name.rstrip("2")


def _model(a: str, b: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    xml = XML.format(tol=CCD_TOL, ta=_type(a), sa=GEOMS[a], tb=_type(b), sb=GEOMS[b])
    model = mujoco.MjModel.from_xml_string(xml)
    return model, mujoco.MjData(model)


def _placed(model: mujoco.MjModel, data: mujoco.MjData, g: int, face: str | None = None):
    gs = surface_from_geom(model, g, face)
    R_geom = data.geom_xmat[g].reshape(3, 3).copy()
    p_geom = data.geom_xpos[g].copy()
    return PlacedSurface(
        gs.surface, R_geom @ gs.R_geom_surface, p_geom + R_geom @ gs.p_geom_surface
    )


def _pose(data: mujoco.MjData, body: int, R: FloatArray, p: FloatArray) -> None:
    q = Rotation.from_matrix(R).as_quat()
    data.mocap_quat[body] = (q[3], q[0], q[1], q[2])
    data.mocap_pos[body] = p


def _mujoco_distance(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[float, FloatArray]:
    fromto = np.zeros(6)
    dist = mujoco.mj_geomDistance(model, data, 0, 1, 1.0, fromto)
    return float(dist), fromto


def _check_optimality(a: PlacedSurface, b: PlacedSurface, cp) -> None:
    """Each point lies on its surface at chart point u, the normals oppose, and the points
    are separated by distance * normal."""
    for placed, point, u, sign in ((a, cp.point_a, cp.u_a, 1.0), (b, cp.point_b, cp.u_b, -1.0)):
        np.testing.assert_allclose(placed.to_base(placed.surface.point(u)), point, atol=1e-15)
        n = placed.R_base_surface @ placed.surface.frame(u)[:, 2]
        np.testing.assert_allclose(n, sign * cp.normal, atol=1e-9)
    np.testing.assert_allclose(cp.point_b - cp.point_a, cp.distance * cp.normal, atol=1e-15)


@pytest.mark.parametrize(("ga", "gb"), PAIRS)
@pytest.mark.parametrize("gap", [0.01, 0.001, -0.001, -0.004])
def test_closest_points_match_mj_geom_distance(ga: str, gb: str, gap: float) -> None:
    """Random orientations and directions; b is moved along the contact normal to about
    ``gap`` from a (apart and interpenetrating), then both paths are compared."""
    model, data = _model(ga, gb)
    rng = np.random.default_rng(zlib.crc32(f"{ga}-{gb}".encode()))
    for _ in range(6):
        d = rng.normal(size=3)
        R_b = Rotation.random(random_state=rng.integers(2**31)).as_matrix()
        _pose(data, 0, Rotation.random(random_state=rng.integers(2**31)).as_matrix(), np.zeros(3))
        _pose(data, 1, R_b, 0.2 * d / np.linalg.norm(d))
        mujoco.mj_forward(model, data)
        far = closest_points(_placed(model, data, 0), _placed(model, data, 1))
        _pose(data, 1, R_b, data.mocap_pos[1] + (gap - far.distance) * far.normal)
        mujoco.mj_forward(model, data)
        a, b = _placed(model, data, 0), _placed(model, data, 1)
        cp = closest_points(a, b)
        dist, fromto = _mujoco_distance(model, data)
        assert cp.distance == pytest.approx(gap, abs=0.2 * abs(gap))
        if gap > 0.0:
            # Apart, both results are distances of point pairs on the two surfaces, so
            # the smaller is the better; ours is never worse than MuJoCo's.
            assert cp.distance <= dist + 1e-15
        assert cp.distance == pytest.approx(dist, abs=MJ_DIST_TOL)
        np.testing.assert_allclose(cp.point_a, fromto[0:3], atol=POINT_TOL)
        np.testing.assert_allclose(cp.point_b, fromto[3:6], atol=POINT_TOL)
        _check_optimality(a, b, cp)


@pytest.mark.parametrize("other", ["ellipsoid", "sphere", "capsule"])
@pytest.mark.parametrize("face", ["+z", "-x", "+y"])
def test_box_face_against_a_body_over_it_matches_mj_geom_distance(other: str, face: str) -> None:
    """Over the face's interior the box's distance is the face plane's."""
    model, data = _model("box", other)
    rng = np.random.default_rng(5)
    for _ in range(5):
        mujoco.mj_forward(model, data)
        face_surface = _placed(model, data, 0, face)
        # Place the body's support point 3 mm above a point well inside the face.
        R_b = Rotation.random(random_state=rng.integers(2**31)).as_matrix()
        _pose(data, 1, R_b, np.zeros(3))
        mujoco.mj_forward(model, data)
        b0 = _placed(model, data, 1)
        n = face_surface.R_base_surface[:, 2]
        probe = closest_points(
            PlacedSurface(Plane(), face_surface.R_base_surface, np.zeros(3)), b0
        )  # the body's lowest point along -n, relative to a plane through the origin
        half = np.array(face_surface.surface.half_extents)
        target = face_surface.to_base(np.append(rng.uniform(-0.5, 0.5, 2) * half, 0.0))
        _pose(data, 1, R_b, target + 0.003 * n - probe.point_b)
        mujoco.mj_forward(model, data)
        b = _placed(model, data, 1)
        cp = closest_points(face_surface, b)
        dist, fromto = _mujoco_distance(model, data)
        assert cp.distance == pytest.approx(0.003, abs=1e-15)
        assert face_surface.surface.contains(cp.u_a)
        assert cp.distance == pytest.approx(dist, abs=MJ_DIST_TOL)
        np.testing.assert_allclose(cp.point_a, fromto[0:3], atol=POINT_TOL)
        np.testing.assert_allclose(cp.point_b, fromto[3:6], atol=POINT_TOL)
        _check_optimality(face_surface, b, cp)


def test_ellipsoid_pair_is_symmetric() -> None:
    a = PlacedSurface(Ellipsoid((0.03, 0.04, 0.02)), Rotation.random(random_state=1).as_matrix())
    b = PlacedSurface(Ellipsoid((0.01, 0.02, 0.015)), Rotation.random(random_state=2).as_matrix(),
                      np.array([0.02, 0.05, -0.01]))  # fmt: skip
    ab, ba = closest_points(a, b), closest_points(b, a)
    assert ab.distance == pytest.approx(ba.distance, abs=1e-16)
    np.testing.assert_allclose(ab.point_a, ba.point_b, atol=1e-12)
    np.testing.assert_allclose(ab.normal, -ba.normal, atol=1e-12)


def test_tangential_mismatch_measures_only_the_tangential_offset() -> None:
    surface = Ellipsoid((0.03, 0.04, 0.02), Rotation.random(random_state=3).as_matrix())
    e = PlacedSurface(surface, Rotation.random(random_state=4).as_matrix(), np.array([0.1, 0, 0]))
    u = np.array([0.4, 0.3])
    point = e.to_base(e.surface.point(u))
    assert tangential_mismatch(e, u, point) <= 1e-17
    frame = e.R_base_surface @ e.surface.frame(u)
    # A normal offset of the geometric point is not a tangential mismatch ...
    assert tangential_mismatch(e, u, point + 1e-3 * frame[:, 2]) <= 1e-15
    # ... a chart step du is one of |M du| to first order.
    du = np.array([1e-6, -2e-6])
    step = float(np.linalg.norm(e.surface.forms(u).metric @ du))
    assert tangential_mismatch(e, u + du, point) == pytest.approx(step, rel=1e-4)


def test_unsupported_pairs_name_the_problem() -> None:
    plane = PlacedSurface(Plane())
    with pytest.raises(ReorientError, match="Cylinder.*supported: Sphere, Ellipsoid, Capsule"):
        closest_points(PlacedSurface(Cylinder(0.01)), plane)
    with pytest.raises(ReorientError, match="two planes"):
        closest_points(plane, PlacedSurface(Plane()))
    with pytest.raises(ReorientError, match="coincide"):
        closest_points(PlacedSurface(Sphere(0.01)), PlacedSurface(Capsule(0.01, 0.02)))
