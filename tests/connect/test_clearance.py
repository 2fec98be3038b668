"""Proven clearance (reorient.connect.clearance) against geometry and MuJoCo's own kinematics.

The bounds must be conservative: every lower bound on a distance at most MuJoCo's distance
(``mj_geomDistance``), every motion bound at least how far MuJoCo's kinematics moves a
geom's points; and they must prove something (a bound that never clears a pair would keep
every plan valid and only waste time, so that is tested too).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
import pytest
from numba import njit

from model_paths import ALLEGRO_SCENE
from reorient import so3
from reorient.connect import clearance
from reorient.connect import kinematic_kernel as kk
from reorient.connect.kinematic_kernel import hermite, hermite_deviation, hermite_range_excess
from reorient.connect.segments import ConnectSettings
from reorient.connect.trajectory import ObjectTrajectory
from reorient.model.configuration import Configuration
from reorient.model.hand_model import HandModel
from reorient.model.mujoco_native import mj_geomDistance, mj_kinematics

TIPS = ["ff_tip", "mf_tip", "rf_tip", "th_tip"]


@pytest.fixture(scope="module")
def allegro() -> HandModel:
    if not ALLEGRO_SCENE.is_file():
        pytest.skip(f"{ALLEGRO_SCENE} not present")
    return HandModel.from_xml_path(ALLEGRO_SCENE, contacts=TIPS, torque_limit=0.7)


def _random_segment(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, float]:
    c = rng.normal(size=3) * 0.05
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    a = float(rng.choice([0.0, rng.uniform(0.0, 0.08)]))
    return c, u, a


def _grid_distance(c1, u1, a1, c2, u2, a2, n: int = 801) -> float:  # type: ignore[no-untyped-def]
    s = np.linspace(-a1, a1, n)
    t = np.linspace(-a2, a2, n)
    p = c1 + s[:, None] * u1
    q = c2 + t[:, None] * u2
    return float(np.sqrt(((p[:, None, :] - q[None, :, :]) ** 2).sum(-1)).min())


def test_segment_distance_is_the_least_distance_of_the_segments() -> None:
    """Against a dense grid of both segments (an upper bound within its spacing)."""
    rng = np.random.default_rng(4)
    cases = [_random_segment(rng) + _random_segment(rng) for _ in range(150)]
    # parallel and antiparallel segments, overlapping and not, and crossing ones
    u = np.array([0.0, 0.0, 1.0])
    cases += [
        (np.zeros(3), u, 0.05, np.array([0.01, 0.0, 0.03]), u, 0.04),
        (np.zeros(3), u, 0.05, np.array([0.01, 0.0, 0.2]), -u, 0.04),
        (np.zeros(3), u, 0.05, np.zeros(3), np.array([1.0, 0.0, 0.0]), 0.05),
    ]
    for c1, u1, a1, c2, u2, a2 in cases:
        r = c1 - c2
        d = clearance.segment_distance(*r, *u1, a1, *u2, a2)
        grid = _grid_distance(c1, u1, a1, c2, u2, a2)
        spacing = 2.0 * max(a1, a2) / 800
        assert d <= grid + 1e-12
        assert d >= grid - spacing


def _random_state(hand: HandModel, rng: np.random.Generator) -> None:
    lo, hi = hand.joint_range[:, 0], hand.joint_range[:, 1]
    q = rng.uniform(lo, hi)
    hand.set_state(q, hand.data.xmat[hand.object_body_id].reshape(3, 3).copy(),
                   hand.data.xpos[hand.object_body_id].copy())  # fmt: skip


@pytest.mark.parametrize("which", ["paper", "allegro"])
def test_pair_lower_bound_is_below_mujocos_distance(
    which: str, hand: HandModel, request: pytest.FixtureRequest
) -> None:
    model_hand = hand if which == "paper" else request.getfixturevalue("allegro")
    native = model_hand.native()
    m, d = model_hand.model, model_hand.data
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(40):
        _random_state(model_hand, rng)
        mujoco.mj_kinematics(m, d)
        for g1, g2 in native.checked_pairs:
            lb = clearance.pair_lower_bound(d.geom_xpos, d.geom_xmat, native.geom_swept,
                                            int(g1), int(g2))  # fmt: skip
            true = mujoco.mj_geomDistance(m, d, int(g1), int(g2), 10.0, None)
            assert lb <= true + 1e-9, (g1, g2, lb, true)
            checked += 1
    assert checked > 0


def _hermite_state(
    q0: np.ndarray, v0: np.ndarray, q1: np.ndarray, v1: np.ndarray, h: float, s: float
) -> np.ndarray:
    return np.array([hermite(a, b, c, e, h, s) for a, b, c, e in zip(q0, v0, q1, v1, strict=True)])


def _geom_points(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> np.ndarray:
    """Points on the sphere of radius rbound about the centre, in the geom's frame, and the
    centre: the region the motion bound speaks for."""
    dirs = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1],
                     *([np.sign(i & 1) * 2 - 1, np.sign(i & 2) * 2 - 1, np.sign(i & 4) * 2 - 1]
                       for i in range(8))], dtype=float)  # fmt: skip
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    R = data.geom_xmat[g].reshape(3, 3)
    local = np.vstack(([0.0, 0.0, 0.0], float(model.geom_rbound[g]) * dirs))
    return data.geom_xpos[g] + local @ R.T


@pytest.mark.parametrize("which", ["paper", "allegro"])
def test_motion_bounds_hold_for_mujocos_kinematics(
    which: str, hand: HandModel, request: pytest.FixtureRequest
) -> None:
    """Random Hermite steps of the joints: no point of any geom moves farther from its place
    at the step's end than the bound says, at any of 21 instants of the step."""
    model_hand = hand if which == "paper" else request.getfixturevalue("allegro")
    native = model_hand.native()
    m, d = model_hand.model, model_hand.data
    nq = model_hand.n_joints
    rng = np.random.default_rng(11)
    lo, hi = model_hand.joint_range[:, 0], model_hand.joint_range[:, 1]
    R_obj = d.xmat[model_hand.object_body_id].reshape(3, 3).copy()
    x_obj = d.xpos[model_hand.object_body_id].copy()
    tight = 0.0
    for _ in range(25):
        q1 = rng.uniform(lo + 0.2, hi - 0.2)
        step = rng.uniform(0.01, 0.2)
        q0 = q1 + rng.normal(size=nq) * step
        h = 0.05
        v0, v1 = rng.normal(size=nq) * step / h, rng.normal(size=nq) * step / h
        dev = np.array([hermite_deviation(q0[j], v0[j], q1[j], v1[j], h, 0.0, 1.0, q1[j])
                        for j in range(nq)])  # fmt: skip
        model_hand.set_state(q1, R_obj, x_obj)
        mujoco.mj_kinematics(m, d)
        motion = np.empty(m.ngeom)
        clearance.motion_bounds(native.geom_levers, d.geom_xpos, native.geom_rbound, d.xanchor,
                                d.xaxis, native.hand_joint_ids, native.hand_joint_hinge, dev,
                                0.0, 0.0, motion)  # fmt: skip
        end_points = [_geom_points(m, d, g) for g in range(m.ngeom)]
        for s in np.linspace(0.0, 1.0, 21):
            model_hand.set_state(_hermite_state(q0, v0, q1, v1, h, s), R_obj, x_obj)
            mujoco.mj_kinematics(m, d)
            for g in range(m.ngeom):
                if m.geom_rbound[g] <= 0:
                    continue
                moved = np.linalg.norm(_geom_points(m, d, g) - end_points[g], axis=1).max()
                assert moved <= motion[g] + 1e-12, (g, s, moved, motion[g])
                if motion[g] > 0:
                    tight = max(tight, moved / motion[g])
    assert tight > 0.3  # the bound is not vacuous


