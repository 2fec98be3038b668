"""Reports of plans: the paper's figures (Figs. 2, 11-15) and an interactive page (issue 6).

:func:`write_report` turns a ``reorient-plan`` file into ``out_dir/index.html`` (one
self-contained page that works offline: the plotly library is embedded in it) and the
figures as PNG files beside it:

* ``fig02_snapshots.png``: hand and object at C_init, at each subgoal and at the goal,
  rendered by MuJoCo offscreen from the model embedded in the plan (Figs. 2 and 13);
* ``fig11_orientation.png``: (a) angular velocity about each segment's equivalent axis,
  (b) roll, pitch and yaw of the object, subgoal times marked;
* ``fig12_contact_paths.png``: the contact points' paths on each plate (Figs. 12 and 14);
* ``fig15_gauss_sphere.png``: the Gauss spherical representation of the subgoals;
* ``forces.png`` and ``torques.png``: contact forces with the friction limit, joint torques
  with their limits;
* ``failures.png``: CONNECT failures by reason.

Any hand the planner takes is drawn (any number of fingers, joints per finger, contact geoms
and object geom), from the plan's hand description: finger links along each chain's bodies,
contact paths on each finger surface in that surface's own chart (a plate's face plane, a
capsule's or cylinder's unrolled side, a sphere's or ellipsoid's longitude and latitude),
one colour per finger (the paper's three colours for up to three fingers, then a colormap).
The checks shown are ``reorient validate``'s (:mod:`reorient.validation`): one suite.

Frames: ``base`` is the palm frame (MuJoCo's world frame); ``object`` the object frame at its
centre of mass; ``geom`` the frame of a finger's contact geom (for the paper's plate
``f{i}_plate``: local x along the link, y across it, z the plate normal, the contact face at
``z = size[2]``).

MuJoCo reads ``MUJOCO_GL`` when it is first imported; this module sets it to ``egl`` when it
is unset (``osmesa`` or ``glfw`` are honoured) and creates its offscreen OpenGL context from
that backend itself, so that rendering works whichever module imported ``mujoco`` first.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import base64  # noqa: E402
import html  # noqa: E402
import io  # noqa: E402
import math  # noqa: E402
import xml.etree.ElementTree as ET  # noqa: E402
from collections.abc import Callable, Iterator, Sequence  # noqa: E402
from contextlib import contextmanager  # noqa: E402
from dataclasses import dataclass, replace  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import IO, Any  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure as MplFigure  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from numpy.typing import ArrayLike, NDArray  # noqa: E402

from reorient import so3  # noqa: E402
from reorient.atomic_io import atomic_folder, atomic_write, check_writable  # noqa: E402
from reorient.errors import ReorientError  # noqa: E402
from reorient.hand_model import HandModel  # noqa: E402
from reorient.plan_file import PlanFile, read_plan  # noqa: E402
from reorient.validation import CheckResult, surface_distance, validate_plan_file  # noqa: E402

FloatArray = NDArray[np.float64]

#: Resolution of matplotlib figures [dots per inch]; sizes below are in inches.
DPI = 100
#: Size of one MuJoCo snapshot [px] (width, height).
SNAPSHOT_SIZE = (480, 400)
#: Colours of fingers 0, 1, 2 (as in the model) and of the object axes x, y, z; hands of more
#: fingers take theirs from :data:`FINGER_COLORMAP` (:func:`finger_colours`).
FINGER_COLOURS = ("#c0392b", "#2e8b3e", "#2f4fb5")
FINGER_COLORMAP = "tab10"
AXIS_COLOURS = ("#d62728", "#2ca02c", "#1f77b4")
#: At most this many frames in the interactive replay (samples are strided beyond it).
MAX_REPLAY_FRAMES = 200
#: The paper's section V results (20 trials, MATLAB on a 1.8 GHz Pentium IV).
PAPER_RESULTS: dict[str, Any] = {
    "success_rate_pct": 95.0,
    "wall_time_s": 41.5 * 60.0,
    "candidates": 111.4,
    "intermediate_subgoals": 4.5,
    "direct_connection": "never",
}

_RENDER_PREFIX = "_report_"


# ============================================================================ value types
@dataclass(frozen=True)
class FigureFile:
    """One PNG written by the report.

    Attributes:
        name: file name inside the report folder.
        path: full path of the file.
        width, height: size [px] of the PNG.
        title: short title shown above the picture.
        caption: what it shows (with the paper's figure number).
    """

    name: str
    path: Path
    width: int
    height: int
    title: str
    caption: str


@dataclass(frozen=True)
class ReportResult:
    """What :func:`build_report` wrote.

    Attributes:
        index: path of ``index.html``.
        figures: every PNG written, in page order.
        checks: the checks of ``reorient validate`` (:func:`reorient.validation.validate_plan_file`,
            the one suite), empty for an unsuccessful plan.
        validated: whether ``checks`` were computed (a plan with a trajectory).
        notes: remarks shown on the page (e.g. why snapshots are missing).
    """

    index: Path
    figures: tuple[FigureFile, ...]
    checks: tuple[CheckResult, ...]
    validated: bool
    notes: tuple[str, ...]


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


def plate_indices(plan: PlanFile, hand: HandModel) -> list[int]:
    """Index of the finger of each contact, from ``model.contact_geoms``."""
    names = list(hand.plate_geom_names)
    return [names.index(g) if g in names else j for j, g in enumerate(plan.model["contact_geoms"])]


def contact_points_in_fingers(plan: PlanFile, hand: HandModel) -> FloatArray:
    """Contact points in their finger geoms' frames [m], shape (N, n_contacts, 3).

    For each sample the hand is set to the sample's joint angles and object pose, then the
    base-frame contact point is mapped by the inverse of the contact geom's pose (for the
    paper's hand: the plate frame).
    """
    fingers = plate_indices(plan, hand)
    R_all = object_rotations(plan)
    out = np.zeros_like(plan.contact_points)
    for n in range(plan.n_samples):
        hand.set_state(plan.q[n], R_all[n], plan.object_pos[n])
        for j, i in enumerate(fingers):
            R_base_geom, p_base_geom = hand.plate_pose(i)
            out[n, j] = R_base_geom.T @ (plan.contact_points[n, j] - p_base_geom)
    return out


#: The paper's name of :func:`contact_points_in_fingers` (its fingers carry plates).
contact_points_in_plates = contact_points_in_fingers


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
    g = int(hand.plate_geom_ids[i])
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
        r = float(hand.model.geom_size[int(hand.plate_geom_ids[i]), 0])
        phi = np.arctan2(p[..., 1], p[..., 0])
        return np.stack((chart.scale * p[..., 2], chart.scale * r * phi), axis=-1)
    lon = np.degrees(np.arctan2(p[..., 1], p[..., 0]))
    lat = np.degrees(np.arctan2(p[..., 2], np.hypot(p[..., 0], p[..., 1])))
    return np.stack((lon, lat), axis=-1)


def object_normals(plan: PlanFile, hand: HandModel) -> FloatArray:
    """The object's outward unit normal at each contact point, base frame, shape (N, n_c, 3).

    From the object geom's implicit equation (:func:`reorient.validation.surface_distance`).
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
    R_base_geom, p_base_geom = hand.plate_pose(i)
    if hand.description.fingers[i].contact_geom_type == "box":
        size = hand.model.geom_size[int(hand.plate_geom_ids[i])]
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


def plate_faces(plan: PlanFile, hand: HandModel) -> dict[int, FloatArray]:
    """Corners of each plate's contact face per sample [m]: finger -> shape (N, 4, 3).

    Only the fingers whose contact geom is a box (plate) have a face.
    """
    R_all = object_rotations(plan)
    boxes = [f.index for f in hand.description.fingers if f.contact_geom_type == "box"]
    local = {}
    for i in boxes:
        hx, hy, hz = hand.model.geom_size[int(hand.plate_geom_ids[i])]
        local[i] = np.array([[-hx, -hy, hz], [hx, -hy, hz], [hx, hy, hz], [-hx, hy, hz]])
    out = {i: np.zeros((plan.n_samples, 4, 3)) for i in boxes}
    for n in range(plan.n_samples):
        hand.set_state(plan.q[n], R_all[n], plan.object_pos[n])
        for i in boxes:
            R_base_plate, p_base_plate = hand.plate_pose(i)
            out[i][n] = p_base_plate + local[i] @ R_base_plate.T
    return out


# ============================================================================ checks
def validation_checks(plan: PlanFile) -> list[CheckResult]:
    """The checks of ``reorient validate`` on the plan (the one suite); empty without a
    trajectory."""
    if not plan.success or plan.n_samples == 0:
        return []
    return validate_plan_file(plan)


# ============================================================================ PNG output
def _save_figure(fig: MplFigure, path: Path) -> tuple[int, int]:
    """Render a matplotlib figure to ``path`` atomically; returns its (width, height) [px]."""
    canvas = FigureCanvasAgg(fig)
    buffer = io.BytesIO()
    canvas.print_png(buffer)
    _write_bytes(path, buffer.getvalue())
    width, height = canvas.get_width_height()
    return int(width), int(height)


def _write_bytes(path: Path, data: bytes) -> None:
    def write(handle: IO[bytes]) -> None:
        handle.write(data)

    atomic_write(path, write, binary=True)


def _new_figure(width_in: float, height_in: float) -> MplFigure:
    return MplFigure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")


def _mark_subgoals(ax: Any, times: FloatArray) -> None:
    for k, t in enumerate(times):
        ax.axvline(t, color="0.55", lw=0.8, ls=":", zorder=0)
        label = "goal" if k == len(times) - 1 else f"S{k + 1}"
        ax.annotate(label, (t, 1.0), xycoords=("data", "axes fraction"), xytext=(0, 2),
                    textcoords="offset points", ha="center", va="bottom", fontsize=8,
                    color="0.35")


# ============================================================================ Fig. 11
def figure_orientation(plan: PlanFile) -> MplFigure:
    """Fig. 11: (a) angular velocity about the equivalent axis, (b) roll, pitch, yaw."""
    fig = _new_figure(8.0, 6.0)
    ax_a, ax_b = fig.subplots(2, 1, sharex=True)
    times = subgoal_times(plan)
    speed = equivalent_axis_speed(plan)
    for s in segment_slices(plan):
        ax_a.plot(plan.t[s], speed[s], color="k", lw=1.5)
    ax_a.set_ylabel(r"$\dot\phi$ about $\hat k_E$ [rad/s]")
    ax_a.set_title("(a) angular velocity about the equivalent axis", loc="left", fontsize=10,
                   pad=14)
    _mark_subgoals(ax_a, times)
    rpy = roll_pitch_yaw_deg(plan)
    for k, (label, style) in enumerate(zip(("roll", "pitch", "yaw"), ("-", "--", "-."),
                                           strict=True)):
        ax_b.plot(plan.t, rpy[:, k], ls=style, lw=1.5, color=AXIS_COLOURS[k], label=label)
    ax_b.set_ylabel("angle in the base frame [deg]")
    ax_b.set_xlabel("time [s]")
    ax_b.set_title("(b) roll, pitch and yaw of the object", loc="left", fontsize=10, pad=14)
    ax_b.legend(loc="best", fontsize=9)
    _mark_subgoals(ax_b, times)
    for ax in (ax_a, ax_b):
        ax.grid(True, alpha=0.3)
        ax.set_xlim(plan.t[0], plan.t[-1])
    return fig


# ============================================================================ Fig. 12 / 14
def figure_contact_paths(plan: PlanFile, hand: HandModel) -> MplFigure:
    """Figs. 12/14: each contact point's path on its finger surface, in that surface's chart.

    A plate: its face plane in the plate frame [mm], the face's rectangle drawn; a capsule or
    cylinder: its unrolled side [mm], the seams to a capsule's ends drawn; a sphere or
    ellipsoid: longitude and latitude [deg] (:func:`finger_chart`).
    """
    local = contact_points_in_fingers(plan, hand)
    fingers = plate_indices(plan, hand)
    colours = finger_colours(hand.n_fingers)
    ends = [s.stop - 1 for s in segment_slices(plan)]
    charts = [finger_chart(hand, i) for i in fingers]
    flat = all(c.kind == "box" for c in charts)
    fig = _new_figure(max(11.0, 3.4 * len(fingers)), 3.3)
    axes = np.atleast_1d(fig.subplots(1, len(fingers), sharey=flat))
    for j, (ax, i) in enumerate(zip(axes, fingers, strict=True)):
        chart = charts[j]
        if chart.kind == "box":
            hx, hy = chart.scale * hand.model.geom_size[int(hand.plate_geom_ids[i]), :2]
            ax.add_patch(_rectangle(hx, hy))
        else:
            for line in chart.outline:
                ax.plot(line[:, 0], line[:, 1], color="0.5", lw=1.0, ls="--")
        path = chart_coordinates(chart, hand, i, local[:, j])
        ax.plot(path[:, 0], path[:, 1], color=colours[i], lw=1.5, label="path")
        ax.plot(*path[0, :2], "o", ms=8, mfc="white", mec="k", label="start (C_init)")
        sub = path[ends[:-1]]
        ax.plot(sub[:, 0], sub[:, 1], "s", ms=6, mfc="0.6", mec="k", label="subgoal")
        for k, p in enumerate(sub):
            ax.annotate(str(k + 1), p[:2], xytext=(4, 4), textcoords="offset points", fontsize=8)
        ax.plot(*path[-1, :2], "*", ms=13, mfc="gold", mec="k", label="goal")
        if chart.kind == "box":
            ax.set_xlim(-1.1 * hx, 1.1 * hx)
            ax.set_ylim(-1.6 * hy, 1.6 * hy)
            ax.set_title(f"plate of finger {i} ({plan.model['contact_geoms'][j]})", fontsize=10)
        else:
            ax.set_title(f"{chart.kind} of finger {i} ({plan.model['contact_geoms'][j]})",
                         fontsize=10)
            ax.set_ylabel(chart.y_label)
        ax.set_aspect("equal") if chart.kind == "box" else ax.set_aspect("equal", "datalim")
        ax.set_xlabel(chart.x_label)
        ax.grid(True, alpha=0.3)
    if flat:
        axes[0].set_ylabel(charts[0].y_label)
    axes[0].legend(loc="lower left", fontsize=8, ncol=2)
    return fig


def _rectangle(hx: float, hy: float) -> Any:
    from matplotlib.patches import Rectangle

    return Rectangle((-hx, -hy), 2 * hx, 2 * hy, fill=True, fc="0.94", ec="k", lw=1.2)


# ============================================================================ Fig. 15
def _sphere_wireframe(ax: Any) -> None:
    u = np.linspace(0, 2 * np.pi, 37)
    v = np.linspace(0, np.pi, 19)
    x = np.outer(np.cos(u), np.sin(v))
    y = np.outer(np.sin(u), np.sin(v))
    z = np.outer(np.ones_like(u), np.cos(v))
    ax.plot_wireframe(x, y, z, color="0.8", lw=0.4, rstride=2, cstride=2)
    for k, label in enumerate(("x", "y", "z")):
        end = np.zeros(3)
        end[k] = 1.25
        ax.plot(*np.c_[np.zeros(3), end], color="0.4", lw=0.8)
        ax.text(*(1.32 * end), f"{label}$_U$", color="0.3", fontsize=9)


def _gauss_axes_3d(fig: MplFigure) -> Any:
    ax = fig.add_subplot(projection="3d")
    _sphere_wireframe(ax)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlim(-1.05, 1.05)
    ax.set_ylim(-1.05, 1.05)
    ax.set_zlim(-1.05, 1.05)
    ax.set_axis_off()
    ax.view_init(elev=22, azim=30)
    return ax


def figure_gauss_sphere(plan: PlanFile) -> MplFigure:
    """Fig. 15: the object frame's unit axes at each subgoal on the unit sphere, numbered.

    The plan's chain (0 = C_init, then the subgoals in order, G = the goal) is drawn large
    with the traced path of each axis; every other node of the search tree is a small dot.
    """
    fig = _new_figure(7.0, 7.0)
    ax = _gauss_axes_3d(fig)
    tree = [np.asarray(node["R"]) for node in plan.data["tree"]]
    chain = [np.asarray(node["R"]) for node in plan.data["subgoals"]]
    for k in range(3):
        pts = np.array([R[:, k] for R in tree]).reshape(-1, 3)
        ax.scatter(*pts.T, s=6, color=AXIS_COLOURS[k], alpha=0.25, depthshade=False)
    if plan.n_samples:
        R_all = object_rotations(plan)
        for k in range(3):
            ax.plot(*R_all[:, :, k].T, color=AXIS_COLOURS[k], lw=1.0, alpha=0.8)
    for k, name in enumerate(("x", "y", "z")):
        pts = np.array([R[:, k] for R in chain]).reshape(-1, 3)
        ax.scatter(*pts.T, s=28, color=AXIS_COLOURS[k], edgecolors="k", linewidths=0.5,
                   depthshade=False, label=f"object {name} axis at a subgoal")
        for n, p in enumerate(pts):
            text = "G" if plan.success and n == len(pts) - 1 and n > 0 else str(n)
            ax.text(*(1.07 * p), text, fontsize=8, ha="center", va="center")
    ax.scatter([], [], s=6, color="0.5", label="other tree nodes")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"Gauss spherical representation: {len(chain)} plan nodes "
                 f"(0 = C_init, G = goal), {len(tree)} tree nodes", fontsize=10)
    return fig


