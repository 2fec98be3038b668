"""HandDescription: what it finds in the paper's model and in Menagerie's Allegro and LEAP
hands, and the fingertip rule on a model built here."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from model_paths import ALLEGRO, shared_models  # noqa: E402
from reorient.commands import plan as plan_command
from reorient.errors import ModelError
from reorient.model.hand_description import (
    SOURCE_GRASP_FILE,
    SOURCE_OPTION,
    ActuatorKind,
    HandDescription,
    choose_fingertip,
    distal_fingertips,
    geom_label,
)
from reorient.model.hand_model import HandModel
from reorient.model.model_io import compile_model, load_mjcf
from reorient.search.subgoal_planner import Task, generate_subgoal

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
    assert desc.contacts_line() == (
        "touching: 'f0_plate' on 'f0_link3', 'f1_plate' on 'f1_link3', 'f2_plate' on 'f2_link3'"
    )


def test_plan_summary_names_the_contacts(paper_task: Task) -> None:
    quick = replace(paper_task, parameters=replace(paper_task.parameters, max_candidates=1))
    plan = generate_subgoal(quick, np.random.default_rng(0), seed=0)
    text = plan_command.summary(plan, None)
    assert "  contacts              touching: 'f0_plate' on 'f0_link3', " in text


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


# ------------------------------------------------------------------ the fingertip rule

LEAP_SCENE = shared_models() / "leap_hand" / "scene_sphere.xml"
needs_leap = pytest.mark.skipif(not LEAP_SCENE.is_file(), reason=f"{LEAP_SCENE} not present")


def _distal(name: str, geoms: str, joint: bool = True) -> str:
    """A one-joint finger whose distal body ``name`` carries ``geoms`` (the joint at its
    origin, the finger along +z)."""
    hinge = f'<joint name="{name}_j" type="hinge" axis="1 0 0"/>' if joint else ""
    return (
        f'<body name="{name}_base" pos="0 0 0"><joint name="{name}_j0" type="hinge" '
        'axis="0 1 0"/><geom type="capsule" fromto="0 0 0 0 0 0.04" size="0.005"/>'
        f'<body name="{name}" pos="0 0 0.04">{hinge}{geoms}</body></body>'
    )


def _sphere(name: str, z: float, x: float = 0.0) -> str:
    label = f' name="{name}"' if name else ""
    return f'<geom{label} type="sphere" size="0.004" pos="{x} 0 {z}"/>'


FINGERTIP_XML = (
    "<mujoco><worldbody>"
    + _distal("farthest", _sphere("farthest_pad", 0.01) + _sphere("farthest_nail", 0.03))
    + _distal("named", _sphere("named_pad", 0.01) + _sphere("named_TIP", 0.005)
              + _sphere("named_far", 0.04))
    + _distal("pair", _sphere("pair_tip_a", 0.02) + _sphere("pair_tip_b", 0.03)
              + _sphere("pair_far", 0.05))
    + _distal("tied", _sphere("", 0.02, 0.01) + _sphere("", 0.02, -0.01))
    + _distal("welded", _sphere("welded_a", 0.01) + _sphere("welded_b", 0.02), joint=False)
    + _distal("single", _sphere("single_pad", 0.01)
              + '<geom type="box" size="0.01 0.01 0.01" pos="0 0 0.05" contype="0" '
                'conaffinity="0"/>')
    + '<body name="ball" pos="0 0.1 0.05"><freejoint/><geom type="sphere" size="0.02"/></body>'
    "</worldbody></mujoco>"
)  # fmt: skip


def _fingertip(model: mujoco.MjModel, body: str) -> tuple[str, str]:
    choice = choose_fingertip(model, model.body(body).id, "test")
    return geom_label(model, choice.geom_id), choice.rule


def test_fingertip_rule_on_a_model_built_here() -> None:
    model = mujoco.MjModel.from_xml_string(FINGERTIP_XML)
    # Step 3: none named *tip*: the centre farthest from the last joint (30 mm against 10 mm).
    assert _fingertip(model, "farthest") == (
        "farthest_nail", "farthest from joint 'farthest_j': 30.0 mm (next 10.0 mm), "
        "1 of 2 colliding geoms",
    )  # fmt: skip
    # Step 2: the one named *tip* (any case) wins over a farther one.
    assert _fingertip(model, "named") == ("named_TIP", "named *tip*, 1 of 3 colliding geoms")
    # Several named *tip*: the farthest of those, not the farthest of all.
    name, rule = _fingertip(model, "pair")
    assert name == "pair_tip_b" and "of 2 named *tip*, 1 of 3 colliding geoms" in rule
    # A body without a joint of its own: the last joint is its parent's (40 mm + 20 mm).
    name, rule = _fingertip(model, "welded")
    assert name == "welded_b" and "joint 'welded_j0': 60.0 mm (next 50.0 mm)" in rule
    # Step 1: the only colliding geom (a visual geom does not count).
    assert _fingertip(model, "single") == ("single_pad", "its only colliding geom")
    choice = choose_fingertip(model, model.body("single").id)
    assert not choice.decided and len(choice.candidates) == 1
    # A tie is an error naming the tied geoms and the way out.
    with pytest.raises(ModelError, match=r"cannot choose between 'body:tied#0', 'body:tied#1' "
                       r"\(each 22\.361 mm from joint 'tied_j'\); name the contact geom with "
                       "--contacts"):  # fmt: skip
        choose_fingertip(model, model.body("tied").id)


def test_fingertip_distance_does_not_depend_on_the_joint_angles() -> None:
    """The rule measures in the body's own frame: the same choice with any qpos0."""
    bent = FINGERTIP_XML.replace('axis="1 0 0"/>', 'axis="1 0 0" ref="0.7"/>')
    bent = bent.replace('axis="0 1 0"/>', 'axis="0 1 0" ref="-1.1"/>')
    straight = mujoco.MjModel.from_xml_string(FINGERTIP_XML)
    model = mujoco.MjModel.from_xml_string(bent)
    assert model.qpos0[0] != 0.0
    for body in ("farthest", "named", "pair", "welded"):
        assert _fingertip(model, body) == _fingertip(straight, body)


