"""Plans as files: the ``reorient-plan`` JSON format, version 1.

The schema (every field is written; SI units, radians except fields ending in ``_deg``)::

    { "format": "reorient-plan", "version": 1, "success": bool,
      "model": {"xml", "object_body", "object_geom", "hand_joints", "contact_geoms"},
      "task": {"R_init", "x_init", "q_init", "R_goal", "x_goal", "phi_max_deg", "r_max",
               "segment_time", "sampler", "max_candidates", "seed",
               "friction_margin", "min_normal_force_N"},
      "stats": {"candidates", "tree_nodes", "intermediate_subgoals", "connect_calls",
                "failures", "direct_connection", "wall_time_s", "min_friction_margin"},
      "subgoals": [{"R", "x", "q"}, ...],          # the plan's chain, C_init first, goal last
      "tree": [{"parent", "R", "x", "q"}, ...],     # every node, parent -1 for C_init
      "trajectory": {"t", "segment", "object_quat", "object_pos", "q", "qd", "qdd",
                     "contact_points", "contact_forces", "torques"} }

``object_quat`` is (w, x, y, z) of the object frame in the base frame; ``contact_forces``
are the forces of each finger ON the object, in the base frame; a segment's first
sample repeats the previous segment's last time. A failed search has
``"success": false``, its stats and tree, ``subgoals`` = [C_init] and an empty
trajectory. Files are written atomically.

``task.friction_margin`` (the planner's reserve ``s``: planned forces satisfy
``|f_t| <= (1 - s) mu f_n``) and ``task.min_normal_force_N`` (the least planned normal
force) were added later; files without them are read as margin 0 and 0.1 N, the planner's
behaviour before. ``stats.min_friction_margin`` is the smallest ``1 - |f_t| / (mu f_n)``
over the plan's forces (null without a trajectory).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.atomic_io import atomic_open
from reorient.errors import PlanFileError
from reorient.subgoal_planner import Plan

FloatArray = NDArray[np.float64]

FORMAT = "reorient-plan"
VERSION = 1

TRAJECTORY_FIELDS = (
    "t", "segment", "object_quat", "object_pos", "q", "qd", "qdd",
    "contact_points", "contact_forces", "torques",
)  # fmt: skip


def _node(R: FloatArray, x: FloatArray, q: FloatArray) -> dict[str, Any]:
    return {"R": np.asarray(R).tolist(), "x": np.asarray(x).tolist(), "q": np.asarray(q).tolist()}


def _trajectory(plan: Plan) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {k: [] for k in TRAJECTORY_FIELDS}
    dT = plan.task.parameters.segment_time
    for index, seg in enumerate(plan.segments):
        s = seg.samples
        if s.forces_base is None or s.torques is None or s.qdd is None:
            raise PlanFileError(f"segment {index} has no dynamic pass; cannot write its forces")
        out["t"].extend((s.t + index * dT).tolist())
        out["segment"].extend([index] * len(s.t))
        out["object_quat"].extend(so3.matrix_to_quat(R).tolist() for R in s.R_base_object)
        out["object_pos"].extend(s.p_base_object.tolist())
        out["q"].extend(s.q.tolist())
        out["qd"].extend(s.qd.tolist())
        out["qdd"].extend(s.qdd.tolist())
        out["contact_points"].extend(s.contact_points.tolist())
        out["contact_forces"].extend(s.forces_base.tolist())
        out["torques"].extend(s.torques.tolist())
    return out


def min_friction_margin(plan: Plan) -> float | None:
    """Smallest ``1 - |f_t| / (mu f_n)`` over the plan's contact forces (model's mu)."""
    from reorient.contact_forces import friction_margins

    forces = [s.samples.forces_contact for s in plan.segments]
    arrays = [f for f in forces if f is not None and f.size]
    if not plan.success or not arrays:
        return None
    return float(min(friction_margins(f, plan.task.hand.friction).min() for f in arrays))


def plan_to_dict(plan: Plan) -> dict[str, Any]:
    """The plan as a JSON-ready dict in the ``reorient-plan`` v1 schema."""
    hand = plan.task.hand
    task = plan.task
    params = task.parameters
    weight = hand.object_mass * float(np.linalg.norm(hand.gravity))
    start = task.start
    stats = plan.stats
    chain_nodes = [plan.tree[i].config for i in plan.chain]
    return {
        "format": FORMAT,
        "version": VERSION,
        "success": bool(plan.success),
        "model": {
            "xml": hand.xml,
            "object_body": hand.object_body_name,
            "object_geom": hand.object_geom_name,
            "hand_joints": list(hand.joint_names),
            "contact_geoms": [hand.plate_geom_names[c.finger] for c in start.contacts],
        },
        "task": {
            "R_init": start.R_base_object.tolist(),
            "x_init": start.p_base_object.tolist(),
            "q_init": start.q.tolist(),
            "R_goal": np.asarray(task.R_base_goal).tolist(),
            "x_goal": np.asarray(task.p_base_goal).tolist(),
            "phi_max_deg": math.degrees(params.phi_max),
            "r_max": params.r_max,
            "segment_time": params.segment_time,
            "sampler": params.sampler,
            "max_candidates": params.max_candidates,
            "seed": plan.seed,
            "friction_margin": params.connect.friction_margin,
            "min_normal_force_N": params.connect.normal_force_bound(weight),
        },
        "stats": {
            "candidates": stats.candidates,
            "tree_nodes": stats.tree_nodes,
            "intermediate_subgoals": stats.intermediate_subgoals,
            "connect_calls": stats.connect_calls,
            "failures": dict(stats.failures),
            "direct_connection": stats.direct_connection,
            "wall_time_s": stats.wall_time_s,
            "min_friction_margin": min_friction_margin(plan),
        },
        "subgoals": [_node(c.R_base_object, c.p_base_object, c.q) for c in chain_nodes],
        "tree": [
            {
                "parent": n.parent,
                **_node(n.config.R_base_object, n.config.p_base_object, n.config.q),
            }
            for n in plan.tree
        ],
        "trajectory": _trajectory(plan) if plan.success else {k: [] for k in TRAJECTORY_FIELDS},
    }


def write_plan(path: str | os.PathLike[str], plan: Plan) -> Path:
    """Write ``plan`` to ``path`` atomically (temporary file, then rename)."""
    data = plan_to_dict(plan)
    with atomic_open(path, "w") as handle:
        json.dump(data, handle, allow_nan=False)
        handle.write("\n")
    return Path(path)


@dataclass(frozen=True)
class PlanFile:
    """A plan read back from a file, with its arrays as numpy arrays.

    Attributes:
        data: the raw JSON dict.
        success: the ``success`` field.
        t, segment: (N,) sample times [s] and segment indices.
        object_quat: (N, 4); object_pos: (N, 3); q, qd, qdd, torques: (N, n_joints);
        contact_points, contact_forces: (N, n_contacts, 3).
    """

    data: dict[str, Any]
    success: bool
    t: FloatArray
    segment: NDArray[np.int64]
    object_quat: FloatArray
    object_pos: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    contact_points: FloatArray
    contact_forces: FloatArray
    torques: FloatArray

    @property
    def model(self) -> dict[str, Any]:
        """The ``model`` section."""
        return self.data["model"]  # type: ignore[no-any-return]

    @property
    def task(self) -> dict[str, Any]:
        """The ``task`` section."""
        return self.data["task"]  # type: ignore[no-any-return]

    @property
    def stats(self) -> dict[str, Any]:
        """The ``stats`` section."""
        return self.data["stats"]  # type: ignore[no-any-return]

    @property
    def friction_margin(self) -> float:
        """The planner's friction reserve ``s`` (0 for files written before it existed)."""
        return float(self.task.get("friction_margin", 0.0))

    @property
    def min_normal_force(self) -> float:
        """The least planned normal force [N] (0.1 N for files written before it existed)."""
        return float(self.task.get("min_normal_force_N", 0.1))

    @property
    def n_samples(self) -> int:
        """Number of trajectory samples N."""
        return int(self.t.size)


