"""`reorient grasp` on Menagerie's Allegro hand: geometry, forces, torques, determinism and
a 1 s hold in MuJoCo's own simulation, all checked on the written model file."""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
import shlex
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from cli_helpers import run_cli
from model_paths import ALLEGRO, shared_models  # noqa: E402
from reorient import cli
from reorient.connect.checks import validation_check
from reorient.connect.contact_forces import build_contact_force_problem, solve_contact_forces
from reorient.execution.simulation import ContactParameters
from reorient.grasp import (
    GraspRecord,
    GraspSettings,
    build_hold_problem,
    checked_pairs,
    contact_frame,
    default_contact_geoms,
    describe_for_grasp,
    read_grasp_record,
    solve_hold,
    torque_limit_note,
)
from reorient.grasp.synthesis import _Synthesizer
from reorient.model.contact_kinematics import ContactMode
from reorient.model.hand_description import SOURCE_GRASP_FILE, HandDescription
from reorient.model.model_io import compile_model, load_mjcf
from reorient.plans.plan_file import read_plan
from reorient.plans.validation import validate_plan_file

SCENE = ALLEGRO / "scene_right.xml"
LEAP_SCENE = shared_models() / "leap_hand" / "scene_sphere.xml"
TIPS = ["ff_tip", "mf_tip", "rf_tip", "th_tip"]
TORQUE_LIMIT = 0.7
needs_allegro = pytest.mark.skipif(not SCENE.is_file(), reason=f"{SCENE} not present")
pytestmark = needs_allegro

#: Contact distance allowed by the issue [m].
DISTANCE_TOLERANCE = 1e-5
#: Tolerance of the QP's equalities and inequalities (contact_forces.VERIFY_ATOL scaled).
QP_TOLERANCE = 1e-8
OBJECTS = {
    "ellipsoid": [],
    "sphere": ["--object-geom", "sphere:0.035", "--object-mass", "0.1"],
}


