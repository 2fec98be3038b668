"""Reach: how often, how fast and where the planner finds plans for goals all over SO(3).

A reach run plans ``R_goal = R_init exp(angle * axis)`` (x_goal = x_init) for every goal
angle, every goal axis and every planner seed, with each strategy asked for. The goal
axes are uniform on the unit sphere (the axis law of a Haar-uniform rotation) and drawn
from the fixed seed :data:`AXES_SEED`, independent of the planner's seeds, so that every
strategy and every run sees the same goals.

One task is one plan (:class:`ReachItem`, :func:`plan_reach_item`); tasks run through
:func:`reorient.studies.executor.execute` (:class:`ReachTask`), each worker process building the
paper's hand once, before its first plan's timer starts.
"""

from __future__ import annotations

import io
import math
import statistics
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reorient.errors import ReorientError
from reorient.model.hand_model import HandModel
from reorient.search.strategies import GuidedSettings
from reorient.search.subgoal_planner import STRATEGY_NAMES, PlannerParameters, paper_task
from reorient.studies.executor import (
    ExecutionReport,
    ExecutorOptions,
    Progress,
    TaskFailedError,
    check_fields,
    execute,
)

FloatArray = NDArray[np.float64]

#: Seed of the goal axes (independent of the planner's seeds).
AXES_SEED = 20_111
#: The default goal angles [deg].
DEFAULT_ANGLES_DEG = (15.0, 30.0, 45.0, 60.0, 90.0)


def goal_axes(n: int, seed: int = AXES_SEED) -> FloatArray:
    """``n`` goal axes uniform on the unit sphere (normalized Gaussian vectors).

    Args:
        n: number of axes, >= 1.
        seed: the axes' own seed.

    Returns:
        Shape (n, 3) unit vectors; the first k of n are the same for any n >= k.
    """
    if n < 1:
        raise ReorientError(f"the number of goal axes must be >= 1, got {n}")
    rng = np.random.default_rng(seed)
    v = np.array([rng.standard_normal(3) for _ in range(n)])
    return v / np.linalg.norm(v, axis=1, keepdims=True)  # type: ignore[no-any-return]


@dataclass(frozen=True)
class ReachItem:
    """One plan of a reach run.

    Attributes:
        axis_index: index of the goal axis in :func:`goal_axes`.
        axis: the goal axis, a unit vector.
        angle_deg: the goal angle [deg].
        seed: the planner's seed.
        strategy: the search strategy.
        sampler: the orientation sampler.
        max_candidates: the candidate limit.
        validate: re-check a found plan with ``reorient validate``'s checks.
        guided: settings of the ``guided`` strategy (its defaults when None).
    """

    axis_index: int
    axis: tuple[float, float, float]
    angle_deg: float
    seed: int
    strategy: str
    sampler: str
    max_candidates: int
    validate: bool = False
    guided: GuidedSettings | None = None


def make_items(
    angles_deg: list[float] | tuple[float, ...],
    n_axes: int,
    seeds: int,
    strategies: list[str] | tuple[str, ...],
    sampler: str,
    max_candidates: int,
    validate: bool = False,
) -> list[ReachItem]:
    """Every (strategy, angle, axis, seed) of a reach run, in that nesting order."""
    for a in angles_deg:
        if not (math.isfinite(a) and 0.0 < a <= 180.0):
            raise ReorientError(f"goal angles must be within (0, 180] degrees, got {a:g}")
    if seeds < 1:
        raise ReorientError(f"the number of seeds must be >= 1, got {seeds}")
    for s in strategies:
        if s not in STRATEGY_NAMES:
            raise ReorientError(
                f"unknown strategy {s!r}; expected one of {', '.join(STRATEGY_NAMES)}"
            )
    axes = goal_axes(n_axes)
    return [
        ReachItem(k, (float(axis[0]), float(axis[1]), float(axis[2])), float(a), seed, s,
                  sampler, max_candidates, validate)  # fmt: skip
        for s in strategies
        for a in angles_deg
        for k, axis in enumerate(axes)
        for seed in range(seeds)
    ]


