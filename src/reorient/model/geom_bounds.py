"""Configuration-independent bounds on each geom of a model: its extent and its motion.

Two tables the proven clearance (:mod:`reorient.connect.clearance`) reads at every step, computed
once per model from the kinematic tree alone (``HandModel`` builds them with the model's
native handle):

* :func:`swept_spheres`: every geom lies inside a capsule fixed to it, a segment of
  half-length ``a`` along one of its axes inflated by a radius ``r``: a sphere is a point
  and its radius; a capsule or a cylinder its axis and radius; a box with half-sizes
  ``s_k`` its longest axis and ``sqrt`` of the two other ``s^2``; other geoms their centre
  and MuJoCo's bounding radius ``geom_rbound`` (none when it is 0: planes, height fields).
* :func:`motion_levers`: for each geom and each hand joint on its *chain* (its body's and
  its ancestors' joints, read from the tree, not from a lever's value), a bound ``L_jg`` on
  the distance of the geom's centre from the joint's anchor; :data:`OFF_CHAIN` for a joint
  that does not move it. A joint's *extent* (:func:`joint_extent`) bounds how far it moves
  its body's origin from its place at ``q = qpos0``: a hinge or ball joint with anchor
  offset ``p`` within ``2 |p|``; a slide joint by ``max |q - qpos0|`` over its range and
  ``qpos0`` (MuJoCo moves the body by ``q - qpos0``, ``qpos0`` from the joint's ``ref``);
  an unlimited slide or a free joint has no bound.

The proof that uses them, and why they bound every point's motion, is in
:mod:`reorient.connect.clearance`'s docstring.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: The lever (:func:`motion_levers`) of a joint off a geom's chain, which does not move it. A
#: joint on the chain has a lever >= 0: 0 when its axis passes through the geom's centre.
OFF_CHAIN = -1.0

_GEOM = mujoco.mjtGeom
_JOINT = mujoco.mjtJoint


def swept_spheres(model: mujoco.MjModel) -> FloatArray:
    """Each geom's enclosing capsule, shape (ngeom, 3): (axis, half-length [m], radius [m]).

    ``axis`` is the geom frame's axis (0, 1, 2) the segment lies along, or -1 for a point at
    the geom's centre; the radius is ``inf`` for a geom without a bound (a plane).
    """
    out = np.zeros((model.ngeom, 3))
    for g in range(model.ngeom):
        kind = int(model.geom_type[g])
        size = model.geom_size[g]
        rbound = float(model.geom_rbound[g])
        if kind == _GEOM.mjGEOM_SPHERE:
            out[g] = (-1.0, 0.0, float(size[0]))
        elif kind in (_GEOM.mjGEOM_CAPSULE, _GEOM.mjGEOM_CYLINDER):
            out[g] = (2.0, float(size[1]), float(size[0]))
        elif kind == _GEOM.mjGEOM_BOX:
            k = int(np.argmax(size[:3]))
            others = [float(size[i]) for i in range(3) if i != k]
            out[g] = (float(k), float(size[k]), math.hypot(*others))
        else:
            out[g] = (-1.0, 0.0, rbound if rbound > 0.0 else math.inf)
    return out


def joint_extent(model: mujoco.MjModel, j: int) -> float:
    """How far joint ``j`` can move its body's origin from its place at qpos0 [m] (inf: any).

    A hinge or ball joint: ``2 |jnt_pos|`` (the origin is ``anchor - R jnt_pos`` for any
    rotation ``R``); a slide joint: ``max |q - qpos0|`` over its range (q = qpos0 included, for
    a joint held at its reference), inf when unlimited; a free joint: inf.
    """
    kind = int(model.jnt_type[j])
    if kind in (_JOINT.mjJNT_HINGE, _JOINT.mjJNT_BALL):
        return 2.0 * float(np.linalg.norm(model.jnt_pos[j]))
    if kind == _JOINT.mjJNT_SLIDE and model.jnt_limited[j]:
        qpos0 = float(model.qpos0[model.jnt_qposadr[j]])
        lo, hi = (float(v) for v in model.jnt_range[j])
        return max(abs(lo - qpos0), abs(hi - qpos0))
    return math.inf


def body_joints(model: mujoco.MjModel, body: int) -> range:
    start = int(model.body_jntadr[body])
    return range(start, start + int(model.body_jntnum[body])) if start >= 0 else range(0)


def motion_levers(
    model: mujoco.MjModel, joint_ids: ArrayLike, object_body: int
) -> FloatArray:
    """Configuration-independent motion bounds of each geom, shape (ngeom, nq + 2).

    Column ``k < nq``: for a hand joint ``joint_ids[k]`` on the geom's chain (its body is the
    geom's body or an ancestor of it), the most the geom's *centre* moves per radian
    (hinge: the bound on the centre's distance from the joint's anchor, module docstring; 0
    for a geom centred on its hinge, which still turns the geom) or per metre (slide: 1);
    :data:`OFF_CHAIN` (< 0) for a joint that does not move the geom. Column ``nq``: 1 for a
    geom that moves with the object, else 0; column ``nq + 1``: the bound ``r_g`` [m] on its
    points' distance from the object's origin.
    """
    ids = [int(j) for j in np.asarray(joint_ids).ravel()]
    nq = len(ids)
    out = np.zeros((model.ngeom, nq + 2))
    out[:, :nq] = OFF_CHAIN
    for g in range(model.ngeom):
        rbound = float(model.geom_rbound[g])
        # Walk up the geom's chain, summing what lies between each joint and the centre.
        path = float(np.linalg.norm(model.geom_pos[g]))
        b = int(model.geom_bodyid[g])
        while b > 0:
            for k, j in enumerate(ids):
                if int(model.jnt_bodyid[j]) != b:
                    continue
                if int(model.jnt_type[j]) == _JOINT.mjJNT_SLIDE:
                    out[g, k] = 1.0
                else:
                    others = sum(joint_extent(model, i) for i in body_joints(model, b) if i != j)
                    out[g, k] = path + float(np.linalg.norm(model.jnt_pos[j])) + others
            if b == object_body:
                out[g, nq] = 1.0
                out[g, nq + 1] = path + (rbound if rbound > 0.0 else math.inf)
            path += float(np.linalg.norm(model.body_pos[b])) + sum(
                joint_extent(model, i) for i in body_joints(model, b)
            )
            b = int(model.body_parentid[b])
    return out
