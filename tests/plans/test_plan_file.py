"""Tests of the ``reorient-plan`` v1 file: the schema of issue 5, round trips, atomic
writes and the errors of :func:`reorient.plans.plan_file.read_plan`."""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from cli_helpers import run_cli
from model_paths import ALLEGRO_SCENE, shared_models
from reorient import so3
from reorient.errors import PlanFileError, ReorientError
from reorient.model.hand_description import HandDescription, geom_label
from reorient.model.hand_model import HandModel
from reorient.model.model_io import (
    ModelSource,
    compile_model,
    left_out_note,
    load_mjcf,
    without_visual_meshes,
)
from reorient.plans import plan_file
from reorient.plans.plan_file import (
    TRAJECTORY_FIELDS,
    embedded_model,
    plan_from_dict,
    plan_to_dict,
    read_plan,
    write_plan,
)
from reorient.search.subgoal_planner import Plan, Task, generate_subgoal

TOP_KEYS = {"format", "version", "success", "model", "task", "stats", "subgoals", "tree",
            "trajectory"}  # fmt: skip
MODEL_KEYS = {"xml", "object_body", "object_geom", "hand_joints", "contact_geoms"}
TASK_KEYS = {"R_init", "x_init", "q_init", "R_goal", "x_goal", "phi_max_deg", "r_max",
             "segment_time", "sampler", "max_candidates", "seed", "strategy", "friction_margin",
             "min_normal_force_N", "integration_steps"}  # fmt: skip
STATS_KEYS = {"candidates", "tree_nodes", "intermediate_subgoals", "connect_calls", "failures",
              "direct_connection", "wall_time_s", "goal_blockers", "cost_before", "cost_after",
              "searches", "min_friction_margin"}  # fmt: skip
#: Fields added after version 1 was fixed (issues 11 and 13): written always, optional on
#: reading (older files lack them).
OPTIONAL_TASK_KEYS = {"strategy", "friction_margin", "min_normal_force_N", "integration_steps"}
OPTIONAL_STATS_KEYS = {"goal_blockers", "cost_before", "cost_after", "searches", "stages",
                       "min_friction_margin"}  # fmt: skip
TRAJECTORY_KEYS = {"t", "segment", "object_quat", "object_pos", "q", "qd", "qdd",
                   "contact_points", "contact_forces", "torques"}  # fmt: skip


@pytest.fixture(scope="module")
def data(paper_plan_path: Path) -> dict[str, Any]:
    """The fixture's plan file as raw JSON (read-only: tests copy before changing it)."""
    loaded: dict[str, Any] = json.loads(paper_plan_path.read_text())
    return loaded


@pytest.fixture(scope="module")
def failed_plan(paper_task: Task) -> Plan:
    """An unsuccessful search (candidate limit 1)."""
    task = replace(paper_task, parameters=replace(paper_task.parameters, max_candidates=1))
    for seed in range(20):
        plan = generate_subgoal(task, np.random.default_rng(seed), seed=seed)
        if not plan.success:
            return plan
    raise AssertionError("every seed found a plan with one candidate")


def _is_rotation(R: Any) -> bool:
    M = np.asarray(R, dtype=np.float64)
    return (
        M.shape == (3, 3)
        and np.allclose(M.T @ M, np.eye(3), atol=1e-12)
        and (abs(np.linalg.det(M) - 1.0) < 1e-12)
    )


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _write_json(path: Path, value: Any) -> Path:
    path.write_text(json.dumps(value))
    return path


# ---------------------------------------------------------------- schema


def test_top_level_and_sections_have_exactly_the_schema_keys(data: dict[str, Any]) -> None:
    assert set(data) == TOP_KEYS
    assert data["format"] == "reorient-plan"
    assert data["version"] == 1 and isinstance(data["version"], int)
    assert data["success"] is True
    assert set(data["model"]) == MODEL_KEYS
    assert set(data["task"]) == TASK_KEYS | OPTIONAL_TASK_KEYS
    assert set(data["stats"]) == STATS_KEYS | OPTIONAL_STATS_KEYS
    assert set(data["trajectory"]) == TRAJECTORY_KEYS == set(TRAJECTORY_FIELDS)
    assert all(set(node) == {"R", "x", "q"} for node in data["subgoals"])
    assert all(set(node) == {"parent", "R", "x", "q"} for node in data["tree"])


