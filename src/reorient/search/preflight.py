"""Preflight: a model whose own geoms stop every motion says so before the search (issue 22).

A hand whose finger bases rest on its palm (a geom of the world body: MuJoCo filters no body
against the world) makes every CONNECT fail with "collision" at its first sample; the search
then spends its whole candidate limit to report ``failed CONNECTs collision: 2002``. These
checks find such pairs in about a millisecond, before CONNECT's kernels are loaded, and name
them with the fix.

``reorient plan`` (:func:`start_blockers`) looks at every pair CONNECT checks
(:attr:`HandModel.checked_geom_pairs <reorient.model.hand_model.HandModel.checked_geom_pairs>`: all
but the finger-object contacts) at C_init, with CONNECT's own distance d (``mj_geomDistance``
with the kernel's bound) and its own condition, ``d <= collision_margin`` fails
(:data:`reorient.connect.checks.CONDITIONS`, ``collision``). A pair blocks when

1. ``d <= collision_margin``: the condition holds at t = 0 of every segment from C_init,
   whatever the motion, and every search tree starts at C_init, so no plan can exist; or
2. ``d <= collision_margin + ROUNDING`` (at the margin, to rounding) and no motion separates
   it: moving any one joint that moves either geom by :data:`PROBE_STEP` either way (inside
   its range), and for a pair with the object moving the object as much along or about
   each base axis, leaves d at the margin or below (to :data:`ROUNDING`).

Rule 2 is rule 1 made independent of the CPU: a base resting on the palm is at 0 m, or a
hair (1e-17 m) above or below it where rounding differs, and stays there as it turns about
its axis; on every CPU it is reported. A pair a hair above the margin that some motion lifts
off is not: CONNECT accepts C_init and the segments that go that way.

Why nothing beyond rounding, and why "no motion" rather than "some motion closes it": CONNECT
rejects a configuration only at ``d <= margin``, and a pair clear of the margin stays clear
for an infinitesimal motion of any kind; a pair that some motion closes, another motion keeps
or opens, and CONNECT accepts the segments that go that way. A cylinder standing 0.5 um above
the palm on a hinge that tilts it dips an edge in when tilted either way, but an object
motion that needs no tilt moves the fingers without touching it (a turn about an axis
through two fingers, in tests/search/test_preflight.py): the model can move, and saying it cannot
would be a false alarm. What such pairs block shows in a NOT FOUND summary
(``goal blocked by``).

``reorient grasp`` (:func:`hand_blockers`) needs every other pair ``clearance`` apart, and its
synthesis moves every joint; it checks the hand's own pairs (those without the object) at the
model's initial state with the joints clipped into their ranges. A pair blocks when it is
touching or penetrating there (``d <= DISTANCE_TOLERANCE``) and no joint motion separates it
(every probe leaves d within ``DISTANCE_TOLERANCE`` of its value or closer): turning a base
about its axis never brings it ``clearance`` off the palm.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.connect import checks
from reorient.errors import ModelError
from reorient.model.configuration import Configuration
from reorient.model.hand_description import HandDescription, geom_label
from reorient.model.hand_model import HandModel

FloatArray = NDArray[np.float64]

#: Distances this close are not told apart by grasp's check [m]: MuJoCo's distance accuracy,
#: validate's tangency tolerance (its convex solver's ``ccd_tolerance``, 1e-6 m by default).
DISTANCE_TOLERANCE = checks.validation_check("tangency").tolerance
#: Distances this close to the margin are at it [m]: far above the rounding of a distance of
#: geoms centimetres from the origin (1e-17 m), which puts a pair resting at exactly the margin
#: a hair above it on one CPU and below on another; far below any gap a model means (um).
ROUNDING = 1e-10
#: How far each probing motion moves one joint [rad, m for a slide] or the object [m, rad]:
#: on a lever of 1 mm, a change of the distance by 1e-6 m, DISTANCE_TOLERANCE (grasp) and far
#: beyond ROUNDING (plan).
PROBE_STEP = 1e-3
#: The pairs MuJoCo's collision detection finds within this of the margin are measured [m].
_BROAD_PHASE = 1e-3
#: CONNECT's bound of mj_geomDistance beyond the margin [m] (mujoco_native.closest_checked_pair).
_KERNEL_DISTMAX = 1e-3
#: Blocking pairs named in full in a message; the others are counted.
_LISTED = 6

#: What rule 2 says of a pair (BlockingPair.note).
STUCK = "no joint motion separates them"


@dataclass(frozen=True)
class BlockingPair:
    """A geom pair that stops every motion.

    Attributes:
        geom1, geom2: the geoms, named as everywhere in reorient (``body:NAME#k`` for the
            k-th geom of a body when unnamed, :func:`reorient.model.hand_description.geom_label`).
        body1, body2: their bodies' names, as ``<contact><exclude>`` names them (``world``
            for the world body; None for an unnamed body).
        distance: their signed distance at the checked configuration [m] (negative:
            penetrating).
        note: why a touching pair blocks (:data:`STUCK`, rule 2); empty for a pair at or
            below CONNECT's margin (rule 1).
    """

    geom1: str
    geom2: str
    body1: str | None
    body2: str | None
    distance: float
    note: str = ""

    @property
    def pair(self) -> str:
        """``"geom1 / geom2"``, as plan files' ``goal_blockers`` name a colliding pair."""
        return f"{self.geom1} / {self.geom2}"

    def exclude(self) -> str | None:
        """The ``<exclude>`` element that lets the two bodies overlap (None: a body is unnamed)."""
        if self.body1 is None or self.body2 is None:
            return None
        return f'<exclude body1="{self.body1}" body2="{self.body2}"/>'

    def describe(self) -> str:
        """``palm / body:f0_base#0 (0 m)``; with the note of a touching pair,
        ``palm / body:f0_base#0 (1e-17 m, no joint motion separates them)``."""
        note = f", {self.note}" if self.note else ""
        return f"{self.pair} ({self.distance:.3g} m{note})"


