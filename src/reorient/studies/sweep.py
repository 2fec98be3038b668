"""Parameter sweeps: a grid of planner settings x seeds, planned as independent tasks.

A sweep is described by a TOML file::

    name = "phi_max and r_max"      # optional, shown in the summary
    seeds = 3                       # seeds 0..2, or a list: seeds = [0, 5, 9]
    simulate = false                # also execute every found plan in MuJoCo

    [grid]                          # every key optional; a value or a list of values
    model = ["paper"]               # "paper" (the packaged model) or MJCF files (relative
                                    #   to the spec's folder)
    phi_max_deg = [20, 30]
    r_max = [0.01, 0.03]            # [m]
    sampler = ["paper", "haar"]
    strategy = ["paper"]
    goal_angle_deg = [30]
    goal_axis = [[-0.5, 0.5, 0.7071067811865476]]
    max_candidates = [2000]

:func:`expand` turns it into one :class:`SweepPoint` per grid point and seed (the grid's
product in the order of :data:`GRID_KEYS`, seeds innermost). :class:`SweepTask` plans one
point (GENERATE_SUBGOAL on the paper's task with the point's parameters, then
``reorient validate``'s checks, optionally the simulation: :func:`reorient.studies.bench.run_trial`
with the point's goal and model); it carries the models as text
(MJCF with included files and assets), so workers on other machines need no model files,
and builds each model once per worker. :func:`summarize` groups the rows by grid point and
by each parameter.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import statistics
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from reorient.errors import ReorientError
from reorient.model.hand_model import HandModel
from reorient.search.sampling import ROTATION_METHODS
from reorient.search.subgoal_planner import DEFAULT_MAX_CANDIDATES, PAPER_GOAL_AXIS, paper_task
from reorient.studies.bench import Scenario, run_trial

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

#: The model name that means the packaged paper's hand and sphere.
PAPER_MODEL = "paper"

#: Grid parameters, in the order the grid is expanded, with the paper's values as defaults.
GRID_DEFAULTS: dict[str, Any] = {
    "model": PAPER_MODEL,
    "phi_max_deg": 30.0,
    "r_max": 0.03,
    "sampler": "paper",
    "strategy": "paper",
    "goal_angle_deg": 30.0,
    "goal_axis": tuple(PAPER_GOAL_AXIS),
    "max_candidates": DEFAULT_MAX_CANDIDATES,
}
GRID_KEYS = tuple(GRID_DEFAULTS)
TOP_KEYS = ("name", "seeds", "simulate", "grid")


def available_strategies() -> tuple[str, ...]:
    """The planner's strategies: those it declares, else only the paper's."""
    import reorient.search.subgoal_planner as planner

    return tuple(getattr(planner, "STRATEGY_NAMES", ("paper",)))


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep: the values of each grid parameter and the seeds.

    Attributes:
        name: shown in the summary.
        grid: per key of :data:`GRID_KEYS`, its values (at least one each).
        seeds: the planner's seeds.
        simulate: also execute found plans in MuJoCo.
        base_dir: the folder model paths are relative to.
    """

    name: str
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    seeds: tuple[int, ...]
    simulate: bool = False
    base_dir: str = "."

    def values(self, key: str) -> tuple[Any, ...]:
        """The values of grid parameter ``key``."""
        return dict(self.grid)[key]

    def varied(self) -> list[str]:
        """The grid parameters with more than one value."""
        return [k for k, v in self.grid if len(v) > 1]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {
            "name": self.name,
            "grid": {k: [list(x) if isinstance(x, tuple) else x for x in v] for k, v in self.grid},
            "seeds": list(self.seeds),
            "simulate": self.simulate,
        }


@dataclass(frozen=True)
class SweepPoint:
    """One task of a sweep: a grid point and a seed (angles in degrees, lengths in m)."""

    model: str
    phi_max_deg: float
    r_max: float
    sampler: str
    strategy: str
    goal_angle_deg: float
    goal_axis: tuple[float, float, float]
    max_candidates: int
    seed: int
    simulate: bool = False

    def parameters(self) -> dict[str, Any]:
        """The grid parameters of this point (no seed), JSON-ready."""
        out = {k: getattr(self, k) for k in GRID_KEYS}
        out["goal_axis"] = list(self.goal_axis)
        return out


