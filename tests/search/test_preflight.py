"""The preflight checks of ``reorient plan`` and ``reorient grasp`` (issue 22): a model whose
own geoms stop every motion fails at once, in one line naming both geoms and the fix.

The model is the one of the issue: a four-finger hand of primitives whose finger base
cylinders stand on the palm, a box of the world body (MuJoCo filters no body against the
world). Its variants move the bases a little and change their joint, to pin the rule down
(module docstring of reorient.search.preflight); decisions are compared, never float bits.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

from cli_helpers import run_cli
from model_paths import ALLEGRO_SCENE
from reorient import cli, so3
from reorient.commands import grasp as grasp_command
from reorient.commands import plan as plan_command
from reorient.connect.checks import FailureReason
from reorient.connect.local_planner import ConnectSettings, connect
from reorient.errors import ModelError
from reorient.grasp import checked_pairs, describe_for_grasp
from reorient.model.configuration import initial_configuration
from reorient.model.hand_model import HandModel
from reorient.search import preflight

#: Abduction about the palm normal, a tilt about the finger's radial axis, a lift along the normal.
ABDUCTION = 'axis="0 0 1" range="-30 30"'
TILT = 'axis="1 0 0" range="-30 30"'
SLIDE = 'type="slide" axis="0 0 1" range="-0.01 0.01"'
BASES = [f"body:f{i}_base#0" for i in range(4)]
#: The palm's top face and the bases' half height [m].
PALM_TOP = 0.01
BASE_HALF_HEIGHT = 0.01
#: The in-process CLI is this fast when it fails at once, its imports done (measured: 15 ms) [s].
AT_ONCE = 1.0


def four_finger_hand(base_joint: str = ABDUCTION, lift: float = 0.0, exclude: bool = False) -> str:
    """The issue's hand: a palm box and four fingers at 90 deg, each a base cylinder standing
    on the palm (``lift`` [m] above it; 0: resting) on ``base_joint``, a proximal capsule and
    a distal capsule ``f{i}_tip`` touching a 30 mm sphere at its equator. ``exclude``: the
    fix, ``<exclude>`` of the world body and each base."""
    radius, z = 0.04, PALM_TOP + BASE_HALF_HEIGHT + lift
    fingers = []
    for i in range(4):
        c, s = math.cos(math.pi / 2 * i), math.sin(math.pi / 2 * i)
        fingers.append(f'''
    <body name="f{i}_base" pos="{radius * c:.17g} {radius * s:.17g} {z:.17g}" euler="0 0 {90 * i}">
      <joint name="f{i}_j0" {base_joint}/>
      <geom type="cylinder" size="0.012 {BASE_HALF_HEIGHT}" mass="0.02"/>
      <body name="f{i}_prox" pos="0 0 {BASE_HALF_HEIGHT}">
        <joint name="f{i}_j1" axis="0 1 0" range="-60 60"/>
        <geom type="capsule" fromto="0 0 0.01 0 0 0.05" size="0.01" mass="0.02"/>
        <body name="f{i}_dist" pos="0 0 0.05">
          <joint name="f{i}_j2" axis="0 1 0" range="-60 60"/>
          <geom name="f{i}_tip" type="capsule" fromto="0 0 0 0 0 0.04" size="0.01" mass="0.02"/>
        </body>
      </body>
    </body>''')  # fmt: skip
    motors = "".join(f'<motor joint="f{i}_j{k}" ctrlrange="-1 1"/>'
                     for i in range(4) for k in range(3))  # fmt: skip
    excluded = "".join(f'<exclude body1="world" body2="f{i}_base"/>' for i in range(4))
    contact = f"<contact>{excluded}</contact>" if exclude else ""
    return f"""<mujoco model="four_finger_primitives">
  <compiler angle="degree"/>
  <default><geom friction="0.8 0.005 0.0001"/><joint type="hinge" limited="true"/></default>
  <worldbody>
    <geom name="palm" type="box" size="0.06 0.06 {PALM_TOP}"/>{"".join(fingers)}
    <body name="ball" pos="0 0 {z + 0.07:.17g}">
      <freejoint/>
      <geom name="ball" type="sphere" size="0.03" mass="0.05"/>
    </body>
  </worldbody>
  {contact}
  <actuator>{motors}</actuator>
