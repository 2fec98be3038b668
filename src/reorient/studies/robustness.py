"""How wrong may the model be before a plan fails? (``reorient robustness``, issue 13).

A plan is executed in MuJoCo's physics many times, each time with the simulated world
different from the model it was planned for (:class:`reorient.execution.simulation.Perturbation`):
the object's mass (and inertia), the friction coefficient, the sphere's radius and its
centre of mass, noise on the joint sensors, a delay of the actuation and an error of the
object's start position. Every perturbation is drawn uniformly within bounds
(:class:`PerturbationBounds`) from one ``numpy.random.Generator`` seeded by the user, trial
after trial, so a seed gives the same trials whatever the number of processes.

The outcome is read at the thresholds of the in-hand reorientation benchmarks: a run
succeeds when the object was not dropped and its final orientation is within 0.1 rad (and,
looser, 0.4 rad) of R_goal.
"""

from __future__ import annotations

import functools
import json
import math
import statistics
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from reorient.errors import ReorientError
from reorient.execution.controllers import CONTROLLERS, DEFAULT_CONTROLLER
from reorient.execution.simulation import Perturbation, simulate_plan
from reorient.plans.plan_file import PlanFile, read_plan
from reorient.search.sampling import sample_ball
from reorient.studies.executor import (
    ExecutionReport,
    ExecutorOptions,
    check_fields,
    content_digest,
    execute,
    run_tasks,
)

#: Success thresholds on the final orientation error [rad] (in-hand reorientation benchmarks).
THRESHOLDS_RAD = (0.1, 0.4)


@dataclass(frozen=True)
class PerturbationBounds:
    """Bounds of the uniform draws of :func:`draw_perturbation`.

    Relative bounds are fractions (0.2 = 20 %), given as an interval ``(low, high)``;
    absolute ones are radii of balls or half-widths.

    Attributes:
        mass: interval of the relative mass error (mass and inertia scaled by ``1 + u``).
        friction: interval of the relative friction error (``mu (1 + u)``).
        size: interval of the radius error [m].
        com: radius of the ball the centre-of-mass offset is drawn in [m] (object frame).
        joint_noise: amplitude [rad] of the uniform joint-sensor noise (the same in every
            trial: a sensor's specification, not a draw).
        delay: interval ``[0, delay]`` of the actuation delay [s].
        start_error: radius of the ball the object's start offset is drawn in [m].
    """

    mass: tuple[float, float] = (0.0, 0.0)
    friction: tuple[float, float] = (0.0, 0.0)
    size: tuple[float, float] = (0.0, 0.0)
    com: float = 0.0
    joint_noise: float = 0.0
    delay: float = 0.0
    start_error: float = 0.0

    def __post_init__(self) -> None:
        for name in ("mass", "friction", "size"):
            low, high = getattr(self, name)
            if not (math.isfinite(low) and math.isfinite(high)):
                raise ReorientError(f"--{name} bounds must be finite, got {low!r}, {high!r}")
            if low > high:
                raise ReorientError(f"--{name} bounds must have low <= high, got {low}, {high}")
        for name in ("com", "joint_noise", "delay", "start_error"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0.0):
                flag = name.replace("_", "-")
                raise ReorientError(f"--{flag} must be finite and >= 0, got {value!r}")
        if self.mass[0] <= -1.0:
            raise ReorientError(
                f"--mass {self.mass[0]:g} makes the mass <= 0 (relative bound must be > -1)"
            )
        if self.friction[0] <= -1.0:
            raise ReorientError(
                f"--friction {self.friction[0]:g} makes the friction <= 0 "
                "(relative bound must be > -1)"
            )

    def check_radius(self, radius: float) -> None:
        """Raise if the size bounds make a sphere of ``radius`` [m] non-positive."""
        if radius + self.size[0] <= 0.0:
            raise ReorientError(
                f"--size {self.size[0]:g} m makes the radius <= 0 (the plan's sphere has "
                f"radius {radius:g} m)"
            )

    def describe(self) -> list[str]:
        """One readable line per bound."""

        def pct(b: tuple[float, float]) -> str:
            return f"[{100 * b[0]:+.1f} %, {100 * b[1]:+.1f} %]"

        return [
            f"mass         {pct(self.mass)} (inertia scaled with it)",
            f"friction     {pct(self.friction)}",
            f"radius       [{1e3 * self.size[0]:+.2f}, {1e3 * self.size[1]:+.2f}] mm",
            f"centre of mass within {1e3 * self.com:.2f} mm",
            f"joint noise  uniform +-{self.joint_noise:.4f} rad per reading",
            f"delay        [0, {1e3 * self.delay:.1f}] ms",
            f"start error  within {1e3 * self.start_error:.2f} mm",
        ]


