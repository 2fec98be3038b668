"""Proven clearance (reorient.clearance) against geometry and MuJoCo's own kinematics.

The bounds must be conservative: every lower bound on a distance at most MuJoCo's distance
(``mj_geomDistance``), every motion bound at least how far MuJoCo's kinematics moves a
geom's points; and they must prove something (a bound that never clears a pair would keep
every plan valid and only waste time, so that is tested too).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from model_paths import ALLEGRO_SCENE
from reorient import clearance
from reorient.configuration import Configuration
from reorient.hand_model import HandModel
from reorient.kinematic_kernel import hermite, hermite_deviation
from reorient.segments import ConnectSettings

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
    assert lever[nq] == 1.0 and not np.any(lever[:nq])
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
