"""The one place that builds a contact surface from a MuJoCo geom.

A geom's frame is MuJoCo's (``geom_xmat``, ``geom_xpos``); the surface frame {S} is
placed in it by ``(R_geom_surface, p_geom_surface)``:

* sphere (``size[0]`` = r), ellipsoid (``size[0:3]`` = semi-axes), capsule and cylinder
  (``size[0]`` = r, ``size[1]`` = half length, axis z): {S} is the geom frame;
* box (``size[0:3]`` = half sizes): one face, named ``+x``, ``-x``, ``+y``, ``-y``, ``+z``
  or ``-z``, as a bounded :class:`Plane`. For face ``s e_k`` the plane's axes are
  ``x = e_(k+1)``, ``y = s e_(k+2)`` and ``z = s e_k`` (the outward normal, indices mod 3),
  its origin the face centre ``s size[k] e_k`` and its half extents
  ``(size[k+1], size[k+2])``. Face ``+z`` is the paper's plate: R = I, p = (0, 0, c).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from reorient.errors import ReorientError
from reorient.model.surfaces.charts import Capsule, Cylinder, Ellipsoid, Plane, Sphere, Surface

FloatArray = NDArray[np.float64]

#: The geom types a contact surface can be built from, by MuJoCo's names.
SUPPORTED_GEOM_TYPES = ("sphere", "ellipsoid", "capsule", "cylinder", "box")
#: Box faces, by name: (axis index, sign).
BOX_FACES = {"+x": (0, 1.0), "-x": (0, -1.0), "+y": (1, 1.0), "-y": (1, -1.0),
             "+z": (2, 1.0), "-z": (2, -1.0)}  # fmt: skip


@dataclass(frozen=True)
class GeomSurface:
    """A contact surface built from a geom, and where its frame {S} sits in the geom frame.

    Attributes:
        surface: the surface in {S}.
        R_geom_surface: shape (3, 3), rotation of {S} in the geom frame.
        p_geom_surface: shape (3,), origin of {S} in the geom frame [m].
        geom_id: the geom's id; geom_name: its name ("" when unnamed).
        face: the box face used ("" for other types).
    """

    surface: Surface
    R_geom_surface: FloatArray
    p_geom_surface: FloatArray
    geom_id: int
    geom_name: str
    face: str = ""


def _geom_label(model: mujoco.MjModel, geom_id: int) -> str:
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom_id) or ""
    return f"geom '{name}' (id {geom_id})" if name else f"geom id {geom_id}"


def surface_from_geom(model: mujoco.MjModel, geom_id: int, face: str | None = None) -> GeomSurface:
    """The contact surface of geom ``geom_id`` (type and size from the model).

    Args:
        model: the compiled model.
        geom_id: the geom's id.
        face: for a box, which face: ``+x``, ``-x``, ``+y``, ``-y``, ``+z`` or ``-z``;
            must be omitted for other types.

    Raises:
        ReorientError: no such geom, an unsupported type (mesh, hfield, plane, ...),
            a box without a valid face, or a face for a geom that has none.
    """
    if not 0 <= int(geom_id) < model.ngeom:
        raise ReorientError(f"no geom with id {geom_id} (the model has {model.ngeom} geoms)")
    geom_id = int(geom_id)
    label = _geom_label(model, geom_id)
    gtype = int(model.geom_type[geom_id])
    size = np.array(model.geom_size[geom_id], dtype=np.float64)
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom_id) or ""
    G = mujoco.mjtGeom
    type_name = G(gtype).name.removeprefix("mjGEOM_").lower()
    if gtype not in (G.mjGEOM_SPHERE, G.mjGEOM_ELLIPSOID, G.mjGEOM_CAPSULE,
                     G.mjGEOM_CYLINDER, G.mjGEOM_BOX):  # fmt: skip
        raise ReorientError(
            f"{label} is a {type_name}: not a supported contact surface "
            f"(supported geom types: {', '.join(SUPPORTED_GEOM_TYPES)})"
        )
    if gtype != G.mjGEOM_BOX and face is not None:
        raise ReorientError(f"{label} is a {type_name}: a face applies only to a box")
    surface: Surface
    R, p = np.eye(3), np.zeros(3)
    try:
        if gtype == G.mjGEOM_SPHERE:
            surface = Sphere(float(size[0]))
        elif gtype == G.mjGEOM_ELLIPSOID:
            surface = Ellipsoid((float(size[0]), float(size[1]), float(size[2])))
        elif gtype == G.mjGEOM_CAPSULE:
            surface = Capsule(float(size[0]), float(size[1]))
        elif gtype == G.mjGEOM_CYLINDER:
            surface = Cylinder(float(size[0]), float(size[1]))
        else:
            if face not in BOX_FACES:
                raise ReorientError(
                    f"{label} is a box: give its contact face as one of "
                    f"{', '.join(BOX_FACES)} (got {face!r})"
                )
            k, s = BOX_FACES[face]
            k1, k2 = (k + 1) % 3, (k + 2) % 3
            R = np.zeros((3, 3))
            R[k1, 0] = 1.0
            R[k2, 1] = s
            R[k, 2] = s
            p[k] = s * size[k]
            surface = Plane((float(size[k1]), float(size[k2])))
    except ReorientError as exc:
        raise ReorientError(f"{label}: {exc}") from None
    R.flags.writeable = False
    p.flags.writeable = False
    return GeomSurface(surface, R, p, geom_id, name, face or "")