def test_object_geoms_move_with_the_object(hand: HandModel) -> None:
    native = hand.native()
    g = hand.object_geom_id
    nq = hand.n_joints
    lever = native.geom_levers[g]
    assert lever[nq] == 1.0 and np.all(lever[:nq] == clearance.OFF_CHAIN)
    motion = np.empty(hand.model.ngeom)
    d = hand.data
    clearance.motion_bounds(native.geom_levers, d.geom_xpos, native.geom_rbound, d.xanchor, d.xaxis,
                            native.hand_joint_ids, native.hand_joint_hinge, np.zeros(nq), 0.002,
                            0.1, motion)  # fmt: skip
    # a point of the sphere at its radius moves by the travel plus radius times the turn
    assert motion[g] == pytest.approx(0.002 + lever[nq + 1] * 0.1)
    assert lever[nq + 1] >= hand.model.geom_size[g, 0]


def test_hermite_deviation_is_the_largest_deviation() -> None:
    rng = np.random.default_rng(5)
    for _ in range(300):
        q0, q1 = rng.normal(size=2)
        v0, v1 = rng.normal(size=2) * 20
        h = float(rng.uniform(0.001, 0.1))
        lo_s, hi_s = sorted(rng.uniform(0.0, 1.0, size=2))
        ref = float(rng.choice([q0, q1]))
        s = np.linspace(lo_s, hi_s, 4001)
        grid = max(abs(hermite(q0, v0, q1, v1, h, x) - ref) for x in s)
        dev = hermite_deviation(q0, v0, q1, v1, h, lo_s, hi_s, ref)
        assert grid - 1e-12 <= dev <= grid + 1e-6 * (1 + abs(v0) * h + abs(v1) * h)


def test_small_steps_are_proven_clear_and_large_ones_not(
    hand: HandModel, c_init: Configuration
) -> None:
    """At the paper's initial grasp a step of 1 mrad per joint clears every checked pair
    (the sub-samples are skipped); a step of 1 rad clears none of those within 5 cm."""
    native = hand.native()
    hand.set_state(c_init.q, c_init.R_base_object, c_init.p_base_object)
    m, d = hand.model, hand.data
    mujoco.mj_kinematics(m, d)
    margin = ConnectSettings().collision_margin
    motion = np.empty(m.ngeom)
    active = np.empty(len(native.checked_pairs), dtype=bool)
    close = [mujoco.mj_geomDistance(m, d, int(g1), int(g2), 10.0, None) < 0.05
             for g1, g2 in native.checked_pairs]  # fmt: skip
    counts = []
    for dev in (1e-3, 1.0):
        clearance.motion_bounds(native.geom_levers, d.geom_xpos, native.geom_rbound, d.xanchor,
                                d.xaxis, native.hand_joint_ids, native.hand_joint_hinge,
                                np.full(hand.n_joints, dev), 0.0, 0.0, motion)  # fmt: skip
        counts.append(clearance.unproven_pairs(d.geom_xpos, d.geom_xmat, native.geom_swept,
                                               native.checked_pairs, motion, margin, active))
    assert counts[0] == 0
    assert any(close) and np.all(active[close])


def test_swept_spheres_enclose_their_geoms(hand: HandModel) -> None:
    """Every vertex of a box and the far points of capsules and spheres lie within the
    enclosing capsule (distance to its segment at most its radius)."""
    m = hand.model
    swept = clearance.swept_spheres(m)
    for g in range(m.ngeom):
        axis, half, radius = swept[g]
        size = m.geom_size[g]
        kind = m.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            pts = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
            pts = pts * size
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            pts = np.array([[size[0], 0, size[1]], [0, 0, size[1] + size[0]], [0, size[0], 0]])
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            pts = np.array([[size[0], 0, 0], [0, 0, -size[0]]])
        else:
            continue
        k = int(axis)
        for p in pts:
            along = float(np.clip(p[k], -half, half)) if k >= 0 else 0.0
            nearest = np.zeros(3)
            if k >= 0:
                nearest[k] = along
            assert np.linalg.norm(p - nearest) <= radius + 1e-12
        assert math.isfinite(radius)


def test_prove_by_distance_uses_the_reference_pose_and_restores_the_state(
    hand: HandModel, c_init: Configuration
) -> None:
    """At a recorded pose (not MuJoCo's state) the exact distance decides, and MuJoCo's
    geom poses are left as they were."""
    native = hand.native()
    m, d = hand.model, hand.data
    hand.set_state(c_init.q, c_init.R_base_object, c_init.p_base_object)
    mujoco.mj_kinematics(m, d)
    ref_xpos, ref_xmat = d.geom_xpos.copy(), d.geom_xmat.copy()
    true = np.array([mujoco.mj_geomDistance(m, d, int(a), int(b), 10.0, None)
                     for a, b in native.checked_pairs])  # fmt: skip
    moved = c_init.q + 0.3
    hand.set_state(moved, c_init.R_base_object, c_init.p_base_object)
    mujoco.mj_kinematics(m, d)
    state_xpos, state_xmat = d.geom_xpos.copy(), d.geom_xmat.copy()
    # motion bounds that put the threshold between the closest pair's distance and the rest
    levels = np.unique(np.round(true, 6))  # the hand is symmetric: equal distances repeat
    threshold = 0.5 * (levels[0] + levels[1])
    close = true < threshold
    motion = np.full(m.ngeom, 0.5 * threshold)
    active = np.ones(len(native.checked_pairs), dtype=bool)
    left = clearance.prove_by_distance(native.model, native.data, d.geom_xpos, d.geom_xmat,
                                       ref_xpos, ref_xmat, False, native.checked_pairs, motion,
                                       0.0, active)  # fmt: skip
    assert left == close.sum() and np.array_equal(active, close)
    assert np.array_equal(d.geom_xpos, state_xpos) and np.array_equal(d.geom_xmat, state_xmat)


