"""The paper's experiment as a benchmark: trials of the section V task, beside the paper.

Each trial plans the paper's task with seed ``i`` (i = 0..N-1), re-checks a found plan
with :func:`reorient.plans.validation.validate_plan_file`, and optionally executes it in
MuJoCo's physics. Trials run through :mod:`reorient.studies.executor` (``jobs`` processes or Ray
workers; each worker builds the model once, in :meth:`TrialTask.prepare`, before its first
trial's clock starts; results do not depend on the backend or the number of workers).
"""

from __future__ import annotations

import functools
import json
import math
import statistics
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from reorient.connect.local_planner import ConnectSettings
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import plan_from_dict, plan_to_dict
from reorient.plans.validation import validate_plan_file
from reorient.search.subgoal_planner import (
    PAPER_GOAL_ANGLE,
    PAPER_GOAL_AXIS,
    PlannerParameters,
    paper_task,
)
from reorient.studies.executor import (
    ExecutionReport,
    ExecutorOptions,
    Progress,
    check_fields,
    content_digest,
    execute,
    run_tasks,
)

#: The paper's section V results (20 trials, MATLAB on a 1.8 GHz Pentium IV).
PAPER_RESULTS = {
    "success_rate": 0.95,
    "mean_wall_time_s": 41.5 * 60.0,
    "mean_candidates": 111.4,
    "mean_intermediate_subgoals": 4.5,
    "direct_connection_rate": 0.0,
}


@dataclass(frozen=True)
class Scenario:
    """A named set of planner parameters.

    ``strategy`` names the search strategy (:mod:`reorient.search.strategies`); with
    ``best_of > 1`` each trial keeps the least-``cost`` plan of that many searches, and
    found plans are shortcut unless the trial is the paper's plain search (strategy
    "paper", best_of 1).
    """

    name: str
    r_max: float = 0.03
    sampler: str = "paper"
    phi_max_deg: float = 30.0
    max_candidates: int = 2000
    strategy: str = "paper"
    best_of: int = 1
    cost: str = "duration"
    friction_margin: float = 0.0
    normal_force_ratio: float = 0.0

    def parameters(self) -> PlannerParameters:
        """The planner's parameters of this scenario."""
        return PlannerParameters(
            phi_max=math.radians(self.phi_max_deg),
            r_max=self.r_max,
            max_candidates=self.max_candidates,
            sampler=self.sampler,
            strategy=self.strategy,
            connect=ConnectSettings(
                friction_margin=self.friction_margin, normal_force_ratio=self.normal_force_ratio
            ),
        )


#: The paper's two scenarios and the Haar-uniform sampler beside the paper's.
SCENARIOS = {
    "paper": Scenario("paper"),
    "small-rmax": Scenario("small-rmax", r_max=0.005),
    "haar": Scenario("haar", sampler="haar"),
    "guided": Scenario("guided", sampler="haar", strategy="guided"),
}


