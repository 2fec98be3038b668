"""Tests of the hand model (assets/hand.xml) and of HandModel, the owner of MjModel/MjData.

Each physical quantity is checked against a second path: tangency by mj_geomDistance and by
geometry, Jacobians by finite differences of forward kinematics, the mass matrix by MuJoCo's
kinetic energy, gravity torques by finite differences of the potential energy.
"""

from __future__ import annotations

import copy
import math
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from reorient.errors import ModelError
from reorient.model.hand_model import (
    HandModel,
    InitialGrasp,
    check_grasp,
    contact_face_gap,
    contact_jacobian,
)
from reorient.so3 import exp_map, log_map, matrix_to_quat, quat_to_matrix

ASSET = Path(__file__).resolve().parents[2] / "src" / "reorient" / "assets" / "hand.xml"


@pytest.fixture(scope="module")
def hand() -> HandModel:
    return HandModel.default()


@pytest.fixture(scope="module")
def grasp(hand: HandModel) -> InitialGrasp:
    return hand.initial_grasp()


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return exp_map(axis * rng.uniform(0.1, math.pi - 0.1))


# ----------------------------------------------------------------------------- the model


def test_default_model_names_and_order(hand: HandModel) -> None:
    assert hand.n_fingers == 3
    assert hand.n_joints == 9
    assert hand.joint_names == tuple(f"f{i}_j{k}" for i in range(3) for k in (1, 2, 3))
    for i, idx in enumerate(hand.finger_joints):
        assert [hand.joint_names[j] for j in idx] == [f"f{i}_j1", f"f{i}_j2", f"f{i}_j3"]
    assert hand.contact_geom_names == ("f0_plate", "f1_plate", "f2_plate")
    m = hand.model
    for i in range(3):
        assert m.geom(f"f{i}_plate").id == hand.contact_geom_ids[i]
        assert m.body(f"f{i}_link3").id == hand.contact_body_ids[i]
    assert m.body(hand.object_body_name).id == hand.object_body_id
    assert hand.object_geom_name == "object_geom"


def test_paper_dimensions_masses_friction_gravity(hand: HandModel) -> None:
    m = hand.model
    for i in range(3):
        for k in (1, 2, 3):
            assert m.body(f"f{i}_link{k}").mass[0] == pytest.approx(0.5, abs=1e-12)
        assert np.allclose(m.body(f"f{i}_link2").pos, [0.14, 0, 0], rtol=0, atol=1e-12)  # link 1
        assert np.allclose(m.body(f"f{i}_link3").pos, [0, 0, 0.2], rtol=0, atol=1e-12)  # link 2
        # joint 1 at the palm origin
        assert np.allclose(m.body(f"f{i}_link1").pos, 0.0, rtol=0, atol=1e-12)
    assert np.allclose(hand.contact_box_half_size, [0.075, 0.035, 0.005], rtol=0, atol=1e-12)
    assert hand.object_radius == pytest.approx(0.1, abs=1e-12)
    assert hand.object_mass == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(hand.object_inertia, 0.4 * 1.0 * 0.1**2 * np.eye(3), rtol=0, atol=1e-12)
    assert hand.friction == pytest.approx(0.8, abs=1e-12)
    collidable = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
    assert np.allclose(m.geom_friction[collidable, 0], 0.8, rtol=0, atol=1e-12)
    assert np.allclose(hand.gravity, [0, 0, -9.81], rtol=0, atol=1e-12)
    # Every link's inertia is physically valid (triangle inequality of principal moments).
    for b in range(1, m.nbody):
        I = np.sort(m.body_inertia[b])
        assert I[0] > 0 and I[0] + I[1] >= I[2]