def _grasp_cli(argv: list[str]) -> tuple[int, str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = cli.main(argv)
    return code, out.getvalue()


_WRITTEN: dict[str, tuple[Path, dict[str, Any]]] = {}


def _write(name: str, folder: Path) -> tuple[Path, dict[str, Any]]:
    """The grasp of seed 0 for object ``name``, written once per test session."""
    if name not in _WRITTEN:
        path = folder / f"{name}.xml"
        argv = ["grasp", "--model", str(SCENE), "--torque-limit", str(TORQUE_LIMIT)]
        code, text = _grasp_cli([*argv, *OBJECTS[name], "--out", str(path), "--json"])
        assert code == 0, text
        _WRITTEN[name] = (path, json.loads(text))
    return _WRITTEN[name]


@pytest.fixture(scope="module")
def grasp_folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Where the seed-0 grasps are written."""
    return tmp_path_factory.mktemp("grasps")


@pytest.fixture(scope="module", params=sorted(OBJECTS))
def written(request: pytest.FixtureRequest, grasp_folder: Path) -> Any:
    """(object name, path of the written model, the --json result) for seed 0."""
    return (request.param, *_write(request.param, grasp_folder))


def _at_key(path: Path) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("grasp").id)
    mujoco.mj_forward(model, data)
    return model, data


def _tip_geom(model: mujoco.MjModel, body: str) -> int:
    b = model.body(body).id
    first = int(model.body_geomadr[b])
    geoms = [g for g in range(first, first + int(model.body_geomnum[b])) if model.geom_contype[g]]
    assert len(geoms) == 1
    return geoms[0]


def _object_geom(model: mujoco.MjModel) -> int:
    return _tip_geom(model, "object")


# --------------------------------------------------------------------------- the written file


def test_contacts_touch_others_clear_joints_in_range(written: Any) -> None:
    name, path, result = written
    model, data = _at_key(path)
    assert model.geom_type[_object_geom(model)] == getattr(mujoco.mjtGeom, f"mjGEOM_{name.upper()}")
    obj = _object_geom(model)
    if name == "sphere":  # --object-geom sphere:0.035 --object-mass 0.1
        assert model.geom_size[obj, 0] == 0.035 and model.body_mass[model.body("object").id] == 0.1
    # The keyframe is the synthesized state, bit for bit.
    assert np.array_equal(data.qpos, result["qpos"]) and np.array_equal(data.ctrl, result["ctrl"])
    tips = {_tip_geom(model, b) for b in TIPS}
    for g in tips:
        d = mujoco.mj_geomDistance(model, data, g, obj, 1.0, None)
        assert abs(d) <= DISTANCE_TOLERANCE, (model.body(model.geom_bodyid[g]).name, d)
    clearance = GraspSettings.clearance
    for g1, g2 in checked_pairs(model):
        if {g1, g2} & tips and obj in {g1, g2}:
            continue
        d = mujoco.mj_geomDistance(model, data, g1, g2, 1.0, None)
        assert d >= clearance - 1e-9, (g1, g2, d)
    for j in range(model.njnt):
        if model.jnt_limited[j]:
            lo, hi = model.jnt_range[j]
            assert lo <= data.qpos[model.jnt_qposadr[j]] <= hi
    # The object's orientation is the scene's (identity).
    assert np.array_equal(data.qpos[-4:], [1.0, 0.0, 0.0, 0.0])


def test_written_model_is_found_touching_at_its_keyframe(written: Any) -> None:
    _, path, result = written
    model = compile_model(load_mjcf(path))
    desc = HandDescription.from_model(model, str(path), keyframe="grasp", torque_limit=0.7)
    assert desc.contacts_from == "touching"
    assert [f.link_body for f in desc.fingers] == TIPS
    assert list(desc.contact_geoms) == result["contact_geoms"]
    assert result["contacts_from"] == "distal"
    assert result["fingertips"] == [
        {"geom": f"body:{b}#1", "body": b, "rule": None} for b in TIPS
    ]


def test_forces_hold_the_object_in_the_cones_within_the_torque_limits(written: Any) -> None:
    """Equilibrium, cones, margins and torques recomputed from the file with MuJoCo."""
    _, path, result = written
    model, data = _at_key(path)
    obj = _object_geom(model)
    body = model.body("object").id
    mass = float(model.body_mass[body])
    center = data.xipos[body]
    mu = float(model.geom_friction[obj, 0])  # the object's geom has the higher priority
    forces = np.array([c["force"] for c in result["contacts"]])
    points = np.array([c["point_on_object"] for c in result["contacts"]])
    normals = np.array([c["normal"] for c in result["contacts"]])
    # The points lie on the object and its contact geoms, and the normals are the object's.
    for point, normal, b in zip(points, normals, TIPS, strict=True):
        u = data.geom_xmat[obj].reshape(3, 3).T @ (point - data.geom_xpos[obj])
        size = model.geom_size[obj] if model.geom_type[obj] == 4 else model.geom_size[obj, :1]
        a = np.broadcast_to(size, (3,))
        assert abs(float(np.sum((u / a) ** 2)) - 1.0) <= 1e-6
        grad = data.geom_xmat[obj].reshape(3, 3) @ (u / a**2)
        assert np.allclose(normal, grad / np.linalg.norm(grad), atol=1e-9)
        sphere = _probe_distance(model, data, _tip_geom(model, b), point)
        assert abs(sphere) <= DISTANCE_TOLERANCE
    # Equilibrium of the object: the fingers' wrench cancels gravity (eq. (9)).
    total = forces.sum(axis=0) + mass * model.opt.gravity
    moment = np.cross(points - center, forces).sum(axis=0)
    assert np.abs(total).max() <= QP_TOLERANCE and np.abs(moment).max() <= QP_TOLERANCE
    # Inside the reduced cones, pushing with at least f_min.
    push = -(forces * normals).sum(axis=1)
    tangential = np.linalg.norm(forces + push[:, None] * normals, axis=1)
    assert (push >= GraspSettings.min_normal_force - QP_TOLERANCE).all()
    assert (tangential <= GraspSettings.friction_safety * mu * push + QP_TOLERANCE).all()
    # Torques: gravity + J^T f with MuJoCo's Jacobians at the finger points ...
    dofs = [model.jnt_dofadr[model.joint(n).id] for n in _joint_names(model)]
    tau = data.qfrc_bias[dofs].copy()
    jac = np.zeros((3, model.nv))
    for c, b in zip(result["contacts"], TIPS, strict=True):
        mujoco.mj_jac(model, data, jac, None, np.array(c["point_on_finger"]), model.body(b).id)
        tau += jac[:, dofs].T @ np.array(c["force"])
    assert np.allclose(tau, result["torques"], atol=1e-9)
    assert (np.abs(tau) <= GraspSettings.torque_safety * TORQUE_LIMIT + 1e-12).all()
    # ... and they are what the position actuators apply at the keyframe (MuJoCo's forces).
    assert np.allclose(data.qfrc_actuator[dofs], tau, atol=1e-9)
    lo, hi = model.actuator_ctrlrange.T
    assert ((data.ctrl >= lo) & (data.ctrl <= hi)).all()


def _joint_names(model: mujoco.MjModel) -> list[str]:
    return [f"{p}j{k}" for p in ("ff", "mf", "rf", "th") for k in range(4)]


def _probe_distance(model: mujoco.MjModel, data: mujoco.MjData, geom: int, point: Any) -> float:
    """Distance of ``point`` from ``geom``'s surface (closed form for a capsule)."""
    assert model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_CAPSULE
    R = data.geom_xmat[geom].reshape(3, 3)
    u = R.T @ (point - data.geom_xpos[geom])
    radius, half = model.geom_size[geom, :2]
    axis = np.array([0.0, 0.0, min(max(u[2], -half), half)])
    return float(np.linalg.norm(u - axis) - radius)


def test_grasp_holds_in_mujocos_simulation_for_one_second(written: Any) -> None:
    """Position servos commanded to apply the planned torques plus a joint PD correction,
    with the contact options of ``reorient simulate`` (ContactParameters' defaults).

    Without the planned torques (ctrl = q_grasp: the servos hold the posture only) the
    object falls, so the hold is the planned forces' doing."""
    _, path, result = written
    tau, q = np.array(result["torques"]), np.array(result["q"])
    held = _simulate_hold(*_stiff(*_at_key(path)), tau, q)
    assert held[0] <= 1e-3 and held[1] <= 1.0, held
    dropped = _simulate_hold(*_stiff(*_at_key(path)), np.zeros(16), q)
    assert dropped[0] > 0.01, dropped


def _stiff(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The options of reorient.execution.simulation.ContactParameters() on the tips and the
    object."""
    contact = ContactParameters()
    model.opt.timestep = contact.timestep
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    model.opt.noslip_iterations = contact.noslip_iterations
    model.opt.impratio = contact.impratio
    for g in [*(_tip_geom(model, b) for b in TIPS), _object_geom(model)]:
        model.geom_condim[g] = contact.condim
        model.geom_solref[g] = contact.solref
        model.geom_solimp[g] = contact.solimp
    mujoco.mj_forward(model, data)
    return model, data


def _simulate_hold(
    model: mujoco.MjModel, data: mujoco.MjData, tau: Any, q_grasp: Any, seconds: float = 1.0
) -> tuple[float, float]:
    dofs = [model.jnt_dofadr[model.joint(n).id] for n in _joint_names(model)]
    qadr = [model.jnt_qposadr[model.joint(n).id] for n in _joint_names(model)]
    acts = [model.actuator(f"{n[:2]}a{n[-1]}").id for n in _joint_names(model)]
    kp = model.actuator_gainprm[acts, 0]
    lo, hi = model.actuator_ctrlrange[acts].T
    obj = model.body("object").jntadr[0]
    adr = model.jnt_qposadr[obj]
    x0 = data.qpos[adr : adr + 3].copy()
    quat0 = data.qpos[adr + 3 : adr + 7].copy()
    gain_p, gain_d = 2.0, 0.05  # [N m/rad], [N m s/rad]
    for _ in range(int(round(seconds / model.opt.timestep))):
        q, qd = data.qpos[qadr], data.qvel[dofs]
        force = tau + gain_p * (q_grasp - q) - gain_d * qd
        data.ctrl[acts] = np.clip(q_grasp + force / kp, lo, hi)
        mujoco.mj_step(model, data)
    moved = float(np.linalg.norm(data.qpos[adr : adr + 3] - x0))
    err = np.zeros(3)
    mujoco.mju_subQuat(err, data.qpos[adr + 3 : adr + 7], quat0)
    return moved, math.degrees(float(np.linalg.norm(err)))


def test_same_seed_same_file_bit_for_bit(grasp_folder: Path, tmp_path: Path) -> None:
    path, _ = _write("ellipsoid", grasp_folder)
    again = tmp_path / "again.xml"
    argv = ["grasp", "--model", str(SCENE), "--torque-limit", str(TORQUE_LIMIT)]
    code, text = _grasp_cli([*argv, "--out", str(again)])
    assert code == 0
    assert again.read_bytes() == path.read_bytes()
    contacts = ", ".join(f"'body:{b}#1' on '{b}'" for b in TIPS)
    assert f"  contacts                    distal: {contacts}\n" in text
    model = mujoco.MjModel.from_xml_path(str(again))
    assert model.nkey == 1 and model.key(0).name == "grasp"


# -------------------------------------------------------------- what the grasp file records


def test_the_file_records_torque_limit_object_and_contacts(written: Any) -> None:
    _, path, result = written
    model = compile_model(load_mjcf(path))
    record = read_grasp_record(model)
    assert record == GraspRecord(TORQUE_LIMIT, "object", tuple(result["contact_geoms"]))
    # Read back without any option: the recorded limit, the recorded contacts (they touch).
    desc = HandDescription.from_model(model, str(path), keyframe="grasp")
    assert {(j.torque_limit, j.torque_limit_source) for j in desc.joints} == {
        (TORQUE_LIMIT, SOURCE_GRASP_FILE)
    }
    assert desc.contacts_recorded and list(desc.contact_geoms) == result["contact_geoms"]
    assert torque_limit_note(model, desc) == (
        "0.7 N m for 16 joints (recorded in the grasp file: reorient:grasp_torque_limit)"
    )
    # An explicit option overrides it, and the note says so.
    desc = HandDescription.from_model(model, str(path), keyframe="grasp", torque_limit=0.6)
    assert {j.torque_limit for j in desc.joints} == {0.6}
    assert torque_limit_note(model, desc) == (
        "0.6 N m for 16 joints (--torque-limit); overrides the 0.7 N m the grasp file records"
    )
    # The contacts touch to validate's tolerance (1e-9 m), not only 1e-6 m.
    assert GraspSettings().distance_tolerance == validation_check("on_finger").tolerance == 1e-9
    assert max(abs(c["distance"]) for c in result["contacts"]) <= 1e-9


def test_plan_after_grasp_needs_no_torque_limit_and_validates(
    grasp_folder: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``reorient grasp --torque-limit 0.7`` and then the printed ``next:`` command (a short
    goal appended) plans with the recorded 0.7 N m, and the plan passes validate, at its
    first sample too (the grasp's gap is within validate's 1e-9 m)."""
    path, result = _write("ellipsoid", grasp_folder)
    out = tmp_path / "plan.json"
    planned = path.with_name("ellipsoid_plan.json")
    assert result["next"] == f"reorient plan --model {path} --keyframe grasp --out {planned}"
    argv = shlex.split(result["next"])[1:-2] + ["--out", str(out)]
    goal = ["--goal-axis", "0", "1", "0", "--goal-angle", "10", "--r-max", "0.01",
            "--max-candidates", "100"]  # fmt: skip
    code, stdout, stderr = run_cli([*argv, *goal], capsys)
    assert code == 0, (stdout, stderr)
    assert "  torque limits         0.7 N m for 16 joints (recorded in the grasp file: " in stdout
    assert "  contacts              touching (as the grasp file records): " in stdout
    plan = read_plan(out)
    assert "torque_limit" not in plan.model  # the embedded model carries the record itself
    hand = plan.hand()
    assert np.array_equal(hand.torque_limit, np.full(16, TORQUE_LIMIT))
    checks = {c.key: c for c in validate_plan_file(plan)}
    assert [c.name for c in checks.values() if not c.passed] == []
    assert checks["on_finger"].worst <= 1e-9


# ------------------------------------------------------------------------------ the parts


def test_checked_pairs_are_mujocos() -> None:
    """Every pair MuJoCo's own collision detection reports (all margins 0.3 m) is listed;
    the listed pairs it does not report are box-box pairs (its box collider gives no
    contact at large separations)."""
    model = compile_model(load_mjcf(SCENE))
    listed = set(checked_pairs(model))
    wide = copy.deepcopy(model)
    wide.geom_margin[:] = 0.3
    data = mujoco.MjData(wide)
    mujoco.mj_forward(wide, data)
    reported = {tuple(sorted((int(c.geom1), int(c.geom2)))) for c in data.contact[: data.ncon]}
    assert reported <= listed
    box = int(mujoco.mjtGeom.mjGEOM_BOX)
    assert all(model.geom_type[a] == box == model.geom_type[b] for a, b in listed - reported)
    # The excluded palm-finger-base pairs and parent-child pairs are not listed.
    palm, ff_base = _tip_geom(model, "palm"), _tip_geom(model, "ff_base")
    ff_distal, ff_tip = _tip_geom(model, "ff_distal"), _tip_geom(model, "ff_tip")
    assert (palm, ff_base) not in listed and (ff_distal, ff_tip) not in listed


def test_default_contacts_are_the_fingertips() -> None:
    model = compile_model(load_mjcf(SCENE))
    assert default_contact_geoms(model, model.body("object").id) == TIPS
    desc = describe_for_grasp(model, "allegro", torque_limit=TORQUE_LIMIT)
    assert desc.contacts_from == "distal" and [f.link_body for f in desc.fingers] == TIPS
    # One colliding geom per distal body: the rule had nothing to decide.
    assert [f.fingertip_rule for f in desc.fingers] == [""] * 4


@pytest.mark.skipif(not LEAP_SCENE.is_file(), reason=f"{LEAP_SCENE} not present")
def test_leap_default_contacts_are_its_tips_without_contacts_option() -> None:
    """LEAP's distal bodies have 4 colliding geoms each; the grasp takes the tip meshes by
    the fingertip rule (named ``*tip*``) and says so, where it used to need --contacts."""
    model = compile_model(load_mjcf(LEAP_SCENE))
    names = ["if_tip", "mf_tip", "rf_tip", "th_tip"]
    assert default_contact_geoms(model, model.body("object").id) == names
    desc = describe_for_grasp(model, "leap", torque_limit=0.5)
    assert desc.contacts_from == "distal" and list(desc.contact_geoms) == names
    rule = "named *tip*, 1 of 4 colliding geoms"
    assert [f.fingertip_rule for f in desc.fingers] == [rule] * 4
    assert desc.contacts_line().startswith(f"distal: 'if_tip' on 'if_ds' ({rule}), ")


def test_grasp_prints_the_fingertips_it_chose(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A three-finger hand built here whose distal bodies carry a pad (8 mm from the last
    joint) and a nail (30 mm): the grasp's contacts are the nails, and its output says why
    (found or not; two restarts keep this fast)."""
    model = tmp_path / "three.xml"
    model.write_text(THREE_FINGERS)
    out = tmp_path / "g.xml"
    code, stdout, _ = run_cli(["grasp", "--model", str(model), "--restarts", "2",
                               "--out", str(out)], capsys)  # fmt: skip
    assert code in (0, 1), stdout
    rule = "farthest from joint 'f{i}_j1': 30.0 mm (next 8.0 mm), 1 of 2 colliding geoms"
    expected = ", ".join(f"'f{i}_nail' on 'f{i}_distal' ({rule.format(i=i)})" for i in range(3))
    assert f"contacts                    distal: {expected}\n" in stdout
    # --contacts overrides the rule.
    code, stdout, _ = run_cli(["grasp", "--model", str(model), "--restarts", "1", "--contacts",
                               "f0_pad,f1_distal,f2_nail", "--out", str(out)], capsys)  # fmt: skip
    assert code in (0, 1)
    assert (f"given: 'f0_pad' on 'f0_distal', 'f1_nail' on 'f1_distal' ({rule.format(i=1)}), "
            "'f2_nail' on 'f2_distal'\n") in stdout  # fmt: skip


def _three_fingers() -> str:
    fingers = []
    for i in range(3):
        a = 2 * math.pi * i / 3
        c, s = math.cos(a), math.sin(a)
        axis = f"{-s:.6f} {c:.6f} 0"
        fingers.append(
            f'<body name="f{i}_base" pos="{0.06 * c:.6f} {0.06 * s:.6f} 0">'
            f'<joint name="f{i}_j0" type="hinge" axis="{axis}" range="-1 1"/>'
            '<geom type="capsule" fromto="0 0 0 0 0 0.05" size="0.006"/>'
            f'<body name="f{i}_distal" pos="0 0 0.05">'
            f'<joint name="f{i}_j1" type="hinge" axis="{axis}" range="-1.5 1.5"/>'
            f'<geom name="f{i}_pad" type="box" size="0.005 0.005 0.005" pos="0 0 0.008"/>'
            f'<geom name="f{i}_nail" type="sphere" size="0.008" pos="0 0 0.03"/>'
            "</body></body>"
        )
    motors = "".join(f'<motor joint="f{i}_j{k}" ctrlrange="-1 1"/>'
                     for i in range(3) for k in range(2))  # fmt: skip
    return (
        "<mujoco><worldbody>" + "".join(fingers)
        + '<body name="ball" pos="0 0 0.07"><freejoint/>'
        '<geom type="sphere" size="0.03" mass="0.05"/></body>'
        f"</worldbody><actuator>{motors}</actuator></mujoco>"
    )  # fmt: skip


THREE_FINGERS = _three_fingers()


def test_distance_jacobians_match_finite_differences() -> None:
    """The analytic rows of the least squares (contact distances, centroid, posture)
    against central differences of MuJoCo's mj_geomDistance."""
    model = compile_model(load_mjcf(SCENE))
    desc = describe_for_grasp(model, "allegro", torque_limit=TORQUE_LIMIT)
    syn = _Synthesizer(model, desc, GraspSettings(clearance=0.0))
    z = syn.initial_guess(np.random.default_rng(3))
    r, J = syn.residuals(z, phase=1)
    n_c = 4
    assert (np.abs(r[:n_c]) > 1e-3).all()  # not touching: distances are smooth here
    h = 1e-6
    for k in range(z.size):
        e = np.zeros(z.size)
        e[k] = h
        rp = syn.residuals(z + e, phase=1)[0]
        rm = syn.residuals(z - e, phase=1)[0]
        assert rp.size == rm.size == r.size
        fd = (rp - rm) / (2 * h)
        assert np.allclose(J[:, k], fd, atol=2e-5, rtol=1e-4), (k, J[:, k] - fd)


def test_hold_qp_without_torque_bounds_is_the_contact_force_qp() -> None:
    """With torque bounds that never bind, solve_hold gives contact_forces' solution."""
    rng = np.random.default_rng(1)
    n_c = 4
    directions = rng.normal(size=(n_c, 3))
    normals = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    points = 0.03 * normals
    frames = np.array([contact_frame(n) for n in normals])
    wrench = np.array([0.0, 0.0, 0.98, 0.01, -0.02, 0.0])
    mu = np.full(n_c, 0.5)
    reference = solve_contact_forces(
        build_contact_force_problem(
            points, frames, np.zeros(3), wrench, (ContactMode.ROLLING,) * n_c, mu, f_min=0.2
        )
    )
    jac = rng.normal(size=(n_c, 3, 6))
    loose = np.full(6, 1e6)
    ours = solve_hold(
        build_hold_problem(
            points, frames, np.zeros(3), wrench, mu, 0.2, jac, np.zeros(6), -loose, loose
        )  # fmt: skip
    )
    assert reference.feasible == ours.feasible
    if ours.feasible:
        assert np.allclose(ours.forces_in_contact, reference.forces_in_contact, atol=1e-9)
        # A bound that binds changes the solution and is met.
        tau = np.einsum("icj,ick->j", jac, np.einsum("ijk,ik->ij", frames, ours.forces_in_contact))
        j = int(np.argmax(np.abs(tau)))
        upper, lower = loose.copy(), -loose.copy()
        if tau[j] > 0:
            upper[j] = 0.5 * tau[j]
        else:
            lower[j] = 0.5 * tau[j]
        bound = solve_hold(
            build_hold_problem(
                points, frames, np.zeros(3), wrench, mu, 0.2, jac, np.zeros(6), lower, upper
            )  # fmt: skip
        )
        if bound.feasible:
            assert lower[j] - 1e-9 <= bound.torques[j] <= upper[j] + 1e-9
            assert not np.allclose(bound.forces_in_contact, ours.forces_in_contact, atol=1e-6)


# ------------------------------------------------------------------------------ the CLI


def test_impossible_grasps_exit_1_and_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "g.xml"
    base = ["grasp", "--model", str(SCENE), "--torque-limit", "0.7", "--out", str(out)]
    code, stdout, _ = run_cli([*base, "--object-geom", "sphere:0.3", "--restarts", "3"], capsys)
    assert code == 1 and "NOT FOUND" in stdout and not out.exists()
    code, stdout, _ = run_cli([*base, "--contacts", "ff_tip", "--restarts", "3"], capsys)
    assert code == 1 and "NOT FOUND" in stdout and not out.exists()
    assert "not force closure" in stdout


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--model", "/nonexistent/hand.xml"], "not found"),
        (["--contacts", "nope"], "no geom or body 'nope'"),
        (["--object-geom", "cube:0.03"], "unknown type 'cube'"),
        (["--object-geom", "sphere:-1"], "sizes must be > 0"),
        (["--object", "palm"], "body 'palm' has no free joint"),
        (["--out", "/nonexistent/dir/g.xml"], "does not exist"),
        (["--torque-limit", "-1"], "must be > 0"),
    ],
)
def test_bad_input_exits_2_with_one_line(
    extra: list[str], needle: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "g.xml"
    argv = ["grasp", "--model", str(SCENE), "--torque-limit", "0.7", "--out", str(out)]
    # later options win in argparse: the bad value replaces the good one
    code, stdout, stderr = run_cli([*argv, *extra], capsys)
    assert code == 2, (stdout, stderr)
    assert len(stderr.strip().splitlines()) == 1 and needle in stderr, stderr
    assert not out.exists()


def test_no_torque_limit_and_no_free_body_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, stderr = run_cli(["grasp", "--model", str(SCENE), "--out", str(tmp_path / "g")],
                              capsys)  # fmt: skip
    assert code == 2 and "no torque limit for joint 'ffj0'" in stderr
    assert len(stderr.strip().splitlines()) == 1
    fixed = tmp_path / "fixed.xml"
    fixed.write_text(
        '<mujoco><worldbody><body name="finger"><joint name="j" type="hinge"/>'
        '<geom type="capsule" size="0.01 0.02"/></body>'
        '<body name="ball" pos="0 0 0.1"><geom type="sphere" size="0.02"/></body>'
        "</worldbody></mujoco>"
    )
    code, _, stderr = run_cli(["grasp", "--model", str(fixed), "--out", str(tmp_path / "g")],
                              capsys)  # fmt: skip
    assert code == 2 and "no body with a free joint" in stderr
