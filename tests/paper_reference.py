"""The paper's plans, seeds 0-5, as a reference that holds on every CPU.

A plan of the paper's strategy is a sequence of decisions (which CONNECT calls succeed,
why each failed one failed, which tree node each candidate grew from, the chain) and the
float64 states those decisions produced. The decisions are compared exactly. The states
are not: NumPy's and SciPy's linear algebra run OpenBLAS, which picks its kernels by CPU
(``OPENBLAS_CORETYPE``), so the last bits of small solves and products differ from one CPU
to the next and a hash of the bytes holds on one machine only.

Measured on one x86-64 machine (AMD EPYC, AVX2) with the OpenBLAS core types it can run
(Prescott, Nehalem, Sandybridge, Haswell and its own Zen; ``--dump`` under each
``OPENBLAS_CORETYPE``, then ``--compare``): the decisions are identical, and the largest
state difference relative to the array's largest entry is 1.3e-14 (qd; q, eta, forces and
poses 6e-15 or less). The joint accelerations are the exception: ``qdd`` is a central
difference of the joint rates with a step of 1e-6 s (``dynamics.DIFFERENCE_STEP``), which
divides the rates' rounding by 2e-6 s: measured 1.7e-10, and the torques, ``M_H qdd +
h_H + J^T f``, inherit it (2.9e-11). :data:`RTOL` is 1e-9 for every array (a margin of
1e5 over the measured spread) and 1e-6 for ``qdd`` and ``torques`` (the same 1e-9 times
the difference's amplification, about 1e3; a margin of 6e3 over the measured spread); both
far below any change a code change makes.

The reference is small: per array, its shape, its largest absolute entry and
:data:`PROJECTIONS` random +-1 projections of its entries (signs from a fixed PCG64 seed,
which NumPy generates identically on every platform; sums by ``math.fsum``, exactly
rounded). If every entry is within ``RTOL * scale`` of the reference, every projection is
within ``n * RTOL * scale`` (``n`` entries): the bound the test uses. A change of one entry
by more than that moves every projection by the change.

Regenerate (after a deliberate change of the paper's plans), on any machine::

    .venv/bin/python tests/paper_reference.py --write
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from reorient.connect.checks import FailureReason
from reorient.model.hand_model import HandModel
from reorient.search import subgoal_planner
from reorient.search.subgoal_planner import Plan, generate_subgoal, paper_task

REFERENCE = Path(__file__).parent / "data" / "paper_plans.json"
SEEDS = range(6)
#: Relative tolerance on every state entry, against the array's largest |entry|.
RTOL = 1e-9
#: The tolerance of the arrays computed from the central difference (module docstring).
RTOL_DIFFERENCED = 1e-6
DIFFERENCED = ("qdd", "torques")


def tolerance(name: str) -> float:
    """The relative tolerance of the array ``name`` (``segment3.qdd``, ``nodes.q``)."""
    return RTOL_DIFFERENCED if name.rsplit(".", 1)[-1] in DIFFERENCED else RTOL

#: Random +-1 projections per array.
PROJECTIONS = 4
#: Seed of the projections' signs.
SIGN_SEED = 20261218

#: One letter per CONNECT outcome in the decision log ('.' a success).
OUTCOME_LETTER = {
    FailureReason.CONTACT_LEFT_PLATE: "p",
    FailureReason.JOINT_RANGE: "j",
    FailureReason.SINGULAR: "s",
    FailureReason.UNSOLVABLE: "u",
    FailureReason.CONTACT_LOST: "l",
    FailureReason.COLLISION: "c",
    FailureReason.WORKSPACE: "w",
    FailureReason.NO_FORCES: "f",
    FailureReason.TORQUE_LIMIT: "t",
    FailureReason.UNRESOLVED_STEP: "r",
}
#: Float fields of a segment's samples in the reference.
SAMPLE_FIELDS = (
    "t", "R_base_object", "p_base_object", "q", "qd", "qdd", "eta", "contact_points",
    "contact_frames", "V_object", "Vdot_object", "slip", "forces_base", "forces_contact",
    "torques",
)  # fmt: skip
NODE_FIELDS = ("R_base_object", "p_base_object", "q", "eta")


@contextmanager
def outcome_log() -> Iterator[list[str]]:
    """Record the outcome letter of every CONNECT call GENERATE_SUBGOAL makes."""
    log: list[str] = []
    real = subgoal_planner.connect

    def recorded(*args: Any) -> Any:
        result = real(*args)
        log.append("." if result.failure is None else OUTCOME_LETTER[result.failure.reason])
        return result

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(subgoal_planner, "connect", recorded)
        yield log


def paper_plan(hand: HandModel, seed: int) -> tuple[Plan, str]:
    """The paper's task planned with ``seed``, and its decision log."""
    with outcome_log() as log:
        found = generate_subgoal(paper_task(hand), np.random.default_rng(seed), seed=seed)
    return found, "".join(log)


def _signs(n: int) -> np.ndarray:
    rng = np.random.default_rng(SIGN_SEED)
    return 1.0 - 2.0 * rng.integers(0, 2, size=(PROJECTIONS, n)).astype(np.float64)