</mujoco>"""


def _write(folder: Path, xml: str, name: str = "hand.xml") -> Path:
    path = folder / name
    path.write_text(xml)
    return path


def _hand(xml: str) -> HandModel:
    return HandModel.from_xml_string(xml, "four_finger_primitives")


def _plan_blockers(xml: str) -> set[str]:
    hand = _hand(xml)
    return {b.pair for b in preflight.start_blockers(hand, initial_configuration(hand))}


def _grasp_blockers(xml: str) -> set[str]:
    model = mujoco.MjModel.from_xml_string(xml)
    desc = describe_for_grasp(model, "four_finger_primitives")
    return {b.pair for b in preflight.hand_blockers(model, desc, checked_pairs(model))}


def _assert_names_the_pairs_and_the_fix(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    line = lines[0]
    assert "error: " in line and "4 geom pairs" in line, line
    for i, base in enumerate(BASES):
        assert f"palm / {base}" in line, line
        assert f'<exclude body1="world" body2="f{i}_base"/>' in line, line
    assert "<contact><exclude" in line and "move one geom" in line, line
    return line


# ------------------------------------------------------------------------- the CLI


def test_plan_of_the_issues_hand_exits_2_at_once_naming_both_geoms_and_the_fix(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    model = _write(tmp_path, four_finger_hand())
    out = tmp_path / "plan.json"
    loaded: list[int] = []
    monkeypatch.setattr(plan_command, "warm_up", lambda *args: loaded.append(1))
    cli.build_parser()  # the imports, and C_init's compiled kernels (numba's cache), once
    initial_configuration(_hand(four_finger_hand()))
    started = time.perf_counter()
    code, stdout, err = run_cli(["plan", "--model", str(model), "--out", str(out)], capsys)
    elapsed = time.perf_counter() - started
    assert code == 2 and stdout == "", (stdout, err)
    line = _assert_names_the_pairs_and_the_fix(err)
    assert line.startswith("reorient plan: error: model file ")
    assert not out.exists() and loaded == []  # before CONNECT's kernels, nothing written
    assert elapsed < AT_ONCE, elapsed


def test_grasp_of_the_issues_hand_exits_2_at_once_naming_both_geoms_and_the_fix(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    model = _write(tmp_path, four_finger_hand())
    out = tmp_path / "grasp.xml"
    searched: list[int] = []
    monkeypatch.setattr(grasp_command, "synthesize_grasp", lambda *args: searched.append(1))
    cli.build_parser()
    started = time.perf_counter()
    code, stdout, err = run_cli(["grasp", "--model", str(model), "--out", str(out)], capsys)
    elapsed = time.perf_counter() - started
    assert code == 2 and stdout == "", (stdout, err)
    line = _assert_names_the_pairs_and_the_fix(err)
    assert line.startswith("reorient grasp: error: model ") and preflight.STUCK in line
    assert not out.exists() and searched == []
    assert elapsed < AT_ONCE, elapsed


def test_the_exclude_lets_plan_search(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """With the fix the checks pass and plan searches (whatever it finds, it writes it)."""
    xml = four_finger_hand(exclude=True)
    assert _plan_blockers(xml) == set() and _grasp_blockers(xml) == set()
    model = _write(tmp_path, xml)
    out = tmp_path / "plan.json"
    argv = ["plan", "--model", str(model), "--max-candidates", "3", "--out", str(out)]
    code, stdout, err = run_cli(argv, capsys)
    assert code in (0, 1), err
    assert out.exists() and "candidates" in stdout


# ------------------------------------------------------------------------- the rule

#: (name, base joint, lift [m], plan blocks, grasp blocks). Resting: at 0 m, or a hair off it
#: where rounding differs; blocked on any CPU (rule 1, or rule 2: no motion lifts it off).
#: 0.1 pm above the palm is at it to rounding: rule 2 unless the slide lifts it off. 0.5 um:
#: plan passes, CONNECT accepts it at every sample of a turn and of any motion without tilt;
#: grasp fails, no motion brings it clearance off the palm. 10 um: both left to the search.
#: Penetrating: CONNECT rejects C_init whatever the motion (rule 1); a grasp is hopeless
#: unless the slide frees it.
CASES = [
    ("abduction-resting", ABDUCTION, 0.0, True, True),
    ("abduction-0.1pm", ABDUCTION, 1e-13, True, True),
    ("abduction-0.5um", ABDUCTION, 5e-7, False, True),
    ("abduction-10um", ABDUCTION, 1e-5, False, False),
    ("abduction-penetrating-0.1mm", ABDUCTION, -1e-4, True, True),
    ("tilt-resting", TILT, 0.0, True, True),
    ("tilt-0.5um", TILT, 5e-7, False, True),
    ("tilt-10um", TILT, 1e-5, False, False),
    ("slide-0.1pm", SLIDE, 1e-13, False, False),
    ("slide-0.5um", SLIDE, 5e-7, False, False),
    ("slide-penetrating-0.1mm", SLIDE, -1e-4, True, False),
]


@pytest.mark.parametrize(("joint", "lift", "plan_blocks", "grasp_blocks"),
                         [c[1:] for c in CASES], ids=[c[0] for c in CASES])  # fmt: skip
def test_a_pair_blocks_when_connect_rejects_it_at_c_init_and_no_motion_frees_it(
    joint: str, lift: float, plan_blocks: bool, grasp_blocks: bool
) -> None:
    xml = four_finger_hand(joint, lift)
    expected = {f"palm / {base}" for base in BASES}
    assert _plan_blockers(xml) == (expected if plan_blocks else set())
    assert _grasp_blockers(xml) == (expected if grasp_blocks else set())


def test_rule_2_is_rule_1_to_rounding() -> None:
    """0.1 pm above the palm: CONNECT's own condition would pass C_init; the check calls it
    at the palm, as it does for a resting base on a CPU that rounds it a hair up."""
    hand = _hand(four_finger_hand(ABDUCTION, 1e-13))
    blockers = preflight.start_blockers(hand, initial_configuration(hand))
    assert [b.note for b in blockers] == [preflight.STUCK] * 4
    assert all(0.0 < b.distance <= preflight.ROUNDING for b in blockers)
    assert f"{preflight.STUCK})" in blockers[0].describe()


def _first_collision(xml: str) -> tuple[float, str] | None:
    """CONNECT from C_init, 10 deg about x (through fingers 0 and 2): (time [s], detail) of
    its collision, if it fails with one."""
    hand = _hand(xml)
    start = initial_configuration(hand)
    R_B = start.R_base_object @ so3.exp_map(np.array([math.radians(10.0), 0.0, 0.0]))
    result = connect(hand, start, R_B, start.p_base_object, ConnectSettings(dynamics=False))
    failure = result.failure
    if failure is None or failure.reason is not FailureReason.COLLISION:
        return None
    return failure.time, failure.detail


def test_connect_agrees_with_the_rule() -> None:
    """The second path, CONNECT itself: it fails at t = 0 on a penetrating base (rule 1);
    on a base 0.5 um above the palm, tilting or turning (not reported), a turn that needs no
    tilt moves the fingers and never fails on the palm."""
    penetrating = _first_collision(four_finger_hand(ABDUCTION, -1e-4))
    assert penetrating is not None and penetrating[0] == 0.0
    assert penetrating[1].startswith("palm and body:f")
    for joint in (TILT, ABDUCTION):
        clear = _first_collision(four_finger_hand(joint, 5e-7))
        # Never a collision on the palm. Since CONNECT proves every instant between samples
        # to 1e-6 m (clearance.DISTANCE_ACCURACY), a pair 0.5 um off may be unresolved.
        on_palm = clear is not None and clear[1].startswith("palm and")
        assert not on_palm or "unresolved" in clear[1], clear


def test_the_message_names_unnamed_bodies_and_counts_the_rest() -> None:
    pairs = [preflight.BlockingPair(f"g{k}", "palm", f"b{k}", "world", 0.0) for k in range(8)]
    pairs.append(preflight.BlockingPair("a", "b", None, "world", -1e-3))
    text = preflight.blocking_message("file h.xml", "{pairs} stop everything", pairs)
    assert text.startswith("model file h.xml: 9 geom pairs stop everything: g0 / palm (0 m)")
    one = preflight.blocking_message("file h.xml", "blocked by {pairs}", pairs[-1:])
    assert one.startswith("model file h.xml: blocked by 1 geom pair: a / b (-0.001 m); ")
    assert "... (9 in all)" in text and "to exclude a / b, name their bodies" in text
    assert '<exclude body1="b7" body2="world"/>' in text and "\n" not in text


# ------------------------------------------------------------------ no false alarm


def test_the_papers_hand_passes() -> None:
    hand = HandModel.default()
    assert preflight.start_blockers(hand, initial_configuration(hand)) == ()
    model = hand.model
    desc = describe_for_grasp(model, hand.source)
    assert preflight.hand_blockers(model, desc, checked_pairs(model)) == ()


@pytest.mark.skipif(not ALLEGRO_SCENE.is_file(), reason=f"{ALLEGRO_SCENE} not present")
def test_the_allegro_grasp_passes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The grasp the tests plan on (seed 0): grasp's check passed, plan's passes."""
    out = tmp_path / "grasp.xml"
    argv = ["grasp", "--model", str(ALLEGRO_SCENE), "--torque-limit", "0.7", "--seed", "0"]
    code, _, err = run_cli([*argv, "--out", str(out)], capsys)
    assert code == 0, err
    hand = HandModel.from_xml_path(out, keyframe="grasp", torque_limit=0.7)
    start = initial_configuration(hand)
    started = time.perf_counter()
    assert preflight.start_blockers(hand, start) == ()
    assert time.perf_counter() - started < AT_ONCE
    with pytest.raises(ModelError, match="is blocked by [0-9]+ geom pairs"):  # armed here too
        preflight.require_movable_start(hand, start, collision_margin=1.0)
