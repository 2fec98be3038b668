"""Contact kinematics between the object and the fingers' contact geoms (paper eqs. (3)-(6)).

Frames (all rotations map the named frame's coordinates to the base frame {U}):

* {U}: base frame, fixed to the palm; z up.
* {O}: object frame, at the object's centre of mass.
* {S_O}, {S_F}: the frames in which the object's and the finger's contact surfaces
  are described (a fixed placement in {O} and in the finger's contact geom frame, the
  paper's plate).
* {Oi}: contact frame on the object: the normalised Gauss frame of the object's
  surface at contact i; z = the object's outward normal. {LOi} is the frame fixed
  in {O} that coincides with {Oi} at the current instant.
* {Fi}: contact frame on the finger, its z the finger's outward normal (= -z of
  {Oi} at contact); {LFi} the frame fixed in the finger's contact link that coincides with
  it now.

Contact coordinates (Montana): ``eta_i = (xi_Oi (2), xi_Fi (2), psi_i)``, chart
coordinates of the contact point on each surface and the angle between the x axes,
``x_Fi = cos psi x_Oi - sin psi y_Oi`` (then ``y_Fi = -sin psi x_Oi - cos psi y_Oi``,
``z_Fi = -z_Oi``).

Eq. (3): the velocity of {LOi} relative to {LFi} in {LOi}:
``v_i = R_Oi^T (v_O + omega_O x (p_i - x_O) - J_p theta_dot)``,
``omega_i = R_Oi^T (omega_O - J_r theta_dot)``, with the contact link's point Jacobians
(J_p, J_r) at the contact point from MuJoCo. Eq. (4): Montana's equations give
``eta_dot`` from ``(v_i, omega_i)``. Eq. (5): the selection matrix B_i keeps
``(v_x, v_y, v_z)`` for a rolling contact and ``v_z`` for a sliding one; eq. (6)
stacks all contacts: ``G_A^T V_O = J_A theta_dot``.

Where the surfaces and the contact links are, and their Jacobians, come from the hand's
current state (:class:`~reorient.model.hand_model.HandModel`: ``finger_surface_pose``,
``point_jacobian``, ``finger_kinematics``); this module does the equations.
"""

from __future__ import annotations

import enum
import math
import weakref
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
from numba import njit
from numpy.typing import NDArray

from reorient.model.layouts import (
    N_STATIC,
    S_FINGER,
    S_FINGER_END,
    S_FINGER_PLACEMENT,
    S_OBJECT,
    S_OBJECT_END,
    S_OBJECT_PLACEMENT,
)
from reorient.model.renamed import renamed_property
from reorient.model.surfaces import (
    PLANE,
    Surface,
    SurfaceForms,
    align_kernel,
    chart_rates_kernel,
    forms_kernel,
    needs_rechart_kernel,
    project_kernel,
)
from reorient.model.surfaces.closest import PlacedSurface, contact_from_guess
from reorient.model.surfaces.kernels import contact_newton_kernel

#: Tolerance of the geometric re-projection of a curved finger's contact [m].
NEWTON_TOLERANCE = 1e-12

if TYPE_CHECKING:
    from reorient.model.hand_model import HandModel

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
    """Contact i between the object's surface and the contact geom of finger ``finger``.

    Attributes:
        finger: index of the finger whose contact geom makes the contact.
        object_surface: the object's surface in {S_O} (its current chart).
        finger_surface: the contact geom's surface in {S_F} (its current chart).
        R_object_surface, p_object_surface: placement of {S_O} in {O}.
        R_contact_geom_surface, p_contact_geom_surface: placement of {S_F} in the contact
            geom's frame.
        mode: rolling or sliding (eq. (5)).
    """

    finger: int
    object_surface: Surface
    finger_surface: Surface
    R_object_surface: FloatArray = field(default_factory=_eye)
    p_object_surface: FloatArray = field(default_factory=_zero)
    R_contact_geom_surface: FloatArray = field(default_factory=_eye)
    p_contact_geom_surface: FloatArray = field(default_factory=_zero)
    mode: ContactMode = ContactMode.ROLLING

    @property
    def n_constraints(self) -> int:
        """Rows this contact adds to eq. (6): 3 rolling, 1 sliding."""
        return 3 if self.mode is ContactMode.ROLLING else 1

    # The 0.1 names (reorient.model.renamed), for one release.
    R_plate_surface = renamed_property("ContactPair", "R_plate_surface", "R_contact_geom_surface")
    p_plate_surface = renamed_property("ContactPair", "p_plate_surface", "p_contact_geom_surface")


