"""The model a grasp is synthesized for, and the model file it is written to.

* :func:`open_spec` reads an MJCF file (includes, ``meshdir``) as MuJoCo's ``MjSpec``.
* :func:`replace_object_geom` puts another object in the hand's scene: a different geom
  type and size (``sphere:0.035``) and, optionally, a mass (the second target object of
  issue 12 is the Allegro hand's scene with a sphere of radius 0.035 m and 0.1 kg).
* :func:`grasp_model_xml` returns the model as one MJCF text with a keyframe (``grasp`` by
  default) holding the grasp's ``qpos`` and ``ctrl``, written to full double precision
  (MuJoCo's writer keeps 6 significant digits), and every asset folder (``meshdir``,
  ``texturedir``) made absolute, so the file loads from any folder on this machine.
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
) -> str:
    """The model with keyframe ``key`` = (qpos, ctrl), as one MJCF text.

    Modifies ``spec``: adds (or overwrites) the keyframe and makes the asset folders
    absolute. The keyframe's numbers are written with Python's shortest round-trip
    representation, so the file gives back ``qpos`` and ``ctrl`` bit for bit.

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
    return xml
