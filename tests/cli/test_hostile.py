"""Named regression tests of issue 15: plan files, model files and output paths as hostile data.

One section per class of the issue. The contract for every case: one line on stderr,
exit code 2, no traceback, no partial output, no file read outside the plan and the paths
given on the command line. Everything runs on the real plan of the paper's task (the
``paper_plan_path`` fixture) and the real MuJoCo.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from cli_helpers import run_cli
from model_paths import ALLEGRO
from reorient import mujoco_log
from reorient.atomic_io import atomic_folder, atomic_open
from reorient.errors import ModelError, PlanFileError, ReorientError, Terminated
from reorient.plans.plan_file import read_plan
from reorient.plans.plan_schema import (
    check_embedded_mjcf,
    check_model_values,
    compile_embedded_model,
)

PACKAGED_XML = resources.files("reorient").joinpath("assets", "hand.xml").read_text()
REORIENT = [sys.executable, "-m", "reorient.cli"]


def _one_line(err: str, *words: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err, err
    for word in words:
        assert word in lines[0], (word, err)
    return lines[0]


@pytest.fixture
def data(paper_plan_path: Path) -> dict[str, Any]:
    """A fresh copy of the real plan's JSON."""
    return json.loads(paper_plan_path.read_text())  # type: ignore[no-any-return]