def _require(mapping: Any, keys: tuple[str, ...], where: str) -> None:
    if not isinstance(mapping, dict):
        raise PlanFileError(f"{where} must be a JSON object")
    missing = [k for k in keys if k not in mapping]
    if missing:
        raise PlanFileError(f"{where} is missing {', '.join(missing)}")


def _array(traj: dict[str, Any], name: str, shape_tail: tuple[int, ...], n: int) -> FloatArray:
    try:
        arr = np.asarray(traj[name], dtype=np.float64)
    except (TypeError, ValueError):
        raise PlanFileError(f"trajectory.{name} is not a numeric array") from None
    if n == 0:
        return arr.reshape((0, *shape_tail)) if arr.size == 0 else arr
    if (
        arr.ndim != 1 + len(shape_tail)
        or arr.shape[0] != n
        or (
            shape_tail
            and any(s != -1 and s != a for s, a in zip(shape_tail, arr.shape[1:], strict=True))
        )
    ):
        raise PlanFileError(
            f"trajectory.{name} has shape {arr.shape}, expected ({n}, ...{shape_tail})"
        )
    if not np.all(np.isfinite(arr)):
        raise PlanFileError(f"trajectory.{name} has non-finite values")
    return arr


def _field_array(value: Any, shape: tuple[int, ...], name: str) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise PlanFileError(f"{name} is not a numeric array") from None
    if arr.shape != shape or not np.all(np.isfinite(arr)):
        raise PlanFileError(f"{name} must be finite with shape {shape}, got shape {arr.shape}")
    return arr