def test_joint_axes_and_finger_azimuths(hand: HandModel, grasp: InitialGrasp) -> None:
    hand.set_state(grasp.q, grasp.R_base_object, grasp.p_base_object)
    d = hand.data
    for i in range(3):
        az = math.radians(120.0 * i)
        radial = np.array([math.cos(az), math.sin(az), 0.0])
        tangential = np.array([-math.sin(az), math.cos(az), 0.0])
        j1, j2, j3 = (hand.model.joint(f"f{i}_j{k}").id for k in (1, 2, 3))
        assert np.allclose(d.xaxis[j1], [0, 0, 1], rtol=0, atol=1e-12)
        assert np.allclose(d.xanchor[j1], 0.0, rtol=0, atol=1e-12)
        assert np.allclose(d.xanchor[j2], 0.14 * radial, rtol=0, atol=1e-12)
        for j in (j2, j3):
            assert np.allclose(d.xaxis[j], tangential, rtol=0, atol=1e-12)


def test_joint_ranges_and_torque_limits(hand: HandModel, grasp: InitialGrasp) -> None:
    assert hand.joint_range.shape == (9, 2)
    assert np.all(hand.joint_range[:, 0] < grasp.q) and np.all(grasp.q < hand.joint_range[:, 1])
    assert np.allclose(hand.joint_range[0], np.radians([-60, 60]))
    assert hand.torque_limit.shape == (9,)
    assert np.all(hand.torque_limit > 0)
    # The limits hold the static, frictionless grasp of the 1 kg sphere with margin >= 2.
    hand.set_state(grasp.q, grasp.R_base_object, grasp.p_base_object)
    f_normal = hand.object_mass * 9.81 / float(np.sum(grasp.contact_normals_in_base[:, 2]))
    tau = hand.hand_bias_forces().copy()
    for i in range(3):
        jacp, _ = hand.point_jacobian(i, grasp.contact_points_in_base[i])
        tau += jacp.T @ (f_normal * grasp.contact_normals_in_base[i])
    assert np.all(2.0 * np.abs(tau) <= hand.torque_limit)


# ----------------------------------------------------------------------------- initial grasp


def test_initial_grasp_is_tangent_at_plate_centres(hand: HandModel, grasp: InitialGrasp) -> None:
    assert np.array_equal(grasp.R_base_object, np.eye(3))
    assert np.allclose(grasp.p_base_object[:2], 0.0, rtol=0, atol=1e-15)
    hand.set_state(grasp.q, grasp.R_base_object, grasp.p_base_object)
    for i in range(3):
        assert abs(hand.contact_object_distance(i)) < 1e-9
        assert abs(contact_face_gap(hand, i)) < 1e-9
        in_geom = grasp.contact_points_in_contact_geom[i]
        assert np.allclose(in_geom, [0, 0, 0.005], rtol=0, atol=1e-9)
        normal = grasp.contact_normals_in_base[i]
        assert math.degrees(math.asin(-normal[2])) == pytest.approx(-30.0, abs=1e-9)
        on_sphere = grasp.contact_points_in_object[i]
        assert np.linalg.norm(on_sphere) == pytest.approx(0.1, abs=1e-12)


def test_check_grasp_values(hand: HandModel, grasp: InitialGrasp) -> None:
    checks = check_grasp(hand, grasp, margin=1e-3)
    print(f"\ncond(J) at the initial grasp = {checks['contact_jacobian_cond']:.6f}")
    assert checks["max_abs_gap_mujoco"] < 1e-9
    assert checks["max_abs_gap_geometric"] < 1e-9
    assert checks["max_offset_from_centre"] < 1e-9
    assert checks["n_unexpected_contacts"] == 0
    assert checks["contact_jacobian_cond"] < 20


def test_no_unexpected_contacts_at_1mm(hand: HandModel, grasp: InitialGrasp) -> None:
    hand.set_state(grasp.q, grasp.R_base_object, grasp.p_base_object)
    assert hand.unexpected_contacts(margin=1e-3) == []


def test_initial_grasp_is_immutable(grasp: InitialGrasp) -> None:
    with pytest.raises(ValueError):
        grasp.q[0] = 1.0
    with pytest.raises(AttributeError):
        grasp.q = np.zeros(9)  # type: ignore[misc]


def test_contact_object_distance_is_signed(hand: HandModel, grasp: InitialGrasp) -> None:
    normal = grasp.contact_normals_in_base[0]
    for delta in (1e-3, -1e-3):
        hand.set_state(grasp.q, grasp.R_base_object, grasp.p_base_object + delta * normal)
        assert hand.contact_object_distance(0) == pytest.approx(delta, abs=1e-12)
        assert contact_face_gap(hand, 0) == pytest.approx(delta, abs=1e-12)


