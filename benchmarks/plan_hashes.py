"""Hashes of the paper's task plans, seeds 0-5: the bit-for-bit proof that a change kept them.

    .venv/bin/python benchmarks/plan_hashes.py [--seeds 6] [--strategy paper]

Prints one line per seed: candidates, intermediate subgoals and the SHA-256 of every state
array of the plan (tree nodes, trajectory times, object pose, q, qd, qdd, contact points,
contact forces, torques), in their exact float64 bytes. Run it before and after a change on
the same machine and compare; wall times are left out (they differ run to run).
"""

from __future__ import annotations

import argparse
import hashlib

import numpy as np

from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import plan_to_dict
from reorient.search.subgoal_planner import generate_subgoal, paper_task

STATE_FIELDS = (
    "t", "object_quat", "object_pos", "q", "qd", "qdd",
    "contact_points", "contact_forces", "torques",
)  # fmt: skip


def plan_digest(data: dict) -> str:  # type: ignore[type-arg]
    """SHA-256 over the plan's tree and trajectory arrays (float64 bytes)."""
    h = hashlib.sha256()
    for node in data["tree"]:
        for key in ("R", "x", "q"):
            h.update(np.asarray(node[key], dtype=np.float64).tobytes())
        h.update(str(node["parent"]).encode())
    traj = data["trajectory"]
    for key in STATE_FIELDS:
        h.update(np.asarray(traj[key], dtype=np.float64).tobytes())
    h.update(np.asarray(traj["segment"], dtype=np.int64).tobytes())
    return h.hexdigest()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=6)
    args = parser.parse_args()
    hand = HandModel.default()
    for seed in range(args.seeds):
        plan = generate_subgoal(paper_task(hand), np.random.default_rng(seed), seed=seed)
        data = plan_to_dict(plan)
        print(
            f"seed {seed}: success {plan.success}, candidates {plan.stats.candidates}, "
            f"subgoals {plan.stats.intermediate_subgoals}, sha256 {plan_digest(data)}"
        )


if __name__ == "__main__":
    main()