def _blocking_pair(
    model: mujoco.MjModel, g1: int, g2: int, names: tuple[str, str], distance: float, note: str
) -> BlockingPair:
    def body(g: int) -> str | None:
        return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[g]))

    return BlockingPair(names[0], names[1], body(g1) or None, body(g2) or None, distance, note)


def _moving_joints(
    model: mujoco.MjModel, joint_ids: Sequence[int], bodies: Sequence[int]
) -> list[int]:
    """Indices into ``joint_ids`` of the joints that move any of ``bodies`` (on its chain)."""
    chain: set[int] = set()
    for body in bodies:
        b = int(body)
        while b > 0:
            chain.add(b)
            b = int(model.body_parentid[b])
    return [k for k, j in enumerate(joint_ids) if int(model.jnt_bodyid[j]) in chain]


def _joint_probes(
    q0: FloatArray, lo: FloatArray, hi: FloatArray, joints: Sequence[int]
) -> list[FloatArray]:
    """``q0`` with one of ``joints`` moved by :data:`PROBE_STEP` either way, inside its range.

    Args:
        q0, lo, hi: shape (nq,), the configuration and the joint ranges [rad or m].
        joints: indices into q.

    Returns:
        Each shape (nq,); a joint at a limit is moved away from it only.
    """
    probes = []
    for k in joints:
        for sign in (1.0, -1.0):
            q = q0.copy()
            q[k] += sign * PROBE_STEP
            if lo[k] <= q[k] <= hi[k]:  # else the joint cannot move that way
                probes.append(q)
    return probes


def _object_probes(R0: FloatArray, p0: FloatArray) -> Iterator[tuple[FloatArray, FloatArray]]:
    """The object's pose moved by :data:`PROBE_STEP` along and about each base axis (about its
    centre), both ways: ``(R_base_object (3, 3), p_base_object (3,) [m])``."""
    for axis in np.eye(3):
        for sign in (1.0, -1.0):
            step = sign * PROBE_STEP * axis
            yield R0, p0 + step
            yield so3.exp_map(step) @ R0, p0


