"""HandDescription: what it finds in the paper's model and in Menagerie's Allegro hand."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from model_paths import ALLEGRO  # noqa: E402
from reorient.errors import ModelError
from reorient.model.hand_description import ActuatorKind, HandDescription
from reorient.model.hand_model import HandModel
from reorient.model.model_io import compile_model, load_mjcf

SCENE = ALLEGRO / "scene_right.xml"
TIPS = ["ff_tip", "mf_tip", "rf_tip", "th_tip"]
needs_allegro = pytest.mark.skipif(not SCENE.is_file(), reason=f"{SCENE} not present")


def test_paper_hand_is_found_from_its_model() -> None:
    hand = HandModel.default()
    desc = HandDescription.from_model(hand.model, "paper")
    assert desc.object_body == "object" and desc.object_geom == "object_geom"
    assert desc.object_geom_type == "sphere"
    assert desc.contacts_from == "touching"
    assert desc.contact_geoms == ("f0_plate", "f1_plate", "f2_plate")
    assert desc.joint_names == tuple(f"f{i}_j{k}" for i in range(3) for k in (1, 2, 3))
    assert [f.joints for f in desc.fingers] == [(0, 1, 2), (3, 4, 5), (6, 7, 8)]
    assert [j.torque_limit for j in desc.joints] == [2.0, 3.0, 3.0] * 3
    assert {j.torque_limit_source for j in desc.joints} == {"actuator forcerange"}
    assert {j.actuator_kind for j in desc.joints} == {ActuatorKind.MOTOR}
    assert [f.friction for f in desc.fingers] == [0.8] * 3
    assert desc.keyframe == "init"
    lo, hi = desc.joints[2].range
    assert math.isclose(lo, math.radians(10)) and math.isclose(hi, math.radians(100))


def test_friction_follows_mujocos_priority_rule() -> None:
    xml = HandModel.default().xml.replace(
        '<geom name="object_geom" type="sphere"',
        '<geom name="object_geom" priority="1" friction="0.5 0.005 0.0001" type="sphere"',
    )
    model = mujoco.MjModel.from_xml_string(xml)
    desc = HandDescription.from_model(model)
    # The object's geom has the higher priority: its 0.5 wins over the plates' 0.8 (with
    # equal priorities MuJoCo would take the larger, 0.8).
    assert [f.friction for f in desc.fingers] == [0.5] * 3


@needs_allegro
def test_allegro_hand_chains_joints_and_limits() -> None:
    model = compile_model(load_mjcf(SCENE))
    desc = HandDescription.from_model(model, "allegro", contacts=TIPS, torque_limit=0.7)
    assert desc.object_body == "object" and desc.object_geom_type == "ellipsoid"
    assert desc.n_fingers == 4 and desc.n_joints == 16
    assert [f.contact_geom_type for f in desc.fingers] == ["capsule"] * 4
    assert [f.link_body for f in desc.fingers] == TIPS
    prefixes = ["ff", "mf", "rf", "th"]
    for finger, prefix in zip(desc.fingers, prefixes, strict=True):
        names = [desc.joints[j].name for j in finger.joints]
        assert names == [f"{prefix}j{k}" for k in range(4)]
    assert desc.palm_body == "palm"
    # Position actuators without forcerange: the limit is the user's.
    assert {j.actuator_kind for j in desc.joints} == {ActuatorKind.POSITION}
    assert {j.torque_limit_source for j in desc.joints} == {"--torque-limit"}
    # Joint ranges straight from the model (class "base": +-0.47 rad).
    assert desc.joints[0].range == pytest.approx((-0.47, 0.47))
    # Friction: the object geom has priority 1 and friction 0.7.
    assert [f.friction for f in desc.fingers] == [0.7] * 4
    # Unnamed geoms get names that read back as the same geoms.
    again = HandDescription.from_model(model, "allegro", contacts=desc.contact_geoms,
                                       torque_limit=0.7)  # fmt: skip
    assert [f.contact_geom_id for f in again.fingers] == [f.contact_geom_id for f in desc.fingers]


@needs_allegro
def test_allegro_errors_name_what_is_missing() -> None:
    model = compile_model(load_mjcf(SCENE))
    with pytest.raises(ModelError, match="no geom touches the object"):
        HandDescription.from_model(model, "allegro")
    with pytest.raises(ModelError, match=r"no torque limit for joint 'ffj0'.*'ffa0' \(position\)"):
        HandDescription.from_model(model, "allegro", contacts=TIPS)
    with pytest.raises(ModelError, match="body 'palm' has no free joint"):
        HandDescription.from_model(model, "allegro", object_body="palm", contacts=TIPS)


@needs_allegro
def test_allegro_loads_from_its_path_and_stays_self_contained(tmp_path: Path) -> None:
    source = load_mjcf(SCENE)
    assert "<include" not in source.xml and "meshdir" not in source.xml
    assert "base_link.stl" in source.assets
    on_disk = mujoco.MjModel.from_xml_path(str(SCENE))
    in_memory = compile_model(source)
    for name in ("mesh_vert", "body_mass", "body_inertia", "geom_size", "jnt_range", "body_pos"):
        assert np.array_equal(getattr(in_memory, name), getattr(on_disk, name)), name
    # The pair alone rebuilds it, from any directory: nothing is read from disk.
    again = compile_model(type(source)(source.xml, source.assets, "copy"))
    assert again.nmeshvert == on_disk.nmeshvert


def test_a_self_contained_file_is_kept_verbatim() -> None:
    path = Path(__file__).resolve().parents[2] / "src" / "reorient" / "assets" / "hand.xml"
    source = load_mjcf(path)
    assert source.xml == path.read_text(encoding="utf-8") and not source.assets


def test_includes_and_meshes_resolve_and_the_plan_model_round_trips(tmp_path: Path) -> None:
    # The paper's hand split into two files with a mesh (a drawn-only tetrahedron) in meshdir.
    xml = HandModel.default().xml
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "tet.obj").write_text(
        "v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    )
    asset = '<asset><mesh name="tet" file="tet.obj"/></asset>'
    deco = '<geom type="mesh" mesh="tet" contype="0" conaffinity="0" pos="0 0 -0.05"/>'
    (tmp_path / "lights.xml").write_text(f"<mujoco><worldbody>{deco}</worldbody></mujoco>")
    main = xml.replace("<worldbody>", f'{asset}<include file="lights.xml"/><worldbody>', 1)
    main = main.replace("<compiler ", '<compiler meshdir="meshes" ', 1)
    assert 'meshdir="meshes"' in main
    (tmp_path / "hand.xml").write_text(main)
    hand = HandModel.from_xml_path(tmp_path / "hand.xml")
    assert set(hand.assets) == {"tet.obj"}
    section = hand.plan_model()
    assert set(section["assets"]) == {"tet.obj"}
    again = HandModel.from_plan_model(section, "plan copy")
    assert again.model.nmeshvert == hand.model.nmeshvert == 4
    assert again.joint_names == hand.joint_names
    assert again.description.contact_geoms == hand.description.contact_geoms
