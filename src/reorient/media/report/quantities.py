"""Quantities of a plan the figures draw: rotations, speeds, contact points in each finger
surface's chart, normals and force components, finger chains; and validate's checks."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.media.report._common import FINGER_COLORMAP, FINGER_COLOURS
from reorient.model.hand_model import HandModel
from reorient.model.renamed import renamed_function
from reorient.plans.plan_file import PlanFile
from reorient.plans.validation import CheckResult, surface_distance, validate_plan_file

FloatArray = NDArray[np.float64]


# ============================================================================ plan quantities
def object_rotations(plan: PlanFile) -> FloatArray:
    """Object orientations R_base_object of every sample, shape (N, 3, 3)."""
    return np.array([so3.quat_to_matrix(q) for q in plan.object_quat]).reshape(-1, 3, 3)


def segment_slices(plan: PlanFile) -> list[slice]:
    """Sample index ranges of each trajectory segment, in order."""
    seg = plan.segment
    if seg.size == 0:
        return []
    starts = [0, *(np.flatnonzero(np.diff(seg)) + 1).tolist()]
    ends = [*starts[1:], int(seg.size)]
    return [slice(a, b) for a, b in zip(starts, ends, strict=True)]


def subgoal_times(plan: PlanFile) -> FloatArray:
    """End time [s] of each segment, shape (n_segments,): the subgoals, the last is the goal."""
    return np.array([plan.t[s.stop - 1] for s in segment_slices(plan)], dtype=np.float64)


def equivalent_axis_speed(plan: PlanFile) -> FloatArray:
    """Angular velocity about each segment's equivalent axis k_E [rad/s], shape (N,).

    Within a segment from R_A, eq. (13) gives R(t) = R_A exp(skew(k_E) phi_E d(t)), so the
    rotation angle of R_A^T R(t) is phi_E d(t) and its time derivative is the angular velocity
    about k_E. It is computed here by finite differences (second order, one-sided at the ends)
    of the angles recovered from ``object_quat``, independently of the closed form.
    """
    R = object_rotations(plan)
    speed = np.zeros(plan.n_samples)
    for s in segment_slices(plan):
        R_A = R[s.start]
        angle = np.array([so3.rotation_angle(R_A.T @ Rk) for Rk in R[s]])
        t = plan.t[s]
        if t.size >= 3:
            speed[s] = np.gradient(angle, t, edge_order=2)
        elif t.size == 2 and t[1] > t[0]:
            speed[s] = (angle[1] - angle[0]) / (t[1] - t[0])
    return speed


def roll_pitch_yaw_deg(plan: PlanFile) -> FloatArray:
    """Roll, pitch, yaw of the object in the base frame [deg], unwrapped, shape (N, 3)."""
    R = object_rotations(plan)
    rpy = np.array([so3.roll_pitch_yaw(Rk) for Rk in R]).reshape(-1, 3)
    return np.degrees(np.unwrap(rpy, axis=0))


def finger_colours(n: int) -> list[str]:
    """One colour per finger: the paper's three for up to three fingers, else a colormap."""
    if n <= len(FINGER_COLOURS):
        return list(FINGER_COLOURS[:n])
    from matplotlib import colormaps
    from matplotlib.colors import to_hex

    cmap = colormaps[FINGER_COLORMAP]
    return [to_hex(cmap(k % cmap.N)) for k in range(n)]


def contact_finger_indices(plan: PlanFile, hand: HandModel) -> list[int]:
    """Index of the finger of each contact, from ``model.contact_geoms``."""
    names = list(hand.contact_geom_names)
    return [names.index(g) if g in names else j for j, g in enumerate(plan.model["contact_geoms"])]


def contact_points_in_fingers(plan: PlanFile, hand: HandModel) -> FloatArray:
    """Contact points in their finger geoms' frames [m], shape (N, n_contacts, 3).

    For each sample the hand is set to the sample's joint angles and object pose, then the
    base-frame contact point is mapped by the inverse of the contact geom's pose (for the
    paper's hand: the plate frame).
    """
    fingers = contact_finger_indices(plan, hand)
    R_all = object_rotations(plan)
    out = np.zeros_like(plan.contact_points)
    for n in range(plan.n_samples):
        hand.set_state(plan.q[n], R_all[n], plan.object_pos[n])
        for j, i in enumerate(fingers):
            R_base_geom, p_base_geom = hand.contact_geom_pose(i)
            out[n, j] = R_base_geom.T @ (plan.contact_points[n, j] - p_base_geom)
    return out


