"""Plans as files: the ``reorient-plan`` JSON format, version 1.

The schema (every field is written; SI units, radians except fields ending in ``_deg``)::

    { "format": "reorient-plan", "version": 1, "success": bool,
      "model": {"xml", "object_body", "object_geom", "hand_joints", "contact_geoms",
                optional "assets": {file name: base64}, "keyframe", "torque_limit"},
      "task": {"R_init", "x_init", "q_init", "R_goal", "x_goal", "phi_max_deg", "r_max",
               "segment_time", "sampler", "max_candidates", "seed", "strategy",
               "friction_margin", "min_normal_force_N", "integration_steps",
               optional "nullspace_gain" (redundant hands only)},
      "stats": {"candidates", "tree_nodes", "intermediate_subgoals", "connect_calls",
                "failures", "direct_connection", "wall_time_s", "goal_blockers",
                "cost_before", "cost_after", "searches", "stages", "min_friction_margin"},
      "subgoals": [{"R", "x", "q"}, ...],          # the plan's chain, C_init first, goal last
      "tree": [{"parent", "R", "x", "q"}, ...],     # every node, parent -1 for C_init
      "trajectory": {"t", "segment", "object_quat", "object_pos", "q", "qd", "qdd",
                     "contact_points", "contact_forces", "torques"} }

The model is self-contained: ``xml`` names its mesh and texture files by bare names that are
keys of ``assets`` (absent when the model names no file), so a plan file copied alone rebuilds
it (:meth:`reorient.model.hand_model.HandModel.from_plan_model`). It is embedded without dead
weight (:func:`embedded_model`): meshes that only draw (every geom drawn with them has
``contype`` = ``conaffinity`` = 0, no pair, sensor or tendon names it, and it adds no mass) are
left out, their geoms replaced by invisible massless placeholders so that every geom keeps its
id, and the embedded model says so in its custom text ``reorient:left_out``
(:attr:`PlanFile.left_out`); the physics is checked to be the same bit for bit
(:func:`reorient.model.model_io.without_visual_meshes`). A LEAP hand's plan embeds 29 kB of
model instead of 8.1 MB of meshes (10.8 MB as base64).

``object_quat`` is (w, x, y, z) of the object frame in the base frame; ``contact_forces``
are the forces of each finger ON the object, in the base frame; a segment's first
sample repeats the previous segment's last time. A failed search has
``"success": false``, its stats and tree, ``subgoals`` = [C_init] and an empty
trajectory. Files are written atomically.

Determinism: the same seed, parameters and model give the same plan bit for bit; the file
differs only in ``stats.wall_time_s``, which ``write_plan(..., timing=False)`` (``reorient
plan --no-timing``) writes as null, making the file identical byte for byte.

Reading is the other way round: a plan file is untrusted data, checked field by field by
:mod:`reorient.plans.plan_schema` before any command uses it.

``task.strategy`` and the stats from ``goal_blockers`` on were added later, without a new
version: files without them still read (the strategy is then "paper"). ``stats.stages``
counts the guided search's stage goals, the goal included (1 for one tree and for the
paper's strategy; absent from older files). ``cost_before`` and
``cost_after`` map "duration" [s], "torque" [N^2 m^2 s] and "subgoals" to the plan's costs
as found and after shortcutting (empty objects when not computed).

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
from typing import TYPE_CHECKING, Any
from xml.etree import ElementTree

import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.atomic_io import atomic_open
from reorient.errors import PlanFileError
from reorient.model.model_io import CUSTOM_LEFT_OUT, ModelSource, without_visual_meshes
from reorient.plans import plan_schema
from reorient.search.subgoal_planner import Plan

if TYPE_CHECKING:
    from reorient.model.hand_model import HandModel

FloatArray = NDArray[np.float64]

FORMAT = plan_schema.FORMAT
VERSION = plan_schema.VERSION
TRAJECTORY_FIELDS = plan_schema.TRAJECTORY_FIELDS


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
    from reorient.connect.contact_forces import friction_margins

    forces = [s.samples.forces_contact for s in plan.segments]
    arrays = [f for f in forces if f is not None and f.size]
    if not plan.success or not arrays:
        return None
    return float(min(friction_margins(f, plan.task.hand.friction).min() for f in arrays))


def embedded_model(hand: HandModel) -> dict[str, Any]:
    """The ``model`` section of a plan of ``hand``: :meth:`HandModel.plan_model` without the
    meshes that only draw (:func:`reorient.model.model_io.without_visual_meshes`).

    A model without assets (the paper's hand) or whose meshes all collide or carry mass
    (the Allegro hand's) is embedded as it is, byte for byte.
    """
    section = hand.plan_model()
    if not hand.assets:
        return section
    lean, left_out = without_visual_meshes(ModelSource(hand.xml, hand.assets, hand.source))
    if left_out is None:
        return section
    section["xml"] = lean.xml
    if lean.assets:
        section["assets"] = lean.assets_to_json()
    else:
        section.pop("assets", None)
    return section


def plan_to_dict(plan: Plan, *, timing: bool = True) -> dict[str, Any]:
    """The plan as a JSON-ready dict in the ``reorient-plan`` v1 schema.

    Args:
        plan: the search's result.
        timing: write ``stats.wall_time_s``; False writes null there, and then the same
            plan (same seed, same parameters, same model) gives the same dict, and file,
            byte for byte: the wall time is the only field that depends on the machine.
    """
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
        "model": embedded_model(hand),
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
            "integration_steps": params.connect.steps,
            "seed": plan.seed,
            "strategy": params.strategy,
            "friction_margin": params.connect.friction_margin,
            "min_normal_force_N": params.connect.normal_force_bound(weight),
            # A redundant hand's null-space gain (absent for hands without a null space).
            **({"nullspace_gain": hand.nullspace_gain}
               if hand.n_joints > 3 * hand.n_fingers else {}),
        },
        "stats": {
            "candidates": stats.candidates,
            "tree_nodes": stats.tree_nodes,
            "intermediate_subgoals": stats.intermediate_subgoals,
            "connect_calls": stats.connect_calls,
            "failures": dict(stats.failures),
            "direct_connection": stats.direct_connection,
            "wall_time_s": stats.wall_time_s if timing else None,
            "goal_blockers": dict(stats.goal_blockers),
            "cost_before": dict(stats.cost_before),
            "cost_after": dict(stats.cost_after),
            "searches": stats.searches,
            "stages": stats.stages,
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


def write_plan(path: str | os.PathLike[str], plan: Plan, *, timing: bool = True) -> Path:
    """Write ``plan`` to ``path`` atomically (temporary file, then rename).

    Args:
        path: the output file (a symlink's target is written; see :mod:`reorient.atomic_io`).
        plan: the search's result.
        timing: see :func:`plan_to_dict`; False makes the file reproducible byte for byte.
    """
    data = plan_to_dict(plan, timing=timing)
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

    def hand(self, source: str = "embedded in the plan", xml: str | None = None) -> HandModel:
        """The plan's model, rebuilt from the file alone (its XML, assets and description).

        Args:
            source: how the model is named in messages.
            xml: a variant of the embedded XML to compile instead (e.g. a rendering copy).

        Raises:
            ModelError: the embedded model does not compile or lacks what it needs.
        """
        from reorient.model.hand_model import HandModel

        section = self.model if xml is None else {**self.model, "xml": xml}
        return HandModel.from_plan_model(section, source)

    @property
    def left_out(self) -> str | None:
        """What was left out of the embedded model (its visual meshes, so that it draws its
        colliding geoms only), None when it is the whole model (:func:`embedded_model`)."""
        xml = self.model.get("xml")
        if not isinstance(xml, str) or CUSTOM_LEFT_OUT not in xml:
            return None
        try:
            root = ElementTree.fromstring(xml)
        except ElementTree.ParseError:
            return None
        for text in root.iter("text"):
            if text.get("name") == CUSTOM_LEFT_OUT:
                return text.get("data")
        return None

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


def read_plan(path: str | os.PathLike[str], *, check_model: bool = True) -> PlanFile:
    """Read and check a plan file (every field, see :mod:`reorient.plans.plan_schema`).

    A plan file is data from anywhere: it is read only if it is a regular file of bounded
    size, and every field's type, shape, range and consistency is checked, as is its
    embedded model (self-contained, compiled from the string alone, its names the file's).

    Args:
        path: the plan file.
        check_model: also compile the embedded model and cross-check its names.

    Raises:
        PlanFileError: the file is missing, unreadable, not a regular file, not JSON (e.g.
            truncated), not a ``reorient-plan``, of another version, or breaks the schema;
            the message names the field.
    """
    data, name = plan_schema.read_plan_json(path)
    return plan_from_dict(data, name, check_model=check_model)


def plan_from_dict(data: Any, name: str = "plan", *, check_model: bool = True) -> PlanFile:
    """Check a plan's JSON dict against the schema and wrap it as a :class:`PlanFile`."""
    arrays = plan_schema.check_plan_dict(data, name, check_model=check_model)
    return PlanFile(data=data, success=bool(data["success"]), **arrays)
