"""Costs of plans and shortcutting: fewer segments for the same re-orientation.

Costs (:func:`plan_costs`):

- ``duration``: the plan's duration, (number of segments) * dT [s];
- ``torque``: the integral over the plan of the squared joint torques,
  ``sum_segments integral_0^dT |tau(t)|^2 dt`` [N^2 m^2 s], by the trapezoidal rule on
  CONNECT's samples;
- ``subgoals``: the number of intermediate subgoals.

Shortcutting (:func:`shortcut_plan`). Because the contacts roll, the hand's configuration
at a pose depends on the object's path, so a segment cannot be cut out of a plan and the
rest kept: a shortcut from chain node i straight to the object pose of chain node j > i + 1
(or to the goal) reaches that pose with another hand configuration, and every later
segment is CONNECTed again from there, to the same object poses. A shortcut is kept only
when all of these CONNECTs pass (every validity condition, dynamics included), and, with
the ``torque`` cost, when the torque cost does not grow. A run of three or more segments
may also be replaced by two, through the pose midway (geodesic midpoint, mean position)
between the run's second and second-to-last subgoals. Longest jumps are tried first;
after a kept shortcut the search goes on from the next chain node of the new chain (the
jumps from the earlier ones were tried already on the same poses), until no shortcut is
kept.
The result never has more segments than the original. The new segments join the tree as
new nodes (their parents in the tree), so the plan stays a chain of a tree.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.connect.local_planner import ConnectResult, connect
from reorient.errors import ReorientError
from reorient.model.configuration import Configuration
from reorient.search.subgoal_planner import Plan, TreeNode, connect_settings

FloatArray = NDArray[np.float64]

#: The cost names of ``--cost``.
COSTS = ("duration", "torque", "subgoals")


def segment_torque_cost(segment: ConnectResult) -> float:
    """integral_0^dT |tau(t)|^2 dt of one segment [N^2 m^2 s] (trapezoidal rule)."""
    s = segment.samples
    if s.torques is None:
        raise ReorientError("a segment without its dynamic pass has no torques to cost")
    squared = np.sum(s.torques**2, axis=1)
    return float(np.sum(0.5 * (squared[1:] + squared[:-1]) * np.diff(s.t)))


def costs_of_segments(segments: list[ConnectResult], segment_time: float) -> dict[str, float]:
    """The three costs of a chain of ``segments`` (each of duration ``segment_time`` [s])."""
    return {
        "duration": len(segments) * segment_time,
        "torque": sum(segment_torque_cost(s) for s in segments),
        "subgoals": float(max(len(segments) - 1, 0)),
    }


def plan_costs(plan: Plan) -> dict[str, float]:
    """The costs of a found plan (see the module docstring)."""
    if not plan.success:
        raise ReorientError("an unsuccessful search has no plan to cost")
    return costs_of_segments(plan.segments, plan.task.parameters.segment_time)


def _midway(
    a: tuple[FloatArray, FloatArray], b: tuple[FloatArray, FloatArray]
) -> tuple[FloatArray, FloatArray]:
    """The pose halfway between two poses: the geodesic midpoint of the orientations and
    the midpoint of the positions."""
    R_a, x_a = a
    R_b, x_b = b
    return R_a @ so3.exp_map(0.5 * so3.log_map(R_a.T @ R_b)), 0.5 * (x_a + x_b)


def shortcut_plan(plan: Plan, cost: str = "duration", max_rounds: int = 20) -> Plan:
    """``plan`` with runs of subgoals replaced by fewer CONNECT segments (module docstring).

    Args:
        plan: a found plan.
        cost: "duration", "torque" or "subgoals"; with "torque" a shortcut must not raise
            the torque cost.
        max_rounds: at most this many shortcuts are kept.

    Returns:
        A plan whose chain has at most as many segments, every segment a passing CONNECT
        from the end of the one before; ``plan`` itself when nothing shortens it. Its
        stats count the extra CONNECT calls.
    """
    if cost not in COSTS:
        raise ReorientError(f"unknown cost {cost!r}; expected one of {', '.join(COSTS)}")
    if not plan.success:
        return plan
    hand = plan.task.hand
    settings = connect_settings(plan.task)
    dT = plan.task.parameters.segment_time
    tree = list(plan.tree)
    chain = list(plan.chain)
    calls = 0

    def tail_from(start: Configuration, poses: list[tuple[FloatArray, FloatArray]]) -> (
        list[ConnectResult] | None
    ):
        nonlocal calls
        out: list[ConnectResult] = []
        current = start
        for R, x in poses:
            calls += 1
            result = connect(hand, current, R, x, settings)
            if not result.success or result.end is None:
                return None
            out.append(result)
            current = result.end
        return out

    first = 0  # jumps from earlier chain nodes were tried on the same poses already
    for _ in range(max_rounds):
        segments = [s for i in chain[1:] if (s := tree[i].segment) is not None]
        current_cost = costs_of_segments(segments, dT)
        poses = [(tree[i].config.R_base_object, tree[i].config.p_base_object) for i in chain]
        n = len(chain) - 1  # the goal's position in the chain
        kept: tuple[int, list[ConnectResult]] | None = None
        for i in range(first, n - 1):
            for j in range(n, i + 1, -1):
                routes = [[poses[j], *poses[j + 1 :]]]
                if j - i >= 3:  # or through one pose midway between the run's inner subgoals
                    routes.append([_midway(poses[i + 1], poses[j - 1]), *routes[0]])
                for route in routes:
                    new = tail_from(tree[chain[i]].config, route)
                    if new is None:
                        continue
                    candidate = segments[:i] + new
                    if cost == "torque" and (
                        costs_of_segments(candidate, dT)["torque"] > current_cost["torque"]
                    ):
                        continue
                    kept = (i, new)
                    break
                if kept is not None:
                    break
            if kept is not None:
                break
        if kept is None:
            break
        i, new = kept
        parent = chain[i]
        new_chain = chain[: i + 1]
        for result in new:
            assert result.end is not None
            tree.append(TreeNode(parent, result.end, result))
            parent = len(tree) - 1
            new_chain.append(parent)
        chain = new_chain
        first = i + 1
    if chain == list(plan.chain):
        stats = replace(plan.stats, connect_calls=plan.stats.connect_calls + calls)
        return replace(plan, stats=stats)
    stats = replace(
        plan.stats,
        tree_nodes=len(tree),
        intermediate_subgoals=len(chain) - 2,
        connect_calls=plan.stats.connect_calls + calls,
    )
    return replace(plan, tree=tuple(tree), chain=tuple(chain), stats=stats)