def test_model_section(data: dict[str, Any]) -> None:
    model = data["model"]
    assert isinstance(model["xml"], str) and "<mujoco" in model["xml"]
    assert isinstance(model["object_body"], str) and isinstance(model["object_geom"], str)
    assert len(model["hand_joints"]) == 9 and all(isinstance(n, str) for n in model["hand_joints"])
    assert len(set(model["hand_joints"])) == 9
    assert len(model["contact_geoms"]) == 3 and len(set(model["contact_geoms"])) == 3


def test_embedded_model_loads_on_its_own_and_its_names_match(data: dict[str, Any]) -> None:
    model = data["model"]
    m = mujoco.MjModel.from_xml_string(model["xml"])  # no file, no assets: self-contained
    obj = mujoco.mjtObj
    body = mujoco.mj_name2id(m, obj.mjOBJ_BODY, model["object_body"])
    assert body >= 0
    free = [j for j in range(m.njnt) if m.jnt_bodyid[j] == body]
    assert [m.jnt_type[j] for j in free] == [mujoco.mjtJoint.mjJNT_FREE]
    geom = mujoco.mj_name2id(m, obj.mjOBJ_GEOM, model["object_geom"])
    assert geom >= 0 and m.geom_bodyid[geom] == body
    joints = [mujoco.mj_name2id(m, obj.mjOBJ_JOINT, n) for n in model["hand_joints"]]
    assert min(joints) >= 0
    assert all(m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE for j in joints)
    assert m.nq == 7 + len(joints)
    geoms = [mujoco.mj_name2id(m, obj.mjOBJ_GEOM, n) for n in model["contact_geoms"]]
    assert min(geoms) >= 0 and all(m.geom_bodyid[g] != body for g in geoms)


def test_task_section(data: dict[str, Any], paper_plan: Plan) -> None:
    task = data["task"]
    assert _is_rotation(task["R_init"]) and _is_rotation(task["R_goal"])
    assert len(task["x_init"]) == 3 and len(task["x_goal"]) == 3
    assert len(task["q_init"]) == 9 and all(_is_number(v) for v in task["q_init"])
    assert task["phi_max_deg"] == pytest.approx(30.0, abs=1e-9)  # degrees, as its name says
    assert task["r_max"] == 0.03 and task["segment_time"] == 1.0
    assert task["sampler"] == "paper"
    assert isinstance(task["max_candidates"], int) and task["max_candidates"] >= 1
    assert task["seed"] == paper_plan.seed and isinstance(task["seed"], int)
    assert task["x_goal"] == task["x_init"]  # the paper's x_goal = x_init
    start = paper_plan.task.start
    assert task["q_init"] == start.q.tolist() and task["R_init"] == start.R_base_object.tolist()
    angle = so3.geodesic_angle(task["R_init"], task["R_goal"])
    assert angle == pytest.approx(math.radians(30.0), abs=1e-12)


def test_stats_section(data: dict[str, Any], paper_plan: Plan) -> None:
    s = data["stats"]
    for key in ("candidates", "tree_nodes", "intermediate_subgoals", "connect_calls"):
        assert isinstance(s[key], int) and not isinstance(s[key], bool) and s[key] >= 0
    assert isinstance(s["direct_connection"], bool)
    assert _is_number(s["wall_time_s"]) and s["wall_time_s"] > 0
    assert all(isinstance(k, str) and isinstance(v, int) for k, v in s["failures"].items())
    assert s["tree_nodes"] == len(data["tree"]) == len(paper_plan.tree)
    assert s["intermediate_subgoals"] == len(data["subgoals"]) - 2
    assert s["candidates"] == paper_plan.stats.candidates