def test_a_joint_of_unbounded_reach_is_never_proven_clear() -> None:
    """A lever of inf (an unlimited slide joint up the chain) makes the geom's motion
    unbounded as soon as that joint moves, and contributes nothing while it rests."""
    levers = np.array([[math.inf, 0.1, 0.0, 0.0]])
    xpos, xaxis = np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    xanchor = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0]])
    out = np.empty(1)
    args = (levers, xpos, np.array([0.01]), xanchor, xaxis, np.array([0, 1]), np.ones(2))
    clearance.motion_bounds(*args, np.array([1e-3, 0.01]), 0.0, 0.0, out)
    assert out[0] == math.inf
    clearance.motion_bounds(*args, np.array([0.0, 0.01]), 0.0, 0.0, out)
    # joint 1 alone: its axis is 0.05 m from the centre, plus the centre's own motion bound
    # (0.1 x 0.01) and the turn of the geom's radius
    assert out[0] == pytest.approx(0.01 * (0.05 + 0.001) + 0.01 * 0.01)


# ------------------------------------------------------------ the proof against dense sampling
#: Accuracy [m] of ``mj_geomDistance`` here (its convex solver's tolerance is 1e-6 of these
#: sizes, the analytic pairs are far better): a proven pair sampled closer than the margin by
#: more than this is a real violation (the proof claims more than the margin, by
#: ``PROOF_SLACK`` = 1e-5 m).
DIST_TOL = 1e-6
#: The deepest violation [m] dense sampling may miss: the samples are spaced so that no point
#: of a sampled pair's geoms moves by more than this between any instant and its nearest
#: sample (:func:`speed_bounds`), so an instant where a proven pair is closer than
#: ``margin - DIST_TOL - MISS_TOL`` is always seen.
MISS_TOL = 2e-4
GEOM_TYPES = ("sphere", "capsule", "cylinder", "box", "ellipsoid")


