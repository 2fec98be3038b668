"""Tests of ``reorient reach`` and the strategy options of ``plan`` and ``bench`` (issue 11)."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as scipy_stats

from cli_helpers import run_cli
from reorient.errors import ReorientError
from reorient.plans.plan_file import plan_from_dict, plan_to_dict, read_plan
from reorient.plans.validation import validate_plan_file
from reorient.search.strategies import DEFAULT_STRATEGY, GuidedSettings
from reorient.search.subgoal_planner import Plan
from reorient.studies.reach import (
    AXES_SEED,
    budget_ladder,
    format_budget_table,
    format_reach_table,
    found_within,
    goal_axes,
    make_items,
    reach_figure_png,
    run_reach,
    summarize_reach,
)

ALPHA = 1e-3


def _one_line_error(err: str, *words: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err and "error" in lines[0], err
    for word in words:
        assert word in lines[0], (word, err)


# ---------------------------------------------------------------- goal axes


def test_goal_axes_are_uniform_on_the_sphere() -> None:
    axes = goal_axes(2000)
    np.testing.assert_allclose(np.linalg.norm(axes, axis=1), 1.0, atol=1e-12)
    # Uniform on S^2 (Archimedes): z ~ U(-1, 1) and the azimuth ~ U(0, 2 pi), independent.
    assert scipy_stats.kstest((axes[:, 2] + 1.0) / 2.0, "uniform").pvalue > ALPHA
    azimuth = (np.arctan2(axes[:, 1], axes[:, 0]) + math.pi) / (2.0 * math.pi)
    assert scipy_stats.kstest(azimuth, "uniform").pvalue > ALPHA
    assert abs(scipy_stats.spearmanr(axes[:, 2], azimuth).statistic) < 4.0 / math.sqrt(2000)


def test_goal_axes_are_fixed_and_nested() -> None:
    np.testing.assert_array_equal(goal_axes(5), goal_axes(32)[:5])
    np.testing.assert_array_equal(goal_axes(8), goal_axes(8, AXES_SEED))
    assert not np.array_equal(goal_axes(8), goal_axes(8, AXES_SEED + 1))


def test_items_cover_every_strategy_angle_axis_and_seed() -> None:
    items = make_items([30.0, 45.0], 3, 2, ["paper", "guided"], "haar", 100)
    assert len(items) == 2 * 2 * 3 * 2
    keys = {(i.strategy, i.angle_deg, i.axis_index, i.seed) for i in items}
    assert len(keys) == len(items)
    # The axes do not depend on the planner's seed or the strategy.
    for i in items:
        np.testing.assert_array_equal(i.axis, goal_axes(3)[i.axis_index])


# ---------------------------------------------------------------- a small real run


@pytest.fixture(scope="module")
def small_rows() -> list[dict[str, object]]:
    """2 axes x 20 deg x 1 seed x both strategies, 60 candidates, every found plan
    validated."""
    items = make_items([20.0], 2, 1, ["paper", "guided"], "haar", 60, validate=True)
    return run_reach(items, jobs=1)


def test_reach_rows_and_summary(small_rows: list[dict[str, object]]) -> None:
    assert len(small_rows) == 4
    for row in small_rows:
        assert isinstance(row["candidates"], int) and 0 <= row["candidates"] <= 60
        if row["success"]:
            assert row["valid"] is True
        else:
            assert row["valid"] is None and row["candidates"] == 60
            assert row["top_blocker"]
    summaries = summarize_reach(small_rows)
    assert [(s["strategy"], s["angle_deg"]) for s in summaries] == [
        ("paper", 20.0), ("guided", 20.0)
    ]  # fmt: skip
    for s in summaries:
        assert s["plans"] == 2
        assert s["success_rate"] == s["found"] / 2
    table = format_reach_table(summaries)
    assert "paper" in table and "guided" in table


def test_reach_figure_is_a_png(small_rows: list[dict[str, object]], tmp_path: Path) -> None:
    from matplotlib import image

    png = reach_figure_png(small_rows)  # type: ignore[arg-type]
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    path = tmp_path / "reach.png"
    path.write_bytes(png)
    pixels = image.imread(path)
    assert pixels.ndim == 3 and pixels.shape[1] > pixels.shape[0] > 200
    assert float(np.std(pixels[..., :3])) > 0.05  # not blank


def test_found_within_a_smaller_limit_is_the_run_at_that_limit() -> None:
    """The success profile read from one run equals the runs at the smaller limits: a
    larger limit only lets the same search go on (axes 0-3 at 45 deg, seed 0: all four found
    within 500 candidates since CONNECT proves every instant between samples)."""
    items = make_items([45.0], 4, 1, ["guided"], "haar", 600)
    large = run_reach(items, jobs=1)
    small = run_reach(make_items([45.0], 4, 1, ["guided"], "haar", 210), jobs=1)
    assert found_within(large, 600) == 4 and found_within(large, 210) == 2  # not vacuous
    assert found_within(large, 210) == sum(r["success"] for r in small)
    for a, b in zip(large, small, strict=True):
        if b["success"]:
            assert a["success"] and a["candidates"] == b["candidates"]
            assert a["tree_nodes"] == b["tree_nodes"]
        else:
            assert not (a["success"] and a["candidates"] <= 210)
    summary = summarize_reach(large)[0]
    assert budget_ladder(600) == (100, 250, 500, 600)
    assert summary["found_within"] == [[100, 1], [250, 3], [500, 4], [600, 4]]
    table = format_budget_table([summary])
    assert "found within" in table and "75.0 %" in table
    with pytest.raises(ReorientError, match="above a row's own candidate limit"):
        found_within(small, 600)


def test_reach_rows_do_not_depend_on_the_number_of_processes(
    small_rows: list[dict[str, object]],
) -> None:
    items = make_items([20.0], 2, 1, ["paper", "guided"], "haar", 60, validate=True)
    again = run_reach(items, jobs=2)
    timing = ("wall_time_s", "cpu_time_s")
    strip = [{k: v for k, v in r.items() if k not in timing} for r in small_rows]
    assert [{k: v for k, v in r.items() if k not in timing} for r in again] == strip


# ---------------------------------------------------------------- the CLI


def test_reach_cli_prints_the_table_and_writes_json_and_figure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, fig = tmp_path / "reach.json", tmp_path / "reach.png"
    argv = ["reach", "--angles", "20", "--axes", "2", "--seeds", "1", "--max-candidates", "40",
            "--json", str(out), "--plot", str(fig)]  # fmt: skip
    code, stdout, err = run_cli(argv, capsys)
    assert code == 0, err
    assert "success" in stdout.splitlines()[0]
    assert "paper" in stdout and "guided" in stdout
    data = json.loads(out.read_text())
    assert data["axes_seed"] == AXES_SEED and len(data["plans"]) == 4
    assert {s["strategy"] for s in data["summaries"]} == {"paper", "guided"}
    assert {p["sampler"] for p in data["plans"] if p["strategy"] == "paper"} == {"paper"}
    assert {p["sampler"] for p in data["plans"] if p["strategy"] == "guided"} == {"haar"}
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_reach_cli_stage_angle_reaches_the_guided_searches(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--stage-angle`` sets the guided strategy's stage goals (recorded per row) and
    gives the same rows as the API with those settings; ``inf`` is one tree."""
    rows = {}
    for value in ("inf", "5"):
        out = tmp_path / f"reach_{value}.json"
        argv = ["reach", "--angles", "30", "--axes", "2", "--max-candidates", "150",
                "--strategy", "paper,guided", "--stage-angle", value,
                "--json", str(out)]  # fmt: skip
        code, _, err = run_cli(argv, capsys)
        assert code == 0, err
        rows[value] = json.loads(out.read_text())["plans"]
    for value, degrees in (("inf", math.inf), ("5", 5.0)):
        assert [p["stage_angle_deg"] for p in rows[value]] == [None, None, degrees, degrees]
        items = make_items([30.0], 2, 1, ["guided"], "haar", 150)
        guided = GuidedSettings(stage_angle=math.radians(degrees))
        api = run_reach([replace(i, guided=guided) for i in items], jobs=1)
        timing = ("wall_time_s", "cpu_time_s")
        assert [{k: v for k, v in r.items() if k not in timing} for r in api] == [
            {k: v for k, v in r.items() if k not in timing} for r in rows[value][2:]
        ]
    # Six stages of 5 deg: every found plan passes the five stage goals between C_init and
    # the goal (one tree found these goals with 6 and 4 subgoals).
    assert [r["intermediate_subgoals"] for r in rows["inf"][2:]] == [6, 4]
    assert all(r["success"] and r["intermediate_subgoals"] >= 5 for r in rows["5"][2:])


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["reach", "--angles", "-5"], ["--angles", "-5"]),
        (["reach", "--angles", "30,abc"], ["--angles", "abc"]),
        (["reach", "--angles", "0"], ["--angles", "(0, 180]"]),
        (["reach", "--axes", "0"], ["--axes", ">= 1"]),
        (["reach", "--seeds", "-1"], ["--seeds"]),
        (["reach", "--strategy", "rrt"], ["--strategy", "rrt", "paper, guided"]),
        (["reach", "--max-candidates", "0"], ["--max-candidates"]),
        (["reach", "--plot", "fig.jpg"], ["--plot", ".png"]),
        (["reach", "--stage-angle", "0"], ["--stage-angle", "> 0 degrees or inf"]),
        (["reach", "--stage-angle", "-5"], ["--stage-angle", "> 0 degrees or inf"]),
        (["reach", "--stage-angle", "nan"], ["--stage-angle"]),
        (["plan", "--strategy", "rrt"], ["--strategy", "rrt"]),
        (["plan", "--cost", "energy"], ["--cost", "energy"]),
        (["plan", "--best-of", "0"], ["--best-of"]),
        (["bench", "--cost", "energy"], ["--cost", "energy"]),
        (["bench", "--strategy", "x"], ["--strategy"]),
    ],
)
def test_bad_values_exit_2_with_one_line(
    argv: list[str], words: list[str], capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    code, stdout, err = run_cli(argv, capsys)
    assert code == 2
    assert stdout == ""
    _one_line_error(err, *words)
    assert list(tmp_path.iterdir()) == []


def test_reach_refuses_an_unwritable_json_before_planning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, stdout, err = run_cli(["reach", "--json", str(tmp_path / "no" / "r.json")], capsys)
    assert code == 2 and stdout == ""
    _one_line_error(err, "does not exist")


def test_plan_defaults_to_the_guided_strategy_and_shortcuts(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert DEFAULT_STRATEGY == "guided"
    out = tmp_path / "plan.json"
    code, stdout, err = run_cli(["plan", "--seed", "0", "--out", str(out)], capsys)
    assert code == 0, err
    pf = read_plan(out)
    assert pf.task["strategy"] == "guided" and pf.task["sampler"] == "haar"
    before, after = pf.stats["cost_before"], pf.stats["cost_after"]
    assert set(before) == set(after) == {"duration", "torque", "subgoals"}
    assert after["subgoals"] <= before["subgoals"]
    assert after["subgoals"] == pf.stats["intermediate_subgoals"] == len(pf.data["subgoals"]) - 2
    assert "guided" in stdout and "after shortcutting" in stdout
    assert all(c.passed for c in validate_plan_file(pf))


def test_plan_best_of_with_torque_cost(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "plan.json"
    argv = ["plan", "--seed", "1", "--best-of", "2", "--cost", "torque", "--goal-angle", "20",
            "--max-candidates", "300", "--out", str(out), "--json"]  # fmt: skip
    code, stdout, err = run_cli(argv, capsys)
    assert code == 0, err
    stats = json.loads(stdout)["stats"]
    assert stats["searches"] == 2
    assert stats["cost_after"]["torque"] <= stats["cost_before"]["torque"]
    assert all(c.passed for c in validate_plan_file(read_plan(out)))


def test_old_plan_files_without_the_new_fields_still_read(paper_plan: Plan) -> None:
    data = plan_to_dict(paper_plan)
    assert data["version"] == 1 and data["task"]["strategy"] == "paper"
    del data["task"]["strategy"]
    for key in ("goal_blockers", "cost_before", "cost_after", "searches"):
        del data["stats"][key]
    pf = plan_from_dict(data)
    assert pf.success and pf.n_samples > 0
    assert all(c.passed for c in validate_plan_file(pf))


def test_bench_with_the_guided_strategy(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bench.json"
    argv = ["bench", "--trials", "2", "--strategy", "guided", "--max-candidates", "300",
            "--json", str(out)]  # fmt: skip
    code, stdout, err = run_cli(argv, capsys)
    assert code == 0, err
    data = json.loads(out.read_text())
    assert list(data["scenarios"]) == ["guided"]
    assert data["scenarios"]["guided"]["strategy"] == "guided"
    assert "mean segments, shortcut" in stdout
    for row in data["trials"]:
        assert row["strategy"] == "guided"
        if row["success"]:
            assert row["valid"] is True
            assert row["cost_after"]["subgoals"] <= row["cost_before"]["subgoals"]