def test_subgoals_are_the_chain_and_tree_has_parents(
    data: dict[str, Any], paper_plan: Plan
) -> None:
    task, subgoals, tree = data["task"], data["subgoals"], data["tree"]
    assert len(subgoals) == len(paper_plan.chain) >= 3
    first, last = subgoals[0], subgoals[-1]
    assert (first["R"], first["x"], first["q"]) == (task["R_init"], task["x_init"], task["q_init"])
    assert so3.geodesic_angle(last["R"], task["R_goal"]) <= 1e-9
    np.testing.assert_allclose(last["x"], task["x_goal"], rtol=0, atol=1e-9)
    assert tree[0]["parent"] == -1
    assert all(0 <= node["parent"] < i for i, node in enumerate(tree) if i > 0)
    for node in subgoals + tree:
        assert _is_rotation(node["R"]) and len(node["x"]) == 3 and len(node["q"]) == 9
    # Walking the parents from the last tree node gives the subgoals, in reverse.
    walk, i = [], len(tree) - 1
    while i >= 0:
        walk.append(i)
        i = tree[i]["parent"]
    assert [{k: tree[j][k] for k in ("R", "x", "q")} for j in reversed(walk)] == subgoals


def test_trajectory_shapes_and_order(data: dict[str, Any], paper_plan: Plan) -> None:
    traj = data["trajectory"]
    n = len(traj["t"])
    samples = [seg.samples for seg in paper_plan.segments]
    assert n == sum(len(s.t) for s in samples) > 0
    shapes = {"t": (n,), "segment": (n,), "object_quat": (n, 4), "object_pos": (n, 3),
              "q": (n, 9), "qd": (n, 9), "qdd": (n, 9), "torques": (n, 9),
              "contact_points": (n, 3, 3), "contact_forces": (n, 3, 3)}  # fmt: skip
    for key, shape in shapes.items():
        arr = np.asarray(traj[key], dtype=np.float64)
        assert arr.shape == shape, key
        assert np.all(np.isfinite(arr)), key
    np.testing.assert_allclose(np.linalg.norm(traj["object_quat"], axis=1), 1.0, atol=1e-12)
    t = np.asarray(traj["t"])
    segment = np.asarray(traj["segment"])
    assert all(isinstance(v, int) for v in traj["segment"])
    assert t[0] == 0.0 and np.all(np.diff(t) >= 0.0)
    n_segments = len(data["subgoals"]) - 1
    assert segment[0] == 0 and segment[-1] == n_segments - 1
    assert set(np.diff(segment).tolist()) == {0, 1}
    dT = data["task"]["segment_time"]
    assert t[-1] == pytest.approx(n_segments * dT, abs=1e-9)
    # A segment's first sample repeats the previous segment's last time (and pose).
    for k in np.flatnonzero(np.diff(segment)) + 1:
        assert t[k] == pytest.approx(t[k - 1], abs=1e-12)
        assert traj["q"][k] == traj["q"][k - 1]
        assert traj["object_pos"][k] == traj["object_pos"][k - 1]
    # Segment s starts at subgoal s and ends at subgoal s + 1.
    for s in range(n_segments):
        rows = np.flatnonzero(segment == s)
        np.testing.assert_allclose(traj["q"][rows[0]], data["subgoals"][s]["q"], atol=1e-12)
        np.testing.assert_allclose(traj["q"][rows[-1]], data["subgoals"][s + 1]["q"], atol=1e-12)
        np.testing.assert_allclose(
            so3.quat_to_matrix(traj["object_quat"][rows[-1]]),
            data["subgoals"][s + 1]["R"],
            atol=1e-12,
        )


def test_trajectory_values_are_the_plans_samples(data: dict[str, Any], paper_plan: Plan) -> None:
    traj = data["trajectory"]
    samples = [seg.samples for seg in paper_plan.segments]

    def stacked(name: str) -> Any:
        return np.concatenate([getattr(s, name) for s in samples])

    np.testing.assert_array_equal(traj["q"], stacked("q"))
    np.testing.assert_array_equal(traj["qd"], stacked("qd"))
    np.testing.assert_array_equal(traj["qdd"], stacked("qdd"))
    np.testing.assert_array_equal(traj["torques"], stacked("torques"))
    np.testing.assert_array_equal(traj["contact_points"], stacked("contact_points"))
    np.testing.assert_array_equal(traj["contact_forces"], stacked("forces_base"))
    np.testing.assert_array_equal(traj["object_pos"], stacked("p_base_object"))
    R = np.array([so3.quat_to_matrix(q) for q in traj["object_quat"]])
    np.testing.assert_allclose(R, stacked("R_base_object"), rtol=0, atol=1e-14)


