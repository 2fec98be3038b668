"""``reorient sweep``: the spec, its grid, bad input, and a killed sweep resumed."""

from __future__ import annotations

import json
import math
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import run_cli
from reorient.errors import ReorientError
from reorient.model.hand_model import HandModel
from reorient.search.subgoal_planner import PlannerParameters, generate_subgoal, paper_task
from reorient.studies.bench import Scenario, TrialTask
from reorient.studies.sweep import (
    COUNT_COLUMNS,
    GRID_KEYS,
    SweepTask,
    expand,
    load_models,
    load_spec,
    parse_spec,
)

SMALL = """\
name = "small"
seeds = 2
[grid]
r_max = [0.01, 0.03]
sampler = ["paper", "haar"]
max_candidates = 120
"""


def _write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_expand_is_the_grids_product_with_seeds_innermost(tmp_path: Path) -> None:
    spec = load_spec(_write(tmp_path, SMALL))
    assert spec.varied() == ["r_max", "sampler"]
    points = expand(spec)
    assert len(points) == 2 * 2 * 2
    assert [(p.r_max, p.sampler, p.seed) for p in points[:4]] == [
        (0.01, "paper", 0), (0.01, "paper", 1), (0.01, "haar", 0), (0.01, "haar", 1),
    ]  # fmt: skip
    # the other parameters are the paper's
    p = points[0]
    assert (p.model, p.phi_max_deg, p.goal_angle_deg, p.strategy) == ("paper", 30.0, 30.0, "paper")
    assert p.goal_axis == pytest.approx((-0.5, 0.5, math.sqrt(0.5)))
    assert p.max_candidates == 120
    assert len({repr(p) for p in points}) == len(points)  # distinct keys for resume


def test_seeds_as_a_list_and_one_axis_as_a_vector() -> None:
    spec = parse_spec({"seeds": [4, 9], "grid": {"goal_axis": [1, 0, 0], "goal_angle_deg": 20}})
    assert spec.seeds == (4, 9)
    assert spec.values("goal_axis") == ((1.0, 0.0, 0.0),)
    assert spec.varied() == []


