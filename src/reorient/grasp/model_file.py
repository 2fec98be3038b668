"""The model a grasp is synthesized for, and the model file it is written to.

* :func:`open_spec` reads an MJCF file (includes, ``meshdir``) as MuJoCo's ``MjSpec``.
* :func:`replace_object_geom` puts another object in the hand's scene: a different geom
  type and size (``sphere:0.035``) and, optionally, a mass (the second target object of
  issue 12 is the Allegro hand's scene with a sphere of radius 0.035 m and 0.1 kg).
* :func:`grasp_model_xml` returns the model as one MJCF text with a keyframe (``grasp`` by
  default) holding the grasp's ``qpos`` and ``ctrl``, written to full double precision
  (MuJoCo's writer keeps 6 significant digits), and every asset folder (``meshdir``,
  ``texturedir``) made absolute, so the file loads from any folder on this machine.
* The file carries what the grasp was made with (:class:`GraspRecord`): the torque limit
  given to ``reorient grasp``, the object body and the contact geoms, as MJCF custom texts::

      <custom>
        <text name="reorient:grasp_torque_limit" data="0.5"/>
        <text name="reorient:grasp_object" data="object"/>
        <text name="reorient:grasp_contacts" data="if_tip mf_tip rf_tip th_tip"/>
      </custom>

  :class:`~reorient.model.hand_description.HandDescription` reads them back (the torque
  limit for joints whose model gives none, unless ``--torque-limit`` is given; the object
  unless ``--object``; the contacts, in the grasp's order, when they all touch the object
  at the initial state), so ``reorient plan``, ``reach`` and ``robustness`` on the grasp file
  need no options repeated. :func:`read_grasp_record` returns the record and
  :func:`torque_limit_note` says, for a summary, which limit was used and where from.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
from numpy.typing import NDArray

from reorient.errors import ModelError, ReorientError
from reorient.model.hand_description import (
    CUSTOM_GRASP_CONTACTS,
    CUSTOM_GRASP_OBJECT,
    CUSTOM_GRASP_TORQUE_LIMIT,
    SOURCE_OPTION,
    HandDescription,
    custom_text,
)
from reorient.model.model_io import load_mjcf, one_line

#: Geom types an object can be replaced by, with the sizes they take.
OBJECT_GEOM_SIZES = {"sphere": ("radius",), "ellipsoid": ("a", "b", "c"),
                     "capsule": ("radius", "half-length")}  # fmt: skip

#: Keyframe name written by default.
DEFAULT_KEY = "grasp"

_KEY_NAME = re.compile(r"^[A-Za-z0-9_.:-]+$")


@dataclass(frozen=True)
class ObjectGeom:
    """A replacement object geom.

    Attributes:
        type: ``"sphere"``, ``"ellipsoid"`` or ``"capsule"``.
        size: MuJoCo's size (radius; semi-axes; radius and half-length) [m].
    """

    type: str
    size: tuple[float, ...]

    @staticmethod
    def parse(text: str) -> ObjectGeom:
        """``TYPE:S1[,S2,S3]``, e.g. ``sphere:0.035`` or ``ellipsoid:0.03,0.04,0.02``.

        Raises:
            ReorientError: unknown type, wrong number of sizes, or a size not > 0.
        """
        kind, _, sizes = text.partition(":")
        kind = kind.strip().lower()
        if kind not in OBJECT_GEOM_SIZES:
            raise ReorientError(
                f"object geom {text!r}: unknown type {kind!r} (types: "
                f"{', '.join(OBJECT_GEOM_SIZES)}; e.g. sphere:0.035)"
            )
        names = OBJECT_GEOM_SIZES[kind]
        try:
            values = tuple(float(v) for v in sizes.split(",")) if sizes.strip() else ()
        except ValueError:
            raise ReorientError(f"object geom {text!r}: sizes must be numbers") from None
        if len(values) != len(names):
            raise ReorientError(
                f"object geom {text!r}: a {kind} takes {len(names)} size(s) "
                f"({', '.join(names)}) [m], got {len(values)}"
            )
        if not all(math.isfinite(v) and v > 0 for v in values):
            raise ReorientError(f"object geom {text!r}: sizes must be > 0 m")
        return ObjectGeom(kind, values)


def open_spec(path: str | os.PathLike[str]) -> mujoco.MjSpec:
    """The model file as an ``MjSpec`` (includes and asset folders resolved by MuJoCo).

    Raises:
        ModelError: the file is missing, unreadable or malformed, or names a missing asset
            (the messages of :func:`reorient.model.model_io.load_mjcf`).
    """
    load_mjcf(path)  # the project's one-line errors for every bad file
    try:
        return mujoco.MjSpec.from_file(str(path))
    except (ValueError, OSError) as exc:  # pragma: no cover - load_mjcf parsed it already
        raise ModelError(f"model file {path}: malformed MJCF: {one_line(str(exc))}") from exc


def compile_spec(spec: mujoco.MjSpec, source: str) -> mujoco.MjModel:
    """Compile, with MuJoCo's message on one line on failure."""
    try:
        return spec.compile()
    except ValueError as exc:
        raise ModelError(f"model {source}: cannot compile: {one_line(str(exc))}") from exc


