"""``reorient hands MODEL``: what reorient will use in a model and what stops it, on the
paper's hand, Menagerie's Allegro, LEAP and Shadow hands (skipped when absent) and small
models built here."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from cli_helpers import run_cli
from model_paths import ALLEGRO_SCENE, shared_models

PAPER = Path(__file__).resolve().parents[2] / "src" / "reorient" / "assets" / "hand.xml"
LEAP = shared_models() / "leap_hand" / "scene_sphere.xml"
SHADOW = shared_models() / "shadow_hand" / "scene_ellipsoid.xml"


def _needs(path: Path) -> pytest.MarkDecorator:
    return pytest.mark.skipif(not path.is_file(), reason=f"{path} not present")


def _hands(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    return run_cli(["hands", *argv], capsys)


def _json(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, dict[str, Any]]:
    code, out, _ = _hands([*argv, "--json"], capsys)
    return code, json.loads(out)


def test_the_paper_hand_is_ready_to_plan(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _hands([str(PAPER)], capsys)
    assert code == 0 and err == ""
    assert "object: body 'object', sphere geom 'object_geom'\n" in out
    assert "initial state: keyframe 'init'\ncontacts (touching): 3\n" in out
    assert ("  'f0_plate' on 'f0_link3': box face +z, 150 x 70 mm, mu 0.8; joints f0_j1, f0_j2, "
            "f0_j3\n") in out  # fmt: skip
    assert "joints: 9\n" in out and "couplings: none\n" in out and "actuators: 9\n" in out
    assert "actuator 'f0_m1' (motor), |tau| <= 2 N m (actuator forcerange)" in out
    assert "  f0_m1: motor on joint 'f0_j1', gain 1, forcerange [-2, 2], ctrlrange [-2, 2]" in out
    assert out.endswith("what stops it: nothing\nstatus: ready to plan\n"
                        f"next: reorient plan --model {PAPER}\n")  # fmt: skip
    code, data = _json([str(PAPER)], capsys)
    assert code == 0 and data["status"] == "ready to plan" and data["blockers"] == []
    assert [c["geom"] for c in data["contacts"]] == ["f0_plate", "f1_plate", "f2_plate"]
    assert [j["torque_limit"] for j in data["joints"]] == [2.0, 3.0, 3.0] * 3


@_needs(ALLEGRO_SCENE)
def test_allegro_needs_a_torque_limit_then_a_grasp(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _hands([str(ALLEGRO_SCENE)], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    blocker = ("no torque limit for 16 joints ('ffj0', 'ffj1', 'ffj2', 'ffj3', 'mfj0', 'mfj1', "
               "... (16 in all)): each one's actuator (position) has no forcerange and the "
               "joints have no actuatorfrcrange; pass --torque-limit N_M")  # fmt: skip
    assert f"what stops it: 1\n  - {blocker}\nstatus: cannot be planned for\n" in out
    assert err.strip() == f"reorient hands: error: model {ALLEGRO_SCENE} cannot be planned for: " \
        f"{blocker}"
    code, out, err = _hands([str(ALLEGRO_SCENE), "--torque-limit", "0.7"], capsys)
    assert code == 0 and err == ""
    assert "contacts (distal): 4\n" in out and "NO TORQUE LIMIT" not in out
    assert "  'body:ff_tip#1' on 'ff_tip': capsule r 12 mm, half-length 10 mm, mu 0.7" in out
    assert "note: no geom touches the object at qpos0: the contacts are the fingertips" in out
    assert out.endswith("status: ready for reorient grasp\nnext: reorient grasp --model "
                        f"{ALLEGRO_SCENE} --torque-limit 0.7 --out grasp.xml\n")  # fmt: skip
    code, data = _json([str(ALLEGRO_SCENE), "--torque-limit", "0.7"], capsys)
    assert data["needs_grasp"] and data["contacts_from"] == "distal"
    assert {a["kind"] for a in data["actuators"]} == {"position"}


@_needs(LEAP)
def test_leap_is_stopped_by_its_mesh_fingertips(capsys: pytest.CaptureFixture[str]) -> None:
    """Before any planning (the issue: refused by plan only after grasp spent 30-80 s): the
    tips chosen by the fingertip rule, each a mesh, and the missing torque limits."""
    code, out, err = _hands([str(LEAP), "--torque-limit", "0.5"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert ("  'if_tip' on 'if_ds' (named *tip*, 1 of 4 colliding geoms): mesh: NOT A SUPPORTED "
            "CONTACT SURFACE, mu 0.7; joints if_mcp, if_rot, if_pip, if_dip\n") in out
    mesh = ("geom 'if_tip' (id 31) is a mesh: not a supported contact surface (supported geom "
            "types: sphere, ellipsoid, capsule, cylinder, box)")  # fmt: skip
    assert f"what stops it: 4\n  - {mesh}\n" in out
    assert f"cannot be planned for: {mesh} (and 3 more, listed above)" in err
    code, data = _json([str(LEAP)], capsys)
    assert code == 2 and data["status"] == "cannot be planned for" and data["next"] == ""
    assert len(data["blockers"]) == 5 and data["blockers"][0] == mesh
    assert data["blockers"][4].startswith("no torque limit for 16 joints ('if_mcp', ")
    assert [j["torque_limit"] for j in data["joints"]] == [None] * 16  # NaN in JSON is null
    assert {c["fingertip_rule"] for c in data["contacts"]} == {
        "named *tip*, 1 of 4 colliding geoms"
    }


@_needs(SHADOW)
def test_shadow_lists_its_tendon_couplings(capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _hands([str(SHADOW)], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "joints: 24\n" in out and "couplings: 4\n" in out
    assert ("  fixed tendon 'rh_FFJ0': rh_FFJ2 + rh_FFJ1; driven by actuator 'rh_A_FFJ0' (on a "
            "finger; not modelled yet)\n") in out  # fmt: skip
    assert "  rh_A_FFJ0: position on tendon 'rh_FFJ0', kp 0.5, forcerange [-1, 1]" in out
    assert ("  - no torque limit for 2 joints ('rh_FFJ2', 'rh_FFJ1'): no actuator drives them "
            "alone (actuator 'rh_A_FFJ0' drives them through tendon 'rh_FFJ0', a coupling)") in out
    assert ("  - joints 'rh_FFJ2', 'rh_FFJ1' are coupled by fixed tendon 'rh_FFJ0' (driven by "
            "actuator 'rh_A_FFJ0'): coupled joints are not modelled yet") in out
    # Unnamed geoms are named as everywhere else: body:NAME#k, with the id.
    assert "  - geom 'body:rh_ffdistal#1' (id 27) is a mesh: not a supported contact" in out
    code, data = _json([str(SHADOW)], capsys)
    tendons = [c for c in data["couplings"] if c["kind"] == "fixed tendon"]
    assert [c["name"] for c in tendons] == ["rh_FFJ0", "rh_MFJ0", "rh_RFJ0", "rh_LFJ0"]
    assert tendons[0]["joints"] == [["rh_FFJ2", 1.0], ["rh_FFJ1", 1.0]]
    assert all(c["on_fingers"] for c in tendons)


COUPLED = """<mujoco><worldbody>
  <body name="a"><joint name="a1" type="hinge" axis="0 1 0"/>
    <geom type="capsule" fromto="0 0 0 0 0 0.04" size="0.005"/>
    <body name="a_tip" pos="0 0 0.04"><joint name="a2" type="hinge" axis="0 1 0"/>
      <geom name="a_pad" type="sphere" size="0.008" pos="0 0 0.01"/></body></body>
  <body name="b" pos="0.1 0 0"><joint name="b1" type="hinge" axis="0 1 0"/>
    <geom type="capsule" fromto="0 0 0 0 0 0.04" size="0.005"/></body>
  <body name="ball" pos="0 0 0.1"><freejoint/><geom type="sphere" size="0.02"/></body>