# ----------------------------------------------------------------------------- collisions


def _brute_force_contacts(hand: HandModel, margin: float) -> set[tuple[str, str]]:
    m, d = hand.model, hand.data
    found = set()
    for n1, n2 in hand.checked_geom_pairs:
        dist = mujoco.mj_geomDistance(m, d, m.geom(n1).id, m.geom(n2).id, margin + 0.1, None)
        if dist <= margin:
            found.add((n1, n2))
    return found


def test_checked_pairs_exclude_contacts_palm_and_adjacent_links(hand: HandModel) -> None:
    pairs = {frozenset(p) for p in hand.checked_geom_pairs}
    for i in range(3):
        assert frozenset((f"f{i}_plate", "object_geom")) not in pairs
        assert frozenset((f"f{i}_link1", f"f{i}_link2")) not in pairs
        assert frozenset((f"f{i}_link2", f"f{i}_plate")) not in pairs
        assert frozenset((f"f{i}_link2", "object_geom")) in pairs
        for j in range(3):
            if j != i:
                assert frozenset((f"f{i}_link1", f"f{j}_link1")) not in pairs
                assert frozenset((f"f{i}_plate", f"f{j}_plate")) in pairs
    assert not any("palm" in p for p in hand.checked_geom_pairs)


def test_unexpected_contacts_match_brute_force(hand: HandModel, grasp: InitialGrasp) -> None:
    q = grasp.q.copy()
    q[0], q[3] = 1.0, -1.0  # fingers 0 and 1 swung to 6 deg apart: they overlap
    hand.set_state(q, grasp.R_base_object, grasp.p_base_object)
    for margin in (0.0, 5e-3):
        reported = hand.unexpected_contacts(margin)
        assert {(a, b) for a, b, _ in reported} == _brute_force_contacts(hand, margin)
        assert ("f0_link2", "f1_link2") in {(a, b) for a, b, _ in reported}
        for a, b, dist in reported:
            assert dist <= margin
            assert mujoco.mj_geomDistance(
                hand.model, hand.data, hand.model.geom(a).id, hand.model.geom(b).id, 1.0, None
            ) == pytest.approx(dist, abs=1e-9)


def test_unexpected_contacts_ignore_the_three_grasp_contacts(
    hand: HandModel, grasp: InitialGrasp
) -> None:
    hand.set_state(grasp.q, grasp.R_base_object, grasp.p_base_object - [0, 0, 0.004])
    assert all(hand.contact_object_distance(i) < -1e-3 for i in range(3))
    assert hand.unexpected_contacts(0.0) == []
    # Lowered far enough, the sphere hits the link-2 capsules: that is reported.
    hand.set_state(grasp.q, grasp.R_base_object, grasp.p_base_object - [0, 0, 0.05])
    names = {frozenset((a, b)) for a, b, _ in hand.unexpected_contacts(0.0)}
    assert frozenset(("f0_link2", "object_geom")) in names


# ----------------------------------------------------------------------------- state and kinematics


def test_set_state_round_trips_the_object_pose(hand: HandModel) -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        R = _random_rotation(rng)
        p = rng.uniform(-0.05, 0.05, size=3) + [0, 0, 0.3]
        q = rng.uniform(-0.5, 0.5, size=9)
        hand.set_state(q, R, p)
        R_out, p_out = hand.object_pose()
        assert np.allclose(R_out, R, rtol=0, atol=1e-12)
        assert np.allclose(p_out, p, rtol=0, atol=1e-15)
        assert np.allclose(hand.joint_positions(), q, rtol=0, atol=0)
        quat = hand.data.qpos[12:16]  # hand qpos 0..8, then the free joint: position, quat
        assert np.allclose(np.abs(quat @ matrix_to_quat(R)), 1.0, rtol=0, atol=1e-12)