def _uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    low, high = bounds
    return low if low == high else float(rng.uniform(low, high))


def draw_perturbation(rng: np.random.Generator, bounds: PerturbationBounds) -> Perturbation:
    """One trial's perturbation, uniform within ``bounds``.

    The draws always happen in the same order and number (mass, friction, radius, centre
    of mass, delay, start, noise seed), so that trial ``k`` depends only on the seed.
    """
    mass = 1.0 + _uniform(rng, bounds.mass)
    friction = 1.0 + _uniform(rng, bounds.friction)
    radius = _uniform(rng, bounds.size)
    com = sample_ball(rng, np.zeros(3), bounds.com) if bounds.com > 0 else np.zeros(3)
    delay = float(rng.uniform(0.0, bounds.delay)) if bounds.delay > 0 else 0.0
    start = (
        sample_ball(rng, np.zeros(3), bounds.start_error)
        if bounds.start_error > 0
        else np.zeros(3)
    )
    noise_seed = int(rng.integers(2**31))
    return Perturbation(
        mass_scale=mass,
        friction_scale=friction,
        radius_offset=radius,
        com_offset=(float(com[0]), float(com[1]), float(com[2])),
        joint_noise=bounds.joint_noise,
        delay=delay,
        start_offset=(float(start[0]), float(start[1]), float(start[2])),
        noise_seed=noise_seed,
    )


@dataclass(frozen=True)
class Trial:
    """One perturbed execution: the plan file, the controller, the perturbation."""

    plan_path: str
    plan_index: int
    trial: int
    controller: str
    perturbation: Perturbation
    hold_time: float = 0.0


@functools.lru_cache(maxsize=32)
def _plan(path: str) -> PlanFile:
    """Read each plan file once per process (workers run many trials of one plan)."""
    return read_plan(path)


def run_trial(trial: Trial) -> dict[str, Any]:
    """Simulate one trial; a JSON-ready row (its perturbation and its outcome)."""
    result = simulate_plan(
        _plan(trial.plan_path), trial.controller, hold_time=trial.hold_time,
        perturbation=trial.perturbation,
    )  # fmt: skip
    error_deg = result.final_orientation_error_deg
    return {
        "plan": trial.plan_path,
        "plan_index": trial.plan_index,
        "trial": trial.trial,
        "controller": trial.controller,
        "perturbation": trial.perturbation.to_dict(),
        "final_orientation_error_rad": math.radians(error_deg),
        "final_orientation_error_deg": error_deg,
        "final_position_error_m": result.final_position_error_m,
        "max_slip_speed_m_s": result.max_slip_speed_m_s,
        "max_friction_use": result.max_friction_use,
        "dropped": result.dropped,
        "contact_lost": result.contact_lost,
        "wall_time_s": result.wall_time_s,
    }


def make_trials(
    plan_paths: Sequence[str],
    bounds: PerturbationBounds,
    trials: int,
    seed: int,
    controller: str = DEFAULT_CONTROLLER,
    hold_time: float = 0.0,
) -> list[Trial]:
    """``trials`` perturbed executions of every plan, drawn from ``default_rng(seed)``.

    Plans are read (and checked) here: a missing, malformed or unsuccessful plan, or a size
    bound that makes its radius non-positive, raises before anything runs.
    """
    if controller not in CONTROLLERS:
        raise ReorientError(f"controller {controller!r} unknown; expected one of {CONTROLLERS}")
    if trials < 1:
        raise ReorientError(f"trials must be >= 1, got {trials}")
    for path in plan_paths:
        plan = _plan(path)
        if not plan.success or plan.n_samples < 2:
            raise ReorientError(f"plan {path!r} has no trajectory (the search was unsuccessful)")
        from reorient.model.hand_model import HandModel

        bounds.check_radius(HandModel.from_xml_string(plan.model["xml"]).object_radius)
    rng = np.random.default_rng(seed)
    return [
        Trial(path, i, k, controller, draw_perturbation(rng, bounds), hold_time)
        for i, path in enumerate(plan_paths)
        for k in range(trials)
    ]


