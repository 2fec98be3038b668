"""Closest points of two placed surfaces against MuJoCo's ``mj_geomDistance`` on the same
geoms (a second, independent path: MuJoCo's convex collision, GJK/EPA), separated and
interpenetrating, plus the optimality conditions of the result itself.

Tolerances: MuJoCo's convex solver stops at about ``ccd_tolerance`` (1e-12 in the model
below; observed errors up to 1.1e-11 m, so the distances are compared to 1e-10 m and,
for separated bodies, ours must be the smaller, to that tolerance); its witness points are
then accurate to about ``sqrt(rho ccd_tolerance / 2)`` (the distance is stationary in the
points' tangential error, rho ~ 0.1 m the largest radius of curvature involved): 2.2e-7 m
(observed: 1.4e-8).
Sphere and capsule pairs go through MuJoCo's closed-form colliders and agree to round-off.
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
from reorient.model.contact_kinematics import psi_from_frames
from reorient.model.surfaces import (
    Capsule,
    Cylinder,
    Ellipsoid,
    PlacedSurface,
    Plane,
    Sphere,
    closest_points,
    contact_from_guess,
    surface_from_geom,
    tangential_mismatch,
    tangential_mismatch_kernel,
)

FloatArray = NDArray[np.float64]

CCD_TOL = 1e-12
#: MuJoCo's GJK/EPA stops near, not always within, ccd_tolerance: up to 1.1e-11 m observed
#: on these pairs (ours is then the smaller distance, see below).
MJ_DIST_TOL = 1e-10
POINT_TOL = math.sqrt(0.1 * CCD_TOL / 2) + 1e-12  # 2.2e-7 m (see the module docstring)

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
            # the smaller is the better; ours is never worse than MuJoCo's, whose witness
            # points lie on the surfaces only to its ccd_tolerance (measured: MuJoCo's
            # distance 8e-14 m below ours with OpenBLAS's Sandybridge kernels, whose
            # rotations differ from the host's in the last bits).
            assert cp.distance <= dist + CCD_TOL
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
    # The compiled kernel (from the two chart points) is the same metric.
    for u_pred in (u + du, u - 3 * du, u + np.array([0.2, -0.1])):
        compiled = tangential_mismatch_kernel(
            surface.kind, surface.params(), e.R_base_surface, e.p_base_surface, u_pred, u
        )
        assert compiled == pytest.approx(tangential_mismatch(e, u_pred, point), rel=1e-12)


def test_unsupported_pairs_name_the_problem() -> None:
    plane = PlacedSurface(Plane())
    with pytest.raises(ReorientError, match="Cylinder.*supported: Sphere, Ellipsoid, Capsule"):
        closest_points(PlacedSurface(Cylinder(0.01)), plane)
    with pytest.raises(ReorientError, match="two planes"):
        closest_points(plane, PlacedSurface(Plane()))
    with pytest.raises(ReorientError, match="coincide"):
        closest_points(PlacedSurface(Sphere(0.01)), PlacedSurface(Capsule(0.01, 0.02)))


# ------------------------------------------------------------- Newton re-projection

OBJECTS = {
    "sphere": Sphere(0.035, Rotation.random(random_state=20).as_matrix()),
    "ellipsoid": Ellipsoid((0.03, 0.04, 0.02), Rotation.random(random_state=21).as_matrix()),
    "capsule": Capsule(0.012, 0.02),
}
FINGERS = {
    "plane": Plane(),
    "sphere": Sphere(0.015),
    "capsule": Capsule(0.012, 0.01),
    "capsule_tip": Capsule(0.012, 0.01, "tip+", 0.5),
    "ellipsoid": Ellipsoid((0.02, 0.012, 0.015)),
}


def _near_contact(obj_name: str, finger_name: str, gap: float, seed: int):  # type: ignore[no-untyped-def]
    """An object and a finger placed ``gap`` apart, and their closest points."""
    rng = np.random.default_rng(seed)
    obj, finger = OBJECTS[obj_name], FINGERS[finger_name]
    R_F = Rotation.random(random_state=rng.integers(2**31)).as_matrix()
    if finger_name == "capsule_tip":
        # Put the contact on the top cap, within the tip chart's domain.
        u_F = rng.uniform(-0.6, 0.6, 2)
    elif finger_name == "capsule":
        u_F = np.array([rng.uniform(-3, 3), rng.uniform(-0.018, 0.018)])
    elif finger_name == "plane":
        u_F = rng.uniform(-0.01, 0.01, 2)
    else:
        u_F = np.array([rng.uniform(-3, 3), rng.uniform(-0.9, 0.9)])
    fin = PlacedSurface(finger, R_F, rng.normal(size=3) * 0.01)
    fF = finger.forms(u_F)
    n_F = R_F @ fF.frame[:, 2]
    # The object's support point along -n_F (its point with normal -n_F) placed gap above.
    R_O = Rotation.random(random_state=rng.integers(2**31)).as_matrix()
    probe = closest_points(PlacedSurface(Plane(), _frame_with_z(n_F)), PlacedSurface(obj, R_O))
    p_O = fin.to_base(fF.point) + gap * n_F - probe.point_b
    placed_obj = PlacedSurface(obj, R_O, p_O)
    return placed_obj, fin, closest_points(placed_obj, fin)


def _frame_with_z(z: FloatArray) -> FloatArray:
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return np.column_stack((x, np.cross(z, x), z))


@pytest.mark.parametrize("obj_name", sorted(OBJECTS))
@pytest.mark.parametrize("finger_name", sorted(FINGERS))
def test_newton_re_projection_finds_the_closest_points(obj_name: str, finger_name: str) -> None:
    """From a guess off by 0.05 of each chart's natural unit, Newton lands on the same
    points as closest_points (an independent method) to round-off, in a few iterations
    (quadratic convergence needs the Jacobian's gap K_F term: without it, 11-16 iterations
    at a 5 mm gap)."""
    for seed, gap in ((1, 2e-4), (2, -2e-4), (3, 0.0), (4, 5e-3)):
        obj, fin, cp = _near_contact(obj_name, finger_name, gap, seed)
        natural = [np.array([1.0, obj.surface.radius if isinstance(obj.surface, Capsule)
                             and obj.surface.chart == "meridian" else 1.0]),
                   np.array([1.0, fin.surface.radius if isinstance(fin.surface, Capsule)
                             and fin.surface.chart == "meridian" else 1.0])]  # fmt: skip
        if isinstance(fin.surface, Plane):
            natural[1] = np.array([0.01, 0.01])
        guess = np.concatenate((cp.u_a + 0.05 * natural[0], cp.u_b - 0.05 * natural[1], [0.3]))
        sol = contact_from_guess(obj, fin, guess)
        assert 0 < sol.iterations <= 5
        assert sol.gap == pytest.approx(cp.distance, abs=1e-15)
        np.testing.assert_allclose(obj.to_base(obj.surface.point(sol.eta[0:2])), cp.point_a,
                                   atol=1e-14)  # fmt: skip
        np.testing.assert_allclose(fin.to_base(fin.surface.point(sol.eta[2:4])), cp.point_b,
                                   atol=1e-14)  # fmt: skip
        F_O = obj.R_base_surface @ obj.surface.frame(sol.eta[0:2])
        F_F = fin.R_base_surface @ fin.surface.frame(sol.eta[2:4])
        assert sol.eta[4] == pytest.approx(psi_from_frames(F_O, F_F), abs=1e-15)


def test_alternating_projections_diverge_for_a_finger_more_curved_than_the_object() -> None:
    """The re-projection CONNECT uses for the paper's plates (the object's inverse Gauss
    map, then the foot on the finger) grows an error by about rho_O / rho_F per pass
    when the finger is more curved: it is exact for a plane, not for a fingertip."""
    obj, fin, cp = _near_contact("ellipsoid", "capsule_tip", 1e-4, 4)
    xi_O, xi_F = cp.u_a + 0.01, cp.u_b
    errors = []
    for _ in range(5):
        n_F = fin.R_base_surface @ fin.surface.frame(xi_F)[:, 2]
        xi_O = obj.surface.align_to_normal(xi_O, obj.R_base_surface.T @ -n_F)
        p = obj.to_base(obj.surface.point(xi_O))
        xi_F = fin.surface.project(fin.to_surface(p))
        errors.append(float(np.linalg.norm(p - cp.point_a)))
    assert errors[-1] > 2 * errors[0]
    sol = contact_from_guess(obj, fin, np.concatenate((cp.u_a + 0.01, cp.u_b, [0.0])))
    assert sol.iterations > 0


def test_newton_flags_a_far_side_solution() -> None:
    """r1 = 0 also holds with parallel normals; a guess on the far side is not a contact."""
    obj, fin, cp = _near_contact("sphere", "plane", 1e-4, 5)
    far_side = obj.surface.project(obj.to_surface(2 * obj.p_base_surface - cp.point_a))
    sol = contact_from_guess(obj, fin, np.concatenate((far_side, cp.u_b, [0.0])))
    assert sol.iterations == -1


def test_newton_flags_a_line_contact() -> None:
    """A capsule's side lying flat on a plane touches along a segment: the contact point is
    not unique, J is singular, and the solve says so instead of returning a point."""
    R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # axis along y
    capsule = PlacedSurface(Capsule(0.012, 0.02), R, np.array([0.0, 0.0, 0.012 + 1e-4]))
    plane = PlacedSurface(Plane())
    guess = np.array([-math.pi / 2 + 0.01, 0.005, 0.0, -0.005, 0.0])
    assert contact_from_guess(capsule, plane, guess).iterations == -1