# ---------------------------------------------------------------------------- the spec


def _number(key: str, value: Any, low: float, high: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ReorientError(f"sweep grid {key}: expected a number, got {value!r}")
    v = float(value)
    if not (math.isfinite(v) and low <= v <= high):
        raise ReorientError(f"sweep grid {key}: {value!r} is outside [{low:g}, {high:g}]")
    return v


def _check_value(key: str, value: Any) -> Any:
    """One grid value, checked and normalized (one-line errors naming what is allowed)."""
    if key == "model":
        if not isinstance(value, str) or not value:
            raise ReorientError(f"sweep grid model: expected 'paper' or a file name, got {value!r}")
        return value
    if key == "phi_max_deg" or key == "goal_angle_deg":
        return _number(key, value, 0.0, 180.0)
    if key == "r_max":
        return _number(key, value, 0.0, math.inf)
    if key == "sampler":
        if value not in ROTATION_METHODS:
            raise ReorientError(
                f"sweep grid sampler: unknown {value!r}; choose from {', '.join(ROTATION_METHODS)}"
            )
        return value
    if key == "strategy":
        strategies = available_strategies()
        if value not in strategies:
            raise ReorientError(
                f"sweep grid strategy: unknown {value!r}; available: {', '.join(strategies)}"
            )
        return value
    if key == "goal_axis":
        if not isinstance(value, list | tuple) or len(value) != 3:
            raise ReorientError(f"sweep grid goal_axis: expected [x, y, z], got {value!r}")
        axis = tuple(_number(key, c, -math.inf, math.inf) for c in value)
        if math.hypot(*axis) == 0.0:
            raise ReorientError("sweep grid goal_axis: the zero vector has no direction")
        return axis
    if key == "max_candidates":
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ReorientError(
                f"sweep grid max_candidates: expected an integer >= 1, got {value!r}"
            )
        return value
    raise AssertionError(key)


def _as_list(key: str, value: Any) -> list[Any]:
    if key == "goal_axis" and isinstance(value, list) and value and not isinstance(value[0], list):
        return [value]  # one axis given as [x, y, z]
    values = value if isinstance(value, list) else [value]
    if not values:
        raise ReorientError(f"sweep grid {key}: empty list")
    return values


def parse_spec(data: dict[str, Any], base_dir: str | Path = ".", name: str = "sweep") -> SweepSpec:
    """A :class:`SweepSpec` from the parsed TOML table (see the module's docstring).

    Raises:
        ReorientError: unknown keys (naming the known ones), bad values, no seeds.
    """
    unknown = sorted(set(data) - set(TOP_KEYS))
    if unknown:
        raise ReorientError(
            f"sweep spec: unknown key(s) {', '.join(unknown)}; known: {', '.join(TOP_KEYS)}"
        )
    grid_in = data.get("grid", {})
    if not isinstance(grid_in, dict):
        raise ReorientError("sweep spec: [grid] must be a table")
    unknown = sorted(set(grid_in) - set(GRID_KEYS))
    if unknown:
        raise ReorientError(
            f"sweep grid: unknown key(s) {', '.join(unknown)}; known: {', '.join(GRID_KEYS)}"
        )
    grid: list[tuple[str, tuple[Any, ...]]] = []
    for key in GRID_KEYS:
        raw = _as_list(key, grid_in[key]) if key in grid_in else [GRID_DEFAULTS[key]]
        values = tuple(_check_value(key, v) for v in raw)
        if len(set(values)) != len(values):
            raise ReorientError(f"sweep grid {key}: repeated values in {list(raw)!r}")
        grid.append((key, values))
    seeds_in = data.get("seeds", 1)
    if isinstance(seeds_in, int) and not isinstance(seeds_in, bool):
        if seeds_in < 1:
            raise ReorientError(
                f"sweep spec: seeds must be >= 1 (a count) or a list, got {seeds_in}"
            )
        seeds = tuple(range(seeds_in))
    elif isinstance(seeds_in, list) and seeds_in:
        if not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds_in):
            raise ReorientError(f"sweep spec: seeds must be integers >= 0, got {seeds_in!r}")
        if len(set(seeds_in)) != len(seeds_in):
            raise ReorientError(f"sweep spec: repeated seeds in {seeds_in!r}")
        seeds = tuple(seeds_in)
    else:
        raise ReorientError(f"sweep spec: seeds must be a count or a list, got {seeds_in!r}")
    simulate = data.get("simulate", False)
    if not isinstance(simulate, bool):
        raise ReorientError(f"sweep spec: simulate must be true or false, got {simulate!r}")
    title = data.get("name", name)
    if not isinstance(title, str):
        raise ReorientError(f"sweep spec: name must be a string, got {title!r}")
    return SweepSpec(title, tuple(grid), seeds, simulate, str(base_dir))


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a sweep's TOML file.

    Raises:
        ReorientError: missing, unreadable or malformed file, or a bad spec.
    """
    p = Path(path)
    if not p.is_file():
        raise ReorientError(f"sweep spec {p}: not found")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise ReorientError(f"sweep spec {p}: cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ReorientError(f"sweep spec {p}: malformed TOML: {exc}") from None
    return parse_spec(data, p.parent, name=p.stem)


def expand(spec: SweepSpec) -> list[SweepPoint]:
    """Every (grid point, seed) of ``spec``: the grid's product, seeds innermost."""
    lists = [spec.values(k) for k in GRID_KEYS]
    return [
        SweepPoint(**dict(zip(GRID_KEYS, combo, strict=True)), seed=seed, simulate=spec.simulate)
        for combo in itertools.product(*lists)
        for seed in spec.seeds
    ]


