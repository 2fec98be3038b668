"""Proven clearance: lower bounds on geom distances over a step, to skip collision sub-samples.

CONNECT checks collisions at sub-samples between accepted samples (so that no joint moves
more than ``between_resolution`` between two checked states). Each sub-sample costs one
``mj_kinematics`` and the narrow phase of the close pairs, and a plan of the paper's task
has about 5 of them per step. Most of them cannot find anything: the geoms are farther
apart than any point of them can move within the step. This module proves that, so the
sub-samples are run only for the pairs it cannot clear (and not at all when it clears
every pair). The check itself is unchanged: a pair is skipped only where its distance is
proven larger than the collision margin at every instant of the step, which implies that
every sub-sample would have passed it.

Two bounds, both independent of the configuration within the step (their per-model tables,
:func:`swept_spheres` and :func:`motion_levers`, are built in :mod:`reorient.model.geom_bounds`):

* **Swept spheres.** Every geom lies inside a capsule fixed to it: a segment of half-length
  ``a`` along one of its axes, inflated by a radius ``r`` (:func:`swept_spheres`): a sphere
  is a point and its radius; a capsule or a cylinder its axis and radius; a box with
  half-sizes ``s_k`` its longest axis and ``sqrt`` of the two other ``s^2`` (every point of
  the box is that close to the axis); other geoms their centre and MuJoCo's bounding
  radius ``geom_rbound`` (none when it is 0: planes, height fields). The distance of two
  geoms is at least the distance of their segments minus both radii
  (:func:`pair_lower_bound`, with :func:`segment_distance` exact for segments).
* **Motion.** The joints that can move geom ``g`` are those of its *chain*: its body's and
  its ancestors', read from the kinematic tree (not from a lever's value: a geom centred on
  its own hinge has lever 0 and still turns with it). For each, a configuration-independent
  *lever* ``L_jg`` bounds the distance of g's centre from the joint's anchor: the anchor's
  offset, plus along the chain every body offset and the *extent* of every joint between,
  plus the geom's offset (:func:`motion_levers`). A joint's extent bounds how far it moves
  its body's origin from its place at ``q = qpos0``: a hinge or ball joint with anchor
  offset ``p`` puts the origin at ``anchor - R p``, within ``2 |p|`` of ``anchor - p`` at
  any rotation ``R``; a slide joint moves it by ``q - qpos0`` (``qpos0`` from its ``ref``),
  so by at most ``max |q - qpos0|`` over its range and ``qpos0``. That holds for a chain
  joint, which stays in its range over a step (CONNECT checks the range first), and for a
  joint off the moving chains, held where the caller put it: in its range or at ``qpos0``.
  An unlimited slide or a free joint has no bound. Composing the joints' motions one at a
  time, hinge ``j`` turning by ``delta_j`` moves the centre by at most ``delta_j`` times its
  distance to the axis, which stays below ``rho_j + e`` (``rho_j`` that distance in the state
  the proof speaks from, ``e = sum_i L_ig delta_i`` the most the centre moves relative to
  any of its joints), and a slide joint by ``delta_j``; the points turn about the centre by
  at most ``sum_hinges delta_j`` times the bounding radius ``geom_rbound``. The object's
  geoms move by ``|dx| + dphi * r_g`` more (``r_g`` the bound on their points' distance
  from the object's origin). So no point of geom ``g`` moves by more than
  ``M_g = min(sum_j delta_j (rho_j + e), e) + rbound_g sum_hinges delta_j
  + [g on the object] (|dx| + r_g dphi)`` (:func:`motion_bounds`; ``rho_j = 1`` for a
  slide joint), sums over the joints of g's chain, with ``delta_j`` the largest deviation
  of joint ``j`` from that state over the stretch (the caller's Hermite interpolant) and
  ``dx``, ``dphi`` the object's travel and turn over it.

A pair is clear over a stretch of the step when ``lower bound at one instant of it - M_g1 -
M_g2 > margin + PROOF_SLACK``, with the motion bounds taken from that instant's state over
the stretch; ``PROOF_SLACK`` covers the engine's rounding in the narrow phase. CONNECT
proves each half of a step from its nearer end: first with the swept spheres
(:func:`unproven_pairs`, a few flops per pair), then, for the pairs they leave, with
MuJoCo's exact distance at that end (:func:`prove_by_distance`, one narrow phase per pair
instead of one per sub-sample). The pairs still left are proven window by window
(:func:`reorient.connect.kinematic_kernel.between_samples`): each sub-sample proves the stretch
to its neighbours' midpoints (:func:`prove_pair_at_state`, with :data:`DISTANCE_ACCURACY`
instead of the slack), a window it cannot prove is narrowed about it and the stretches beside
it proven from their own midpoints, so that a sub-sample's distance above the margin never
stands for a stretch it does not prove.
Tested against ``mj_geomDistance`` and against the motion of every geom's points
(tests/connect/test_clearance.py).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numba import njit
from numpy.typing import NDArray

from reorient.connect.checks import VALIDATION_CLEARANCE
from reorient.model.geom_bounds import (  # noqa: F401 (the tables this module's proof reads)
    OFF_CHAIN,
    joint_extent,
    motion_levers,
    swept_spheres,
)
from reorient.model.mujoco_native import mj_geomDistance

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Distance [m] a proven lower bound must exceed the collision margin by for a pair to be
#: skipped: far above the rounding of MuJoCo's narrow phase (about 1e-12 m for the analytic
#: pairs, 1e-6 m relative for its convex solvers at these sizes).
PROOF_SLACK = 1e-5

#: Distance [m] a moving pair's proven lower bound over a window must exceed the collision
#: margin by (:func:`prove_pair_at_state`): the accuracy of ``mj_geomDistance`` (MuJoCo's
#: convex solver tolerance, ``opt.ccd_tolerance``), which is also the least distance
#: ``validate`` requires between samples. Unlike :data:`PROOF_SLACK` (which only decides
#: which pairs need sub-samples), it decides acceptance: a pair whose least distance lies
#: within it of the margin cannot be proven and fails unresolved.
DISTANCE_ACCURACY = VALIDATION_CLEARANCE

#: Outcomes of :func:`prove_pair_at_state`.
PROVEN = 0  #: clear over the whole stretch
TOUCHING = 1  #: at or below the margin at this instant: a collision
UNDECIDED = 2  #: clear now, not proven over the stretch (a shorter stretch may be)

_GEOM = mujoco.mjtGeom


@njit(cache=True)
def segment_distance(
    r0: float, r1: float, r2: float, u0: float, u1: float, u2: float, a1: float,
    w0: float, w1: float, w2: float, a2: float,
) -> float:  # pragma: no cover - compiled  # fmt: skip
    """Distance [m] of the segments ``c1 + s u`` (|s| <= a1) and ``c2 + t w`` (|t| <= a2).

    ``r = c1 - c2``; ``u``, ``w`` unit vectors. The stationary point of the squared distance
    clamped to the first segment, then the second's closest point to it, then the first's
    to that: exact for segments (for parallel ones too, from the first segment's middle).
    """
    b = u0 * w0 + u1 * w1 + u2 * w2
    e = u0 * r0 + u1 * r1 + u2 * r2
    f = w0 * r0 + w1 * r1 + w2 * r2
    denom = 1.0 - b * b
    s = 0.0
    if denom > 1e-12:
        s = min(max((b * f - e) / denom, -a1), a1)
    t = min(max(b * s + f, -a2), a2)
    s = min(max(b * t - e, -a1), a1)
    d0 = r0 + s * u0 - t * w0
    d1 = r1 + s * u1 - t * w1
    d2 = r2 + s * u2 - t * w2
    return math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)


@njit(cache=True)
def pair_lower_bound(
    geom_xpos: FloatArray, geom_xmat: FloatArray, swept: FloatArray, g1: int, g2: int
) -> float:  # pragma: no cover - compiled
    """A lower bound [m] on the distance of geoms g1 and g2 (negative: they may touch)."""
    k1, k2 = int(swept[g1, 0]), int(swept[g2, 0])
    a1, a2 = swept[g1, 1], swept[g2, 1]
    # A point is a segment of length 0 along any axis.
    k1, a1 = (k1, a1) if k1 >= 0 else (0, 0.0)
    k2, a2 = (k2, a2) if k2 >= 0 else (0, 0.0)
    r0 = geom_xpos[g1, 0] - geom_xpos[g2, 0]
    r1 = geom_xpos[g1, 1] - geom_xpos[g2, 1]
    r2 = geom_xpos[g1, 2] - geom_xpos[g2, 2]
    u0, u1, u2 = geom_xmat[g1, k1], geom_xmat[g1, 3 + k1], geom_xmat[g1, 6 + k1]
    w0, w1, w2 = geom_xmat[g2, k2], geom_xmat[g2, 3 + k2], geom_xmat[g2, 6 + k2]
    return (
        segment_distance(r0, r1, r2, u0, u1, u2, a1, w0, w1, w2, a2) - swept[g1, 2] - swept[g2, 2]
    )


@njit(cache=True)
def geom_motion_bound(
    levers: FloatArray, geom_xpos: FloatArray, geom_rbound: FloatArray, xanchor: FloatArray,
    xaxis: FloatArray, joint_ids: IntArray, hinge: FloatArray, deviation: FloatArray,
    travel: float, turn: float, g: int,
) -> float:  # pragma: no cover - compiled  # fmt: skip
    """The most any point of geom g moves over the stretch [m]: one entry of
    :func:`motion_bounds` (which documents the bound and the arguments)."""
    nq = deviation.shape[0]
    e = 0.0
    turned = 0.0
    for k in range(nq):
        # off the chain, or at rest (and an infinite lever times 0 is no motion)
        if levers[g, k] < 0.0 or deviation[k] == 0.0:
            continue
        e += levers[g, k] * deviation[k]
        turned += hinge[k] * deviation[k]
    m = 0.0
    if not e < math.inf:
        m = math.inf  # moved by a joint of unbounded reach: never proven clear
    else:
        centre = 0.0
        if e > 0.0:
            for k in range(nq):
                if levers[g, k] < 0.0 or deviation[k] == 0.0:
                    continue
                rho = 1.0
                if hinge[k] != 0.0:
                    j = joint_ids[k]
                    d0 = geom_xpos[g, 0] - xanchor[j, 0]
                    d1 = geom_xpos[g, 1] - xanchor[j, 1]
                    d2 = geom_xpos[g, 2] - xanchor[j, 2]
                    c0 = d1 * xaxis[j, 2] - d2 * xaxis[j, 1]
                    c1 = d2 * xaxis[j, 0] - d0 * xaxis[j, 2]
                    c2 = d0 * xaxis[j, 1] - d1 * xaxis[j, 0]
                    rho = math.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
                centre += deviation[k] * (rho + e)
            centre = min(centre, e)
        # (e = 0: every joint that moves turns the geom about an axis through its centre)
        m = centre + turned * geom_rbound[g]
    if levers[g, nq] != 0.0:
        m += travel + (levers[g, nq + 1] * turn if turn != 0.0 else 0.0)
    return m


@njit(cache=True)
def motion_bounds(
    levers: FloatArray, geom_xpos: FloatArray, geom_rbound: FloatArray, xanchor: FloatArray,
    xaxis: FloatArray, joint_ids: IntArray, hinge: FloatArray, deviation: FloatArray,
    travel: float, turn: float, out: FloatArray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """``out[g]`` := the most any point of geom g moves over the step [m].

    From MuJoCo's state at the end of the stretch the proof speaks from (``geom_xpos``, the
    joints' ``xanchor``, ``xaxis``), summing over the hand joints on g's chain (a lever >= 0;
    :data:`OFF_CHAIN` skips the others): a hand geom's centre moves by at most
    ``min(sum_j delta_j (rho_j + e), e)``, with ``rho_j`` its distance to hinge j's axis now
    (1 for a slide joint) and ``e = sum_i L_i delta_i`` (the levers) the most it moves
    relative to any of its joints' axes within the step; its points turn about the centre
    by at most ``sum_hinges delta_j`` times its bounding radius (a geom centred on its hinge
    too). An object geom moves by ``travel + r_g turn`` more. ``deviation`` (nq,): each hand
    joint's largest deviation from that state [rad or m]; ``travel`` [m], ``turn`` [rad]:
    the object's over the stretch. The state may be any instant of the stretch (the
    between-sample windows speak from their midpoints), with the deviations from it.
    """
    for g in range(levers.shape[0]):
        out[g] = geom_motion_bound(levers, geom_xpos, geom_rbound, xanchor, xaxis, joint_ids,
                                   hinge, deviation, travel, turn, g)  # fmt: skip


@njit(cache=True)
def unproven_pairs(
    geom_xpos: FloatArray, geom_xmat: FloatArray, swept: FloatArray, pairs: NDArray[np.int32],
    motion: FloatArray, margin: float, active: NDArray[np.bool_],
) -> int:  # pragma: no cover - compiled  # fmt: skip
    """Mark the pairs not proven clear over the step in ``active``; returns their number.

    A pair is proven clear when its lower bound at the current state minus both geoms'
    motion bounds exceeds ``margin + PROOF_SLACK``.
    """
    count = 0
    for k in range(pairs.shape[0]):
        g1, g2 = pairs[k, 0], pairs[k, 1]
        clear = motion[g1] + motion[g2] + margin + PROOF_SLACK
        # Far pairs first: every point of a swept sphere is within a + r of its centre.
        reach = swept[g1, 1] + swept[g1, 2] + swept[g2, 1] + swept[g2, 2] + clear
        d0 = geom_xpos[g1, 0] - geom_xpos[g2, 0]
        d1 = geom_xpos[g1, 1] - geom_xpos[g2, 1]
        d2 = geom_xpos[g1, 2] - geom_xpos[g2, 2]
        proven = d0 * d0 + d1 * d1 + d2 * d2 > reach * reach
        if not proven:
            proven = pair_lower_bound(geom_xpos, geom_xmat, swept, g1, g2) > clear
        active[k] = not proven
        if not proven:
            count += 1
    return count


@njit(cache=True)
def prove_by_distance(
    model: np.uint64, data: np.uint64, geom_xpos: FloatArray, geom_xmat: FloatArray,
    ref_xpos: FloatArray, ref_xmat: FloatArray, at_state: bool, pairs: NDArray[np.int32],
    motion: FloatArray, margin: float, active: NDArray[np.bool_],
) -> int:  # pragma: no cover - compiled  # fmt: skip
    """Clear the active pairs whose exact distance at the reference pose proves them clear.

    ``mj_geomDistance`` of each pair still marked in ``active``, at the geoms' poses
    ``ref_xpos`` (ngeom, 3) and ``ref_xmat`` (ngeom, 9): MuJoCo's state when ``at_state``;
    else those two geoms' poses are written into MuJoCo's ``geom_xpos``/``geom_xmat``
    (all the narrow phase reads) for the call and restored after it. A pair is cleared when
    that distance exceeds ``motion[g1] + motion[g2] + margin + PROOF_SLACK``. Returns the
    number of pairs left active.
    """
    left = 0
    kept = np.empty((2, 12))
    for k in range(pairs.shape[0]):
        if not active[k]:
            continue
        g1, g2 = pairs[k, 0], pairs[k, 1]
        clear = motion[g1] + motion[g2] + margin + PROOF_SLACK
        if not clear < math.inf:  # unbounded motion (or NaN): nothing to prove with
            left += 1
            continue
        if not at_state:
            for i in range(2):
                g = g1 if i == 0 else g2
                for a in range(3):
                    kept[i, a] = geom_xpos[g, a]
                    geom_xpos[g, a] = ref_xpos[g, a]
                for a in range(9):
                    kept[i, 3 + a] = geom_xmat[g, a]
                    geom_xmat[g, a] = ref_xmat[g, a]
        dist = mj_geomDistance(model, data, g1, g2, 2.0 * clear + 1e-3, np.uint64(0))
        if not at_state:
            for i in range(2):
                g = g1 if i == 0 else g2
                for a in range(3):
                    geom_xpos[g, a] = kept[i, a]
                for a in range(9):
                    geom_xmat[g, a] = kept[i, 3 + a]
        if dist > clear:
            active[k] = False
        else:
            left += 1
    return left


@njit(cache=True)
def proves_clear(distance: float, moved: float, margin: float) -> bool:  # pragma: no cover
    """Whether a pair at ``distance`` [m] (a lower bound) now, whose points move by at most
    ``moved`` [m] together over a stretch, stays farther apart than ``margin`` over it:
    ``distance > margin + moved + DISTANCE_ACCURACY``, or ``distance > margin`` when
    neither moves (its distance is then constant, as at a sample)."""
    return distance > margin + (moved + DISTANCE_ACCURACY if moved > 0.0 else 0.0)


@njit(cache=True)
def prove_pair_at_state(
    model: np.uint64, data: np.uint64, geom_xpos: FloatArray, geom_xmat: FloatArray,
    swept: FloatArray, g1: int, g2: int, motion: FloatArray, margin: float,
) -> tuple[int, float]:  # pragma: no cover - compiled  # fmt: skip
    """Whether geoms g1 and g2 stay clear over a stretch, from MuJoCo's state at one instant.

    ``motion`` (ngeom,): :func:`motion_bounds` over the stretch from this state [m] (only
    its entries g1 and g2 are read). The pair is proven clear (:func:`proves_clear`) by its
    lower bound (:func:`pair_lower_bound`), else by ``mj_geomDistance``.

    Returns:
        ``(PROVEN, bound)``, ``(TOUCHING, d)`` with MuJoCo's distance ``d <= margin`` (a
        collision now) or ``(UNDECIDED, d)``; the distances in [m] (``bound`` a lower bound,
        which may be ``mj_geomDistance``'s ``distmax`` for a far pair).
    """
    moved = motion[g1] + motion[g2]
    clear = margin + moved + DISTANCE_ACCURACY  # what proves it, when the pair moves
    if moved > 0.0 and clear < math.inf:
        bound = pair_lower_bound(geom_xpos, geom_xmat, swept, g1, g2)
        if proves_clear(bound, moved, margin):
            return PROVEN, bound
    # MuJoCo returns its distmax for a pair farther apart: still above the margin.
    distmax = (clear if clear < math.inf else max(margin, 0.0)) + 1e-3
    dist = mj_geomDistance(model, data, g1, g2, distmax, np.uint64(0))
    if dist <= margin:
        return TOUCHING, dist
    if proves_clear(dist, moved, margin):
        return PROVEN, dist
    return UNDECIDED, dist
