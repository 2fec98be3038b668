"""Tests of ``reorient plan``, ``reorient validate`` and ``reorient bench`` (issue 5),
in-process through :func:`reorient.cli.main` and once as a subprocess."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from collections.abc import Callable
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cli_helpers import run_cli
from reorient.commands import plan as plan_command
from reorient.plans.plan_file import plan_to_dict, read_plan
from reorient.plans.validation import validate_plan_file
from reorient.search import subgoal_planner
from reorient.search.subgoal_planner import Plan, Task, generate_subgoal
from reorient.studies.bench import PAPER_RESULTS

PACKAGED_XML = resources.files("reorient").joinpath("assets", "hand.xml").read_text()


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """run_cli; ``plan`` runs the paper's strategy here (its default is ``guided``, tested
    in test_reach_cli.py), so that its plans are the fixture's."""
    if argv and argv[0] == "plan" and "--strategy" not in argv:
        argv = [*argv, "--strategy", "paper"]
    return run_cli(argv, capsys)


def _assert_one_line_error(err: str, *words: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and "error" in lines[0], err
    for word in words:
        assert word in lines[0], (word, err)


def _without_wall_time(data: dict[str, Any]) -> str:
    data = json.loads(json.dumps(data))
    del data["stats"]["wall_time_s"]
    return json.dumps(data)


@pytest.fixture(scope="module")
def failing_seed(paper_task: Task) -> int:
    """A seed for which the paper's task finds no plan with a single candidate."""
    task = replace(paper_task, parameters=replace(paper_task.parameters, max_candidates=1))
    for seed in range(20):
        if not generate_subgoal(task, np.random.default_rng(seed)).success:
            return seed
    raise AssertionError("every seed in 0..19 found a plan with one candidate")


# ---------------------------------------------------------------- reorient plan: found


def test_plan_seed_2_writes_the_fixture_plan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], paper_plan: Plan
) -> None:
    out = tmp_path / "plan.json"
    code, stdout, err = _run(["plan", "--seed", str(paper_plan.seed), "--friction-margin", "0",
                              "--out", str(out)], capsys)  # fmt: skip
    assert code == 0, err
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]  # no temporary file left
    written = json.loads(out.read_text())
    assert written["success"] is True and written["task"]["seed"] == paper_plan.seed
    # With margin 0 (the CLI's default is 0.4) the task is the paper's: the same search as
    # the fixture's, bit for bit.
    assert _without_wall_time(written) == _without_wall_time(plan_to_dict(paper_plan))
    assert "FOUND" in stdout and str(out) in stdout
    assert f"intermediate subgoals {paper_plan.stats.intermediate_subgoals}" in stdout
    assert err == ""  # no progress line when stderr is not a terminal


def test_plan_as_a_subprocess_prints_json(tmp_path: Path, paper_plan: Plan) -> None:
    out = tmp_path / "plan.json"
    proc = subprocess.run(
        [sys.executable, "-m", "reorient.cli", "plan", "--seed", str(paper_plan.seed),
         "--friction-margin", "0", "--out", str(out), "--json", "--strategy", "paper"],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["success"] is True and result["seed"] == paper_plan.seed
    assert result["out"] == str(out)
    stats = result["stats"]
    keys = ("candidates", "tree_nodes", "intermediate_subgoals", "connect_calls", "failures",
            "direct_connection", "wall_time_s")  # fmt: skip
    assert set(stats) >= set(keys)
    assert stats["candidates"] == paper_plan.stats.candidates
    assert stats["tree_nodes"] == paper_plan.stats.tree_nodes
    assert stats["direct_connection"] is False
    assert read_plan(out).success


def test_plan_with_haar_sampler_and_validate(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for seed in (1, 7, 4):  # seeds that usually plan fast with the haar sampler
        out = tmp_path / f"haar{seed}.json"
        args = ["plan", "--sampler", "haar", "--seed", str(seed), "--max-candidates", "300"]
        code, _, err = _run([*args, "--out", str(out)], capsys)
        assert code in (0, 1), err
        if code == 0:
            break
    assert code == 0, "no haar plan within 300 candidates for seeds 1, 7, 4"
    assert json.loads(out.read_text())["task"]["sampler"] == "haar"
    code, stdout, err = _run(["validate", str(out)], capsys)
    assert code == 0, stdout + err


def test_plan_with_a_model_file_embeds_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], failing_seed: int
) -> None:
    model = tmp_path / "my_hand.xml"
    model.write_text(PACKAGED_XML)
    out = tmp_path / "plan.json"
    args = ["plan", "--model", str(model), "--max-candidates", "1", "--seed", str(failing_seed)]
    code, _, err = _run([*args, "--out", str(out)], capsys)
    assert code == 1, err
    assert json.loads(out.read_text())["model"]["xml"] == PACKAGED_XML