@dataclass(frozen=True, eq=False)
class ProofCase:
    """A model whose proofs are checked: hand joints that move, joints held, an object.

    Attributes:
        model, data: the compiled model and a data of it.
        joint_ids: (nq,) the moving (hand) joints; hinge: (nq,) 1.0 for a hinge, 0.0 slide.
        hand_qpos: (nq,) their qpos addresses; lo, hi: (nq,) their ranges (+-inf: none).
        base_qpos: (model nq,) the qpos the intervals start from: qpos0 with every held
            joint at its held value.
        object_body: the body treated as the object (-1: none); object_qpos: the qpos
            address of its free joint, -1 when it is fixed (it moves only with the joints).
        pairs: (k, 2) int32, the checked pairs: geoms of two bodies, one of them moving.
        chain: (ngeom, nq) bool, joint k is on geom g's chain (the kinematic tree's answer).
        reach: (ngeom,) a bound [m] on the distance of every point of g from the anchor of
            any joint of its chain in any configuration, summed crudely and independently of
            :func:`clearance.motion_levers` (every body offset, three times every anchor
            offset, every slide's reach from qpos0, the geom's offset and bounding radius).
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    joint_ids: np.ndarray
    hinge: np.ndarray
    hand_qpos: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    base_qpos: np.ndarray
    object_body: int
    object_qpos: int
    pairs: np.ndarray
    chain: np.ndarray
    reach: np.ndarray


def _slide_reach(model: mujoco.MjModel, j: int) -> float:
    if not model.jnt_limited[j]:
        return math.inf
    qpos0 = float(model.qpos0[model.jnt_qposadr[j]])
    return float(np.max(np.abs(model.jnt_range[j] - qpos0)))


def proof_case(
    xml: str, moving: list[str], held: dict[str, float] | None = None, obj: str | None = None
) -> ProofCase:
    """The :class:`ProofCase` of an MJCF string: joints ``moving`` move, those of ``held``
    are held at the given values [rad or m], body ``obj`` (if any) is the object."""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name) for name in moving]
    assert min(jid, default=0) >= 0, moving
    ids = np.array(jid, dtype=np.int64)
    base = m.qpos0.copy()
    for name, value in (held or {}).items():
        base[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)]] = value
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, obj) if obj else -1
    free_kind = int(mujoco.mjtJoint.mjJNT_FREE)
    free = [j for j in range(m.njnt) if m.jnt_bodyid[j] == body and m.jnt_type[j] == free_kind]
    limited = m.jnt_limited[ids].astype(bool) if len(ids) else np.zeros(0, dtype=bool)
    rng_ = m.jnt_range[ids] if len(ids) else np.zeros((0, 2))
    chain = np.zeros((m.ngeom, len(ids)), dtype=bool)
    reach = np.zeros(m.ngeom)
    for g in range(m.ngeom):
        total = float(np.linalg.norm(m.geom_pos[g]) + m.geom_rbound[g])
        b = int(m.geom_bodyid[g])
        while b > 0:
            total += float(np.linalg.norm(m.body_pos[b]))
            for j in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                chain[g] |= ids == j
                kind = int(m.jnt_type[j])
                if kind in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_BALL)):
                    total += 3.0 * float(np.linalg.norm(m.jnt_pos[j]))
                elif kind == int(mujoco.mjtJoint.mjJNT_SLIDE):
                    total += _slide_reach(m, j)
                else:
                    total = math.inf
            b = int(m.body_parentid[b])
        reach[g] = total

    def moves(g: int) -> bool:
        b = int(m.geom_bodyid[g])
        while b > 0:
            if m.body_jntnum[b]:
                return True
            b = int(m.body_parentid[b])
        return False

    pairs = [(a, b) for a in range(m.ngeom) for b in range(a + 1, m.ngeom)
             if m.geom_bodyid[a] != m.geom_bodyid[b] and (moves(a) or moves(b))]  # fmt: skip
    return ProofCase(
        model=m, data=d, joint_ids=ids,
        hinge=(m.jnt_type[ids] == int(mujoco.mjtJoint.mjJNT_HINGE)).astype(np.float64),
        hand_qpos=m.jnt_qposadr[ids].astype(np.int64),
        lo=np.where(limited, rng_[:, 0], -np.inf), hi=np.where(limited, rng_[:, 1], np.inf),
        base_qpos=base, object_body=body,
        object_qpos=int(m.jnt_qposadr[free[0]]) if free else -1,
        pairs=np.array(pairs, dtype=np.int32).reshape(-1, 2), chain=chain, reach=reach,
    )  # fmt: skip


@dataclass(frozen=True, eq=False)
class HermiteInterval:
    """One step: the joints' cubic Hermite interpolant, the object's path (eq. (13)).

    Attributes:
        q0, v0, q1, v1: (nq,) the moving joints' values [rad or m] and velocities [/s] at
            the step's start and end; h: the step [s].
        pose: (16,) the object's path: start and end positions (3 + 3) [m], the start
            orientation (w, x, y, z) and the rotation axis (3) in the object's frame, the
            angle [rad], and the step's span (t_a, t_b) in the cubic time scaling: at
            ``s`` in [0, 1] the object is at ``D = d(t_a + s (t_b - t_a))`` of its path,
            ``d(u) = 3 u^2 - 2 u^3``.
    """

    q0: np.ndarray
    v0: np.ndarray
    q1: np.ndarray
    v1: np.ndarray
    h: float
    pose: np.ndarray


@njit(cache=True)
def _time_scaling(pose: np.ndarray, s: float) -> float:  # pragma: no cover - compiled
    u = pose[14] + s * (pose[15] - pose[14])
    return u * u * (3.0 - 2.0 * u)


@njit(cache=True)
def _set_qpos(
    qpos: np.ndarray, base: np.ndarray, hand_qpos: np.ndarray, q0: np.ndarray, v0: np.ndarray,
    q1: np.ndarray, v1: np.ndarray, h: float, object_qpos: int, pose: np.ndarray, s: float,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """qpos at instant ``s`` of the interval (the Hermite interpolant, the object's path)."""
    qpos[:] = base
    for k in range(hand_qpos.shape[0]):
        qpos[hand_qpos[k]] = hermite(q0[k], v0[k], q1[k], v1[k], h, s)
    if object_qpos >= 0:
        dd = _time_scaling(pose, s)
        for a in range(3):
            qpos[object_qpos + a] = pose[a] + dd * (pose[3 + a] - pose[a])
        c, sn = math.cos(0.5 * pose[13] * dd), math.sin(0.5 * pose[13] * dd)
        w1, x1, y1, z1 = pose[6], pose[7], pose[8], pose[9]
        x2, y2, z2 = sn * pose[10], sn * pose[11], sn * pose[12]
        qpos[object_qpos + 3] = w1 * c - x1 * x2 - y1 * y2 - z1 * z2
        qpos[object_qpos + 4] = w1 * x2 + x1 * c + y1 * z2 - z1 * y2
        qpos[object_qpos + 5] = w1 * y2 - x1 * z2 + y1 * c + z1 * x2
        qpos[object_qpos + 6] = w1 * z2 + x1 * y2 - y1 * x2 + z1 * c


@njit(cache=True)
def _sampled_least_distances(
    model: np.uint64, data: np.uint64, qpos: np.ndarray, base: np.ndarray,
    hand_qpos: np.ndarray, q0: np.ndarray, v0: np.ndarray, q1: np.ndarray, v1: np.ndarray,
    h: float, object_qpos: int, pose: np.ndarray, s_lo: float, s_hi: float, n: int,
    pairs: np.ndarray, sampled: np.ndarray, least: np.ndarray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """``least[p]`` := the least ``mj_geomDistance`` of each ``sampled`` pair at the n + 1
    evenly spaced instants of [s_lo, s_hi] (ends included)."""
    for i in range(n + 1):
        s = s_lo + (s_hi - s_lo) * i / n
        _set_qpos(qpos, base, hand_qpos, q0, v0, q1, v1, h, object_qpos, pose, s)
        mj_kinematics(model, data)
        for p in range(pairs.shape[0]):
            if sampled[p]:
                dist = mj_geomDistance(model, data, pairs[p, 0], pairs[p, 1], 1.0, np.uint64(0))
                least[p] = min(least[p], dist)


def _hermite_speed(q0: float, v0: float, q1: float, v1: float, h: float) -> float:
    """Largest |dq/ds| of the Hermite interpolant over s in [0, 1] (a quadratic in s)."""
    a = 6.0 * (q0 - q1) + 3.0 * h * (v0 + v1)
    b = -6.0 * (q0 - q1) - h * (4.0 * v0 + 2.0 * v1)
    c = h * v0
    candidates = [0.0, 1.0] + ([-b / (2.0 * a)] if a != 0.0 and 0.0 < -b / (2.0 * a) < 1.0 else [])
    return max(abs(a * s * s + b * s + c) for s in candidates)


def speed_bounds(case: ProofCase, step: HermiteInterval) -> np.ndarray:
    """(ngeom,) a bound [m per unit of s] on the speed of every point of each geom.

    A hinge's rate times ``reach`` (the point's distance from its axis), a slide's rate, and
    for the free object's geoms its speed plus its rate of turn times their distance from its
    origin (``|geom_pos| + rbound``); the largest rates over the whole step.
    """
    m = case.model
    rate = np.array([_hermite_speed(*z, step.h) for z in
                     zip(step.q0, step.v0, step.q1, step.v1, strict=True)])  # fmt: skip
    out = np.zeros(m.ngeom)
    for g in range(m.ngeom):
        hinges = float(np.sum(rate[case.chain[g] & (case.hinge > 0)]))
        out[g] = (hinges * case.reach[g] if hinges > 0.0 else 0.0) + float(
            np.sum(rate[case.chain[g] & (case.hinge == 0)])
        )
    if case.object_qpos >= 0:
        pose = step.pose
        dd = 1.5 * (pose[15] - pose[14])  # the largest rate of the time scaling
        for g in range(m.ngeom):
            if m.geom_bodyid[g] == case.object_body:
                r = float(np.linalg.norm(m.geom_pos[g]) + m.geom_rbound[g])
                out[g] += dd * (float(np.linalg.norm(pose[3:6] - pose[:3])) + abs(pose[13]) * r)
    return out


@dataclass(frozen=True, eq=False)
class IntervalCheck:
    """What the proof claimed over one interval and what dense sampling found.

    Attributes:
        by_swept, by_distance: (2, n_pairs) bool, the pairs proven clear over each half by
            the swept spheres, and by the exact distance of those they left.
        least: (2, n_pairs) the least sampled distance [m] of each sampled pair over each
            half (inf where not sampled: only the proven pairs, unless ``sample_all``).
        samples: instants sampled (both halves).
        margin: the collision margin [m].
    """

    by_swept: np.ndarray
    by_distance: np.ndarray
    least: np.ndarray
    samples: int
    margin: float

    @property
    def proven(self) -> np.ndarray:
        return self.by_swept | self.by_distance

    @property
    def violations(self) -> np.ndarray:
        """(2, n_pairs) bool: proven clear, yet sampled closer than the margin."""
        return self.proven & (self.least < self.margin - DIST_TOL)


def check_interval(
    case: ProofCase, step: HermiteInterval, margin: float, module: Any = clearance,
    sample_all: bool = False,
) -> IntervalCheck:  # fmt: skip
    """Prove each half of ``step`` as CONNECT does (``between_samples``), then sample it.

    The first half from the start state's geometry (``at_state=False``, MuJoCo at the step's
    end), the second from MuJoCo's state at the end; ``module`` supplies the bounds (the
    package's :mod:`reorient.connect.clearance`, or another version of it to compare).
    """
    m, d = case.model, case.data
    model, data = np.uint64(m._address), np.uint64(d._address)
    levers = module.motion_levers(m, case.joint_ids, case.object_body)
    swept = module.swept_spheres(m)
    rbound = m.geom_rbound.astype(np.float64)
    args = (d.qpos, case.base_qpos, case.hand_qpos, step.q0, step.v0, step.q1, step.v1, step.h,
            case.object_qpos, step.pose)  # fmt: skip
    _set_qpos(*args, 0.0)
    mujoco.mj_kinematics(m, d)
    start = [a.copy() for a in (d.geom_xpos, d.geom_xmat, d.xanchor, d.xaxis)]
    _set_qpos(*args, 1.0)
    mujoco.mj_kinematics(m, d)
    path = float(np.linalg.norm(step.pose[3:6] - step.pose[:3]))
    n_pairs = len(case.pairs)
    by_swept = np.zeros((2, n_pairs), dtype=bool)
    by_distance = np.zeros((2, n_pairs), dtype=bool)
    for half in range(2):
        lo_s, hi_s = 0.5 * half, 0.5 + 0.5 * half
        ref = step.q0 if half == 0 else step.q1
        ends = zip(step.q0, step.v0, step.q1, step.v1, ref, strict=True)
        deviation = np.array([hermite_deviation(a, b, c, e, step.h, lo_s, hi_s, r)
                              for a, b, c, e, r in ends])  # fmt: skip
        dd = _time_scaling(step.pose, hi_s) - _time_scaling(step.pose, lo_s)
        travel, turn = (path * dd, abs(step.pose[13]) * dd) if case.object_qpos >= 0 else (0, 0)
        xpos, xmat, xanchor, xaxis = (
            start if half == 0 else (d.geom_xpos, d.geom_xmat, d.xanchor, d.xaxis)
        )
        motion = np.empty(m.ngeom)
        module.motion_bounds(levers, xpos, rbound, xanchor, xaxis, case.joint_ids, case.hinge,
                             deviation, float(travel), float(turn), motion)  # fmt: skip
        active = np.empty(n_pairs, dtype=bool)
        module.unproven_pairs(xpos, xmat, swept, case.pairs, motion, margin, active)
        by_swept[half] = ~active
        module.prove_by_distance(model, data, d.geom_xpos, d.geom_xmat, xpos, xmat, half == 1,
                                 case.pairs, motion, margin, active)  # fmt: skip
        by_distance[half] = ~active & ~by_swept[half]
    # Dense sampling, spaced so that no point moves more than MISS_TOL to its nearest sample.
    speed = speed_bounds(case, step)
    least = np.full((2, n_pairs), math.inf)
    samples = 0
    for half in range(2):
        sampled = np.ones(n_pairs, dtype=bool) if sample_all else by_swept[half] | by_distance[half]
        if not np.any(sampled):
            continue
        v = float(np.max(speed[case.pairs[sampled, 0]] + speed[case.pairs[sampled, 1]]))
        n = max(2, math.ceil(0.25 * v / MISS_TOL))  # the nearest sample is <= 0.25 / n away
        assert n < 10**6, (v, n)
        _sampled_least_distances(model, data, d.qpos, *args[1:], 0.5 * half, 0.5 + 0.5 * half,
                                 n, case.pairs, sampled, least[half])  # fmt: skip
        samples += n + 1
    return IntervalCheck(by_swept, by_distance, least, samples, margin)


def _vec(v: Any) -> str:
    return " ".join(f"{float(x):.17g}" for x in np.atleast_1d(v))


def _unit(rng: np.random.Generator, n: int = 3) -> np.ndarray:
    v = rng.normal(size=n)
    return v / np.linalg.norm(v)  # type: ignore[no-any-return]


def _offset(rng: np.random.Generator, scale: float) -> np.ndarray:
    """0 a third of the time (a geom on its body's origin, a joint on it), else random."""
    return np.zeros(3) if rng.random() < 0.5 else _unit(rng) * rng.uniform(0.2, 1.0) * scale


def _geom_xml(rng: np.random.Generator, name: str, pos: np.ndarray) -> str:
    kind = str(rng.choice(GEOM_TYPES))
    r = rng.uniform(0.003, 0.012)
    size = {"sphere": [r], "capsule": [r, rng.uniform(0.003, 0.03)],
            "cylinder": [r, rng.uniform(0.003, 0.03)], "box": rng.uniform(0.003, 0.025, 3),
            "ellipsoid": rng.uniform(0.003, 0.025, 3)}[kind]  # fmt: skip
    quat = _unit(rng, 4) if rng.random() < 0.7 else np.array([1.0, 0.0, 0.0, 0.0])
    return (f'<geom name="{name}" type="{kind}" size="{_vec(size)}" pos="{_vec(pos)}" '
            f'quat="{_vec(quat)}"/>')  # fmt: skip


def random_proof_case(rng: np.random.Generator) -> ProofCase:
    """A random hand: 1-2 chains of 1-3 bodies, each with 1-2 hinge or slide joints (random
    axes, anchors on or off the body's origin, refs, ranges in or off ``ref``, some hinges
    unlimited, a fifth of the joints held at qpos0 or in their range), 1-2 geoms of every
    type per body (centred on the body's origin, on a joint's anchor, or off both), static
    geoms, and an object: free (moving on its own path), fixed in the world, or fixed to a
    link (moving with the joints)."""
    bodies: list[dict[str, Any]] = []
    moving: list[str] = []
    held: dict[str, float] = {}
    for chain in range(int(rng.integers(1, 3))):
        parent = None
        for depth in range(int(rng.integers(1, 4))):
            name = f"c{chain}b{depth}"
            joints, anchors = [], []
            for k in range(1 if rng.random() < 0.75 else 2):
                jname = f"{name}j{k}"
                anchor = _offset(rng, 0.02)
                anchors.append(anchor)
                if rng.random() < 0.6:
                    ref = 0.0 if rng.random() < 0.3 else rng.uniform(-1.0, 1.0)
                    limited = rng.random() < 0.7
                    lo = rng.uniform(-1.5, 0.5)
                    hi = lo + rng.uniform(0.2, 2.0)
                    kind = "hinge"
                else:
                    ref = 0.0 if rng.random() < 0.3 else rng.uniform(-0.06, 0.06)
                    limited = True
                    lo = rng.uniform(-0.03, 0.02)
                    hi = lo + rng.uniform(0.002, 0.03)
                    kind = "slide"
                extent = f'range="{_vec([lo, hi])}"' if limited else ""
                extent = f'limited="{str(limited).lower()}" {extent}'
                joints.append(f'<joint name="{jname}" type="{kind}" axis="{_vec(_unit(rng))}" '
                              f'pos="{_vec(anchor)}" ref="{ref:.17g}" {extent}/>')  # fmt: skip
                if rng.random() < 0.2:
                    free_range = (-math.pi, math.pi) if not limited else (lo, hi)
                    held[jname] = ref if rng.random() < 0.5 else rng.uniform(*free_range)
                else:
                    moving.append(jname)
            geoms = []
            for i in range(1 if rng.random() < 0.6 else 2):
                where = rng.random()
                pos = anchors[0] if where < 0.3 else _offset(rng, 0.03)
                geoms.append(_geom_xml(rng, f"{name}g{i}", pos))
            body = {"name": name, "pos": _offset(rng, 0.04) if parent is not None else
                    rng.uniform(-0.02, 0.02, 3), "quat": _unit(rng, 4),
                    "inner": joints + geoms, "children": []}  # fmt: skip
            (parent["children"] if parent is not None else bodies).append(body)
            parent = body
    everything = []

    def walk(level: list[dict[str, Any]]) -> None:
        for b in level:
            everything.append(b)
            walk(b["children"])

    walk(bodies)
    kind = int(rng.integers(3))  # 0 free, 1 fixed in the world, 2 fixed to a link
    obj_geoms = [_geom_xml(rng, f"object{i}", _offset(rng, 0.02))
                 for i in range(1 if rng.random() < 0.6 else 2)]  # fmt: skip
    obj = {"name": "object", "pos": rng.uniform(-0.04, 0.04, 3), "quat": _unit(rng, 4),
           "inner": (["<freejoint/>"] if kind == 0 else []) + obj_geoms,
           "children": []}  # fmt: skip
    if kind == 2:
        everything[int(rng.integers(len(everything)))]["children"].append(obj)
    else:
        bodies.append(obj)

    def xml(b: dict[str, Any]) -> str:
        inner = "".join(b["inner"]) + "".join(xml(c) for c in b["children"])
        frame = f'pos="{_vec(b["pos"])}" quat="{_vec(b["quat"])}"'
        return f'<body name="{b["name"]}" {frame}>{inner}</body>'

    statics = [_geom_xml(rng, f"static{i}", rng.uniform(-0.04, 0.04, 3))
               for i in range(int(rng.integers(1, 4)))]  # fmt: skip
    text = ('<mujoco><compiler angle="radian"/><worldbody>' + "".join(statics)
            + "".join(xml(b) for b in bodies) + "</worldbody></mujoco>")  # fmt: skip
    return proof_case(text, moving, held, "object")


def random_interval(case: ProofCase, rng: np.random.Generator) -> HermiteInterval:
    """A random step that stays in the moving joints' ranges (CONNECT checks them first):
    random ends and velocities, a joint swinging out and back, or joints at rest; the
    object's random path (a few cm, up to 0.4 rad) and span of the time scaling."""
    nq = len(case.joint_ids)
    h = float(rng.uniform(0.01, 0.1))
    scale = np.where(case.hinge > 0, 1.0, 0.05) * rng.uniform(0.002, 0.3)  # [rad] or [m]
    lo = np.where(np.isfinite(case.lo), case.lo, -math.pi)
    hi = np.where(np.isfinite(case.hi), case.hi, math.pi)
    q1 = rng.uniform(lo, hi)
    q0 = np.clip(q1 + rng.normal(size=nq) * scale, lo, hi)
    v0, v1 = rng.normal(size=nq) * scale / h, rng.normal(size=nq) * scale / h
    style = rng.integers(3, size=nq)  # 0 random, 1 out and back, 2 at rest
    q0 = np.where(style > 0, q1, q0)
    v1 = np.where(style == 1, -v0, v1)
    v0, v1 = np.where(style == 2, 0.0, v0), np.where(style == 2, 0.0, v1)
    for k in range(nq):
        for _ in range(12):  # slow down until the interpolant stays in range
            if hermite_range_excess(q0[k], v0[k], q1[k], v1[k], h, case.lo[k], case.hi[k])[0] <= 0:
                break
            v0[k], v1[k] = 0.5 * v0[k], 0.5 * v1[k]
        else:
            v0[k] = v1[k] = 0.0  # (monotone between its ends)
    x0 = rng.normal(size=3) * 0.01
    x1 = x0 + _unit(rng) * rng.uniform(0.0, 0.03)
    t_a, t_b = np.sort(rng.uniform(0.0, 1.0, 2))
    pose = np.concatenate([x0, x1, _unit(rng, 4), _unit(rng), [rng.uniform(0.0, 0.4), t_a, t_b]])
    return HermiteInterval(q0, v0, q1, v1, h, pose)


@dataclass(frozen=True)
class ComparisonTotals:
    """Totals of :func:`compare_with_sampling` (pairs counted per half interval)."""

    intervals: int
    pairs: int
    by_swept: int
    by_distance: int
    all_cleared: int
    violations: int
    deepest: float
    samples: int


def compare_with_sampling(
    n_intervals: int, rng: np.random.Generator, module: Any = clearance, per_case: int = 10
) -> ComparisonTotals:
    """Random cases, ``per_case`` random intervals each, proven and densely sampled."""
    pairs = by_swept = by_distance = all_cleared = violations = samples = 0
    deepest = math.inf
    case = random_proof_case(rng)
    for i in range(n_intervals):
        if i and i % per_case == 0:
            case = random_proof_case(rng)
        margin = float(rng.choice([0.0, 0.002]))
        check = check_interval(case, random_interval(case, rng), margin, module)
        pairs += check.proven.size
        by_swept += int(check.by_swept.sum())
        by_distance += int(check.by_distance.sum())
        all_cleared += bool(np.all(check.proven))
        bad = check.violations
        violations += int(bad.sum())
        if np.any(bad):
            deepest = min(deepest, float(np.min((check.least - margin)[bad])))
        samples += check.samples
    return ComparisonTotals(n_intervals, pairs, by_swept, by_distance, all_cleared, violations,
                            deepest, samples)  # fmt: skip


# A box of half-length 5 cm centred on its own hinge (geom pos = joint pos = 0, a common MJCF
# pattern) and a sphere of 5 mm 2 mm from it.
BOX_ON_ITS_HINGE = """<mujoco><compiler angle="radian"/><worldbody>
<body name="lever"><joint name="hinge" type="hinge" axis="0 0 1" range="-1 1"/>
<geom name="box" type="box" size="0.05 0.005 0.005"/></body>
<geom name="ball" type="sphere" size="0.005" pos="0.045 0.012 0"/>
</worldbody></mujoco>"""

# A sphere of 5 mm on a slide joint of range [0, 0.01] m and ref -0.1 m (so 0.1 to 0.11 m
# from its place at qpos0), on an arm swinging about z; a post of 5 mm 2 mm from it.
SLIDE_OFF_ITS_REF = """<mujoco><compiler angle="radian"/><worldbody>
<body name="arm"><joint name="swing" type="hinge" axis="0 0 1" range="-1 1"/>
<inertial pos="0 0 0" mass="0.01" diaginertia="1e-6 1e-6 1e-6"/>
<body name="carriage"><joint name="slide" type="slide" axis="1 0 0" range="0 0.01" ref="-0.1"/>
<geom name="tip" type="sphere" size="0.005"/></body></body>
<geom name="post" type="sphere" size="0.005" pos="0.11 0.012 0"/>
</worldbody></mujoco>"""


def _swing_out_and_back(case: ProofCase, q: list[float], rate: float) -> HermiteInterval:
    """The first joint swings out by ``rate h / 4`` and back (q0 = q1, v0 = -v1, h = 0.1 s)."""
    v0 = np.zeros(len(q))
    v0[0] = rate
    return HermiteInterval(np.array(q), v0, np.array(q), -v0, 0.1, np.zeros(16))


def _distance_at(case: ProofCase, step: HermiteInterval, s: float, g1: int, g2: int) -> float:
    d = case.data
    _set_qpos(d.qpos, case.base_qpos, case.hand_qpos, step.q0, step.v0, step.q1, step.v1,
              step.h, case.object_qpos, step.pose, s)  # fmt: skip
    mujoco.mj_kinematics(case.model, d)
    return float(mujoco.mj_geomDistance(case.model, d, g1, g2, 1.0, None))


def test_a_geom_centred_on_its_hinge_turns_with_it() -> None:
    """Issue 22: a lever of 0 (the box's centre on the hinge's axis) does not mean the joint
    leaves the box alone. Swinging 0.15 rad out and back (q0 = q1 = 0, v0 = -v1 = 6 rad/s,
    h = 0.1 s), the box's end sweeps through the sphere, 2 mm clear at both samples, -4.86 mm
    at the swing's peak; the proof must not clear the pair (it did when lever 0 dropped the
    joint from the rotation term too)."""
    case = proof_case(BOX_ON_ITS_HINGE, ["hinge"])
    m = case.model
    box, ball = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("box", "ball"))
    levers = clearance.motion_levers(m, case.joint_ids, -1)
    assert levers[box, 0] == 0.0 and levers[ball, 0] == clearance.OFF_CHAIN
    step = _swing_out_and_back(case, [0.0], 6.0)
    assert _distance_at(case, step, 0.0, ball, box) == pytest.approx(0.002)
    assert _distance_at(case, step, 1.0, ball, box) == pytest.approx(0.002)
    check = check_interval(case, step, 0.0, sample_all=True)
    assert np.all(check.least < -0.0048)  # both halves reach the peak, s = 1/2
    assert not np.any(check.proven)
    # the bound is the box's turn: 0.15 rad times its bounding radius
    motion = np.empty(m.ngeom)
    mujoco.mj_kinematics(m, case.data)
    clearance.motion_bounds(levers, case.data.geom_xpos, m.geom_rbound, case.data.xanchor,
                            case.data.xaxis, case.joint_ids, case.hinge, np.array([0.15]), 0.0,
                            0.0, motion)  # fmt: skip
    assert motion[box] == pytest.approx(0.15 * m.geom_rbound[box]) and motion[ball] == 0.0


def test_a_slide_joint_reaches_from_its_reference_position() -> None:
    """Issue 22: MuJoCo moves a slide joint's body by q - qpos0, so a range of [0, 0.01] m
    with ref -0.1 m puts the tip 0.1 to 0.11 m out, not 0.01 m. The arm swinging 0.1 rad out
    and back with the slide at 0.01 m sweeps the tip through the post, 2 mm clear at both
    samples, -8.84 mm at the peak; the proof must not clear the pair (it did, by the swept
    spheres, when the slide's reach was read as max |range|)."""
    case = proof_case(SLIDE_OFF_ITS_REF, ["swing", "slide"])
    m = case.model
    tip, post = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("tip", "post"))
    levers = clearance.motion_levers(m, case.joint_ids, -1)
    assert levers[tip, 0] == pytest.approx(0.11)  # the swing's lever: the slide's real reach
    step = _swing_out_and_back(case, [0.0, 0.01], 4.0)
    assert _distance_at(case, step, 0.0, post, tip) == pytest.approx(0.002)
    assert _distance_at(case, step, 1.0, post, tip) == pytest.approx(0.002)
    check = check_interval(case, step, 0.0, sample_all=True)
    assert np.all(check.least < -0.0088)
    assert not np.any(check.proven)