class _WorkerHand:
    """The paper's hand, built once per process on first use."""

    hand: HandModel | None = None

    @classmethod
    def get(cls) -> HandModel:
        if cls.hand is None:
            cls.hand = HandModel.default()
        return cls.hand


def plan_reach_item(item: ReachItem) -> dict[str, Any]:
    """Plan one reach task; a JSON-ready row (the item's fields and the search's numbers).

    Row fields besides the item's: success, wall_time_s, cpu_time_s (the process's CPU
    time of the search, which a shared machine inflates less than the wall time),
    candidates, connect_calls,
    intermediate_subgoals (None when not found), tree_nodes, failures, goal_blockers,
    top_blocker (the most frequent cause of failed goal attempts), stage_angle_deg (the
    guided strategy's stage angle, None for another strategy), valid (None unless
    validated).
    """
    from reorient.search.strategies import plan

    hand = _WorkerHand.get()
    params = PlannerParameters(
        max_candidates=item.max_candidates, sampler=item.sampler, strategy=item.strategy
    )
    task = paper_task(hand, np.asarray(item.axis), math.radians(item.angle_deg), params)
    cpu_started = time.process_time()
    found = plan(task, np.random.default_rng(item.seed), seed=item.seed, guided=item.guided)
    cpu_time = time.process_time() - cpu_started
    s = found.stats
    blockers = Counter(s.goal_blockers)
    row: dict[str, Any] = {
        "axis_index": item.axis_index,
        "axis": list(item.axis),
        "angle_deg": item.angle_deg,
        "seed": item.seed,
        "strategy": item.strategy,
        "sampler": item.sampler,
        "max_candidates": item.max_candidates,
        "success": found.success,
        "wall_time_s": s.wall_time_s,
        "cpu_time_s": cpu_time,
        "candidates": s.candidates,
        "connect_calls": s.connect_calls,
        "intermediate_subgoals": s.intermediate_subgoals if found.success else None,
        "tree_nodes": s.tree_nodes,
        "failures": s.failures,
        "goal_blockers": s.goal_blockers,
        "top_blocker": blockers.most_common(1)[0][0] if blockers else None,
        "stage_angle_deg": (
            math.degrees((item.guided or GuidedSettings()).stage_angle)
            if item.strategy == "guided" else None
        ),
        "valid": None,
    }
    if found.success and item.validate:
        from reorient.plans.plan_file import plan_from_dict, plan_to_dict
        from reorient.plans.validation import validate_plan_file

        checks = validate_plan_file(plan_from_dict(plan_to_dict(found)))
        row["valid"] = all(c.passed for c in checks)
    return row


#: The fields of a reach row that the summaries and the figure read, and their types
#: (checked when a results file is read back).
REACH_ROW_FIELDS: dict[str, type | tuple[type, ...]] = {
    "axis_index": int,
    "axis": list,
    "angle_deg": float,
    "seed": int,
    "strategy": str,
    "sampler": str,
    "max_candidates": int,
    "success": bool,
    "wall_time_s": float,
    "cpu_time_s": float,
    "candidates": int,
    "intermediate_subgoals": (int, type(None)),
    "goal_blockers": dict,
    "valid": (bool, type(None)),
}


class ReachTask:
    """The executor's task function of a reach run: :func:`plan_reach_item` with hooks.

    :meth:`prepare` builds the paper's hand (and loads CONNECT's kernels) once per worker
    before its first plan's timer starts; :meth:`fingerprint` puts the model's content into
    every task's key; :meth:`check_result` checks a row read back from a results file.
    """

    def prepare(self) -> None:
        """Build the paper's hand and load CONNECT's kernels in this process."""
        from reorient.studies.bench import prepare_worker

        prepare_worker(_WorkerHand.get())

    def fingerprint(self, item: ReachItem) -> str:
        """The paper's model's content hash: part of each plan's key in a results file."""
        from reorient.studies.bench import default_model_fingerprint

        return default_model_fingerprint()

    def check_result(self, item: ReachItem, result: Any) -> str | None:
        """What is wrong with a reach row read back from a results file, or None."""
        problem = check_fields(result, REACH_ROW_FIELDS)
        if problem is not None:
            return problem
        named = (result["axis_index"], result["angle_deg"], result["seed"], result["strategy"])
        if named != (item.axis_index, item.angle_deg, item.seed, item.strategy):
            return f"result is of the plan {named}, not of this task"
        return None

    def __call__(self, item: ReachItem) -> dict[str, Any]:
        return plan_reach_item(item)

    def __repr__(self) -> str:
        return "ReachTask()"