def test_set_state_object_velocity_convention(hand: HandModel) -> None:
    """V_object = (v, omega) in the base frame: integrating qvel moves the pose accordingly."""
    rng = np.random.default_rng(4)
    R = _random_rotation(rng)
    p = np.array([0.01, -0.02, 0.3])
    v, omega = rng.normal(size=3), rng.normal(size=3)
    hand.set_state(np.zeros(9), R, p, qd=rng.normal(size=9), V_object=np.r_[v, omega])
    qpos = hand.data.qpos.copy()
    dt = 1e-3
    mujoco.mj_integratePos(hand.model, qpos, hand.data.qvel, dt)
    assert np.allclose(qpos[9:12], p + v * dt, rtol=0, atol=1e-15)
    assert np.allclose(quat_to_matrix(qpos[12:16]), exp_map(omega * dt) @ R, rtol=0, atol=1e-12)
    # and MuJoCo's own object velocity (world-oriented, at the body) agrees
    mujoco.mj_comVel(hand.model, hand.data)
    vel = np.zeros(6)
    mujoco.mj_objectVelocity(
        hand.model, hand.data, mujoco.mjtObj.mjOBJ_BODY, hand.object_body_id, vel, 0
    )
    assert np.allclose(vel[:3], omega, rtol=0, atol=1e-12)
    assert np.allclose(vel[3:], v, rtol=0, atol=1e-12)


def _point_and_rotation(hand: HandModel, i: int, q: np.ndarray, local: np.ndarray):
    hand.set_state(q, np.eye(3), [0, 0, 0.3])
    R_base_plate, p_base_plate = hand.contact_geom_pose(i)
    return p_base_plate + R_base_plate @ local, R_base_plate


def test_point_jacobian_matches_finite_differences(hand: HandModel, grasp: InitialGrasp) -> None:
    rng = np.random.default_rng(5)
    h = 1e-6
    for trial in range(3):
        q0 = grasp.q + (0 if trial == 0 else 1) * rng.uniform(-0.3, 0.3, size=9)
        for i in range(3):
            local = np.array([rng.uniform(-0.075, 0.075), rng.uniform(-0.035, 0.035), 0.005])
            point, _ = _point_and_rotation(hand, i, q0, local)
            jacp, jacr = hand.point_jacobian(i, point)
            assert jacp.shape == (3, 9) and jacr.shape == (3, 9)
            fd_p = np.zeros((3, 9))
            fd_r = np.zeros((3, 9))
            for j in range(9):
                dq = np.zeros(9)
                dq[j] = h
                p_plus, R_plus = _point_and_rotation(hand, i, q0 + dq, local)
                p_minus, R_minus = _point_and_rotation(hand, i, q0 - dq, local)
                fd_p[:, j] = (p_plus - p_minus) / (2 * h)
                fd_r[:, j] = log_map(R_plus @ R_minus.T) / (2 * h)
            assert np.allclose(jacp, fd_p, rtol=0, atol=1e-8), np.abs(jacp - fd_p).max()
            assert np.allclose(jacr, fd_r, rtol=0, atol=1e-8), np.abs(jacr - fd_r).max()
            others = np.setdiff1d(np.arange(9), hand.finger_joints[i])
            assert np.all(jacp[:, others] == 0) and np.all(jacr[:, others] == 0)


def test_contact_jacobian_is_block_diagonal(hand: HandModel, grasp: InitialGrasp) -> None:
    hand.set_state(grasp.q, grasp.R_base_object, grasp.p_base_object)
    J = contact_jacobian(hand, grasp.contact_points_in_base)
    for i in range(3):
        for j in range(3):
            block = J[3 * i : 3 * i + 3, 3 * j : 3 * j + 3]
            assert np.linalg.matrix_rank(block) == (3 if i == j else 0)


# ----------------------------------------------------------------------------- dynamics


def _fresh_forward(hand: HandModel, energy: bool = False) -> tuple[mujoco.MjModel, mujoco.MjData]:
    m = copy.deepcopy(hand.model)
    if energy:
        m.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    d = mujoco.MjData(m)
    d.qpos[:] = hand.data.qpos
    d.qvel[:] = hand.data.qvel
    mujoco.mj_forward(m, d)
    return m, d


