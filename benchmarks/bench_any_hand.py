"""The "any hand" targets (issue 12) on Menagerie's Allegro hand: grasp, plan, validate, simulate.

    .venv/bin/python benchmarks/bench_any_hand.py [--axes 8] [--angle 30] [--seed 0]
        [--max-candidates 2000] [--nullspace-gains 1] [--strategy paper] [--no-simulate]
        [--json OUT.json]

For each object (the scene's ellipsoid, and a sphere of radius 0.035 m and 0.1 kg in its
place): ``reorient grasp`` synthesizes a grasp (seed ``--seed``); then goals of ``--angle``
degrees about ``--axes`` axes drawn Haar-uniformly (a fixed seed, independent of the
planner's) are planned, every found plan is re-checked by ``reorient validate``'s checks and,
unless ``--no-simulate``, executed in MuJoCo. Prints found/total, median plan time, plans
valid, median final orientation error in simulation, drops, and the median over found plans
of the smallest distance of any joint to its range's nearest end (what the null-space
motion of ``--nullspace-gains``, a comma-separated list run side by side on the same goals,
keeps away from; 0 is the paper's pseudo-inverse solution). Needs the shared models
(``REORIENT_SHARED_MODELS`` or ``../shared/models``).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from reorient import cli
from reorient.connect.local_planner import PLAN_FRICTION_MARGIN, ConnectSettings
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import plan_from_dict, plan_to_dict
from reorient.plans.validation import validate_plan_file
from reorient.search.strategies import plan as plan_task
from reorient.search.subgoal_planner import STRATEGY_NAMES, PlannerParameters, paper_task

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from model_paths import ALLEGRO_SCENE  # noqa: E402

OBJECTS = {"ellipsoid": [], "sphere 0.035 m, 0.1 kg": ["--object-geom", "sphere:0.035",
                                                        "--object-mass", "0.1"]}  # fmt: skip
AXES_SEED = 20261215


def goal_axes(n: int) -> np.ndarray:
    """``n`` axes uniform on the sphere (Haar), from a fixed seed."""
    v = np.random.default_rng(AXES_SEED).normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def joint_margin_deg(hand: HandModel, q: np.ndarray) -> float:
    """Smallest distance of any joint to the nearer end of its range over ``q`` [deg]."""
    lo, hi = hand.joint_range[:, 0], hand.joint_range[:, 1]
    return math.degrees(float(np.min(np.minimum(q - lo, hi - q))))


def run_object(
    label: str, extra: list[str], args: argparse.Namespace, folder: Path, gain: float
) -> dict[str, Any]:
    grasp = folder / f"grasp_{len(extra)}.xml"
    argv = ["grasp", "--model", str(ALLEGRO_SCENE), "--torque-limit", "0.7",
            "--seed", str(args.seed), "--out", str(grasp), *extra]  # fmt: skip
    started = time.perf_counter()
    if cli.main(argv) != 0:
        return {"object": label, "grasp": False}
    grasp_s = time.perf_counter() - started
    hand = HandModel.from_xml_path(grasp, keyframe="grasp", torque_limit=0.7,
                                   nullspace_gain=gain)  # fmt: skip
    rows = []
    for axis in goal_axes(args.axes):
        parameters = PlannerParameters(
            r_max=0.01,
            max_candidates=args.max_candidates,
            connect=ConnectSettings(friction_margin=PLAN_FRICTION_MARGIN),  # as `reorient plan`
        )
        task = paper_task(hand, goal_axis=axis, goal_angle=math.radians(args.angle),
                          parameters=parameters)  # fmt: skip
        task = replace(task, parameters=replace(task.parameters, strategy=args.strategy))
        plan = plan_task(task, np.random.default_rng(args.seed), seed=args.seed)
        row: dict[str, Any] = {"axis": axis.tolist(), "success": plan.success,
                               "candidates": plan.stats.candidates,
                               "wall_time_s": plan.stats.wall_time_s,
                               "failures": dict(plan.stats.failures)}  # fmt: skip
        if plan.success:
            pf = plan_from_dict(plan_to_dict(plan))
            checks = validate_plan_file(pf)
            row["valid"] = all(c.passed for c in checks)
            row["joint_margin_deg"] = joint_margin_deg(hand, np.asarray(pf.q))
            row["failed_checks"] = [c.name for c in checks if not c.passed]
            if args.simulate:
                from reorient.execution.simulation import simulate_plan

                sim = simulate_plan(pf).to_dict()
                row["final_orientation_error_deg"] = sim["final_orientation_error_deg"]
                row["dropped"] = sim["dropped"]
        rows.append(row)
        print(f"  {label}: axis {np.round(axis, 2)} found {plan.success} "
              f"({plan.stats.candidates} candidates, {plan.stats.wall_time_s:.2f} s) "
              f"valid {row.get('valid')} {row.get('failed_checks', '')} "
              f"sim {row.get('final_orientation_error_deg')}",
              file=sys.stderr, flush=True)  # fmt: skip
    found = [r for r in rows if r["success"]]
    errors = [r["final_orientation_error_deg"] for r in found
              if "final_orientation_error_deg" in r]  # fmt: skip
    return {
        "object": label, "nullspace_gain": gain, "grasp": True, "grasp_s": grasp_s, "rows": rows,
        "median_joint_margin_deg": statistics.median(r["joint_margin_deg"] for r in found)
        if found else math.nan,
        "found": len(found), "goals": len(rows),
        "median_plan_time_s": statistics.median(r["wall_time_s"] for r in rows),
        "valid": sum(1 for r in found if r.get("valid")),
        "median_final_error_deg": statistics.median(errors) if errors else math.nan,
        "dropped": sum(1 for r in found if r.get("dropped")),
    }  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--axes", type=int, default=8)
    parser.add_argument("--angle", type=float, default=30.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-candidates", type=int, default=2000)
    parser.add_argument("--nullspace-gains", default="1",
                        help="comma-separated null-space gains, each run on the same goals")
    parser.add_argument("--strategy", choices=STRATEGY_NAMES, default="paper",
                        help="search strategy (default: paper, the issue's target run)")
    parser.add_argument("--no-simulate", dest="simulate", action="store_false")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    if not ALLEGRO_SCENE.is_file():
        sys.exit(f"bench_any_hand: {ALLEGRO_SCENE} not found (set REORIENT_SHARED_MODELS)")
    with tempfile.TemporaryDirectory() as tmp:
        gains = [float(g) for g in args.nullspace_gains.split(",")]
        results = [run_object(label, extra, args, Path(tmp), gain)
                   for label, extra in OBJECTS.items() for gain in gains]  # fmt: skip
    print(f"Allegro right hand, {args.angle:g} deg goals about {args.axes} Haar-uniform axes, "
          f"<= {args.max_candidates} candidates, seed {args.seed}, "
          f"strategy {args.strategy}")  # fmt: skip
    print(f"{'object':26}{'gain':>6}{'found':>8}{'median plan':>13}{'valid':>8}"
          f"{'median sim err':>16}{'dropped':>9}{'joint margin':>14}")  # fmt: skip
    for r in results:
        if not r["grasp"]:
            print(f"{r['object']:26}  no grasp")
            continue
        print(f"{r['object']:26}{r['nullspace_gain']:>6g}{r['found']:>5}/{r['goals']:<2}"
              f"{r['median_plan_time_s']:>11.3f} s"
              f"{r['valid']:>6}/{r['found']:<2}{r['median_final_error_deg']:>12.3f} deg"
              f"{r['dropped']:>9}{r['median_joint_margin_deg']:>10.2f} deg")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(results, indent=1, allow_nan=True))


if __name__ == "__main__":
    main()