def replace_object_geom(
    spec: mujoco.MjSpec,
    object_body: str,
    object_geom: int,
    geom: ObjectGeom | None,
    mass: float | None,
) -> None:
    """Change the object's colliding geom (type, size) and/or its mass, in place.

    The body's inertia is then computed by MuJoCo from the geom (an explicit
    ``<inertial>`` is dropped); with ``mass`` the geom gets that mass, otherwise a
    replaced geom keeps its density (an explicit inertial's mass is kept).

    Args:
        spec: the model's spec.
        object_body: the object's body name.
        object_geom: index of the colliding geom among the body's geoms.
        geom: the new type and size, or None to keep them.
        mass: the new mass [kg] (> 0), or None.

    Raises:
        ReorientError: a bad mass.
    """
    if mass is not None and not (math.isfinite(mass) and mass > 0):
        raise ReorientError(f"object mass must be > 0 kg, got {mass!r}")
    body = spec.body(object_body)
    target = body.geoms[object_geom]
    if geom is not None:
        target.type = getattr(mujoco.mjtGeom, f"mjGEOM_{geom.type.upper()}")
        size = np.zeros(3)
        size[: len(geom.size)] = geom.size
        target.size = size
        target.fromto = np.full(6, np.nan)  # a fromto would override the size
    if body.explicitinertial:
        if mass is None:
            mass = float(body.mass)
        body.explicitinertial = False
    if mass is not None:
        for other in body.geoms:
            if other is not target:
                other.mass = 0.0
        target.mass = float(mass)


@dataclass(frozen=True)
class GraspRecord:
    """What a grasp file was made with: its custom texts (see the module docstring).

    Attributes:
        torque_limit: the ``--torque-limit`` ``reorient grasp`` was given [N m] (the limit of
            the joints whose model gives none), None when it was given none.
        object_body: the object's body.
        contacts: the contact geoms, in the grasp's order (names or ``body:NAME#k`` labels).
    """

    torque_limit: float | None
    object_body: str
    contacts: tuple[str, ...]

    @staticmethod
    def of(desc: HandDescription) -> GraspRecord:
        """The record of a grasp synthesized for ``desc`` (its ``--torque-limit``, if any
        joint uses it, its object and its contacts)."""
        given = {j.torque_limit for j in desc.joints if j.torque_limit_source == SOURCE_OPTION}
        return GraspRecord(
            torque_limit=given.pop() if given else None,
            object_body=desc.object_body,
            contacts=desc.contact_geoms,
        )


def record_grasp(spec: mujoco.MjSpec, record: GraspRecord) -> None:
    """Write ``record`` into the spec's custom texts (replacing an earlier grasp's record).

    The torque limit is written with Python's shortest round-trip digits, so the file gives
    back the same float.

    Raises:
        ReorientError: a contact or body name with spaces (the list is space separated).
    """
    texts = {
        CUSTOM_GRASP_OBJECT: record.object_body,
        CUSTOM_GRASP_CONTACTS: " ".join(record.contacts),
    }
    if record.torque_limit is not None:
        texts[CUSTOM_GRASP_TORQUE_LIMIT] = repr(float(record.torque_limit))
    for name in (record.object_body, *record.contacts):
        if not name or any(c.isspace() for c in name):
            raise ReorientError(f"grasp record: name {name!r} is empty or has spaces")
    for text in list(spec.texts):
        if text.name in (CUSTOM_GRASP_OBJECT, CUSTOM_GRASP_CONTACTS, CUSTOM_GRASP_TORQUE_LIMIT):
            spec.delete(text)
    for name, data in texts.items():
        spec.add_text(name=name, data=data)


def read_grasp_record(model: mujoco.MjModel, source: str = "<model>") -> GraspRecord | None:
    """The record a grasp file carries (None when the model has none: not written by
    ``reorient grasp``).

    Raises:
        ModelError: a recorded torque limit that is not a number > 0.
    """
    from reorient.model.hand_description import _Reader  # the one reader of model names

    contacts = custom_text(model, CUSTOM_GRASP_CONTACTS)
    body = custom_text(model, CUSTOM_GRASP_OBJECT)
    limit = _Reader(model, source).recorded_torque_limit()
    if contacts is None and body is None and limit is None:
        return None
    return GraspRecord(limit, body or "", tuple((contacts or "").replace(",", " ").split()))


