"""The paper's experiment as a benchmark: trials of the section V task, beside the paper.

Each trial plans the paper's task with seed ``i`` (i = 0..N-1), re-checks a found plan
with :func:`reorient.validation.validate_plan_file`, and optionally executes it in
MuJoCo's physics. Trials run in separate processes with ``jobs > 1`` (each process
builds its own model; results do not depend on the number of processes).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from reorient.connect import ConnectSettings
from reorient.executor import run_tasks
from reorient.hand_model import HandModel
from reorient.plan_file import plan_from_dict, plan_to_dict
from reorient.subgoal_planner import PlannerParameters, generate_subgoal, paper_task
from reorient.validation import validate_plan_file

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
    """A named set of planner parameters."""

    name: str
    r_max: float = 0.03
    sampler: str = "paper"
    phi_max_deg: float = 30.0
    max_candidates: int = 2000
    friction_margin: float = 0.0
    normal_force_ratio: float = 0.0

    def parameters(self) -> PlannerParameters:
        """The planner's parameters of this scenario."""
        return PlannerParameters(
            phi_max=math.radians(self.phi_max_deg),
            r_max=self.r_max,
            max_candidates=self.max_candidates,
            sampler=self.sampler,
            connect=ConnectSettings(
                friction_margin=self.friction_margin, normal_force_ratio=self.normal_force_ratio
            ),
        )


#: The paper's two scenarios and the Haar-uniform sampler beside the paper's.
SCENARIOS = {
    "paper": Scenario("paper"),
    "small-rmax": Scenario("small-rmax", r_max=0.005),
    "haar": Scenario("haar", sampler="haar"),
}


def run_trial(scenario: Scenario, seed: int, simulate: bool = False) -> dict[str, Any]:
    """Plan the paper's task once; validate (and simulate) a found plan.

    Returns:
        A JSON-ready dict: scenario, seed, success, wall_time_s, candidates,
        intermediate_subgoals, tree_nodes, connect_calls, direct_connection, failures,
        valid (None when no plan), and the simulation figures when asked.
    """
    hand = HandModel.default()
    task = paper_task(hand, parameters=scenario.parameters())
    plan = generate_subgoal(task, np.random.default_rng(seed), seed=seed)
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
        "friction_margin": scenario.friction_margin,
        "min_friction_margin": None,
    }
    if plan.success:
        data = plan_to_dict(plan)
        row["min_friction_margin"] = data["stats"]["min_friction_margin"]
        plan_file = plan_from_dict(data)
        row["valid"] = all(c.passed for c in validate_plan_file(plan_file))
        if simulate:
            from reorient.simulation import simulate_plan

            sim = simulate_plan(plan_file).to_dict()
            for key in ("final_orientation_error_deg", "final_position_error_m",
                        "max_slip_speed_m_s", "max_penetration_m", "dropped"):  # fmt: skip
                row[key] = sim[key]
    return row


def _trial(args: tuple[Scenario, int, bool]) -> dict[str, Any]:
    return run_trial(*args)


def run_trials(
    scenario: Scenario,
    trials: int,
    jobs: int = 1,
    simulate: bool = False,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Trials with seeds 0..trials-1, in ``jobs`` processes; rows sorted by seed."""
    items = [(scenario, seed, simulate) for seed in range(trials)]
    return run_tasks(_trial, items, jobs, progress)


def _mean(values: Iterable[float]) -> float:
    vals = list(values)
    return statistics.fmean(vals) if vals else math.nan


def _median(values: Iterable[float]) -> float:
    vals = list(values)
    return statistics.median(vals) if vals else math.nan


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate numbers of one scenario's trials (means over found plans where so stated)."""
    found = [r for r in rows if r["success"]]
    out: dict[str, Any] = {
        "trials": len(rows),
        "success_rate": len(found) / len(rows) if rows else math.nan,
        "mean_wall_time_s": _mean(r["wall_time_s"] for r in rows),
        "median_wall_time_s": _median(r["wall_time_s"] for r in rows),
        "total_wall_time_s": sum(r["wall_time_s"] for r in rows),
        "mean_candidates": _mean(r["candidates"] for r in found),
        "mean_intermediate_subgoals": _mean(r["intermediate_subgoals"] for r in found),
        "direct_connection_rate": _mean(1.0 if r["direct_connection"] else 0.0 for r in rows),
        "all_valid": all(r["valid"] for r in found),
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
    row("success rate", "95.0 %", "success_rate", pct)
    row("mean wall time per plan", "41.5 min", "mean_wall_time_s", lambda v: f"{v:.3f} s")
    row("median wall time per plan", "-", "median_wall_time_s", lambda v: f"{v:.3f} s")
    row("mean candidates (found)", "111.4", "mean_candidates", lambda v: f"{v:.1f}")
    row("mean intermediate subgoals", "4.5", "mean_intermediate_subgoals", lambda v: f"{v:.2f}")
    row("direct connection feasible", "never", "direct_connection_rate", pct)
    row("found plans pass validate", "-", "all_valid", lambda v: "yes" if v else "NO")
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