def load_models(spec: SweepSpec) -> tuple[tuple[str, str], ...]:
    """Every model of ``spec``, self-contained, each checked by building its task once.

    Returns:
        ``((name, model_json), ...)`` for :class:`SweepTask`: the JSON text of the model's
        plan-file section (MJCF with its included files and assets,
        :meth:`HandModel.plan_model`), which rebuilds it anywhere.

    Raises:
        ReorientError: a missing or malformed model file, or a model the paper's task
            cannot be set up on (the message names the file).
    """
    out = []
    for name in spec.values("model"):
        if name == PAPER_MODEL:
            hand = HandModel.default()
        else:
            path = Path(name) if Path(name).is_absolute() else Path(spec.base_dir) / name
            hand = HandModel.from_xml_path(path)
        paper_task(hand)  # the initial grasp and the goal exist on this model
        out.append((name, json.dumps(hand.plan_model(), sort_keys=True)))
    return tuple(out)


# ---------------------------------------------------------------------------- the task


def scenario_of(point: SweepPoint) -> Scenario:
    """The bench :class:`~reorient.studies.bench.Scenario` of a sweep point's planner parameters.

    The strategy is passed when the scenario (the planner) has one; otherwise only the
    paper's is accepted.
    """
    kwargs: dict[str, Any] = {
        "name": point.model,
        "r_max": point.r_max,
        "sampler": point.sampler,
        "phi_max_deg": point.phi_max_deg,
        "max_candidates": point.max_candidates,
    }
    if "strategy" in {f.name for f in dataclasses.fields(Scenario)}:
        kwargs["strategy"] = point.strategy
    elif point.strategy != "paper":
        raise ReorientError(f"strategy {point.strategy!r} is not available; available: paper")
    return Scenario(**kwargs)