def start_blockers(
    hand: HandModel, start: Configuration, collision_margin: float = 0.0
) -> tuple[BlockingPair, ...]:
    """The geom pairs that stop every CONNECT from ``start`` (rules 1 and 2 of the module).

    The pairs MuJoCo's collision detection (:meth:`HandModel.unexpected_contacts`) finds
    within 1 mm of the margin are measured as CONNECT measures them: ``mj_geomDistance`` on
    the hand's model and data, bound ``max(margin, 0) + 1e-3``. Leaves the hand's state at
    ``start``. About 0.1 ms when nothing is near; a touching pair adds one distance per
    probing motion (about 10 us each).

    Args:
        hand: the model.
        start: the configuration every search starts from (C_init).
        collision_margin: CONNECT's ``collision_margin`` [m].

    Returns:
        The blocking pairs, in the order of :attr:`HandModel.checked_geom_pairs`.
    """
    m, d = hand.model, hand.data
    R0 = np.asarray(start.R_base_object, dtype=np.float64)
    p0 = np.asarray(start.p_base_object, dtype=np.float64)
    q0 = np.asarray(start.q, dtype=np.float64)
    hand.set_state(q0, R0, p0)
    near = {(g1, g2) for g1, g2, _ in hand.unexpected_contacts(collision_margin + _BROAD_PHASE)}
    if not near:
        return ()
    distmax = max(collision_margin, 0.0) + _KERNEL_DISTMAX
    joint_ids = [j.joint_id for j in hand.description.joints]
    lo, hi = hand.joint_range[:, 0], hand.joint_range[:, 1]
    pair_ids = hand.native().checked_pairs
    found = []
    for names, ids in zip(hand.checked_geom_pairs, pair_ids, strict=True):
        if names not in near:
            continue
        g1, g2 = int(ids[0]), int(ids[1])

        def distance_at(q: FloatArray, R: FloatArray, p: FloatArray, g1: int = g1,
                        g2: int = g2) -> float:  # fmt: skip
            hand.set_state(q, R, p)
            return float(mujoco.mj_geomDistance(m, d, g1, g2, distmax, None))

        dist = distance_at(q0, R0, p0)
        note = ""
        if dist > collision_margin:
            at_margin = collision_margin + ROUNDING
            if dist > at_margin:
                continue
            bodies = (int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2]))
            joints = _moving_joints(m, joint_ids, bodies)
            probes = [(q, R0, p0) for q in _joint_probes(q0, lo, hi, joints)]
            if hand.object_body_id in bodies:
                probes += [(q0, R, p) for R, p in _object_probes(R0, p0)]
            if any(distance_at(*probe) > at_margin for probe in probes):
                continue
            note = STUCK
        found.append(_blocking_pair(m, g1, g2, names, dist, note))
    hand.set_state(q0, R0, p0)
    return tuple(found)


def hand_blockers(
    model: mujoco.MjModel, desc: HandDescription, pairs: Sequence[tuple[int, int]]
) -> tuple[BlockingPair, ...]:
    """The hand's own pairs that no grasp can clear (the module's rule for ``grasp``).

    Checks those of ``pairs`` with no geom on the object's body, at the description's initial
    state (its keyframe, else qpos0) with every hand joint clipped into its range: a pair at
    distance <= :data:`DISTANCE_TOLERANCE` there that no single joint's motion by
    :data:`PROBE_STEP` moves more than DISTANCE_TOLERANCE apart. Runs on a private MjData;
    ``model`` is not modified. A few milliseconds (20 ms for the 1754 pairs of Menagerie's
    LEAP hand).

    Args:
        model: the compiled model.
        desc: its hand description (the joints, their ranges and the object).
        pairs: the geom id pairs MuJoCo checks (:func:`reorient.grasp.checked_pairs`).

    Returns:
        The blocking pairs, in the order of ``pairs``.
    """
    data = mujoco.MjData(model)
    qpos = model.qpos0.copy()
    if desc.keyframe is not None:
        key = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, desc.keyframe))
        qpos = model.key_qpos[key].copy()
    adr = np.array([j.qpos_adr for j in desc.joints], dtype=np.intp)
    lo = np.array([j.range[0] for j in desc.joints], dtype=np.float64)
    hi = np.array([j.range[1] for j in desc.joints], dtype=np.float64)
    q0 = np.clip(qpos[adr], lo, hi)
    joint_ids = [j.joint_id for j in desc.joints]
    found = []
    for g1, g2 in pairs:
        bodies = (int(model.geom_bodyid[g1]), int(model.geom_bodyid[g2]))
        if desc.object_body_id in bodies:
            continue
        distance_at = _hand_distance(model, data, qpos, adr, int(g1), int(g2))
        dist = distance_at(q0)
        if dist > DISTANCE_TOLERANCE:
            continue
        probes = _joint_probes(q0, lo, hi, _moving_joints(model, joint_ids, bodies))
        if any(distance_at(q) > dist + DISTANCE_TOLERANCE for q in probes):
            continue
        names = (geom_label(model, g1), geom_label(model, g2))
        found.append(_blocking_pair(model, g1, g2, names, dist, STUCK))
    return tuple(found)