def fingerprint(a: Any) -> dict[str, Any]:
    """Shape, largest |entry| and the +-1 projections of one float array."""
    flat = np.ascontiguousarray(a, dtype=np.float64).ravel()
    signs = _signs(flat.size)
    return {
        "shape": list(np.shape(a)),
        "scale": float(np.max(np.abs(flat))) if flat.size else 0.0,
        "proj": [math.fsum((s * flat).tolist()) for s in signs],
    }


def states(found: Plan) -> dict[str, Any]:
    """Every float array of the plan: the tree nodes' configurations and the chain's
    segments' samples, by name."""
    out: dict[str, Any] = {}
    for name in NODE_FIELDS:
        out[f"nodes.{name}"] = np.array([getattr(n.config, name) for n in found.tree])
    for k, segment in enumerate(found.segments):
        for name in SAMPLE_FIELDS:
            value = getattr(segment.samples, name)
            if value is not None:
                out[f"segment{k}.{name}"] = value
    return out


def decisions(found: Plan, log: str) -> dict[str, Any]:
    """What a plan decided, compared exactly."""
    return {
        "success": found.success,
        "candidates": found.stats.candidates,
        "connect_log": log,
        "parents": [n.parent for n in found.tree],
        "chain": list(found.chain),
        "modes": ["".join(c.mode.value[0] for c in n.config.contacts) for n in found.tree],
        "sample_counts": [len(s.samples.t) for s in found.segments],
    }


def record(found: Plan, log: str) -> dict[str, Any]:
    return {
        "decisions": decisions(found, log),
        "states": {k: fingerprint(v) for k, v in states(found).items()},
    }


def state_mismatches(found: Plan, reference: dict[str, Any]) -> list[str]:
    """The state arrays of ``found`` outside the tolerance of ``reference`` (empty: within)."""
    now = states(found)
    wanted = reference["states"]
    bad: list[str] = []
    if sorted(now) != sorted(wanted):
        return [f"arrays {sorted(set(now) ^ set(wanted))} differ in presence"]
    for name, value in now.items():
        ref = wanted[name]
        got = fingerprint(value)
        if got["shape"] != ref["shape"]:
            bad.append(f"{name}: shape {got['shape']} != {ref['shape']}")
            continue
        scale = max(ref["scale"], 1e-300)
        rtol = tolerance(name)
        n = math.prod(ref["shape"])
        if abs(got["scale"] - ref["scale"]) > rtol * scale:
            bad.append(f"{name}: largest |entry| {got['scale']!r} != {ref['scale']!r}")
        for p, q in zip(got["proj"], ref["proj"], strict=True):
            if abs(p - q) > n * rtol * scale:
                bad.append(f"{name}: projection {p!r} != {q!r} (allowed {n * rtol * scale:.1e})")
                break
    return bad


def load_reference() -> dict[str, Any]:
    data: dict[str, Any] = json.loads(REFERENCE.read_text())
    return data


def _compare(paths: list[str]) -> None:  # pragma: no cover - a measurement helper
    """Largest relative difference per field between plans dumped by ``--dump``."""
    loaded = [np.load(p) for p in paths]
    first = loaded[0]
    for other, path in zip(loaded[1:], paths[1:], strict=True):
        worst: dict[str, float] = {}
        for key in first.files:
            a, b = first[key], other[key]
            if a.dtype.kind != "f":
                if not np.array_equal(a, b):
                    print(f"{path}: decision {key} differs")
                continue
            field = key.split(".")[-1]
            scale = float(np.max(np.abs(a))) or 1.0
            worst[field] = max(worst.get(field, 0.0), float(np.max(np.abs(a - b))) / scale)
        print(path, " ".join(f"{k} {v:.1e}" for k, v in sorted(worst.items())))


def main() -> None:  # pragma: no cover - run by hand
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help=f"write {REFERENCE.name}")
    parser.add_argument("--dump", metavar="NPZ", help="dump every state array to NPZ")
    parser.add_argument("--compare", nargs="+", metavar="NPZ", help="compare dumps")
    args = parser.parse_args()
    if args.compare:
        _compare(args.compare)
        return
    hand = HandModel.default()
    out: dict[str, Any] = {"rtol": RTOL, "rtol_differenced": RTOL_DIFFERENCED, "seeds": {}}
    dump: dict[str, Any] = {}
    for seed in SEEDS:
        found, log = paper_plan(hand, seed)
        out["seeds"][str(seed)] = record(found, log)
        for key, value in decisions(found, log).items():
            dump[f"{seed}.{key}"] = np.asarray(value)
        for key, value in states(found).items():
            dump[f"{seed}.{key}"] = value
        print(f"seed {seed}: candidates {found.stats.candidates}, calls {len(log)}")
    if args.dump:
        np.savez(args.dump, **dump)
    if args.write:
        REFERENCE.parent.mkdir(exist_ok=True)
        REFERENCE.write_text(json.dumps(out, indent=None, separators=(",", ":")) + "\n")
        print(f"wrote {REFERENCE} ({REFERENCE.stat().st_size} bytes)")


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    main()
