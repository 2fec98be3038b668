"""The hand model: the one object that owns MuJoCo's ``MjModel`` / ``MjData`` (paper section V).

Frames used throughout:

* ``base``: the palm frame {U} = MuJoCo's world frame; z up, gravity along -z.
* ``object``: the object frame {O}, fixed at the object's centre of mass (the body frame of
  the object's MuJoCo body; the model must put its inertial frame there).
* ``contact_geom``: the frame of finger i's contact geom, MuJoCo's geom frame (for the
  paper's hand, its plate ``f{i}_plate``: x along the link (the long side), y across it (the
  width), z the plate normal; the face that touches the object is the +z face, at
  ``contact_box_half_size[2]`` along z).

The vector ``q`` of the nq hand joint angles [rad] is ordered as :attr:`HandModel.joint_names`
(finger by finger, palm to tip; the paper's hand: ``f0_j1, f0_j2, f0_j3, f1_j1, ...``)
everywhere: in ``set_state``, in the columns of every Jacobian, and in the rows/columns of
the mass matrix.

:class:`HandModel` runs only the engine calls needed to bring derived quantities up to date:
``set_state`` runs ``mj_kinematics`` + ``mj_comPos`` (poses and Jacobians), ``update_dynamics``
adds the mass matrix and bias forces. Nobody else calls ``mj_*`` on the model's data.

It is the one owner of "the hand in a configuration": it sets the state
(:meth:`~HandModel.set_state`, :meth:`~HandModel.set_configuration`) and answers, for that
state, the poses (:meth:`~HandModel.object_pose`, :meth:`~HandModel.contact_geom_pose`), the
contact surfaces and where they are (:meth:`~HandModel.object_surface`,
:meth:`~HandModel.contact_surface`, :meth:`~HandModel.finger_surface_pose`,
:meth:`~HandModel.point_in_contact_surface`), the contacts of a grasp
(:meth:`~HandModel.contact_points`) and the Jacobians (:meth:`~HandModel.point_jacobian`,
:meth:`~HandModel.finger_kinematics`). The layers above read them from here and never from
each other's copies: :mod:`reorient.model.contact_kinematics` (eqs. (3)-(6)) and
:mod:`reorient.model.configuration` (C = (R, x, theta, eta)) call this module, it calls
neither; CONNECT's compiled kernels read the same ``MjData`` through :meth:`~HandModel.native`.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any, Protocol

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from reorient.errors import ModelError, ReorientError
from reorient.model import geom_bounds
from reorient.model.hand_description import HandDescription, geom_label
from reorient.model.model_io import ModelSource, compile_model, load_mjcf
from reorient.model.mujoco_native import NativeHand
from reorient.model.renamed import renamed_function, renamed_property
from reorient.model.surfaces import GeomSurface, surface_from_geom
from reorient.so3 import quat_to_matrix

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Gain of the joint-limit avoiding null-space motion of a redundant hand by default
#: (:meth:`HandModel.set_nullspace_gain`,
#: :func:`reorient.model.contact_kinematics.nullspace_motion`):
#: 1, which found 19 of 32 45 deg goals on the Allegro hand against 15 for the paper's
#: pseudo-inverse solution (gain 0), with larger joint margins (README, "Your own hand"). A
#: hand without a null space (the paper's: 9 joints, 9 rolling constraints) is unaffected.
DEFAULT_NULLSPACE_GAIN = 1.0

#: Bound passed to ``mj_geomDistance`` by :meth:`HandModel.contact_object_distance` [m]: farther
#: distances are reported as this value.
CONTACT_OBJECT_DISTMAX = 1.0
#: Deprecated: the 0.1 name of :data:`CONTACT_OBJECT_DISTMAX`; goes in the next release.
PLATE_OBJECT_DISTMAX = CONTACT_OBJECT_DISTMAX

_OBJ = mujoco.mjtObj


def _names(model: mujoco.MjModel, objtype: mujoco.mjtObj, count: int) -> list[str]:
    return [mujoco.mj_id2name(model, objtype, j) or f"<unnamed {j}>" for j in range(count)]


class HandPose(Protocol):
    """What :meth:`HandModel.set_configuration` reads: the joint angles and the object's pose
    (a :class:`~reorient.model.configuration.Configuration`, an :class:`InitialGrasp`)."""

    @property
    def q(self) -> FloatArray:
        """Shape (n_joints,), joint angles [rad]."""

    @property
    def R_base_object(self) -> FloatArray:
        """Shape (3, 3), the object's orientation."""

    @property
    def p_base_object(self) -> FloatArray:
        """Shape (3,), the object's centre in the base frame [m]."""


