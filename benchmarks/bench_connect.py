"""Cost of CONNECT on the paper's system: per integration step, per sample, per call.

Run: ``.venv/bin/python benchmarks/bench_connect.py [--segments 40] [--json]``

Prints, for random candidate segments of the paper's task (phi_max 30 deg, r_max 0.03 m,
from C_init), the cost of the kinematic pass per RK4 step (broken down into MuJoCo
kinematics, the compiled contact kernel, drift correction and checks), the dynamic pass
per sample, and whole CONNECT calls. Numbers are medians of repeated runs on this
machine; they are not assertions.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from collections.abc import Callable

import numpy as np

from reorient.connect import ConnectSettings, _KinematicPass, connect, kinematic_pass
from reorient.dynamics import dynamic_pass
from reorient.hand_model import HandModel
from reorient.sampling import make_rotation_sampler, sample_ball
from reorient.subgoal_planner import paper_task
from reorient.trajectory import ObjectTrajectory


def per_call_us(fn: Callable[[], object], repeat: int = 2000) -> float:
    """Median over 5 batches of the cost of one call [us]."""
    batches = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeat):
            fn()
        batches.append((time.perf_counter() - t0) / repeat * 1e6)
    return statistics.median(batches)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--segments", type=int, default=40)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    hand = HandModel.default()
    task = paper_task(hand)
    start = task.start
    settings = ConnectSettings(
        workspace_center=tuple(float(v) for v in start.p_base_object)  # type: ignore[arg-type]
    )
    rng = np.random.default_rng(0)
    sampler = make_rotation_sampler("paper", np.radians(30.0))
    goals = [
        (
            sampler.sample_around(rng, start.R_base_object),
            sample_ball(rng, start.p_base_object, 0.03),
        )
        for _ in range(args.segments)
    ]
    connect(hand, start, *goals[0], settings)  # compile / warm up
    # --- parts of one step, at a representative state
    R_B, x_B = goals[0]
    traj = ObjectTrajectory.between(start.R_base_object, start.p_base_object, R_B, x_B, 1.0)
    kp = _KinematicPass(hand, traj, start.contacts, settings)
    t = 0.4
    R, x, V = kp.pose(t)
    q, eta = start.q, start.eta
    ev = kp.evaluate(t, q, eta)
    parts = {
        "MuJoCo kinematics (set_state + 3 mj_jacBody)": per_call_us(
            lambda: (hand.set_state(q, R, x), hand.plate_kinematics())
        ),
        "one evaluation of eqs. (3)-(6) (incl. kinematics)": per_call_us(
            lambda: kp.evaluate(t, q, eta)
        ),
        "evaluation with cond(J_A)": per_call_us(lambda: kp.evaluate(t, q, eta, True)),
        "drift correction (gap step + re-projection)": per_call_us(
            lambda: kp.correct(t, q, eta, ev)
        ),
        "validity checks of one sample": per_call_us(
            lambda: kp.check(t, q, eta, ev, 0.0, 1, {}), 500
        ),
    }
    # --- whole kinematic passes and dynamic passes
    kin_times, kin_steps, dyn_times, dyn_samples, call_times = [], [], [], [], []
    kin_only = ConnectSettings(**{**settings.__dict__, "dynamics": False})
    for R_B, x_B in goals:
        traj = ObjectTrajectory.between(start.R_base_object, start.p_base_object, R_B, x_B, 1.0)
        t0 = time.perf_counter()
        kin = kinematic_pass(hand, start, traj, kin_only)
        kin_times.append(time.perf_counter() - t0)
        kin_steps.append(len(kin.samples.t) - 1)
        if kin.success:
            t0 = time.perf_counter()
            dynamic_pass(hand, kin, traj, settings)
            dyn_times.append(time.perf_counter() - t0)
            dyn_samples.append(len(kin.samples.t))
        t0 = time.perf_counter()
        connect(hand, start, R_B, x_B, settings)
        call_times.append(time.perf_counter() - t0)
    steps = sum(kin_steps)
    result = {
        "steps_per_segment": settings.steps,
        "parts_us": parts,
        "kinematic_pass_us_per_step": 1e6 * sum(kin_times) / max(steps, 1),
        "dynamic_pass_us_per_sample": 1e6 * sum(dyn_times) / max(sum(dyn_samples), 1),
        "connect_ms_median": 1e3 * statistics.median(call_times),
        "connect_ms_mean": 1e3 * statistics.fmean(call_times),
        "kinematically_valid_segments": f"{len(dyn_times)}/{len(goals)}",
    }
    if args.json:
        print(json.dumps(result, indent=1))
        return
    print(f"CONNECT on the paper's system ({len(goals)} random candidate segments from C_init,")
    print(f"RK4 with {settings.steps} steps per 1 s segment; medians on this machine)")
    for name, value in parts.items():
        print(f"  {name:52} {value:8.1f} us")
    print(f"  {'kinematic pass, per RK4 step (all included)':52} "
          f"{result['kinematic_pass_us_per_step']:8.1f} us")  # fmt: skip
    print(f"  {'dynamic pass, per sample':52} {result['dynamic_pass_us_per_sample']:8.1f} us")
    print(f"  {'CONNECT call (median / mean)':52} {result['connect_ms_median']:8.2f} / "
          f"{result['connect_ms_mean']:.2f} ms")  # fmt: skip
    print(f"  kinematically valid segments: {result['kinematically_valid_segments']}")


if __name__ == "__main__":
    main()