@dataclass(frozen=True)
class SurfaceChart:
    """How a finger surface's contact path is drawn flat (:func:`finger_chart`).

    Attributes:
        kind: the geom type name (``"box"``, ``"capsule"``, ...).
        x_label, y_label: axis labels of the chart's two coordinates.
        outline: closed or open polylines of the surface's features in chart coordinates
            (a plate's rectangle; a capsule's seams between side and ends), each (k, 2).
        scale: factor from the geom-frame point to the chart's unit (1e3: mm; 1: deg).
    """

    kind: str
    x_label: str
    y_label: str
    outline: tuple[FloatArray, ...]
    scale: float


def finger_chart(hand: HandModel, i: int) -> SurfaceChart:
    """The chart in which finger ``i``'s contact path is drawn, from its geom's type and size.

    * box (a plate): the contact face's plane, x along the link, y across it [mm];
    * capsule, cylinder: the side unrolled: along the axis z, around it ``r atan2(y, x)`` [mm]
      (a capsule's ends continue beyond the seams ``z = +-h``);
    * sphere, ellipsoid: longitude and latitude about the geom's z axis [deg].
    """
    g = int(hand.contact_geom_ids[i])
    kind = hand.description.fingers[i].contact_geom_type
    size = hand.model.geom_size[g].astype(np.float64)
    if kind == "box":
        hx, hy = 1e3 * size[0], 1e3 * size[1]
        rect = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy], [-hx, -hy]])
        return SurfaceChart(kind, "x along the link [mm]", "y across the link [mm]", (rect,),
                            1e3)
    if kind in ("capsule", "cylinder"):
        r, h = 1e3 * size[0], 1e3 * size[1]
        seams = tuple(np.array([[z, -math.pi * r], [z, math.pi * r]]) for z in (-h, h))
        return SurfaceChart(kind, "z along the axis [mm]", "around the axis r phi [mm]", seams,
                            1e3)
    return SurfaceChart(kind, "longitude [deg]", "latitude [deg]", (), 1.0)


def chart_coordinates(chart: SurfaceChart, hand: HandModel, i: int,
                      points_in_geom: FloatArray) -> FloatArray:
    """Chart coordinates of points given in finger ``i``'s geom frame, shape (..., 2)."""
    p = np.asarray(points_in_geom, dtype=np.float64)
    if chart.kind == "box":
        return chart.scale * p[..., 0:2]
    if chart.kind in ("capsule", "cylinder"):
        r = float(hand.model.geom_size[int(hand.contact_geom_ids[i]), 0])
        phi = np.arctan2(p[..., 1], p[..., 0])
        return np.stack((chart.scale * p[..., 2], chart.scale * r * phi), axis=-1)
    lon = np.degrees(np.arctan2(p[..., 1], p[..., 0]))
    lat = np.degrees(np.arctan2(p[..., 2], np.hypot(p[..., 0], p[..., 1])))
    return np.stack((lon, lat), axis=-1)


def object_normals(plan: PlanFile, hand: HandModel) -> FloatArray:
    """The object's outward unit normal at each contact point, base frame, shape (N, n_c, 3).

    From the object geom's implicit equation (:func:`reorient.plans.validation.surface_distance`).
    """
    m = hand.model
    g = hand.object_geom_id
    gtype, size = int(m.geom_type[g]), m.geom_size[g].astype(np.float64)
    R_body_geom = np.eye(3)
    mujoco.mju_quat2Mat(R_body_geom.reshape(9), m.geom_quat[g])
    p_body_geom = m.geom_pos[g].astype(np.float64)
    R_all = object_rotations(plan)
    out = np.zeros_like(plan.contact_points)
    for n in range(plan.n_samples):
        R_base_geom = R_all[n] @ R_body_geom
        p_base_geom = plan.object_pos[n] + R_all[n] @ p_body_geom
        for j in range(plan.contact_points.shape[1]):
            local = R_base_geom.T @ (plan.contact_points[n, j] - p_base_geom)
            out[n, j] = R_base_geom @ surface_distance(gtype, size, local)[1]
    return out