def figure_search_tree(plan: PlanFile) -> MplFigure:
    """Fig. 15-style picture of every node of the search tree, numbered in generation order.

    Each node's object z axis (large) and x, y axes (small) on the unit sphere; an arc joins
    each node's z axis to its parent's.
    """
    fig = _new_figure(7.0, 7.0)
    ax = _gauss_axes_3d(fig)
    tree = plan.data["tree"]
    Rs = [np.asarray(node["R"]) for node in tree]
    label_all = len(tree) <= 40
    for n, (node, R) in enumerate(zip(tree, Rs, strict=True)):
        parent = int(node["parent"])
        if parent >= 0:
            arc = _great_arc(Rs[parent][:, 2], R[:, 2])
            ax.plot(*arc.T, color="0.45", lw=0.7)
        for k in range(3):
            ax.scatter(*R[:, k], s=30 if k == 2 else 8, color=AXIS_COLOURS[k],
                       depthshade=False)
        if label_all or n == 0:
            ax.text(*(1.07 * R[:, 2]), str(n), fontsize=8)
    for k, name in enumerate(("x", "y", "z")):
        ax.scatter([], [], color=AXIS_COLOURS[k], label=f"object {name} axis")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"search tree: {len(tree)} nodes (0 = C_init), arcs to parents", fontsize=10)
    return fig