class SweepTask:
    """The executor's task function of a sweep: ``task(point) -> row``.

    Carries the models as text (sent once to each worker); builds every model once per
    worker, in :meth:`prepare` (before the first task's timer starts), and never pickles a
    built model. :meth:`fingerprint` puts the point's model's content into its key in the
    results file, so an edited model file reruns its points.

    Args:
        models: ``((name, model_json), ...)`` from :func:`load_models`.
    """

    def __init__(self, models: Sequence[tuple[str, str]]) -> None:
        self.models = tuple((str(n), str(x)) for n, x in models)
        self._hands: dict[str, HandModel] = {}
        self._digests: dict[str, str] = {}

    def hand(self, name: str) -> HandModel:
        """The built model ``name`` (built at the first call in this process)."""
        hand = self._hands.get(name)
        if hand is None:
            text = dict(self.models).get(name)
            if text is None:
                known = ", ".join(n for n, _ in self.models)
                raise ReorientError(f"model {name!r} is not in this sweep; it has {known}")
            hand = HandModel.from_plan_model(json.loads(text), source=f"sweep model {name}")
            self._hands[name] = hand
        return hand

    def prepare(self) -> None:
        """Build every model of the sweep and load CONNECT's kernels (once per worker)."""
        from reorient.studies.bench import prepare_worker

        for name, _ in self.models:
            self.hand(name)
        if self.models:
            prepare_worker(self.hand(self.models[0][0]))

    def fingerprint(self, point: SweepPoint) -> str:
        """The content hash of the point's model (its plan-file section, as shipped)."""
        digest = self._digests.get(point.model)
        if digest is None:
            from reorient.studies.executor import content_digest

            digest = content_digest(dict(self.models).get(point.model, ""))
            self._digests[point.model] = digest
        return digest

    def check_result(self, point: SweepPoint, result: Any) -> str | None:
        """What is wrong with a row read back from a results file, or None."""
        from reorient.studies.bench import check_trial_row
        from reorient.studies.executor import check_fields

        problem = check_fields(result, dict.fromkeys(GRID_KEYS, object)) or check_trial_row(
            result, point.seed, point.simulate
        )
        if problem is not None:
            return problem
        if {k: result[k] for k in GRID_KEYS} != point.parameters():
            return "result is of another grid point than this task"
        return None

    def __call__(self, point: SweepPoint) -> dict[str, Any]:
        goal = (point.goal_axis, math.radians(point.goal_angle_deg))
        row = run_trial(scenario_of(point), point.seed, point.simulate,
                        hand=self.hand(point.model), goal=goal)  # fmt: skip
        row.pop("scenario")
        return {**point.parameters(), **row}

    def __getstate__(self) -> dict[str, Any]:
        return {"models": self.models}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.models = state["models"]
        self._hands = {}
        self._digests = {}

    def __repr__(self) -> str:
        return f"SweepTask(models={[n for n, _ in self.models]!r})"


def describe_point(point: SweepPoint) -> dict[str, Any]:
    """What names a sweep's task in a report: its grid parameters and seed."""
    return point.parameters() | {"seed": point.seed}


# ---------------------------------------------------------------------------- the summary


def _median(values: Iterable[float]) -> float:
    vals = list(values)
    return statistics.median(vals) if vals else math.nan


def _mean(values: Iterable[float]) -> float:
    vals = list(values)
    return statistics.fmean(vals) if vals else math.nan


def value_label(value: Any) -> str:
    """A grid value as shown in tables and plots."""
    if isinstance(value, list | tuple):
        return "[" + ", ".join(f"{v:.3g}" for v in value) + "]"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def group_summary(rows: list[dict[str, Any]], failed: int = 0) -> dict[str, Any]:
    """Counts and times of a group of rows (``failed``: its tasks that have no row)."""
    found = [r for r in rows if r["success"]]
    return {
        "tasks": len(rows) + failed,
        "failed_tasks": failed,
        "found": len(found),
        "success_rate": len(found) / len(rows) if rows else math.nan,
        "mean_candidates": _mean(r["candidates"] for r in found),
        "mean_intermediate_subgoals": _mean(r["intermediate_subgoals"] for r in found),
        "all_valid": all(r["valid"] for r in found) if found else None,
        "median_wall_time_s": _median(r["wall_time_s"] for r in rows),
    }


#: Columns of the summary tables that do not depend on timing (same seeds, same values).
COUNT_COLUMNS = ("tasks", "failed_tasks", "found", "success_rate", "mean_candidates",
                 "mean_intermediate_subgoals", "all_valid")  # fmt: skip


def summarize(
    spec: SweepSpec, points: list[SweepPoint], rows: list[dict[str, Any] | None]
) -> dict[str, Any]:
    """Group the rows (None for a failed task) by grid point and by each varied parameter.

    Returns:
        ``{"points": [{parameters, summary}...], "by_parameter": {key: [{value, summary}]}}``.
    """
    by_point: dict[tuple[Any, ...], tuple[list[dict[str, Any]], list[int]]] = {}
    for point, row in zip(points, rows, strict=True):
        key = tuple(getattr(point, k) for k in GRID_KEYS)
        done, failed = by_point.setdefault(key, ([], [0]))
        if row is None:
            failed[0] += 1
        else:
            done.append(row)
    out_points = [
        {"parameters": dict(zip(GRID_KEYS, key, strict=True)),
         "summary": group_summary(done, failed[0])}  # fmt: skip
        for key, (done, failed) in by_point.items()
    ]
    by_parameter: dict[str, list[dict[str, Any]]] = {}
    pairs = list(zip(points, rows, strict=True))
    for name in spec.varied():
        groups = []
        for value in spec.values(name):
            selected = [r for p, r in pairs if getattr(p, name) == value]
            kept = [r for r in selected if r is not None]
            groups.append(
                {"value": value, "summary": group_summary(kept, len(selected) - len(kept))}
            )
        by_parameter[name] = groups
    return {"points": out_points, "by_parameter": by_parameter}