@dataclass(frozen=True)
class ContactFrame:
    """The geometry of one contact at one instant, in the base frame.

    Attributes:
        p_base_object_point: shape (3,), the contact point on the object's surface [m].
        p_base_finger_point: shape (3,), the contact point on the finger's surface [m].
        R_base_Oi: shape (3, 3), contact frame {Oi} (z = object's outward normal).
        R_base_Fi: shape (3, 3), contact frame {Fi} (z = finger's outward normal).
        forms_object, forms_finger: Montana's forms at the two chart points.
        jacp, jacr: shape (3, n_joints), the contact body's translational [m/s] and
            rotational [rad/s] Jacobians at ``p_base_object_point``, per unit joint velocity.
        gap: signed distance [m] of the object's point above the finger's surface, along
            the finger's normal (> 0: separated, < 0: interpenetrating).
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
    """(R_base_SO, p_base_SO, R_base_SF, p_base_SF): where the two surface frames are now.

    The object's from the given pose, the finger's from the hand's current state
    (:meth:`HandModel.finger_surface_pose`).
    """
    R_base_SO = R_base_object @ pair.R_object_surface
    p_base_SO = p_base_object + R_base_object @ pair.p_object_surface
    R_base_SF, p_base_SF = hand.finger_surface_pose(
        pair.finger, pair.R_contact_geom_surface, pair.p_contact_geom_surface
    )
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
    ``psi_dot = w_z + T_O a + T_F b``, where ``K~_F = R_psi K_F R_psi``; then
    ``xi_O_dot = M_O^-1 a`` and ``xi_F_dot = M_F^-1 b``.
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
    # xi_dot = M^-1 (a, b): the plain division for a diagonal (orthogonal-chart) metric,
    # bit for bit as before; a full metric (the ellipsoid's normal chart) is solved.
    out[0], out[1] = chart_rates_kernel(M_O, a0, a1)
    out[2], out[3] = chart_rates_kernel(M_F, b0, b1)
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

    The object's point is the one whose normal opposes the finger's normal (the inverse
    Gauss map of the object's surface); the finger's point is the foot of the
    perpendicular from it; psi follows from the two frames. Alternating the two
    projections converges in one pass for a plane fingertip; a curved fingertip's contact is
    solved by Newton on both chart points instead (the alternation diverges when the finger
    is more curved than the object), and a contact it cannot find has an infinite gap.
    ``hand.set_state`` must be current.
    """
    R_base_SO, p_base_SO, R_base_SF, p_base_SF = surface_placements(
        hand, pair, R_base_object, p_base_object
    )
    if pair.finger_surface.kind != PLANE:
        solution = contact_from_guess(
            PlacedSurface(pair.object_surface, R_base_SO, p_base_SO),
            PlacedSurface(pair.finger_surface, R_base_SF, p_base_SF),
            np.asarray(eta_guess, dtype=np.float64),
            NEWTON_TOLERANCE,
        )
        if solution.iterations < 0:
            return solution.eta, math.inf
        return solution.eta, solution.gap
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


def _contact_frame_3(psi: float) -> FloatArray:
    """R with ``[x_F y_F z_F] = [x_O y_O z_O] R`` (eq. (4)'s psi; symmetric, its own inverse)."""
    c, s_ = math.cos(psi), math.sin(psi)
    return np.array([[c, -s_, 0.0], [-s_, -c, 0.0], [0.0, 0.0, -1.0]])


def _rechart_side(
    surface: Surface, u: FloatArray, psi: float, is_object: bool
) -> tuple[Surface, FloatArray, float]:
    """One surface under a new chart: (surface, the point's new coordinates, new psi).

    The other surface's contact frame is fixed; expressed in this surface's frame {S} it is
    ``F R_psi`` (``[x y z]`` of this side's old frame times eq. (4)'s psi matrix), and psi
    is re-read against the new frame (object first in :func:`psi_from_frames`).
    """
    old_frame = surface.frame(u)
    new_surface, u_new = surface.rechart(u)
    new_frame = new_surface.frame(u_new)
    other = old_frame @ _contact_frame_3(psi)
    psi_new = psi_from_frames(new_frame, other) if is_object else psi_from_frames(other, new_frame)
    return new_surface, u_new, psi_new


def rechart_if_needed(pair: ContactPair, eta: FloatArray) -> tuple[ContactPair, FloatArray]:
    """Change a surface's chart when the contact nears a singular point of it.

    The object's surface and the finger's are tested (sphere and ellipsoid poles, a capsule's
    tips); the contact point and both frames are unchanged, the chart coordinates and psi
    are re-expressed in the new charts.
    """
    obj, fin = pair.object_surface, pair.finger_surface
    obj_due = obj.needs_rechart(eta[0:2])
    fin_due = fin.needs_rechart(eta[2:4])
    if not (obj_due or fin_due):
        return pair, eta
    eta_new = np.array(eta, dtype=np.float64)
    new_pair = pair
    if obj_due:
        new_surface, xi_new, eta_new[4] = _rechart_side(obj, eta[0:2], float(eta_new[4]), True)
        eta_new[0:2] = xi_new
        new_pair = replace(new_pair, object_surface=new_surface)
    if fin_due:
        new_surface, xi_new, eta_new[4] = _rechart_side(fin, eta[2:4], float(eta_new[4]), False)
        eta_new[2:4] = xi_new
        new_pair = replace(new_pair, finger_surface=new_surface)
    return new_pair, eta_new