def read_plan(path: str | os.PathLike[str]) -> PlanFile:
    """Read and check a plan file.

    Raises:
        PlanFileError: the file is missing, unreadable, not JSON (e.g. truncated), not a
            ``reorient-plan``, of another version, or lacks a field of the schema.
    """
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise PlanFileError(f"plan file {str(p)!r} does not exist") from None
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise PlanFileError(f"cannot read plan file {str(p)!r}: {exc.__class__.__name__}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanFileError(
            f"plan file {str(p)!r} is not valid JSON (truncated?): {exc.msg} at line {exc.lineno}"
        ) from None
    return plan_from_dict(data, str(p))


def plan_from_dict(data: Any, name: str = "plan") -> PlanFile:
    """Check a plan's JSON dict against the schema and wrap it as a :class:`PlanFile`."""
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise PlanFileError(f"{name!r} is not a {FORMAT} file")
    if data.get("version") != VERSION:
        raise PlanFileError(
            f"{name!r} has {FORMAT} version {data.get('version')!r}; expected {VERSION}"
        )
    _require(data, ("success", "model", "task", "stats", "subgoals", "tree", "trajectory"), "plan")
    _require(data["model"], ("xml", "object_body", "object_geom", "hand_joints", "contact_geoms"),
             "model")  # fmt: skip
    task_keys = ("R_init", "x_init", "q_init", "R_goal", "x_goal", "phi_max_deg", "r_max",
                 "segment_time", "sampler", "max_candidates", "seed")  # fmt: skip
    _require(data["task"], task_keys, "task")
    stats_keys = ("candidates", "tree_nodes", "intermediate_subgoals", "connect_calls",
                  "failures", "direct_connection", "wall_time_s")  # fmt: skip
    _require(data["stats"], stats_keys, "stats")
    _require(data["trajectory"], TRAJECTORY_FIELDS, "trajectory")
    if not isinstance(data["success"], bool):
        raise PlanFileError(f"success must be true or false, got {data['success']!r}")
    model = data["model"]
    if not isinstance(model["xml"], str):
        raise PlanFileError("model.xml must be a string of MJCF")
    for key in ("hand_joints", "contact_geoms"):
        if not isinstance(model[key], list) or not all(isinstance(v, str) for v in model[key]):
            raise PlanFileError(f"model.{key} must be a list of names")
    nq = len(model["hand_joints"])
    nc = len(model["contact_geoms"])
    task = data["task"]
    for key, shape in (("R_init", (3, 3)), ("x_init", (3,)), ("q_init", (nq,)),
                       ("R_goal", (3, 3)), ("x_goal", (3,))):  # fmt: skip
        _field_array(task[key], shape, f"task.{key}")
    for key in ("phi_max_deg", "r_max", "segment_time"):
        if isinstance(task[key], bool) or not isinstance(task[key], (int, float)):
            raise PlanFileError(f"task.{key} must be a number, got {task[key]!r}")
    for key, low, high in (("friction_margin", 0.0, 1.0), ("min_normal_force_N", 0.0, math.inf)):
        value = task.get(key, 0.0)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            low <= value < high
        ):
            raise PlanFileError(f"task.{key} must be a number in [{low}, {high}), got {value!r}")
    if not task["segment_time"] > 0:
        raise PlanFileError(f"task.segment_time must be > 0, got {task['segment_time']!r}")
    for key, entries in (("subgoals", data["subgoals"]), ("tree", data["tree"])):
        if not isinstance(entries, list) or not entries:
            raise PlanFileError(f"{key} must be a non-empty list")
        for i, node in enumerate(entries):
            _require(node, ("R", "x", "q") + (("parent",) if key == "tree" else ()), f"{key}[{i}]")
            _field_array(node["R"], (3, 3), f"{key}[{i}].R")
            _field_array(node["x"], (3,), f"{key}[{i}].x")
            _field_array(node["q"], (nq,), f"{key}[{i}].q")
    traj = data["trajectory"]
    n = len(traj["t"]) if isinstance(traj["t"], list) else -1
    if n < 0:
        raise PlanFileError("trajectory.t must be a list")
    if n == 0 and any(len(traj[k]) for k in TRAJECTORY_FIELDS if isinstance(traj[k], list)):
        raise PlanFileError("trajectory.t is empty but other trajectory arrays are not")
    return PlanFile(
        data=data,
        success=data["success"],
        t=_array(traj, "t", (), n),
        segment=_array(traj, "segment", (), n).astype(np.int64),
        object_quat=_array(traj, "object_quat", (4,), n),
        object_pos=_array(traj, "object_pos", (3,), n),
        q=_array(traj, "q", (nq,), n),
        qd=_array(traj, "qd", (nq,), n),
        qdd=_array(traj, "qdd", (nq,), n),
        contact_points=_array(traj, "contact_points", (nc, 3), n),
        contact_forces=_array(traj, "contact_forces", (nc, 3), n),
        torques=_array(traj, "torques", (nq,), n),
    )