def test_failed_plan_schema(failed_plan: Plan, tmp_path: Path) -> None:
    raw = json.loads(write_plan(tmp_path / "failed.json", failed_plan).read_text())
    assert set(raw) == TOP_KEYS and raw["success"] is False
    assert set(raw["stats"]) == STATS_KEYS | OPTIONAL_STATS_KEYS
    assert set(raw["task"]) == TASK_KEYS | OPTIONAL_TASK_KEYS
    assert raw["stats"]["min_friction_margin"] is None  # no trajectory
    assert len(raw["subgoals"]) == 1
    assert raw["subgoals"][0] == {k: raw["task"][f"{k}_init"] for k in ("R", "x", "q")}
    assert len(raw["tree"]) == raw["stats"]["tree_nodes"] >= 1
    assert raw["trajectory"] == {k: [] for k in TRAJECTORY_KEYS}


# ---------------------------------------------------------------- round trip


def test_round_trip_write_read(paper_plan: Plan, tmp_path: Path) -> None:
    path = write_plan(tmp_path / "plan.json", paper_plan)
    pf = read_plan(path)
    assert pf.data == json.loads(json.dumps(plan_to_dict(paper_plan)))
    assert pf.success is True
    segs = [s.samples for s in paper_plan.segments]
    assert pf.n_samples == sum(len(s.t) for s in segs)
    np.testing.assert_array_equal(pf.q, np.concatenate([s.q for s in segs]))
    np.testing.assert_array_equal(pf.contact_forces, np.concatenate([s.forces_base for s in segs]))
    assert pf.segment.dtype == np.int64 and pf.contact_points.shape == (pf.n_samples, 3, 3)
    assert pf.model["hand_joints"] == list(paper_plan.task.hand.joint_names)
    assert pf.task["seed"] == paper_plan.seed and pf.stats == pf.data["stats"]
    # Writing what was read gives the same bytes.
    again = tmp_path / "again.json"
    again.write_text(json.dumps(pf.data, allow_nan=False) + "\n")
    assert again.read_bytes() == path.read_bytes()


def test_round_trip_of_a_failed_plan(failed_plan: Plan, tmp_path: Path) -> None:
    pf = read_plan(write_plan(tmp_path / "failed.json", failed_plan))
    assert pf.success is False and pf.n_samples == 0
    assert pf.q.shape == (0, 9) and pf.contact_forces.shape == (0, 3, 3)


def test_write_replaces_an_existing_file(paper_plan: Plan, tmp_path: Path) -> None:
    path = tmp_path / "plan.json"
    path.write_text("old")
    write_plan(path, paper_plan)
    assert read_plan(path).success
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]


# ---------------------------------------------------------------- atomic writes


def _half_dump_then(exc: BaseException) -> Any:
    """A json.dump that writes part of the document, then raises ``exc``."""

    def dump(obj: Any, fp: Any, **kwargs: Any) -> None:
        fp.write(json.dumps(obj, **kwargs)[:1000])
        fp.flush()
        raise exc

    return dump


@pytest.mark.parametrize(
    ("exc", "raised"),
    [
        (KeyboardInterrupt(), KeyboardInterrupt),
        (OSError("disk full"), ReorientError),  # an OS error becomes the one-line error
        (RuntimeError("x"), RuntimeError),
    ],
)
def test_interrupted_write_leaves_no_file_and_no_temp_file(
    paper_plan: Plan,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    exc: BaseException,
    raised: type[BaseException],
) -> None:
    monkeypatch.setattr(plan_file.json, "dump", _half_dump_then(exc))
    with pytest.raises(raised):
        write_plan(tmp_path / "plan.json", paper_plan)
    assert list(tmp_path.iterdir()) == []