def test_joint_extent_bounds_how_far_a_joint_moves_its_bodys_origin() -> None:
    """Against MuJoCo: a hinge or ball joint with its anchor off the body's origin moves the
    origin by at most 2 |pos| at any angle (reached at half a turn), a slide joint by
    ``max |q - qpos0|`` over its range (reached at an end), from its place at qpos0."""
    rng = np.random.default_rng(3)
    for trial in range(30):
        pos = _unit(rng) * rng.uniform(0.0, 0.05)
        ref, lo = rng.uniform(-0.1, 0.1), rng.uniform(-0.05, 0.05)
        hi = lo + rng.uniform(0.001, 0.05)
        kind = ("hinge", "ball", "slide")[trial % 3]
        extra = f'range="{_vec([lo, hi])}" ref="{ref:.17g}"' if kind == "slide" else ""
        xml = (f'<mujoco><compiler angle="radian"/><worldbody><body pos="{_vec(_unit(rng))}" '
               f'quat="{_vec(_unit(rng, 4))}"><joint type="{kind}" axis="{_vec(_unit(rng))}" '
               f'pos="{_vec(pos)}" {extra}/><geom type="sphere" size="0.01"/></body>'
               "</worldbody></mujoco>")  # fmt: skip
        m = mujoco.MjModel.from_xml_string(xml)
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        home = d.xpos[1].copy()
        extent = clearance.joint_extent(m, 0)
        if kind == "slide":
            values = [np.array([q]) for q in np.linspace(lo, hi, 11)]
        elif kind == "hinge":
            values = [np.array([a]) for a in np.linspace(-2 * math.pi, 2 * math.pi, 41)]
        else:
            values = [_unit(rng, 4) for _ in range(40)]
        moved = []
        for value in values:
            d.qpos[:] = value
            mujoco.mj_kinematics(m, d)
            moved.append(float(np.linalg.norm(d.xpos[1] - home)))
        assert max(moved) <= extent + 1e-12, (kind, max(moved), extent)
        if kind == "slide":
            assert max(moved) == pytest.approx(extent, abs=1e-12)