</worldbody>
<equality>
  <joint name="a_link" joint1="a2" joint2="a1" polycoef="0 0.5 0 0 0"/>
  <joint name="off" joint1="b1" active="false"/>
</equality>
<tendon><fixed name="length"><joint joint="a1" coef="1"/><joint joint="b1" coef="-2"/></fixed>
</tendon>
<actuator><motor joint="a1" ctrlrange="-1 1"/><motor joint="a2" ctrlrange="-1 1"/></actuator>
</mujoco>"""


def test_couplings_of_a_model_built_here(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A joint equality on the finger stops it; a passive tendon and an inactive equality are
    listed without stopping it."""
    model = tmp_path / "coupled.xml"
    model.write_text(COUPLED)
    code, out, err = _hands([str(model), "--contacts", "a_tip"], capsys)
    assert code == 2
    assert "couplings: 3\n" in out
    assert "  fixed tendon 'length': a1 + -2 b1; passive: no force, no limit (on a finger; " in out
    assert "  joint equality 'a_link': a2 + 0.5 a1; active (on a finger; not modelled yet)" in out
    assert "  joint equality 'off': b1; passive: no force, no limit (not on a finger; " in out
    assert ("what stops it: 1\n  - joints 'a2', 'a1' are coupled by joint equality 'a_link' "
            "(active): coupled joints are not modelled yet") in out  # fmt: skip
    # Without the equality the finger is plannable after a grasp (nothing touches yet).
    model.write_text(COUPLED.replace('<joint name="a_link"', '<joint name="a_link" active="false"'))
    code, out, err = _hands([str(model), "--contacts", "a_tip"], capsys)
    assert "what stops it: nothing\n" in out, out
    assert ("note: at qpos0 'a_pad' is 22 mm from the object: a plan starts from the initial "
            "state as it is") in out  # fmt: skip


def test_bad_input_is_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, out, err = _hands([str(tmp_path / "none.xml")], capsys)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1 and "not found" in err
    code, out, err = _hands([str(PAPER), "--keyframe", "nope"], capsys)
    assert code == 2 and "  - no keyframe 'nope' (keyframes: 'init')\n" in out
    assert len(err.strip().splitlines()) == 1
    code, out, err = _hands([str(PAPER), "--contacts", "thumb"], capsys)
    assert code == 2 and "no geom or body 'thumb' for a contact (colliding geoms: " in out
    code, out, err = _hands([str(PAPER), "--torque-limit", "-1"], capsys)
    assert code == 2 and "must be > 0" in err
