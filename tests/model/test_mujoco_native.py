"""MuJoCo's C functions called from compiled code (mujoco_native) against the bindings.

Every compiled helper runs on the MjModel/MjData that :class:`HandModel` owns, through the
addresses in :meth:`HandModel.native`. The second paths are the ``mujoco`` Python bindings
(``HandModel.set_state``, ``mj_jacBody``, ``mj_collision`` via ``unexpected_contacts``,
``mj_makeM`` + ``mj_rne`` via ``hand_mass_matrix`` / ``hand_bias_forces``, ``mj_inverse``
via ``HandModel.inverse_dynamics``) and, where MuJoCo's two collision paths disagree,
the exact geometry of the pair (two boxes: bounded least squares and the separating-axis
theorem, written out here).

Where both paths run the same C function on the same numbers (kinematics, Jacobians) the
results must be identical bit for bit; where they run different algorithms (composite
rigid body + bias vs one recursive Newton-Euler pass) they agree to double-precision
round-off.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.optimize import lsq_linear

from reorient import so3
from reorient.model import mujoco_native as mn
from reorient.model.configuration import Configuration
from reorient.model.hand_model import HandModel

FloatArray = NDArray[np.float64]

#: MuJoCo's kinematic arrays that ``mj_kinematics`` + ``mj_comPos`` fill.
KINEMATIC_FIELDS = (
    "qpos", "xpos", "xquat", "xmat", "xipos", "ximat", "xanchor", "xaxis", "geom_xpos",
    "geom_xmat", "subtree_com", "cdof", "cinert",
)  # fmt: skip


def random_rotation(rng: np.random.Generator) -> FloatArray:
    """A rotation with a uniformly random axis and angle in [0, pi]."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return np.ascontiguousarray(so3.exp_map(axis * rng.uniform(0.0, math.pi)))


def special_rotations() -> list[FloatArray]:
    """Rotations where quaternion extraction is delicate: the identity, angles near 0,
    exactly pi (w = 0, the trace is -1) and near pi, and half turns about the axes."""
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    out = [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0])]
    out += [np.diag([-1.0, -1.0, 1.0])]
    for angle in (1e-12, 1e-7, 0.5 * math.pi, math.pi - 1e-7, math.pi - 1e-12, math.pi):
        out.append(so3.exp_map(axis * angle))
    return [np.ascontiguousarray(R) for R in out]


def native_set(hand: HandModel, q: FloatArray, R: FloatArray, x: FloatArray) -> None:
    nat = hand.native()
    mn.set_configuration(
        nat.model, nat.data, nat.qpos, nat.hand_qpos, nat.object_qpos, nat.quat,
        np.ascontiguousarray(q), np.ascontiguousarray(R), np.ascontiguousarray(x),
    )  # fmt: skip


def snapshot(hand: HandModel) -> dict[str, FloatArray]:
    return {name: getattr(hand.data, name).copy() for name in KINEMATIC_FIELDS}