def test_interrupted_write_keeps_the_old_file(
    paper_plan: Plan, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "plan.json"
    path.write_text('{"old": true}\n')
    monkeypatch.setattr(plan_file.json, "dump", _half_dump_then(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        write_plan(path, paper_plan)
    assert path.read_text() == '{"old": true}\n'
    assert [p.name for p in tmp_path.iterdir()] == ["plan.json"]


def test_written_file_has_the_usual_mode(paper_plan: Plan, tmp_path: Path) -> None:
    path = write_plan(tmp_path / "plan.json", paper_plan)
    assert path.stat().st_mode & 0o044  # readable by others, not mkstemp's 0600


# ---------------------------------------------------------------- read errors


def _assert_one_line(exc: pytest.ExceptionInfo[PlanFileError], *words: str) -> None:
    message = str(exc.value)
    assert message and "\n" not in message
    for word in words:
        assert word in message, (word, message)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(PlanFileError) as exc:
        read_plan(tmp_path / "nope.json")
    _assert_one_line(exc, "nope.json", "does not exist")


def test_directory_instead_of_file(tmp_path: Path) -> None:
    with pytest.raises(PlanFileError) as exc:
        read_plan(tmp_path)
    _assert_one_line(exc)


@pytest.mark.parametrize("fraction", [0.0, 0.1, 0.5, 0.999])
def test_truncated_file(paper_plan_path: Path, tmp_path: Path, fraction: float) -> None:
    text = paper_plan_path.read_text()
    path = tmp_path / "cut.json"
    path.write_text(text[: int(len(text) * fraction)])
    with pytest.raises(PlanFileError) as exc:
        read_plan(path)
    _assert_one_line(exc, "cut.json")


def test_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "binary.json"
    path.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(PlanFileError) as exc:
        read_plan(path)
    _assert_one_line(exc)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda d: d.update(format="other-plan"), ("reorient-plan",)),
        (lambda d: d.pop("format"), ("reorient-plan",)),
        (lambda d: d.update(version=2), ("version", "2")),
        (lambda d: d.update(version="1"), ("version",)),
        (lambda d: d.pop("version"), ("version",)),
    ],
)
def test_wrong_format_or_version(
    data: dict[str, Any], tmp_path: Path, change: Any, words: tuple[str, ...]
) -> None:
    copy = json.loads(json.dumps(data))
    change(copy)
    with pytest.raises(PlanFileError) as exc:
        read_plan(_write_json(tmp_path / "plan.json", copy))
    _assert_one_line(exc, *words)


@pytest.mark.parametrize("value", [[], "reorient-plan", 1, None])
def test_not_an_object(tmp_path: Path, value: Any) -> None:
    with pytest.raises(PlanFileError) as exc:
        read_plan(_write_json(tmp_path / "plan.json", value))
    _assert_one_line(exc)


MISSING = [
    *[((key,), key) for key in sorted(TOP_KEYS - {"format", "version"})],
    *[(("model", key), key) for key in sorted(MODEL_KEYS)],
    *[(("task", key), key) for key in sorted(TASK_KEYS - OPTIONAL_TASK_KEYS)],
    *[(("trajectory", key), key) for key in sorted(TRAJECTORY_KEYS)],
]


@pytest.mark.parametrize(("where", "key"), MISSING, ids=["/".join(w) for w, _ in MISSING])
def test_missing_key(
    data: dict[str, Any], tmp_path: Path, where: tuple[str, ...], key: str
) -> None:
    copy = json.loads(json.dumps(data))
    section = copy
    for part in where[:-1]:
        section = section[part]
    del section[where[-1]]
    with pytest.raises(PlanFileError) as exc:
        read_plan(_write_json(tmp_path / "plan.json", copy))
    _assert_one_line(exc, key)


@pytest.mark.parametrize(
    "change",
    [
        lambda tr: tr["q"][3].pop(),  # a row with 8 joint angles
        lambda tr: tr["contact_forces"].pop(),  # one sample short
        lambda tr: tr["t"].pop(),  # t shorter than the other arrays
        lambda tr: tr["object_quat"][0].append(0.0),  # a 5-component quaternion
        lambda tr: tr["torques"].__setitem__(2, "x"),  # not a number
        lambda tr: tr["qd"][5].__setitem__(0, float("nan")),  # non-finite
    ],
    ids=["q-row", "forces-short", "t-short", "quat-5", "torque-text", "qd-nan"],
)
def test_malformed_trajectory_arrays(data: dict[str, Any], tmp_path: Path, change: Any) -> None:
    copy = json.loads(json.dumps(data))
    change(copy["trajectory"])
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(copy))  # NaN is written as the NaN token json.loads reads
    with pytest.raises(PlanFileError) as exc:
        read_plan(path)
    _assert_one_line(exc, "trajectory")


def test_empty_t_with_nonempty_arrays_is_rejected(data: dict[str, Any], tmp_path: Path) -> None:
    copy = json.loads(json.dumps(data))
    copy["trajectory"]["t"] = []
    with pytest.raises(PlanFileError):
        read_plan(_write_json(tmp_path / "plan.json", copy))


