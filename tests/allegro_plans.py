"""One real Allegro plan per test session, shared by the report and validation tests.

Made as tests/model/test_any_hand.py makes its plans: ``reorient grasp`` synthesizes the grasp
(seed 0) on Menagerie's Allegro hand with the scene's ellipsoid, then GENERATE_SUBGOAL plans
a 20 deg turn about y (seed 0). Cached for the process (the tests only read the file).
"""

from __future__ import annotations

import functools
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest

from model_paths import ALLEGRO_SCENE
from reorient.cli import main


@functools.cache
def _plan_file() -> Path:
    from reorient.model.hand_model import HandModel
    from reorient.plans.plan_file import write_plan
    from reorient.search.subgoal_planner import PlannerParameters, generate_subgoal, paper_task

    folder = Path(tempfile.mkdtemp(prefix="reorient-allegro-"))
    grasp = folder / "grasp.xml"
    argv = ["grasp", "--model", str(ALLEGRO_SCENE), "--torque-limit", "0.7", "--seed", "0"]
    assert main([*argv, "--out", str(grasp)]) == 0
    hand = HandModel.from_xml_path(grasp, keyframe="grasp", torque_limit=0.7)
    task = paper_task(
        hand, goal_axis=(0.0, 1.0, 0.0), goal_angle=math.radians(20.0),
        parameters=PlannerParameters(r_max=0.01, max_candidates=500, workspace_radius=0.03),
    )  # fmt: skip
    plan = generate_subgoal(task, np.random.default_rng(0), seed=0)
    assert plan.success, plan.stats.failures
    return write_plan(folder / "plan.json", plan)


def allegro_plan_file() -> Path:
    """The plan file (skips the test when the Allegro model is not present)."""
    if not ALLEGRO_SCENE.is_file():
        pytest.skip(f"{ALLEGRO_SCENE} not present")
    return _plan_file()