def _great_arc(a: FloatArray, b: FloatArray, n: int = 24) -> FloatArray:
    """Points along the shorter great circle arc between unit vectors a and b."""
    angle = math.acos(float(np.clip(a @ b, -1.0, 1.0)))
    if angle < 1e-9:
        return np.array([a, b])
    s = np.linspace(0.0, 1.0, n)[:, None]
    return (np.sin((1 - s) * angle) * a + np.sin(s * angle) * b) / math.sin(angle)


# ============================================================================ forces, torques
def figure_forces(plan: PlanFile, hand: HandModel) -> MplFigure:
    """Contact forces: normal f_n, tangential |f_t| and the friction limit mu f_n [N]."""
    f_n, f_t = contact_force_components(plan, hand)
    plates = plate_indices(plan, hand)
    colours = finger_colours(hand.n_fingers)
    mu = hand.friction
    fig = _new_figure(8.0, 2.3 * len(plates) + 0.6)
    axes = np.atleast_1d(fig.subplots(len(plates), 1, sharex=True))
    times = subgoal_times(plan)
    for j, (ax, i) in enumerate(zip(axes, plates, strict=True)):
        ax.plot(plan.t, f_n[:, j], color=colours[i], lw=1.6, label="normal $f_n$")
        ax.plot(plan.t, f_t[:, j], color="k", lw=1.2, ls="--", label=r"tangential $|f_t|$")
        ax.plot(plan.t, mu * f_n[:, j], color="0.5", lw=1.0, ls=":",
                label=rf"friction limit $\mu f_n$ ($\mu$ = {mu:g})")
        ax.set_ylabel(f"finger {i} [N]")
        ax.grid(True, alpha=0.3)
        _mark_subgoals(ax, times)
        ax.set_xlim(plan.t[0], plan.t[-1])
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside upper center", ncol=3,
               fontsize=9, title="contact forces of the fingers on the object",
               title_fontsize=10, frameon=False)
    axes[-1].set_xlabel("time [s]")
    return fig


def figure_torques(plan: PlanFile, hand: HandModel) -> MplFigure:
    """Joint torques [N m] of each finger against time, with the actuator limits."""
    n_f = hand.n_fingers
    fig = _new_figure(8.0, 2.3 * n_f + 0.6)
    axes = np.atleast_1d(fig.subplots(n_f, 1, sharex=True))
    n_k = max(len(j) for j in hand.finger_joints)
    styles = ("-", "--", "-.", ":")
    colours = ["#1b9e77", "#d95f02", "#7570b3"]
    if n_k > len(colours):
        from matplotlib import colormaps
        from matplotlib.colors import to_hex

        colours = [to_hex(colormaps["Dark2"](k % 8)) for k in range(n_k)]
    times = subgoal_times(plan)
    for i, ax in enumerate(axes):
        for k, j in enumerate(hand.finger_joints[i]):
            ax.plot(plan.t, plan.torques[:, j], ls=styles[k % len(styles)], color=colours[k],
                    lw=1.4, label=f"joint {k + 1}")
            limit = hand.torque_limit[j]
            if np.isfinite(limit):
                ax.axhline(limit, color=colours[k], lw=0.8, ls=":")
                ax.axhline(-limit, color=colours[k], lw=0.8, ls=":")
        ax.set_ylabel(f"finger {i} [N m]")
        ax.grid(True, alpha=0.3)
        _mark_subgoals(ax, times)
        ax.set_xlim(plan.t[0], plan.t[-1])
    fig.legend(*axes[int(np.argmax([len(j) for j in hand.finger_joints]))]
               .get_legend_handles_labels(), loc="outside upper center", ncol=min(n_k, 4),
               fontsize=9, title="joint driving torques (dotted: $\\pm$ actuator limit)",
               title_fontsize=10, frameon=False)
    axes[-1].set_xlabel("time [s]")
    return fig