@pytest.mark.parametrize("key", sorted(STATS_KEYS - OPTIONAL_STATS_KEYS))
def test_missing_stats_key(data: dict[str, Any], tmp_path: Path, key: str) -> None:
    copy = json.loads(json.dumps(data))
    del copy["stats"][key]
    with pytest.raises(PlanFileError) as exc:
        read_plan(_write_json(tmp_path / "plan.json", copy))
    _assert_one_line(exc, key)


def test_success_must_be_a_boolean(data: dict[str, Any], tmp_path: Path) -> None:
    copy = json.loads(json.dumps(data))
    copy["success"] = "false"
    with pytest.raises(PlanFileError):
        read_plan(_write_json(tmp_path / "plan.json", copy))


def test_files_without_the_margin_fields_read_as_margin_0(paper_plan_path: Path) -> None:
    """Files written before issue 13 lack the margin fields: margin 0 and 0.1 N."""
    data = json.loads(paper_plan_path.read_text())
    for key in OPTIONAL_TASK_KEYS:
        del data["task"][key]
    del data["stats"]["min_friction_margin"]
    plan = plan_from_dict(data)
    assert plan.friction_margin == 0.0 and plan.min_normal_force == 0.1


@pytest.mark.parametrize("value", [-0.1, 1.0, "0.2", True])
def test_bad_friction_margin_field_is_rejected(paper_plan_path: Path, value: object) -> None:
    data = json.loads(paper_plan_path.read_text())
    data["task"]["friction_margin"] = value
    with pytest.raises(PlanFileError, match="friction_margin"):
        plan_from_dict(data)


# ---------------------------------------------------------------- no dead weight (issue 24)

LEAP_SCENE = shared_models() / "leap_hand" / "scene_sphere.xml"
needs_leap = pytest.mark.skipif(not LEAP_SCENE.is_file(), reason=f"{LEAP_SCENE} not present")
#: A tetrahedron of 1 cm.
TET = b"v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"


def _same_colliding_geoms(m0: mujoco.MjModel, m1: mujoco.MjModel) -> None:
    """Every geom that can collide is the same in ``m1``: id, name, type, size, pose, filters,
    friction, and a mesh's vertices and faces; every other geom collides with nothing."""
    assert m0.ngeom == m1.ngeom and m0.nbody == m1.nbody
    obj = mujoco.mjtObj.mjOBJ_GEOM
    for g in range(m0.ngeom):
        assert mujoco.mj_id2name(m0, obj, g) == mujoco.mj_id2name(m1, obj, g)
        if not (m0.geom_contype[g] or m0.geom_conaffinity[g]):
            assert not (m1.geom_contype[g] or m1.geom_conaffinity[g])
            continue
        for key in ("geom_type", "geom_size", "geom_pos", "geom_quat", "geom_bodyid",
                    "geom_contype", "geom_conaffinity", "geom_friction", "geom_margin",
                    "geom_rbound"):  # fmt: skip
            assert np.array_equal(getattr(m0, key)[g], getattr(m1, key)[g]), (g, key)
        if m0.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            a, b = m0.geom_dataid[g], m1.geom_dataid[g]
            v0 = m0.mesh_vert[m0.mesh_vertadr[a] : m0.mesh_vertadr[a] + m0.mesh_vertnum[a]]
            v1 = m1.mesh_vert[m1.mesh_vertadr[b] : m1.mesh_vertadr[b] + m1.mesh_vertnum[b]]
            assert np.array_equal(v0, v1)
    for key in ("body_mass", "body_inertia", "body_ipos", "body_iquat"):
        assert np.array_equal(getattr(m0, key), getattr(m1, key)), key


def _same_physics(m0: mujoco.MjModel, m1: mujoco.MjModel, steps: int = 300) -> int:
    """Both models stepped with the same random controls stay equal bit for bit; returns the
    largest number of contacts met (the object falls on the hand)."""
    d0, d1 = mujoco.MjData(m0), mujoco.MjData(m1)
    rng = np.random.default_rng(0)
    most = 0
    for _ in range(steps):
        d0.ctrl[:] = d1.ctrl[:] = rng.uniform(-0.3, 0.3, m0.nu)
        mujoco.mj_step(m0, d0)
        mujoco.mj_step(m1, d1)
        most = max(most, int(d0.ncon))
    assert np.array_equal(d0.qpos, d1.qpos) and np.array_equal(d0.qvel, d1.qvel)
    return most