def test_plan_options_reach_the_task(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], failing_seed: int
) -> None:
    out = tmp_path / "plan.json"
    code, _, err = _run(
        ["plan", "--seed", str(failing_seed), "--max-candidates", "1", "--goal-axis", "0", "0",
         "2", "--goal-angle", "20", "--phi-max", "15", "--r-max", "0.01", "--segment-time",
         "0.5", "--out", str(out)],
        capsys,
    )  # fmt: skip
    assert code in (0, 1), err
    task = json.loads(out.read_text())["task"]
    assert task["phi_max_deg"] == pytest.approx(15.0, abs=1e-12)
    assert task["r_max"] == 0.01 and task["segment_time"] == 0.5
    assert task["max_candidates"] == 1 and task["seed"] == failing_seed
    R = np.asarray(task["R_init"]).T @ np.asarray(task["R_goal"])
    expected = np.array([[math.cos(math.radians(20)), -math.sin(math.radians(20)), 0.0],
                         [math.sin(math.radians(20)), math.cos(math.radians(20)), 0.0],
                         [0.0, 0.0, 1.0]])  # fmt: skip
    np.testing.assert_allclose(R, expected, atol=1e-12)


def test_plan_stage_angle_reaches_the_search_and_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--stage-angle 5`` on a 30 deg goal: six stage goals, every one on the plan (its
    file records them in ``stats.stages``, and it validates); ``inf``: one tree."""
    stages = {}
    for value in ("5", "inf"):
        out = tmp_path / f"plan_{value}.json"
        code, stdout, err = _run(
            ["plan", "--seed", "0", "--goal-axis", "1", "0", "0", "--goal-angle", "30",
             "--strategy", "guided", "--stage-angle", value, "--no-shortcut", "--out", str(out)],
            capsys,
        )  # fmt: skip
        assert code == 0, err
        data = json.loads(out.read_text())
        stages[value] = data["stats"]["stages"]
        if value == "5":
            assert "stage goals           6" in stdout
            assert data["stats"]["intermediate_subgoals"] >= 5
            assert _run(["validate", str(out)], capsys)[0] == 0
    assert stages == {"5": 6, "inf": 1}


# ---------------------------------------------------------------- reorient plan: not found


def test_plan_not_found_exits_1_and_still_writes_the_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], failing_seed: int
) -> None:
    out = tmp_path / "plan.json"
    args = ["plan", "--max-candidates", "1", "--seed", str(failing_seed), "--out", str(out)]
    code, stdout, err = _run(args, capsys)
    assert code == 1, err
    assert "NOT FOUND" in stdout
    data = json.loads(out.read_text())
    assert data["success"] is False and data["stats"]["candidates"] == 1
    assert len(data["subgoals"]) == 1
    assert all(v == [] for v in data["trajectory"].values())


def test_plan_not_found_summary_names_the_goal_blockers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], failing_seed: int
) -> None:
    """What stopped the goal attempts (pairs, joints) is in the human summary, not only in
    the file and --json (issue 22): the most frequent cause, as the file counts them."""
    out = tmp_path / "plan.json"
    args = ["plan", "--max-candidates", "1", "--seed", str(failing_seed), "--out", str(out)]
    code, stdout, err = _run(args, capsys)
    assert code == 1, err
    blockers = json.loads(out.read_text())["stats"]["goal_blockers"]
    assert blockers  # the direct connection was tried at least
    lines = [line for line in stdout.splitlines() if line.startswith("  goal blocked by ")]
    assert len(lines) == 1, stdout
    top = max(blockers.values())
    first = min(cause for cause, n in blockers.items() if n == top)
    total = sum(blockers.values())
    assert lines[0].split(maxsplit=3)[3].startswith(f"{first} ({top} of {total} failed goal ")


def test_goal_blockers_lists_the_most_frequent_first() -> None:
    counts = {"collision: f0_link2 / object": 2, "joint range exceeded: f2_j3": 5,
              "contact lost": 2, "J_A near singular": 1}  # fmt: skip
    assert plan_command.goal_blockers(counts) == (
        "joint range exceeded: f2_j3 (5 of 10 failed goal attempts), "
        "collision: f0_link2 / object (2), contact lost (2), ... (4 causes in all)"
    )
    assert plan_command.goal_blockers({"contact lost": 1}) == (
        "contact lost (1 of 1 failed goal attempts)"
    )


def test_a_found_plan_names_no_blockers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], paper_plan: Plan
) -> None:
    assert "goal blocked by" not in plan_command.summary(paper_plan, tmp_path / "plan.json")


def test_plan_not_found_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], failing_seed: int
) -> None:
    out = tmp_path / "plan.json"
    args = ["plan", "--max-candidates", "1", "--seed", str(failing_seed), "--json"]
    code, stdout, err = _run([*args, "--out", str(out)], capsys)
    assert code == 1, err
    result = json.loads(stdout)
    assert result["success"] is False and result["stats"]["candidates"] == 1
    assert result["stats"]["connect_calls"] >= 2 and out.exists()


# ---------------------------------------------------------------- reorient plan: bad input


def _broken_xml(folder: Path) -> Path:
    path = folder / "broken.xml"
    path.write_text(PACKAGED_XML[: len(PACKAGED_XML) // 2])
    return path


def _no_free_body_xml(folder: Path) -> Path:
    path = folder / "nofree.xml"
    xml = re.sub(r"<keyframe>.*</keyframe>", "", PACKAGED_XML, flags=re.S)
    path.write_text(re.sub(r"<joint name=\"object_free\"[^>]*>", "", xml))
    return path


def _no_torque_limit_xml(folder: Path) -> Path:
    path = folder / "nolimit.xml"
    path.write_text(re.sub(r'(ctrlrange|forcerange)="[^"]*"', "", PACKAGED_XML))
    return path


def _not_xml(folder: Path) -> Path:
    path = folder / "hand.xml"
    path.write_text("this is not MJCF\n")
    return path


BAD_OPTIONS: list[tuple[str, list[str], tuple[str, ...]]] = [
    ("zero-axis", ["--goal-axis", "0", "0", "0"], ("axis",)),
    ("nan-axis", ["--goal-axis", "nan", "0", "1"], ("goal-axis",)),
    ("inf-axis", ["--goal-axis", "0", "inf", "1"], ("goal-axis",)),
    ("two-axis-numbers", ["--goal-axis", "0", "1"], ("goal-axis",)),
    ("angle-181", ["--goal-angle", "181"], ("goal-angle",)),
    ("angle-negative", ["--goal-angle", "-1"], ("goal-angle",)),
    ("angle-nan", ["--goal-angle", "nan"], ("goal-angle",)),
    ("phi-max-190", ["--phi-max", "190"], ("phi-max",)),
    ("r-max-negative", ["--r-max", "-0.01"], ("r-max",)),
    ("r-max-text", ["--r-max", "big"], ("r-max",)),
    ("max-candidates-0", ["--max-candidates", "0"], ("max-candidates",)),
    ("max-candidates-float", ["--max-candidates", "2.5"], ("max-candidates",)),
    ("segment-time-0", ["--segment-time", "0"], ("segment-time",)),
    ("sampler-unknown", ["--sampler", "uniform"], ("sampler",)),
    ("seed-negative", ["--seed", "-1"], ("seed",)),
    ("contacts-on-world", ["--contacts", "palm,f1_plate,f2_plate"], ("palm", "no joint moves")),
    ("contacts-unknown", ["--contacts", "thumb,f1_plate,f2_plate"], ("thumb", "f0_plate")),
    ("contacts-empty", ["--contacts", ","], ("contacts",)),
    ("object-unknown", ["--object", "cube"], ("cube", "object")),
    ("keyframe-unknown", ["--keyframe", "grasp"], ("grasp", "init")),
    ("torque-limit-negative", ["--torque-limit", "-1"], ("torque-limit",)),
    ("stage-angle-0", ["--stage-angle", "0"], ("stage-angle", "> 0 degrees or inf")),
    ("stage-angle-text", ["--stage-angle", "ten"], ("stage-angle",)),
    ("stage-angle-paper", ["--strategy", "paper", "--stage-angle", "5"],
     ("--stage-angle", "--strategy guided", "paper")),
]


@pytest.mark.parametrize(("argv", "words"), [(a, w) for _, a, w in BAD_OPTIONS],
                         ids=[n for n, _, _ in BAD_OPTIONS])  # fmt: skip
def test_bad_option_exits_2_with_one_line_and_no_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], words: tuple[str, ...]
) -> None:
    out = tmp_path / "plan.json"
    code, stdout, err = _run(["plan", *argv, "--out", str(out)], capsys)
    assert code == 2
    _assert_one_line_error(err, *words)
    assert list(tmp_path.iterdir()) == []


MODEL_FILES: list[tuple[str, Callable[[Path], Path], tuple[str, ...]]] = [
    ("missing", lambda d: d / "nope.xml", ("nope.xml", "not found")),
    ("directory", lambda d: d, ("not found",)),
    ("truncated", _broken_xml, ("broken.xml", "malformed")),
    ("not-mjcf", _not_xml, ("malformed",)),
    ("no-free-body", _no_free_body_xml, ("no body with a free joint",)),
    ("no-torque-limit", _no_torque_limit_xml, ("no torque limit", "f0_j1", "--torque-limit")),
]


@pytest.mark.parametrize(("make", "words"), [(m, w) for _, m, w in MODEL_FILES],
                         ids=[n for n, _, _ in MODEL_FILES])  # fmt: skip
def test_bad_model_file_exits_2_with_one_line_and_no_file(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    make: Callable[[Path], Path],
    words: tuple[str, ...],
) -> None:
    models = tmp_path / "models"
    models.mkdir()
    model = make(models)
    outdir = tmp_path / "out"
    outdir.mkdir()
    code, _, err = _run(["plan", "--model", str(model), "--out", str(outdir / "p.json")], capsys)
    assert code == 2
    _assert_one_line_error(err, *words)
    assert list(outdir.iterdir()) == []


def test_output_in_a_missing_folder_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "missing" / "plan.json"
    code, _, err = _run(["plan", "--out", str(out)], capsys)
    assert code == 2
    _assert_one_line_error(err, "does not exist")
    assert list(tmp_path.iterdir()) == []


def test_output_that_is_a_directory_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = _run(["plan", "--out", str(tmp_path)], capsys)
    assert code == 2
    _assert_one_line_error(err, "directory")
    assert list(tmp_path.iterdir()) == []


def test_bad_input_fails_before_planning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """A bad output path is reported at once, not after minutes of planning."""
    calls = _interrupt_connect_after(monkeypatch, 10**9)  # counts, never interrupts
    code, _, _ = _run(["plan", "--out", str(tmp_path / "missing" / "p.json")], capsys)
    assert code == 2 and calls == []


# ---------------------------------------------------------------- interrupted runs


def _interrupt_connect_after(monkeypatch: pytest.MonkeyPatch, n: int) -> list[int]:
    calls: list[int] = []
    real = subgoal_planner.connect

    def connect(*args: Any) -> Any:
        calls.append(1)
        if len(calls) > n:
            raise KeyboardInterrupt
        return real(*args)

    monkeypatch.setattr(subgoal_planner, "connect", connect)
    return calls


def _interrupt_progress_after(monkeypatch: pytest.MonkeyPatch, n: int) -> list[int]:
    calls: list[int] = []

    def update(self: Any, text: str, force: bool = False) -> None:
        calls.append(1)
        if len(calls) > n:
            raise KeyboardInterrupt

    monkeypatch.setattr(plan_command.ProgressLine, "update", update)
    return calls


@pytest.mark.parametrize("where", [_interrupt_connect_after, _interrupt_progress_after],
                         ids=["in-connect", "in-progress-callback"])  # fmt: skip
def test_interrupted_run_leaves_no_file(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    where: Callable[[pytest.MonkeyPatch, int], list[int]],
) -> None:
    calls = where(monkeypatch, 3)
    out = tmp_path / "plan.json"
    code, _, err = _run(["plan", "--seed", "0", "--out", str(out)], capsys)
    assert code == 130
    assert len(calls) == 4  # interrupted partway, on the 4th call
    assert err.strip() == "reorient plan: interrupted"  # one line, no traceback
    assert list(tmp_path.iterdir()) == []


def test_interrupted_run_keeps_the_previous_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "plan.json"
    out.write_text("previous\n")
    _interrupt_connect_after(monkeypatch, 5)
    code, _, _ = _run(["plan", "--seed", "0", "--out", str(out)], capsys)
    assert code == 130
    assert out.read_text() == "previous\n"
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]


def test_interrupt_while_writing_leaves_no_truncated_file(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    failing_seed: int,
) -> None:
    from reorient.plans import plan_file

    def dump(obj: Any, fp: Any, **kwargs: Any) -> None:
        fp.write(json.dumps(obj)[:500])
        fp.flush()
        raise KeyboardInterrupt

    monkeypatch.setattr(plan_file.json, "dump", dump)
    out = tmp_path / "plan.json"
    args = ["plan", "--max-candidates", "1", "--seed", str(failing_seed), "--out", str(out)]
    code, _, err = _run(args, capsys)
    assert code == 130, err
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- reorient validate


def test_validate_fixture_plan_prints_every_check(
    paper_plan_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    checks = validate_plan_file(read_plan(paper_plan_path))
    code, stdout, err = _run(["validate", str(paper_plan_path)], capsys)
    assert code == 0, stdout + err
    lines = stdout.strip().splitlines()
    assert len(lines) == len(checks) + 1
    for check, line in zip(checks, lines, strict=False):
        assert line.startswith("ok") and check.name in line and "worst" in line
    for topic in ("start pose", "goal pose", "tangency", "inside plate", "rolling",
                  "force balance", "friction cone", "inverse dynamics", "torque / limit",
                  "joint range", "collisions"):  # fmt: skip
        assert topic in stdout, topic
    assert lines[-1].endswith(f"VALID ({len(checks)}/{len(checks)} checks passed)")


def test_validate_json(paper_plan_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, stdout, _ = _run(["validate", str(paper_plan_path), "--json"], capsys)
    assert code == 0
    result = json.loads(stdout)
    assert result["valid"] is True and len(result["checks"]) >= 10
    assert all(c["passed"] and {"name", "worst", "limit", "unit"} <= set(c)
               for c in result["checks"])  # fmt: skip


def _middle_sample(data: dict[str, Any]) -> int:
    """A sample in the middle of segment 1 (not a segment's first or last sample)."""
    rows = np.flatnonzero(np.asarray(data["trajectory"]["segment"]) == 1)
    assert len(rows) >= 5
    return int(rows[len(rows) // 2])


def _change_joint_angle(data: dict[str, Any]) -> None:
    data["trajectory"]["q"][_middle_sample(data)][4] += 0.05


def _scale_force(data: dict[str, Any]) -> None:
    k = _middle_sample(data)
    f = data["trajectory"]["contact_forces"][k]
    f[1] = [1.5 * v for v in f[1]]


def _change_torque(data: dict[str, Any]) -> None:
    data["trajectory"]["torques"][_middle_sample(data)][2] += 0.05


def _change_joint_velocity(data: dict[str, Any]) -> None:
    data["trajectory"]["qd"][_middle_sample(data)][1] += 0.05


def _move_object(data: dict[str, Any]) -> None:
    data["trajectory"]["object_pos"][_middle_sample(data)][0] += 1e-3


def _drop(index: Callable[[dict[str, Any]], int]) -> Callable[[dict[str, Any]], None]:
    def change(data: dict[str, Any]) -> None:
        k = index(data)
        for values in data["trajectory"].values():
            del values[k]

    return change


TAMPERING: list[Any] = [
    pytest.param(_change_joint_angle, "plate tangency", id="joint-angle+0.05rad"),
    pytest.param(_scale_force, "object force balance", id="force*1.5"),
    pytest.param(_change_torque, "torques = MuJoCo inverse dynamics", id="torque+0.05"),
    pytest.param(_change_joint_velocity, "rolling", id="joint-velocity+0.05"),
    pytest.param(_move_object, "object follows eq. (13)", id="object-moved-1mm"),
    pytest.param(_drop(lambda d: 0), "start pose", id="first-frame-dropped"),
    pytest.param(_drop(lambda d: -1), "goal pose", id="last-frame-dropped"),
    pytest.param(
        _drop(_middle_sample), "sample times on the segment grid", id="middle-frame-dropped"
    ),
]


@pytest.mark.parametrize(("tamper", "check"), TAMPERING)
def test_validate_rejects_a_tampered_plan(
    paper_plan_path: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    tamper: Callable[[dict[str, Any]], None],
    check: str,
) -> None:
    data = json.loads(paper_plan_path.read_text())
    tamper(data)
    path = tmp_path / "tampered.json"
    path.write_text(json.dumps(data))
    code, stdout, err = _run(["validate", str(path)], capsys)
    assert code == 1, stdout + err
    failed = [line for line in stdout.splitlines() if line.startswith("FAIL")]
    assert failed, stdout
    assert any(check in line for line in failed), stdout
    assert "INVALID" in stdout.splitlines()[-1]


def test_changed_torque_fails_only_the_torque_check(
    paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = json.loads(paper_plan_path.read_text())
    _change_torque(data)
    path = tmp_path / "tampered.json"
    path.write_text(json.dumps(data))
    code, stdout, _ = _run(["validate", str(path), "--json"], capsys)
    assert code == 1
    failed = [c["name"] for c in json.loads(stdout)["checks"] if not c["passed"]]
    assert failed == ["torques = MuJoCo inverse dynamics"]


def _truncate(path: Path) -> None:
    text = path.read_text()
    path.write_text(text[: len(text) // 2])


def _set_version(path: Path) -> None:
    data = json.loads(path.read_text())
    data["version"] = 2
    path.write_text(json.dumps(data))


def _empty_trajectory(path: Path) -> None:
    data = json.loads(path.read_text())
    data["success"] = False
    data["trajectory"] = {k: [] for k in data["trajectory"]}
    data["subgoals"] = data["subgoals"][:1]
    path.write_text(json.dumps(data))


def _broken_model(path: Path) -> None:
    data = json.loads(path.read_text())
    data["model"]["xml"] = data["model"]["xml"][:200]
    path.write_text(json.dumps(data))


@pytest.mark.parametrize(
    ("spoil", "words"),
    [
        pytest.param(_truncate, ("JSON",), id="truncated"),
        pytest.param(_set_version, ("version",), id="version-2"),
        pytest.param(_empty_trajectory, ("unsuccessful",), id="unsuccessful"),
        pytest.param(_broken_model, ("model",), id="broken-model"),
        pytest.param(lambda p: p.unlink(), ("does not exist",), id="missing"),
    ],
)
def test_validate_bad_file_exits_2(
    paper_plan_path: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    spoil: Callable[[Path], None],
    words: tuple[str, ...],
) -> None:
    path = tmp_path / "plan.json"
    path.write_text(paper_plan_path.read_text())
    spoil(path)
    code, stdout, err = _run(["validate", str(path)], capsys)
    assert code == 2
    _assert_one_line_error(err, *words)
    assert stdout == ""


def test_validate_a_real_unsuccessful_plan_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], failing_seed: int
) -> None:
    out = tmp_path / "plan.json"
    code, _, _ = _run(["plan", "--max-candidates", "1", "--seed", str(failing_seed),
                       "--out", str(out)], capsys)  # fmt: skip
    assert code == 1
    code, _, err = _run(["validate", str(out)], capsys)
    assert code == 2
    _assert_one_line_error(err, "unsuccessful")


def _subgoal_without_R(data: dict[str, Any]) -> None:
    del data["subgoals"][1]["R"]


def _segment_time_text(data: dict[str, Any]) -> None:
    data["task"]["segment_time"] = "one second"


@pytest.mark.parametrize(
    "spoil",
    [
        pytest.param(_subgoal_without_R, id="subgoal-without-R"),
        pytest.param(_segment_time_text, id="segment-time-text"),
    ],
)
def test_validate_malformed_fields_exit_2_without_traceback(
    paper_plan_path: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    spoil: Callable[[dict[str, Any]], None],
) -> None:
    data = json.loads(paper_plan_path.read_text())
    spoil(data)
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(data))
    try:
        code, _, err = _run(["validate", str(path)], capsys)
    except Exception as exc:  # an uncaught exception is the console script's traceback
        pytest.fail(f"uncaught {exc.__class__.__name__}: {exc}")
    assert code == 2
    _assert_one_line_error(err)


# ---------------------------------------------------------------- reorient bench


def test_bench_prints_the_table_beside_the_paper_and_writes_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bench.json"
    argv = ["bench", "--trials", "2", "--jobs", "1", "--max-candidates", "120", "--json", str(out)]
    code, stdout, err = _run(argv, capsys)
    assert code == 0, err
    lines = stdout.splitlines()
    header = lines[0].split()
    assert header[:2] == ["paper", "paper"]  # the paper's column, then our "paper" scenario
    table = {line[:32].strip(): line[32:].split() for line in lines[2:] if line[:32].strip()}
    assert table["success rate"][:2] == ["95.0", "%"]
    assert table["mean wall time per plan"][:2] == ["41.5", "min"]
    assert table["mean candidates (found)"][0] == "111.4"
    assert table["mean intermediate subgoals"][0] == "4.5"
    assert table["direct connection feasible"][0] == "never"
    data = json.loads(out.read_text())
    assert data["paper"] == PAPER_RESULTS
    assert data["jobs"] == 1
    rows = data["trials"]
    assert [r["seed"] for r in rows] == [0, 1]
    assert all(r["candidates"] <= 120 for r in rows)
    summary = data["summaries"]["paper"]
    found = [r for r in rows if r["success"]]
    assert summary["trials"] == 2
    assert summary["success_rate"] == len(found) / 2
    assert table["success rate"][2:] == [f"{100 * summary['success_rate']:.1f}", "%"]
    assert all(r["valid"] is True for r in found)
    assert all(r["valid"] is None and r["intermediate_subgoals"] is None
               for r in rows if not r["success"])  # fmt: skip
    assert str(out) in stdout


def test_bench_bad_input_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(["bench", "--trials", "0"], capsys)
    assert code == 2
    _assert_one_line_error(err, "trials")
    code, _, err = _run(["bench", "--trials", "1", "--json", str(tmp_path / "no" / "b.json")],
                        capsys)  # fmt: skip
    assert code == 2
    _assert_one_line_error(err, "does not exist")
    assert list(tmp_path.iterdir()) == []