def run_trial(
    scenario: Scenario,
    seed: int,
    simulate: bool = False,
    hand: HandModel | None = None,
    goal: tuple[tuple[float, float, float], float] | None = None,
) -> dict[str, Any]:
    """Plan the paper's task once; validate (and simulate) a found plan.

    Args:
        scenario: the planner's parameters.
        seed: the planner's seed.
        simulate: also execute a found plan in MuJoCo.
        hand: the model to plan on (the paper's, built here, when None).
        goal: (axis, angle [rad]) of R_goal relative to C_init; the paper's when None.

    Returns:
        A JSON-ready dict: scenario, seed, success, wall_time_s, candidates,
        intermediate_subgoals, tree_nodes, connect_calls, direct_connection, failures,
        valid (None when no plan), and the simulation figures when asked.
    """
    from reorient.search.strategies import best_of

    hand = hand if hand is not None else HandModel.default()
    axis, angle = goal if goal is not None else (PAPER_GOAL_AXIS, PAPER_GOAL_ANGLE)
    task = paper_task(hand, axis, angle, parameters=scenario.parameters())
    shortcut = not (scenario.strategy == "paper" and scenario.best_of == 1)
    plan = best_of(task, np.random.default_rng(seed), scenario.best_of, scenario.cost, shortcut,
                   seed=seed)  # fmt: skip
    s = plan.stats
    row: dict[str, Any] = {
        "scenario": scenario.name,
        "seed": seed,
        "success": plan.success,
        "wall_time_s": s.wall_time_s,
        "candidates": s.candidates,
        "intermediate_subgoals": s.intermediate_subgoals if plan.success else None,
        "tree_nodes": s.tree_nodes,
        "connect_calls": s.connect_calls,
        "direct_connection": s.direct_connection,
        "failures": s.failures,
        "valid": None,
        "strategy": scenario.strategy,
        "cost_before": s.cost_before,
        "cost_after": s.cost_after,
        "friction_margin": scenario.friction_margin,
        "min_friction_margin": None,
    }
    if plan.success:
        data = plan_to_dict(plan)
        row["min_friction_margin"] = data["stats"]["min_friction_margin"]
        plan_file = plan_from_dict(data)
        row["valid"] = all(c.passed for c in validate_plan_file(plan_file))
        if simulate:
            from reorient.execution.simulation import simulate_plan

            sim = simulate_plan(plan_file).to_dict()
            for key in ("final_orientation_error_deg", "final_position_error_m",
                        "max_slip_speed_m_s", "max_penetration_m", "dropped"):  # fmt: skip
                row[key] = sim[key]
    return row


#: One trial's task: (scenario, seed, simulate).
TrialItem = tuple[Scenario, int, bool]

#: The fields of a trial's row that the summaries read, and their types (checked when a
#: results file is read back).
TRIAL_ROW_FIELDS: dict[str, type | tuple[type, ...]] = {
    "seed": int,
    "success": bool,
    "wall_time_s": float,
    "candidates": int,
    "intermediate_subgoals": (int, type(None)),
    "tree_nodes": int,
    "connect_calls": int,
    "direct_connection": bool,
    "failures": dict,
    "valid": (bool, type(None)),
    "cost_before": dict,
    "cost_after": dict,
    "min_friction_margin": (float, type(None)),
}
#: The simulation's fields of a found plan's row (``simulate``).
SIMULATION_ROW_FIELDS: dict[str, type | tuple[type, ...]] = {
    "final_orientation_error_deg": float,
    "final_position_error_m": float,
    "max_slip_speed_m_s": float,
    "max_penetration_m": float,
    "dropped": bool,
}


def model_fingerprint(hand: HandModel) -> str:
    """sha256 of a model's whole content (MJCF, included files, assets, the names read).

    Part of every task key of a results file (:func:`reorient.studies.executor.task_key`), so that
    a changed model never reuses the results of the old one.
    """
    return content_digest(json.dumps(hand.plan_model(), sort_keys=True))


@functools.lru_cache(maxsize=1)
def default_model_fingerprint() -> str:
    """:func:`model_fingerprint` of the packaged paper's model (built once per process)."""
    return model_fingerprint(HandModel.default())


def prepare_worker(hand: HandModel) -> None:
    """Load (or compile) CONNECT's kernels in this process, so the first plan is not slower.

    The planner does this itself before its clock starts; a worker does it in its
    ``prepare``, before the executor's task timer starts.
    """
    from reorient.connect.local_planner import warm_up
    from reorient.model.configuration import initial_configuration

    warm_up(hand, initial_configuration(hand))


def check_trial_row(result: Any, seed: int, simulate: bool) -> str | None:
    """What is wrong with a trial's row read back from a results file, or None."""
    problem = check_fields(result, TRIAL_ROW_FIELDS)
    if problem is not None:
        return problem
    if result["seed"] != seed:
        return f"result is of seed {result['seed']}, not {seed}"
    if simulate and result["success"]:
        return check_fields(result, SIMULATION_ROW_FIELDS)
    return None