class HandModel:
    """A hand and its object, on one ``MjModel``/``MjData`` pair, as its
    :class:`~reorient.model.hand_description.HandDescription` reads the model's names.

    Build it with :meth:`default` (the paper's hand), :meth:`from_xml_path` or
    :meth:`from_xml_string`. Below, n = number of fingers (one contact geom each) and
    nq = number of hand joints (the paper's hand: 3 and 9; the Allegro hand: 4 and 16).

    Attributes:
        xml: the complete MJCF text the model was compiled from (embed it in plan files).
        model: the compiled ``mujoco.MjModel``.
        data: its ``mujoco.MjData``; state set by :meth:`set_state`.
        n_fingers: n.
        n_joints: nq, the length of ``q``.
        joint_names: shape (nq,), the order of ``q`` (finger by finger, palm to tip).
        finger_joints: per finger, indices into ``q`` of the joints of its chain.
        contact_geom_names: shape (n,), the finger geoms that touch the object (the paper's
            hand: its plates ``f{i}_plate``).
        contact_geom_ids: shape (n,), their MuJoCo geom ids.
        contact_body_ids: shape (n,), MuJoCo ids of the links that carry them.
        object_body_name, object_geom_name: the object's body and geom.
        object_body_id, object_geom_id: their MuJoCo ids.
        object_radius: the object geom's bounding radius [m] (a sphere's radius).
        object_mass: [kg].
        object_inertia: shape (3, 3), about the centre of mass, in the object frame [kg m^2].
        contact_box_half_size: shape (3,), half extents of the box contact geoms in their
            frame [m] (the paper's hand: its plates); zeros without box contacts.
        friction: Coulomb friction coefficient of the finger-object contacts (MuJoCo's
            combination of each pair's sliding friction; the smallest pair's).
        joint_range: shape (nq, 2), [lower, upper] joint limits [rad] (+-inf if unlimited).
        torque_limit: shape (nq,), symmetric actuator torque limits [N m].
        gravity: shape (3,), gravitational acceleration in the base frame [m/s^2].
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        xml: str,
        source: str,
        assets: Mapping[str, bytes] | None = None,
        description: HandDescription | None = None,
    ) -> None:
        """Wrap a compiled model; use the ``from_*`` constructors instead.

        Args:
            model: the compiled model.
            xml: its self-contained MJCF text.
            source: how the model is named in error messages.
            assets: the files ``xml`` names (bare name -> bytes).
            description: what the model's names mean; found from the model if None
                (:meth:`HandDescription.from_model`).

        Raises:
            ModelError: the model lacks what the planner needs, naming what it has.
        """
        self.xml = xml
        self.source = source
        self.assets: dict[str, bytes] = dict(assets or {})
        self.model = model
        self.data = mujoco.MjData(model)
        m = model
        desc = description or HandDescription.from_model(model, source)
        self.description = desc
        self.n_fingers = desc.n_fingers
        self.n_joints = desc.n_joints

        # --- hand joints, in the order of q -------------------------------------------------
        self.joint_names: tuple[str, ...] = desc.joint_names
        joint_ids = [j.joint_id for j in desc.joints]
        self.finger_joints: tuple[IntArray, ...] = tuple(
            np.array(f.joints, dtype=np.intp) for f in desc.fingers
        )
        self._hand_qpos_adr: IntArray = np.array([j.qpos_adr for j in desc.joints], dtype=np.intp)
        self._hand_dof_adr: IntArray = np.array([j.dof_adr for j in desc.joints], dtype=np.intp)
        self._hand_dof_ix = np.ix_(self._hand_dof_adr, self._hand_dof_adr)
        self.joint_range: FloatArray = np.array([j.range for j in desc.joints], dtype=np.float64)
        self.torque_limit: FloatArray = np.array(
            [j.torque_limit for j in desc.joints], dtype=np.float64
        )

        # --- contact geoms (the paper's hand: its plates) -----------------------------------
        self.contact_geom_names: tuple[str, ...] = desc.contact_geoms
        self.contact_geom_ids: IntArray = np.array(
            [f.contact_geom_id for f in desc.fingers], dtype=np.intp
        )
        self.contact_body_ids: IntArray = np.array(
            [f.link_body_id for f in desc.fingers], dtype=np.intp
        )
        try:  # one line naming an unsupported geom type
            for f in desc.fingers:
                box = f.contact_geom_type == "box"
                surface_from_geom(m, f.contact_geom_id, "+z" if box else None)
            surface_from_geom(m, desc.object_geom_id)
        except ReorientError as exc:
            raise ModelError(f"model {source}: contact surface: {exc}") from None
        if desc.object_geom_type not in ("sphere", "ellipsoid"):
            raise ModelError(
                f"model {source}: the object geom '{desc.object_geom}' is a "
                f"{desc.object_geom_type}; CONNECT plans for a sphere or ellipsoid object"
            )
        boxes = [f.contact_geom_id for f in desc.fingers if f.contact_geom_type == "box"]
        #: Half extents of the box contact geoms (the paper's plates); zeros without boxes.
        self.contact_box_half_size: FloatArray = (
            m.geom_size[boxes[0]].astype(np.float64).copy() if boxes else np.zeros(3)
        )
        if boxes and not np.allclose(m.geom_size[boxes], self.contact_box_half_size, atol=1e-12):
            raise ModelError(
                f"model {source}: the box contact geoms differ in size: "
                f"{m.geom_size[boxes].tolist()}"
            )

        # --- object ------------------------------------------------------------------------
        self.object_body_name = desc.object_body
        self.object_geom_name = desc.object_geom
        self.object_body_id = desc.object_body_id
        self.object_geom_id = desc.object_geom_id
        ipos = m.body_ipos[self.object_body_id]
        iquat = m.body_iquat[self.object_body_id]
        if np.linalg.norm(ipos) > 1e-12 or abs(abs(iquat[0]) - 1.0) > 1e-12:
            raise ModelError(
                f"model {source}: body '{desc.object_body}' must have its centre of mass and "
                f"principal axes at its body frame (inertial pos {ipos.tolist()}, "
                f"quat {iquat.tolist()})"
            )
        if np.linalg.norm(m.geom_pos[self.object_geom_id]) > 1e-12:
            raise ModelError(
                f"model {source}: geom '{desc.object_geom}' must be centred on "
                f"'{desc.object_body}'"
            )
        ojid = desc.object_joint_id
        qadr = int(m.jnt_qposadr[ojid])
        dadr = int(m.jnt_dofadr[ojid])
        self._obj_pos = slice(qadr, qadr + 3)
        self._obj_quat = slice(qadr + 3, qadr + 7)
        self._obj_lin = slice(dadr, dadr + 3)
        self._obj_ang = slice(dadr + 3, dadr + 6)
        #: The sphere's radius; for another object geom, its largest semi-axis [m].
        self.object_radius = float(np.max(m.geom_size[self.object_geom_id, :3]))
        if desc.object_geom_type == "sphere":
            self.object_radius = float(m.geom_size[self.object_geom_id, 0])
        self.object_mass = float(m.body_mass[self.object_body_id])
        self.object_inertia: FloatArray = np.diag(m.body_inertia[self.object_body_id]).astype(
            np.float64
        )

        # --- friction: MuJoCo's rule per contact pair (HandDescription) -------------------
        mus = {f.friction for f in desc.fingers}
        if len(mus) != 1:
            raise ModelError(
                f"model {source}: contact friction differs per finger "
                f"({', '.join(f'{f.contact_geom}: {f.friction:g}' for f in desc.fingers)}); "
                "CONNECT uses one coefficient today"
            )
        self.friction = mus.pop()
        self.gravity: FloatArray = m.opt.gravity.astype(np.float64).copy()
        del joint_ids
        #: Gain of the null-space motion of a redundant hand (0: the paper's pseudo-inverse
        #: solution; see reorient.model.contact_kinematics.nullspace_motion).
        self.nullspace_gain = DEFAULT_NULLSPACE_GAIN

        # --- geom pairs checked by unexpected_contacts -----------------------------------
        pairs = self._candidate_pairs()
        self._geom_names: tuple[str, ...] = tuple(geom_label(m, g) for g in range(m.ngeom))
        self.checked_geom_pairs: tuple[tuple[str, str], ...] = tuple(
            (self._geom_names[g1], self._geom_names[g2]) for g1, g2 in pairs
        )
        lut = np.zeros(m.ngeom * m.ngeom, dtype=bool)
        for g1, g2 in pairs:
            lut[g1 * m.ngeom + g2] = lut[g2 * m.ngeom + g1] = True
        self._is_checked_pair = lut
        self._checked_pair_ids = np.array(pairs, dtype=np.int32).reshape(-1, 2)
        # A private copy of the model whose geom margins are the requested detection margin,
        # so that mj_collision reports near contacts without changing self.model.
        self._collision_model = copy.deepcopy(m)
        self._collision_margin = -1.0
        # In that copy the contact geoms and the object do not collide with each other (their
        # contacts are the planned ones, never reported), so mj_collision skips them; every
        # other pair keeps colliding: links collide with everything (bits 1|2|4), the object
        # only with bit 2, the contact geoms only with bit 4.
        cm = self._collision_model
        colliding = (cm.geom_contype != 0) | (cm.geom_conaffinity != 0)
        cm.geom_contype[colliding] = 7
        cm.geom_conaffinity[colliding] = 7
        cm.geom_contype[self.object_geom_id] = cm.geom_conaffinity[self.object_geom_id] = 2
        for g in self.contact_geom_ids:
            cm.geom_contype[g] = cm.geom_conaffinity[g] = 4

        # --- preallocated buffers ----------------------------------------------------------
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))
        self._point = np.zeros(3)
        self._quat = np.zeros(4)
        self._M_full = np.zeros((m.nv, m.nv))
        self._dynamics_current = False
        self._native: NativeHand | None = None
        self._contact_surfaces: dict[tuple[int, str | None], GeomSurface] = {}

        self.set_state(
            self.data.qpos[self._hand_qpos_adr].copy(),
            quat_to_matrix(self.data.qpos[self._obj_quat]),
            self.data.qpos[self._obj_pos].copy(),
        )

    def set_nullspace_gain(self, gain: float) -> None:
        """Use the joint-limit avoiding null-space motion with this gain (0: pseudo-inverse).

        The default is :data:`DEFAULT_NULLSPACE_GAIN`. Only hands with more joints than
        contact constraints have a null space; for the paper's hand (9 joints, 9 rolling
        constraints) the gain changes nothing.

        Raises:
            ReorientError: a negative or non-finite gain.
        """
        if not (np.isfinite(gain) and gain >= 0.0):
            raise ReorientError(f"null-space gain must be >= 0, got {gain!r}")
        self.nullspace_gain = float(gain)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_xml_string(
        cls,
        xml: str,
        source: str = "<string>",
        assets: Mapping[str, bytes] | None = None,
        **options: Any,
    ) -> HandModel:
        """Compile a self-contained MJCF string (its files given in ``assets``).

        Nothing is read from disk: files the XML names must be keys of ``assets``.

        Args:
            xml: MJCF text.
            source: how the model is named in error messages.
            assets: bare file name -> bytes, for the meshes and textures the XML names.
            **options: ``object_body``, ``contacts``, ``torque_limit``, ``keyframe``, passed
                to :meth:`HandDescription.from_model`; ``nullspace_gain`` (see
                :meth:`set_nullspace_gain`).

        Raises:
            ModelError: the XML does not compile or lacks what the planner needs.
        """
        gain = options.pop("nullspace_gain", None)
        src = ModelSource(xml=xml, assets=dict(assets or {}), source=source)
        model = compile_model(src)
        description = HandDescription.from_model(model, source, **options)
        hand = cls(model, xml, source, src.assets, description)
        if gain is not None:
            hand.set_nullspace_gain(float(gain))
        return hand

    @classmethod
    def from_xml_path(cls, path: str | Path, **options: Any) -> HandModel:
        """Read and compile an MJCF file; includes, ``meshdir`` and mesh files resolve.

        The model is kept self-contained (:func:`reorient.model.model_io.load_mjcf`): :attr:`xml`
        and :attr:`assets` alone rebuild it.

        Args:
            path: the MJCF file.
            **options: see :meth:`from_xml_string`.

        Raises:
            ModelError: missing, unreadable or malformed file, or a required part missing.
        """
        src = load_mjcf(path)
        return cls.from_xml_string(src.xml, src.source, src.assets, **options)

    @classmethod
    def from_plan_model(cls, model: Mapping[str, Any], source: str) -> HandModel:
        """Rebuild the model a plan file embeds (its ``model`` section; see plan_file).

        Reads ``xml``, the optional ``assets`` (base64), and the description's options
        ``object_body``, ``contact_geoms``, ``torque_limit`` and ``keyframe``.

        Raises:
            ModelError: the section is malformed or the model does not compile.
        """
        xml = model.get("xml")
        if not isinstance(xml, str):
            raise ModelError(f"{source}: model.xml must be MJCF text")
        assets = ModelSource.assets_from_json(model.get("assets"), source)
        options: dict[str, Any] = {}
        if isinstance(model.get("object_body"), str):
            options["object_body"] = model["object_body"]
        contacts = model.get("contact_geoms")
        if isinstance(contacts, list) and all(isinstance(c, str) for c in contacts):
            options["contacts"] = contacts
        if model.get("torque_limit") is not None:
            options["torque_limit"] = float(model["torque_limit"])
        if isinstance(model.get("keyframe"), str):
            options["keyframe"] = model["keyframe"]
        return cls.from_xml_string(xml, source, assets, **options)

    def plan_model(self) -> dict[str, Any]:
        """The ``model`` section of a plan file: what :meth:`from_plan_model` reads back."""
        desc = self.description
        out: dict[str, Any] = {
            "xml": self.xml,
            "object_body": desc.object_body,
            "object_geom": desc.object_geom,
            "hand_joints": list(desc.joint_names),
            "contact_geoms": list(desc.contact_geoms),
        }
        if self.assets:
            out["assets"] = ModelSource(self.xml, self.assets).assets_to_json()
        if desc.keyframe is not None and desc.keyframe != "init":
            out["keyframe"] = desc.keyframe
        given = {j.torque_limit for j in desc.joints if j.torque_limit_source == "--torque-limit"}
        if given:
            out["torque_limit"] = given.pop()
        return out

    @classmethod
    def default(cls) -> HandModel:
        """The paper's hand and sphere: the packaged ``reorient/assets/hand.xml``."""
        ref = resources.files("reorient").joinpath("assets", "hand.xml")
        xml = ref.read_text(encoding="utf-8")
        return cls.from_xml_string(xml, source="reorient/assets/hand.xml")

    def _candidate_pairs(self) -> list[tuple[int, int]]:
        """Geom pairs MuJoCo's collision filter lets collide, less the finger-object contacts.

        The filter is MuJoCo's: contype/conaffinity, different weld bodies, parent-child pairs
        (unless the parent is the world or the filter is disabled) and ``<exclude>`` pairs.
        """
        m = self.model
        parent_filter = not (m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FILTERPARENT)
        excluded = {int(s) for s in m.exclude_signature}
        contacts = {
            (min(int(g), self.object_geom_id), max(int(g), self.object_geom_id))
            for g in self.contact_geom_ids
        }
        pairs = []
        for g1 in range(m.ngeom):
            for g2 in range(g1 + 1, m.ngeom):
                if not (
                    (m.geom_contype[g1] & m.geom_conaffinity[g2])
                    or (m.geom_contype[g2] & m.geom_conaffinity[g1])
                ):
                    continue
                b1 = int(m.body_weldid[m.geom_bodyid[g1]])
                b2 = int(m.body_weldid[m.geom_bodyid[g2]])
                if b1 == b2:
                    continue
                p1 = int(m.body_weldid[m.body_parentid[b1]])
                p2 = int(m.body_weldid[m.body_parentid[b2]])
                if parent_filter and b1 != 0 and b2 != 0 and (b1 == p2 or b2 == p1):
                    continue
                # <exclude> names bodies (not their weld roots): Menagerie's Allegro excludes
                # its fixed palm against the finger bases it overlaps.
                r1, r2 = int(m.geom_bodyid[g1]), int(m.geom_bodyid[g2])
                lo, hi = min(r1, r2), max(r1, r2)
                if (lo << 16) + hi in excluded:
                    continue
                lo, hi = min(b1, b2), max(b1, b2)
                if (lo << 16) + hi in excluded:
                    continue
                if (g1, g2) in contacts:
                    continue
                pairs.append((g1, g2))
        return pairs

    # ------------------------------------------------------------------ state
    def set_state(
        self,
        q: ArrayLike,
        R_base_object: ArrayLike,
        p_base_object: ArrayLike,
        qd: ArrayLike | None = None,
        V_object: ArrayLike | None = None,
    ) -> None:
        """Write the system's configuration and velocity, then update poses and Jacobians.

        Runs ``mj_kinematics`` + ``mj_comPos`` only; call :meth:`update_dynamics` (or just read
        :meth:`hand_mass_matrix` / :meth:`hand_bias_forces`, which do it when stale) for
        dynamics.

        Velocity convention: ``V_object = (v, omega)``, both in the base frame, ``v`` the
        velocity of the object's centre (= the object frame's origin). MuJoCo's free joint
        stores ``qvel = (v of the body origin in the world frame, omega in the body frame)``,
        so the angular part is written as ``R_base_object^T omega``.

        Args:
            q: shape (n_joints,), hand joint angles [rad], in the order of :attr:`joint_names`.
            R_base_object: shape (3, 3), object orientation (object -> base coordinates).
            p_base_object: shape (3,), object centre in the base frame [m].
            qd: shape (n_joints,), joint velocities [rad/s]; zero if None.
            V_object: shape (6,), ``(v_base, omega_base)`` [m/s, rad/s]; zero if None.

        ``R_base_object`` is not validated here (this runs ~10^5 times per plan; the
        validating :func:`reorient.so3.matrix_to_quat` would cost 25 us of it): the quaternion
        comes from MuJoCo's ``mju_mat2Quat``, which agrees with it for rotation matrices.
        Validate rotations where they are made (:func:`reorient.so3.validate_rotation`).
        """
        d = self.data
        R = np.asarray(R_base_object, dtype=np.float64)
        qpos = d.qpos
        qpos[self._hand_qpos_adr] = q
        qpos[self._obj_pos] = p_base_object
        mujoco.mju_mat2Quat(self._quat, R.ravel())
        qpos[self._obj_quat] = self._quat
        qvel = d.qvel
        if qd is None:
            qvel[self._hand_dof_adr] = 0.0
        else:
            qvel[self._hand_dof_adr] = qd
        if V_object is None:
            qvel[self._obj_lin] = 0.0
            qvel[self._obj_ang] = 0.0
        else:
            V = np.asarray(V_object, dtype=np.float64)
            qvel[self._obj_lin] = V[:3]
            qvel[self._obj_ang] = R.T @ V[3:]
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        self._dynamics_current = False

    def set_configuration(
        self, pose: HandPose, qd: ArrayLike | None = None, V_object: ArrayLike | None = None
    ) -> None:
        """:meth:`set_state` at a configuration's (or a grasp's) ``q`` and object pose.

        Args:
            pose: a :class:`~reorient.model.configuration.Configuration`, an
                :class:`InitialGrasp` or anything with ``q``, ``R_base_object`` and
                ``p_base_object``.
            qd, V_object: as for :meth:`set_state`; zero if None.
        """
        self.set_state(pose.q, pose.R_base_object, pose.p_base_object, qd, V_object)

    def joint_positions(self) -> FloatArray:
        """Current hand joint angles, shape (n_joints,) [rad] (a copy)."""
        return self.data.qpos[self._hand_qpos_adr]

    def joint_velocities(self) -> FloatArray:
        """Current hand joint velocities, shape (n_joints,) [rad/s] (a copy)."""
        return self.data.qvel[self._hand_dof_adr]

    # ------------------------------------------------------------------ kinematics
    def contact_geom_pose(self, i: int) -> tuple[FloatArray, FloatArray]:
        """Pose of finger i's contact geom frame (the paper's hand: its plate's frame).

        Returns:
            ``(R_base_contact_geom, p_base_contact_geom)``: shape (3, 3) and (3,) [m], copies.
        """
        g = self.contact_geom_ids[i]
        return self.data.geom_xmat[g].reshape(3, 3).copy(), self.data.geom_xpos[g].copy()

    def object_pose(self) -> tuple[FloatArray, FloatArray]:
        """Pose of the object frame: ``(R_base_object (3, 3), p_base_object (3,) [m])``."""
        b = self.object_body_id
        return self.data.xmat[b].reshape(3, 3).copy(), self.data.xpos[b].copy()

    def point_jacobian(self, i: int, point_in_base: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Jacobians of a point fixed to finger i's contact link, from ``mj_jac``.

        Args:
            i: finger index 0..n_fingers-1.
            point_in_base: shape (3,), the point's current position in the base frame [m].

        Returns:
            ``(jacp, jacr)``, each shape (3, n_joints): the point's linear velocity [m/s] and the
            link's angular velocity [rad/s], both in the base frame, per unit joint velocity;
            columns in the order of :attr:`joint_names` (other fingers' columns are zero).
        """
        self._point[:] = point_in_base
        body = int(self.contact_body_ids[i])
        mujoco.mj_jac(self.model, self.data, self._jacp, self._jacr, self._point, body)
        return self._jacp[:, self._hand_dof_adr], self._jacr[:, self._hand_dof_adr]

    @property
    def hand_dof_indices(self) -> NDArray[np.int64]:
        """Indices of the hand's dofs among MuJoCo's nv velocity coordinates (order of q)."""
        return self._hand_dof_adr  # type: ignore[no-any-return]

    def finger_kinematics(
        self, jacobians: bool = True
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """What CONNECT's kernels read of the current state, without copies.

        Returns ``(geom_xmat (ngeom, 9), geom_xpos (ngeom, 3), xpos (nbody, 3),
        jacp_body (n_fingers, 3, nv), jacr_body (n_fingers, 3, nv))``: MuJoCo's own arrays
        (index them with :attr:`contact_geom_ids` / :attr:`contact_body_ids`) and ``mj_jacBody``
        of each finger's contact body at its origin, in buffers the next call overwrites
        (not updated when ``jacobians`` is False).
        """
        if not hasattr(self, "_pk_jp"):
            n, nv = self.n_fingers, self.model.nv
            self._pk_jp = np.zeros((n, 3, nv))
            self._pk_jr = np.zeros((n, 3, nv))
            self._pk_bodies = [int(b) for b in self.contact_body_ids]
        d = self.data
        if jacobians:
            for i, body in enumerate(self._pk_bodies):
                mujoco.mj_jacBody(self.model, d, self._pk_jp[i], self._pk_jr[i], body)
        return d.geom_xmat, d.geom_xpos, d.xpos, self._pk_jp, self._pk_jr

    # ------------------------------------------------------------------ contact surfaces
    def contact_surface(self, i: int, face: str | None = None) -> GeomSurface:
        """Finger i's contact surface and the placement of its frame {S_F} in the geom frame.

        Built once per (finger, face) by :func:`reorient.model.surfaces.surface_from_geom`.

        Args:
            i: finger index 0..n_fingers-1.
            face: for a box contact geom, which face (``"+z"``: the paper's plates; see
                :meth:`contact_face_towards`); None for every other geom type.
        """
        key = (int(i), face)
        surface = self._contact_surfaces.get(key)
        if surface is None:
            surface = surface_from_geom(self.model, int(self.contact_geom_ids[i]), face)
            self._contact_surfaces[key] = surface
        return surface

    def contact_face_towards(self, i: int, target_in_base: ArrayLike) -> str | None:
        """The face of finger i's box contact geom whose outward normal points most towards a
        point, in the current state (``"+z"``, ``"-x"``, ...); None for a geom that is no box.

        Args:
            i: finger index 0..n_fingers-1.
            target_in_base: shape (3,), the point [m] (the object's centre).
        """
        if self.description.fingers[i].contact_geom_type != "box":
            return None
        R_base_contact_geom, p_base_contact_geom = self.contact_geom_pose(i)
        direction = R_base_contact_geom.T @ (np.asarray(target_in_base) - p_base_contact_geom)
        k = int(np.argmax(np.abs(direction)))
        return ("+" if direction[k] >= 0.0 else "-") + "xyz"[k]

    def object_surface(self) -> tuple[GeomSurface, FloatArray, FloatArray]:
        """The object's surface and the placement of its frame {S_O} in the object frame.

        Returns:
            ``(surface, R_object_surface (3, 3), p_object_surface (3,) [m])``: the geom's
            surface (:func:`reorient.model.surfaces.surface_from_geom`) and where {S_O} sits
            in {O} (the geom's placement in its body, then {S_O}'s in the geom); new arrays.
        """
        m = self.model
        g = self.object_geom_id
        obj = surface_from_geom(m, g)
        R_body_geom = quat_to_matrix(m.geom_quat[g])
        p_body_geom = np.array(m.geom_pos[g], dtype=np.float64)
        return obj, R_body_geom @ obj.R_geom_surface, p_body_geom + R_body_geom @ obj.p_geom_surface

    def finger_surface_pose(
        self, i: int, R_contact_geom_surface: FloatArray, p_contact_geom_surface: FloatArray
    ) -> tuple[FloatArray, FloatArray]:
        """Where finger i's surface frame {S_F} is in the current state.

        Args:
            i: finger index 0..n_fingers-1.
            R_contact_geom_surface, p_contact_geom_surface: shape (3, 3) and (3,) [m], the
                placement of {S_F} in the contact geom's frame (a
                :class:`~reorient.model.contact_kinematics.ContactPair`'s).

        Returns:
            ``(R_base_SF (3, 3), p_base_SF (3,) [m])``.
        """
        R_base_contact_geom, p_base_contact_geom = self.contact_geom_pose(i)
        R_base_SF = R_base_contact_geom @ R_contact_geom_surface
        p_base_SF = p_base_contact_geom + R_base_contact_geom @ p_contact_geom_surface
        return R_base_SF, p_base_SF

    def point_in_contact_surface(
        self, i: int, surface: GeomSurface, point_in_base: ArrayLike
    ) -> FloatArray:
        """A point's coordinates in the frame {S_F} of finger i's surface, current state.

        Args:
            i: finger index 0..n_fingers-1.
            surface: finger i's surface (:meth:`contact_surface`).
            point_in_base: shape (3,), the point in the base frame [m].

        Returns:
            Shape (3,), the point in {S_F} [m].
        """
        R_base_contact_geom, p_base_contact_geom = self.contact_geom_pose(i)
        p = np.asarray(point_in_base, dtype=np.float64)
        in_geom = R_base_contact_geom.T @ (p - p_base_contact_geom)
        return surface.R_geom_surface.T @ (in_geom - surface.p_geom_surface)  # type: ignore[no-any-return]

    def finger_surface_at(self, i: int, point_in_base: ArrayLike) -> tuple[float, FloatArray]:
        """How far a point is off finger i's curved contact surface, and that surface's normal.

        For a curved contact geom (sphere, capsule, ellipsoid, cylinder) in the current state:
        the distance [m] from the point to the nearest point of the surface, and the unit
        outward normal there (base frame), the direction the finger pushes along.
        Box contacts (plates) are checked against their face by the callers.
        """
        geom = self.contact_surface(i)
        local = self.point_in_contact_surface(i, geom, point_in_base)
        u = geom.surface.project(local)
        excess = float(np.linalg.norm(local - geom.surface.point(u)))
        R_base_contact_geom = self.contact_geom_pose(i)[0]
        return excess, R_base_contact_geom @ geom.R_geom_surface @ geom.surface.frame(u)[:, 2]

    def native(self) -> NativeHand:
        """The handle compiled code uses to run engine calls on this model's MjModel/MjData.

        See :mod:`reorient.model.mujoco_native`. The views stay valid for the model's lifetime;
        compiled code that writes qpos leaves the state as :meth:`set_state` would (without
        velocities). Taking the handle marks the dynamics stale, since the caller is about
        to change the state behind this object's back.
        """
        self._dynamics_current = False
        if self._native is None:
            m, d = self.model, self.data
            joint_ids = np.array([j.joint_id for j in self.description.joints], dtype=np.int64)
            self._native = NativeHand(
                model=np.uint64(m._address),
                data=np.uint64(d._address),
                qpos=d.qpos,
                qvel=d.qvel,
                qacc=d.qacc,
                geom_xmat=d.geom_xmat,
                geom_xpos=d.geom_xpos,
                xpos=d.xpos,
                hand_qpos=self._hand_qpos_adr.astype(np.int64),
                hand_dofs=self._hand_dof_adr.astype(np.int64),
                object_qpos=int(self._obj_pos.start),
                object_dof=int(self._obj_lin.start),
                armature=m.dof_armature[self._hand_dof_adr].astype(np.float64),
                geom_rbound=m.geom_rbound.astype(np.float64),
                checked_pairs=self._checked_pair_ids,
                quat=np.zeros(4),
                rne=np.zeros(m.nv),
                geom_swept=geom_bounds.swept_spheres(m),
                geom_levers=geom_bounds.motion_levers(m, joint_ids, self.object_body_id),
                xanchor=d.xanchor,
                xaxis=d.xaxis,
                hand_joint_ids=joint_ids,
                hand_joint_hinge=(m.jnt_type[joint_ids] == mujoco.mjtJoint.mjJNT_HINGE).astype(
                    np.float64
                ),
            )
        return self._native

    # ------------------------------------------------------------------ dynamics
    def passive_torques(self, q: ArrayLike, qd: ArrayLike) -> FloatArray | None:
        """Torques the actuators add to cancel the joints' own damping and springs.

        MuJoCo's passive force is ``-b qd - k (q - q_spring)`` (``dof_damping``,
        ``jnt_stiffness``, ``qpos_spring``); an actuator that follows a planned motion must
        supply its negative on top of ``M qdd + c`` (as ``mj_inverse`` counts it).

        Args:
            q, qd: shape (..., n_joints), joint angles [rad] and velocities [rad/s].

        Returns:
            Shape (..., n_joints) [N m], or None when the hand has neither damping nor springs
            (the paper's hand).
        """
        m = self.model
        damping = m.dof_damping[self._hand_dof_adr]
        jids = [j.joint_id for j in self.description.joints]
        stiffness = m.jnt_stiffness[jids]
        if not (np.any(damping) or np.any(stiffness)):
            return None
        spring = m.qpos_spring[self._hand_qpos_adr]
        return damping * np.asarray(qd) + stiffness * (np.asarray(q) - spring)  # type: ignore[no-any-return]

    def update_dynamics(self) -> None:
        """Bring the mass matrix and bias forces up to date for the current qpos/qvel.

        Runs ``mj_makeM`` (composite rigid body inertia), ``mj_comVel`` and ``mj_rne`` without
        the acceleration term (the same bias force as ``mj_fwdVelocity``, no passive forces).
        """
        m, d = self.model, self.data
        mujoco.mj_makeM(m, d)
        mujoco.mj_comVel(m, d)
        mujoco.mj_rne(m, d, 0, d.qfrc_bias)
        self._dynamics_current = True

    def hand_mass_matrix(self) -> FloatArray:
        """Joint-space inertia of the hand, shape (n_joints, n_joints) [kg m^2], order of
        ``joint_names``.

        Calls :meth:`update_dynamics` first if the state changed since it last ran.
        """
        if not self._dynamics_current:
            self.update_dynamics()
        mujoco.mj_fullM(self.model, self.data, self._M_full)
        return self._M_full[self._hand_dof_ix]

    def hand_bias_forces(self) -> FloatArray:
        """Coriolis, centrifugal and gravity torques ``c(q, qd)`` of the hand [N m], shape
        (n_joints,).

        ``M qdd + c = tau + J^T f_ext``; at ``qd = 0`` this is the gravity torque. Calls
        :meth:`update_dynamics` first if the state changed since it last ran.
        """
        if not self._dynamics_current:
            self.update_dynamics()
        return self.data.qfrc_bias[self._hand_dof_adr]

    # ------------------------------------------------------------------ collisions
    def unexpected_contacts(self, margin: float = 0.0) -> list[tuple[str, str, float]]:
        """Every contact or near contact other than the finger-object contacts.

        Runs MuJoCo's collision detection (``mj_collision``, on a private copy of the model
        whose geom margins equal ``margin``) for the current state and keeps the pairs listed
        in :attr:`checked_geom_pairs`: links, contact geoms and the object (geoms that do not
        collide, like the paper's palm disc, are drawn only). Overwrites ``data.contact``.
        Costs about 5 us when nothing is near.

        Args:
            margin: report pairs closer than this [m]; 0 reports touching or penetrating pairs.

        Returns:
            ``(geom1 name, geom2 name, signed distance [m])``, one per geom pair (its smallest
            distance), for every pair with distance <= margin (negative = penetration); empty
            when the state is clear.
        """
        detect = max(float(margin), 0.0)
        if detect != self._collision_margin:
            self._collision_model.geom_margin[:] = detect
            self._collision_margin = detect
        d = self.data
        mujoco.mj_collision(self._collision_model, d)
        if d.ncon == 0:
            return []
        geom = d.contact.geom
        hits = np.flatnonzero(self._is_checked_pair[geom[:, 0] * self.model.ngeom + geom[:, 1]])
        if hits.size == 0:
            return []
        dist = d.contact.dist
        closest: dict[tuple[int, int], float] = {}
        for k in hits:
            g1, g2 = sorted((int(geom[k, 0]), int(geom[k, 1])))
            value = float(dist[k])
            if value <= margin and value < closest.get((g1, g2), np.inf):
                closest[(g1, g2)] = value
        return [
            (self._geom_names[g1], self._geom_names[g2], value)
            for (g1, g2), value in sorted(closest.items())
        ]

    def contact_object_distance(self, i: int) -> float:
        """Signed distance between finger i's contact geom and the object, ``mj_geomDistance`` [m].

        Negative means penetration; distances beyond :data:`CONTACT_OBJECT_DISTMAX` are clipped.
        """
        return float(
            mujoco.mj_geomDistance(
                self.model,
                self.data,
                int(self.contact_geom_ids[i]),
                self.object_geom_id,
                CONTACT_OBJECT_DISTMAX,
                None,
            )
        )

    def inverse_dynamics(
        self,
        q: ArrayLike,
        qd: ArrayLike,
        qdd: ArrayLike,
        points_in_base: ArrayLike,
        forces_on_object: ArrayLike,
    ) -> FloatArray:
        """Joint torques from MuJoCo's inverse dynamics (``mj_inverse``), a second path to eq. (12).

        Each finger i feels the reaction ``-f_i`` of the force ``f_i`` it applies ON the object
        at ``points_in_base[i]``; it is applied as an external wrench on its contact body
        (``mj_applyFT``: force and moment about the body's centre of mass). Runs on a
        private MjData, so the main state is untouched.

        Args:
            q, qd, qdd: shape (n_joints,), hand joint angles [rad], velocities [rad/s],
                accelerations [rad/s^2].
            points_in_base: shape (n_fingers, 3), contact points [m].
            forces_on_object: shape (n_fingers, 3), forces of the fingers on the object [N].

        Returns:
            Shape (n_joints,), the actuator torques [N m] that produce ``qdd``.
        """
        if not hasattr(self, "_inverse_model"):
            # A private copy without constraints: the contacts are represented by the given
            # forces, not by MuJoCo's soft contact model; joint limits are checked elsewhere.
            self._inverse_model = copy.deepcopy(self.model)
            self._inverse_model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
            self._inverse_data = mujoco.MjData(self._inverse_model)
        m, d = self._inverse_model, self._inverse_data
        d.qpos[:] = m.qpos0
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        d.qpos[self._hand_qpos_adr] = q
        d.qvel[self._hand_dof_adr] = qd
        d.qacc[self._hand_dof_adr] = qdd
        mujoco.mj_inverse(m, d)
        # qfrc_inverse is the total generalized force needed; the fingers' reactions supply
        # J^T (-f_i) of it (mapped by mj_applyFT), the actuators the rest.
        external = np.zeros(m.nv)
        points = np.asarray(points_in_base, dtype=np.float64)
        forces = np.asarray(forces_on_object, dtype=np.float64)
        for i in range(self.n_fingers):
            mujoco.mj_applyFT(
                m, d, -forces[i], np.zeros(3), points[i], int(self.contact_body_ids[i]), external
            )
        return (d.qfrc_inverse - external)[self._hand_dof_adr].copy()

    # ------------------------------------------------------------------ initial grasp
    def _curved_contact(self, i: int) -> tuple[FloatArray, FloatArray]:
        """Contact i of a curved contact geom in the current state, from ``mj_geomDistance``.

        Returns the object's nearest point (base frame) [m] and the unit normal from the
        finger into the object there (the finger surface's outward normal at its nearest
        point).
        """
        g = int(self.contact_geom_ids[i])
        fromto = np.zeros(6)
        mujoco.mj_geomDistance(self.model, self.data, g, self.object_geom_id, 1.0, fromto)
        geom = self.contact_surface(i)
        local = self.point_in_contact_surface(i, geom, fromto[0:3])
        u = geom.surface.project(local)
        R_base_contact_geom = self.contact_geom_pose(i)[0]
        normal = R_base_contact_geom @ geom.R_geom_surface @ geom.surface.frame(u)[:, 2]
        return fromto[3:6].copy(), normal

    def contact_points(self) -> tuple[FloatArray, FloatArray]:
        """Every finger's contact with the object in the current state.

        A box (the paper's plate): the foot of the perpendicular from the object's centre onto
        its face plane, normal the face's; a curved geom: the object's nearest point from
        ``mj_geomDistance``, normal the finger surface's outward normal there.

        Returns:
            ``(points, normals)``, each shape (n_fingers, 3), base frame [m] / unit.
        """
        n = self.n_fingers
        points, normals = np.empty((n, 3)), np.empty((n, 3))
        box = int(mujoco.mjtGeom.mjGEOM_BOX)
        for i in range(n):
            if int(self.model.geom_type[self.contact_geom_ids[i]]) != box:
                points[i], normals[i] = self._curved_contact(i)
            else:
                points[i] = contact_point_on_face(self, i)
                normals[i] = self.contact_geom_pose(i)[0][:, 2]
        return points, normals

    def initial_grasp(self) -> InitialGrasp:
        """The initial grasp C_init: keyframe ``init`` if the model has one, else qpos0.

        Leaves the model's state at that grasp (zero velocities). Contact points are those of
        :meth:`contact_points` (for the paper's plates: the feet of the perpendiculars from the
        sphere's centre onto each face plane).
        """
        m = self.model
        key = self.description.keyframe
        qpos = m.key_qpos[int(mujoco.mj_name2id(m, _OBJ.mjOBJ_KEY, key))] if key else m.qpos0
        q = qpos[self._hand_qpos_adr].astype(np.float64)
        R_base_object = quat_to_matrix(qpos[self._obj_quat])
        p_base_object = qpos[self._obj_pos].astype(np.float64)
        self.set_state(q, R_base_object, p_base_object)
        points_in_base, normals = self.contact_points()
        points_in_geom = np.empty_like(points_in_base)
        for i in range(self.n_fingers):
            R_base_geom, p_base_geom = self.contact_geom_pose(i)
            points_in_geom[i] = R_base_geom.T @ (points_in_base[i] - p_base_geom)
        points_in_object = (points_in_base - p_base_object) @ R_base_object
        return InitialGrasp(
            R_base_object=R_base_object,
            p_base_object=p_base_object,
            q=q,
            contact_points_in_base=points_in_base,
            contact_points_in_contact_geom=points_in_geom,
            contact_points_in_object=points_in_object,
            contact_normals_in_base=normals,
        )

    # The 0.1 names ("plate" for any contact geom; reorient.model.renamed), for one release.
    plate_geom_names = renamed_property("HandModel", "plate_geom_names", "contact_geom_names")
    plate_geom_ids = renamed_property("HandModel", "plate_geom_ids", "contact_geom_ids")
    plate_body_ids = renamed_property("HandModel", "plate_body_ids", "contact_body_ids")
    plate_half_size = renamed_property("HandModel", "plate_half_size", "contact_box_half_size")
    plate_pose = renamed_function("HandModel.plate_pose", contact_geom_pose)
    plate_object_distance = renamed_function(
        "HandModel.plate_object_distance", contact_object_distance
    )


@dataclass(frozen=True)
class InitialGrasp:
    """The initial grasp C_init = (R_init, x_init, theta_init, contact points).

    Row i of each (n_fingers, 3) array belongs to finger i. Arrays are read-only copies.

    Attributes:
        R_base_object: shape (3, 3), object orientation R_init (the identity for the paper's
            task).
        p_base_object: shape (3,), object centre x_init in the base frame [m].
        q: shape (n_joints,), hand joint angles theta_init [rad], order of ``joint_names``.
        contact_points_in_base: shape (n_fingers, 3) [m].
        contact_points_in_contact_geom: shape (n_fingers, 3), in each finger's contact geom
            frame [m] (the paper's plates: (0, 0, 0.005), the centre of the face).
        contact_points_in_object: shape (n_fingers, 3), in the object frame [m].
        contact_normals_in_base: shape (n_fingers, 3), unit normals from each finger into the
            object (a plate's +z axis).
    """

    R_base_object: FloatArray
    p_base_object: FloatArray
    q: FloatArray
    contact_points_in_base: FloatArray
    contact_points_in_contact_geom: FloatArray
    contact_points_in_object: FloatArray
    contact_normals_in_base: FloatArray

    def __post_init__(self) -> None:
        for f in fields(self):
            arr = np.array(getattr(self, f.name), dtype=np.float64)
            arr.setflags(write=False)
            object.__setattr__(self, f.name, arr)

    contact_points_in_plate = renamed_property(
        "InitialGrasp", "contact_points_in_plate", "contact_points_in_contact_geom"
    )


def contact_point_on_face(hand: HandModel, i: int) -> FloatArray:
    """Foot of the perpendicular from the object's centre onto finger i's box face plane.

    The face is the +z face of the box contact geom (the paper's plate). Uses the current
    state of ``hand``. Shape (3,), base frame [m].
    """
    R_base_contact_geom, p_base_contact_geom = hand.contact_geom_pose(i)
    _, centre = hand.object_pose()
    normal = R_base_contact_geom[:, 2]
    face = p_base_contact_geom + hand.contact_box_half_size[2] * normal
    return centre - float(normal @ (centre - face)) * normal


def contact_face_gap(hand: HandModel, i: int) -> float:
    """Signed distance from the sphere's surface to finger i's box face plane, by geometry [m].

    ``(centre - face point) . normal - radius`` for the current state; 0 at tangency.
    """
    R_base_contact_geom, p_base_contact_geom = hand.contact_geom_pose(i)
    _, centre = hand.object_pose()
    normal = R_base_contact_geom[:, 2]
    face = p_base_contact_geom + hand.contact_box_half_size[2] * normal
    return float(normal @ (centre - face)) - hand.object_radius


#: The 0.1 names (reorient.model.renamed), for one release.
contact_point_on_plate = renamed_function("contact_point_on_plate", contact_point_on_face)
plate_face_gap = renamed_function("plate_face_gap", contact_face_gap)


def contact_jacobian(hand: HandModel, points_in_base: ArrayLike) -> FloatArray:
    """Contact-point Jacobian for the current state, shape (3 n_fingers, n_joints).

    Rows 3i..3i+2 are the translational Jacobian of finger i's contact link at its contact
    point (rows: base-frame velocity [m/s]; columns: the hand's joints, nonzero only for the
    joints of finger i's chain). For all-rolling contacts the paper's J_A (eq. 6) is this
    matrix with each block rotated into its contact frame, so it has the same singular
    values (the paper's hand: 9 x 9, block diagonal).

    Args:
        hand: the model, state already set.
        points_in_base: shape (n_fingers, 3), row i the contact point of finger i [m].
    """
    pts = np.asarray(points_in_base, dtype=np.float64)
    J = np.zeros((3 * hand.n_fingers, hand.n_joints))
    for i in range(hand.n_fingers):
        jacp, _ = hand.point_jacobian(i, pts[i])
        J[3 * i : 3 * i + 3] = jacp
    return J


def check_grasp(hand: HandModel, grasp: InitialGrasp, margin: float = 1e-3) -> dict[str, float]:
    """Validity checks of a grasp of box contact geoms (the paper's plates; issue 3, section 1).

    Sets ``hand`` to the grasp's state (zero velocities) and measures:

    * ``gap_mujoco_f{i}``: finger i's contact geom - sphere signed distance by
      ``mj_geomDistance`` [m];
    * ``gap_geometric_f{i}``: the same by geometry (:func:`contact_face_gap`) [m];
    * ``offset_from_centre_f{i}``: distance of the contact point from the box face's centre,
      measured in the face plane [m];
    * ``max_abs_gap_mujoco``, ``max_abs_gap_geometric``, ``max_offset_from_centre``;
    * ``n_unexpected_contacts``: pairs other than the finger-object contacts closer than
      ``margin``;
    * ``min_unexpected_distance``: the smallest such distance [m] (``margin`` if none);
    * ``contact_jacobian_cond``: 2-norm condition number of :func:`contact_jacobian`.

    Args:
        hand: the model.
        grasp: the grasp to check.
        margin: clearance [m] below which another pair counts as an unexpected contact.
    """
    hand.set_configuration(grasp)
    checks: dict[str, float] = {}
    points = np.empty((hand.n_fingers, 3))
    for i in range(hand.n_fingers):
        checks[f"gap_mujoco_f{i}"] = hand.contact_object_distance(i)
        checks[f"gap_geometric_f{i}"] = contact_face_gap(hand, i)
        R_base_contact_geom, p_base_contact_geom = hand.contact_geom_pose(i)
        points[i] = contact_point_on_face(hand, i)
        in_geom = R_base_contact_geom.T @ (points[i] - p_base_contact_geom)
        checks[f"offset_from_centre_f{i}"] = float(np.hypot(in_geom[0], in_geom[1]))
    n = range(hand.n_fingers)
    checks["max_abs_gap_mujoco"] = max(abs(checks[f"gap_mujoco_f{i}"]) for i in n)
    checks["max_abs_gap_geometric"] = max(abs(checks[f"gap_geometric_f{i}"]) for i in n)
    checks["max_offset_from_centre"] = max(checks[f"offset_from_centre_f{i}"] for i in n)
    others = hand.unexpected_contacts(margin)
    checks["n_unexpected_contacts"] = float(len(others))
    checks["min_unexpected_distance"] = min((c[2] for c in others), default=margin)
    checks["contact_jacobian_cond"] = float(np.linalg.cond(contact_jacobian(hand, points)))
    return checks