def figure_failures(plan: PlanFile) -> MplFigure:
    """CONNECT calls that failed, by reason (from the plan's stats)."""
    failures: dict[str, int] = dict(plan.stats.get("failures", {}))
    fig = _new_figure(7.0, 3.2)
    ax = fig.subplots()
    items = sorted(failures.items(), key=lambda kv: kv[1])
    if items:
        ax.barh([k for k, _ in items], [v for _, v in items], color="0.45")
        for y, (_, v) in enumerate(items):
            ax.annotate(str(v), (v, y), xytext=(3, 0), textcoords="offset points",
                        va="center", fontsize=8)
    else:
        ax.text(0.5, 0.5, "no failed CONNECT call", ha="center", va="center",
                transform=ax.transAxes)
    ax.set_xlabel("number of CONNECT calls")
    ax.set_title(f"failed CONNECT calls by reason (of {plan.stats.get('connect_calls', '?')} "
                 "calls)", fontsize=10)
    ax.grid(True, axis="x", alpha=0.3)
    return fig


# ============================================================================ snapshots
def render_xml(xml: str, object_body: str, object_geom: str, size: tuple[int, int]) -> str:
    """The plan's MJCF with drawing aids for rendering (the plan itself is not changed).

    Adds a checkered texture on the object, three axis rods fixed to the object (x red,
    y green, z blue; no mass, no collisions), a light gradient sky, and an offscreen buffer
    of at least ``size`` = (width, height) pixels.

    Raises:
        ReorientError: the XML cannot be parsed or lacks the object body or geom.
    """
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise ReorientError(f"plan model XML does not parse: {exc}") from None
    body = root.find(f".//body[@name='{object_body}']")
    geom = root.find(f".//geom[@name='{object_geom}']")
    label = object_geom.removeprefix("body:")
    if geom is None and body is not None and label != object_geom and "#" in label:
        # An unnamed geom, labelled body:<body>#<k> by the hand description.
        owner, _, index = label.rpartition("#")
        geoms = body.findall("geom") if owner == object_body else []
        geom = geoms[int(index)] if index.isdigit() and int(index) < len(geoms) else None
    if body is None or geom is None:
        raise ReorientError(f"plan model has no body {object_body!r} or geom {object_geom!r}")
    asset = root.find("asset")
    if asset is None:
        asset = ET.SubElement(root, "asset")
    has_sky = any(t.get("type") == "skybox" for t in root.iter("texture"))
    if not has_sky:
        ET.SubElement(asset, "texture", type="skybox", builtin="gradient", rgb1="1 1 1",
                      rgb2="0.78 0.82 0.88", width="256", height="256")
    ET.SubElement(asset, "texture", name=f"{_RENDER_PREFIX}checker", type="cube",
                  builtin="checker", rgb1="0.96 0.84 0.35", rgb2="0.62 0.42 0.16",
                  width="128", height="128")
    ET.SubElement(asset, "material", name=f"{_RENDER_PREFIX}object",
                  texture=f"{_RENDER_PREFIX}checker", specular="0.2")
    geom.attrib.pop("rgba", None)
    geom.set("material", f"{_RENDER_PREFIX}object")
    radius = float((geom.get("size") or "0.1").split()[0])
    for k, colour in enumerate(("0.85 0.1 0.1 1", "0.1 0.7 0.1 1", "0.1 0.25 0.9 1")):
        end = np.zeros(3)
        end[k] = 1.45 * radius
        ET.SubElement(body, "geom", name=f"{_RENDER_PREFIX}axis{k}", type="capsule",
                      fromto="0 0 0 " + " ".join(f"{v:.6g}" for v in end),
                      size=f"{0.06 * radius:.6g}", rgba=colour, contype="0", conaffinity="0",
                      density="0", group="2")
    visual = root.find("visual")
    if visual is None:
        visual = ET.SubElement(root, "visual")
    glob = visual.find("global")
    if glob is None:
        glob = ET.SubElement(visual, "global")
    glob.set("offwidth", str(max(int(glob.get("offwidth", "640")), size[0])))
    glob.set("offheight", str(max(int(glob.get("offheight", "480")), size[1])))
    return ET.tostring(root, encoding="unicode")


def _gl_context_class() -> Any:
    """The GLContext class of the backend named by ``MUJOCO_GL`` (``egl`` when unset)."""
    backend = (os.environ.get("MUJOCO_GL") or "egl").strip().lower()
    if backend == "osmesa":
        from mujoco.osmesa import GLContext as OsmesaContext

        return OsmesaContext
    if backend == "glfw":
        from mujoco.glfw import GLContext as GlfwContext

        return GlfwContext
    from mujoco.egl import GLContext as EglContext

    return EglContext


