"""surface_from_geom: every supported geom type, every box face, the paper's plates, the
Allegro hand's fingertips and object, and one-line errors for everything else."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from model_paths import ALLEGRO_SCENE as ALLEGRO  # noqa: E402
from reorient.errors import ReorientError
from reorient.model.configuration import contact_pairs
from reorient.model.hand_model import HandModel
from reorient.model.surfaces import (
    Capsule,
    Cylinder,
    Ellipsoid,
    Plane,
    Sphere,
    surface_from_geom,
)
from reorient.model.surfaces.geoms import BOX_FACES

XML = """<mujoco><asset>
  <mesh name="tet" vertex="0 0 0  1 0 0  0 1 0  0 0 1"/>
  <hfield name="hf" nrow="2" ncol="2" size="1 1 0.1 0.1"/>
</asset><worldbody>
  <geom name="ball" type="sphere" size="0.05"/>
  <geom name="egg" type="ellipsoid" size="0.03 0.04 0.02"/>
  <geom name="tip" type="capsule" size="0.012 0.01"/>
  <geom name="can" type="cylinder" size="0.02 0.05"/>
  <geom name="brick" type="box" size="0.04 0.03 0.005"/>
  <geom name="floor" type="plane" size="1 1 0.1"/>
  <geom name="tet" type="mesh" mesh="tet"/>
  <geom name="terrain" type="hfield" hfield="hf"/>
  <geom type="box" size="0.01 0.02 0.03"/>
