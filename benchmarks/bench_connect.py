"""Cost of CONNECT on the paper's system: per integration step, per sample, per call.

Run: ``.venv/bin/python benchmarks/bench_connect.py [--segments 200] [--json]``

Prints, for random candidate segments of the paper's task (phi_max 30 deg, r_max 0.03 m,
from C_init, as GENERATE_SUBGOAL draws them):

* the parts of one integration step, each timed in a compiled loop (the kinematic
  pass runs compiled, so Python-level timings would measure call overhead instead):
  MuJoCo's kinematics and Jacobians, the contact kernel of eqs. (3)-(6) (including the
  solve of eq. (6)), the drift correction, cond(J_A), the collision check;
* the kinematic pass per RK4 step, everything included (the steps redone in halves
  count as steps), and how many steps a 1 s segment took;
* the dynamic pass per sample (theta_ddot, wrench and inverse dynamics compiled, then
  the contact-force QP by quadprog);
* whole CONNECT calls.

Numbers are medians or means of repeated runs on this machine; they are not assertions.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import replace

import numpy as np
from numba import njit

from reorient.connect import kinematic_kernel as kk
from reorient.connect.dynamics import dynamic_pass
from reorient.connect.local_planner import ConnectSettings, connect, kinematic_pass
from reorient.connect.trajectory import ObjectTrajectory
from reorient.model.contact_kinematics import (
    ContactSystem,
    condition_kernel,
    geometry_kernel,
    rates_kernel,
)
from reorient.model.hand_model import HandModel
from reorient.model.mujoco_native import body_jacobians, closest_checked_pair, set_configuration
from reorient.search.sampling import make_rotation_sampler, sample_ball
from reorient.search.subgoal_planner import paper_task

REPEAT = 20000


@njit
def _loop_kinematics(n, h, q, R, x, bodies, jp, jr):  # type: ignore[no-untyped-def]
    for _ in range(n):
        set_configuration(h.model, h.data, h.qpos, h.hand_qpos, h.object_qpos, h.quat, q, R, x)
        body_jacobians(h.model, h.data, bodies, jp, jr)


@njit
def _loop_contact_kernel(n, h, sy, R, x, V, eta, jp, jr, out, J, jacp):  # type: ignore[no-untyped-def]
    for _ in range(n):
        rates_kernel(sy[0], sy[1], R, x, V, h.geom_xmat, h.geom_xpos, h.xpos, sy[2], sy[3], jp,
                     jr, h.hand_dofs, eta, out, J, jacp, False)  # fmt: skip


@njit
def _loop_evaluate(n, h, sy, traj, t, y, jp, jr, out, J, jacp, R, x, V):  # type: ignore[no-untyped-def]
    for _ in range(n):
        kk.evaluate(h.model, h.data, h.qpos, h.hand_qpos, h.object_qpos, h.quat, h.geom_xmat,
                    h.geom_xpos, h.xpos, h.hand_dofs, jp, jr, sy[0], sy[1], sy[2], sy[3], traj, t,
                    y, out, J, jacp, R, x, V, False)  # fmt: skip


@njit
def _loop_correction(n, h, sy, traj, t, y, out, jacp, R, x, V, gaps):  # type: ignore[no-untyped-def]
    nq = h.hand_dofs.shape[0]
    m = sy[0].shape[0]
    z = y.copy()
    for _ in range(n):
        z[:] = y
        kk._gap_step(out, jacp, nq, m, z)
        kk.object_pose(traj, t, R, x, V)
        set_configuration(h.model, h.data, h.qpos, h.hand_qpos, h.object_qpos, h.quat, z[:nq],
                          R, x)  # fmt: skip
        geometry_kernel(sy[0], sy[1], R, x, h.geom_xmat, h.geom_xpos, sy[2],
                        z[nq:].reshape(m, 5), gaps, 1)  # fmt: skip


@njit
def _loop_condition(n, J):  # type: ignore[no-untyped-def]
    acc = 0.0
    for _ in range(n):
        acc += condition_kernel(J)
    return acc


@njit
def _loop_collision(n, h):  # type: ignore[no-untyped-def]
    acc = 0
    for _ in range(n):
        acc += closest_checked_pair(h.model, h.data, h.geom_xpos, h.geom_rbound,
                                    h.checked_pairs, 0.0)[0]  # fmt: skip
    return acc


def _per_call_us(fn, *args) -> float:  # type: ignore[no-untyped-def]
    fn(10, *args)  # compile
    batches = []
    for _ in range(5):
        t0 = time.perf_counter()
        fn(REPEAT, *args)
        batches.append((time.perf_counter() - t0) / REPEAT * 1e6)
    return statistics.median(batches)


def step_parts(hand: HandModel, settings: ConnectSettings, R_B, x_B) -> dict[str, float]:  # type: ignore[no-untyped-def]
    """Cost [us] of each part of an integration step at a state 0.4 s into a segment."""
    start = paper_task(hand).start
    traj = ObjectTrajectory.between(start.R_base_object, start.p_base_object, R_B, x_B, 1.0)
    system = ContactSystem(hand, start.contacts)
    h = hand.native()
    sy = (system.kinds, system.static, system.finger_geoms, system.finger_bodies)
    n, nq = len(start.contacts), hand.n_joints
    jp, jr = hand.finger_kinematics(jacobians=False)[3:5]
    t = 0.4
    R, x = traj.pose(t)
    R = np.ascontiguousarray(R)
    V = traj.twist(t)
    y = np.concatenate((start.q, start.eta.ravel()))
    out = np.empty(nq + 29 * n)
    J = np.empty((system.n_rows, nq))
    jacp = np.empty((n, 3, nq))
    packed = traj.packed()
    kk.evaluate(h.model, h.data, h.qpos, h.hand_qpos, h.object_qpos, h.quat, h.geom_xmat,
                h.geom_xpos, h.xpos, h.hand_dofs, jp, jr, *sy, packed, t, y, out, J, jacp,
                R, x.copy(), V.copy(), False)  # fmt: skip
    bodies = system.finger_bodies
    eta = start.eta.copy()
    R2, x2, V2 = np.empty((3, 3)), np.empty(3), np.empty(6)
    return {
        "MuJoCo: qpos, mj_kinematics, mj_comPos, 3 mj_jacBody": _per_call_us(
            _loop_kinematics, h, start.q, R, x, bodies, jp, jr
        ),
        "contact kernel, eqs. (3)-(6) incl. the solve of (6)": _per_call_us(
            _loop_contact_kernel, h, sy, R, x, V, eta, jp, jr, out.copy(), J.copy(), jacp.copy()
        ),
        "one evaluation (trajectory + the two above)": _per_call_us(
            _loop_evaluate, h, sy, packed, t, y, jp, jr, out.copy(), J.copy(), jacp.copy(),
            R2, x2, V2,
        ),
        "drift correction (gap step + re-projection)": _per_call_us(
            _loop_correction, h, sy, packed, t, y, out, jacp, R2, x2, V2, np.empty(n)
        ),
        "cond(J_A) (eigenvalues of J_A^T J_A)": _per_call_us(_loop_condition, J),
        "collision check (33 geom pairs, mj_geomDistance)": _per_call_us(_loop_collision, h),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--segments", type=int, default=200)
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
    for goal in goals:  # compile / warm up both passes
        if connect(hand, start, *goal, settings).success:
            break
    parts = step_parts(hand, settings, *goals[0])
    kin_only = replace(settings, dynamics=False)
    kin_times, rk4_steps, full_segments_steps = [], 0, []
    dyn_times, dyn_samples, call_times = [], 0, []
    for R_B, x_B in goals:
        traj = ObjectTrajectory.between(start.R_base_object, start.p_base_object, R_B, x_B, 1.0)
        t0 = time.perf_counter()
        kin = kinematic_pass(hand, start, traj, kin_only)
        kin_times.append(time.perf_counter() - t0)
        rk4_steps += kin.integration_steps
        if kin.success:
            full_segments_steps.append(kin.integration_steps)
            t0 = time.perf_counter()
            dynamic_pass(hand, kin, traj, settings)
            dyn_times.append(time.perf_counter() - t0)
            dyn_samples += len(kin.samples.t)
        t0 = time.perf_counter()
        connect(hand, start, R_B, x_B, settings)
        call_times.append(time.perf_counter() - t0)
    result = {
        "steps_per_segment": settings.steps,
        "parts_us": parts,
        "kinematic_pass_us_per_rk4_step": 1e6 * sum(kin_times) / max(rk4_steps, 1),
        "rk4_steps_per_full_segment_mean": statistics.fmean(full_segments_steps or [0]),
        "rk4_steps_per_full_segment_max": max(full_segments_steps or [0]),
        "dynamic_pass_us_per_sample": 1e6 * sum(dyn_times) / max(dyn_samples, 1),
        "connect_ms_median": 1e3 * statistics.median(call_times),
        "connect_ms_mean": 1e3 * statistics.fmean(call_times),
        "kinematically_valid_segments": f"{len(dyn_times)}/{len(goals)}",
    }
    if args.json:
        print(json.dumps(result, indent=1))
        return
    print(f"CONNECT on the paper's system ({len(goals)} random candidate segments from C_init,")
    print(f"RK4 at {settings.steps} steps per 1 s segment, refined where needed; this machine)")
    print("parts of one step, each timed in a compiled loop:")
    for name, value in parts.items():
        print(f"  {name:56} {value:8.2f} us")
    print("whole passes:")
    print(f"  {'kinematic pass, per RK4 step (all included)':56} "
          f"{result['kinematic_pass_us_per_rk4_step']:8.1f} us")  # fmt: skip
    print(f"  {'RK4 steps of a segment that passes (mean / max)':56} "
          f"{result['rk4_steps_per_full_segment_mean']:8.1f} / "
          f"{result['rk4_steps_per_full_segment_max']}")  # fmt: skip
    print(f"  {'dynamic pass, per sample':56} {result['dynamic_pass_us_per_sample']:8.1f} us")
    print(f"  {'CONNECT call (median / mean)':56} {result['connect_ms_median']:8.3f} / "
          f"{result['connect_ms_mean']:.3f} ms")  # fmt: skip
    print(f"  kinematically valid segments: {result['kinematically_valid_segments']}")


if __name__ == "__main__":
    main()