class OffscreenRenderer:
    """MuJoCo offscreen rendering of a :class:`HandModel`'s current state.

    Reads the hand's ``model``/``data`` (set by :meth:`HandModel.set_state`) and only draws;
    it runs no ``mj_*`` computation.
    """

    def __init__(self, hand: HandModel, width: int, height: int) -> None:
        """Create the OpenGL context and MuJoCo's render context.

        Raises:
            RuntimeError: no OpenGL context can be made (no EGL/OSMesa available).
        """
        self.hand = hand
        self.width, self.height = width, height
        try:
            self._gl = _gl_context_class()(width, height)
            self._gl.make_current()
        except Exception as exc:  # the backends raise various errors
            raise RuntimeError(f"no offscreen OpenGL context: {exc}") from exc
        self._context = mujoco.MjrContext(hand.model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._scene = mujoco.MjvScene(hand.model, maxgeom=1000)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[2] = 1
        self.camera = mujoco.MjvCamera()

    def render(self) -> NDArray[np.uint8]:
        """The current state as an RGB image, shape (height, width, 3)."""
        self._gl.make_current()
        mujoco.mjv_updateScene(self.hand.model, self.hand.data, self._option, None,
                               self.camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        mujoco.mjr_render(viewport, self._scene, self._context)
        rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, viewport, self._context)
        return rgb[::-1].copy()

    def close(self) -> None:
        """Free MuJoCo's render context and the OpenGL context."""
        self._gl.make_current()
        self._context.free()
        self._gl.free()


@contextmanager
def offscreen(hand: HandModel, width: int, height: int) -> Iterator[OffscreenRenderer]:
    """An :class:`OffscreenRenderer`, closed on exit."""
    renderer = OffscreenRenderer(hand, width, height)
    try:
        yield renderer
    finally:
        renderer.close()


def snapshot_states(plan: PlanFile) -> list[tuple[str, FloatArray, FloatArray, FloatArray]]:
    """(title, q, R_base_object, p_base_object) of C_init, each subgoal and the goal."""
    chain = plan.data["subgoals"]
    times = subgoal_times(plan)
    states = []
    for n, node in enumerate(chain):
        if n == 0:
            title = "initial grasp C_init, t = 0 s"
        elif plan.success and n == len(chain) - 1:
            title = f"goal, t = {times[n - 1]:.1f} s"
        else:
            t = f", t = {times[n - 1]:.1f} s" if n - 1 < len(times) else ""
            title = f"subgoal {n}{t}"
        states.append((title, np.asarray(node["q"], dtype=np.float64),
                       np.asarray(node["R"], dtype=np.float64),
                       np.asarray(node["x"], dtype=np.float64)))
    return states


def render_snapshots(plan: PlanFile) -> list[tuple[str, NDArray[np.uint8]]]:
    """MuJoCo pictures of C_init, each subgoal and the goal, titled (Figs. 2 and 13)."""
    m = plan.model
    xml = render_xml(m["xml"], m["object_body"], m["object_geom"], SNAPSHOT_SIZE)
    hand = plan.hand("plan model (rendering copy)", xml)
    images = []
    with offscreen(hand, *SNAPSHOT_SIZE) as renderer:
        centre = np.asarray(plan.task["x_init"], dtype=np.float64)
        renderer.camera.lookat[:] = centre - np.array([0.0, 0.0, 0.09])
        renderer.camera.distance = 0.8
        if any(f.contact_geom_type != "box" for f in hand.description.fingers):
            # Another hand than the paper's: frame the object and the finger chains.
            q0, R0, p0 = snapshot_states(plan)[0][1:]
            hand.set_state(q0, R0, p0)
            bodies = [b for chain in finger_chain_bodies(hand) for b in chain]
            reach = float(np.max(np.linalg.norm(hand.data.xpos[bodies] - centre, axis=1)))
            renderer.camera.lookat[:] = centre
            renderer.camera.distance = 3.0 * max(reach, 1e-3)
        renderer.camera.elevation = -18.0
        renderer.camera.azimuth = 240.0
        for title, q, R, p in snapshot_states(plan):
            hand.set_state(q, R, p)
            images.append((title, renderer.render()))
    return images


def figure_snapshots(images: Sequence[tuple[str, NDArray[np.uint8]]]) -> MplFigure:
    """Figs. 2/13: the snapshots in a grid of up to four columns, titled."""
    n = len(images)
    cols = min(4, n)
    rows = math.ceil(n / cols)
    w_in = SNAPSHOT_SIZE[0] / DPI
    h_in = SNAPSHOT_SIZE[1] / DPI
    fig = MplFigure(figsize=(cols * w_in * 0.75, rows * (h_in * 0.75 + 0.3)), dpi=DPI,
                    layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    for ax, (title, image) in zip(axes, images, strict=False):
        ax.imshow(image)
        ax.set_title(title, fontsize=9)
    for ax in axes:
        ax.set_axis_off()
    fig.suptitle("object axes: x red, y green, z blue", fontsize=9, color="0.3")
    return fig


# ============================================================================ 3D replay
def _sphere_grid(n_u: int = 24, n_v: int = 13) -> FloatArray:
    """Unit sphere points in the object frame, shape (n_v, n_u, 3)."""
    u = np.linspace(0, 2 * np.pi, n_u)
    v = np.linspace(0, np.pi, n_v)
    return np.stack(
        [np.outer(np.sin(v), np.cos(u)), np.outer(np.sin(v), np.sin(u)),
         np.outer(np.cos(v), np.ones_like(u))], axis=-1,
    )  # fmt: skip


def _replay_frame_indices(n: int) -> list[int]:
    stride = max(1, math.ceil(n / MAX_REPLAY_FRAMES))
    idx = list(range(0, n, stride))
    if idx[-1] != n - 1:
        idx.append(n - 1)
    return idx


def _typed(values: ArrayLike) -> dict[str, str]:
    """A plotly.js typed array (float32, base64) of ``values``: compact and fast to parse."""
    arr = np.ascontiguousarray(np.asarray(values, dtype=np.float32))
    out = {"dtype": "f4", "bdata": base64.b64encode(arr.tobytes()).decode("ascii")}
    if arr.ndim > 1:
        out["shape"] = ", ".join(str(n) for n in arr.shape)
    return out


def _xyz(points: FloatArray) -> dict[str, dict[str, str]]:
    """``x``, ``y``, ``z`` typed arrays of points of shape (..., 3)."""
    return {"x": _typed(points[..., 0]), "y": _typed(points[..., 1]), "z": _typed(points[..., 2])}


def _lines(
    points: FloatArray, colour: str, width: float, name: str, **extra: Any
) -> dict[str, Any]:
    return {"type": "scatter3d", "mode": "lines", **_xyz(points), "name": name,
            "line": {"color": colour, "width": width}, **extra}


@dataclass(frozen=True)
class _ReplayData:
    """Per-sample geometry of the replay, base frame [m]."""

    chains: list[FloatArray]  # per finger (N, k_i, 3) finger polylines
    faces: dict[int, FloatArray]  # per plate finger (N, 4, 3) face corners
    R: FloatArray  # (N, 3, 3) object orientations
    centre: FloatArray  # (N, 3) object centres
    contacts: FloatArray  # (N, n_contacts, 3) contact points
    semi_axes: FloatArray  # (3,) the object geom's semi-axes (a sphere: r, r, r) [m]
    colours: tuple[str, ...]  # one per finger


def _replay_traces(d: _ReplayData, n: int, pattern: FloatArray, grid: FloatArray) -> list[Any]:
    """The moving traces of the replay at sample ``n`` (same order in every frame)."""
    out: list[dict[str, Any]] = []
    for i, chain in enumerate(d.chains):
        out.append({**_lines(chain[n], d.colours[i], 9, f"finger {i}"), "mode": "lines+markers",
                    "marker": {"size": 3, "color": "#333"}})
    for i, face in d.faces.items():
        out.append({"type": "mesh3d", **_xyz(face[n]), "i": [0, 0], "j": [1, 2],
                    "k": [2, 3], "color": d.colours[i], "opacity": 0.55, "flatshading": True,
                    "name": f"plate {i}", "hoverinfo": "skip"})
    surface = d.centre[n] + (grid * d.semi_axes) @ d.R[n].T
    out.append({"type": "surface", **_xyz(surface), "surfacecolor": _typed(pattern),
                "cmin": -1, "cmax": 1, "showscale": False, "opacity": 0.85,
                "colorscale": [[0, "#f0cf5a"], [1, "#a8702a"]], "name": "object",
                "hoverinfo": "skip"})
    for k, name in enumerate(("x", "y", "z")):
        rod = np.array([d.centre[n], d.centre[n] + 1.6 * d.semi_axes[k] * d.R[n][:, k]])
        out.append(_lines(rod, AXIS_COLOURS[k], 7, f"object {name} axis"))
    for j in range(d.contacts.shape[1]):
        out.append(_lines(d.contacts[: n + 1, j], "black", 4, "contact trace so far",
                          showlegend=j == 0, legendgroup="trace"))
    out.append({"type": "scatter3d", "mode": "markers", **_xyz(d.contacts[n]),
                "marker": {"size": 5, "color": "black"}, "name": "contact points"})
    return out


def replay_figure(plan: PlanFile, hand: HandModel) -> dict[str, Any]:
    """The interactive 3D replay: links, plates, sphere with its axes, contact traces.

    A plotly figure as a plain dict (``data``, ``layout``, ``frames``): one frame per shown
    sample; a slider scrubs the frames and Play/Pause buttons animate them. The sphere carries
    an octant pattern fixed to the object, so that its rotation is visible.
    """
    g = hand.object_geom_id
    size = hand.model.geom_size[g].astype(np.float64)
    kind = hand.description.object_geom_type
    semi_axes = size[:3].copy() if kind == "ellipsoid" else np.full(3, hand.object_radius)
    d = _ReplayData(body_chains(plan, hand), plate_faces(plan, hand), object_rotations(plan),
                    plan.object_pos, plan.contact_points, semi_axes,
                    tuple(finger_colours(hand.n_fingers)))
    grid = _sphere_grid()
    pattern = np.sign(grid[..., 0]) * np.sign(grid[..., 1]) * np.sign(grid[..., 2])
    idx = _replay_frame_indices(plan.n_samples)
    plates = plate_indices(plan, hand)
    static = [
        _lines(d.contacts[:, j], d.colours[plates[j]], 2, "whole contact path",
               opacity=0.6, showlegend=j == 0, legendgroup="path")
        for j in range(d.contacts.shape[1])
    ]
    first = _replay_traces(d, idx[0], pattern, grid)
    moving = list(range(len(first)))
    frames = [{"name": str(k), "data": _replay_traces(d, n, pattern, grid), "traces": moving}
              for k, n in enumerate(idx)]
    return {"data": first + static, "layout": _replay_layout(plan, d.chains, idx),
            "frames": frames}


def _replay_layout(plan: PlanFile, chains: list[FloatArray], idx: list[int]) -> dict[str, Any]:
    reach = float(np.max([np.max(np.linalg.norm(c - plan.object_pos[:, None], axis=2))
                          for c in chains]))  # fmt: skip
    margin = min(0.16, 1.2 * reach)  # the paper's hand: 0.16 m
    pts = np.concatenate([*(c.reshape(-1, 3) for c in chains), plan.object_pos + margin,
                          plan.object_pos - margin])
    centre = 0.5 * (pts.max(axis=0) + pts.min(axis=0))
    half = 0.5 * float((pts.max(axis=0) - pts.min(axis=0)).max()) * 1.05
    axis = {"showbackground": True, "backgroundcolor": "#f4f6f8"}
    scene = {
        "xaxis": {**axis, "range": [centre[0] - half, centre[0] + half], "title": "x [m]"},
        "yaxis": {**axis, "range": [centre[1] - half, centre[1] + half], "title": "y [m]"},
        "zaxis": {**axis, "range": [centre[2] - half, centre[2] + half], "title": "z [m]"},
        "aspectmode": "cube",
        "camera": {"eye": {"x": 1.4, "y": -1.2, "z": 0.7}},
    }
    animate = {"frame": {"duration": 0, "redraw": True}, "mode": "immediate",
               "transition": {"duration": 0}}
    steps = [{"method": "animate", "label": f"{plan.t[n]:.2f}", "args": [[str(k)], animate]}
             for k, n in enumerate(idx)]
    frame_ms = max(20, int(1000 * float(plan.t[idx[1]] - plan.t[idx[0]]))) if len(idx) > 1 else 50
    play = {"frame": {"duration": frame_ms, "redraw": True}, "fromcurrent": True,
            "transition": {"duration": 0}, "mode": "immediate"}
    return {
        "scene": scene,
        "height": 720,
        "margin": {"l": 0, "r": 0, "t": 40, "b": 0},
        "title": {"text": "replay of the plan (drag to rotate the view)", "x": 0.02},
        "legend": {"x": 0.0, "y": 0.95},
        "uirevision": "replay",
        "updatemenus": [{
            "type": "buttons", "direction": "left", "x": 0.02, "y": 0.02, "xanchor": "left",
            "yanchor": "bottom", "pad": {"r": 10, "t": 10},
            "buttons": [
                {"label": "Play", "method": "animate", "args": [None, play]},
                {"label": "Pause", "method": "animate", "args": [[None], animate]},
            ],
        }],
        "sliders": [{
            "active": 0, "steps": steps, "x": 0.18, "len": 0.8, "y": 0.02, "yanchor": "bottom",
            "currentvalue": {"prefix": "t = ", "suffix": " s", "visible": True},
            "pad": {"t": 10, "b": 10},
        }],
    }


def replay_html(plan: PlanFile, hand: HandModel) -> str:
    """The replay as an HTML fragment with plotly.js embedded (no network at view time)."""
    import plotly.io as pio

    fig = replay_figure(plan, hand)
    return str(pio.to_html(fig, include_plotlyjs=True, full_html=False, auto_play=False,
                           div_id="replay", validate=False,
                           config={"displaylogo": False, "responsive": True}))


# ============================================================================ HTML
_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1200px; margin: 1em auto; padding: 0 1em;
       color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.92em; }
td, th { border: 1px solid #ccc; padding: 3px 8px; text-align: left; }
th { background: #f0f0f0; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
.pass { color: #1a7f37; font-weight: bold; } .fail { color: #c62828; font-weight: bold; }
img { max-width: 100%; height: auto; } figure { margin: 1em 0; }
figcaption { font-size: 0.9em; color: #555; } .note { background: #fff6d6; padding: 0.5em; }
"""


def _table(rows: Sequence[Sequence[Any]], header: Sequence[str] | None = None) -> str:
    def cell(v: Any, tag: str = "td") -> str:
        if isinstance(v, float):
            return f'<{tag} class="num">{v:.4g}</{tag}>'
        if isinstance(v, int) and not isinstance(v, bool):
            return f'<{tag} class="num">{v}</{tag}>'
        return f"<{tag}>{html.escape(str(v))}</{tag}>"

    head = "<tr>" + "".join(cell(h, "th") for h in header) + "</tr>" if header else ""
    body = "".join("<tr>" + "".join(cell(v) for v in row) + "</tr>" for row in rows)
    return f"<table>{head}{body}</table>"


def _figure_html(f: FigureFile) -> str:
    return (f'<figure id="{html.escape(Path(f.name).stem)}"><img src="{html.escape(f.name)}" '
            f'width="{f.width}" height="{f.height}" alt="{html.escape(f.title)}">'
            f"<figcaption><b>{html.escape(f.title)}.</b> {html.escape(f.caption)}</figcaption>"
            "</figure>")


def _checks_html(checks: Sequence[CheckResult], source: str) -> str:
    rows = "".join(
        f"<tr><td>{html.escape(c.name)}</td><td class='num'>{c.worst:.4g}</td>"
        f"<td>{html.escape(c.unit)}</td>"
        f"<td>{'&lt;= ' + f'{c.limit:.3g}' if math.isfinite(c.limit) else 'not bounded'}</td>"
        f"<td class='{'pass' if c.passed else 'fail'}'>{'pass' if c.passed else 'FAIL'}</td>"
        f"<td>{html.escape(c.description)}{'; ' if c.detail else ''}"
        f"{html.escape(c.detail)}</td></tr>"
        for c in checks
    )
    return (f"<p>Checks computed by {html.escape(source)}.</p><table><tr><th>check</th>"
            "<th>worst value</th><th>unit</th><th>bound</th><th>result</th><th>what</th></tr>"
            f"{rows}</table>")


def _summary_html(plan: PlanFile) -> str:
    task = plan.task
    axis, angle = so3.axis_angle(np.asarray(task["R_init"]).T @ np.asarray(task["R_goal"]))
    task_rows = [
        ("goal rotation from R_init", f"{math.degrees(angle):.2f} deg about "
         f"[{', '.join(f'{v:.4f}' for v in axis)}] (object frame)"),
        ("x_init [m]", ", ".join(f"{v:.4f}" for v in task["x_init"])),
        ("x_goal [m]", ", ".join(f"{v:.4f}" for v in task["x_goal"])),
        ("phi_max [deg]", float(task["phi_max_deg"])),
        ("r_max [m]", float(task["r_max"])),
        ("segment time dT [s]", float(task["segment_time"])),
        ("sampler", task["sampler"]),
        ("max candidates", task["max_candidates"]),
        ("seed", task["seed"]),
        ("object body / geom", f"{plan.model['object_body']} / {plan.model['object_geom']}"),
        ("contact geoms", ", ".join(plan.model["contact_geoms"])),
    ]
    stats = plan.stats
    stat_rows = [(k, v if not isinstance(v, dict) else ", ".join(f"{a}: {b}" for a, b in v.items()))
                 for k, v in stats.items()]
    stat_rows += [("trajectory samples", plan.n_samples),
                  ("plan nodes (C_init, subgoals, goal)", len(plan.data["subgoals"]))]
    return ("<h3>task</h3>" + _table(task_rows, ("parameter", "value"))
            + "<h3>search statistics</h3>" + _table(stat_rows, ("statistic", "value")))


def _page(title: str, body: str) -> str:
    return (f"<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head>"
            f"<body>{body}</body></html>\n")


def _write_text(path: Path, text: str) -> None:
    def write(handle: IO[str]) -> None:
        handle.write(text)

    atomic_write(path, write)


# ============================================================================ entry points
def prepare_out_dir(out_dir: str | os.PathLike[str]) -> Path:
    """Create ``out_dir`` if needed and check that files can be written into it.

    Raises:
        ReorientError: the path is a file, cannot be created or is not writable.
    """
    folder = Path(out_dir)
    if folder.exists() and not folder.is_dir():
        raise ReorientError(f"cannot use {str(folder)!r} as output folder: it is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReorientError(
            f"cannot create output folder {str(folder)!r}: {exc.strerror or exc}"
        ) from None
    check_writable(folder / "index.html")
    return folder


FigureMaker = Callable[[], MplFigure]


def _figure_specs(plan: PlanFile, hand: HandModel) -> list[tuple[str, str, str, FigureMaker]]:
    """(file name, title, caption, maker) of each matplotlib figure of the plan."""
    if not plan.success or plan.n_samples == 0:
        return [
            ("fig15_search_tree.png", "Search tree (Fig. 15 style)",
             "Every node of the search tree: the object frame's unit axes on the unit sphere, "
             "numbered in generation order, arcs from each node's z axis to its parent's.",
             lambda: figure_search_tree(plan)),
            ("failures.png", "Failed CONNECT calls", "Why CONNECT calls failed, by reason.",
             lambda: figure_failures(plan)),
        ]
    return [
        ("fig11_orientation.png", "Fig. 11: object orientation",
         "(a) Angular velocity about each segment's equivalent axis k_E (finite differences of "
         "the planned orientations); (b) roll, pitch and yaw of the object in the base frame "
         "(R = Rz(yaw) Ry(pitch) Rx(roll)). Dotted lines: arrival at subgoal S1, S2, ... and at "
         "the goal.", lambda: figure_orientation(plan)),
        ("fig12_contact_paths.png", "Figs. 12/14: contact paths on the plates",
         _contact_paths_caption(hand),
         lambda: figure_contact_paths(plan, hand)),
        ("fig15_gauss_sphere.png", "Fig. 15: Gauss spherical representation of the subgoals",
         "Where each unit axis of the object frame meets the unit sphere at each node of the "
         "plan (0 = C_init, numbers = subgoals in order, G = goal), with the axes' traced "
         "paths; small dots are the other nodes of the search tree.",
         lambda: figure_gauss_sphere(plan)),
        ("forces.png", "Contact forces",
         f"Normal force (along the inward {hand.description.object_geom_type} normal, "
         "recomputed from the geometry), "
         "tangential force magnitude and the friction limit mu f_n for each finger.",
         lambda: figure_forces(plan, hand)),
        ("torques.png", "Joint torques",
         "Driving torque of each joint; dotted lines at the actuator limits.",
         lambda: figure_torques(plan, hand)),
        ("failures.png", "Failed CONNECT calls", "Why CONNECT calls failed, by reason.",
         lambda: figure_failures(plan)),
    ]


def _contact_paths_caption(hand: HandModel) -> str:
    kinds = {f.contact_geom_type for f in hand.description.fingers}
    if kinds == {"box"}:
        hx, hy = 2e3 * hand.plate_half_size[0], 2e3 * hand.plate_half_size[1]
        return ("Each contact point's path on the contact face of its finger's third link, in "
                "the plate frame (x along the link, y across it); the rectangle is the plate "
                f"face ({hx:.0f} x {hy:.0f} mm).")
    return ("Each contact point's path on its finger's contact surface, in that surface's "
            "own chart: a plate's face plane (its rectangle drawn), a capsule's or cylinder's "
            "side unrolled (z along the axis, r phi around it; dashed: the seams to a "
            "capsule's hemispherical ends), a sphere's or ellipsoid's longitude and latitude.")


def _write_snapshots(plan: PlanFile, folder: Path) -> tuple[list[FigureFile], list[str]]:
    try:
        images = render_snapshots(plan)
    except RuntimeError as exc:
        return [], [f"Snapshots were not rendered: {exc} (set MUJOCO_GL=egl or osmesa)."]
    path = folder / "fig02_snapshots.png"
    fig = figure_snapshots(images)
    width, height = _save_figure(fig, path)
    caption = ("Hand and object at the initial grasp, at each subgoal and at the goal, rendered "
               "by MuJoCo from the plan's model; the object carries a checker texture and its "
               "x (red), y (green) and z (blue) axes.")
    if not plan.success:
        caption = "The initial grasp C_init (no plan was found)."
    return [FigureFile(path.name, path, width, height, "Figs. 2/13: snapshots", caption)], []


def build_report(
    plan_path: str | os.PathLike[str], out_dir: str | os.PathLike[str], simulate: bool = True
) -> ReportResult:
    """Write the report of a plan file into ``out_dir`` (see the module docstring).

    The plan and the output folder are checked before anything is written; every file is
    written atomically, ``index.html`` last.

    Args:
        plan_path: a ``reorient-plan`` v1 file.
        out_dir: output folder, created when missing.
        simulate: execute a successful plan in MuJoCo's physics (:mod:`reorient.simulation`)
            and add the planned vs simulated orientation error against time.

    Raises:
        PlanFileError: the plan file is missing, truncated or of another version.
        ReorientError: the output folder cannot be written, or the plan's model is malformed.
    """
    path = Path(plan_path)
    plan = read_plan(path)
    hand = plan.hand(f"embedded in {path}")
    final = Path(out_dir)
    with atomic_folder(final) as folder:  # a temporary folder, moved into place at the end
        figures, notes = _write_snapshots(plan, folder)
        for name, title, caption, make in _figure_specs(plan, hand):
            target = folder / name
            width, height = _save_figure(make(), target)
            figures.append(FigureFile(name, target, width, height, title, caption))
        if simulate and plan.success and plan.n_samples:
            figures.append(_simulation_figure(plan, folder))
        validated = validation_checks(plan)
        _write_text(folder / "index.html",
                    _plan_page(plan, path, figures, validated, notes, hand))
    moved = [replace(f, path=final / f.name) for f in figures]
    return ReportResult(final / "index.html", tuple(moved), tuple(validated),
                        bool(validated), tuple(notes))


def _simulation_figure(plan: PlanFile, folder: Path) -> FigureFile:
    """Run the plan in MuJoCo's simulator and draw its orientation error beside the plan's."""
    from reorient.simulation import plot_orientation_error, simulate_plan

    result = simulate_plan(plan)
    target = folder / "simulation_orientation_error.png"
    plot_orientation_error(result, plan, target)
    header = target.read_bytes()[16:24]
    width, height = int.from_bytes(header[0:4], "big"), int.from_bytes(header[4:8], "big")
    data = result.to_dict()
    caption = (
        "Orientation error to R_goal against time, planned and executed in MuJoCo's physics "
        f"(feedforward torques + joint PD): final error {data['final_orientation_error_deg']:.3f}"
        f" deg, {1000 * data['final_position_error_m']:.2f} mm; largest slip "
        f"{1000 * data['max_slip_speed_m_s']:.2f} mm/s; dropped: {data['dropped']}."
    )
    return FigureFile(target.name, target, width, height, "Executed in MuJoCo's physics", caption)


def write_report(plan_path: str | os.PathLike[str], out_dir: str | os.PathLike[str]) -> Path:
    """Write ``out_dir/index.html`` and the PNGs of a plan; returns the page's path.

    See :func:`build_report` for the checks and errors.
    """
    return build_report(plan_path, out_dir).index


def _plan_page(plan: PlanFile, path: Path, figures: Sequence[FigureFile],
               checks: Sequence[CheckResult],
               notes: Sequence[str], hand: HandModel) -> str:
    status = ("plan found" if plan.success else "no plan found within the candidate limit")
    parts = [f"<h1>reorient plan report: {html.escape(path.name)} ({status})</h1>"]
    parts += [f"<p class='note'>{html.escape(n)}</p>" for n in notes]
    if not plan.success:
        parts.append("<p class='note'>The search failed: the file holds C_init, the search "
                     "tree and the statistics, but no trajectory. The pictures show the tree.</p>")
    parts.append("<h2>Summary</h2>" + _summary_html(plan))
    if checks:
        valid = all(c.passed for c in checks)
        parts.append("<h3>validity checks (reorient validate)</h3>"
                     + f"<p class='{'pass' if valid else 'fail'}'>"
                     + f"{'VALID' if valid else 'INVALID'} "
                     + f"({sum(c.passed for c in checks)}/{len(checks)} checks passed)</p>"
                     + _checks_html(checks, "reorient validate (reorient.validation), from the "
                                    "plan file and the model embedded in it"))
    parts.append("<h2>Figures</h2>" + "".join(_figure_html(f) for f in figures))
    if plan.success and plan.n_samples:
        parts.append("<h2>Interactive replay</h2><p>Play/Pause animate the plan; the slider "
                     "scrubs through time; drag the view to rotate it.</p>")
        parts.append(replay_html(plan, hand))
    return _page(f"reorient report: {path.name}", "".join(parts))


# ============================================================================ benchmarks
BENCH_HISTOGRAMS = "bench_histograms.png"


def _scenario_rows(results: Sequence[dict[str, Any]]) -> list[list[Any]]:
    scenarios = list(dict.fromkeys(str(r["scenario"]) for r in results))
    rows: list[list[Any]] = []
    for name in scenarios:
        trials = [r for r in results if str(r["scenario"]) == name]
        ok = [r for r in trials if r["success"]]

        def mean(key: str, group: list[dict[str, Any]] = ok) -> Any:
            return float(np.mean([float(r[key]) for r in group])) if group else "-"

        direct = sum(bool(r["direct_connection"]) for r in trials)
        rows.append([name, len(trials), 100.0 * len(ok) / len(trials), mean("wall_time_s"),
                     mean("candidates"), mean("intermediate_subgoals"),
                     f"{direct} of {len(trials)}"])
    return rows


def figure_bench_histograms(results: Sequence[dict[str, Any]]) -> MplFigure:
    """Histograms of wall time, candidates and intermediate subgoals, one colour per scenario.

    Wall time and candidates are over all trials; intermediate subgoals over successful ones.
    """
    scenarios = list(dict.fromkeys(str(r["scenario"]) for r in results))
    fig = _new_figure(12.0, 4.0)
    axes = fig.subplots(1, 3)
    keys = (("wall_time_s", "wall time per trial [s]", False),
            ("candidates", "subgoal candidates per trial", False),
            ("intermediate_subgoals", "intermediate subgoals of the plan", True))
    for ax, (key, label, only_ok) in zip(axes, keys, strict=True):
        values = [np.array([float(r[key]) for r in results
                            if str(r["scenario"]) == s and (r["success"] or not only_ok)])
                  for s in scenarios]
        joined = np.concatenate(values) if values else np.zeros(0)
        if joined.size:
            integer = key != "wall_time_s"
            bins: Any = (np.arange(joined.min() - 0.5, joined.max() + 1.5)
                         if integer and joined.max() - joined.min() < 30 else 15)
            ax.hist(values, bins=bins, label=scenarios, histtype="bar", alpha=0.85)
        if key in PAPER_RESULTS and key != "wall_time_s":
            ax.axvline(float(PAPER_RESULTS[key]), color="k", ls="--", lw=1.2,
                       label=f"paper's mean ({PAPER_RESULTS[key]})")
        ax.yaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel(label)
        ax.set_ylabel("trials")
        ax.grid(True, alpha=0.3)
    for ax in axes:
        ax.legend(fontsize=8, title="scenario", title_fontsize=8)
    fig.suptitle("benchmark trials (wall time and candidates: all trials; subgoals: successful "
                 "trials)", fontsize=11)
    return fig


def bench_report(results: list[dict[str, Any]], out_dir: str | os.PathLike[str]) -> Path:
    """Write the benchmark page: trials table beside the paper's numbers, and histograms.

    Args:
        results: one dict per trial with keys ``scenario`` (str), ``seed``, ``success``,
            ``wall_time_s``, ``candidates``, ``intermediate_subgoals``, ``direct_connection``.
        out_dir: output folder, created when missing.

    Returns:
        The path of ``out_dir/index.html``; ``bench_histograms.png`` is written beside it.

    Raises:
        ReorientError: no results, a trial lacks a key, or the folder cannot be written.
    """
    keys = ("scenario", "seed", "success", "wall_time_s", "candidates",
            "intermediate_subgoals", "direct_connection")
    if not results:
        raise ReorientError("bench report: no trial results")
    for n, r in enumerate(results):
        missing = [k for k in keys if k not in r]
        if missing:
            raise ReorientError(f"bench report: trial {n} lacks {', '.join(missing)}")
    folder = prepare_out_dir(out_dir)
    png = folder / BENCH_HISTOGRAMS
    width, height = _save_figure(figure_bench_histograms(results), png)
    paper = ["paper (MATLAB, 1.8 GHz Pentium IV)", 20, PAPER_RESULTS["success_rate_pct"],
             PAPER_RESULTS["wall_time_s"], PAPER_RESULTS["candidates"],
             PAPER_RESULTS["intermediate_subgoals"], PAPER_RESULTS["direct_connection"]]
    header = ("scenario", "trials", "success [%]", "mean wall time [s]", "mean candidates",
              "mean intermediate subgoals", "direct connection feasible")
    trial_rows = [[str(r["scenario"]), int(r["seed"]), "yes" if r["success"] else "no",
                   float(r["wall_time_s"]), int(r["candidates"]),
                   int(r["intermediate_subgoals"]) if r["success"] else "-",
                   "yes" if r["direct_connection"] else "no"] for r in results]
    figure = FigureFile(png.name, png, width, height, "Distributions over the trials",
                        "Wall time and candidates over all trials; intermediate subgoals over "
                        "the successful ones.")
    body = ("<h1>reorient benchmark</h1><h2>Results beside the paper</h2>"
            "<p>Means of wall time, candidates and intermediate subgoals are over successful "
            "trials. The paper's wall time (41.5 min) is MATLAB on a 1.8 GHz Pentium IV.</p>"
            + _table([paper, *_scenario_rows(results)], header)
            + "<h2>Histograms</h2>" + _figure_html(figure)
            + "<h2>Trials</h2>"
            + _table(trial_rows, ("scenario", "seed", "success", "wall time [s]", "candidates",
                                  "intermediate subgoals", "direct connection")))
    index = folder / "index.html"
    _write_text(index, _page("reorient benchmark", body))
    return index