def test_mass_matrix_is_spd_and_matches_kinetic_energy(
    hand: HandModel, grasp: InitialGrasp
) -> None:
    rng = np.random.default_rng(6)
    for _ in range(5):
        q = grasp.q + rng.uniform(-0.4, 0.4, size=9)
        qd = rng.normal(size=9)
        hand.set_state(q, np.eye(3), grasp.p_base_object, qd=qd)
        M = hand.hand_mass_matrix()
        assert M.shape == (9, 9)
        assert np.allclose(M, M.T, rtol=0, atol=1e-15)
        assert np.min(np.linalg.eigvalsh(M)) > 0
        m, d = _fresh_forward(hand, energy=True)
        assert 0.5 * qd @ M @ qd == pytest.approx(d.energy[1], rel=1e-12, abs=1e-15)
        M_full = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M_full)
        assert np.allclose(M, M_full[:9, :9], rtol=0, atol=1e-14)
        # fingers do not couple, and the object is a separate tree
        for i in range(3):
            for j in range(3):
                if i != j:
                    assert np.all(M[3 * i : 3 * i + 3, 3 * j : 3 * j + 3] == 0)
        assert np.all(M_full[:9, 9:] == 0)


def test_bias_forces_at_rest_are_gravity_torques(hand: HandModel, grasp: InitialGrasp) -> None:
    """qfrc_bias at qd = 0 equals dU/dq, U the potential energy of the links (central FD)."""

    def potential(q: np.ndarray) -> float:
        hand.set_state(q, np.eye(3), grasp.p_base_object)
        masses = hand.model.body_mass
        return float(-np.sum(masses[:, None] * hand.data.xipos * hand.gravity))

    rng = np.random.default_rng(7)
    q0 = grasp.q + rng.uniform(-0.3, 0.3, size=9)
    h = 1e-6
    dU = np.array([(potential(q0 + h * e) - potential(q0 - h * e)) / (2 * h) for e in np.eye(9)])
    hand.set_state(q0, np.eye(3), grasp.p_base_object)
    bias = hand.hand_bias_forces()
    assert np.allclose(bias, dU, rtol=0, atol=1e-8)
    rne = np.zeros(hand.model.nv)
    m, d = _fresh_forward(hand)
    mujoco.mj_rne(m, d, 0, rne)
    assert np.allclose(bias, rne[:9], rtol=0, atol=1e-14)


def test_bias_forces_with_velocity_match_mj_forward(hand: HandModel, grasp: InitialGrasp) -> None:
    rng = np.random.default_rng(8)
    hand.set_state(grasp.q, np.eye(3), grasp.p_base_object, qd=rng.normal(size=9))
    bias = hand.hand_bias_forces()
    _, d = _fresh_forward(hand)
    assert np.allclose(bias, d.qfrc_bias[:9], rtol=0, atol=1e-13)
    # the cached dynamics are refreshed after a state change
    hand.set_state(grasp.q, np.eye(3), grasp.p_base_object)
    hand.update_dynamics()
    hand.set_state(grasp.q, np.eye(3), grasp.p_base_object, qd=np.ones(9))
    _, d = _fresh_forward(hand)
    assert np.allclose(hand.hand_bias_forces(), d.qfrc_bias[:9], rtol=0, atol=1e-13)


# ----------------------------------------------------------------------------- construction


def test_xml_round_trip(hand: HandModel) -> None:
    again = HandModel.from_xml_string(hand.xml)
    assert again.model.nq == hand.model.nq
    assert np.array_equal(again.model.body_mass, hand.model.body_mass)
    assert np.array_equal(again.model.key_qpos, hand.model.key_qpos)
    assert HandModel.from_xml_path(ASSET).xml == hand.xml


def _assert_one_line(err: pytest.ExceptionInfo[ModelError], *fragments: str) -> None:
    message = str(err.value)
    assert "\n" not in message
    for fragment in fragments:
        assert fragment in message, message


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope.xml"
    with pytest.raises(ModelError) as err:
        HandModel.from_xml_path(path)
    _assert_one_line(err, str(path), "not found")