def _hand_distance(
    model: mujoco.MjModel, data: mujoco.MjData, qpos: FloatArray, adr: NDArray[np.intp],
    g1: int, g2: int,
) -> Callable[[FloatArray], float]:  # fmt: skip
    """The distance [m] of geoms g1, g2 as a function of the hand joints q (at ``adr`` of
    ``qpos``; the rest of ``qpos`` fixed), by ``mj_kinematics`` and ``mj_geomDistance``."""

    def distance_at(q: FloatArray) -> float:
        data.qpos[:] = qpos
        data.qpos[adr] = q
        mujoco.mj_kinematics(model, data)
        return float(mujoco.mj_geomDistance(model, data, g1, g2, _BROAD_PHASE, None))

    return distance_at


def blocking_message(source: str, what: str, blockers: Sequence[BlockingPair]) -> str:
    """One line naming the blocking pairs and the fix.

    Args:
        source: how the model is named (``hand.source``: ``file hand.xml``).
        what: what the pairs do, ``{pairs}`` standing for "1 geom pair" or "N geom pairs",
            e.g. ``"every motion is blocked by {pairs}"``.
        blockers: at least one pair.

    Returns:
        ``model SOURCE: WHAT: PAIR (DISTANCE m), ...; FIX``, the fix being the
        ``<contact><exclude .../></contact>`` of their bodies, or moving a geom.
    """
    n = len(blockers)
    listed = ", ".join(b.describe() for b in blockers[:_LISTED])
    if n > _LISTED:
        listed += f", ... ({n} in all)"
    excludes = list(dict.fromkeys(e for b in blockers if (e := b.exclude()) is not None))
    unnamed = [b.pair for b in blockers if b.exclude() is None]
    fixes = []
    if excludes:
        fixes.append(f"if they may touch, add <contact>{''.join(excludes)}</contact> to the "
                     "model")  # fmt: skip
    if unnamed:
        fixes.append(f"to exclude {', '.join(unnamed)}, name their bodies")
    fixes.append(("else " if fixes else "") + "move one geom of each pair clear of the other")
    what = what.format(pairs="1 geom pair" if n == 1 else f"{n} geom pairs")
    return f"model {source}: {what}: {listed}; {'; '.join(fixes)}"


def require_movable_start(
    hand: HandModel, start: Configuration, collision_margin: float = 0.0
) -> None:
    """Raise when a geom pair stops every CONNECT from ``start`` (:func:`start_blockers`).

    Raises:
        ModelError: one line naming the pairs (both geoms, their distance) and the fix
            (``<contact><exclude body1=... body2=.../></contact>``, or move a geom).
    """
    blockers = start_blockers(hand, start, collision_margin)
    if blockers:
        what = (
            "every motion from the initial grasp is blocked by {pairs} (CONNECT's collision "
            f"check fails at distance <= {collision_margin:g} m, and every search starts there)"
        )
        raise ModelError(blocking_message(hand.source, what, blockers))


def require_separable_hand(
    model: mujoco.MjModel, desc: HandDescription, pairs: Sequence[tuple[int, int]], source: str
) -> None:
    """Raise when a pair of the hand's own geoms can never be cleared (:func:`hand_blockers`).

    Args:
        model, desc, pairs: see :func:`hand_blockers`.
        source: how the model is named in the message.

    Raises:
        ModelError: one line naming the pairs and the fix.
    """
    blockers = hand_blockers(model, desc, pairs)
    if blockers:
        what = "no grasp can clear {pairs} of the hand, touching at its initial state"
        raise ModelError(blocking_message(source, what, blockers))
