"""Contact kinematics between the object and the finger plates (paper eqs. (3)-(6)).

Frames (all rotations map the named frame's coordinates to the base frame {U}):

* {U}: base frame, fixed to the palm; z up.
* {O}: object frame, at the object's centre of mass.
* {S_O}, {S_F}: the frames in which the object's and the finger's contact surfaces
  are described (a fixed placement in {O} and in the plate geom frame).
* {Oi}: contact frame on the object: the normalised Gauss frame of the object's
  surface at contact i; z = the object's outward normal. {LOi} is the frame fixed
  in {O} that coincides with {Oi} at the current instant.
* {Fi}: contact frame on the finger, its z the finger's outward normal (= -z of
  {Oi} at contact); {LFi} the frame fixed in the plate that coincides with it now.

Contact coordinates (Montana): ``eta_i = (xi_Oi (2), xi_Fi (2), psi_i)``, chart
coordinates of the contact point on each surface and the angle between the x axes,
``x_Fi = cos psi x_Oi - sin psi y_Oi`` (then ``y_Fi = -sin psi x_Oi - cos psi y_Oi``,
``z_Fi = -z_Oi``).

Eq. (3): the velocity of {LOi} relative to {LFi} in {LOi}:
``v_i = R_Oi^T (v_O + omega_O x (p_i - x_O) - J_p theta_dot)``,
``omega_i = R_Oi^T (omega_O - J_r theta_dot)``, with the plate's point Jacobians
(J_p, J_r) at the contact point from MuJoCo. Eq. (4): Montana's equations give
``eta_dot`` from ``(v_i, omega_i)``. Eq. (5): the selection matrix B_i keeps
``(v_x, v_y, v_z)`` for a rolling contact and ``v_z`` for a sliding one; eq. (6)
stacks all contacts: ``G_A^T V_O = J_A theta_dot``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from numpy.typing import NDArray

from reorient.surfaces import (
    Surface,
    SurfaceForms,
    align_kernel,
    forms_kernel,
    project_kernel,
)

if TYPE_CHECKING:
    from reorient.hand_model import HandModel

FloatArray = NDArray[np.float64]


class ContactMode(enum.Enum):
    """Contact mode of eq. (5)."""

    ROLLING = "rolling"
    SLIDING = "sliding"


def _eye() -> FloatArray:
    return np.eye(3)


def _zero() -> FloatArray:
    return np.zeros(3)


@dataclass(frozen=True)
class ContactPair:
    """Contact i between the object's surface and the plate of finger ``finger``.

    Attributes:
        finger: index of the finger whose plate makes the contact.
        object_surface: the object's surface in {S_O} (its current chart).
        finger_surface: the plate's surface in {S_F}.
        R_object_surface, p_object_surface: placement of {S_O} in {O}.
        R_plate_surface, p_plate_surface: placement of {S_F} in the plate geom frame.
        mode: rolling or sliding (eq. (5)).
    """

    finger: int
    object_surface: Surface
    finger_surface: Surface
    R_object_surface: FloatArray = field(default_factory=_eye)
    p_object_surface: FloatArray = field(default_factory=_zero)
    R_plate_surface: FloatArray = field(default_factory=_eye)
    p_plate_surface: FloatArray = field(default_factory=_zero)
    mode: ContactMode = ContactMode.ROLLING

    @property
    def n_constraints(self) -> int:
        """Rows this contact adds to eq. (6): 3 rolling, 1 sliding."""
        return 3 if self.mode is ContactMode.ROLLING else 1


@dataclass(frozen=True)
class ContactFrame:
    """The geometry of one contact at one instant, in the base frame.

    Attributes:
        p_base_object_point: shape (3,), the contact point on the object's surface [m].
        p_base_finger_point: shape (3,), the contact point on the plate's surface [m].
        R_base_Oi: shape (3, 3), contact frame {Oi} (z = object's outward normal).
        R_base_Fi: shape (3, 3), contact frame {Fi} (z = plate's outward normal).
        forms_object, forms_finger: Montana's forms at the two chart points.
        jacp, jacr: shape (3, n_joints), the plate body's translational and rotational
            Jacobians at ``p_base_object_point``.
        gap: signed distance [m] of the object's point above the plate surface, along
            the plate's normal (> 0: separated, < 0: interpenetrating).
    """

    p_base_object_point: FloatArray
    p_base_finger_point: FloatArray
    R_base_Oi: FloatArray
    R_base_Fi: FloatArray
    forms_object: SurfaceForms
    forms_finger: SurfaceForms
    jacp: FloatArray
    jacr: FloatArray
    gap: float


def psi_from_frames(R_base_Oi: FloatArray, R_base_Fi: FloatArray) -> float:
    """psi_i: the angle with ``x_Fi = cos psi x_Oi - sin psi y_Oi`` [rad]."""
    x_F = R_base_Fi[:, 0]
    return math.atan2(-float(x_F @ R_base_Oi[:, 1]), float(x_F @ R_base_Oi[:, 0]))


def psi_rotation(psi: float) -> FloatArray:
    """R_psi of eq. (4): maps {Fi} tangent coordinates to {Oi} tangent coordinates (2, 2).

    It is a reflection (det -1), symmetric and its own inverse.
    """
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s], [-s, -c]])


def surface_placements(
    hand: HandModel, pair: ContactPair, R_base_object: FloatArray, p_base_object: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(R_base_SO, p_base_SO, R_base_SF, p_base_SF): where the two surface frames are now."""
    R_base_SO = R_base_object @ pair.R_object_surface
    p_base_SO = p_base_object + R_base_object @ pair.p_object_surface
    R_base_plate, p_base_plate = hand.plate_pose(pair.finger)
    R_base_SF = R_base_plate @ pair.R_plate_surface
    p_base_SF = p_base_plate + R_base_plate @ pair.p_plate_surface
    return R_base_SO, p_base_SO, R_base_SF, p_base_SF


def contact_frame(
    hand: HandModel,
    pair: ContactPair,
    eta: FloatArray,
    R_base_object: FloatArray,
    p_base_object: FloatArray,
) -> ContactFrame:
    """Evaluate contact i at contact coordinates ``eta`` (5,).

    ``hand.set_state`` must have been called for the current joint angles and object pose.
    """
    R_base_SO, p_base_SO, R_base_SF, p_base_SF = surface_placements(
        hand, pair, R_base_object, p_base_object
    )
    forms_O = pair.object_surface.forms(eta[0:2])
    forms_F = pair.finger_surface.forms(eta[2:4])
    p_O = p_base_SO + R_base_SO @ forms_O.point
    p_F = p_base_SF + R_base_SF @ forms_F.point
    R_Oi = R_base_SO @ forms_O.frame
    R_Fi = R_base_SF @ forms_F.frame
    jacp, jacr = hand.point_jacobian(pair.finger, p_O)
    gap = float((p_O - p_F) @ R_Fi[:, 2])
    return ContactFrame(p_O, p_F, R_Oi, R_Fi, forms_O, forms_F, jacp, jacr, gap)


def object_point_velocity_matrix(p_base_point: FloatArray, p_base_object: FloatArray) -> FloatArray:
    """(3, 6) matrix mapping V_O = (v_O, omega_O) to the velocity of the object's material point."""
    r = p_base_point - p_base_object
    W = np.zeros((3, 6))
    W[:, 0:3] = np.eye(3)
    W[0, 4], W[0, 5] = r[2], -r[1]
    W[1, 3], W[1, 5] = -r[2], r[0]
    W[2, 3], W[2, 4] = r[1], -r[0]
    return W


def relative_velocity(
    frame: ContactFrame, p_base_object: FloatArray, V_object: FloatArray, theta_dot: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Eq. (3): (v_i, omega_i) of {LOi} relative to {LFi}, in {LOi}, each shape (3,)."""
    W = object_point_velocity_matrix(frame.p_base_object_point, p_base_object)
    v_base = W @ V_object - frame.jacp @ theta_dot
    w_base = V_object[3:6] - frame.jacr @ theta_dot
    return frame.R_base_Oi.T @ v_base, frame.R_base_Oi.T @ w_base


def constraint_rows(
    frame: ContactFrame, mode: ContactMode, p_base_object: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Eq. (5) for one contact: (G_Ai^T (m, 6), J_Ai (m, n_joints)), m = 3 rolling, 1 sliding."""
    W = object_point_velocity_matrix(frame.p_base_object_point, p_base_object)
    GT = frame.R_base_Oi.T @ W
    J = frame.R_base_Oi.T @ frame.jacp
    if mode is ContactMode.ROLLING:
        return GT, J
    return GT[2:3], J[2:3]


def constraint_matrices(
    frames: list[ContactFrame], modes: list[ContactMode], p_base_object: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Eq. (6): (G_A^T (m, 6), J_A (m, n_joints)) stacked over all contacts."""
    rows = [constraint_rows(f, m, p_base_object) for f, m in zip(frames, modes, strict=True)]
    return np.vstack([r[0] for r in rows]), np.vstack([r[1] for r in rows])


def montana_rates(
    forms_object: SurfaceForms,
    forms_finger: SurfaceForms,
    psi: float,
    v: FloatArray,
    w: FloatArray,
) -> FloatArray:
    """Eq. (4): Montana's equations, eta_dot = (xi_O_dot, xi_F_dot, psi_dot), shape (5,).

    Args:
        forms_object, forms_finger: the surfaces' forms at the contact.
        psi: contact angle [rad].
        v, w: relative velocity of {LOi} w.r.t. {LFi} in {LOi} (eq. (3)), shape (3,).
    """
    out = np.empty(5)
    montana_kernel(
        forms_object.metric, forms_object.curvature, forms_object.torsion,
        forms_finger.metric, forms_finger.curvature, forms_finger.torsion,
        float(psi), np.asarray(v, dtype=np.float64), np.asarray(w, dtype=np.float64), out,
    )  # fmt: skip
    return out


@njit(cache=True)
def montana_kernel(
    M_O: FloatArray, K_O: FloatArray, T_O: FloatArray,
    M_F: FloatArray, K_F: FloatArray, T_F: FloatArray,
    psi: float, v: FloatArray, w: FloatArray, out: FloatArray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """Eq. (4) for one contact; writes (xi_O_dot, xi_F_dot, psi_dot) into ``out`` (5,).

    With ``a = M_O xi_O_dot`` and ``b = M_F xi_F_dot``:
    ``(K_O + K~_F) a = (-w_y, w_x) - K~_F v_t``, ``b = R_psi (v_t + a)``,
    ``psi_dot = w_z + T_O a + T_F b``, where ``K~_F = R_psi K_F R_psi``.
    """
    c, s = math.cos(psi), math.sin(psi)
    # R_psi = [[c, -s], [-s, -c]] (symmetric, its own inverse)
    r00, r01, r11 = c, -s, -c
    # K~_F = R_psi K_F R_psi
    t00 = r00 * K_F[0, 0] + r01 * K_F[1, 0]
    t01 = r00 * K_F[0, 1] + r01 * K_F[1, 1]
    t10 = r01 * K_F[0, 0] + r11 * K_F[1, 0]
    t11 = r01 * K_F[0, 1] + r11 * K_F[1, 1]
    kt00 = t00 * r00 + t01 * r01
    kt01 = t00 * r01 + t01 * r11
    kt10 = t10 * r00 + t11 * r01
    kt11 = t10 * r01 + t11 * r11
    k00, k01 = K_O[0, 0] + kt00, K_O[0, 1] + kt01
    k10, k11 = K_O[1, 0] + kt10, K_O[1, 1] + kt11
    rhs0 = -w[1] - (kt00 * v[0] + kt01 * v[1])
    rhs1 = w[0] - (kt10 * v[0] + kt11 * v[1])
    det = k00 * k11 - k01 * k10
    a0 = (k11 * rhs0 - k01 * rhs1) / det
    a1 = (k00 * rhs1 - k10 * rhs0) / det
    u0, u1 = v[0] + a0, v[1] + a1
    b0 = r00 * u0 + r01 * u1
    b1 = r01 * u0 + r11 * u1
    out[0] = a0 / M_O[0, 0]
    out[1] = a1 / M_O[1, 1]
    out[2] = b0 / M_F[0, 0]
    out[3] = b1 / M_F[1, 1]
    out[4] = w[2] + T_O[0] * a0 + T_O[1] * a1 + T_F[0] * b0 + T_F[1] * b1


def eta_from_geometry(
    hand: HandModel,
    pair: ContactPair,
    R_base_object: FloatArray,
    p_base_object: FloatArray,
    eta_guess: FloatArray,
    iterations: int = 3,
) -> tuple[FloatArray, float]:
    """Contact coordinates of the geometric contact near ``eta_guess``, and the gap [m].

    The object's point is the one whose normal opposes the plate's normal (the inverse
    Gauss map of the object's surface); the plate's point is the foot of the
    perpendicular from it; psi follows from the two frames. Alternating the two
    projections converges in one pass for a plane fingertip and quickly for curved ones.
    ``hand.set_state`` must be current.
    """
    R_base_SO, p_base_SO, R_base_SF, p_base_SF = surface_placements(
        hand, pair, R_base_object, p_base_object
    )
    xi_O = np.array(eta_guess[0:2], dtype=np.float64)
    xi_F = np.array(eta_guess[2:4], dtype=np.float64)
    for _ in range(iterations):
        n_F_base = R_base_SF @ pair.finger_surface.frame(xi_F)[:, 2]
        xi_O = pair.object_surface.align_to_normal(xi_O, R_base_SO.T @ (-n_F_base))
        p_O = p_base_SO + R_base_SO @ pair.object_surface.point(xi_O)
        xi_F = pair.finger_surface.project(R_base_SF.T @ (p_O - p_base_SF))
    forms_O = pair.object_surface.forms(xi_O)
    forms_F = pair.finger_surface.forms(xi_F)
    psi = psi_from_frames(R_base_SO @ forms_O.frame, R_base_SF @ forms_F.frame)
    p_O = p_base_SO + R_base_SO @ forms_O.point
    p_F = p_base_SF + R_base_SF @ forms_F.point
    gap = float((p_O - p_F) @ (R_base_SF @ forms_F.frame[:, 2]))
    return np.array([xi_O[0], xi_O[1], xi_F[0], xi_F[1], psi]), gap


def rechart_if_needed(pair: ContactPair, eta: FloatArray) -> tuple[ContactPair, FloatArray]:
    """Change the object surface's chart when the contact nears a chart singularity.

    The contact point and both frames are unchanged; xi_O and psi are re-expressed.
    """
    surface = pair.object_surface
    if not surface.needs_rechart(eta[0:2]):
        return pair, eta
    old_frame = surface.frame(eta[0:2])
    new_surface, xi_new = surface.rechart(eta[0:2])
    new_frame = new_surface.frame(xi_new)
    # Express the finger's x axis (fixed) in the new object frame: psi changes by the
    # angle between the old and new x axes of {Oi}.
    R_psi3 = np.array(
        [
            [math.cos(eta[4]), -math.sin(eta[4]), 0.0],
            [-math.sin(eta[4]), -math.cos(eta[4]), 0.0],
            [0.0, 0.0, -1.0],
        ]
    )
    R_S_Fi = old_frame @ R_psi3  # finger contact frame in {S_O} coordinates
    psi_new = psi_from_frames(new_frame, R_S_Fi)
    eta_new = np.array([xi_new[0], xi_new[1], eta[2], eta[3], psi_new])
    return replace(pair, object_surface=new_surface), eta_new


# ---------------------------------------------------------------------------------------
# The compiled inner loop of CONNECT: all contacts at once, from MuJoCo's plate frames and
# plate-body Jacobians. It implements the same equations as the functions above (which
# remain the readable, per-contact reference and are tested against it).


@njit(cache=True)
def _surface_pose(
    R_base_body: FloatArray, p_base_body: FloatArray, R_body_S: FloatArray, p_body_S: FloatArray,
    R_out: FloatArray, p_out: FloatArray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    R_out[:, :] = R_base_body @ R_body_S
    p_out[:] = p_base_body + R_base_body @ np.ascontiguousarray(p_body_S)


@njit(cache=True)
def rates_kernel(
    kinds: NDArray[np.int64], static: FloatArray, R: FloatArray, x: FloatArray, V: FloatArray,
    plate_R: FloatArray, plate_p: FloatArray, body_o: FloatArray,
    jacp_body: FloatArray, jacr_body: FloatArray, dofs: NDArray[np.int64], eta: FloatArray,
    out: FloatArray, J: FloatArray, jacp: FloatArray, want_condition: bool,
) -> tuple[float, float]:  # pragma: no cover - compiled  # fmt: skip
    """Eqs. (3)-(6) for all contacts.

    ``kinds`` (n, 3): object surface kind, finger surface kind, rolling flag; ``static``
    (n, 44): the two surfaces' parameters and placements (see :class:`ContactSystem`).
    Fills ``out`` (n_joints + n * 32) with theta_dot, then per contact eta_dot (5),
    point (3), R_Oi (9), R_Fi (9), gap, slip (2); ``J`` = J_A; ``jacp`` the plate point
    Jacobians. Returns (residual of eq. (6), cond(J_A) or 0 when not wanted).
    """
    kinds_O = kinds[:, 0]
    kinds_F = kinds[:, 1]
    params_O = static[:, 0:10]
    R_OS = static[:, 10:19].copy().reshape(-1, 3, 3)
    p_OS = static[:, 19:22]
    params_F = static[:, 22:32]
    R_PS = static[:, 32:41].copy().reshape(-1, 3, 3)
    p_PS = static[:, 41:44]
    nq0 = dofs.shape[0]
    qd = out[0:nq0]
    body = out[nq0:].reshape(-1, 29)
    eta_dot = body[:, 0:5]
    points_O = body[:, 5:8]
    R_Oi = np.empty((eta.shape[0], 3, 3))
    R_Fi = np.empty((eta.shape[0], 3, 3))
    gaps = body[:, 26]
    slip = body[:, 27:29]
    n = eta.shape[0]
    nq = dofs.shape[0]
    m = J.shape[0]
    rhs = np.empty(m)
    pF = np.empty(3)
    frO = np.empty((3, 3))
    frF = np.empty((3, 3))
    MO = np.empty((2, 2))
    KO = np.empty((2, 2))
    TO = np.empty(2)
    MF = np.empty((2, 2))
    KF = np.empty((2, 2))
    TF = np.empty(2)
    R_SO = np.empty((3, 3))
    p_SO = np.empty(3)
    R_SF = np.empty((3, 3))
    p_SF = np.empty(3)
    cO = np.empty(3)
    cF = np.empty(3)
    jr = np.empty((n, 3, nq))
    GTV = np.empty((n, 3))
    JO = np.empty((n, 3, nq))
    forms_store = np.empty((n, 2, 10))  # MO(4), KO(4), TO(2) and the same for F
    v = V[0:3]
    w = V[3:6]
    row = 0
    for i in range(n):
        _surface_pose(R, x, R_OS[i], p_OS[i], R_SO, p_SO)
        _surface_pose(plate_R[i], plate_p[i], R_PS[i], p_PS[i], R_SF, p_SF)
        forms_kernel(kinds_O[i], params_O[i], eta[i, 0:2], cO, frO, MO, KO, TO)
        forms_kernel(kinds_F[i], params_F[i], eta[i, 2:4], cF, frF, MF, KF, TF)
        points_O[i] = p_SO + R_SO @ cO
        pF[:] = p_SF + R_SF @ cF
        R_Oi[i] = R_SO @ frO
        R_Fi[i] = R_SF @ frF
        d = points_O[i] - pF
        gaps[i] = d[0] * R_Fi[i, 0, 2] + d[1] * R_Fi[i, 1, 2] + d[2] * R_Fi[i, 2, 2]
        rb = points_O[i] - body_o[i]
        for k in range(nq):
            col = dofs[k]
            a0, a1, a2 = jacr_body[i, 0, col], jacr_body[i, 1, col], jacr_body[i, 2, col]
            jr[i, 0, k], jr[i, 1, k], jr[i, 2, k] = a0, a1, a2
            jacp[i, 0, k] = jacp_body[i, 0, col] + a1 * rb[2] - a2 * rb[1]
            jacp[i, 1, k] = jacp_body[i, 1, col] + a2 * rb[0] - a0 * rb[2]
            jacp[i, 2, k] = jacp_body[i, 2, col] + a0 * rb[1] - a1 * rb[0]
        r = points_O[i] - x
        vpt = np.array([v[0] + w[1] * r[2] - w[2] * r[1],
                        v[1] + w[2] * r[0] - w[0] * r[2],
                        v[2] + w[0] * r[1] - w[1] * r[0]])  # fmt: skip
        GTV[i] = R_Oi[i].T @ vpt
        JO[i] = R_Oi[i].T @ jacp[i]
        forms_store[i, 0, 0:4] = MO.ravel()
        forms_store[i, 0, 4:8] = KO.ravel()
        forms_store[i, 0, 8:10] = TO
        forms_store[i, 1, 0:4] = MF.ravel()
        forms_store[i, 1, 4:8] = KF.ravel()
        forms_store[i, 1, 8:10] = TF
        if kinds[i, 2]:
            for a in range(3):
                rhs[row] = GTV[i, a]
                J[row] = JO[i, a]
                row += 1
        else:
            rhs[row] = GTV[i, 2]
            J[row] = JO[i, 2]
            row += 1
    if m == nq:
        qd[:] = np.linalg.solve(J, rhs)
    else:
        qd[:] = np.linalg.lstsq(J, rhs)[0]
    residual = np.max(np.abs(J @ qd - rhs)) if m > 0 else 0.0
    condition = 0.0
    if want_condition:
        sv = np.linalg.svd(J)[1]
        condition = sv[0] / sv[-1] if sv[-1] > 0.0 else np.inf
    vrel = np.empty(3)
    wrel = np.empty(3)
    for i in range(n):
        vrel[:] = GTV[i] - JO[i] @ qd
        wrel[:] = R_Oi[i].T @ (w - jr[i] @ qd)
        slip[i, 0] = 0.0 if kinds[i, 2] else vrel[0]
        slip[i, 1] = 0.0 if kinds[i, 2] else vrel[1]
        fs = forms_store[i]
        montana_kernel(
            fs[0, 0:4].reshape(2, 2), fs[0, 4:8].reshape(2, 2), fs[0, 8:10],
            fs[1, 0:4].reshape(2, 2), fs[1, 4:8].reshape(2, 2), fs[1, 8:10],
            eta[i, 4], vrel, wrel, eta_dot[i],
        )  # fmt: skip
        body[i, 8:17] = R_Oi[i].ravel()
        body[i, 17:26] = R_Fi[i].ravel()
    return residual, condition


@njit(cache=True)
def geometry_kernel(
    kinds: NDArray[np.int64], static: FloatArray, R: FloatArray, x: FloatArray,
    plate_R: FloatArray, plate_p: FloatArray, eta: FloatArray, gaps: FloatArray, iterations: int,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """Move eta (in place) to the geometric contact near it; gaps := normal gaps [m].

    The object's point is the one whose normal opposes the plate's (inverse Gauss map),
    the plate's point the foot of the perpendicular from it; psi from the two frames.
    """
    kinds_O = kinds[:, 0]
    kinds_F = kinds[:, 1]
    params_O = static[:, 0:10]
    R_OS = static[:, 10:19].copy().reshape(-1, 3, 3)
    p_OS = static[:, 19:22]
    params_F = static[:, 22:32]
    R_PS = static[:, 32:41].copy().reshape(-1, 3, 3)
    p_PS = static[:, 41:44]
    n = eta.shape[0]
    R_SO = np.empty((3, 3))
    p_SO = np.empty(3)
    R_SF = np.empty((3, 3))
    p_SF = np.empty(3)
    c = np.empty(3)
    frO = np.empty((3, 3))
    frF = np.empty((3, 3))
    M = np.empty((2, 2))
    K = np.empty((2, 2))
    T = np.empty(2)
    u = np.empty(2)
    for i in range(n):
        _surface_pose(R, x, R_OS[i], p_OS[i], R_SO, p_SO)
        _surface_pose(plate_R[i], plate_p[i], R_PS[i], p_PS[i], R_SF, p_SF)
        for _ in range(iterations):
            forms_kernel(kinds_F[i], params_F[i], eta[i, 2:4], c, frF, M, K, T)
            nF = R_SF @ np.ascontiguousarray(frF[:, 2])
            nO = -(R_SO.T @ nF)
            u[:] = eta[i, 0:2]
            align_kernel(kinds_O[i], params_O[i], nO, u)
            eta[i, 0:2] = u
            forms_kernel(kinds_O[i], params_O[i], u, c, frO, M, K, T)
            pO = p_SO + R_SO @ c
            project_kernel(kinds_F[i], params_F[i], R_SF.T @ (pO - p_SF), u)
            eta[i, 2:4] = u
        forms_kernel(kinds_O[i], params_O[i], eta[i, 0:2], c, frO, M, K, T)
        pO = p_SO + R_SO @ c
        xO = R_SO @ np.ascontiguousarray(frO[:, 0])
        yO = R_SO @ np.ascontiguousarray(frO[:, 1])
        forms_kernel(kinds_F[i], params_F[i], eta[i, 2:4], c, frF, M, K, T)
        pF = p_SF + R_SF @ c
        xF = R_SF @ np.ascontiguousarray(frF[:, 0])
        zF = R_SF @ np.ascontiguousarray(frF[:, 2])
        eta[i, 4] = math.atan2(-(xF @ yO), xF @ xO)
        gaps[i] = (pO - pF) @ zF


@dataclass
class KinematicRates:
    """One evaluation of eqs. (3)-(6) for all contacts at (t, theta, eta).

    Attributes:
        qd: (n_joints,) theta_dot [rad/s]; eta_dot: (n_c, 5);
        J_A: (m, n_joints); residual: eq. (6) residual [m/s]; condition: cond(J_A) (0 if
        not computed);
        points: (n_c, 3) contact points on the object, base frame [m];
        R_base_Oi, R_base_Fi: (n_c, 3, 3) contact frames;
        gaps: (n_c,) normal gaps [m]; slip: (n_c, 2) slip of sliding contacts in {Oi} [m/s];
        jacp: (n_c, 3, n_joints) plate point Jacobians at the contact points.
    """

    qd: FloatArray
    eta_dot: FloatArray
    J_A: FloatArray
    residual: float
    condition: float
    points: FloatArray
    R_base_Oi: FloatArray
    R_base_Fi: FloatArray
    gaps: FloatArray
    slip: FloatArray
    jacp: FloatArray


class ContactSystem:
    """The contact pairs of a configuration, packed for the compiled kernels.

    Evaluates eqs. (3)-(6) for all contacts at once (:meth:`rates`) and moves contact
    coordinates to the geometric contact (:meth:`project`). Per contact, ``kinds`` holds
    (object surface kind, finger surface kind, rolling) and ``static`` the object
    surface's parameters (10), its placement in {O} (R 9, p 3), the finger surface's
    parameters (10) and its placement in the plate frame (R 9, p 3).
    """

    def __init__(self, contacts: tuple[ContactPair, ...], n_joints: int) -> None:
        self.contacts = contacts
        self.n_joints = n_joints
        self.kinds = np.array(
            [[c.object_surface.kind, c.finger_surface.kind, int(c.mode is ContactMode.ROLLING)]
             for c in contacts], dtype=np.int64,
        )  # fmt: skip
        self.static = np.array([
            np.concatenate((
                c.object_surface.params(), np.ravel(c.R_object_surface), c.p_object_surface,
                c.finger_surface.params(), np.ravel(c.R_plate_surface), c.p_plate_surface,
            )) for c in contacts
        ], dtype=np.float64)  # fmt: skip
        self.fingers = [c.finger for c in contacts]
        self._identity_order = self.fingers == list(range(len(self.fingers)))
        self.n_rows = sum(c.n_constraints for c in contacts)

    def _plates(self, hand: HandModel) -> tuple[FloatArray, ...]:
        R_p, p_p, o, jp, jr = hand.plate_kinematics()
        if not self._identity_order:
            idx = np.array(self.fingers)
            return R_p[idx], p_p[idx], o[idx], jp[idx], jr[idx]
        return R_p, p_p, o, jp, jr

    def rates(
        self, hand: HandModel, R: FloatArray, x: FloatArray, V: FloatArray, q: FloatArray,
        eta: FloatArray, want_condition: bool = False,
    ) -> KinematicRates:  # fmt: skip
        """theta_dot (eq. (6)) and eta_dot (eq. (4)) at one state (sets the hand's state)."""
        hand.set_state(q, R, x)
        R_p, p_p, o, jp, jr = self._plates(hand)
        n, nq = len(self.contacts), self.n_joints
        out = np.empty(nq + 29 * n)
        J = np.empty((self.n_rows, nq))
        jacp = np.empty((n, 3, nq))
        residual, condition = rates_kernel(
            self.kinds, self.static, R, x, V, R_p, p_p, o, jp, jr, hand.hand_dof_indices,
            eta, out, J, jacp, want_condition,
        )  # fmt: skip
        body = out[nq:].reshape(n, 29)
        return KinematicRates(
            qd=out[0:nq], eta_dot=body[:, 0:5], J_A=J, residual=float(residual),
            condition=float(condition), points=body[:, 5:8],
            R_base_Oi=body[:, 8:17].reshape(n, 3, 3), R_base_Fi=body[:, 17:26].reshape(n, 3, 3),
            gaps=body[:, 26], slip=body[:, 27:29], jacp=jacp,
        )  # fmt: skip

    def project(
        self, hand: HandModel, R: FloatArray, x: FloatArray, q: FloatArray, eta: FloatArray,
        iterations: int = 1,
    ) -> tuple[FloatArray, FloatArray]:  # fmt: skip
        """(eta at the geometric contact near ``eta``, normal gaps [m]); sets the hand's state."""
        hand.set_state(q, R, x)
        R_p, p_p, _, _, _ = self._plates(hand)
        eta = np.array(eta, dtype=np.float64)
        gaps = np.empty(len(self.contacts))
        geometry_kernel(self.kinds, self.static, R, x, R_p, p_p, eta, gaps, iterations)
        return eta, gaps