def random_configuration(
    rng: np.random.Generator, hand: HandModel, c_init: Configuration
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Joint angles anywhere in their ranges, any orientation, the object near x_init."""
    q = rng.uniform(hand.joint_range[:, 0], hand.joint_range[:, 1])
    x = c_init.p_base_object + rng.normal(0.0, 0.02, 3)
    return q, random_rotation(rng), x


# --------------------------------------------------------------------- configuration


def test_native_hand_is_a_view_of_the_models_data(hand: HandModel) -> None:
    nat = hand.native()
    assert hand.native() is nat  # one handle per model
    assert int(nat.model) == hand.model._address and int(nat.data) == hand.data._address
    for name in ("qpos", "qvel", "qacc", "geom_xmat", "geom_xpos", "xpos"):
        assert np.shares_memory(getattr(nat, name), getattr(hand.data, name)), name
    m = hand.model
    joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in hand.joint_names]
    np.testing.assert_array_equal(nat.hand_qpos, m.jnt_qposadr[joints])
    np.testing.assert_array_equal(nat.hand_dofs, hand.hand_dof_indices)


def test_set_configuration_equals_set_state(hand: HandModel, c_init: Configuration) -> None:
    """Same C calls (mju_mat2Quat, mj_kinematics, mj_comPos) on the same numbers: every
    kinematic array of MjData is identical bit for bit, whatever state came before."""
    rng = np.random.default_rng(101)
    rotations = special_rotations() + [random_rotation(rng) for _ in range(30)]
    for R in rotations:
        q, _, x = random_configuration(rng, hand, c_init)
        hand.set_state(q, R, x)
        expected = snapshot(hand)
        # scramble the state, then set the same configuration natively
        hand.set_state(*random_configuration(rng, hand, c_init))
        native_set(hand, q, R, x)
        got = snapshot(hand)
        for name in KINEMATIC_FIELDS:
            np.testing.assert_array_equal(got[name], expected[name], err_msg=name)
        # and what was written is the requested configuration
        np.testing.assert_array_equal(hand.joint_positions(), q)
        R_now, x_now = hand.object_pose()
        np.testing.assert_array_equal(x_now, x)
        np.testing.assert_allclose(R_now, R, rtol=0, atol=2e-15)


def test_quaternion_written_by_set_configuration_represents_R(
    hand: HandModel, c_init: Configuration
) -> None:
    """qpos holds the quaternion of R (w, x, y, z): it equals so3.matrix_to_quat up to sign
    and maps back to R. Both are a few flops from a rotation matrix whose entries are exact
    to 1 ulp, so they agree to a few ulp (1e-15), also at angle pi (w = 0) and near 0."""
    rng = np.random.default_rng(102)
    nat = hand.native()
    adr = nat.object_qpos + 3
    for R in special_rotations() + [random_rotation(rng) for _ in range(50)]:
        native_set(hand, c_init.q, R, c_init.p_base_object)
        quat = hand.data.qpos[adr : adr + 4].copy()
        assert np.linalg.norm(quat) == pytest.approx(1.0, abs=1e-15)
        reference = so3.matrix_to_quat(R)
        err = min(np.abs(quat - reference).max(), np.abs(quat + reference).max())
        assert err <= 1e-15, (R, quat, reference)
        np.testing.assert_allclose(so3.quat_to_matrix(quat), R, rtol=0, atol=2e-15)


def test_body_jacobians_equal_mj_jacBody(hand: HandModel, c_init: Configuration) -> None:
    """The same C function at the same state: identical to the bindings' mj_jacBody, for
    the plates (what CONNECT uses) and every other body, in the order asked for."""
    m, d = hand.model, hand.data
    nat = hand.native()
    rng = np.random.default_rng(103)
    bodies = np.concatenate((hand.contact_body_ids[::-1], np.arange(1, m.nbody))).astype(np.int64)
    jacp = np.full((len(bodies), 3, m.nv), np.nan)
    jacr = np.full((len(bodies), 3, m.nv), np.nan)
    ref_p, ref_r = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for _ in range(20):
        q, R, x = random_configuration(rng, hand, c_init)
        native_set(hand, q, R, x)
        mn.body_jacobians(nat.model, nat.data, bodies, jacp, jacr)
        for i, body in enumerate(bodies):
            mujoco.mj_jacBody(m, d, ref_p, ref_r, int(body))
            np.testing.assert_array_equal(jacp[i], ref_p)
            np.testing.assert_array_equal(jacr[i], ref_r)
        # not trivially zero: finger 2's plate moves with its own three joints only
        plate = np.vstack((jacp[0], jacr[0]))[:, hand.hand_dof_indices]
        assert np.linalg.matrix_rank(plate[:, 6:9]) == 3 and np.all(plate[:, :6] == 0.0)


# ------------------------------------------------------------------------ collisions


def box_box_distance(
    c1: FloatArray, R1: FloatArray, h1: FloatArray, c2: FloatArray, R2: FloatArray, h2: FloatArray
) -> float:
    """Exact signed distance of two boxes (centre, rotation, half sizes) [m].

    Separated: the least distance between a point of each box, a bounded linear least
    squares problem in the boxes' local coordinates (solved to ~1e-15 m by BVLS).
    Overlapping: minus the penetration depth, the least overlap of the projections onto
    the 15 separating axes (the face normals of both boxes and the cross products of their
    edges), which for convex polytopes is exactly the depth.
    """
    A = np.hstack((R1, -R2))
    b = c2 - c1
    bound = np.concatenate((h1, h2))
    fit = lsq_linear(A, b, bounds=(-bound, bound), method="bvls", tol=1e-15)
    gap = float(np.linalg.norm(A @ fit.x - b))
    if gap > 1e-12:
        return gap
    axes = [R1[:, i] for i in range(3)] + [R2[:, i] for i in range(3)]
    axes += [np.cross(R1[:, i], R2[:, j]) for i in range(3) for j in range(3)]
    depth = math.inf
    for a in axes:
        norm = float(np.linalg.norm(a))
        if norm < 1e-9:  # parallel edges: their axis is one of the face normals
            continue
        a = a / norm
        reach = float(h1 @ np.abs(R1.T @ a) + h2 @ np.abs(R2.T @ a))
        depth = min(depth, reach - abs(float(a @ b)))
    return -depth


#: mj_geomDistance's box-box distances come from MuJoCo's GJK (separated: exact for
#: polytopes, it ends on the closest features; observed error 1e-16 m) and EPA
#: (penetrating: its polytope lies inside the Minkowski difference, so the depth it
#: reports is never more than the true depth; it stops after opt.ccd_iterations = 35
#: expansions, and on two boxes the depth it reports can be several % short).
SEPARATED_BOX_TOLERANCE = 1e-12
#: Every other checked pair (capsule-capsule, capsule-box, capsule-sphere) is computed by
#: the same analytic collision function in both paths: the same number to round-off.
PAIR_TOLERANCE = 1e-9


@pytest.mark.parametrize("margin", [0.0, 0.005])
def test_closest_checked_pair_agrees_with_collision_detection(
    hand: HandModel, c_init: Configuration, margin: float
) -> None:
    """closest_checked_pair (mj_geomDistance, bounding-sphere culling, first pair in
    checked_pairs order) against unexpected_contacts (mj_collision) at random
    configurations, about 70 % of them colliding.

    Each pair is also checked alone (a one-row pair list): then it is reported iff it is
    within ``margin``, at the distance mj_collision reports. For the three plate-plate
    (box-box) pairs MuJoCo's two paths differ (mj_collision's box-box distances are off by
    up to ~1e-3 m and, with a positive margin, it misses a few pairs that are within the
    margin; mj_geomDistance matches the exact distance), so those pairs are checked
    against the exact box distance instead.
    """
    m, d = hand.model, hand.data
    nat = hand.native()
    pairs = nat.checked_pairs
    names = hand.checked_geom_pairs
    is_box = [
        bool(m.geom_type[g1] == mujoco.mjtGeom.mjGEOM_BOX
             and m.geom_type[g2] == mujoco.mjtGeom.mjGEOM_BOX)
        for g1, g2 in pairs
    ]  # fmt: skip
    assert sum(is_box) == 3  # the plate pairs
    rng = np.random.default_rng(104 + int(margin * 1000))
    colliding = clear = near_not_touching = 0
    for _ in range(300):
        q, R, x = random_configuration(rng, hand, c_init)
        x = x + [0.0, 0.0, -0.03]  # lower the sphere onto the links in many samples
        hand.set_state(q, R, x)
        hits = {(g1, g2): dist for g1, g2, dist in hand.unexpected_contacts(margin)}
        native_set(hand, q, R, x)
        first, dist = mn.closest_checked_pair(
            nat.model, nat.data, nat.geom_xpos, nat.geom_rbound, pairs, margin
        )
        alone = []
        for k in range(len(pairs)):
            hit, d_k = mn.closest_checked_pair(
                nat.model, nat.data, nat.geom_xpos, nat.geom_rbound, pairs[k : k + 1], margin
            )
            assert hit in (-1, 0)
            alone.append(d_k if hit == 0 else None)
            if is_box[k]:
                g1, g2 = (int(g) for g in pairs[k])
                exact = box_box_distance(
                    d.geom_xpos[g1], d.geom_xmat[g1].reshape(3, 3), m.geom_size[g1],
                    d.geom_xpos[g2], d.geom_xmat[g2].reshape(3, 3), m.geom_size[g2],
                )  # fmt: skip
                if abs(exact - margin) > 1e-9:  # not decided by round-off
                    assert (hit == 0) is (exact <= margin), (names[k], d_k, exact)
                if hit == 0 and exact > 0.0:
                    assert d_k == pytest.approx(exact, abs=SEPARATED_BOX_TOLERANCE)
                elif hit == 0:  # penetrating: the right sign, a depth never too large
                    assert exact - 1e-12 <= d_k < 0.0, (names[k], d_k, exact)
            else:
                assert (hit == 0) is (names[k] in hits), (names[k], d_k, hits)
                if hit == 0:
                    assert d_k == pytest.approx(hits[names[k]], abs=PAIR_TOLERANCE)
                    near_not_touching += d_k > 0.0
        # The full call reports the first pair (in checked_pairs order) within the margin.
        reported = [k for k, v in enumerate(alone) if v is not None]
        if reported:
            colliding += 1
            assert first == reported[0]
            assert dist == alone[first]
            assert dist <= margin
        else:
            clear += 1
            assert (first, dist) == (-1, math.inf)
        if margin == 0.0:
            # Touching or penetrating: both paths agree on the verdict for the whole hand.
            assert (first < 0) is (not hits)
    assert colliding >= 60 and clear >= 60, (colliding, clear)
    if margin > 0.0:
        assert near_not_touching > 0  # the margin was exercised, not only penetrations


def test_closest_checked_pair_is_clear_at_c_init(hand: HandModel, c_init: Configuration) -> None:
    """At the initial grasp nothing but the three planned contacts touches (check_grasp),
    so the check is clear; lowering the sphere by 3 cm puts it on a finger's link 2
    (test_connect's collision case), reported with a negative distance."""
    nat = hand.native()
    native_set(hand, c_init.q, c_init.R_base_object, c_init.p_base_object)
    pair, dist = mn.closest_checked_pair(
        nat.model, nat.data, nat.geom_xpos, nat.geom_rbound, nat.checked_pairs, 0.0
    )
    assert (pair, dist) == (-1, math.inf)
    native_set(hand, c_init.q, c_init.R_base_object, c_init.p_base_object + [0, 0, -0.03])
    pair, dist = mn.closest_checked_pair(
        nat.model, nat.data, nat.geom_xpos, nat.geom_rbound, nat.checked_pairs, 0.0
    )
    assert pair >= 0 and dist < 0.0
    g1, g2 = hand.checked_geom_pairs[pair]
    assert {g1, g2} & {"object_geom"} and "link2" in g1 + g2


# ----------------------------------------------------------------- inverse dynamics


def hand_with_armature() -> HandModel:
    """The packaged model with joint armature, which mj_rne leaves out and
    hand_inverse_dynamics must add (the packaged model has none)."""
    xml = HandModel.default().xml
    default_joint = '<joint type="hinge" limited="true"/>'
    assert default_joint in xml
    return HandModel.from_xml_string(
        xml.replace(default_joint, '<joint type="hinge" limited="true" armature="0.02"/>')
    )


@pytest.mark.parametrize("armature", [False, True], ids=["packaged", "with-armature"])
def test_hand_inverse_dynamics_equals_the_bindings(
    hand: HandModel, c_init: Configuration, armature: bool
) -> None:
    """tau = M_H qdd + h_H by one mj_rne pass, against (a) mj_makeM's mass matrix times qdd
    plus mj_rne's bias forces (hand_mass_matrix, hand_bias_forces) and (b) mj_inverse with
    zero contact forces (HandModel.inverse_dynamics, object at rest at qpos0).

    Different algorithms over the same O(1) quantities: they agree to round-off, 1e-12
    relative to |M qdd| + |h|. The hand's rows do not depend on the object's velocity
    (separate kinematic trees): identical for V_O = 0.
    """
    model = hand_with_armature() if armature else hand
    if armature:
        assert np.all(model.model.dof_armature[model.hand_dof_indices] == 0.02)
    nat = model.native()
    rng = np.random.default_rng(105)
    tau = np.empty(9)
    tau_still = np.empty(9)
    for _ in range(25):
        q, R, x = random_configuration(rng, model, c_init)
        qd = rng.normal(0.0, 2.0, 9)
        qdd = rng.normal(0.0, 20.0, 9)
        V = rng.normal(0.0, 1.0, 6)
        model.set_state(q, R, x, qd, V)
        M = model.hand_mass_matrix().copy()
        h = model.hand_bias_forces().copy()
        qvel_bindings = model.data.qvel.copy()
        by_crb = M @ qdd + h
        by_inverse = model.inverse_dynamics(q, qd, qdd, np.zeros((3, 3)), np.zeros((3, 3)))
        # garbage in the velocity/acceleration buffers must not matter
        model.data.qvel[:] = rng.normal(size=model.model.nv)
        model.data.qacc[:] = rng.normal(size=model.model.nv)
        native_set(model, q, R, x)
        mn.hand_inverse_dynamics(
            nat.model, nat.data, nat.qvel, nat.qacc, nat.hand_dofs, nat.object_dof,
            nat.armature, nat.rne, qd, qdd, R, V, tau,
        )  # fmt: skip
        # the velocities written are set_state's (object: v, then R^T omega)
        np.testing.assert_allclose(model.data.qvel, qvel_bindings, rtol=0, atol=1e-15)
        scale = float(np.abs(M).max() * np.abs(qdd).max() + np.abs(h).max())
        np.testing.assert_allclose(tau, by_crb, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(tau, by_inverse, rtol=0, atol=1e-12 * scale)
        mn.hand_inverse_dynamics(
            nat.model, nat.data, nat.qvel, nat.qacc, nat.hand_dofs, nat.object_dof,
            nat.armature, nat.rne, qd, qdd, R, np.zeros(6), tau_still,
        )  # fmt: skip
        np.testing.assert_array_equal(tau_still, tau)
        if armature:  # the armature term is there: without it tau is off by 0.02 qdd
            rne_only = tau - nat.armature * qdd
            assert np.abs(rne_only - by_crb).max() > 1e3 * 1e-12 * scale


def test_compiled_state_changes_do_not_leave_stale_dynamics(hand: HandModel) -> None:
    """After compiled code moved the hand (through the native handle), the mass matrix is
    that of the new state, not a cached one of the old state."""
    g = hand.initial_grasp()
    hand.set_state(g.q, g.R_base_object, g.p_base_object)
    M_old = hand.hand_mass_matrix().copy()
    q = g.q + 0.3
    native = hand.native()
    mn.set_configuration(
        native.model, native.data, native.qpos, native.hand_qpos, native.object_qpos,
        native.quat, q, np.ascontiguousarray(g.R_base_object), g.p_base_object,
    )  # fmt: skip
    M_new = hand.hand_mass_matrix().copy()
    hand.set_state(q, g.R_base_object, g.p_base_object)
    np.testing.assert_allclose(M_new, hand.hand_mass_matrix(), rtol=0, atol=1e-15)
    assert np.abs(M_new - M_old).max() > 1e-4