def describe_reach_item(item: ReachItem) -> dict[str, Any]:
    """What names a plan of a reach run in a report: its goal, seed and strategy."""
    return {
        "strategy": item.strategy,
        "angle_deg": item.angle_deg,
        "axis_index": item.axis_index,
        "axis": list(item.axis),
        "seed": item.seed,
    }


def execute_reach(
    items: list[ReachItem],
    jobs: int = 1,
    progress: Progress | None = None,
    options: ExecutorOptions | None = None,
    note: Callable[[str], None] | None = None,
) -> ExecutionReport[dict[str, Any]]:
    """Plan every item on ``jobs`` workers: the executor's report, outcomes in item order.

    The items are handed out largest goal angle first (the longest searches; longest
    processing time first), so that no process is left with a long search at the end
    while the others idle. The rows do not depend on that order. ``options`` chooses the
    backend (local processes or Ray), timeouts, retries and the results file for --resume.

    Raises:
        RunAborted: the run could not go on (see :func:`reorient.studies.executor.execute`).
    """
    order = sorted(range(len(items)), key=lambda i: -items[i].angle_deg)
    return execute(ReachTask(), items, jobs, progress, options=options, order=order, note=note)


def run_reach(
    items: list[ReachItem],
    jobs: int = 1,
    progress: Progress | None = None,
    options: ExecutorOptions | None = None,
) -> list[dict[str, Any]]:
    """Plan every item on ``jobs`` processes; rows in the order of ``items``.

    See :func:`execute_reach`.

    Raises:
        TaskFailedError: a plan's task failed (raised, timed out, lost its worker).
    """
    report = execute_reach(items, jobs, progress, options)
    if report.failed:
        first = report.failed[0]
        raise TaskFailedError(
            f"the plan {describe_reach_item(items[first.index])} failed after "
            f"{first.attempts} attempt(s): {first.error}"
        )
    return [o.result for o in report.outcomes]  # type: ignore[misc]


def _quantile(values: list[float], q: float) -> float:
    if not values:
        return math.nan
    return float(np.quantile(np.asarray(values), q))


#: The candidate limits of the success profile (those below the run's limit, and its own).
BUDGET_LADDER = (100, 250, 500, 1000, 2000, 5000, 10_000, 20_000, 50_000, 100_000)


def budget_ladder(max_candidates: int) -> tuple[int, ...]:
    """The limits at which a run with limit ``max_candidates`` gives the success profile:
    the :data:`BUDGET_LADDER` entries below it, then ``max_candidates`` itself."""
    return tuple(b for b in BUDGET_LADDER if b < max_candidates) + (max_candidates,)


def found_within(rows: list[dict[str, Any]], limit: int) -> int:
    """How many of ``rows`` would be found with the candidate limit ``limit``.

    Exact for any limit up to the rows' own: the limit only ends a search (the loop stops
    when the count of candidates reaches it), so a search with a larger limit is the same
    search, candidate for candidate, and finds its plan at the same count.
    """
    if any(limit > r["max_candidates"] for r in rows):
        raise ReorientError(
            f"limit {limit} is above a row's own candidate limit; a run at that limit is needed"
        )
    return sum(1 for r in rows if r["success"] and r["candidates"] <= limit)


def _by_strategy_and_angle(
    rows: list[dict[str, Any]],
) -> dict[tuple[str, float], list[dict[str, Any]]]:
    """The rows grouped by (strategy, angle), in the rows' order."""
    groups: dict[tuple[str, float], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["strategy"], r["angle_deg"]), []).append(r)
    return groups