#: The fields of a run's row that the summary and the report read, and their types
#: (checked when a results file is read back).
RUN_ROW_FIELDS: dict[str, type | tuple[type, ...]] = {
    "plan": str,
    "plan_index": int,
    "trial": int,
    "controller": str,
    "perturbation": dict,
    "final_orientation_error_rad": float,
    "final_orientation_error_deg": float,
    "final_position_error_m": float,
    "dropped": bool,
    "wall_time_s": float,
}


class RobustnessTask:
    """The executor's task function of a robustness run: :func:`run_trial` with hooks.

    Carries the sha256 of every plan file's content: part of each trial's key in a results
    file (:meth:`fingerprint`), so an edited plan file reruns its trials.

    Args:
        digests: ``{plan path: sha256 of its bytes}`` (:meth:`for_trials`).
    """

    def __init__(self, digests: dict[str, str]) -> None:
        self.digests = dict(digests)

    @classmethod
    def for_trials(cls, trials: Sequence[Trial]) -> RobustnessTask:
        """The task of ``trials``, hashing each plan file once.

        Raises:
            ReorientError: a plan file cannot be read.
        """
        digests: dict[str, str] = {}
        for path in dict.fromkeys(t.plan_path for t in trials):
            try:
                with open(path, "rb") as handle:
                    digests[path] = content_digest(handle.read())
            except OSError as exc:
                raise ReorientError(f"cannot read plan {path!r}: {exc.strerror or exc}") from None
        return cls(digests)

    def prepare(self) -> None:
        """Read every plan file once in this worker (before the first trial's timer)."""
        for path in self.digests:
            _plan(path)

    def fingerprint(self, item: Trial) -> str:
        """The content hash of the trial's plan file."""
        return self.digests.get(item.plan_path, "")

    def check_result(self, item: Trial, result: Any) -> str | None:
        """What is wrong with a run's row read back from a results file, or None."""
        problem = check_fields(result, RUN_ROW_FIELDS)
        if problem is not None:
            return problem
        named = (result["plan_index"], result["trial"], result["controller"])
        if named != (item.plan_index, item.trial, item.controller):
            return f"result is of the run {named}, not of this task"
        if result["perturbation"] != json.loads(json.dumps(item.perturbation.to_dict())):
            return "result has another perturbation than this task"
        return None

    def __call__(self, item: Trial) -> dict[str, Any]:
        return run_trial(item)

    def __repr__(self) -> str:
        return f"RobustnessTask({len(self.digests)} plan(s))"


def describe_trial(item: Trial) -> dict[str, Any]:
    """What names a run in a report: its plan file and trial number."""
    return {"plan": item.plan_path, "trial": item.trial}


def execute_robustness(
    trials: Sequence[Trial],
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
    options: ExecutorOptions | None = None,
    note: Callable[[str], None] | None = None,
) -> ExecutionReport[dict[str, Any]]:
    """Run the trials on ``jobs`` workers: the executor's whole report.

    Raises:
        RunAborted: the run could not go on (see :func:`reorient.studies.executor.execute`).
    """
    task = RobustnessTask.for_trials(trials)
    return execute(task, list(trials), jobs, progress, options=options, note=note)


def run_robustness(
    trials: Sequence[Trial],
    jobs: int = 1,
    progress: Callable[[int, int], None] | None = None,
    options: ExecutorOptions | None = None,
) -> list[dict[str, Any]]:
    """Run the trials on ``jobs`` processes (:func:`reorient.studies.executor.run_tasks`);
    ``options``
    chooses the backend (local or Ray), timeouts, retries and the results file."""
    return run_tasks(RobustnessTask.for_trials(trials), list(trials), jobs, progress,
                     options=options)  # fmt: skip


