"""Shared fixtures: the paper's model and one real plan of the paper's task (no mocks)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from reorient import so3
from reorient.model.configuration import Configuration, initial_configuration
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import write_plan
from reorient.search.subgoal_planner import Plan, PlannerParameters, Task, generate_subgoal

#: The paper's goal: 30 degrees about [-0.5, 0.5, sqrt(0.5)] (section V).
PAPER_GOAL_AXIS = np.array([-0.5, 0.5, math.sqrt(0.5)])
PAPER_GOAL_ANGLE = math.radians(30.0)
#: A seed for which the default planner finds a plan of the paper's task.
PLAN_SEED = 2


@pytest.fixture(scope="session")
def hand() -> HandModel:
    """The packaged model (tests that change its state must not rely on a previous one)."""
    return HandModel.default()


@pytest.fixture(scope="session")
def c_init(hand: HandModel) -> Configuration:
    """C_init of the paper's task."""
    return initial_configuration(hand)


@pytest.fixture(scope="session")
def paper_task(hand: HandModel, c_init: Configuration) -> Task:
    """The paper's section V task with the default parameters."""
    R_goal = so3.equivalent_axis_matrix(PAPER_GOAL_AXIS, PAPER_GOAL_ANGLE)
    return Task(hand, c_init, R_goal, c_init.p_base_object.copy(), PlannerParameters())


@pytest.fixture(scope="session")
def paper_plan(paper_task: Task) -> Plan:
    """A real, successful plan of the paper's task (seed PLAN_SEED)."""
    plan = generate_subgoal(paper_task, np.random.default_rng(PLAN_SEED), seed=PLAN_SEED)
    assert plan.success, plan.stats
    return plan


@pytest.fixture(scope="session")
def paper_plan_path(paper_plan: Plan, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The plan written as a reorient-plan v1 file (do not modify it; copy it first)."""
    path = tmp_path_factory.mktemp("plan") / "plan.json"
    write_plan(path, paper_plan)
    return path