def _cell(value: Any, kind: str) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if kind == "pct":
        return f"{100 * value:.1f} %"
    if kind == "f1":
        return f"{value:.1f}"
    if kind == "f2":
        return f"{value:.2f}"
    if kind == "s":
        return f"{value:.3f} s"
    if kind == "yes":
        return "yes" if value else "NO"
    return str(value)


_COLUMNS = (
    ("tasks", "tasks", "d"),
    ("failed", "failed_tasks", "d"),
    ("success", "success_rate", "pct"),
    ("candidates", "mean_candidates", "f1"),
    ("subgoals", "mean_intermediate_subgoals", "f2"),
    ("valid", "all_valid", "yes"),
    ("median time", "median_wall_time_s", "s"),
)


def format_table(labels: list[str], header: str, summaries: list[dict[str, Any]]) -> str:
    """A text table: one row per label, the columns of :data:`_COLUMNS`."""
    w0 = max([len(header)] + [len(x) for x in labels]) + 2
    head = f"{header:<{w0}}" + "".join(f"{name:>12}" for name, _, _ in _COLUMNS)
    lines = [head, "-" * len(head)]
    for label, s in zip(labels, summaries, strict=True):
        lines.append(
            f"{label:<{w0}}" + "".join(f"{_cell(s[key], kind):>12}" for _, key, kind in _COLUMNS)
        )
    return "\n".join(lines)


def format_summary(spec: SweepSpec, summary: dict[str, Any], max_points: int = 40) -> str:
    """The summary tables: per varied parameter, and per grid point when there are few."""
    parts = []
    varied = spec.varied() or []
    for key in varied:
        groups = summary["by_parameter"][key]
        parts.append(format_table([value_label(g["value"]) for g in groups], key,
                                  [g["summary"] for g in groups]))  # fmt: skip
    points = summary["points"]
    if len(points) <= max_points:
        labels = [
            ", ".join(f"{k}={value_label(p['parameters'][k])}" for k in varied) or "all"
            for p in points
        ]
        parts.append(format_table(labels, "grid point", [p["summary"] for p in points]))
    return "\n\n".join(parts)


def plot_parameters(spec: SweepSpec, summary: dict[str, Any], out_dir: Path) -> list[Path]:
    """One PNG per varied parameter: success rate and median plan time against its values."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from reorient.atomic_io import atomic_write

    written = []
    for key in spec.varied():
        groups = summary["by_parameter"][key]
        labels = [value_label(g["value"]) for g in groups]
        x = list(range(len(groups)))
        success = [100 * g["summary"]["success_rate"] for g in groups]
        times = [g["summary"]["median_wall_time_s"] for g in groups]
        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.4))
        ax1.bar(x, success, color="tab:blue")
        ax1.set_ylim(0, 105)
        ax1.set_ylabel("plans found [%]")
        ax2.plot(x, times, "o-", color="tab:orange")
        ax2.set_ylabel("median plan time [s]")
        ax2.set_ylim(bottom=0)
        for ax in (ax1, ax2):
            ax.set_xticks(x, labels)
            ax.set_xlim(-0.5, len(x) - 0.5)
            ax.set_xlabel(key)
            ax.grid(alpha=0.3)
        fig.suptitle(f"{spec.name}: {key} ({len(spec.seeds)} seeds per grid point)")
        fig.tight_layout()
        path = out_dir / f"sweep_{key}.png"
        def write(handle: Any, fig: Any = fig) -> None:
            fig.savefig(handle, format="png", dpi=110)

        atomic_write(path, write, binary=True)
        plt.close(fig)
        written.append(path)
    return written