def summarize_reach(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One summary per (strategy, angle), in the rows' order.

    Each: strategy, angle_deg, plans, found, success_rate, median and p90 wall time of all
    plans [s], median candidates and median intermediate subgoals of the found plans,
    all_valid (None when not validated), the most frequent cause of failed goal
    attempts over the unsuccessful searches, and ``found_within``: ``[limit, found]``
    pairs, the plans found with each smaller candidate limit of :func:`budget_ladder`
    (exact, :func:`found_within`).
    """
    out = []
    for (strategy, angle), group in _by_strategy_and_angle(rows).items():
        found = [r for r in group if r["success"]]
        times = [r["wall_time_s"] for r in group]
        checked = [r["valid"] for r in found if r["valid"] is not None]
        blockers: Counter[str] = Counter()
        for r in group:
            if not r["success"]:
                blockers.update(r["goal_blockers"])
        out.append({
            "strategy": strategy,
            "angle_deg": angle,
            "plans": len(group),
            "found": len(found),
            "success_rate": len(found) / len(group),
            "median_wall_time_s": _quantile(times, 0.5),
            "p90_wall_time_s": _quantile(times, 0.9),
            "median_cpu_time_s": _quantile([r["cpu_time_s"] for r in group], 0.5),
            "median_candidates": _quantile([r["candidates"] for r in found], 0.5),
            "mean_candidates": (
                statistics.fmean(r["candidates"] for r in found) if found else math.nan
            ),
            "median_subgoals": _quantile([r["intermediate_subgoals"] for r in found], 0.5),
            "all_valid": all(checked) if checked else None,
            "failed_goal_attempts_blocked_by": blockers.most_common(1)[0][0] if blockers else None,
            "found_within": [
                [limit, found_within(group, limit)]
                for limit in budget_ladder(min(r["max_candidates"] for r in group))
            ],
        })  # fmt: skip
    return out


def format_reach_table(summaries: list[dict[str, Any]]) -> str:
    """The reach table: one line per (strategy, angle)."""
    header = (
        f"{'strategy':10}{'angle':>7}{'found':>11}{'success':>9}{'median t':>10}"
        f"{'p90 t':>9}{'med. cpu':>10}{'med. cand.':>11}{'med. subg.':>11}{'valid':>7}"
        "  goal attempts of failures"
    )
    lines = [header, "-" * len(header)]

    def num(v: float, fmt: str) -> str:
        return "-" if isinstance(v, float) and math.isnan(v) else format(v, fmt)

    for s in summaries:
        valid = "-" if s["all_valid"] is None else ("yes" if s["all_valid"] else "NO")
        lines.append(
            f"{s['strategy']:10}{s['angle_deg']:>5g} d{s['found']:>6}/{s['plans']:<4}"
            f"{100 * s['success_rate']:>7.1f} %{num(s['median_wall_time_s'], '.3f'):>8} s"
            f"{num(s['p90_wall_time_s'], '.3f'):>7} s{num(s['median_cpu_time_s'], '.3f'):>8} s"
            f"{num(s['median_candidates'], '.0f'):>11}"
            f"{num(s['median_subgoals'], '.0f'):>11}{valid:>7}  "
            f"{s['failed_goal_attempts_blocked_by'] or '-'}"
        )
    return "\n".join(lines)


def format_budget_table(summaries: list[dict[str, Any]]) -> str:
    """Success against the candidate limit: one line per (strategy, angle), one column per
    limit of the ladder (empty when the run's limit is the ladder's first entry)."""
    limits = sorted({limit for s in summaries for limit, _ in s["found_within"]})
    if len(limits) < 2:
        return ""
    header = f"{'found within N candidates':26}" + "".join(f"{n:>9}" for n in limits)
    lines = [header, "-" * len(header)]
    for s in summaries:
        cells = dict(s["found_within"])
        line = f"{s['strategy']:10}{s['angle_deg']:>5g} deg{'':8}"
        for limit in limits:
            found = cells.get(limit)
            line += f"{'-':>9}" if found is None else f"{100 * found / s['plans']:>7.1f} %"
        lines.append(line)
    return "\n".join(lines)


def reach_figure_png(rows: list[dict[str, Any]]) -> bytes:
    """The reach figure as PNG bytes.

    Left: success rate against goal angle, one line per strategy. Next: the plans found
    against the candidate limit (exact up to the run's limit, :func:`found_within`), one
    step curve per strategy and angle. Right, one panel per strategy: the goal axes on
    the sphere (equal-area azimuthal views of the upper and lower hemispheres side by
    side), each axis coloured by the fraction of its plans (over angles and seeds) that
    were found, so the regions of failure show.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    strategies = list(dict.fromkeys(r["strategy"] for r in rows))
    fig = Figure(figsize=(9.0 + 4.5 * len(strategies), 4.2), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2 + len(strategies), squeeze=False)[0]
    ax = axes[0]
    for strategy in strategies:
        summary = [s for s in summarize_reach(rows) if s["strategy"] == strategy]
        summary.sort(key=lambda s: s["angle_deg"])
        ax.plot([s["angle_deg"] for s in summary], [100 * s["success_rate"] for s in summary],
                marker="o", label=strategy)  # fmt: skip
    ax.set_xlabel("goal angle [deg]")
    ax.set_ylabel("plans found [%]")
    ax.set_ylim(-3, 103)
    ax.grid(alpha=0.3)
    ax.legend()
    limit = min(r["max_candidates"] for r in rows)
    ax.set_title(f"success within {limit} candidates", fontsize=10)
    ax = axes[1]
    for (strategy, angle), group in sorted(_by_strategy_and_angle(rows).items()):
        counts = np.array(sorted(r["candidates"] for r in group if r["success"]), dtype=float)
        limits = np.unique(np.concatenate(([1.0, float(limit)], np.maximum(counts, 1.0))))
        found = np.searchsorted(counts, limits, side="right")  # plans found within each
        ax.step(limits, 100.0 * found / len(group), where="post",
                label=f"{strategy} {angle:g} deg")  # fmt: skip
    ax.set_xscale("log")
    ax.set_xlim(1, limit)
    ax.set_ylim(-3, 103)
    ax.set_xlabel("candidate limit")
    ax.set_ylabel("plans found [%]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    ax.set_title("success against the candidate limit", fontsize=10)
    t = np.linspace(0.0, 2.0 * math.pi, 181)
    for ax, strategy in zip(axes[2:], strategies, strict=True):
        by_axis: dict[int, list[bool]] = {}
        where: dict[int, list[float]] = {}
        for r in rows:
            if r["strategy"] == strategy:
                by_axis.setdefault(r["axis_index"], []).append(bool(r["success"]))
                where[r["axis_index"]] = r["axis"]
        pts = np.array([where[k] for k in sorted(where)])
        rate = np.array([np.mean(by_axis[k]) for k in sorted(where)])
        # Lambert azimuthal equal-area view of each hemisphere, radius sqrt(2) at the equator.
        z = pts[:, 2]
        scale = np.sqrt(2.0 / (1.0 + np.abs(z)))
        u = pts[:, 0] * scale + np.where(z >= 0.0, -1.6, 1.6)
        v = pts[:, 1] * scale
        sc = ax.scatter(u, v, c=100 * rate, cmap="RdYlGn", vmin=0, vmax=100, s=40,
                        edgecolors="black", linewidths=0.4)  # fmt: skip
        for cx, label in ((-1.6, "z >= 0"), (1.6, "z < 0")):
            ax.plot(cx + math.sqrt(2.0) * np.cos(t), math.sqrt(2.0) * np.sin(t), color="grey",
                    linewidth=0.8)  # fmt: skip
            ax.text(cx, 1.6, label, ha="center", fontsize=9)
        ax.set_aspect("equal")
        ax.set_xlim(-3.2, 3.2)
        ax.set_ylim(-1.6, 1.8)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_title(f"{strategy}: goal axes, % found over angles and seeds", fontsize=10)
        fig.colorbar(sc, ax=ax, shrink=0.8, label="found [%]")
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    return buffer.getvalue()