def test_a_point_plans_like_the_planner_itself() -> None:
    """The sweep's task is GENERATE_SUBGOAL with the point's parameters, nothing else."""
    grid = {"sampler": "haar", "phi_max_deg": 25, "goal_angle_deg": 20, "max_candidates": 300}
    spec = parse_spec({"seeds": [3], "grid": grid})
    (point,) = expand(spec)
    row = SweepTask(load_models(spec))(point)
    task = paper_task(HandModel.default(), goal_angle=math.radians(20),
                      parameters=PlannerParameters(phi_max=math.radians(25), sampler="haar",
                                                   max_candidates=300))  # fmt: skip
    plan = generate_subgoal(task, np.random.default_rng(3), seed=3)
    assert plan.success and row["success"]
    s = plan.stats
    assert (row["candidates"], row["connect_calls"], row["tree_nodes"], row["failures"]) == (
        s.candidates, s.connect_calls, s.tree_nodes, s.failures)  # fmt: skip
    assert row["intermediate_subgoals"] == s.intermediate_subgoals
    assert row["valid"] is True
    assert {k: row[k] for k in GRID_KEYS} == point.parameters()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("seeds = 1\ncolor = 3\n", "unknown key(s) color; known: name, seeds, simulate, grid"),
        ("[grid]\nphi = [1]\n", "unknown key(s) phi; known: model, phi_max_deg"),
        ("[grid]\nsampler = ['uniform']\n", "sampler: unknown 'uniform'; choose from"),
        ("[grid]\nstrategy = ['no-such']\n", "strategy: unknown 'no-such'; available: paper"),
        ("[grid]\ngoal_axis = [0, 0, 0]\n", "zero vector has no direction"),
        ("[grid]\nr_max = [-0.01]\n", "r_max: -0.01 is outside [0, inf]"),
        ("[grid]\nphi_max_deg = [200]\n", "phi_max_deg: 200 is outside [0, 180]"),
        ("[grid]\nmax_candidates = [0]\n", "max_candidates: expected an integer >= 1"),
        ("[grid]\nr_max = []\n", "r_max: empty list"),
        ("[grid]\nr_max = [0.01, 0.01]\n", "repeated values"),
        ("seeds = 0\n", "seeds must be >= 1"),
        ("seeds = [1, -2]\n", "seeds must be integers >= 0"),
        ("seeds = [\n", "malformed TOML"),
        ("[grid]\nmodel = ['missing.xml']\n", "missing.xml: not found"),
    ],
)
def test_bad_specs_are_one_line_and_exit_2(
    text: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = _write(tmp_path, text)
    code, out, err = run_cli(["sweep", str(spec), "--out", str(tmp_path / "out")], capsys)
    assert code == 2
    assert out == ""
    assert len(err.strip().splitlines()) == 1 and message in err, err
    assert not (tmp_path / "out" / "summary.json").exists()


def test_bad_command_lines_are_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = _write(tmp_path, SMALL)
    cases = [
        (["sweep", str(tmp_path / "nope.toml")], "nope.toml: not found"),
        (["sweep", str(spec), "--out", str(tmp_path / "a" / "b")], "does not exist"),
        (["sweep", str(spec), "--address", "auto"], "--address needs --backend ray"),
        (["sweep", str(spec), "--backend", "ray", "--address", "x"], "expected auto, HOST:PORT"),
        (["sweep", str(spec), "--task-timeout", "0"], "must be > 0"),
        (["sweep", str(spec), "--retries", "-1"], "must be >= 0"),
        (["bench", "--resume"], "--resume needs --results FILE.jsonl"),
    ]
    for argv, message in cases:
        code, _, err = run_cli(argv, capsys)
        assert code == 2, argv
        assert len(err.strip().splitlines()) == 1 and message in err, (argv, err)


def test_a_spec_model_file_is_shipped_as_text(tmp_path: Path) -> None:
    """A model given by file name is read in the parent; workers get it as text."""
    model = tmp_path / "hand.xml"
    model.write_text(HandModel.default().xml)
    spec = parse_spec({"grid": {"model": ["hand.xml", "paper"]}}, base_dir=tmp_path)
    models = load_models(spec)
    assert [n for n, _ in models] == ["hand.xml", "paper"]
    assert json.loads(dict(models)["hand.xml"])["xml"] == model.read_text()
    task = SweepTask(models)
    clone = pickle.loads(pickle.dumps(task))
    assert clone.models == task.models
    rebuilt = clone.hand("hand.xml")  # from the text alone
    assert rebuilt.xml == model.read_text()
    assert rebuilt.model.nq == HandModel.default().model.nq
    with pytest.raises(ReorientError, match="model 'other' is not in this sweep"):
        clone.hand("other")


def test_task_objects_keep_their_model_and_never_pickle_it() -> None:
    spec = parse_spec({"grid": {"max_candidates": 5}})
    sweep_task = SweepTask(load_models(spec))
    (point,) = expand(spec)
    sweep_task(point)
    hand = sweep_task.hand("paper")
    sweep_task(point)
    assert sweep_task.hand("paper") is hand  # built once, reused by later tasks
    clone = pickle.loads(pickle.dumps(sweep_task))
    assert clone._hands == {} and clone.models == sweep_task.models
    trial_task = TrialTask()
    trial_task((Scenario("tiny", max_candidates=5), 0, False))
    built = trial_task._hand
    trial_task((Scenario("tiny", max_candidates=5), 1, False))
    assert built is not None and trial_task._hand is built
    assert pickle.loads(pickle.dumps(trial_task))._hand is None
    assert len(pickle.dumps(trial_task)) < 200


def _count_table(summary: dict) -> list[tuple]:  # type: ignore[type-arg]
    return [
        (json.dumps(p["parameters"], sort_keys=True),)
        + tuple(p["summary"][c] for c in COUNT_COLUMNS)
        for p in summary["points"]
    ]


def test_a_sweep_killed_halfway_and_resumed_gives_the_same_table(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = _write(tmp_path, SMALL)
    # One uninterrupted run (in this process).
    code, out, err = run_cli(["sweep", str(spec), "--out", str(tmp_path / "whole")], capsys)
    assert code == 0, err
    assert "8/8 tasks done (0 resumed, 0 retried, 0 failed)" in out
    assert "r_max" in out and "sampler" in out and "grid point" in out
    for name in ("sweep_r_max.png", "sweep_sampler.png"):
        assert (tmp_path / "whole" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    whole = json.loads((tmp_path / "whole" / "summary.json").read_text())
    # A run on two processes, killed with SIGKILL once three tasks are in its results file.
    out_dir = tmp_path / "killed"
    results = out_dir / "results.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "reorient.cli", "sweep", str(spec), "--out", str(out_dir),
         "--jobs", "2"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and proc.poll() is None:
            if results.exists() and len(results.read_text().splitlines()) >= 1 + 3:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the sweep ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(60)
    finished = 0
    for line in results.read_text().splitlines()[1:]:
        try:
            finished += json.loads(line)["status"] == "done"
        except json.JSONDecodeError:  # the line being written when it was killed
            pass
    assert 3 <= finished < 8
    assert not (out_dir / "summary.json").exists()
    # Without --resume the half-done sweep is not overwritten.
    code, _, err = run_cli(["sweep", str(spec), "--out", str(out_dir)], capsys)
    assert code == 2 and "pass --resume" in err
    code, out, err = run_cli(["sweep", str(spec), "--out", str(out_dir), "--resume"], capsys)
    assert code == 0, err
    assert f"8/8 tasks done ({finished} resumed, 0 retried, 0 failed)" in out
    resumed = json.loads((out_dir / "summary.json").read_text())
    assert _count_table(resumed) == _count_table(whole)
    assert resumed["by_parameter"].keys() == whole["by_parameter"].keys()
    # Resuming a finished sweep runs nothing; --json prints the same summary for programs.
    code, out, err = run_cli(
        ["sweep", str(spec), "--out", str(out_dir), "--resume", "--json"], capsys
    )
    assert code == 0, err
    data = json.loads(out)
    assert (data["tasks"], data["resumed"], data["failed"]) == (8, 8, 0)
    assert _count_table(data) == _count_table(whole)


def test_bench_results_file_and_resume(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    results = tmp_path / "bench.jsonl"
    argv = ["bench", "--trials", "3", "--sampler", "haar", "--max-candidates", "300",
            "--jobs", "2", "--results", str(results)]  # fmt: skip
    code, _, err = run_cli([*argv, "--json", str(tmp_path / "a.json")], capsys)
    assert code == 0, err
    assert len(results.read_text().splitlines()) == 1 + 3
    code, _, err = run_cli([*argv, "--json", str(tmp_path / "b.json")], capsys)
    assert code == 2 and "pass --resume" in err
    code, _, err = run_cli([*argv, "--resume", "--json", str(tmp_path / "b.json")], capsys)
    assert code == 0, err
    a = json.loads((tmp_path / "a.json").read_text())
    b = json.loads((tmp_path / "b.json").read_text())
    assert b["trials"] == a["trials"]  # the resumed rows, times included, as first written
    assert len(results.read_text().splitlines()) == 1 + 3