def summarize(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Success rates at :data:`THRESHOLDS_RAD`, drops, median and worst final error."""
    n = len(rows)
    errors = [r["final_orientation_error_rad"] for r in rows]
    out: dict[str, Any] = {
        "runs": n,
        "dropped": sum(1 for r in rows if r["dropped"]),
        "median_error_rad": statistics.median(errors) if errors else math.nan,
        "worst_error_rad": max(errors) if errors else math.nan,
    }
    out["median_error_deg"] = math.degrees(out["median_error_rad"])
    out["worst_error_deg"] = math.degrees(out["worst_error_rad"])
    for threshold in THRESHOLDS_RAD:
        ok = sum(
            1 for r in rows if not r["dropped"] and r["final_orientation_error_rad"] <= threshold
        )
        out[f"success_rate_{threshold:g}rad"] = ok / n if n else math.nan
    return out


def format_summary(summary: dict[str, Any], bounds: PerturbationBounds, controller: str) -> str:
    """A readable summary: the bounds, then the outcome."""
    lines = [f"controller {controller}; perturbations uniform within:"]
    lines += [f"  {line}" for line in bounds.describe()]
    lines.append(f"{summary['runs']} runs:")
    for threshold in THRESHOLDS_RAD:
        rate = summary[f"success_rate_{threshold:g}rad"]
        lines.append(f"  within {threshold:g} rad of the goal, not dropped  {100 * rate:6.1f} %")
    lines += [
        f"  dropped                                     {summary['dropped']:6d}",
        f"  median final orientation error              {summary['median_error_deg']:8.3f} deg",
        f"  worst final orientation error               {summary['worst_error_deg']:8.3f} deg",
    ]
    return "\n".join(lines)


def bounds_to_dict(bounds: PerturbationBounds) -> dict[str, Any]:
    """JSON-ready bounds."""
    return asdict(bounds)


#: (label, unit, how to read the perturbation's value from a row) of the report's panels.
_PANELS: tuple[tuple[str, str, Callable[[dict[str, Any]], float]], ...] = (
    ("mass error", "%", lambda p: 100 * (p["mass_scale"] - 1.0)),
    ("friction error", "%", lambda p: 100 * (p["friction_scale"] - 1.0)),
    ("radius error", "mm", lambda p: 1e3 * p["radius_offset_m"]),
    ("centre-of-mass offset", "mm", lambda p: 1e3 * float(np.linalg.norm(p["com_offset_m"]))),
    ("actuation delay", "ms", lambda p: 1e3 * p["delay_s"]),
    ("start error", "mm", lambda p: 1e3 * float(np.linalg.norm(p["start_offset_m"]))),
)


def plot_report(rows: Sequence[dict[str, Any]], path: Any, title: str = "") -> Any:
    """Final orientation error against each perturbation, one panel each, as PNG.

    Only perturbations that vary over the runs get a panel (all of them if none does).
    Dropped runs are drawn as red crosses; the 0.1 rad and 0.4 rad thresholds as lines.
    Written atomically with matplotlib's Agg canvas. Returns the path.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from reorient.atomic_io import atomic_write

    columns = [(label, unit, np.array([value(r["perturbation"]) for r in rows]))
               for label, unit, value in _PANELS]  # fmt: skip
    varying = [c for c in columns if c[2].size and np.ptp(c[2]) > 0.0] or columns
    n_cols = min(3, len(varying))
    n_rows = -(-len(varying) // n_cols)
    fig = Figure(figsize=(3.7 * n_cols, 3.0 * n_rows + 0.4), dpi=110)
    FigureCanvasAgg(fig)
    errors = np.array([r["final_orientation_error_deg"] for r in rows])
    dropped = np.array([bool(r["dropped"]) for r in rows])
    for j, (label, unit, x) in enumerate(varying):
        ax = fig.add_subplot(n_rows, n_cols, j + 1)
        ax.plot(x[~dropped], errors[~dropped], "o", ms=3, color="C0", alpha=0.7)
        if dropped.any():
            ax.plot(x[dropped], errors[dropped], "x", ms=5, color="C3", label="dropped")
            ax.legend(fontsize=7)
        for threshold in THRESHOLDS_RAD:
            ax.axhline(math.degrees(threshold), color="0.6", lw=0.8, ls="--")
        ax.set_yscale("log")
        ax.set_xlabel(f"{label} [{unit}]")
        ax.set_ylabel("final orientation error [deg]")
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return atomic_write(path, lambda handle: fig.savefig(handle, format="png"), binary=True)
