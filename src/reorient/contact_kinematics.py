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
from numpy.typing import NDArray

from reorient.surfaces import Surface, SurfaceForms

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
    R_psi = psi_rotation(psi)
    K_O = forms_object.curvature
    K_F_tilde = R_psi @ forms_finger.curvature @ R_psi
    rhs = np.array([-w[1], w[0]])
    v_t = v[0:2]
    K = K_O + K_F_tilde
    a = np.linalg.solve(K, rhs - K_F_tilde @ v_t)  # M_O xi_O_dot
    b = R_psi @ (v_t + a)  # M_F xi_F_dot
    M_O = forms_object.metric
    M_F = forms_finger.metric
    xi_O_dot = np.array([a[0] / M_O[0, 0], a[1] / M_O[1, 1]])
    xi_F_dot = np.array([b[0] / M_F[0, 0], b[1] / M_F[1, 1]])
    psi_dot = w[2] + float(forms_object.torsion @ a) + float(forms_finger.torsion @ b)
    return np.concatenate((xi_O_dot, xi_F_dot, [psi_dot]))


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