def test_speed_bounds_bound_how_far_points_move_between_samples() -> None:
    """What the dense sampling's spacing rests on: over random cases and intervals, no point
    of any geom (its centre and points at its bounding radius) moves between instants ds
    apart by more than the speed bound times ds."""
    rng = np.random.default_rng(8)
    ds = 1.0 / 64
    for _ in range(40):
        case = random_proof_case(rng)
        step = random_interval(case, rng)
        speed = speed_bounds(case, step)
        m, d = case.model, case.data
        points = []
        for s in np.linspace(0.0, 1.0, 65):
            _set_qpos(d.qpos, case.base_qpos, case.hand_qpos, step.q0, step.v0, step.q1,
                      step.v1, step.h, case.object_qpos, step.pose, s)  # fmt: skip
            mujoco.mj_kinematics(m, d)
            points.append([_geom_points(m, d, g) for g in range(m.ngeom)])
        for a, b in zip(points, points[1:], strict=False):
            for g in range(m.ngeom):
                moved = float(np.linalg.norm(b[g] - a[g], axis=1).max())
                assert moved <= speed[g] * ds + 1e-12, (g, moved, speed[g] * ds)


#: Seed of the randomized comparison. With it, the code before issue 22's fix claims clear
#: 9 pair-halves that dense sampling finds in contact (up to 4 mm deep).
COMPARISON_SEED = 7