def contact_force_components(
    plan: PlanFile, hand: HandModel | None = None
) -> tuple[FloatArray, FloatArray]:
    """Normal and tangential parts of the contact forces [N], each shape (N, n_contacts).

    The normal is recomputed from the geometry: the object's inward normal at the contact
    point (for a sphere, the unit vector from the point to its centre), so ``f_n > 0`` is a
    push on the object and ``|f_t| <= mu f_n`` the friction cone. Without ``hand`` the
    object is taken to be a sphere about ``object_pos``.
    """
    if hand is None:
        inward = plan.object_pos[:, None, :] - plan.contact_points
        inward /= np.linalg.norm(inward, axis=2, keepdims=True)
    else:
        inward = -object_normals(plan, hand)
    f_n = np.einsum("nij,nij->ni", plan.contact_forces, inward)
    f_t = np.linalg.norm(plan.contact_forces - f_n[..., None] * inward, axis=2)
    return f_n, f_t


def finger_chain_bodies(hand: HandModel) -> list[list[int]]:
    """Per finger, the bodies its polyline passes: each joint's body root first, then the
    contact geom's body (ids; repeated bodies dropped)."""
    m = hand.model
    desc = hand.description
    out = []
    for f in desc.fingers:
        bodies: list[int] = []
        for j in f.joints:
            b = int(m.jnt_bodyid[desc.joints[j].joint_id])
            if b not in bodies:
                bodies.append(b)
        if f.link_body_id not in bodies:
            bodies.append(int(f.link_body_id))
        out.append(bodies)
    return out


def _finger_tip(hand: HandModel, i: int) -> FloatArray:
    """The polyline's last point: a plate's far end, else the contact geom's centre."""
    R_base_geom, p_base_geom = hand.contact_geom_pose(i)
    if hand.description.fingers[i].contact_geom_type == "box":
        size = hand.model.geom_size[int(hand.contact_geom_ids[i])]
        return p_base_geom + R_base_geom[:, 0] * float(size[0])  # type: ignore[no-any-return]
    return p_base_geom


def body_chains(plan: PlanFile, hand: HandModel) -> list[FloatArray]:
    """Polyline of each finger per sample [m], base frame: one array (N, k_i, 3) per finger.

    Points: the origins of the chain's bodies (its joints' bodies, root first, and the contact
    geom's body) and the tip (a plate's far end, else the contact geom's centre). For the
    paper's hand: links 1, 2, 3 and the plate's end.
    """
    R_all = object_rotations(plan)
    chains = finger_chain_bodies(hand)
    out = [np.zeros((plan.n_samples, len(b) + 1, 3)) for b in chains]
    for n in range(plan.n_samples):
        hand.set_state(plan.q[n], R_all[n], plan.object_pos[n])
        for i, bodies in enumerate(chains):
            out[i][n, :-1] = hand.data.xpos[bodies]
            out[i][n, -1] = _finger_tip(hand, i)
    return out


def contact_face_corners(plan: PlanFile, hand: HandModel) -> dict[int, FloatArray]:
    """Corners of each box contact geom's contact face per sample [m], base frame: finger ->
    shape (N, 4, 3).

    Only the fingers whose contact geom is a box (the paper's plates) have a face.
    """
    R_all = object_rotations(plan)
    boxes = [f.index for f in hand.description.fingers if f.contact_geom_type == "box"]
    local = {}
    for i in boxes:
        hx, hy, hz = hand.model.geom_size[int(hand.contact_geom_ids[i])]
        local[i] = np.array([[-hx, -hy, hz], [hx, -hy, hz], [hx, hy, hz], [-hx, hy, hz]])
    out = {i: np.zeros((plan.n_samples, 4, 3)) for i in boxes}
    for n in range(plan.n_samples):
        hand.set_state(plan.q[n], R_all[n], plan.object_pos[n])
        for i in boxes:
            R_base_contact_geom, p_base_contact_geom = hand.contact_geom_pose(i)
            out[i][n] = p_base_contact_geom + local[i] @ R_base_contact_geom.T
    return out


# ============================================================================ 0.1 names
# (reorient.model.renamed), for one release.
plate_indices = renamed_function("plate_indices", contact_finger_indices)
contact_points_in_plates = renamed_function("contact_points_in_plates", contact_points_in_fingers)
plate_faces = renamed_function("plate_faces", contact_face_corners)


# ============================================================================ checks
def validation_checks(plan: PlanFile) -> list[CheckResult]:
    """The checks of ``reorient validate`` on the plan (the one suite); empty without a
    trajectory."""
    if not plan.success or plan.n_samples == 0:
        return []
    return validate_plan_file(plan)