def torque_limit_note(model: mujoco.MjModel, desc: HandDescription) -> str:
    """The torque limits a description uses and where they come from, for a summary.

    :meth:`HandDescription.torque_limit_line`, plus, when ``--torque-limit`` overrides the
    limit the grasp file records, that fact: e.g. ``"0.5 N m for 16 joints (recorded in the
    grasp file: reorient:grasp_torque_limit)"`` or ``"0.3 N m for 16 joints (--torque-limit);
    overrides the 0.5 N m the grasp file records"``.

    Raises:
        ModelError: a recorded torque limit that is not a number > 0.
    """
    line = desc.torque_limit_line()
    given = {j.torque_limit for j in desc.joints if j.torque_limit_source == SOURCE_OPTION}
    record = read_grasp_record(model, desc.source)
    if given and record is not None and record.torque_limit is not None:
        if given != {record.torque_limit}:
            line += f"; overrides the {record.torque_limit:g} N m the grasp file records"
    return line


def _absolute_asset_folders(spec: mujoco.MjSpec) -> None:
    base = Path(spec.modelfiledir or ".")
    uses_files = any(e.file for group in (spec.meshes, spec.hfields, spec.skins) for e in group)
    if uses_files:
        folder = Path(spec.meshdir)
        spec.meshdir = str((folder if folder.is_absolute() else base / folder).resolve())
    textures = any(t.file or any(t.cubefiles) for t in spec.textures)
    if textures:
        folder = Path(spec.texturedir)
        spec.texturedir = str((folder if folder.is_absolute() else base / folder).resolve())


def _numbers(values: NDArray[np.float64]) -> str:
    return " ".join(repr(float(v)) for v in values)


def grasp_model_xml(
    spec: mujoco.MjSpec,
    qpos: NDArray[np.float64],
    ctrl: NDArray[np.float64],
    key: str = DEFAULT_KEY,
    source: str = "<model>",
    record: GraspRecord | None = None,
) -> str:
    """The model with keyframe ``key`` = (qpos, ctrl), as one MJCF text.

    Modifies ``spec``: adds (or overwrites) the keyframe, writes ``record`` into its custom
    texts (:func:`record_grasp`) and makes the asset folders absolute. The keyframe's numbers
    are written with Python's shortest round-trip representation, so the file gives back
    ``qpos`` and ``ctrl`` bit for bit.

    Raises:
        ReorientError: a keyframe name with spaces or quotes.
        ModelError: the model does not compile, or its text does not round-trip.
    """
    if not _KEY_NAME.match(key):
        raise ReorientError(f"keyframe name {key!r}: use letters, digits and _ . : -")
    existing = [k for k in spec.keys if k.name == key]
    if existing:
        existing[0].qpos = qpos.tolist()
        existing[0].ctrl = ctrl.tolist()
    else:
        spec.add_key(name=key, qpos=qpos.tolist(), ctrl=ctrl.tolist())
    if record is not None:
        record_grasp(spec, record)
    _absolute_asset_folders(spec)
    compile_spec(spec, source)
    xml = str(spec.to_xml())
    pattern = re.compile(r'<key\s+name="' + re.escape(key) + r'"[^>]*/>')
    found = pattern.findall(xml)
    if len(found) != 1:
        raise ModelError(f"model {source}: keyframe '{key}' not found once in the written MJCF")
    exact = f'<key name="{key}" qpos="{_numbers(qpos)}"'
    if ctrl.size:
        exact += f' ctrl="{_numbers(ctrl)}"'
    xml = pattern.sub(lambda _: exact + "/>", xml)
    try:
        check = mujoco.MjModel.from_xml_string(xml)
    except ValueError as exc:
        raise ModelError(
            f"model {source}: written MJCF does not load: {one_line(str(exc))}"
        ) from exc
    k = int(mujoco.mj_name2id(check, mujoco.mjtObj.mjOBJ_KEY, key))
    if not (np.array_equal(check.key_qpos[k], qpos) and np.array_equal(check.key_ctrl[k], ctrl)):
        raise ModelError(f"model {source}: keyframe '{key}' does not round-trip through MJCF")
    if record is not None and read_grasp_record(check) != record:
        raise ModelError(f"model {source}: the grasp record does not round-trip through MJCF")
    return xml