def test_the_proof_never_claims_clear_where_dense_sampling_finds_contact() -> None:
    """Random chains of hinge and slide joints (random refs and ranges, anchors and geoms
    of every type on or off them, held joints), a free, fixed or attached object, random
    Hermite intervals: no pair the proof clears over a half is sampled closer than the
    margin there (sampling misses nothing deeper than MISS_TOL). And the proof still saves
    sub-samples: most pairs are cleared, and some intervals entirely.
    benchmarks/bench_clearance_proof.py runs the same comparison over 10,000 intervals."""
    totals = compare_with_sampling(400, np.random.default_rng(COMPARISON_SEED))
    assert totals.violations == 0, totals
    assert totals.samples > 0
    assert (totals.by_swept + totals.by_distance) / totals.pairs > 0.5
    assert totals.by_distance > 0 and totals.all_cleared > 0


# ------------------------------------------- the whole between-sample check against sampling
#: The deepest contact [m] the comparison of the whole between-sample check may miss: finer
#: than MISS_TOL, so that grazes shallower than the motion between sub-samples are seen.
FINE_MISS_TOL = 2e-5


def between_check(
    case: ProofCase, step: HermiteInterval, margin: float, resolution: float,
    kernel: Any = kk,
) -> tuple[int, np.ndarray]:  # fmt: skip
    """``kernel.between_samples`` on one step of a case with a free object, called as the
    kinematic pass calls it (MuJoCo at the step's end, the start's geometry as a snapshot).

    The object's path: eq. (13) from the step's start pose to its end pose over a segment
    of 1 s, the step its span ``(t_a, t_b)``; the joints' velocities are scaled to that
    span, so that the interpolant is the step's (``h v`` is what it reads).
    """
    m, d = case.model, case.data
    pose = step.pose
    R_A = so3.quat_to_matrix(pose[6:10])
    R_B = R_A @ so3.exp_map(pose[10:13] * pose[13])
    traj = ObjectTrajectory.between(R_A, pose[0:3], R_B, pose[3:6], 1.0)
    t, h = float(pose[14]), float(pose[15] - pose[14])
    v0, v1 = step.v0 * (step.h / h), step.v1 * (step.h / h)
    args = (d.qpos, case.base_qpos, case.hand_qpos, step.q0, step.v0, step.q1, step.v1, step.h,
            case.object_qpos, pose)  # fmt: skip
    _set_qpos(*args, 0.0)
    mujoco.mj_kinematics(m, d)
    start = [a.copy() for a in (d.geom_xpos, d.geom_xmat, d.xanchor, d.xaxis)]
    _set_qpos(*args, 1.0)
    mujoco.mj_kinematics(m, d)
    nq, n_pairs = len(case.joint_ids), len(case.pairs)
    result = np.zeros(3)
    code = kernel.between_samples(
        np.uint64(m._address), np.uint64(d._address), d.qpos, case.hand_qpos,
        case.object_qpos, np.zeros(4), d.geom_xmat, d.geom_xpos,
        m.geom_rbound.astype(np.float64), clearance.swept_spheres(m),
        clearance.motion_levers(m, case.joint_ids, case.object_body), d.xanchor, d.xaxis,
        case.joint_ids, case.hinge, case.pairs, case.lo, case.hi, traj.packed(), t, h,
        step.q0, v0, step.q1, v1, resolution, margin, True, result, *start,
        np.empty((2, nq)), np.empty((2, m.ngeom)), np.empty((2, n_pairs), dtype=np.bool_),
    )  # fmt: skip
    return int(code), result


