"""The hand description: what a MuJoCo model is, read from the model itself (issue 12).

This module is the one place that interprets a model's names. From any compiled MJCF model it
finds, with as little user input as possible:

* the **object**: the body with a free joint (or the body the user names), and its one
  colliding geom;
* the **contact geoms**: given by the user, or listed in the model's custom text
  ``reorient:contacts`` (``<custom><text name="reorient:contacts" data="g1 g2 g3"/></custom>``),
  or else the geoms that touch the object in the initial state (the keyframe asked for, the
  keyframe ``init`` when the model has one, else ``qpos0``). A grasp file written by
  ``reorient grasp`` records its contacts (``reorient:grasp_contacts``): when they all touch
  the object in the initial state they are the contacts, in the grasp's order;
* the **fingertip** of a body with several colliding geoms (a body named as a contact, or a
  finger's distal body when ``reorient grasp`` picks the contacts), by one stated rule
  (:func:`choose_fingertip`): its only colliding geom; else the one geom whose name contains
  ``tip`` (any case); else, among all of them (or among those named ``*tip*`` when several
  are), the geom whose centre is farthest from the anchor of the last joint that moves the
  body (that distance does not depend on the joint angles). A tie within
  :data:`FINGERTIP_TIE` is an error naming the tied geoms; ``--contacts`` overrides;
* the **fingers**: the kinematic chain from the world to each contact geom's body, and the
  hinge or slide joints on it, root to tip. ``q`` lists every chain's joints, finger by finger
  (a joint shared by two chains, such as a wrist, appears once, in the first finger's block);
* the **torque limit** of each joint: the joint's ``actuatorfrcrange``, else its actuator's
  ``forcerange`` times the gear, else, for a motor (fixed gain, no bias), ``ctrlrange`` times
  gain times gear, else the user's ``--torque-limit``, else the limit the grasp file records
  (custom text ``reorient:grasp_torque_limit``, the ``--torque-limit`` that ``reorient grasp``
  was given); a clear error when none exists;
* the **friction** of each contact pair by MuJoCo's own rule: an explicit ``<pair>`` wins;
  otherwise the geom of higher ``priority`` gives its coefficients, and at equal priority
  each coefficient is the larger of the two.

Example (the paper's hand)::

    desc = HandDescription.from_model(model, source="hand.xml")
    desc.joint_names        # ('f0_j1', 'f0_j2', 'f0_j3', 'f1_j1', ...)
    desc.fingers[0].contact_geom   # 'f0_plate'
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from reorient.errors import ModelError, ReorientError

_OBJ = mujoco.mjtObj
_JNT = mujoco.mjtJoint
_JOINT_TRANSMISSIONS = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))
_JOINT_TYPES = {
    int(value): name.removeprefix("mjJNT_").lower()
    for name, value in mujoco.mjtJoint.__members__.items()
}

#: Name of the model's custom text that lists the contact geoms (space or comma separated).
CUSTOM_CONTACTS = "reorient:contacts"
#: Name of the model's custom text that names the object body.
CUSTOM_OBJECT = "reorient:object"
#: Custom texts a grasp file carries (written by ``reorient grasp``, see
#: :mod:`reorient.grasp.model_file`): the torque limit it was given [N m], its object body
#: and its contact geoms (space separated).
CUSTOM_GRASP_TORQUE_LIMIT = "reorient:grasp_torque_limit"
CUSTOM_GRASP_OBJECT = "reorient:grasp_object"
CUSTOM_GRASP_CONTACTS = "reorient:grasp_contacts"
#: Where a torque limit the user gave comes from (:attr:`JointDescription.torque_limit_source`).
SOURCE_OPTION = "--torque-limit"
#: Where the torque limit a grasp file records comes from.
SOURCE_GRASP_FILE = f"recorded in the grasp file: {CUSTOM_GRASP_TORQUE_LIMIT}"
#: A geom whose name contains this, in any case, is taken as its body's fingertip.
FINGERTIP_MARK = "tip"
#: Two geoms' distances from the last joint closer than this tie in the fingertip rule [m].
FINGERTIP_TIE = 1e-6
#: Name of the keyframe used as the initial grasp when the user names none.
DEFAULT_KEYFRAME = "init"
#: A geom within this distance of the object in the initial state touches it [m].
TOUCH_TOLERANCE = 1e-4

_GEOM_TYPES = {
    int(value): name.removeprefix("mjGEOM_").lower()
    for name, value in mujoco.mjtGeom.__members__.items()
}


class ActuatorKind(enum.Enum):
    """How an actuator turns ``ctrl`` into force (MuJoCo's gain and bias types)."""

    MOTOR = "motor"  #: force = gain * ctrl
    POSITION = "position"  #: force = kp * (ctrl - q) - kv * qd
    GENERAL = "general"  #: any other gain/bias combination
    NONE = "none"  #: the joint has no actuator


@dataclass(frozen=True)
class JointDescription:
    """One actuated joint of the hand (an element of ``q``).

    Attributes:
        name: the joint's name in the model.
        joint_id: MuJoCo joint id.
        qpos_adr, dof_adr: its addresses in ``qpos`` and ``qvel``.
        kind: ``"hinge"`` [rad] or ``"slide"`` [m].
        range: (lower, upper) limits, (-inf, inf) when unlimited.
        torque_limit: symmetric limit of the actuator torque (force for a slide) [N m] / [N].
        torque_limit_source: where the limit comes from (``"joint actuatorfrcrange"``,
            ``"actuator forcerange"``, ``"motor ctrlrange"``, ``"--torque-limit"``
            (:data:`SOURCE_OPTION`) or the grasp file's record (:data:`SOURCE_GRASP_FILE`)).
        actuator: the name of the actuator driving the joint (``None`` if there is none).
        actuator_id: its MuJoCo id (-1 if none).
        actuator_kind: see :class:`ActuatorKind`.
        gear: the actuator's gear (1 if none).
    """

    name: str
    joint_id: int
    qpos_adr: int
    dof_adr: int
    kind: str
    range: tuple[float, float]
    torque_limit: float
    torque_limit_source: str
    actuator: str | None
    actuator_id: int
    actuator_kind: ActuatorKind
    gear: float


@dataclass(frozen=True)
class FingerDescription:
    """One finger: a contact geom and the chain of joints that moves it.

    Attributes:
        index: position among the fingers (the contact's index everywhere).
        contact_geom: the name of the geom that touches the object (or ``body:<name>#k``
            for an unnamed geom).
        contact_geom_id: its MuJoCo id.
        contact_geom_type: MuJoCo's geom type name (``"box"``, ``"capsule"``, ...).
        link_body: the name of the body carrying the contact geom.
        link_body_id: its MuJoCo id.
        joints: indices into :attr:`HandDescription.joints` of the chain's joints, root first.
        friction: sliding friction coefficient of this geom against the object's geom.
        fingertip_rule: how the geom was picked among its body's colliding geoms by the
            fingertip rule (:class:`FingertipChoice`), e.g. ``"named *tip*, 1 of 4 colliding
            geoms"``; empty when the geom itself was named or found touching.
    """

    index: int
    contact_geom: str
    contact_geom_id: int
    contact_geom_type: str
    link_body: str
    link_body_id: int
    joints: tuple[int, ...]
    friction: float
    fingertip_rule: str = ""


@dataclass(frozen=True)
class HandDescription:
    """A hand and its object, as found in a compiled model (see the module docstring).

    Attributes:
        source: how the model is named in messages.
        object_body, object_body_id: the object's body.
        object_joint, object_joint_id: its free joint.
        object_geom, object_geom_id, object_geom_type: its one colliding geom.
        joints: the hand's joints in the order of ``q``.
        fingers: one per contact, in the order of the contacts.
        palm_body: the deepest body every finger's chain passes through (``"world"`` when the
            chains meet only at the world).
        keyframe: the keyframe the initial state was read from, ``None`` for ``qpos0``.
        contacts_from: how the contact geoms were found (``"given"``, ``"custom"``,
            ``"touching"``; ``"distal"`` for :func:`reorient.grasp.describe_for_grasp`'s
            fingertips).
        contacts_recorded: the contacts are the ones the grasp file records
            (``reorient:grasp_contacts``), all found touching.
    """

    source: str
    object_body: str
    object_body_id: int
    object_joint: str
    object_joint_id: int
    object_geom: str
    object_geom_id: int
    object_geom_type: str
    joints: tuple[JointDescription, ...]
    fingers: tuple[FingerDescription, ...]
    palm_body: str
    keyframe: str | None
    contacts_from: str
    contacts_recorded: bool = False

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Names of the joints in the order of ``q``."""
        return tuple(j.name for j in self.joints)

    @property
    def n_joints(self) -> int:
        """Length of ``q``."""
        return len(self.joints)

    @property
    def n_fingers(self) -> int:
        """Number of contacts (one per finger)."""
        return len(self.fingers)

    @property
    def contact_geoms(self) -> tuple[str, ...]:
        """Names of the contact geoms, in the order of the fingers."""
        return tuple(f.contact_geom for f in self.fingers)

    def summary(self) -> str:
        """A few readable lines: object, fingers with their joints, limits and friction."""
        lines = [
            f"object: body '{self.object_body}', {self.object_geom_type} geom "
            f"'{self.object_geom}'",
            f"contacts ({self.contacts_from}): {self.n_fingers}, joints: {self.n_joints}, "
            f"palm: '{self.palm_body}'",
        ]
        for f in self.fingers:
            joints = ", ".join(
                f"{self.joints[j].name} (|tau| <= {self.joints[j].torque_limit:g})"
                for j in f.joints
            )
            rule = f" ({f.fingertip_rule})" if f.fingertip_rule else ""
            lines.append(
                f"  finger {f.index}: {f.contact_geom_type} '{f.contact_geom}' on "
                f"'{f.link_body}'{rule}, mu {f.friction:g}; joints {joints}"
            )
        return "\n".join(lines)

    def contacts_line(self) -> str:
        """One line: where the contacts come from and each one, with its fingertip rule, e.g.
        ``distal: 'if_tip' on 'if_ds' (named *tip*, 1 of 4 colliding geoms), ...``."""
        how = self.contacts_from + (" (as the grasp file records)" if self.contacts_recorded
                                    else "")  # fmt: skip
        parts = [
            f"'{f.contact_geom}' on '{f.link_body}'"
            + (f" ({f.fingertip_rule})" if f.fingertip_rule else "")
            for f in self.fingers
        ]
        return f"{how}: {', '.join(parts)}"

    def torque_limit_line(self) -> str:
        """One line: the joints' torque limits grouped by where they come from, e.g.
        ``0.5 N m for 16 joints (--torque-limit)`` or ``1, 2 N m for 14 joints (actuator
        forcerange); 0.5 N m for 8 joints (--torque-limit)``."""
        groups: dict[str, list[float]] = {}
        for j in self.joints:
            groups.setdefault(j.torque_limit_source, []).append(j.torque_limit)
        return "; ".join(
            f"{', '.join(f'{v:g}' for v in sorted(set(limits)))} N m for {len(limits)} "
            f"joint{'s' if len(limits) > 1 else ''} ({origin})"
            for origin, limits in groups.items()
        )

    @classmethod
    def from_model(
        cls,
        model: mujoco.MjModel,
        source: str = "<model>",
        object_body: str | None = None,
        contacts: Sequence[str] | None = None,
        torque_limit: float | None = None,
        keyframe: str | None = None,
    ) -> HandDescription:
        """Describe the hand and object of a compiled model.

        Args:
            model: the compiled model.
            source: how the model is named in error messages.
            object_body: the object's body; default the one body with a free joint (or the
                model's custom text ``reorient:object``).
            contacts: contact geoms by geom name, or by body name (the body's fingertip:
                :func:`choose_fingertip`); default the custom text ``reorient:contacts``,
                else the geoms touching the object in the initial state (the grasp file's
                recorded contacts when they all touch).
            torque_limit: symmetric torque limit [N m] for joints whose model gives none;
                default the grasp file's record (``reorient:grasp_torque_limit``).
            keyframe: the keyframe holding the initial state; default ``init`` if present.

        Raises:
            ModelError: what is missing, naming what the model does have.
        """
        return _Reader(model, source).describe(object_body, contacts, torque_limit, keyframe)


@dataclass(frozen=True)
class FingertipChoice:
    """The fingertip of a body with colliding geoms, and the step of the rule that chose it.

    The rule (the module docstring): the body's only colliding geom; else its one geom named
    ``*tip*`` (:data:`FINGERTIP_MARK`, any case); else, among all its colliding geoms (or
    those named ``*tip*`` when several are), the one whose centre (``geom_xpos``; a mesh's
    centroid) is farthest from the anchor of the last joint that moves the body.

    Attributes:
        geom_id: the chosen geom; body_id: its body.
        candidates: the body's colliding geoms, by id.
        rule: the step that decided, in words (``"its only colliding geom"``, ``"named *tip*,
            1 of 4 colliding geoms"``, ``"farthest from joint 'if_dip': 36.6 mm (next
            30.6 mm), 1 of 4 colliding geoms"``).
    """

    geom_id: int
    body_id: int
    candidates: tuple[int, ...]
    rule: str

    @property
    def decided(self) -> bool:
        """Whether the rule had a choice to make (the body has several colliding geoms)."""
        return len(self.candidates) > 1


def choose_fingertip(model: mujoco.MjModel, body: int, source: str = "<model>") -> FingertipChoice:
    """The fingertip of ``body`` by the fingertip rule (see :class:`FingertipChoice`).

    Raises:
        ModelError: the body has no colliding geom, no joint moves it while the rule needs
            one, or two geoms tie (naming them; pass ``--contacts``).
    """
    return _Reader(model, source).fingertip(body)


def distal_fingertips(
    model: mujoco.MjModel, object_body: int, source: str = "<model>"
) -> list[FingertipChoice]:
    """The fingertip of every finger: the contacts ``reorient grasp`` uses by default.

    For every leaf of the kinematic tree that some joint moves (outside the object's
    subtree), the deepest body on the way to the world that carries colliding geoms, and its
    fingertip (:func:`choose_fingertip`). Ordered by geom id.

    Raises:
        ModelError: no finger is found, or the fingertip rule cannot decide.
    """
    return _Reader(model, source).distal_fingertips(object_body)


def custom_text(model: mujoco.MjModel, name: str) -> str | None:
    """The model's custom text ``name`` (``<custom><text name=... data=.../>``), or None."""
    return _Reader(model, "").custom_text(name)


def geom_label(model: mujoco.MjModel, g: int) -> str:
    """A geom's name, or ``body:<body name>#<k>`` for the k-th geom of a body if unnamed."""
    return _Reader(model, "").geom_name(g)


def _name(model: mujoco.MjModel, objtype: mujoco.mjtObj, idx: int) -> str | None:
    return mujoco.mj_id2name(model, objtype, idx) or None


def _listing(names: Sequence[str], limit: int = 12) -> str:
    if not names:
        return "none"
    shown = ", ".join(f"'{n}'" for n in names[:limit])
    return shown + (f", ... ({len(names)} in all)" if len(names) > limit else "")


class _Reader:
    """Reads one model; every method raises :class:`ModelError` naming what exists."""

    def check_torque_limit(self, torque_limit: float | None) -> None:
        """Refuse a given torque limit that is not a finite positive number [N m]."""
        if torque_limit is not None and not (math.isfinite(torque_limit) and torque_limit > 0):
            raise self.error(f"torque limit must be > 0 N m, got {torque_limit!r}")

    def __init__(self, model: mujoco.MjModel, source: str) -> None:
        self.m = model
        self.source = source

    def error(self, text: str) -> ModelError:
        return ModelError(f"model {self.source}: {text}")

    # ------------------------------------------------------------------ names
    def body_name(self, b: int) -> str:
        return _name(self.m, _OBJ.mjOBJ_BODY, b) or ("world" if b == 0 else f"<body {b}>")

    def geom_name(self, g: int) -> str:
        name = _name(self.m, _OBJ.mjOBJ_GEOM, g)
        if name:
            return name
        b = int(self.m.geom_bodyid[g])
        k = int(g - self.m.body_geomadr[b])
        return f"body:{self.body_name(b)}#{k}"

    def joint_name(self, j: int) -> str:
        return _name(self.m, _OBJ.mjOBJ_JOINT, j) or f"<joint {j}>"

    def colliding(self, g: int) -> bool:
        return bool(self.m.geom_contype[g] or self.m.geom_conaffinity[g])

    def custom_text(self, name: str) -> str | None:
        idx = int(mujoco.mj_name2id(self.m, _OBJ.mjOBJ_TEXT, name))
        if idx < 0:
            return None
        adr, size = int(self.m.text_adr[idx]), int(self.m.text_size[idx])
        raw = bytes(self.m.text_data[adr : adr + size]).split(b"\0", 1)[0]
        return raw.decode("utf-8", errors="replace")

    # ------------------------------------------------------------------ object
    def find_object(self, requested: str | None) -> tuple[int, int, int]:
        m = self.m
        free = [j for j in range(m.njnt) if int(m.jnt_type[j]) == int(_JNT.mjJNT_FREE)]
        free_bodies = [self.body_name(int(m.jnt_bodyid[j])) for j in free]
        requested = (
            requested or self.custom_text(CUSTOM_OBJECT) or self.custom_text(CUSTOM_GRASP_OBJECT)
        )
        if requested:
            b = int(mujoco.mj_name2id(m, _OBJ.mjOBJ_BODY, requested))
            if b < 0:
                names = [self.body_name(i) for i in range(1, m.nbody)]
                raise self.error(f"no body '{requested}' (bodies: {_listing(names)})")
            joints = [j for j in free if int(m.jnt_bodyid[j]) == b]
            if not joints:
                raise self.error(
                    f"body '{requested}' has no free joint (bodies with one: "
                    f"{_listing(free_bodies)})"
                )
            j = joints[0]
        else:
            if not free:
                raise self.error("no body with a free joint: the object must have <freejoint/>")
            if len(free) > 1:
                raise self.error(
                    f"{len(free)} bodies have a free joint ({_listing(free_bodies)}); "
                    "name the object with --object"
                )
            j = free[0]
            b = int(m.jnt_bodyid[j])
        geoms = [
            g
            for g in range(int(m.body_geomadr[b]), int(m.body_geomadr[b] + m.body_geomnum[b]))
            if self.colliding(g)
        ]
        if len(geoms) != 1:
            raise self.error(
                f"object '{self.body_name(b)}' must have exactly one colliding geom, it has "
                f"{len(geoms)} ({_listing([self.geom_name(g) for g in geoms])})"
            )
        return b, j, geoms[0]

    # ------------------------------------------------------------------ initial state
    def initial_qpos(self, keyframe: str | None) -> tuple[np.ndarray, str | None]:
        m = self.m
        name = keyframe or DEFAULT_KEYFRAME
        k = int(mujoco.mj_name2id(m, _OBJ.mjOBJ_KEY, name))
        if k < 0:
            if keyframe is not None:
                keys = [_name(m, _OBJ.mjOBJ_KEY, i) or f"<key {i}>" for i in range(m.nkey)]
                raise self.error(f"no keyframe '{keyframe}' (keyframes: {_listing(keys)})")
            return m.qpos0.copy(), None
        return m.key_qpos[k].copy(), name

    # ------------------------------------------------------------------ contacts
    def resolve_geom(self, name: str, object_body: int) -> tuple[int, str]:
        """The geom a contact name means, and the fingertip rule's words when it chose one."""
        m = self.m
        rule = ""
        g = int(mujoco.mj_name2id(m, _OBJ.mjOBJ_GEOM, name))
        if g < 0 and name.startswith("body:") and "#" in name:
            # The name this module gives an unnamed geom: body:<body>#<k>.
            body, _, k = name[5:].rpartition("#")
            b = int(mujoco.mj_name2id(m, _OBJ.mjOBJ_BODY, body))
            if b >= 0 and k.isdigit() and int(k) < int(m.body_geomnum[b]):
                g = int(m.body_geomadr[b]) + int(k)
        if g < 0:
            b = int(mujoco.mj_name2id(m, _OBJ.mjOBJ_BODY, name))
            if b < 0:
                named = [self.geom_name(i) for i in range(m.ngeom) if self.colliding(i)]
                raise self.error(
                    f"no geom or body '{name}' for a contact (colliding geoms: {_listing(named)})"
                )
            choice = self.fingertip(b)
            g = choice.geom_id
            rule = choice.rule if choice.decided else ""
        if int(m.geom_bodyid[g]) == object_body:
            raise self.error(f"contact geom '{name}' belongs to the object")
        return g, rule

    def body_colliding(self, b: int) -> list[int]:
        m = self.m
        first, count = int(m.body_geomadr[b]), int(m.body_geomnum[b])
        return [g for g in range(first, first + count) if self.colliding(g)]

    def last_joint(self, body: int) -> int:
        """The joint nearest the tip on the chain from the world to ``body`` (-1: none)."""
        m = self.m
        b = body
        while b != 0:
            if int(m.body_jntnum[b]):
                return int(m.body_jntadr[b]) + int(m.body_jntnum[b]) - 1
            b = int(m.body_parentid[b])
        return -1

    def fingertip(self, b: int) -> FingertipChoice:
        m = self.m
        geoms = self.body_colliding(b)
        if not geoms:
            raise self.error(f"body '{self.body_name(b)}' has no colliding geom for a contact")
        of = f"1 of {len(geoms)} colliding geoms"
        if len(geoms) == 1:
            return FingertipChoice(geoms[0], b, tuple(geoms), "its only colliding geom")
        named = [g for g in geoms if FINGERTIP_MARK in (_name(m, _OBJ.mjOBJ_GEOM, g) or "").lower()]
        if len(named) == 1:
            return FingertipChoice(named[0], b, tuple(geoms), f"named *{FINGERTIP_MARK}*, {of}")
        pool = named or geoms
        j = self.last_joint(b)
        if j < 0:
            raise self.error(
                f"body '{self.body_name(b)}' has {len(geoms)} colliding geoms "
                f"({_listing([self.geom_name(g) for g in geoms])}) and no joint moves it; "
                "name the contact geom"
            )
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        reach = {g: float(np.linalg.norm(d.geom_xpos[g] - d.xanchor[j])) for g in pool}
        ranked = sorted(pool, key=lambda g: (-reach[g], g))
        best, second = ranked[0], ranked[1]
        if reach[best] - reach[second] < FINGERTIP_TIE:
            tied = [g for g in ranked if reach[best] - reach[g] < FINGERTIP_TIE]
            raise self.error(
                f"body '{self.body_name(b)}': the fingertip rule cannot choose between "
                f"{_listing([self.geom_name(g) for g in tied])} (each {reach[best] * 1e3:.3f} mm "
                f"from joint '{self.joint_name(j)}'); name the contact geom with --contacts"
            )
        among = f"of {len(named)} named *{FINGERTIP_MARK}*, " if named else ""
        return FingertipChoice(
            best, b, tuple(geoms),
            f"farthest from joint '{self.joint_name(j)}': {reach[best] * 1e3:.1f} mm (next "
            f"{reach[second] * 1e3:.1f} mm), {among}{of}",
        )  # fmt: skip

    def distal_fingertips(self, object_body: int) -> list[FingertipChoice]:
        m = self.m
        children = np.zeros(m.nbody, dtype=int)
        for b in range(1, m.nbody):
            children[int(m.body_parentid[b])] += 1
        object_root = int(m.body_rootid[object_body])
        found: dict[int, FingertipChoice] = {}
        for leaf in range(1, m.nbody):
            if children[leaf] or int(m.body_rootid[leaf]) == object_root:
                continue
            b = leaf
            while b != 0 and int(m.body_weldid[b]) != 0:
                if self.body_colliding(b):
                    choice = self.fingertip(b)
                    found[choice.geom_id] = choice
                    break
                b = int(m.body_parentid[b])
        if not found:
            raise self.error("no finger with a colliding geom moved by a joint; pass --contacts")
        return [found[g] for g in sorted(found)]

    def touching(self, object_geom: int, object_body: int, qpos: np.ndarray) -> list[int]:
        m = self.m
        d = mujoco.MjData(m)
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        found: list[int] = []
        closest: tuple[float, int] = (math.inf, -1)
        for g in range(m.ngeom):
            if int(m.geom_bodyid[g]) == object_body or not self.colliding(g):
                continue
            if int(m.body_weldid[m.geom_bodyid[g]]) == 0:
                continue  # the world (a floor, a table) is not a finger
            dist = float(mujoco.mj_geomDistance(m, d, g, object_geom, 1.0, None))
            if dist <= TOUCH_TOLERANCE:
                found.append(g)
            elif dist < closest[0]:
                closest = (dist, g)
        if not found:
            near = (
                f"the closest is '{self.geom_name(closest[1])}' at {closest[0]:.4g} m"
                if closest[1] >= 0
                else "no other colliding geom"
            )
            raise self.error(
                f"no geom touches the object in the initial state ({near}); pass --contacts, "
                "or synthesize a grasp with `reorient grasp`"
            )
        return found

    # ------------------------------------------------------------------ chains
    def chain_joints(self, body: int, geom: int) -> list[int]:
        """Joints from the world down to ``body``, root first."""
        m = self.m
        joints: list[int] = []
        b = body
        while b != 0:
            first, count = int(m.body_jntadr[b]), int(m.body_jntnum[b])
            for j in range(first + count - 1, first - 1, -1):
                if int(m.jnt_type[j]) not in (int(_JNT.mjJNT_HINGE), int(_JNT.mjJNT_SLIDE)):
                    raise self.error(
                        f"contact geom '{self.geom_name(geom)}' is moved by "
                        f"{_JOINT_TYPES.get(int(m.jnt_type[j]), 'a')} joint "
                        f"'{self.joint_name(j)}': finger chains may only have hinge or slide "
                        "joints"
                    )
                joints.append(j)
            b = int(m.body_parentid[b])
        if not joints:
            raise self.error(
                f"contact geom '{self.geom_name(geom)}' is on body '{self.body_name(body)}', "
                "which no joint moves: a contact geom must be on a finger's kinematic chain"
            )
        return joints[::-1]

    def palm(self, bodies: Sequence[int]) -> str:
        m = self.m

        def ancestors(b: int) -> list[int]:
            out = [b]
            while b != 0:
                b = int(m.body_parentid[b])
                out.append(b)
            return out[::-1]

        paths = [ancestors(b) for b in bodies]
        common = 0
        for level in zip(*paths, strict=False):
            if len(set(level)) != 1:
                break
            common = level[0]
        return self.body_name(common)

    # ------------------------------------------------------------------ actuators
    def joint_actuation(
        self, j: int, fallback: float | None, fallback_origin: str = SOURCE_OPTION
    ) -> tuple[float, str, str | None, int, ActuatorKind, float]:
        m = self.m
        acts = [
            a
            for a in range(m.nu)
            if int(m.actuator_trntype[a]) in _JOINT_TRANSMISSIONS
            and int(m.actuator_trnid[a, 0]) == j
        ]
        a = acts[0] if acts else -1
        kind = ActuatorKind.NONE
        gear = 1.0
        if a >= 0:
            gear = float(m.actuator_gear[a, 0])
            gain = int(m.actuator_gaintype[a])
            bias = int(m.actuator_biastype[a])
            fixed = int(mujoco.mjtGain.mjGAIN_FIXED)
            if gain == fixed and bias == int(mujoco.mjtBias.mjBIAS_NONE):
                kind = ActuatorKind.MOTOR
            elif (
                gain == fixed
                and bias == int(mujoco.mjtBias.mjBIAS_AFFINE)
                and float(m.actuator_biasprm[a, 1]) == -float(m.actuator_gainprm[a, 0])
            ):
                kind = ActuatorKind.POSITION
            else:
                kind = ActuatorKind.GENERAL
        aname = (_name(m, _OBJ.mjOBJ_ACTUATOR, a) or f"<actuator {a}>") if a >= 0 else None
        limit, origin = math.inf, ""
        if m.jnt_actfrclimited[j]:
            lo, hi = (float(v) for v in m.jnt_actfrcrange[j])
            limit, origin = min(-lo, hi), "joint actuatorfrcrange"
        elif a >= 0 and m.actuator_forcelimited[a]:
            lo, hi = (float(v) for v in m.actuator_forcerange[a])
            limit, origin = abs(gear) * min(-lo, hi), "actuator forcerange"
        elif a >= 0 and kind is ActuatorKind.MOTOR and m.actuator_ctrllimited[a]:
            lo, hi = (float(v) for v in m.actuator_ctrlrange[a])
            g0 = abs(float(m.actuator_gainprm[a, 0]))
            limit, origin = abs(gear) * g0 * min(-lo, hi), "motor ctrlrange"
        if not math.isfinite(limit):
            if fallback is None:
                what = (
                    f"its actuator '{aname}' ({kind.value}) has no forcerange"
                    if a >= 0
                    else "no actuator drives it"
                )
                raise self.error(
                    f"no torque limit for joint '{self.joint_name(j)}': {what} and the joint "
                    "has no actuatorfrcrange; pass --torque-limit N_M"
                )
            limit, origin = float(fallback), fallback_origin
        return limit, origin, aname, a, kind, gear

    # ------------------------------------------------------------------ friction
    def pair_friction(self, g1: int, g2: int) -> float:
        m = self.m
        for p in range(m.npair):
            if {int(m.pair_geom1[p]), int(m.pair_geom2[p])} == {g1, g2}:
                return float(m.pair_friction[p, 0])
        p1, p2 = int(m.geom_priority[g1]), int(m.geom_priority[g2])
        if p1 != p2:
            return float(m.geom_friction[g1 if p1 > p2 else g2, 0])
        return float(max(m.geom_friction[g1, 0], m.geom_friction[g2, 0]))

    # ------------------------------------------------------------------ all
    def recorded_torque_limit(self) -> float | None:
        """The torque limit the grasp file records (custom text), or None."""
        text = self.custom_text(CUSTOM_GRASP_TORQUE_LIMIT)
        if text is None or not text.strip():
            return None
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and value > 0):
            raise self.error(
                f"custom text '{CUSTOM_GRASP_TORQUE_LIMIT}' must be a torque limit > 0 N m, "
                f"got {text!r}"
            )
        return value

    def recorded_contacts(self, object_body: int, touching: Sequence[int]) -> list[int] | None:
        """The grasp file's recorded contacts, in its order, when every one of them is touching
        (the initial state is the grasp), else None."""
        text = self.custom_text(CUSTOM_GRASP_CONTACTS)
        names = text.replace(",", " ").split() if text else []
        if not names:
            return None
        try:
            resolved = [self.resolve_geom(n, object_body)[0] for n in names]
        except ModelError:
            return None  # a record that does not resolve is not used
        if len(set(resolved)) != len(resolved) or not set(resolved) <= set(touching):
            return None
        return resolved

    def resolve_contacts(
        self, contacts: Sequence[str] | None, ob: int, og: int, qpos: np.ndarray
    ) -> tuple[list[tuple[int, str]], str, bool]:
        """(geom, fingertip rule) per contact, how they were found, and whether they are the
        grasp file's recorded ones (see :meth:`HandDescription.from_model`)."""
        if contacts:
            return [self.resolve_geom(c, ob) for c in contacts], "given", False
        text = self.custom_text(CUSTOM_CONTACTS)
        if text and text.replace(",", " ").split():
            names = text.replace(",", " ").split()
            return [self.resolve_geom(c, ob) for c in names], "custom", False
        touching = self.touching(og, ob, qpos)
        record = self.recorded_contacts(ob, touching)
        chosen = [(g, "") for g in (touching if record is None else record)]
        return chosen, "touching", record is not None

    # ------------------------------------------------------------------ all
    def describe(
        self,
        object_body: str | None,
        contacts: Sequence[str] | None,
        torque_limit: float | None,
        keyframe: str | None,
    ) -> HandDescription:
        self.check_torque_limit(torque_limit)
        m = self.m
        fallback, fallback_origin = torque_limit, SOURCE_OPTION
        if fallback is None:
            fallback, fallback_origin = self.recorded_torque_limit(), SOURCE_GRASP_FILE
        ob, oj, og = self.find_object(object_body)
        qpos, key = self.initial_qpos(keyframe)
        chosen, how, recorded = self.resolve_contacts(contacts, ob, og, qpos)
        geoms = [g for g, _ in chosen]
        rules = [rule for _, rule in chosen]
        if len(set(geoms)) != len(geoms):
            raise self.error(
                f"a contact geom is listed twice ({_listing([self.geom_name(g) for g in geoms])})"
            )
        order: list[int] = []
        chains: list[list[int]] = []
        for g in geoms:
            chain = self.chain_joints(int(m.geom_bodyid[g]), g)
            if oj in chain:
                raise self.error(f"contact geom '{self.geom_name(g)}' moves with the object")
            chains.append(chain)
            order.extend(j for j in chain if j not in order)
        joints = []
        for j in order:
            limit, origin, aname, a, kind, gear = self.joint_actuation(
                j, fallback, fallback_origin
            )
            lo, hi = (float(v) for v in m.jnt_range[j])
            if not m.jnt_limited[j]:
                lo, hi = -math.inf, math.inf
            joints.append(
                JointDescription(
                    name=self.joint_name(j),
                    joint_id=j,
                    qpos_adr=int(m.jnt_qposadr[j]),
                    dof_adr=int(m.jnt_dofadr[j]),
                    kind="hinge" if int(m.jnt_type[j]) == int(_JNT.mjJNT_HINGE) else "slide",
                    range=(lo, hi),
                    torque_limit=limit,
                    torque_limit_source=origin,
                    actuator=aname,
                    actuator_id=a,
                    actuator_kind=kind,
                    gear=gear,
                )
            )
        fingers = tuple(
            FingerDescription(
                index=i,
                contact_geom=self.geom_name(g),
                contact_geom_id=g,
                contact_geom_type=_GEOM_TYPES.get(int(m.geom_type[g]), str(int(m.geom_type[g]))),
                link_body=self.body_name(int(m.geom_bodyid[g])),
                link_body_id=int(m.geom_bodyid[g]),
                joints=tuple(order.index(j) for j in chain),
                friction=self.pair_friction(g, og),
                fingertip_rule=rule,
            )
            for i, (g, chain, rule) in enumerate(zip(geoms, chains, rules, strict=True))
        )
        return HandDescription(
            source=self.source,
            object_body=self.body_name(ob),
            object_body_id=ob,
            object_joint=self.joint_name(oj),
            object_joint_id=oj,
            object_geom=self.geom_name(og),
            object_geom_id=og,
            object_geom_type=_GEOM_TYPES.get(int(m.geom_type[og]), str(int(m.geom_type[og]))),
            joints=tuple(joints),
            fingers=fingers,
            palm_body=self.palm([int(m.body_parentid[m.jnt_bodyid[c[0]]]) for c in chains]),
            keyframe=key,
            contacts_from=how,
            contacts_recorded=recorded,
        )


# ----------------------------------------------------------------------------- inspection


@dataclass(frozen=True)
class ContactInspection:
    """One contact as ``reorient hands`` reports it.

    Attributes:
        geom, geom_id, geom_type, body: the contact geom, its id, MuJoCo type and body.
        fingertip_rule: how the fingertip rule chose it (empty: named or touching).
        surface: CONNECT's contact surface for it (e.g. ``"capsule r 12 mm, half-length
            0 mm"``), empty when unsupported; problem: why it is not a contact surface.
        joints: the names of its chain's joints, root first.
        friction: its friction against the object (MuJoCo's rule).
    """

    geom: str
    geom_id: int
    geom_type: str
    body: str
    fingertip_rule: str
    surface: str
    problem: str
    joints: tuple[str, ...]
    friction: float


@dataclass(frozen=True)
class JointInspection:
    """One joint of ``q``: range, actuator, torque limit (NaN and a problem when none)."""

    name: str
    kind: str
    range: tuple[float, float]
    actuator: str | None
    actuator_kind: str
    torque_limit: float
    torque_limit_source: str
    problem: str


@dataclass(frozen=True)
class CouplingInspection:
    """A coupling of joints: a fixed tendon (``length = sum coef_k q_k``) or a joint equality.

    Attributes:
        kind: ``"fixed tendon"`` or ``"joint equality"``.
        name: its name (or ``<tendon k>``).
        joints: the joints it couples, with their coefficients (a joint equality's
            polynomial ``q1 = c0 + c1 q2 + ...`` lists ``q1`` with 1 and ``q2`` with its c1).
        effect: what makes it act (``"driven by actuator 'A'"``, ``"limited"``,
            ``"stiffness"``, ``"active"``), empty when it does nothing (a passive length).
        on_fingers: it involves a joint of a finger chain.
    """

    kind: str
    name: str
    joints: tuple[tuple[str, float], ...]
    effect: str
    on_fingers: bool


@dataclass(frozen=True)
class ActuatorInspection:
    """One actuator: what it drives and its force range (None when unlimited)."""

    name: str
    kind: str
    target: str
    gain: float
    forcerange: tuple[float, float] | None
    ctrlrange: tuple[float, float] | None


@dataclass(frozen=True)
class ModelInspection:
    """What ``reorient`` will use in a model and what stops it (:func:`inspect_model`).

    Attributes:
        source: how the model is named.
        object_body, object_geom, object_geom_type: the object (empty when not found).
        initial_state: the keyframe the initial state comes from, or ``"qpos0"``.
        contacts_from: ``"given"``, ``"custom"``, ``"touching"`` or ``"distal"`` (nothing
            touches yet: the fingertips ``reorient grasp`` would use).
        contacts, joints, couplings, actuators: see the classes.
        blockers: what stops planning for this model, each naming the geom, joint or
            coupling and what would do instead; empty when it can be planned for.
        notes: what is worth knowing but does not stop it.
    """

    source: str
    object_body: str
    object_geom: str
    object_geom_type: str
    initial_state: str
    contacts_from: str
    contacts: tuple[ContactInspection, ...]
    joints: tuple[JointInspection, ...]
    couplings: tuple[CouplingInspection, ...]
    actuators: tuple[ActuatorInspection, ...]
    blockers: tuple[str, ...]
    notes: tuple[str, ...]

    @property
    def needs_grasp(self) -> bool:
        """Nothing touches the object in the initial state: ``reorient grasp`` comes first."""
        return self.contacts_from == "distal"


#: Object geom types CONNECT plans for (:class:`reorient.model.hand_model.HandModel`).
PLANNED_OBJECT_TYPES = ("sphere", "ellipsoid")


def inspect_model(
    model: mujoco.MjModel,
    source: str = "<model>",
    object_body: str | None = None,
    contacts: Sequence[str] | None = None,
    torque_limit: float | None = None,
    keyframe: str | None = None,
) -> ModelInspection:
    """Everything :meth:`HandDescription.from_model` reads, and every reason it, or CONNECT's
    contact surfaces, would stop, collected instead of raised at the first.

    The contacts are found as the description finds them; when nothing touches the object in
    the initial state they are the fingertips ``reorient grasp`` would use
    (:func:`distal_fingertips`, ``contacts_from = "distal"``). Blockers: no object (or one
    that is not a sphere or ellipsoid), contact geoms that are no supported contact surface
    (:func:`reorient.model.surfaces.surface_from_geom`), finger chains with joints other than
    hinges and slides, joints without a torque limit, friction that differs per finger, and
    couplings (fixed tendons, joint equalities) that act on finger joints: these are not
    modelled yet (issue 24, item 3).

    Raises:
        ModelError: only for a bad ``torque_limit``; everything else is a blocker.
    """
    return _Inspector(model, source).inspect(object_body, contacts, torque_limit, keyframe)


class _Inspector(_Reader):
    """The reader, collecting what stops it."""

    def inspect(
        self,
        object_body: str | None,
        contacts: Sequence[str] | None,
        torque_limit: float | None,
        keyframe: str | None,
    ) -> ModelInspection:
        self.check_torque_limit(torque_limit)
        m = self.m
        blockers: list[str] = []
        notes: list[str] = []
        actuators = tuple(self.actuator(a) for a in range(m.nu))

        def done(**found: Any) -> ModelInspection:
            fields: dict[str, Any] = {
                "source": self.source, "object_body": "", "object_geom": "",
                "object_geom_type": "", "initial_state": "", "contacts_from": "",
                "contacts": (), "joints": (), "couplings": self.couplings(set()),
                "actuators": actuators,
            }  # fmt: skip
            fields.update(found)
            return ModelInspection(**fields, blockers=tuple(blockers), notes=tuple(notes))

        try:
            ob, oj, og = self.find_object(object_body)
        except ModelError as exc:
            blockers.append(self.strip(exc))
            return done()
        otype = _GEOM_TYPES.get(int(m.geom_type[og]), str(int(m.geom_type[og])))
        found: dict[str, Any] = {"object_body": self.body_name(ob),
                                 "object_geom": self.geom_name(og), "object_geom_type": otype}
        if otype not in PLANNED_OBJECT_TYPES:
            blockers.append(
                f"the object geom '{self.geom_name(og)}' is a {otype}: CONNECT plans for a "
                f"{' or '.join(PLANNED_OBJECT_TYPES)} object"
            )
        try:
            qpos, key = self.initial_qpos(keyframe)
        except ModelError as exc:
            blockers.append(self.strip(exc))
            return done(**found)
        found["initial_state"] = f"keyframe '{key}'" if key else "qpos0"
        try:
            try:
                chosen, how, recorded = self.resolve_contacts(contacts, ob, og, qpos)
            except ModelError as exc:
                if contacts or "no geom touches the object" not in str(exc):
                    raise
                notes.append(
                    f"no geom touches the object at {found['initial_state']}: the contacts are "
                    "the fingertips `reorient grasp` would synthesize an initial grasp with "
                    "(then plan from its keyframe)"
                )
                fingertips = self.distal_fingertips(ob)
                chosen = [(c.geom_id, c.rule if c.decided else "") for c in fingertips]
                how, recorded = "distal", False
        except ModelError as exc:
            blockers.append(self.strip(exc))
            return done(**found)
        if recorded:
            notes.append("the contacts are the ones the grasp file records")
        if how in ("given", "custom"):
            apart = self.gaps([g for g, _ in chosen], og, qpos)
            if apart:
                notes.append(
                    f"at {found['initial_state']} {apart}: a plan starts from the initial "
                    "state as it is (`reorient grasp` synthesizes one where they touch)"
                )
        found["contacts_from"] = how
        order: list[int] = []
        chains: list[list[int]] = []
        for g, _ in chosen:
            try:
                chain = self.chain_joints(int(m.geom_bodyid[g]), g)
            except ModelError as exc:
                blockers.append(self.strip(exc))
                chain = []
            chains.append(chain)
            order.extend(j for j in chain if j not in order)
        contact_rows = []
        for (g, rule), chain in zip(chosen, chains, strict=True):
            surface, problem = self.surface(g)
            if problem:
                blockers.append(problem)
            contact_rows.append(ContactInspection(
                geom=self.geom_name(g), geom_id=g,
                geom_type=_GEOM_TYPES.get(int(m.geom_type[g]), str(int(m.geom_type[g]))),
                body=self.body_name(int(m.geom_bodyid[g])), fingertip_rule=rule,
                surface=surface, problem=problem,
                joints=tuple(self.joint_name(j) for j in chain),
                friction=self.pair_friction(g, og),
            ))  # fmt: skip
        mus = {c.friction for c in contact_rows}
        if len(mus) > 1:
            blockers.append(
                "contact friction differs per finger ("
                + ", ".join(f"{c.geom}: {c.friction:g}" for c in contact_rows)
                + "); CONNECT uses one coefficient today"
            )
        fallback, origin = torque_limit, SOURCE_OPTION
        if fallback is None:
            try:
                fallback, origin = self.recorded_torque_limit(), SOURCE_GRASP_FILE
            except ModelError as exc:
                blockers.append(self.strip(exc))
                fallback = None
        joint_rows = [self.joint_row(j, fallback, origin) for j in order]
        blockers.extend(self.torque_blockers(joint_rows))
        couplings = self.couplings(set(order))
        for c in couplings:
            if c.on_fingers and c.effect:
                joints = ", ".join(f"'{name}'" for name, _ in c.joints)
                blockers.append(
                    f"joints {joints} are coupled by {c.kind} '{c.name}' ({c.effect}): coupled "
                    "joints are not modelled yet (CONNECT would move them independently)"
                )
        return done(**found, contacts=tuple(contact_rows), joints=tuple(joint_rows),
                    couplings=couplings)  # fmt: skip

    def gaps(self, geoms: Sequence[int], og: int, qpos: np.ndarray) -> str:
        """``"'g1' is 12.3 mm from the object, ..."`` for the contacts that do not touch."""
        d = mujoco.MjData(self.m)
        d.qpos[:] = qpos
        mujoco.mj_kinematics(self.m, d)
        far = []
        for g in geoms:
            dist = float(mujoco.mj_geomDistance(self.m, d, g, og, 1.0, None))
            if dist > TOUCH_TOLERANCE:
                far.append(f"'{self.geom_name(g)}' is {dist * 1e3:.3g} mm from the object")
        return ", ".join(far)

    def strip(self, exc: ModelError) -> str:
        """The message without the ``model SOURCE:`` prefix (the report names the model)."""
        return str(exc).removeprefix(f"model {self.source}: ")

    def surface(self, g: int) -> tuple[str, str]:
        from reorient.model.surfaces import surface_from_geom  # surfaces are below names

        box = int(self.m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_BOX)
        try:
            surface_from_geom(self.m, g, "+z" if box else None)
        except ReorientError as exc:
            text = str(exc)  # named as this module names geoms, unnamed ones included
            name = _name(self.m, _OBJ.mjOBJ_GEOM, g)
            for theirs in (f"geom '{name}' (id {g})", f"geom id {g}"):
                text = text.replace(theirs, f"geom '{self.geom_name(g)}' (id {g})", 1)
            return "", text
        size = self.m.geom_size[g] * 1e3
        t = _GEOM_TYPES.get(int(self.m.geom_type[g]), "")
        shape = {
            "sphere": f"sphere r {size[0]:.3g} mm",
            "capsule": f"capsule r {size[0]:.3g} mm, half-length {size[1]:.3g} mm",
            "cylinder": f"cylinder r {size[0]:.3g} mm, half-length {size[1]:.3g} mm",
            "ellipsoid": f"ellipsoid {size[0]:.3g} x {size[1]:.3g} x {size[2]:.3g} mm",
            "box": f"box face +z, {2 * size[0]:.3g} x {2 * size[1]:.3g} mm",
        }
        return shape.get(t, t), ""

    def joint_row(self, j: int, fallback: float | None, origin: str) -> JointInspection:
        m = self.m
        lo, hi = (float(v) for v in m.jnt_range[j])
        if not m.jnt_limited[j]:
            lo, hi = -math.inf, math.inf
        kind = "hinge" if int(m.jnt_type[j]) == int(_JNT.mjJNT_HINGE) else "slide"
        try:
            limit, source, aname, _, akind, _ = self.joint_actuation(j, fallback, origin)
            problem = ""
        except ModelError as exc:
            limit, source, problem = math.nan, "", self.strip(exc)
            _, _, aname, _, akind, _ = self.joint_actuation(j, 1.0, "")
            tendon = self.tendon_actuators(j)
            if aname is None and tendon:
                problem = problem.replace(
                    "no actuator drives it",
                    f"no actuator drives it alone ({tendon}, a coupling)",
                )
        return JointInspection(self.joint_name(j), kind, (lo, hi), aname, akind.value,
                               limit, source, problem)  # fmt: skip

    def tendon_actuators(self, j: int) -> str:
        """``"actuator 'A' drives it through tendon 'T'"`` for the tendon actuators whose
        fixed tendon includes joint ``j``."""
        m = self.m
        parts = []
        for a in range(m.nu):
            if int(m.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_TENDON):
                continue
            t = int(m.actuator_trnid[a, 0])
            adr, num = int(m.tendon_adr[t]), int(m.tendon_num[t])
            if any(int(m.wrap_type[w]) == int(mujoco.mjtWrap.mjWRAP_JOINT)
                   and int(m.wrap_objid[w]) == j for w in range(adr, adr + num)):  # fmt: skip
                aname = _name(m, _OBJ.mjOBJ_ACTUATOR, a) or f"<actuator {a}>"
                tname = _name(m, _OBJ.mjOBJ_TENDON, t) or f"<tendon {t}>"
                parts.append(f"actuator '{aname}' drives it through tendon '{tname}'")
        return "; ".join(parts)

    def torque_blockers(self, rows: Sequence[JointInspection]) -> list[str]:
        """One line per kind of missing torque limit, naming the joints."""
        groups: dict[str, list[str]] = {}
        for row in rows:
            if row.problem:
                # "no torque limit for joint 'X': WHY; pass ..." -> grouped by WHY.
                why = row.problem.split(": ", 1)[-1].split("; pass")[0]
                if row.actuator:
                    why = why.replace(f"'{row.actuator}' ", "")
                groups.setdefault(why, []).append(row.name)
        out = []
        plural = (("its actuator", "each one's actuator"), ("the joint has", "the joints have"),
                  ("drives it", "drives them"))  # fmt: skip
        for why, names in groups.items():
            which = f"joint '{names[0]}'"
            if len(names) > 1:
                which = f"{len(names)} joints ({_listing(names, 6)})"
                for one, many in plural:
                    why = why.replace(one, many)
            out.append(f"no torque limit for {which}: {why}; pass --torque-limit N_M")
        return out

    def couplings(self, chain_joints: set[int]) -> tuple[CouplingInspection, ...]:
        m = self.m
        out = []
        joint_wrap = int(mujoco.mjtWrap.mjWRAP_JOINT)
        for t in range(m.ntendon):
            adr, num = int(m.tendon_adr[t]), int(m.tendon_num[t])
            wraps = range(adr, adr + num)
            if not num or any(int(m.wrap_type[w]) != joint_wrap for w in wraps):
                continue  # a spatial tendon: not a joint coupling
            joints = tuple((self.joint_name(int(m.wrap_objid[w])), float(m.wrap_prm[w]))
                           for w in wraps)  # fmt: skip
            effect = []
            drivers = [_name(m, _OBJ.mjOBJ_ACTUATOR, a) or f"<actuator {a}>" for a in range(m.nu)
                       if int(m.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_TENDON)
                       and int(m.actuator_trnid[a, 0]) == t]  # fmt: skip
            if drivers:
                effect.append("driven by actuator " + ", ".join(f"'{d}'" for d in drivers))
            if m.tendon_limited[t]:
                effect.append("limited")
            if float(m.tendon_stiffness[t]) or float(m.tendon_damping[t]):
                effect.append("spring or damper")
            on = any(int(m.wrap_objid[w]) in chain_joints for w in wraps)
            name = _name(m, _OBJ.mjOBJ_TENDON, t) or f"<tendon {t}>"
            out.append(CouplingInspection("fixed tendon", name, joints, ", ".join(effect), on))
        for e in range(m.neq):
            if int(m.eq_type[e]) != int(mujoco.mjtEq.mjEQ_JOINT):
                continue
            j1, j2 = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
            joints = ((self.joint_name(j1), 1.0),) + (
                ((self.joint_name(j2), float(m.eq_data[e, 1])),) if j2 >= 0 else ()
            )
            on = j1 in chain_joints or j2 in chain_joints
            name = _name(m, _OBJ.mjOBJ_EQUALITY, e) or f"<equality {e}>"
            active = "active" if m.eq_active0[e] else ""
            out.append(CouplingInspection("joint equality", name, joints, active, on))
        return tuple(out)

    def actuator(self, a: int) -> ActuatorInspection:
        m = self.m
        trn = int(m.actuator_trntype[a])
        target_id = int(m.actuator_trnid[a, 0])
        if trn in _JOINT_TRANSMISSIONS:
            target = f"joint '{self.joint_name(target_id)}'"
        elif trn == int(mujoco.mjtTrn.mjTRN_TENDON):
            target = f"tendon '{_name(m, _OBJ.mjOBJ_TENDON, target_id) or target_id}'"
        else:
            target = mujoco.mjtTrn(trn).name.removeprefix("mjTRN_").lower()
        gain = int(m.actuator_gaintype[a])
        bias = int(m.actuator_biastype[a])
        fixed = int(mujoco.mjtGain.mjGAIN_FIXED)
        kind = "general"
        if gain == fixed and bias == int(mujoco.mjtBias.mjBIAS_NONE):
            kind = "motor"
        elif (gain == fixed and bias == int(mujoco.mjtBias.mjBIAS_AFFINE)
              and float(m.actuator_biasprm[a, 1]) == -float(m.actuator_gainprm[a, 0])):  # fmt: skip
            kind = "position"
        force = (tuple(float(v) for v in m.actuator_forcerange[a])
                 if m.actuator_forcelimited[a] else None)  # fmt: skip
        ctrl = (tuple(float(v) for v in m.actuator_ctrlrange[a])
                if m.actuator_ctrllimited[a] else None)  # fmt: skip
        return ActuatorInspection(
            _name(m, _OBJ.mjOBJ_ACTUATOR, a) or f"<actuator {a}>", kind, target,
            float(m.actuator_gainprm[a, 0]), force, ctrl,  # type: ignore[arg-type]
        )  # fmt: skip