@needs_leap
def test_leap_model_embeds_without_its_visual_meshes() -> None:
    """Menagerie's LEAP hand: 17 visual geoms (contype = conaffinity = 0, density 0) drawn with
    8 meshes of 8.1 MB; the tip meshes collide and stay. Embedded in a plan, the model
    section shrinks from 10.8 MB to 33 kB, compiles alone, has every colliding geom as it was
    and steps bit for bit as the full model does."""
    source = load_mjcf(LEAP_SCENE)
    lean, left_out = without_visual_meshes(source)
    assert left_out is not None and left_out.geoms == 17 and len(left_out.meshes) == 8
    assert "palm_right.obj" in left_out.files and left_out.bytes > 8e6
    assert set(lean.assets) == {"tip.obj", "thumb_tip.obj"}

    def section(s: ModelSource) -> int:
        return len(json.dumps({"xml": s.xml, "assets": s.assets_to_json()}))

    before, after = section(source), section(lean)
    assert before > 10e6 and after < 100e3  # a LEAP plan file is far below 2 MB
    m0 = compile_model(source)
    m1 = compile_model(ModelSource(lean.xml, lean.assets, "copy"))  # from memory alone
    _same_colliding_geoms(m0, m1)
    assert _same_physics(m0, m1) > 0
    assert left_out_note(m1) == left_out.note() and left_out_note(m0) is None
    assert left_out.note().startswith("left out of this model: 17 visual geoms drawn with 8 "
                                      "meshes that collide with nothing (8.09 MB: ")  # fmt: skip
    # The description reads the same hand from both.
    a = HandDescription.from_model(m0, "full", contacts=["if_ds", "th_ds"], torque_limit=0.5)
    b = HandDescription.from_model(m1, "lean", contacts=["if_ds", "th_ds"], torque_limit=0.5)
    assert a.contact_geoms == b.contact_geoms == ("if_tip", "th_tip")
    assert a.joint_names == b.joint_names


def test_the_rule_of_what_is_left_out() -> None:
    """Left out: a mesh whose every geom collides with nothing and adds no mass. Kept: a mesh
    one colliding geom uses, a visual mesh that gives its body mass, one a sensor reads; an
    unnamed geom after a placeholder keeps its ``body:NAME#k`` label."""
    xml = """<mujoco><asset>
      <mesh name="gone" file="gone.obj"/><mesh name="heavy" file="heavy.obj"/>
      <mesh name="shared" file="shared.obj"/><mesh name="sensed" file="sensed.obj"/>
    </asset><worldbody>
      <body name="link"><joint type="hinge"/>
        <inertial pos="0 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>
        <geom type="mesh" mesh="gone" contype="0" conaffinity="0" group="3"/>
        <geom type="capsule" size="0.01 0.02"/>
        <geom type="mesh" mesh="shared" contype="0" conaffinity="0"/>
        <geom type="mesh" mesh="shared" pos="0 0 0.05"/>
        <geom name="sensed" type="mesh" mesh="sensed" contype="0" conaffinity="0"/>
      </body>
      <body name="massive" pos="0.1 0 0"><joint type="hinge"/>
        <geom type="mesh" mesh="heavy" contype="0" conaffinity="0"/>
        <geom type="sphere" size="0.01" mass="0"/>
      </body>
      <body name="ball" pos="0 0.1 0"><freejoint/>
        <geom name="ball" type="sphere" size="0.02"/></body>
    </worldbody>
    <sensor><distance geom1="sensed" geom2="ball"/></sensor></mujoco>"""
    names = ("gone", "heavy", "shared", "sensed")
    source = ModelSource(xml, {f"{n}.obj": TET for n in names}, "test")
    lean, left_out = without_visual_meshes(source)
    assert left_out is not None
    assert left_out.meshes == ("gone",) and left_out.files == ("gone.obj",) and left_out.geoms == 1
    assert set(lean.assets) == {"heavy.obj", "shared.obj", "sensed.obj"}
    m0, m1 = compile_model(source), compile_model(lean)
    _same_colliding_geoms(m0, m1)
    assert m1.geom_group[0] == 3 and m1.geom_size[0, 0] == 1e-6  # the placeholder
    assert geom_label(m1, 1) == geom_label(m0, 1) == "body:link#1"  # the capsule
    assert _same_physics(m0, m1, 50) >= 0
    # Nothing to leave out: the model comes back as it is.
    for kept in ("heavy", "shared", "sensed"):
        only = xml.replace('mesh="gone" contype="0"', f'mesh="{kept}" contype="0"')
        source = ModelSource(only, {f"{n}.obj": TET for n in names}, "test")
        assert without_visual_meshes(source) == (source, None), kept