def test_undecodable_file(tmp_path: Path) -> None:
    path = tmp_path / "binary.xml"
    path.write_bytes(b"\xff\xfe\x00<mujoco>")
    with pytest.raises(ModelError) as err:
        HandModel.from_xml_path(path)
    _assert_one_line(err, str(path), "cannot read")


def test_malformed_xml(tmp_path: Path) -> None:
    path = tmp_path / "bad.xml"
    path.write_text("<mujoco><worldbody><body></worldbody>")
    with pytest.raises(ModelError) as err:
        HandModel.from_xml_path(path)
    _assert_one_line(err, str(path), "malformed")


def test_renamed_object_geom_and_joint_are_found_from_the_model(tmp_path: Path) -> None:
    # Names are read from the model (HandDescription), not required literals.
    path = tmp_path / "renamed.xml"
    xml = ASSET.read_text().replace('name="object_geom"', 'name="ball"')
    path.write_text(xml.replace('"f2_j3"', '"wrist"'))
    hand = HandModel.from_xml_path(path)
    assert hand.object_geom_name == "ball"
    assert hand.joint_names[-1] == "wrist"
    assert hand.torque_limit.tolist() == HandModel.default().torque_limit.tolist()


def test_model_without_a_free_body_names_the_problem() -> None:
    xml = re.sub(r"<keyframe>.*</keyframe>", "", ASSET.read_text(), flags=re.S)
    xml = re.sub(r"<joint name=\"object_free\"[^>]*>", "", xml)
    with pytest.raises(ModelError) as err:
        HandModel.from_xml_string(xml)
    _assert_one_line(err, "no body with a free joint")


def test_model_without_torque_limits_needs_torque_limit() -> None:
    xml = re.sub(r'(ctrlrange|forcerange)="[^"]*"', "", ASSET.read_text())
    with pytest.raises(ModelError) as err:
        HandModel.from_xml_string(xml)
    _assert_one_line(err, "no torque limit for joint 'f0_j1'", "f0_m1", "--torque-limit")
    hand = HandModel.from_xml_string(xml, torque_limit=2.5)
    assert hand.torque_limit.tolist() == [2.5] * 9


def test_unsupported_contact_geom_type_is_named(tmp_path: Path) -> None:
    # A mesh geom on finger 0's third link as its contact: not a surface CONNECT can roll on.
    (tmp_path / "tet.obj").write_text(
        "v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
    )
    xml = ASSET.read_text().replace(
        "<worldbody>", '<asset><mesh name="tet" file="tet.obj"/></asset><worldbody>', 1
    )
    xml = xml.replace(
        '<geom name="f0_plate"', '<geom name="f0_tip" type="mesh" mesh="tet"/><geom name="f0_plate"'
    )
    (tmp_path / "hand.xml").write_text(xml)
    with pytest.raises(ModelError) as err:
        HandModel.from_xml_path(tmp_path / "hand.xml", contacts=["f0_tip", "f1_plate", "f2_plate"])
    _assert_one_line(err, "'f0_tip'", "is a mesh", "supported geom types", "capsule")


def test_contact_geom_off_every_chain_is_named() -> None:
    with pytest.raises(ModelError) as err:
        HandModel.from_xml_string(ASSET.read_text(), contacts=["palm", "f1_plate", "f2_plate"])
    _assert_one_line(err, "'palm'", "no joint moves", "kinematic chain")


def test_unknown_contact_name_lists_the_colliding_geoms() -> None:
    with pytest.raises(ModelError) as err:
        HandModel.from_xml_string(ASSET.read_text(), contacts=["thumb", "f1_plate", "f2_plate"])
    _assert_one_line(err, "no geom or body 'thumb'", "'f0_plate'", "'object_geom'")


# ----------------------------------------------------------------------------- the hand at a state


