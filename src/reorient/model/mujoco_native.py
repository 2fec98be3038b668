"""MuJoCo's C functions for compiled code: the engine calls of CONNECT's inner loop.

CONNECT evaluates the hand's kinematics tens of thousands of times per plan. Through the
Python bindings one evaluation (write qpos, ``mj_kinematics``, ``mj_comPos``, three
``mj_jacBody``) costs about 6 us, nearly all of it call overhead; the same calls made
from numba-compiled code cost about 1 us. This module declares the few functions of
``libmujoco`` (the library the ``mujoco`` package ships and has already loaded) that
compiled code calls, and the compiled helpers that use them.

Ownership: :class:`reorient.model.hand_model.HandModel` remains the only owner of ``MjModel``
and ``MjData``. It hands out a :class:`NativeHand` (the two structs' addresses and views of
the arrays the kernels read) and compiled code runs these engine calls on it, exactly as
the bindings would.

Pointers are passed as 64-bit unsigned integers (``mjModel*``, ``mjData*``,
``mjtNum*``), which the x86-64 and AArch64 C calling conventions pass like pointers.
"""

from __future__ import annotations

import glob
import math
import os
from typing import Any, NamedTuple

import llvmlite.binding as llvm
import mujoco
import numpy as np
from numba import njit, types
from numpy.typing import NDArray

from reorient.errors import ReorientError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _library_path() -> str:
    folder = os.path.dirname(mujoco.__file__)
    for pattern in ("libmujoco.so*", "libmujoco*.dylib", "mujoco*.dll"):
        found = sorted(glob.glob(os.path.join(folder, pattern)))
        if found:
            return found[-1]
    raise ReorientError(f"the mujoco package in {folder} ships no MuJoCo library to call")


#: The MuJoCo library compiled code calls (the one the ``mujoco`` package loaded).
LIBRARY_PATH = _library_path()
llvm.load_library_permanently(LIBRARY_PATH)

_ptr = types.uint64
_void = types.void
mj_kinematics: Any = types.ExternalFunction("mj_kinematics", _void(_ptr, _ptr))
mj_comPos: Any = types.ExternalFunction("mj_comPos", _void(_ptr, _ptr))
mj_comVel: Any = types.ExternalFunction("mj_comVel", _void(_ptr, _ptr))
mj_rne: Any = types.ExternalFunction("mj_rne", _void(_ptr, _ptr, types.int32, _ptr))
mj_jacBody: Any = types.ExternalFunction("mj_jacBody", _void(_ptr, _ptr, _ptr, _ptr, types.int32))
mju_mat2Quat: Any = types.ExternalFunction("mju_mat2Quat", _void(_ptr, _ptr))
mj_geomDistance: Any = types.ExternalFunction(
    "mj_geomDistance", types.float64(_ptr, _ptr, types.int32, types.int32, types.float64, _ptr)
)


class NativeHand(NamedTuple):
    """What compiled code needs of a :class:`~reorient.model.hand_model.HandModel`.

    Attributes:
        model, data: addresses of its ``mjModel`` and ``mjData``.
        qpos, qvel, qacc: views of ``data.qpos`` (nq,), ``data.qvel`` (nv,), ``data.qacc``.
        geom_xmat, geom_xpos, xpos: views of MuJoCo's arrays (ngeom, 9), (ngeom, 3), (nbody, 3).
        hand_qpos: (n_joints,) qpos addresses of the hand joints, in the order of q.
        hand_dofs: (n_joints,) their dof addresses.
        object_qpos: qpos address of the object's free joint (position, then quaternion).
        object_dof: dof address of the free joint (linear, then angular in the body frame).
        armature: (n_joints,) joint armature (added to inverse dynamics, as ``mj_inverse`` does).
        geom_rbound: (ngeom,) bounding-sphere radii [m] (0: unbounded).
        geom_swept: (ngeom, 3) each geom's enclosing capsule
            (:func:`reorient.model.geom_bounds.swept_spheres`).
        geom_levers: (ngeom, n_joints + 2) bounds on the geoms' motion per joint and with
            the object (:func:`reorient.model.geom_bounds.motion_levers`).
        xanchor, xaxis: views of MuJoCo's joint anchors and axes (njnt, 3).
        hand_joint_ids: (n_joints,) MuJoCo joint ids of the hand joints.
        hand_joint_hinge: (n_joints,) 1.0 for a hinge, 0.0 for a slide joint.
        checked_pairs: (k, 2) geom pairs of the collision check (all but the contacts).
        quat: (4,) scratch for ``mju_mat2Quat``; rne: (nv,) scratch for ``mj_rne``.
    """

    model: np.uint64
    data: np.uint64
    qpos: FloatArray
    qvel: FloatArray
    qacc: FloatArray
    geom_xmat: FloatArray
    geom_xpos: FloatArray
    xpos: FloatArray
    hand_qpos: IntArray
    hand_dofs: IntArray
    object_qpos: int
    object_dof: int
    armature: FloatArray
    geom_rbound: FloatArray
    checked_pairs: NDArray[np.int32]
    quat: FloatArray
    rne: FloatArray
    geom_swept: FloatArray
    geom_levers: FloatArray
    xanchor: FloatArray
    xaxis: FloatArray
    hand_joint_ids: IntArray
    hand_joint_hinge: FloatArray


