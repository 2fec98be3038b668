"""Rotation math on SO(3): the group of object orientations (paper section III).

Conventions: rotation matrices map object-frame coordinates to base-frame
coordinates (``R_base_object``); rotation vectors are ``axis * angle`` [rad];
quaternions are ``(w, x, y, z)`` as in MuJoCo, canonicalised to ``w >= 0``.

All public functions validate their inputs and raise
:class:`~reorient.errors.ReorientError` with a message naming the problem.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reorient.errors import ReorientError

FloatArray = NDArray[np.float64]

#: Largest allowed deviation of R^T R from I (Frobenius) for a matrix to count as a rotation.
ORTHONORMAL_TOLERANCE = 1e-6


def _as_vector3(v: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(v, dtype=np.float64)
    if arr.shape != (3,):
        raise ReorientError(f"{name} must have shape (3,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ReorientError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def unit_axis(k: ArrayLike, name: str = "axis") -> FloatArray:
    """Return ``k / |k|``; reject a zero, near-zero or non-finite axis.

    Args:
        k: shape (3,), any non-zero length.
        name: how the value is called in an error message.

    Returns:
        Shape (3,) unit vector.
    """
    arr = _as_vector3(k, name)
    norm = float(np.linalg.norm(arr))
    if norm < 1e-12:
        raise ReorientError(f"{name} must be non-zero, got {arr.tolist()}")
    return arr / norm


def validate_rotation(R: ArrayLike, name: str = "rotation matrix") -> FloatArray:
    """Check that ``R`` is a proper rotation (orthonormal, determinant +1).

    Args:
        R: shape (3, 3).
        name: how the value is called in an error message.

    Returns:
        ``R`` as a float64 array (not re-orthonormalised).
    """
    arr = np.asarray(R, dtype=np.float64)
    if arr.shape != (3, 3):
        raise ReorientError(f"{name} must have shape (3, 3), got {arr.shape}")
    # Plain floats: for one 3x3 matrix this is several times faster than numpy's calls,
    # and rotations are validated wherever they are made (once per CONNECT call).
    (a, b, c), (d, e, f), (g, h, i) = arr.tolist()
    if not all(map(math.isfinite, (a, b, c, d, e, f, g, h, i))):
        raise ReorientError(f"{name} must be finite")
    n00 = a * a + d * d + g * g - 1.0
    n11 = b * b + e * e + h * h - 1.0
    n22 = c * c + f * f + i * i - 1.0
    n01 = a * b + d * e + g * h
    n02 = a * c + d * f + g * i
    n12 = b * c + e * f + h * i
    err = math.sqrt(n00 * n00 + n11 * n11 + n22 * n22 + 2.0 * (n01 * n01 + n02 * n02 + n12 * n12))
    if err > ORTHONORMAL_TOLERANCE:
        raise ReorientError(
            f"{name} is not orthonormal: |R^T R - I| = {err:.3g} > {ORTHONORMAL_TOLERANCE:g}"
        )
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if det < 0:
        raise ReorientError(f"{name} has determinant {det:.6g}; a rotation needs +1")
    return arr


def skew(v: ArrayLike) -> FloatArray:
    """The skew-symmetric matrix ``[v]x`` with ``[v]x @ w == cross(v, w)``. Shape (3, 3)."""
    x, y, z = _as_vector3(v, "vector")
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def unskew(S: ArrayLike) -> FloatArray:
    """Inverse of :func:`skew` for the skew-symmetric part of ``S``. Shape (3,)."""
    arr = np.asarray(S, dtype=np.float64)
    if arr.shape != (3, 3):
        raise ReorientError(f"matrix must have shape (3, 3), got {arr.shape}")
    return 0.5 * np.array([arr[2, 1] - arr[1, 2], arr[0, 2] - arr[2, 0], arr[1, 0] - arr[0, 1]])


def equivalent_axis_matrix(k: ArrayLike, phi: float) -> FloatArray:
    """Eq. (2): the rotation by ``phi`` [rad] about the unit equivalent axis ``k``, as printed.

    The axis is normalised first (eq. (2) assumes ``|k| = 1``); a zero axis is an error.

    Returns:
        Shape (3, 3) rotation matrix Delta R.
    """
    kx, ky, kz = unit_axis(k, "equivalent axis")
    if not math.isfinite(phi):
        raise ReorientError(f"rotation angle must be finite, got {phi}")
    c, s = math.cos(phi), math.sin(phi)
    v = 1.0 - c
    return np.array(
        [
            [kx * kx * v + c, kx * ky * v - kz * s, kx * kz * v + ky * s],
            [kx * ky * v + kz * s, ky * ky * v + c, ky * kz * v - kx * s],
            [kx * kz * v - ky * s, ky * kz * v + kx * s, kz * kz * v + c],
        ]
    )


def exp_map(rotvec: ArrayLike) -> FloatArray:
    """Exponential map so(3) -> SO(3) (Rodrigues), accurate near angle 0.

    Args:
        rotvec: shape (3,), axis times angle [rad].

    Returns:
        Shape (3, 3) rotation matrix.
    """
    w = _as_vector3(rotvec, "rotation vector")
    theta2 = float(w @ w)
    theta = math.sqrt(theta2)
    if theta < 1e-4:
        # Taylor series, error O(theta^6) relative, below 1e-24 here.
        a = 1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0
        b = 0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0
    else:
        a = math.sin(theta) / theta
        b = (1.0 - math.cos(theta)) / theta2
    W = skew(w)
    return np.eye(3) + a * W + b * (W @ W)


def rotation_angle(R: ArrayLike) -> float:
    """Rotation angle in [0, pi] [rad] of a rotation matrix, accurate near 0 and near pi."""
    arr = np.asarray(R, dtype=np.float64)
    c = 0.5 * (float(np.trace(arr)) - 1.0)
    s = float(np.linalg.norm(unskew(arr)))
    return math.atan2(s, c)


def log_map(R: ArrayLike) -> FloatArray:
    """Logarithm map SO(3) -> so(3): the rotation vector of ``R``, angle in [0, pi].

    Accurate near angle 0 (series for theta / sin theta) and near pi (axis from the
    symmetric part, sign from the skew part). At exactly pi the sign of the axis is
    arbitrary, as it must be.

    Returns:
        Shape (3,) rotation vector.
    """
    arr = validate_rotation(R)
    vee = unskew(arr)  # sin(theta) * k
    s = float(np.linalg.norm(vee))
    c = 0.5 * (float(np.trace(arr)) - 1.0)
    theta = math.atan2(s, c)
    if c > 0.0:
        # theta < pi/2: the skew part is well conditioned.
        if theta < 1e-4:
            scale = 1.0 + theta * theta / 6.0 + 7.0 * theta**4 / 360.0
        else:
            scale = theta / s
        return vee * scale
    # theta >= pi/2: (R + R^T)/2 - c I = (1 - c) k k^T.
    B = 0.5 * (arr + arr.T) - c * np.eye(3)
    i = int(np.argmax(np.diag(B)))
    k = B[:, i] / math.sqrt(max(B[i, i], 1e-300))
    k /= np.linalg.norm(k)
    if float(k @ vee) < 0.0:
        k = -k
    return k * theta


def axis_angle(R: ArrayLike) -> tuple[FloatArray, float]:
    """Equivalent axis (unit, shape (3,)) and angle in [0, pi] of ``R``.

    For the identity the axis is arbitrary and returned as +z.
    """
    w = log_map(R)
    theta = float(np.linalg.norm(w))
    if theta < 1e-15:
        return np.array([0.0, 0.0, 1.0]), 0.0
    return w / theta, theta


def geodesic_angle(R_a: ArrayLike, R_b: ArrayLike) -> float:
    """Geodesic distance on SO(3) between two rotations: the angle of ``R_a^T R_b`` [rad]."""
    A = validate_rotation(R_a, "first rotation")
    B = validate_rotation(R_b, "second rotation")
    return rotation_angle(A.T @ B)


def matrix_to_quat(R: ArrayLike) -> FloatArray:
    """Unit quaternion (w, x, y, z), with w >= 0, of a rotation matrix (Shepperd's method)."""
    m = validate_rotation(R)
    tr = float(np.trace(m))
    diag = np.diag(m)
    i = int(np.argmax(np.array([tr, *diag])))
    if i == 0:
        r = math.sqrt(1.0 + tr)
        q = np.array(
            [
                0.5 * r,
                (m[2, 1] - m[1, 2]) / (2 * r),
                (m[0, 2] - m[2, 0]) / (2 * r),
                (m[1, 0] - m[0, 1]) / (2 * r),
            ]
        )
    elif i == 1:
        r = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = np.array(
            [
                (m[2, 1] - m[1, 2]) / (2 * r),
                0.5 * r,
                (m[0, 1] + m[1, 0]) / (2 * r),
                (m[0, 2] + m[2, 0]) / (2 * r),
            ]
        )
    elif i == 2:
        r = math.sqrt(1.0 - m[0, 0] + m[1, 1] - m[2, 2])
        q = np.array(
            [
                (m[0, 2] - m[2, 0]) / (2 * r),
                (m[0, 1] + m[1, 0]) / (2 * r),
                0.5 * r,
                (m[1, 2] + m[2, 1]) / (2 * r),
            ]
        )
    else:
        r = math.sqrt(1.0 - m[0, 0] - m[1, 1] + m[2, 2])
        q = np.array(
            [
                (m[1, 0] - m[0, 1]) / (2 * r),
                (m[0, 2] + m[2, 0]) / (2 * r),
                (m[1, 2] + m[2, 1]) / (2 * r),
                0.5 * r,
            ]
        )
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def quat_to_matrix(q: ArrayLike) -> FloatArray:
    """Rotation matrix of a quaternion (w, x, y, z); q and -q give the same matrix.

    A quaternion that is not of unit length is normalised; a zero or non-finite one is an error.
    """
    arr = np.asarray(q, dtype=np.float64)
    if arr.shape != (4,):
        raise ReorientError(f"quaternion must have shape (4,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ReorientError(f"quaternion must be finite, got {arr.tolist()}")
    n = float(np.linalg.norm(arr))
    if n < 1e-12:
        raise ReorientError("quaternion must be non-zero")
    w, x, y, z = arr / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def orthonormalize(R: ArrayLike) -> FloatArray:
    """Nearest rotation matrix (polar decomposition by SVD); used to remove round-off drift."""
    arr = np.asarray(R, dtype=np.float64)
    U, _, Vt = np.linalg.svd(arr)
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(U @ Vt)))])
    return U @ D @ Vt


def roll_pitch_yaw(R: ArrayLike) -> FloatArray:
    """Roll, pitch, yaw [rad] with ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (base frame, fixed axes)."""
    m = np.asarray(R, dtype=np.float64)
    pitch = math.atan2(-m[2, 0], math.hypot(m[0, 0], m[1, 0]))
    roll = math.atan2(m[2, 1], m[2, 2])
    yaw = math.atan2(m[1, 0], m[0, 0])
    return np.array([roll, pitch, yaw])