def test_set_configuration_is_set_state_at_the_poses_q_and_object_pose(
    hand: HandModel, grasp: InitialGrasp
) -> None:
    rng = np.random.default_rng(3)
    R, p = _random_rotation(rng), grasp.p_base_object + rng.normal(scale=0.01, size=3)
    q = grasp.q + rng.normal(scale=0.1, size=9)
    qd, V = rng.normal(size=9), rng.normal(size=6)
    hand.set_state(q, R, p, qd, V)
    expected = (hand.data.qpos.copy(), hand.data.qvel.copy(), hand.data.geom_xmat.copy())
    hand.set_state(grasp.q, grasp.R_base_object, grasp.p_base_object)
    pose = InitialGrasp(R, p, q, *(np.zeros((3, 3)) for _ in range(4)))
    hand.set_configuration(pose, qd, V)
    got = (hand.data.qpos, hand.data.qvel, hand.data.geom_xmat)
    for a, b in zip(expected, got, strict=True):
        np.testing.assert_array_equal(a, b)


def test_contact_surfaces_and_their_placements(hand: HandModel, grasp: InitialGrasp) -> None:
    """The paper's hand: the sphere's frame is the object frame, each finger's surface is the
    +z face of its plate (the face towards the object), and a point goes into a finger
    surface's frame and back by finger_surface_pose."""
    hand.set_configuration(grasp)
    obj, R_object_surface, p_object_surface = hand.object_surface()
    assert obj.geom_id == hand.object_geom_id
    np.testing.assert_array_equal(R_object_surface, np.eye(3))
    np.testing.assert_array_equal(p_object_surface, np.zeros(3))
    rng = np.random.default_rng(4)
    for i in range(hand.n_fingers):
        assert hand.contact_face_towards(i, grasp.p_base_object) == "+z"
        surface = hand.contact_surface(i, "+z")
        assert hand.contact_surface(i, "+z") is surface  # built once
        assert surface.geom_id == hand.contact_geom_ids[i] and surface.face == "+z"
        # The grasp's contact is the plate face's centre: (0, 0) on the face plane.
        local = hand.point_in_contact_surface(i, surface, grasp.contact_points_in_base[i])
        np.testing.assert_allclose(local, np.zeros(3), rtol=0, atol=1e-12)
        point = rng.normal(scale=0.05, size=3)
        local = hand.point_in_contact_surface(i, surface, point)
        R_SF, p_SF = hand.finger_surface_pose(i, surface.R_geom_surface, surface.p_geom_surface)
        np.testing.assert_allclose(p_SF + R_SF @ local, point, rtol=0, atol=1e-15)
        R_geom, _ = hand.contact_geom_pose(i)
        np.testing.assert_allclose(R_SF[:, 2], R_geom[:, 2], rtol=0, atol=1e-15)


# ----------------------------------------------------------------------------- 0.1 names


def test_the_plate_names_of_release_0_1_warn_and_answer_as_the_new_ones(
    hand: HandModel, grasp: InitialGrasp
) -> None:
    from reorient.model import hand_model as hm

    hand.set_state(grasp.q, grasp.R_base_object, grasp.p_base_object)
    pairs = [
        (lambda: hand.plate_geom_names, lambda: hand.contact_geom_names),
        (lambda: hand.plate_geom_ids, lambda: hand.contact_geom_ids),
        (lambda: hand.plate_body_ids, lambda: hand.contact_body_ids),
        (lambda: hand.plate_half_size, lambda: hand.contact_box_half_size),
        (lambda: hand.plate_pose(1), lambda: hand.contact_geom_pose(1)),
        (lambda: hand.plate_object_distance(1), lambda: hand.contact_object_distance(1)),
        (lambda: grasp.contact_points_in_plate, lambda: grasp.contact_points_in_contact_geom),
        (lambda: hm.contact_point_on_plate(hand, 1), lambda: hm.contact_point_on_face(hand, 1)),
        (lambda: hm.plate_face_gap(hand, 1), lambda: hm.contact_face_gap(hand, 1)),
    ]
    for old, new in pairs:
        with pytest.warns(DeprecationWarning, match="deprecated; use"):
            value = old()
        np.testing.assert_equal(value, new())
    assert hm.PLATE_OBJECT_DISTMAX == hm.CONTACT_OBJECT_DISTMAX