@dataclass(frozen=True)
class BetweenTotals:
    """Totals of :func:`compare_between_with_sampling` over its steps."""

    steps: int
    accepted: int
    violations: int  # accepted, yet sampled closer than the margin
    deepest: float  # the deepest such [m] (inf: none)
    collisions: int  # rejected at a distance at or below the margin
    unresolved: int  # rejected, not proven (a distance above the margin)
    clear_rejected: int  # rejected, sampled clear of the margin by more than 1e-5 m


def compare_between_with_sampling(
    n_steps: int, rng: np.random.Generator, kernel: Any = kk, per_case: int = 10,
) -> BetweenTotals:  # fmt: skip
    """Random cases with a free object, ``per_case`` random steps each: the whole
    between-sample check against dense sampling of every pair over the whole step."""
    accepted = violations = collisions = unresolved = clear_rejected = 0
    deepest = math.inf
    done = 0
    case = None
    while done < n_steps:
        if case is None or done % per_case == 0:
            case = random_proof_case(rng)
            while case.object_qpos < 0 or not len(case.pairs):
                case = random_proof_case(rng)
        margin = float(rng.choice([0.0, 0.002]))
        resolution = float(rng.choice([0.01, 0.05]))
        step = random_interval(case, rng)
        code, result = between_check(case, step, margin, resolution, kernel)
        if code == kk.F_JOINT_RANGE:
            continue
        done += 1
        m, d = case.model, case.data
        speed = speed_bounds(case, step)
        v = float(np.max(speed[case.pairs[:, 0]] + speed[case.pairs[:, 1]]))
        n = max(2, math.ceil(0.5 * v / FINE_MISS_TOL))  # the nearest sample is <= 0.5 / n away
        least = np.full(len(case.pairs), math.inf)
        _sampled_least_distances(
            np.uint64(m._address), np.uint64(d._address), d.qpos, case.base_qpos,
            case.hand_qpos, step.q0, step.v0, step.q1, step.v1, step.h, case.object_qpos,
            step.pose, 0.0, 1.0, n, case.pairs, np.ones(len(case.pairs), dtype=bool), least,
        )  # fmt: skip
        closest = float(least.min())
        if code == 0:
            accepted += 1
            if closest < margin - DIST_TOL:
                violations += 1
                deepest = min(deepest, closest - margin)
        else:
            assert code == kk.F_COLLISION, code
            if result[2] <= margin:
                collisions += 1
            else:
                unresolved += 1
            clear_rejected += closest > margin + 1e-5
    return BetweenTotals(done, accepted, violations, deepest, collisions, unresolved,
                         clear_rejected)  # fmt: skip


def test_the_between_sample_check_never_accepts_contact_that_dense_sampling_finds() -> None:
    """The whole check CONNECT runs between two samples (the half proofs, then the windows
    about the sub-samples, bisected where needed) on random chains with a free object and
    random Hermite steps: no accepted step is sampled closer than the margin anywhere in it
    (sampling misses nothing deeper than FINE_MISS_TOL = 20 um), and no rejected step is
    sampled clear of the margin by more than 1e-5 m. The check before the windows accepted
    46 steps of these 150 that sampling finds in contact: 45 whose joints move less than
    the resolution (not checked between samples at all; up to 18 mm deep, the object moving
    through a geom) and one graze of 68 um between two clear sub-samples."""
    totals = compare_between_with_sampling(150, np.random.default_rng(11))
    assert totals.violations == 0, totals
    assert totals.accepted > 0 and totals.collisions > 0, totals
    assert totals.clear_rejected == 0, totals