class TrialTask:
    """The executor's task function for trials: ``task((scenario, seed, simulate))``.

    A worker receives this object once and keeps it for all its tasks: the paper's model is
    built once per worker (in :meth:`prepare`, before the first trial's timer starts) and
    never pickled with the object.
    """

    def __init__(self) -> None:
        self._hand: HandModel | None = None

    def prepare(self) -> None:
        """Build the paper's model and load CONNECT's kernels (once per worker)."""
        if self._hand is None:
            self._hand = HandModel.default()
        prepare_worker(self._hand)

    def fingerprint(self, item: TrialItem) -> str:
        """The model's content hash: part of the trial's key in a results file."""
        return default_model_fingerprint()

    def check_result(self, item: TrialItem, result: Any) -> str | None:
        """What is wrong with a trial's row read back from a results file, or None."""
        scenario, seed, simulate = item
        problem = check_fields(result, {"scenario": str}) or check_trial_row(
            result, seed, simulate
        )
        if problem is None and result["scenario"] != scenario.name:
            return f"result is of scenario {result['scenario']!r}, not {scenario.name!r}"
        return problem

    def __call__(self, args: TrialItem) -> dict[str, Any]:
        if self._hand is None:
            self._hand = HandModel.default()
        return run_trial(*args, hand=self._hand)

    def __getstate__(self) -> dict[str, Any]:
        return {}  # the model stays behind; each worker builds its own

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._hand = None

    def __repr__(self) -> str:
        return "TrialTask()"


def trial_items(scenario: Scenario, trials: int, simulate: bool) -> list[TrialItem]:
    """The tasks of ``trials`` trials: seeds 0..trials-1."""
    return [(scenario, seed, simulate) for seed in range(trials)]


def execute_trials(
    scenario: Scenario,
    trials: int,
    jobs: int = 1,
    simulate: bool = False,
    progress: Progress | None = None,
    *,
    options: ExecutorOptions | None = None,
    note: Callable[[str], None] | None = None,
) -> ExecutionReport[dict[str, Any]]:
    """Trials with seeds 0..trials-1 on ``jobs`` workers: the executor's whole report.

    Raises:
        RunAborted: the run could not go on (see :func:`reorient.studies.executor.execute`).
    """
    return execute(TrialTask(), trial_items(scenario, trials, simulate), jobs, progress,
                   options=options, note=note)  # fmt: skip


def run_trials(
    scenario: Scenario,
    trials: int,
    jobs: int = 1,
    simulate: bool = False,
    progress: Callable[[int, int], None] | None = None,
    *,
    options: ExecutorOptions | None = None,
) -> list[dict[str, Any]]:
    """Trials with seeds 0..trials-1 on ``jobs`` workers of ``options``; rows sorted by seed.

    Raises:
        TaskFailedError: a trial failed (raised, timed out, lost its worker too often).
    """
    return run_tasks(TrialTask(), trial_items(scenario, trials, simulate), jobs, progress,
                     options=options)  # fmt: skip


def describe_trial(item: TrialItem) -> dict[str, Any]:
    """What names a trial in a report: its scenario and seed."""
    scenario, seed, _ = item
    return {"scenario": scenario.name, "seed": seed}


def _mean(values: Iterable[float]) -> float:
    vals = list(values)
    return statistics.fmean(vals) if vals else math.nan


def _median(values: Iterable[float]) -> float:
    vals = list(values)
    return statistics.median(vals) if vals else math.nan