def _write(tmp_path: Path, data: Any, name: str = "plan.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data))
    return path


def _validate_exit_2(
    tmp_path: Path, data: Any, capsys: pytest.CaptureFixture[str], *words: str
) -> str:
    path = _write(tmp_path, data)
    code, out, err = run_cli(["validate", str(path)], capsys)
    assert code == 2, out + err
    assert out == ""
    return _one_line(err, *words)


# ============================================================ 1. files outside the plan
def _with_xml(data: dict[str, Any], snippet: str, where: str = "<worldbody>") -> dict[str, Any]:
    data["model"]["xml"] = data["model"]["xml"].replace(where, snippet + where, 1)
    return data


@pytest.mark.parametrize(
    ("snippet", "words"),
    [
        pytest.param('<include file="/etc/hostname"/>', ("<include>",), id="include-absolute"),
        pytest.param('<include file="../../x.xml"/>', ("<include>",), id="include-parent"),
        pytest.param('<include file="x.xml"/>', ("<include>",), id="include-relative"),
        pytest.param('<asset><mesh name="m" file="/tmp/m.stl"/></asset>', ("bare",),
                     id="mesh-absolute"),
        pytest.param('<asset><mesh name="m" file="../m.stl"/></asset>', ("bare",),
                     id="mesh-parent"),
        pytest.param('<asset><mesh name="m" file="sub/m.stl"/></asset>', ("bare",),
                     id="mesh-in-folder"),
        pytest.param('<asset><mesh name="m" file="m.stl"/></asset>', ("model.assets",),
                     id="mesh-not-in-assets"),
        pytest.param('<asset><texture name="t" type="cube" fileup="/etc/t.png"/></asset>',
                     ("bare",), id="texture-fileup-absolute"),
        pytest.param('<compiler meshdir="/"/>', ("meshdir",), id="meshdir-absolute"),
        pytest.param('<compiler meshdir="meshes"/>', ("meshdir",), id="meshdir-relative"),
        pytest.param('<compiler assetdir="/tmp"/>', ("assetdir",), id="assetdir"),
    ],
)
def test_embedded_model_cannot_name_files_outside_the_plan(
    data: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    snippet: str, words: tuple[str, ...],
) -> None:  # fmt: skip
    line = _validate_exit_2(tmp_path, _with_xml(data, snippet), capsys, "model.xml", *words)
    assert "VALID" not in line


def test_existing_and_missing_include_give_the_same_error(
    data: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The error must not reveal whether a file exists."""
    real = tmp_path / "real.xml"
    real.write_text("<mujocoinclude/>")
    lines = []
    for target in (real, tmp_path / "missing.xml"):
        copy = json.loads(json.dumps(data))
        line = _validate_exit_2(
            tmp_path, _with_xml(copy, f'<include file="{target}"/>'), capsys, "<include>"
        )
        lines.append(line)
    assert lines[0] == lines[1]


@pytest.mark.parametrize(
    "prefix",
    [
        pytest.param('<!DOCTYPE m [<!ENTITY x SYSTEM "file:///etc/passwd">]>',
                     id="external-entity"),
        pytest.param('<!DOCTYPE m [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;">]>',
                     id="entity-expansion"),
    ],
)
def test_embedded_model_has_no_dtd(
    data: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str], prefix: str
) -> None:
    data["model"]["xml"] = prefix + data["model"]["xml"]
    _validate_exit_2(tmp_path, data, capsys, "DOCTYPE")


def test_embedded_model_depth_is_bounded(data: dict[str, Any], tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    deep = "<body>" * 200 + "</body>" * 200
    _validate_exit_2(tmp_path, _with_xml(data, f"<worldbody>{deep}</worldbody>"), capsys,
                     "deep")  # fmt: skip


def test_assets_are_compiled_from_memory_never_from_the_current_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A mesh named in model.assets compiles from those bytes, even with a decoy beside it."""
    tetrahedron = (b"v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\n"
                   b"f 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    xml = PACKAGED_XML.replace(
        "<worldbody>",
        '<asset><mesh name="tet" file="tet.obj"/></asset><worldbody>'
        '<geom name="decoration" type="mesh" mesh="tet" pos="1 1 1" contype="0" conaffinity="0"/>',
        1,
    )
    monkeypatch.chdir(tmp_path)
    (tmp_path / "tet.obj").write_text("this is not a mesh")  # MuJoCo would fail on this one
    hand = compile_embedded_model(xml, {"tet.obj": tetrahedron}, "test")
    mesh = mujoco.mj_name2id(hand.model, mujoco.mjtObj.mjOBJ_MESH, "tet")
    assert hand.model.mesh_vertnum[mesh] == 4
    with pytest.raises(ModelError, match="model.assets"):
        check_embedded_mjcf(xml, {})


def test_the_packaged_model_is_self_contained() -> None:
    check_embedded_mjcf(PACKAGED_XML, {})




@pytest.mark.skipif(not (ALLEGRO / "scene_right.xml").is_file(), reason="no Allegro model here")
def test_a_rewritten_mesh_model_passes_the_check_and_compiles_from_memory() -> None:
    """Menagerie's Allegro hand (meshes, meshdir, includes) as model_io embeds it."""
    from reorient.model.model_io import load_mjcf

    source = load_mjcf(ALLEGRO / "scene_right.xml")
    assert source.assets
    check_embedded_mjcf(source.xml, source.assets)
    check_model_values(mujoco.MjModel.from_xml_string(source.xml, dict(source.assets)), "allegro")
    with pytest.raises(ModelError, match="model.assets"):
        check_embedded_mjcf(source.xml, {})


@pytest.mark.parametrize(
    ("field", "value"),
    [
        pytest.param("object_body", "f0_link1", id="object-body-another-body"),
        pytest.param("object_body", "no_such_body", id="object-body-missing"),
        pytest.param("object_geom", "f0_plate", id="object-geom-another-geom"),
        pytest.param("contact_geoms", ["f0_plate", "f1_plate", "f0_link1"], id="contact-geoms"),
        pytest.param("contact_geoms", ["f2_plate", "f1_plate", "f0_plate"], id="contact-order"),
        pytest.param("hand_joints", ["f0_j1"] * 9, id="joints-repeated"),
    ],
)
def test_model_names_must_be_the_embedded_models(
    data: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    field: str, value: Any,
) -> None:  # fmt: skip
    """Rejected by the model's description or by the reader's cross-check (exit 2 either way),
    with a message that names a model field or the bad name (the contact geoms choose the
    fingers, so a changed list shows as joints that are not the model's)."""
    data["model"][field] = value
    line = _validate_exit_2(tmp_path, data, capsys, "model")
    names = [value] if isinstance(value, str) else value
    assert "model." in line or any(f"'{n}'" in line for n in names), line


# ============================================================ 2. output paths
def _sample_to(out: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    return run_cli(["sample", "axes", "--n", "5", "--out", out], capsys)


def test_fifo_is_never_replaced(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    code, _, err = _sample_to(str(fifo), capsys)
    assert code == 2
    _one_line(err, "FIFO")
    assert fifo.is_fifo()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo"]


def test_character_device_is_never_replaced(capsys: pytest.CaptureFixture[str]) -> None:
    before = os.stat("/dev/null")
    code, _, err = _sample_to("/dev/null", capsys)
    assert code == 2
    _one_line(err, "character device")
    after = os.stat("/dev/null")
    assert (after.st_ino, after.st_mode) == (before.st_ino, before.st_mode)


def test_plan_to_a_fifo_fails_before_planning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    code, out, err = run_cli(["plan", "--out", str(fifo)], capsys)
    assert code == 2 and out == ""
    _one_line(err, "FIFO")


def test_symlink_target_is_written_and_the_link_kept(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "real" / "points.npy"
    target.parent.mkdir()
    target.write_bytes(b"old")
    link = tmp_path / "link.npy"
    link.symlink_to(target)
    code, _, err = _sample_to(str(link), capsys)
    assert code == 0, err
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert np.load(target).shape == (5, 3)
    assert sorted(p.name for p in target.parent.iterdir()) == ["points.npy"]  # no temp left


def test_symlink_to_a_device_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    link = tmp_path / "null.npy"
    link.symlink_to("/dev/null")
    code, _, err = _sample_to(str(link), capsys)
    assert code == 2
    _one_line(err, "character device")
    assert link.is_symlink()


@pytest.mark.parametrize(
    "out",
    [
        pytest.param("a" * 300 + ".npy", id="name-too-long"),
        pytest.param("/".join(["d"] * 3000), id="path-too-long"),
        pytest.param("/proc/self/status", id="proc-file"),
        pytest.param("/proc/self/new.npy", id="proc-new-file"),
        pytest.param("/proc/no/such/x.npy", id="proc-missing"),
        pytest.param("/sys/kernel/x.npy", id="sys"),
    ],
)
def test_odd_output_paths_give_one_line(
    out: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    code, _, err = _sample_to(out, capsys)
    assert code == 2
    _one_line(err, "cannot write")
    assert list(tmp_path.iterdir()) == []


def test_atomic_open_keeps_no_temp_file_on_an_os_error(tmp_path: Path) -> None:
    target = tmp_path / "x.json"
    with pytest.raises(ReorientError, match="No space"), atomic_open(target) as handle:
        handle.write("partial")
        raise OSError(28, "No space left on device")
    assert list(tmp_path.iterdir()) == []


# ============================================================ 3. numbers at the extremes
@pytest.mark.parametrize(
    ("argv", "option"),
    [
        pytest.param(["plan", "--r-max", "1e308"], "--r-max", id="plan-r-max-huge"),
        pytest.param(["plan", "--segment-time", "1e300"], "--segment-time", id="plan-dT-huge"),
        pytest.param(["plan", "--segment-time", "1e-9"], "--segment-time", id="plan-dT-tiny"),
        pytest.param(["plan", "--max-candidates", "1" + "0" * 40], "--max-candidates",
                     id="plan-candidates-huge"),
        pytest.param(["plan", "--goal-axis", "1e300", "0", "0"], "--goal-axis", id="axis-huge"),
        pytest.param(["plan", "--seed", "9" * 5000], "--seed", id="seed-5000-digits"),
        pytest.param(["sample", "axes", "--n", "1000000000000"], "--n", id="sample-n-huge"),
        pytest.param(["sample", "rotations", "--phi-max", "nan"], "--phi-max", id="phi-nan"),
        pytest.param(["bench", "--trials", "100000000"], "--trials", id="bench-trials"),
        pytest.param(["bench", "--jobs", "100000"], "--jobs", id="bench-jobs"),
    ],
)
def test_cli_numbers_out_of_bounds_exit_2_before_work(
    argv: list[str], option: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code, stdout, err = run_cli([*argv, "--out", str(out)] if argv[0] != "bench" else argv,
                                capsys)  # fmt: skip
    assert code == 2 and stdout == ""
    _one_line(err, option)
    assert list(tmp_path.iterdir()) == []


def test_simulate_hold_time_is_bounded(
    paper_plan_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run_cli(["simulate", str(paper_plan_path), "--hold-time", "1e6"], capsys)
    assert code == 2
    _one_line(err, "--hold-time")


def test_every_bound_is_stated_in_help(capsys: pytest.CaptureFixture[str]) -> None:
    for argv, words in (
        (["plan", "--help"], ("[0.05, 2] s", "[0, 0.1] m", "[1, 1e6]")),
        (["simulate", "--help"], ("[0, 60] s", "300 s")),
        (["sample", "rotations", "--help"], ("[1, 1e6]",)),
    ):
        code, out, _ = run_cli(argv, capsys)
        assert code == 0
        text = " ".join(out.split())
        for word in words:
            assert word in text, (argv, word)


def test_accepted_extremes_work_end_to_end(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The largest r_max and the shortest segment: plan, then validate and report the file."""
    out = tmp_path / "plan.json"
    code, _, err = run_cli(["plan", "--r-max", "0.1", "--segment-time", "0.05", "--phi-max",
                            "180", "--max-candidates", "3", "--out", str(out)], capsys)  # fmt: skip
    assert code in (0, 1), err
    read_plan(out)  # the reader accepts what the planner wrote
    code, _, err = run_cli(["validate", str(out)], capsys)
    assert code in (0, 1, 2) and "Traceback" not in err
    if code == 2:
        _one_line(err, "unsuccessful")
    code, _, err = run_cli(["report", str(out), "--out", str(tmp_path / "rep"), "--no-simulate"],
                           capsys)  # fmt: skip
    assert code == 0, err


@pytest.mark.parametrize(
    ("change", "words"),
    [
        pytest.param(lambda d: d["task"].update(segment_time=1e300), ("task.segment_time",),
                     id="segment-time-1e300"),
        pytest.param(lambda d: d["trajectory"]["q"][3].__setitem__(0, 1e300),
                     ("trajectory.q[3][0]",), id="q-1e300"),
        pytest.param(lambda d: d["trajectory"]["t"].__setitem__(2, 1e300), ("trajectory.t",),
                     id="t-1e300"),
        pytest.param(lambda d: d["trajectory"]["torques"][1].__setitem__(0, float("nan")),
                     ("trajectory.torques[1][0]",), id="torque-nan"),
        pytest.param(lambda d: d["task"].update(r_max=float("inf")), ("task.r_max",),
                     id="r-max-inf"),
        pytest.param(lambda d: d["task"].update(phi_max_deg=float("nan")), ("task.phi_max_deg",),
                     id="phi-max-nan"),
    ],
)
def test_plan_numbers_at_the_extremes_exit_2(
    data: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    change: Callable[[dict[str, Any]], None], words: tuple[str, ...],
) -> None:  # fmt: skip
    change(data)
    for command in ("validate", "simulate", "report"):
        path = _write(tmp_path, data)
        argv = [command, str(path)] + (["--out", str(tmp_path / "r")] if command == "report"
                                       else [])  # fmt: skip
        code, _, err = run_cli(argv, capsys)
        assert code == 2, (command, err)
        _one_line(err, *words)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]


# ============================================================ 4. malformed structure
def _deep(depth: int) -> Any:
    value: Any = 0
    for _ in range(depth):
        value = [value]
    return value


MALFORMED: list[Any] = [
    pytest.param(lambda d: d["stats"].update(failures=_deep(50)), "stats.failures",
                 id="nested-failures"),
    pytest.param(lambda d: d["task"].update(seed=10**4000), "digits", id="int-4000-digits"),
    pytest.param(lambda d: d["trajectory"].update(t=[0.5] * len(d["trajectory"]["t"])),
                 "trajectory.t[1]", id="constant-times"),
    pytest.param(lambda d: d["trajectory"].update(t=d["trajectory"]["t"][::-1]),
                 "trajectory.t[1]", id="reversed-times"),
    pytest.param(lambda d: d["trajectory"].update({k: [] for k in d["trajectory"]}),
                 "trajectory.t", id="success-with-empty-trajectory"),
    pytest.param(lambda d: d["stats"].update(candidates="many"), "stats.candidates",
                 id="stats-text"),
    pytest.param(lambda d: d["stats"].update(failures={"x": [1]}), "stats.failures",
                 id="stats-failure-count-list"),
    pytest.param(lambda d: d["stats"].update(tree_nodes=1), "stats.tree_nodes",
                 id="stats-tree-nodes-inconsistent"),
    pytest.param(lambda d: d["stats"].update(stages=0), "stats.stages", id="stats-no-stage"),
    pytest.param(lambda d: d["stats"].update(stages="six"), "stats.stages", id="stats-stages-text"),
    pytest.param(lambda d: d["trajectory"]["segment"].__setitem__(3, 0.5),
                 "trajectory.segment[3]", id="segment-fraction"),
    pytest.param(lambda d: d["trajectory"]["segment"].__setitem__(3, 10**12),
                 "trajectory.segment[3]", id="segment-huge"),
    pytest.param(lambda d: d["trajectory"]["segment"].__setitem__(3, True),
                 "trajectory.segment[3]", id="segment-boolean"),
    pytest.param(lambda d: d["trajectory"]["segment"].__setitem__(-1, 99),
                 "trajectory.segment", id="segment-jump"),
    pytest.param(lambda d: d.update(version=True), "version", id="version-true"),
    pytest.param(lambda d: d.update(version=1.0), "version", id="version-float"),
    pytest.param(lambda d: d["task"].update(r_max=True), "task.r_max", id="r-max-boolean"),
    pytest.param(lambda d: d["trajectory"]["object_quat"].__setitem__(2, [10.0, 0, 0, 0]),
                 "trajectory.object_quat[2]", id="quaternion-norm-10"),
    pytest.param(lambda d: d["trajectory"]["object_quat"].__setitem__(2, [0.5, 0.5, 0.5, 0.4]),
                 "unit quaternion", id="quaternion-norm-0.95"),
    pytest.param(lambda d: d["task"].update(R_goal=[[2, 0, 0], [0, 1, 0], [0, 0, 1]]),
                 "task.R_goal", id="R-goal-not-a-rotation"),
    pytest.param(lambda d: d["subgoals"][1].update(R=[[1, 0, 0], [0, 1, 0], [0, 0, -1]]),
                 "subgoals[1].R", id="subgoal-reflection"),
    pytest.param(lambda d: d["tree"][1].update(parent=99999), "tree[1].parent",
                 id="parent-out-of-range"),
    pytest.param(lambda d: d["tree"][0].update(parent=0), "tree[0].parent", id="root-parent"),
    pytest.param(lambda d: d["tree"][2].update(parent=2), "tree[2].parent", id="parent-self"),
    pytest.param(lambda d: d["subgoals"][1].update(q=[0.0] * 8), "subgoals[1]",
                 id="subgoal-q-short"),
    pytest.param(lambda d: d["trajectory"]["q"].__setitem__(0, "q"), "trajectory.q",
                 id="q-row-text"),
    pytest.param(lambda d: d["trajectory"]["torques"].__setitem__(0, [[0.0] * 9]),
                 "trajectory.torques", id="torques-extra-nesting"),
    pytest.param(lambda d: d["task"].update(sampler=["paper"]), "task.sampler",
                 id="sampler-list"),
    pytest.param(lambda d: d.update(success=None), "success", id="success-null"),
    pytest.param(lambda d: d["model"].update(xml=7), "model.xml", id="xml-number"),
    pytest.param(lambda d: d["model"].update(hand_joints="f0_j1"), "model.hand_joints",
                 id="joints-string"),
]


@pytest.mark.parametrize(("change", "field"), MALFORMED)
def test_malformed_structure_names_the_field(
    data: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    change: Callable[[dict[str, Any]], None], field: str,
) -> None:  # fmt: skip
    change(data)
    line = _validate_exit_2(tmp_path, data, capsys, field)
    assert "plan file" in line or "not a reorient-plan" in line


def test_deeply_nested_json_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "deep.json"
    path.write_text('{"format": "reorient-plan", "version": 1, "model": ' + "[" * 100_000
                    + "]" * 100_000 + "}")  # fmt: skip
    code, _, err = run_cli(["validate", str(path)], capsys)
    assert code == 2
    _one_line(err, "nesting")


@pytest.mark.parametrize("special", ["fifo", "dev-zero"])
def test_plan_file_that_is_not_a_regular_file_is_never_read(
    special: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "fifo"
    if special == "fifo":
        os.mkfifo(path)  # reading it would block forever
    else:
        path = Path("/dev/zero")  # reading it would never end
    with pytest.raises(PlanFileError, match="not a regular file"):
        read_plan(path)


def test_wall_time_may_be_null(data: dict[str, Any], tmp_path: Path) -> None:
    data["stats"]["wall_time_s"] = None
    read_plan(_write(tmp_path, data))


# ============================================================ 5. partial output
def _report(plan: Path, out: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    return run_cli(["report", str(plan), "--out", str(out), "--no-simulate"], capsys)


@pytest.mark.parametrize("exc", [KeyboardInterrupt(), Terminated(15), RuntimeError("disk")])
def test_report_failing_midway_leaves_no_folder(
    paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch, exc: BaseException,
) -> None:  # fmt: skip
    """An error or interrupt after some PNGs were written: the new folder does not appear."""
    from reorient.media import report

    real = report._save_figure
    calls = []

    def fail_on_third(fig: Any, path: Path) -> Any:
        calls.append(path)
        if len(calls) == 3:
            raise exc
        return real(fig, path)

    monkeypatch.setattr(report, "_save_figure", fail_on_third)
    out = tmp_path / "deeper" / "report"
    if isinstance(exc, RuntimeError):
        with pytest.raises(RuntimeError):
            _report(paper_plan_path, out, capsys)
    else:
        code, _, err = _report(paper_plan_path, out, capsys)
        assert code == (130 if isinstance(exc, KeyboardInterrupt) else 143)
        _one_line(err)
    assert len(calls) == 3
    assert list(tmp_path.iterdir()) == []  # neither the folder, its temp nor the parent


def test_report_into_an_existing_folder_keeps_other_files_and_is_all_or_nothing(
    paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    from reorient.media import report

    out = tmp_path / "report"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "index.html").write_text("old page")
    real = report._save_figure
    monkeypatch.setattr(report, "_save_figure", lambda fig, path: (_ for _ in ()).throw(
        KeyboardInterrupt()) if path.name == "torques.png" else real(fig, path))  # fmt: skip
    code, _, _ = _report(paper_plan_path, out, capsys)
    assert code == 130
    assert sorted(p.name for p in out.iterdir()) == ["index.html", "notes.txt"]
    assert (out / "index.html").read_text() == "old page"
    monkeypatch.setattr(report, "_save_figure", real)
    code, _, err = _report(paper_plan_path, out, capsys)
    assert code == 0, err
    names = {p.name for p in out.iterdir()}
    assert {"notes.txt", "index.html", "torques.png"} <= names
    assert not any(n.startswith(".") for n in names)
    assert (out / "notes.txt").read_text() == "mine"


def test_report_output_that_is_a_file_or_fifo_exits_2(
    paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for name, make in (("file", lambda p: p.write_text("x")), ("fifo", os.mkfifo)):
        target = tmp_path / name
        make(target)
        code, _, err = _report(paper_plan_path, target, capsys)
        assert code == 2
        _one_line(err, "output folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fifo", "file"]


def test_atomic_folder_removes_created_parents_on_failure(tmp_path: Path) -> None:
    with pytest.raises(KeyboardInterrupt), atomic_folder(tmp_path / "a" / "b" / "c") as folder:
        (folder / "x.png").write_bytes(b"png")
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    with atomic_folder(tmp_path / "a" / "b" / "c") as folder:
        (folder / "x.png").write_bytes(b"png")
    assert (tmp_path / "a" / "b" / "c" / "x.png").read_bytes() == b"png"
    assert [p.name for p in (tmp_path / "a" / "b").iterdir()] == ["c"]


# ============================================================ 6. interrupts
def _caught_signals(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return int(line.split()[1], 16)
    return 0


def _default_sigint() -> None:
    """In the child before exec: SIGINT back to its default, so that Python installs its
    KeyboardInterrupt handler even when the tests run in a background job (whose shell
    ignores SIGINT, which children inherit)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start_and_wait_for_handlers(argv: list[str], cwd: Path) -> subprocess.Popen[str]:
    """Start the CLI and wait until its main() has installed its SIGTERM handler."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([*REORIENT, *argv], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env,
                            preexec_fn=_default_sigint)  # fmt: skip
    bit = 1 << (signal.SIGTERM - 1)
    while proc.poll() is None and not _caught_signals(proc.pid) & bit:
        time.sleep(0.002)
    return proc


@pytest.mark.parametrize(
    ("sig", "code", "word"),
    [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")],
)
@pytest.mark.parametrize("delay", [0.0, 0.2])
def test_signal_during_imports_or_work_gives_one_line(
    paper_plan_path: Path, tmp_path: Path, sig: int, code: int, word: str, delay: float
) -> None:
    """From the moment main() runs (delay 0: during the imports of numpy and MuJoCo)."""
    proc = _start_and_wait_for_handlers(["validate", str(paper_plan_path)], tmp_path)
    time.sleep(delay)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    if proc.returncode in (0, 1):  # finished before the signal arrived
        return
    assert proc.returncode == code, err
    _one_line(err, word)


def test_console_script_starts_at_the_launcher() -> None:
    """``reorient`` runs ``_reorient_entry.main``: its handlers come before the package."""
    from importlib.metadata import entry_points

    (script,) = [e for e in entry_points(group="console_scripts") if e.name == "reorient"]
    assert script.value == "_reorient_entry:main"


@pytest.mark.parametrize(
    ("sig", "code", "word"),
    [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")],
)
def test_signal_before_the_package_is_imported_gives_one_line(
    tmp_path: Path, sig: int, code: int, word: str
) -> None:
    """The signal arrives after the launcher's first lines, before ``import reorient``
    (which the console script would do next): one line, the conventional code."""
    source = (f"import os, _reorient_entry; os.kill(os.getpid(), {int(sig)}); "
              "import time; time.sleep(5); import reorient.cli")  # fmt: skip
    proc = subprocess.run([sys.executable, "-c", source], cwd=tmp_path, capture_output=True,
                          text=True, timeout=60, preexec_fn=_default_sigint)  # fmt: skip
    assert proc.returncode == code, proc.stderr
    _one_line(proc.stderr, word)
    assert list(tmp_path.iterdir()) == []


def test_launcher_keeps_an_ignored_sigint_and_the_library_installs_nothing() -> None:
    """A background job's ignored SIGINT stays ignored; ``import reorient`` (a library
    user) leaves Python's own handlers alone."""
    ignored = subprocess.run(
        [sys.executable, "-c",
         "import signal, _reorient_entry; "
         "print(signal.getsignal(signal.SIGINT) is signal.SIG_IGN)"],
        capture_output=True, text=True, timeout=60,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )  # fmt: skip
    assert ignored.stdout.strip() == "True", ignored.stderr
    library = subprocess.run(
        [sys.executable, "-c",
         "import signal, reorient, reorient.cli; "
         "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler, "
         "signal.getsignal(signal.SIGTERM) is signal.SIG_DFL)"],
        capture_output=True, text=True, timeout=60, preexec_fn=_default_sigint,
    )  # fmt: skip
    assert library.stdout.split() == ["True", "True"], library.stderr


def test_spawned_workers_of_the_console_script_stop_silently(tmp_path: Path) -> None:
    """Worker processes import the console script as ``__mp_main__`` (multiprocessing's
    spawn): the launcher's one-line handlers must not be theirs, or every worker the parent
    stops at the end prints "reorient: terminated"."""
    script = Path(sys.executable).parent / "reorient"
    if not script.is_file():
        pytest.skip(f"no console script at {script}")
    proc = subprocess.run([str(script), "sample", "rotations", "--n", "4", "--out",
                           str(tmp_path / "r.npy")], capture_output=True, text=True,
                          timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    proc = subprocess.run([str(script), "reach", "--axes", "2", "--seeds", "1", "--angles", "15",
                           "--jobs", "2"], capture_output=True, text=True, timeout=600,
                          cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "terminated" not in proc.stderr, proc.stderr


def test_sigterm_during_report_leaves_no_folder(paper_plan_path: Path, tmp_path: Path) -> None:
    out = tmp_path / "report"
    proc = _start_and_wait_for_handlers(["report", str(paper_plan_path), "--out", str(out),
                                         "--no-simulate"], tmp_path)  # fmt: skip
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline:  # until the first PNG exists
        if any(p.suffix == ".png" for d in tmp_path.glob(".report*") for p in d.iterdir()):
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    if proc.returncode == 0:
        pytest.skip("the report was finished before SIGTERM arrived")
    assert proc.returncode == 143, err
    _one_line(err, "terminated")
    assert list(tmp_path.iterdir()) == []


def test_closed_stdout_is_quiet(paper_plan_path: Path, tmp_path: Path) -> None:
    """``reorient validate plan.json | head -1``: no BrokenPipeError traceback."""
    proc = subprocess.Popen([*REORIENT, "validate", str(paper_plan_path)], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=120)
    assert "Traceback" not in err, err


# ============================================================ 7. MuJoCo's own log
def _nan_gravity(data: dict[str, Any]) -> dict[str, Any]:
    xml = data["model"]["xml"]
    assert 'gravity="0 0 -9.81"' in xml
    data["model"]["xml"] = xml.replace('gravity="0 0 -9.81"', 'gravity="nan 0 0"')
    return data


@pytest.mark.parametrize("command", ["validate", "simulate"])
def test_nan_gravity_gives_one_line_and_no_log_file(
    data: dict[str, Any], tmp_path: Path, command: str
) -> None:
    path = _write(tmp_path, _nan_gravity(data))
    proc = subprocess.run([*REORIENT, command, str(path)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    _one_line(proc.stderr, "gravity")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]  # no MUJOCO_LOG.TXT


@pytest.mark.parametrize("command", ["plan", "grasp"])
def test_model_file_with_nan_gravity_is_refused_by_plan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
    command: str,
) -> None:
    """``grasp`` too (found by benchmarks/hostile_corpus.py: it synthesized a "grasp"
    against NaN gravity and wrote it)."""
    monkeypatch.chdir(tmp_path)
    model = tmp_path / "hand.xml"
    model.write_text(PACKAGED_XML.replace('gravity="0 0 -9.81"', 'gravity="0 0 nan"'))
    code, _, err = run_cli([command, "--model", str(model), "--out", "p.json"], capsys)
    assert code == 2
    _one_line(err, "gravity")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hand.xml"]


def test_mujoco_warnings_are_counted_not_logged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    """Real MuJoCo warnings (a NaN gravity warns at every step) become one summary line."""
    monkeypatch.chdir(tmp_path)
    model = mujoco.MjModel.from_xml_string(PACKAGED_XML)
    model.opt.gravity[:] = np.nan
    data = mujoco.MjData(model)
    mujoco_log.install()
    try:
        mujoco_log.take()
        for _ in range(20):
            mujoco.mj_step(model, data)
        line = mujoco_log.summary()
    finally:
        mujoco_log.uninstall()
    assert line is not None and "MuJoCo warned" in line and "warnings)" in line
    assert "\n" not in line
    assert mujoco_log.summary() is None
    assert list(tmp_path.iterdir()) == []
    assert capfd.readouterr().err == ""


# ============================================================ determinism of plan files
def test_no_timing_makes_plan_files_identical_byte_for_byte(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    files = []
    for name in ("a.json", "b.json"):
        out = tmp_path / name
        code, _, err = run_cli(["plan", "--seed", "2", "--no-timing", "--out", str(out)], capsys)
        assert code == 0, err
        files.append(out.read_bytes())
    assert files[0] == files[1]
    assert json.loads(files[0])["stats"]["wall_time_s"] is None
    code, _, err = run_cli(["validate", str(tmp_path / "a.json")], capsys)
    assert code == 0, err
    code, _, err = run_cli(["report", str(tmp_path / "a.json"), "--out", str(tmp_path / "r"),
                            "--no-simulate"], capsys)  # fmt: skip
    assert code == 0, err


def test_with_timing_files_differ_only_in_wall_time(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    texts = []
    for name in ("a.json", "b.json"):
        out = tmp_path / name
        code, _, err = run_cli(["plan", "--seed", "2", "--out", str(out)], capsys)
        assert code == 0, err
        data = json.loads(out.read_text())
        assert isinstance(data["stats"].pop("wall_time_s"), float)
        texts.append(json.dumps(data))
    assert texts[0] == texts[1]


@pytest.mark.parametrize("segment_time", ["0.3", "0.5", "2"])
def test_every_accepted_segment_time_gives_a_plan_validate_accepts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], segment_time: str
) -> None:
    """A value the tool accepts works end to end (the sample grid is recorded, not guessed)."""
    out = tmp_path / "plan.json"
    code, _, err = run_cli(
        ["plan", "--strategy", "paper", "--segment-time", segment_time, "--out", str(out)], capsys
    )
    assert code == 0, err
    code, stdout, err = run_cli(["validate", str(out)], capsys)
    assert code == 0, stdout + err


def test_a_segment_time_beyond_the_bound_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["plan", "--segment-time", "3", "--out", str(tmp_path / "p.json")]
    code, _, err = run_cli(argv, capsys)
    assert code == 2 and err.count("\n") == 1 and "[0.05, 2] s" in err
    assert list(tmp_path.iterdir()) == []