@njit(cache=True)
def set_configuration(
    model: np.uint64, data: np.uint64, qpos: FloatArray, hand_qpos: IntArray, object_qpos: int,
    quat: FloatArray, q: FloatArray, R_base_object: FloatArray, p_base_object: FloatArray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """Write (theta, R, x) into qpos and run ``mj_kinematics`` and ``mj_comPos``.

    ``R_base_object`` must be C-contiguous (3, 3); its quaternion comes from ``mju_mat2Quat``.
    """
    set_pose(model, data, qpos, hand_qpos, object_qpos, quat, q, R_base_object, p_base_object)
    mj_comPos(model, data)


@njit(cache=True)
def set_pose(
    model: np.uint64, data: np.uint64, qpos: FloatArray, hand_qpos: IntArray, object_qpos: int,
    quat: FloatArray, q: FloatArray, R_base_object: FloatArray, p_base_object: FloatArray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """Write (theta, R, x) into qpos and run ``mj_kinematics`` only: the bodies' and geoms'
    poses, all that ``mj_geomDistance`` reads (no Jacobians or dynamics afterwards before a
    :func:`set_configuration`)."""
    for k in range(hand_qpos.shape[0]):
        qpos[hand_qpos[k]] = q[k]
    for a in range(3):
        qpos[object_qpos + a] = p_base_object[a]
    mju_mat2Quat(np.uint64(quat.ctypes.data), np.uint64(R_base_object.ctypes.data))
    for a in range(4):
        qpos[object_qpos + 3 + a] = quat[a]
    mj_kinematics(model, data)


@njit(cache=True)
def body_jacobians(
    model: np.uint64, data: np.uint64, bodies: IntArray, jacp: FloatArray, jacr: FloatArray
) -> None:  # pragma: no cover - compiled
    """``jacp[i], jacr[i]`` (3, nv) := ``mj_jacBody`` of ``bodies[i]`` at the current state."""
    stride = jacp.shape[1] * jacp.shape[2] * 8
    base_p = jacp.ctypes.data
    base_r = jacr.ctypes.data
    for i in range(bodies.shape[0]):
        mj_jacBody(model, data, np.uint64(base_p + i * stride), np.uint64(base_r + i * stride),
                   np.int32(bodies[i]))  # fmt: skip


@njit(cache=True)
def closest_checked_pair(
    model: np.uint64, data: np.uint64, geom_xpos: FloatArray, geom_rbound: FloatArray,
    pairs: NDArray[np.int32], margin: float, active: NDArray[np.bool_] | None = None,
) -> tuple[int, float]:  # pragma: no cover - compiled  # fmt: skip
    """The first checked geom pair closer than ``margin`` [m] (``mj_geomDistance``).

    Pairs whose bounding spheres are farther apart than ``margin`` are skipped, as MuJoCo's
    broad phase would, and so are the pairs with ``active[k]`` false (proven clear by the
    caller, :mod:`reorient.connect.clearance`). Returns (pair index, signed distance [m]), or
    (-1, inf) when clear.
    """
    distmax = max(margin, 0.0) + 1e-3
    for k in range(pairs.shape[0]):
        if active is not None and not active[k]:
            continue
        g1, g2 = pairs[k, 0], pairs[k, 1]
        r1, r2 = geom_rbound[g1], geom_rbound[g2]
        if r1 > 0.0 and r2 > 0.0:
            d0 = geom_xpos[g1, 0] - geom_xpos[g2, 0]
            d1 = geom_xpos[g1, 1] - geom_xpos[g2, 1]
            d2 = geom_xpos[g1, 2] - geom_xpos[g2, 2]
            if math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) > r1 + r2 + margin:
                continue
        dist = mj_geomDistance(model, data, g1, g2, distmax, np.uint64(0))
        if dist <= margin:
            return k, dist
    return -1, math.inf


@njit(cache=True)
def hand_inverse_dynamics(
    model: np.uint64, data: np.uint64, qvel: FloatArray, qacc: FloatArray, hand_dofs: IntArray,
    object_dof: int, armature: FloatArray, rne: FloatArray, qd: FloatArray, qdd: FloatArray,
    R_base_object: FloatArray, V_object: FloatArray, tau: FloatArray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """tau := M_H qdd + h_H of the hand (no contact forces), by ``mj_rne``.

    The configuration must have been set (:func:`set_configuration`). The hand and the object
    are separate kinematic trees, so the hand's rows of ``M qacc + c`` do not depend on the
    object's acceleration; its velocity is written for completeness.
    """
    for k in range(hand_dofs.shape[0]):
        qvel[hand_dofs[k]] = qd[k]
        qacc[hand_dofs[k]] = qdd[k]
    for a in range(3):
        qvel[object_dof + a] = V_object[a]
        qacc[object_dof + a] = 0.0
        qacc[object_dof + 3 + a] = 0.0
        w = 0.0
        for b in range(3):
            w += R_base_object[b, a] * V_object[3 + b]
        qvel[object_dof + 3 + a] = w
    mj_comVel(model, data)
    mj_rne(model, data, np.int32(1), np.uint64(rne.ctypes.data))
    for k in range(hand_dofs.shape[0]):
        tau[k] = rne[hand_dofs[k]] + armature[k] * qdd[k]