def summarize(rows: list[dict[str, Any]], failed_tasks: int = 0) -> dict[str, Any]:
    """Aggregate numbers of one scenario's trials (means over found plans where so stated).

    Args:
        rows: the finished trials' rows.
        failed_tasks: trials of the scenario that have no row (their task failed: raised,
            timed out, lost its worker); counted apart, in no other number.
    """
    found = [r for r in rows if r["success"]]
    out: dict[str, Any] = {
        "trials": len(rows),
        "failed_tasks": failed_tasks,
        "success_rate": len(found) / len(rows) if rows else math.nan,
        "mean_wall_time_s": _mean(r["wall_time_s"] for r in rows),
        "median_wall_time_s": _median(r["wall_time_s"] for r in rows),
        "total_wall_time_s": sum(r["wall_time_s"] for r in rows),
        "mean_candidates": _mean(r["candidates"] for r in found),
        "mean_intermediate_subgoals": _mean(r["intermediate_subgoals"] for r in found),
        "direct_connection_rate": _mean(1.0 if r["direct_connection"] else 0.0 for r in rows),
        "all_valid": all(r["valid"] for r in found),
        "mean_segments_found": _mean(r["cost_before"]["subgoals"] + 1 for r in found
                                     if r.get("cost_before")),
        "mean_segments_shortcut": _mean(r["cost_after"]["subgoals"] + 1 for r in found
                                        if r.get("cost_after")),
        "smallest_friction_margin": min(
            (r["min_friction_margin"] for r in found if r.get("min_friction_margin") is not None),
            default=math.nan,
        ),
    }
    if found and "final_orientation_error_deg" in found[0]:
        out["median_final_orientation_error_deg"] = _median(
            r["final_orientation_error_deg"] for r in found
        )
        out["dropped"] = sum(1 for r in found if r["dropped"])
    return out


def format_table(summaries: dict[str, dict[str, Any]], elapsed: dict[str, float]) -> str:
    """The trials table, each scenario beside the paper's numbers."""
    names = list(summaries)
    w = max([14] + [len(n) + 2 for n in names])
    header = f"{'':32}{'paper':>14}" + "".join(f"{n:>{w}}" for n in names)
    lines = [header, "-" * len(header)]

    def cell(value: Any, fmt: Callable[[Any], str]) -> str:
        return "-" if isinstance(value, float) and math.isnan(value) else fmt(value)

    def row(label: str, paper: str, key: str, fmt: Callable[[Any], str]) -> None:
        cells = "".join(f"{cell(summaries[n].get(key, math.nan), fmt):>{w}}" for n in names)
        lines.append(f"{label:32}{paper:>14}{cells}")

    pct = lambda v: f"{100 * v:.1f} %"  # noqa: E731
    row("trials", "20", "trials", str)
    if any(s.get("failed_tasks") for s in summaries.values()):
        row("failed tasks (not counted)", "-", "failed_tasks", str)
    row("success rate", "95.0 %", "success_rate", pct)
    row("mean wall time per plan", "41.5 min", "mean_wall_time_s", lambda v: f"{v:.3f} s")
    row("median wall time per plan", "-", "median_wall_time_s", lambda v: f"{v:.3f} s")
    row("mean candidates (found)", "111.4", "mean_candidates", lambda v: f"{v:.1f}")
    row("mean intermediate subgoals", "4.5", "mean_intermediate_subgoals", lambda v: f"{v:.2f}")
    row("direct connection feasible", "never", "direct_connection_rate", pct)
    row("found plans pass validate", "-", "all_valid", lambda v: "yes" if v else "NO")
    row("mean segments, as found", "-", "mean_segments_found", lambda v: f"{v:.2f}")
    row("mean segments, shortcut", "-", "mean_segments_shortcut", lambda v: f"{v:.2f}")
    row("smallest friction margin", "-", "smallest_friction_margin", lambda v: f"{v:.3f}")
    if any("median_final_orientation_error_deg" in s for s in summaries.values()):
        row("median final orient. error", "-", "median_final_orientation_error_deg",
            lambda v: f"{v:.2f} deg")  # fmt: skip
        row("dropped in simulation", "-", "dropped", str)
    lines.append(
        f"{'elapsed (all trials)':32}{'':>14}"
        + "".join(f"{elapsed[n]:>{w - 2}.1f} s" for n in names)
    )
    return "\n".join(lines)


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    """JSON-ready description of a scenario."""
    return asdict(scenario)