def test_the_paper_hand_and_allegro_embed_as_they_are(hand: HandModel) -> None:
    assert embedded_model(hand) == hand.plan_model()  # no assets: the packaged text
    if ALLEGRO_SCENE.is_file():  # Allegro's visual meshes give its links their mass
        source = load_mjcf(ALLEGRO_SCENE)
        assert without_visual_meshes(source) == (source, None)


def test_a_lean_plan_copied_alone_validates_simulates_and_draws(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """End to end on the Allegro hand with a visual mesh added (massless, colliding with
    nothing, 92 kB): grasp, plan, and the plan file copied alone to another folder validates,
    simulates and makes a video; the added mesh is not in it and the file says so."""
    if not ALLEGRO_SCENE.is_file():
        pytest.skip(f"{ALLEGRO_SCENE} not present")
    grasp = tmp_path / "grasp.xml"
    code, out, err = run_cli(["grasp", "--model", str(ALLEGRO_SCENE), "--torque-limit", "0.7",
                              "--out", str(grasp)], capsys)  # fmt: skip
    assert code == 0, (out, err)
    rng = np.random.default_rng(0)
    points = rng.normal(size=(2000, 3))
    points *= 0.03 / np.linalg.norm(points, axis=1, keepdims=True)
    mesh = tmp_path / "decoration.obj"
    mesh.write_text("".join(f"v {a:.6f} {b:.6f} {c:.6f}\n" for a, b, c in points)
                    + "".join(f"f {i} {i + 1} {i + 2}\n" for i in range(1, 1999)))  # fmt: skip
    text = grasp.read_text().replace("<asset>", f'<asset><mesh name="decoration" file="{mesh}"/>',
                                     1)  # fmt: skip
    text = re.sub(r'(<body name="palm"[^>]*>)', r'\1<geom type="mesh" mesh="decoration" '
                  'contype="0" conaffinity="0" density="0" group="1" pos="0 0 -0.1"/>', text,
                  count=1)  # fmt: skip
    decorated = tmp_path / "decorated.xml"
    decorated.write_text(text)
    plan_path = tmp_path / "plan.json"
    code, out, err = run_cli(["plan", "--model", str(decorated), "--keyframe", "grasp",
                              "--goal-axis", "0", "1", "0", "--goal-angle", "10", "--r-max",
                              "0.01", "--max-candidates", "100", "--out", str(plan_path)],
                             capsys)  # fmt: skip
    assert code == 0, (out, err)
    alone = tmp_path / "alone"
    alone.mkdir()
    copied = alone / "plan.json"
    copied.write_bytes(plan_path.read_bytes())
    plan_path.unlink()
    plan = read_plan(copied)
    assert "decoration.obj" not in plan.model["assets"] and "link_0.0.stl" in plan.model["assets"]
    assert plan.left_out is not None and "1 visual geom drawn with 1 mesh" in plan.left_out
    hand = HandModel.from_xml_path(decorated, keyframe="grasp")
    full = len(json.dumps(hand.plan_model()))
    assert len(json.dumps(plan.model)) < full - 100e3  # the mesh's 92 kB as base64
    _same_colliding_geoms(hand.model, plan.hand().model)
    for argv in (["validate", str(copied)], ["simulate", str(copied)],
                 ["video", str(copied), "--out", str(alone / "v.gif"), "--fps", "1", "--size",
                  "64x48", "--speed", "4", "--samples", "0"]):  # fmt: skip
        code, out, err = run_cli(argv, capsys)
        assert code == 0, (argv, out, err)
        if argv[0] == "validate":
            assert "VALID" in out and "INVALID" not in out
    assert (alone / "v.gif").stat().st_size > 0