</worldbody></mujoco>"""


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(XML)


def _id(model: mujoco.MjModel, name: str) -> int:
    return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name))


def test_smooth_geoms_give_their_surfaces_in_the_geom_frame(model: mujoco.MjModel) -> None:
    cases = {
        "ball": Sphere(0.05),
        "egg": Ellipsoid((0.03, 0.04, 0.02)),
        "tip": Capsule(0.012, 0.01),
        "can": Cylinder(0.02, 0.05),
    }
    for name, expected in cases.items():
        gs = surface_from_geom(model, _id(model, name))
        assert type(gs.surface) is type(expected)
        np.testing.assert_array_equal(gs.surface.params(), expected.params())
        np.testing.assert_array_equal(gs.R_geom_surface, np.eye(3))
        np.testing.assert_array_equal(gs.p_geom_surface, np.zeros(3))
        assert gs.geom_name == name and gs.face == ""


@pytest.mark.parametrize("face", sorted(BOX_FACES))
def test_box_face_is_the_face_as_a_bounded_plane(model: mujoco.MjModel, face: str) -> None:
    """Points of the plane's rectangle lie on that face of the box; z is its outward normal;
    the rectangle's corners are the face's corners."""
    size = np.array([0.04, 0.03, 0.005])
    gs = surface_from_geom(model, _id(model, "brick"), face)
    R, p = gs.R_geom_surface, gs.p_geom_surface
    assert isinstance(gs.surface, Plane)
    np.testing.assert_array_equal(R.T @ R, np.eye(3))
    assert np.linalg.det(R) == 1.0
    k, s = BOX_FACES[face]
    np.testing.assert_array_equal(R[:, 2], s * np.eye(3)[k])
    a, b = gs.surface.half_extents
    for u in ([a, b], [-a, b], [a, -b], [-a, -b], [0.3 * a, -0.7 * b]):
        x = p + R @ gs.surface.point(np.array(u))
        assert abs(x[k]) == pytest.approx(size[k], abs=1e-17) and np.sign(x[k]) == s
        assert np.all(np.abs(x) <= size + 1e-17)
    corners = {tuple(np.round(p + R @ np.array([ua, vb, 0.0]), 12))
               for ua in (-a, a) for vb in (-b, b)}  # fmt: skip
    expected = {
        tuple(np.round(c, 12))
        for c in (np.array([i, j, l]) * size for i in (-1, 1) for j in (-1, 1) for l in (-1, 1))
        if np.sign(c[k]) == s
    }
    assert corners == expected


def test_paper_plate_is_the_planes_the_planner_uses_bit_for_bit() -> None:
    hand = HandModel.default()
    pairs = contact_pairs(hand)
    for pair, g in zip(pairs, hand.contact_geom_ids, strict=True):
        gs = surface_from_geom(hand.model, int(g), "+z")
        np.testing.assert_array_equal(gs.surface.params(), pair.finger_surface.params())
        np.testing.assert_array_equal(gs.R_geom_surface, pair.R_contact_geom_surface)
        np.testing.assert_array_equal(gs.p_geom_surface, pair.p_contact_geom_surface)
    obj = surface_from_geom(hand.model, _id(hand.model, "object_geom"))
    assert isinstance(obj.surface, Sphere) and obj.surface.radius == hand.object_radius


@pytest.mark.skipif(not ALLEGRO.exists(), reason=f"{ALLEGRO} not present")
def test_allegro_fingertips_are_capsules_and_the_object_an_ellipsoid() -> None:
    model = mujoco.MjModel.from_xml_path(str(ALLEGRO))
    capsules = [
        g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE
    ]
    assert len(capsules) == 4
    for g in capsules:
        surface = surface_from_geom(model, g).surface
        assert isinstance(surface, Capsule) and surface.radius == pytest.approx(0.012)
        assert surface.half_length in (pytest.approx(0.01), pytest.approx(0.008))
    ellipsoids = [g for g in range(model.ngeom)
                  if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_ELLIPSOID]  # fmt: skip
    assert len(ellipsoids) == 1
    surface = surface_from_geom(model, ellipsoids[0]).surface
    assert isinstance(surface, Ellipsoid)
    assert surface.semi_axes == pytest.approx((0.03, 0.04, 0.02))


@pytest.mark.parametrize(("name", "kind"), [("floor", "plane"), ("tet", "mesh"),
                                            ("terrain", "hfield")])  # fmt: skip
def test_unsupported_geom_types_name_the_geom_and_the_supported_types(
    model: mujoco.MjModel, name: str, kind: str
) -> None:
    with pytest.raises(ReorientError) as info:
        surface_from_geom(model, _id(model, name))
    message = str(info.value)
    assert "\n" not in message
    assert f"geom '{name}'" in message and f"is a {kind}" in message
    assert "supported geom types: sphere, ellipsoid, capsule, cylinder, box" in message


def test_box_faces_and_ids_are_checked(model: mujoco.MjModel) -> None:
    brick = _id(model, "brick")
    with pytest.raises(ReorientError, match=r"geom 'brick' .*is a box: give its contact face"):
        surface_from_geom(model, brick)
    with pytest.raises(ReorientError, match=r"\+x, -x, \+y, -y, \+z, -z \(got 'top'\)"):
        surface_from_geom(model, brick, "top")
    with pytest.raises(ReorientError, match="geom id 8 is a box"):
        surface_from_geom(model, 8)  # unnamed
    with pytest.raises(ReorientError, match="a face applies only to a box"):
        surface_from_geom(model, _id(model, "ball"), "+z")
    with pytest.raises(ReorientError, match="no geom with id 99 .*9 geoms"):
        surface_from_geom(model, 99)


def test_degenerate_sizes_are_reported_with_the_geom() -> None:
    """MuJoCo's compiler rejects such sizes; a model edited after compiling can have them."""
    m = mujoco.MjModel.from_xml_string(XML)
    m.geom_size[_id(m, "brick"), 2] = 0.0
    with pytest.raises(ReorientError, match="geom 'brick' .*half extents must be positive"):
        surface_from_geom(m, _id(m, "brick"), "+x")
    m.geom_size[_id(m, "egg"), 1] = -0.01
    with pytest.raises(ReorientError, match="geom 'egg' .*semi-axis"):
        surface_from_geom(m, _id(m, "egg"))