@njit(cache=True)
def needs_rechart_at(
    kinds: NDArray[np.int64], static: FloatArray, eta: FloatArray, chart_limits: FloatArray,
    i: int,
) -> bool:  # pragma: no cover - compiled  # fmt: skip
    """True when contact i's object or finger chart point (in ``eta`` (5,)) nears a
    singular point of its chart; ``chart_limits`` (n, 2) from :class:`ContactSystem`."""
    return needs_rechart_kernel(
        kinds[i, 0], static[i, S_OBJECT:S_OBJECT_END], eta[0:2], chart_limits[i, 0]
    ) or needs_rechart_kernel(
        kinds[i, 1], static[i, S_FINGER:S_FINGER_END], eta[2:4], chart_limits[i, 1]
    )


# ---------------------------------------------------------------------------------------
# The compiled inner loop of CONNECT: all contacts at once, from MuJoCo's contact geom frames
# and contact-body Jacobians. It implements the same equations as the functions above (which
# remain the readable, per-contact reference and are tested against it).


@njit(cache=True)
def _placement(
    static: FloatArray, i: int, offset: int, R_base_body: FloatArray, p_base_body: FloatArray,
    R_out: FloatArray, p_out: FloatArray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """R_out, p_out := pose of a surface frame whose placement in its body is stored in
    ``static[i, offset:offset + 12]`` (R row-major, then p), given the body's pose."""
    for a in range(3):
        p_out[a] = p_base_body[a]
        for b in range(3):
            acc = 0.0
            for c in range(3):
                acc += R_base_body[a, c] * static[i, offset + 3 * c + b]
            R_out[a, b] = acc
            p_out[a] += R_base_body[a, b] * static[i, offset + 9 + b]


@njit(cache=True)
def _surface_frames(
    static: FloatArray, i: int, R: FloatArray, x: FloatArray, geom_xmat: FloatArray,
    geom_xpos: FloatArray, g: int, R_geom: FloatArray, R_SO: FloatArray, p_SO: FloatArray,
    R_SF: FloatArray, p_SF: FloatArray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """The poses of contact i's object surface frame and finger surface frame in {U}
    (``R_geom``: scratch for the contact geom's rotation, (3, 3))."""
    _placement(static, i, S_OBJECT_PLACEMENT, R, x, R_SO, p_SO)
    for a in range(3):
        for b in range(3):
            R_geom[a, b] = geom_xmat[g, 3 * a + b]
    _placement(static, i, S_FINGER_PLACEMENT, R_geom, geom_xpos[g], R_SF, p_SF)


@njit(cache=True)
def _frame_point(
    R: FloatArray, p: FloatArray, frame: FloatArray, c: FloatArray, frame_out: FloatArray,
    point_out: FloatArray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """frame_out := R frame, point_out := p + R c."""
    for a in range(3):
        acc = p[a]
        for b in range(3):
            acc += R[a, b] * c[b]
            f = 0.0
            for k in range(3):
                f += R[a, k] * frame[k, b]
            frame_out[a, b] = f
        point_out[a] = acc


@njit(cache=True)
def _solve_square(A: FloatArray, b: FloatArray, x: FloatArray) -> bool:  # pragma: no cover
    """x := A^-1 b by Gaussian elimination with partial pivoting; False if A is singular."""
    n = A.shape[0]
    M = A.copy()
    y = b.copy()
    for col in range(n):
        piv = col
        big = abs(M[col, col])
        for r in range(col + 1, n):
            if abs(M[r, col]) > big:
                big = abs(M[r, col])
                piv = r
        if big < 1e-300:
            return False
        if piv != col:
            for k in range(n):
                M[col, k], M[piv, k] = M[piv, k], M[col, k]
            y[col], y[piv] = y[piv], y[col]
        inv = 1.0 / M[col, col]
        for r in range(col + 1, n):
            f = M[r, col] * inv
            if f != 0.0:
                for k in range(col, n):
                    M[r, k] -= f * M[col, k]
                y[r] -= f * y[col]
    for r in range(n - 1, -1, -1):
        acc = y[r]
        for k in range(r + 1, n):
            acc -= M[r, k] * x[k]
        x[r] = acc / M[r, r]
    return True


@njit(cache=True)
def condition_kernel(J: FloatArray) -> float:  # pragma: no cover - compiled
    """2-norm condition number of J (m, n), from the eigenvalues of its smaller Gram matrix.

    ``cond(J) = sqrt(lambda_max / lambda_min)`` of ``J^T J`` (or ``J J^T`` when m < n): three
    times cheaper than an SVD for CONNECT's 9x9 J_A. The Gram matrix squares the condition
    number, so lambda_min carries a relative error of about eps cond(J)^2 (4e-12 at the
    threshold of 200): ample for a threshold test. A non-finite J, or a Gram matrix with
    lambda_min <= 0 (J singular to working precision), gives inf.
    """
    for value in J.ravel():
        if not np.isfinite(value):
            return np.inf
    G = J.T @ J if J.shape[0] >= J.shape[1] else J @ J.T
    ev = np.linalg.eigvalsh(G)
    if not ev[0] > 0.0:
        return np.inf
    return math.sqrt(ev[-1] / ev[0])


#: Columns of a contact's packed surfaces and placements in ``ContactSystem.static``; row 0
#: continues with the null-space parameters (gain, speed scale, then per joint the range's
#: middle and half-width, then the band fraction).

#: The fraction of each joint's range, from either end, within which the null-space motion
#: pushes the joint away from its limit (:func:`nullspace_motion`; measured on 45 deg Allegro
#: goals, README "Your own hand").
NULLSPACE_BAND = 0.25
# N_STATIC: see reorient.model.layouts


@njit(cache=True)
def nullspace_motion(
    J: FloatArray, params: FloatArray, q: FloatArray, V: FloatArray, qd: FloatArray
) -> None:  # pragma: no cover - compiled
    """qd += (I - J^+ J) z: a motion that leaves eq. (6) satisfied (issue 12, item 5).

    ``z = -k s grad h(q)`` descends the joint-limit cost
    ``h = sum_j r_j (b_j - m_j)_+^3 / (3 b_j^3)``: ``m_j`` is joint j's distance to the
    nearer end of its range, ``r_j`` the range's half-width and ``b_j = 2 beta r_j`` the band
    (``beta``, a fraction of the range) within which the cost acts. Outside the band the
    motion is the paper's pseudo-inverse solution; inside it pushes the joint away from its
    limit, up to ``k s / (2 beta)`` at the limit. The cost is C^2, so theta_dot stays C^1 and
    theta_ddot continuous at the band's edge (CONNECT's Hermite check needs that; a C^1 ramp
    failed it). ``s = |omega_O| + |v_O| / L`` is the object's speed (L the speed scale),
    so z vanishes where the object rests and every segment still starts and ends at rest.
    ``params`` = row 0 of the packed static array: ``params[N_STATIC]`` = k,
    ``[N_STATIC + 1]`` = L, then per joint the range's middle and half-width (0: no limit),
    then beta.
    """
    nq = q.shape[0]
    k = params[N_STATIC]
    scale = params[N_STATIC + 1]
    beta = params[N_STATIC + 2 + 2 * nq]
    speed = math.sqrt(V[3] * V[3] + V[4] * V[4] + V[5] * V[5]) + math.sqrt(
        V[0] * V[0] + V[1] * V[1] + V[2] * V[2]
    ) / scale
    if speed == 0.0:
        return
    z = np.zeros(nq)
    active = False
    for a in range(nq):
        mid = params[N_STATIC + 2 + a]
        r = params[N_STATIC + 2 + nq + a]
        if r <= 0.0:
            continue
        b = 2.0 * beta * r
        m = r - abs(q[a] - mid)
        if m < b:
            z[a] = -k * speed * math.copysign(r * (b - m) ** 2 / (b * b * b), q[a] - mid)
            active = True
    if not active:
        return
    Jz = J @ z
    correction = np.linalg.lstsq(J, Jz)[0]
    for a in range(nq):
        qd[a] += z[a] - correction[a]


@njit(cache=True)
def rates_kernel(
    kinds: NDArray[np.int64], static: FloatArray, R: FloatArray, x: FloatArray, V: FloatArray,
    geom_xmat: FloatArray, geom_xpos: FloatArray, body_xpos: FloatArray,
    finger_geoms: NDArray[np.int64], finger_bodies: NDArray[np.int64],
    jacp_body: FloatArray, jacr_body: FloatArray, dofs: NDArray[np.int64], eta: FloatArray,
    out: FloatArray, J: FloatArray, jacp: FloatArray, want_condition: bool,
    q: FloatArray | None = None,
) -> tuple[float, float]:  # pragma: no cover - compiled  # fmt: skip
    """Eqs. (3)-(6) for all contacts.

    A redundant hand (more joints than constraint rows) takes the pseudo-inverse solution
    of eq. (6) plus, when ``static[0, N_STATIC]`` (the null-space gain) is positive and
    ``q`` is given, a joint-limit avoiding motion in the null space of J_A (see
    :func:`nullspace_motion`).

    ``kinds`` (n, 3): object surface kind, finger surface kind, rolling flag; ``static``
    (n, 44): the two surfaces' parameters and placements (see :class:`ContactSystem`);
    MuJoCo's ``geom_xmat``, ``geom_xpos``, ``xpos`` with the contact geom / body ids, and
    ``mj_jacBody`` of each contact body. Fills ``out`` (n_joints + 29 n) with theta_dot,
    eta_dot (n, 5), then per contact point (3), R_Oi (9), R_Fi (9), gap, slip (2); ``J`` =
    J_A; ``jacp`` the contact point Jacobians. Returns (residual of eq. (6), cond(J_A) or 0
    when not wanted).
    """
    n = eta.shape[0]
    nq = dofs.shape[0]
    m = J.shape[0]
    qd = out[0:nq]
    ed = out[nq : nq + 5 * n].reshape(n, 5)
    geo = out[nq + 5 * n :].reshape(n, 24)
    rhs = np.empty(m)
    R_SO = np.empty((3, 3))
    p_SO = np.empty(3)
    R_SF = np.empty((3, 3))
    p_SF = np.empty(3)
    R_geom = np.empty((3, 3))
    cO = np.empty(3)
    cF = np.empty(3)
    frO = np.empty((3, 3))
    frF = np.empty((3, 3))
    R_Oi = np.empty((n, 3, 3))
    R_Fi = np.empty((3, 3))
    pO = np.empty(3)
    pF = np.empty(3)
    forms = np.empty((n, 2, 3, 2, 2))  # (object, finger) x (M, K, T-as-row) per contact
    GTV = np.empty((n, 3))
    JO = np.empty((n, 3, nq))
    jr = np.empty((n, 3, nq))
    TO = np.empty(2)
    TF = np.empty(2)
    row = 0
    for i in range(n):
        _surface_frames(static, i, R, x, geom_xmat, geom_xpos, finger_geoms[i], R_geom,
                        R_SO, p_SO, R_SF, p_SF)  # fmt: skip
        forms_kernel(kinds[i, 0], static[i, S_OBJECT:S_OBJECT_END], eta[i, 0:2], cO, frO,
                     forms[i, 0, 0], forms[i, 0, 1], TO)  # fmt: skip
        forms_kernel(kinds[i, 1], static[i, S_FINGER:S_FINGER_END], eta[i, 2:4], cF, frF,
                     forms[i, 1, 0], forms[i, 1, 1], TF)  # fmt: skip
        forms[i, 0, 2, 0, 0], forms[i, 0, 2, 0, 1] = TO[0], TO[1]
        forms[i, 1, 2, 0, 0], forms[i, 1, 2, 0, 1] = TF[0], TF[1]
        _frame_point(R_SO, p_SO, frO, cO, R_Oi[i], pO)
        _frame_point(R_SF, p_SF, frF, cF, R_Fi, pF)
        gap = 0.0
        for a in range(3):
            gap += (pO[a] - pF[a]) * R_Fi[a, 2]
            geo[i, a] = pO[a]
            for b in range(3):
                geo[i, 3 + 3 * a + b] = R_Oi[i, a, b]
                geo[i, 12 + 3 * a + b] = R_Fi[a, b]
        geo[i, 21] = gap
        bo = body_xpos[finger_bodies[i]]
        r0, r1, r2 = pO[0] - bo[0], pO[1] - bo[1], pO[2] - bo[2]
        for k in range(nq):
            col = dofs[k]
            a0, a1, a2 = jacr_body[i, 0, col], jacr_body[i, 1, col], jacr_body[i, 2, col]
            jr[i, 0, k], jr[i, 1, k], jr[i, 2, k] = a0, a1, a2
            jacp[i, 0, k] = jacp_body[i, 0, col] + a1 * r2 - a2 * r1
            jacp[i, 1, k] = jacp_body[i, 1, col] + a2 * r0 - a0 * r2
            jacp[i, 2, k] = jacp_body[i, 2, col] + a0 * r1 - a1 * r0
        d0, d1, d2 = pO[0] - x[0], pO[1] - x[1], pO[2] - x[2]
        v0 = V[0] + V[4] * d2 - V[5] * d1
        v1 = V[1] + V[5] * d0 - V[3] * d2
        v2 = V[2] + V[3] * d1 - V[4] * d0
        for a in range(3):
            GTV[i, a] = R_Oi[i, 0, a] * v0 + R_Oi[i, 1, a] * v1 + R_Oi[i, 2, a] * v2
            for k in range(nq):
                JO[i, a, k] = (R_Oi[i, 0, a] * jacp[i, 0, k] + R_Oi[i, 1, a] * jacp[i, 1, k]
                               + R_Oi[i, 2, a] * jacp[i, 2, k])  # fmt: skip
        first = 0 if kinds[i, 2] else 2
        for a in range(first, 3):
            rhs[row] = GTV[i, a]
            for k in range(nq):
                J[row, k] = JO[i, a, k]
            row += 1
    if m == nq:
        if not _solve_square(J, rhs, qd):
            qd[:] = np.nan
    else:
        qd[:] = np.linalg.lstsq(J, rhs)[0]
        if q is not None and m < nq and static.shape[1] > N_STATIC and static[0, N_STATIC] > 0:
            nullspace_motion(J, static[0], q, V, qd)
    residual = 0.0
    for r in range(m):
        acc = -rhs[r]
        for k in range(nq):
            acc += J[r, k] * qd[k]
        residual = max(residual, abs(acc))
    if not np.isfinite(residual):
        residual = np.inf
    condition = condition_kernel(J) if want_condition else 0.0
    vrel = np.empty(3)
    wrel = np.empty(3)
    wb = np.empty(3)
    for i in range(n):
        for a in range(3):
            acc = GTV[i, a]
            accw = V[3 + a]
            for k in range(nq):
                acc -= JO[i, a, k] * qd[k]
                accw -= jr[i, a, k] * qd[k]
            vrel[a] = acc
            wb[a] = accw
        for a in range(3):
            wrel[a] = R_Oi[i, 0, a] * wb[0] + R_Oi[i, 1, a] * wb[1] + R_Oi[i, 2, a] * wb[2]
        geo[i, 22] = 0.0 if kinds[i, 2] else vrel[0]
        geo[i, 23] = 0.0 if kinds[i, 2] else vrel[1]
        TO[0], TO[1] = forms[i, 0, 2, 0, 0], forms[i, 0, 2, 0, 1]
        TF[0], TF[1] = forms[i, 1, 2, 0, 0], forms[i, 1, 2, 0, 1]
        montana_kernel(forms[i, 0, 0], forms[i, 0, 1], TO, forms[i, 1, 0], forms[i, 1, 1], TF,
                       eta[i, 4], vrel, wrel, ed[i])  # fmt: skip
    return residual, condition


@njit(cache=True)
def geometry_kernel(
    kinds: NDArray[np.int64], static: FloatArray, R: FloatArray, x: FloatArray,
    geom_xmat: FloatArray, geom_xpos: FloatArray, finger_geoms: NDArray[np.int64],
    eta: FloatArray, gaps: FloatArray, iterations: int,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    """Move eta (in place) to the geometric contact near it; gaps := normal gaps [m].

    For a plane finger (the paper's plate) the object's point is the one whose normal opposes
    the plane's (inverse Gauss map), the plane's point the foot of the perpendicular from it;
    psi from
    the two frames. A curved finger's contact is solved by Newton on both chart points
    (``contact_newton_kernel``); a contact it cannot find gets an infinite gap.
    """
    n = eta.shape[0]
    R_SO = np.empty((3, 3))
    p_SO = np.empty(3)
    R_SF = np.empty((3, 3))
    p_SF = np.empty(3)
    R_geom = np.empty((3, 3))
    c = np.empty(3)
    frO = np.empty((3, 3))
    frF = np.empty((3, 3))
    FO = np.empty((3, 3))
    FF = np.empty((3, 3))
    pO = np.empty(3)
    pF = np.empty(3)
    M = np.empty((2, 2))
    K = np.empty((2, 2))
    T = np.empty(2)
    u = np.empty(2)
    nO = np.empty(3)
    local = np.empty(3)
    for i in range(n):
        _surface_frames(static, i, R, x, geom_xmat, geom_xpos, finger_geoms[i], R_geom,
                        R_SO, p_SO, R_SF, p_SF)  # fmt: skip
        if kinds[i, 1] != PLANE:
            # Curved finger: alternating projections diverge when the finger is more curved
            # than the object; Newton on both chart points (docs/surfaces.md).
            gap, its = contact_newton_kernel(
                kinds[i, 0], static[i, S_OBJECT:S_OBJECT_END], R_SO, p_SO,
                kinds[i, 1], static[i, S_FINGER:S_FINGER_END],
                R_SF, p_SF, eta[i], NEWTON_TOLERANCE,
            )  # fmt: skip
            gaps[i] = gap if its >= 0 else np.inf
            continue
        for _ in range(iterations):
            forms_kernel(kinds[i, 1], static[i, S_FINGER:S_FINGER_END], eta[i, 2:4], c, frF,
                         M, K, T)  # fmt: skip
            _frame_point(R_SF, p_SF, frF, c, FF, pF)
            for a in range(3):  # the object's normal in {S_O}: -(R_SO^T z_F)
                nO[a] = -(R_SO[0, a] * FF[0, 2] + R_SO[1, a] * FF[1, 2] + R_SO[2, a] * FF[2, 2])
            u[0], u[1] = eta[i, 0], eta[i, 1]
            align_kernel(kinds[i, 0], static[i, S_OBJECT:S_OBJECT_END], nO, u)
            eta[i, 0], eta[i, 1] = u[0], u[1]
            forms_kernel(kinds[i, 0], static[i, S_OBJECT:S_OBJECT_END], u, c, frO, M, K, T)
            _frame_point(R_SO, p_SO, frO, c, FO, pO)
            for a in range(3):  # the object's point in {S_F}
                local[a] = (R_SF[0, a] * (pO[0] - p_SF[0]) + R_SF[1, a] * (pO[1] - p_SF[1])
                            + R_SF[2, a] * (pO[2] - p_SF[2]))  # fmt: skip
            project_kernel(kinds[i, 1], static[i, S_FINGER:S_FINGER_END], local, u)
            eta[i, 2], eta[i, 3] = u[0], u[1]
        forms_kernel(kinds[i, 0], static[i, S_OBJECT:S_OBJECT_END], eta[i, 0:2], c, frO, M, K, T)
        _frame_point(R_SO, p_SO, frO, c, FO, pO)
        forms_kernel(kinds[i, 1], static[i, S_FINGER:S_FINGER_END], eta[i, 2:4], c, frF, M, K, T)
        _frame_point(R_SF, p_SF, frF, c, FF, pF)
        xy = FF[0, 0] * FO[0, 1] + FF[1, 0] * FO[1, 1] + FF[2, 0] * FO[2, 1]
        xx = FF[0, 0] * FO[0, 0] + FF[1, 0] * FO[1, 0] + FF[2, 0] * FO[2, 0]
        eta[i, 4] = math.atan2(-xy, xx)
        gaps[i] = (
            (pO[0] - pF[0]) * FF[0, 2] + (pO[1] - pF[1]) * FF[1, 2] + (pO[2] - pF[2]) * FF[2, 2]
        )


class KinematicRates:
    """One evaluation of eqs. (3)-(6) for all contacts at (t, theta, eta).

    Views of the kernel's flat output, made on access:
        qd: (n_joints,) theta_dot [rad/s]; eta_dot: (n_c, 5); ydot: both, flat, the
        derivative of the integrated state (theta, eta);
        points: (n_c, 3) contact points on the object, base frame [m];
        R_base_Oi, R_base_Fi: (n_c, 3, 3) contact frames;
        gaps: (n_c,) normal gaps [m]; slip: (n_c, 2) slip of sliding contacts in {Oi} [m/s].
    Attributes:
        J_A: (m, n_joints); residual: eq. (6) residual [m/s]; condition: cond(J_A) (0 if
        not computed); jacp: (n_c, 3, n_joints) contact point Jacobians at the contacts.
    """

    __slots__ = ("_out", "_n", "_nq", "J_A", "residual", "condition", "jacp")

    def __init__(
        self, out: FloatArray, n: int, nq: int, J_A: FloatArray, residual: float,
        condition: float, jacp: FloatArray,
    ) -> None:  # fmt: skip
        self._out, self._n, self._nq = out, n, nq
        self.J_A, self.residual, self.condition, self.jacp = J_A, residual, condition, jacp

    @property
    def qd(self) -> FloatArray:
        return self._out[0 : self._nq]

    @property
    def eta_dot(self) -> FloatArray:
        return self._out[self._nq : self._nq + 5 * self._n].reshape(self._n, 5)

    @property
    def ydot(self) -> FloatArray:
        return self._out[0 : self._nq + 5 * self._n]

    def _geo(self, a: int, b: int) -> FloatArray:
        return self._out[self._nq + 5 * self._n :].reshape(self._n, 24)[:, a:b]

    @property
    def points(self) -> FloatArray:
        return self._geo(0, 3)

    @property
    def R_base_Oi(self) -> FloatArray:
        return self._geo(3, 12).reshape(self._n, 3, 3)

    @property
    def R_base_Fi(self) -> FloatArray:
        return self._geo(12, 21).reshape(self._n, 3, 3)

    @property
    def gaps(self) -> FloatArray:
        return self._geo(21, 22)[:, 0]

    @property
    def slip(self) -> FloatArray:
        return self._geo(22, 24)


class ContactSystem:
    """The contact pairs of a configuration, packed for the compiled kernels.

    Evaluates eqs. (3)-(6) for all contacts at once (:meth:`rates`) and moves contact
    coordinates to the geometric contact (:meth:`project`). Per contact, ``kinds`` holds
    (object surface kind, finger surface kind, rolling) and ``static`` the object
    surface's parameters (10), its placement in {O} (R 9, p 3), the finger surface's
    parameters (10) and its placement in the contact geom's frame (R 9, p 3).
    """

    def __init__(self, hand: HandModel, contacts: tuple[ContactPair, ...]) -> None:
        self.contacts = contacts
        self.n_joints = hand.n_joints
        self.fingers_index = np.array([c.finger for c in contacts], dtype=np.int64)
        self.finger_geoms = np.asarray(hand.contact_geom_ids, dtype=np.int64)[self.fingers_index]
        self.finger_bodies = np.asarray(hand.contact_body_ids, dtype=np.int64)[self.fingers_index]
        self._identity = bool(np.array_equal(self.fingers_index, np.arange(hand.n_fingers)))
        self.kinds = np.array(
            [[c.object_surface.kind, c.finger_surface.kind, int(c.mode is ContactMode.ROLLING)]
             for c in contacts], dtype=np.int64,
        )  # fmt: skip
        self.static = np.array([
            np.concatenate((
                c.object_surface.params(), np.ravel(c.R_object_surface), c.p_object_surface,
                c.finger_surface.params(), np.ravel(c.R_contact_geom_surface),
                c.p_contact_geom_surface,
            )) for c in contacts
        ], dtype=np.float64)  # fmt: skip
        self.n_rows = sum(c.n_constraints for c in contacts)
        gain = float(getattr(hand, "nullspace_gain", 0.0))
        if gain > 0.0 and self.n_rows < hand.n_joints and len(contacts):
            # Row 0 carries the null-space parameters (nullspace_motion); other rows pad.
            lo, hi = hand.joint_range[:, 0], hand.joint_range[:, 1]
            finite = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
            mid = np.where(finite, 0.5 * (lo + hi), 0.0)
            half = np.where(finite, 0.5 * np.where(finite, hi - lo, 0.0), 0.0)
            extra = np.concatenate(
                ([gain, float(hand.object_radius)], mid, half, [NULLSPACE_BAND])
            )
            pad = np.zeros((len(contacts), extra.size))
            pad[0] = extra
            self.static = np.hstack((self.static, pad))
        self.chart_limits = np.array(
            [[c.object_surface.chart_limit(), c.finger_surface.chart_limit()] for c in contacts],
            dtype=np.float64,
        ).reshape(len(contacts), 2)
        # mj_jacBody of each contact's contact body, written by the compiled kernels: one
        # (3, nv) slab per contact, so any number of contacts per finger fits.
        nv = hand.model.nv
        self.jacp_body = np.zeros((len(contacts), 3, nv))
        self.jacr_body = np.zeros((len(contacts), 3, nv))

    def _finger_rows(self, jp: FloatArray, jr: FloatArray) -> tuple[FloatArray, FloatArray]:
        if self._identity:
            return jp, jr
        return jp[self.fingers_index], jr[self.fingers_index]

    def rates(
        self, hand: HandModel, R: FloatArray, x: FloatArray, V: FloatArray, q: FloatArray,
        eta: FloatArray, want_condition: bool = False,
    ) -> KinematicRates:  # fmt: skip
        """theta_dot (eq. (6)) and eta_dot (eq. (4)) at one state (sets the hand's state)."""
        hand.set_state(q, R, x)
        geom_xmat, geom_xpos, body_xpos, jp, jr = hand.finger_kinematics()
        n, nq = len(self.contacts), self.n_joints
        out = np.empty(nq + 29 * n)
        J = np.empty((self.n_rows, nq))
        jacp = np.empty((n, 3, nq))
        residual, condition = rates_kernel(
            self.kinds, self.static, R, x, V, geom_xmat, geom_xpos, body_xpos,
            self.finger_geoms, self.finger_bodies, *self._finger_rows(jp, jr),
            hand.hand_dof_indices, eta, out, J, jacp, want_condition,
            np.asarray(q, dtype=np.float64),
        )  # fmt: skip
        return KinematicRates(out, n, nq, J, float(residual), float(condition), jacp)

    def project(
        self, hand: HandModel, R: FloatArray, x: FloatArray, q: FloatArray, eta: FloatArray,
        iterations: int = 1,
    ) -> tuple[FloatArray, FloatArray]:  # fmt: skip
        """(eta at the geometric contact near ``eta``, normal gaps [m]); sets the hand's state."""
        hand.set_state(q, R, x)
        geom_xmat, geom_xpos, _, _, _ = hand.finger_kinematics(jacobians=False)
        eta = np.array(eta, dtype=np.float64)
        gaps = np.empty(len(self.contacts))
        geometry_kernel(
            self.kinds,
            self.static,
            R,
            x,
            geom_xmat,
            geom_xpos,
            self.finger_geoms,
            eta,
            gaps,
            iterations,
        )
        return eta, gaps


#: Most contact systems a hand keeps (its cache is emptied when full).
SYSTEMS_PER_HAND = 512

#: The contact systems built so far, per hand: (id of the contact-pair tuple, null-space
#: gain) -> (the tuple, its system). An entry holds its tuple, so the tuple's id is never
#: reused while cached; a hand's entries go with the hand.
_SYSTEMS: weakref.WeakKeyDictionary[
    HandModel, dict[tuple[int, float], tuple[tuple[ContactPair, ...], ContactSystem]]
] = weakref.WeakKeyDictionary()


def contact_system(hand: HandModel, contacts: tuple[ContactPair, ...]) -> ContactSystem:
    """The :class:`ContactSystem` of these contact pairs, built once per (hand, tuple, gain).

    The planner connects from the same configuration (the same ``contacts`` tuple) many
    times. A system carries the hand's null-space gain (:meth:`HandModel.set_nullspace_gain`),
    so a new gain builds new systems; everything else it reads of the hand is fixed.
    """
    cache = _SYSTEMS.get(hand)
    if cache is None:
        cache = _SYSTEMS[hand] = {}
    key = (id(contacts), float(getattr(hand, "nullspace_gain", 0.0)))
    hit = cache.get(key)
    if hit is not None and hit[0] is contacts:
        return hit[1]
    if len(cache) >= SYSTEMS_PER_HAND:
        cache.clear()
    system = ContactSystem(hand, contacts)
    cache[key] = (contacts, system)
    return system