def test_bodies_as_contacts_take_their_fingertips_and_geoms_override() -> None:
    model = mujoco.MjModel.from_xml_string(FINGERTIP_XML)
    desc = HandDescription.from_model(model, "test", contacts=["farthest", "named"],
                                      torque_limit=1.0)  # fmt: skip
    assert desc.contact_geoms == ("farthest_nail", "named_TIP")
    assert desc.fingers[0].fingertip_rule.startswith("farthest from joint 'farthest_j'")
    assert desc.fingers[1].fingertip_rule == "named *tip*, 1 of 3 colliding geoms"
    line = desc.contacts_line()
    assert line.startswith("given: 'farthest_nail' on 'farthest' (farthest from joint")
    assert "'named_TIP' on 'named' (named *tip*, 1 of 3 colliding geoms)" in line
    # A geom named as a contact is used as it is: no rule.
    desc = HandDescription.from_model(model, "test", contacts=["named_far", "single"],
                                      torque_limit=1.0)  # fmt: skip
    assert desc.contact_geoms == ("named_far", "single_pad")
    assert [f.fingertip_rule for f in desc.fingers] == ["", ""]
    assert desc.contacts_line() == "given: 'named_far' on 'named', 'single_pad' on 'single'"
    with pytest.raises(ModelError, match="cannot choose between"):
        HandDescription.from_model(model, "test", contacts=["tied"], torque_limit=1.0)


def test_distal_fingertips_of_the_model_built_here() -> None:
    model = mujoco.MjModel.from_xml_string(FINGERTIP_XML.replace(
        _distal("tied", _sphere("", 0.02, 0.01) + _sphere("", 0.02, -0.01)), ""))
    choices = distal_fingertips(model, model.body("ball").id)
    assert [geom_label(model, c.geom_id) for c in choices] == [
        "farthest_nail", "named_TIP", "pair_tip_b", "welded_b", "single_pad"]  # fmt: skip


@needs_leap
def test_leap_fingertips_are_its_tip_meshes_by_name_and_by_distance() -> None:
    """Menagerie's LEAP hand: each distal body has 4 colliding geoms (3 boxes and the tip
    mesh). Named ``*_tip``, the meshes are chosen by name; with the names taken away, by the
    distance from the last joint (the mesh's centre, its centroid, is the farthest)."""
    source = load_mjcf(LEAP_SCENE)
    model = compile_model(source)
    tips = ["if_tip", "mf_tip", "rf_tip", "th_tip"]
    choices = distal_fingertips(model, model.body("object").id)
    assert [geom_label(model, c.geom_id) for c in choices] == tips
    assert all(len(c.candidates) == 4 for c in choices)
    assert {c.rule for c in choices} == {"named *tip*, 1 of 4 colliding geoms"}
    anonymous = source.xml
    for tip in tips:
        anonymous = anonymous.replace(f'name="{tip}"', f'name="{tip[:2]}_end"')
    model = compile_model(type(source)(anonymous, source.assets, "leap, tips renamed"))
    choices = distal_fingertips(model, model.body("object").id)
    assert [geom_label(model, c.geom_id) for c in choices] == [f"{t[:2]}_end" for t in tips]
    joints = ["if_dip", "mf_dip", "rf_dip", "th_ipl"]
    for choice, joint in zip(choices, joints, strict=True):
        assert choice.rule.startswith(f"farthest from joint '{joint}': ")
    # --contacts overrides: a box of the distal body, named, is taken as it is.
    desc = HandDescription.from_model(model, "leap", contacts=["if_ds_collision_2", "mf_ds"],
                                      torque_limit=0.5)  # fmt: skip
    assert desc.contact_geoms == ("if_ds_collision_2", "mf_end")
    assert desc.fingers[0].fingertip_rule == ""
    assert desc.fingers[1].fingertip_rule.startswith("farthest from joint 'mf_dip'")


# ------------------------------------------------------------------ what a grasp file records


def _with_texts(xml: str, **texts: str) -> mujoco.MjModel:
    custom = "".join(f'<text name="reorient:{k}" data="{v}"/>' for k, v in texts.items())
    return mujoco.MjModel.from_xml_string(
        xml.replace("<worldbody>", f"<custom>{custom}</custom><worldbody>", 1)
    )


def test_a_recorded_torque_limit_is_the_fallback_and_an_option_overrides_it() -> None:
    model = _with_texts(FINGERTIP_XML, grasp_torque_limit="0.25")
    desc = HandDescription.from_model(model, "test", contacts=["farthest", "named"])
    assert {j.torque_limit for j in desc.joints} == {0.25}
    assert {j.torque_limit_source for j in desc.joints} == {SOURCE_GRASP_FILE}
    assert desc.torque_limit_line() == (
        "0.25 N m for 4 joints (recorded in the grasp file: reorient:grasp_torque_limit)"
    )
    desc = HandDescription.from_model(model, "test", contacts=["farthest"], torque_limit=0.5)
    assert {(j.torque_limit, j.torque_limit_source) for j in desc.joints} == {(0.5, SOURCE_OPTION)}
    # A model's own limit still comes first.
    paper = _with_texts(HandModel.default().xml, grasp_torque_limit="0.25")
    assert [j.torque_limit for j in HandDescription.from_model(paper).joints] == [2.0, 3.0, 3.0] * 3
    for bad in ("abc", "-1", "nan", "0"):
        with pytest.raises(ModelError, match="'reorient:grasp_torque_limit' must be a torque "
                           f"limit > 0 N m, got '{bad}'"):  # fmt: skip
            HandDescription.from_model(_with_texts(FINGERTIP_XML, grasp_torque_limit=bad),
                                       "test", contacts=["farthest"])  # fmt: skip


def test_recorded_contacts_give_the_grasps_order_when_they_all_touch() -> None:
    xml = HandModel.default().xml
    desc = HandDescription.from_model(_with_texts(xml, grasp_contacts="f2_plate f0_plate f1_plate"))
    assert desc.contact_geoms == ("f2_plate", "f0_plate", "f1_plate")
    assert desc.contacts_from == "touching" and desc.contacts_recorded
    assert desc.contacts_line().startswith("touching (as the grasp file records): 'f2_plate'")
    # A record that does not touch (another keyframe), or names nothing, is not used.
    for record in ("f0_plate f0_link1", "f0_plate nothing", "f0_plate f0_plate"):
        desc = HandDescription.from_model(_with_texts(xml, grasp_contacts=record))
        assert desc.contact_geoms == ("f0_plate", "f1_plate", "f2_plate")
        assert not desc.contacts_recorded
    # The recorded object is the default object.
    with pytest.raises(ModelError, match="body 'f0_link1' has no free joint"):
        HandDescription.from_model(_with_texts(xml, grasp_object="f0_link1"))
