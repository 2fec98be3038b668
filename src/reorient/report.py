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

Frames: ``base`` is the palm frame (MuJoCo's world frame); ``object`` the object frame at the
sphere's centre; ``plate`` the frame of plate geom ``f{i}_plate``: local x along the link,
y across it, z the plate normal, the contact face at ``z = plate_half_size[2]``.

MuJoCo reads ``MUJOCO_GL`` when it is first imported; this module sets it to ``egl`` when it
is unset (``osmesa`` or ``glfw`` are honoured) and creates its offscreen OpenGL context from
that backend itself, so that rendering works whichever module imported ``mujoco`` first.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import base64  # noqa: E402
import html  # noqa: E402
import importlib  # noqa: E402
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

FloatArray = NDArray[np.float64]

#: Resolution of matplotlib figures [dots per inch]; sizes below are in inches.
DPI = 100
#: Size of one MuJoCo snapshot [px] (width, height).
SNAPSHOT_SIZE = (480, 400)
#: Colours of fingers 0, 1, 2 (as in the model) and of the object axes x, y, z.
FINGER_COLOURS = ("#c0392b", "#2e8b3e", "#2f4fb5")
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
class CheckResult:
    """A validity check of the plan with its worst value over the trajectory.

    Attributes:
        name: short name of the check.
        worst: worst value found (in ``unit``); NaN if not computable.
        limit: the bound it is compared to, as text (e.g. ``"<= 1"``).
        unit: unit of ``worst``.
        passed: whether the worst value satisfies the bound.
        description: what is measured.
    """

    name: str
    worst: float
    limit: str
    unit: str
    passed: bool
    description: str


@dataclass(frozen=True)
class ReportResult:
    """What :func:`build_report` wrote.

    Attributes:
        index: path of ``index.html``.
        figures: every PNG written, in page order.
        checks: the checks of ``reorient validate`` (:mod:`reorient.validation`) when that
            module is present, then the report's own worst values (:func:`trajectory_checks`).
        validated: whether ``checks`` include those of :mod:`reorient.validation`.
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


def plate_indices(plan: PlanFile, hand: HandModel) -> list[int]:
    """Index of the plate (finger) of each contact, from ``model.contact_geoms``."""
    names = list(hand.plate_geom_names)
    return [names.index(g) if g in names else j for j, g in enumerate(plan.model["contact_geoms"])]


def contact_points_in_plates(plan: PlanFile, hand: HandModel) -> FloatArray:
    """Contact points in their plates' frames [m], shape (N, n_contacts, 3).

    For each sample the hand is set to the sample's joint angles and object pose, then the
    base-frame contact point is mapped by the inverse of the plate's pose.
    """
    plates = plate_indices(plan, hand)
    R_all = object_rotations(plan)
    out = np.zeros_like(plan.contact_points)
    for n in range(plan.n_samples):
        hand.set_state(plan.q[n], R_all[n], plan.object_pos[n])
        for j, i in enumerate(plates):
            R_base_plate, p_base_plate = hand.plate_pose(i)
            out[n, j] = R_base_plate.T @ (plan.contact_points[n, j] - p_base_plate)
    return out


def contact_force_components(plan: PlanFile) -> tuple[FloatArray, FloatArray]:
    """Normal and tangential parts of the contact forces [N], each shape (N, n_contacts).

    The normal is recomputed from the geometry: for the sphere it is the unit vector from
    the contact point to the object's centre (pointing into the object), so ``f_n > 0`` is a
    push on the object and ``|f_t| <= mu f_n`` the friction cone.
    """
    inward = plan.object_pos[:, None, :] - plan.contact_points
    inward /= np.linalg.norm(inward, axis=2, keepdims=True)
    f_n = np.einsum("nij,nij->ni", plan.contact_forces, inward)
    f_t = np.linalg.norm(plan.contact_forces - f_n[..., None] * inward, axis=2)
    return f_n, f_t


def body_chains(plan: PlanFile, hand: HandModel) -> FloatArray:
    """Polyline of each finger per sample [m], base frame, shape (N, n_fingers, 4, 3).

    Points: the origins of links 1, 2, 3 (the joints) and the far end of the plate.
    """
    R_all = object_rotations(plan)
    m = hand.model
    ids = [
        [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"f{i}_link{k}") for k in (1, 2, 3)]
        for i in range(hand.n_fingers)
    ]
    out = np.zeros((plan.n_samples, hand.n_fingers, 4, 3))
    for n in range(plan.n_samples):
        hand.set_state(plan.q[n], R_all[n], plan.object_pos[n])
        for i in range(hand.n_fingers):
            for k, bid in enumerate(ids[i]):
                out[n, i, k] = hand.data.xpos[bid]
            R_base_plate, p_base_plate = hand.plate_pose(i)
            out[n, i, 3] = p_base_plate + R_base_plate[:, 0] * hand.plate_half_size[0]
    return out


def plate_faces(plan: PlanFile, hand: HandModel) -> FloatArray:
    """Corners of each plate's contact face per sample [m], shape (N, n_fingers, 4, 3)."""
    R_all = object_rotations(plan)
    hx, hy, hz = hand.plate_half_size
    local = np.array([[-hx, -hy, hz], [hx, -hy, hz], [hx, hy, hz], [-hx, hy, hz]])
    out = np.zeros((plan.n_samples, hand.n_fingers, 4, 3))
    for n in range(plan.n_samples):
        hand.set_state(plan.q[n], R_all[n], plan.object_pos[n])
        for i in range(hand.n_fingers):
            R_base_plate, p_base_plate = hand.plate_pose(i)
            out[n, i] = p_base_plate + local @ R_base_plate.T
    return out


# ============================================================================ checks
def _check(name: str, worst: float, limit: str, unit: str, ok: bool, text: str) -> CheckResult:
    return CheckResult(name, float(worst), limit, unit, bool(ok), text)


def trajectory_checks(plan: PlanFile, hand: HandModel) -> list[CheckResult]:
    """Simple validity checks computed from the plan file and its model.

    Args:
        plan: a plan with a non-empty trajectory.
        hand: the plan's model.

    Returns:
        Checks of torque limits, normal forces, friction cones, joint ranges, contacts inside
        the plates, tangency of plate and sphere, and the start and goal poses.
    """
    mu = hand.friction
    f_n, f_t = contact_force_components(plan)
    ratio = np.abs(plan.torques) / hand.torque_limit
    lo, hi = hand.joint_range[:, 0], hand.joint_range[:, 1]
    margin = np.minimum(plan.q - lo, hi - plan.q)
    local = contact_points_in_plates(plan, hand)
    hx, hy, hz = hand.plate_half_size
    inside = np.minimum(hx - np.abs(local[..., 0]), hy - np.abs(local[..., 1]))
    gap = np.abs(local[..., 2] - hz)
    radius_err = np.abs(
        np.linalg.norm(plan.contact_points - plan.object_pos[:, None], axis=2) - hand.object_radius
    )
    cone = f_t / np.maximum(mu * f_n, 1e-12)
    R = object_rotations(plan)
    task = plan.task
    start_err = so3.geodesic_angle(R[0], np.asarray(task["R_init"]))
    goal_err = so3.geodesic_angle(R[-1], np.asarray(task["R_goal"]))
    pos_err = max(
        float(np.linalg.norm(plan.object_pos[0] - np.asarray(task["x_init"]))),
        float(np.linalg.norm(plan.object_pos[-1] - np.asarray(task["x_goal"]))),
    )
    tol = 1e-6
    return [
        _check("torque limits", ratio.max(), "<= 1", "|tau| / limit", ratio.max() <= 1 + tol,
               "largest joint torque as a fraction of its actuator limit"),
        _check("normal forces", f_n.min(), "> 0", "N", f_n.min() > 0,
               "smallest normal contact force (component along the inward sphere normal)"),
        _check("friction cones", cone.max(), "<= 1", "|f_t| / (mu f_n)", cone.max() <= 1 + tol,
               f"largest tangential / normal force ratio over mu = {mu:g}"),
        _check("joint ranges", math.degrees(margin.min()), ">= 0", "deg",
               margin.min() >= -tol, "smallest distance of a joint angle to its nearest limit"),
        _check("contacts inside plates", 1e3 * inside.min(), ">= 0", "mm",
               inside.min() >= -tol, "smallest distance of a contact point to its plate's edge"),
        _check("plate tangency", 1e3 * max(gap.max(), radius_err.max()), "<= 0.1", "mm",
               max(gap.max(), radius_err.max()) <= 1e-4,
               "largest distance of a contact point from the plate face or the sphere surface"),
        _check("start and goal orientation", math.degrees(max(start_err, goal_err)), "<= 0.01",
               "deg", max(start_err, goal_err) <= math.radians(0.01),
               "largest angle between the trajectory's ends and R_init / R_goal"),
        _check("start and goal position", 1e3 * pos_err, "<= 0.01", "mm", pos_err <= 1e-5,
               "largest distance between the trajectory's ends and x_init / x_goal"),
    ]


def _as_check(item: Any, fallback_name: str) -> CheckResult | None:
    """A :class:`CheckResult` from a check object (or dict) of :mod:`reorient.validation`."""

    def get(key: str, default: Any = None) -> Any:
        if isinstance(item, dict):
            return item.get(key, default)
        return getattr(item, key, default)

    passed = get("passed")
    if passed is None:
        return None
    try:
        worst = float(get("worst", math.nan))
    except (TypeError, ValueError):
        worst = math.nan
    limit = get("limit", "")
    limit_text = f"<= {limit:g}" if isinstance(limit, (int, float)) else str(limit)
    return CheckResult(name=str(get("name", fallback_name)), worst=worst, limit=limit_text,
                       unit=str(get("unit", "")), passed=bool(passed),
                       description=str(get("description", get("detail", ""))))


def validation_checks(plan: PlanFile, plan_path: Path) -> list[CheckResult] | None:
    """The checks of ``reorient validate`` (module :mod:`reorient.validation`), if present.

    Uses ``validate_plan_file(plan)`` or else ``validate_plan(path)``; returns None when the
    module or both functions are missing, or when they reject the plan.
    """
    try:
        validation = importlib.import_module("reorient.validation")
    except ImportError:
        return None
    by_plan = getattr(validation, "validate_plan_file", None)
    by_path = getattr(validation, "validate_plan", None)
    try:
        if by_plan is not None:
            results = by_plan(plan)
        elif by_path is not None:
            results = by_path(plan_path)
        else:
            return None
    except ReorientError:
        return None
    items = list(getattr(results, "checks", results))
    checks = [_as_check(item, f"check {k}") for k, item in enumerate(items)]
    return [c for c in checks if c is not None] or None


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
    """Figs. 12/14: each contact point's path on its plate, in the plate frame [mm]."""
    local = 1e3 * contact_points_in_plates(plan, hand)
    plates = plate_indices(plan, hand)
    hx, hy = 1e3 * hand.plate_half_size[:2]
    ends = [s.stop - 1 for s in segment_slices(plan)]
    fig = _new_figure(11.0, 3.3)
    axes = fig.subplots(1, len(plates), sharey=True)
    for j, (ax, i) in enumerate(zip(np.atleast_1d(axes), plates, strict=True)):
        ax.add_patch(_rectangle(hx, hy))
        path = local[:, j]
        ax.plot(path[:, 0], path[:, 1], color=FINGER_COLOURS[i % 3], lw=1.5, label="path")
        ax.plot(*path[0, :2], "o", ms=8, mfc="white", mec="k", label="start (C_init)")
        sub = path[ends[:-1]]
        ax.plot(sub[:, 0], sub[:, 1], "s", ms=6, mfc="0.6", mec="k", label="subgoal")
        for k, p in enumerate(sub):
            ax.annotate(str(k + 1), p[:2], xytext=(4, 4), textcoords="offset points", fontsize=8)
        ax.plot(*path[-1, :2], "*", ms=13, mfc="gold", mec="k", label="goal")
        ax.set_xlim(-1.1 * hx, 1.1 * hx)
        ax.set_ylim(-1.6 * hy, 1.6 * hy)
        ax.set_aspect("equal")
        ax.set_title(f"plate of finger {i} ({plan.model['contact_geoms'][j]})", fontsize=10)
        ax.set_xlabel("x along the link [mm]")
        ax.grid(True, alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("y across the link [mm]")
    np.atleast_1d(axes)[0].legend(loc="lower left", fontsize=8, ncol=2)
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
    f_n, f_t = contact_force_components(plan)
    plates = plate_indices(plan, hand)
    mu = hand.friction
    fig = _new_figure(8.0, 2.3 * len(plates) + 0.6)
    axes = np.atleast_1d(fig.subplots(len(plates), 1, sharex=True))
    times = subgoal_times(plan)
    for j, (ax, i) in enumerate(zip(axes, plates, strict=True)):
        ax.plot(plan.t, f_n[:, j], color=FINGER_COLOURS[i % 3], lw=1.6, label="normal $f_n$")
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
    styles = ("-", "--", "-.")
    colours = ("#1b9e77", "#d95f02", "#7570b3")
    times = subgoal_times(plan)
    for i, ax in enumerate(axes):
        for k, j in enumerate(hand.finger_joints[i]):
            ax.plot(plan.t, plan.torques[:, j], ls=styles[k], color=colours[k], lw=1.4,
                    label=f"joint {k + 1}")
            limit = hand.torque_limit[j]
            if np.isfinite(limit):
                ax.axhline(limit, color=colours[k], lw=0.8, ls=":")
                ax.axhline(-limit, color=colours[k], lw=0.8, ls=":")
        ax.set_ylabel(f"finger {i} [N m]")
        ax.grid(True, alpha=0.3)
        _mark_subgoals(ax, times)
        ax.set_xlim(plan.t[0], plan.t[-1])
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside upper center", ncol=3,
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
def require_drawable(hand: HandModel) -> None:
    """The report's figures draw plates on fingers of three joints (the paper's hand).

    Raises:
        ReorientError: naming what this plan's hand has instead (other hands: use
            ``reorient video``, ``simulate`` and ``validate``, which draw and check any hand).
    """
    types = sorted({f.contact_geom_type for f in hand.description.fingers})
    sizes = sorted({len(f.joints) for f in hand.description.fingers})
    if types != ["box"] or sizes != [3] or hand.n_fingers > len(FINGER_COLOURS):
        raise ReorientError(
            f"reorient report draws plate fingers of 3 joints (up to {len(FINGER_COLOURS)}) "
            f"today; this plan's hand has {hand.n_fingers} fingers of {sizes} joints with "
            f"{', '.join(types)} contacts (reorient video, simulate and validate take any hand)"
        )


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

    chains: FloatArray  # (N, n_fingers, 4, 3) finger polylines
    faces: FloatArray  # (N, n_fingers, 4, 3) plate face corners
    R: FloatArray  # (N, 3, 3) object orientations
    centre: FloatArray  # (N, 3) object centres
    contacts: FloatArray  # (N, n_contacts, 3) contact points
    radius: float


def _replay_traces(d: _ReplayData, n: int, pattern: FloatArray, grid: FloatArray) -> list[Any]:
    """The moving traces of the replay at sample ``n`` (same order in every frame)."""
    out: list[dict[str, Any]] = []
    for i, colour in enumerate(FINGER_COLOURS[: d.chains.shape[1]]):
        out.append({**_lines(d.chains[n, i], colour, 9, f"finger {i}"), "mode": "lines+markers",
                    "marker": {"size": 3, "color": "#333"}})
    for i, colour in enumerate(FINGER_COLOURS[: d.faces.shape[1]]):
        out.append({"type": "mesh3d", **_xyz(d.faces[n, i]), "i": [0, 0], "j": [1, 2],
                    "k": [2, 3], "color": colour, "opacity": 0.55, "flatshading": True,
                    "name": f"plate {i}", "hoverinfo": "skip"})
    surface = d.centre[n] + d.radius * grid @ d.R[n].T
    out.append({"type": "surface", **_xyz(surface), "surfacecolor": _typed(pattern),
                "cmin": -1, "cmax": 1, "showscale": False, "opacity": 0.85,
                "colorscale": [[0, "#f0cf5a"], [1, "#a8702a"]], "name": "object",
                "hoverinfo": "skip"})
    for k, name in enumerate(("x", "y", "z")):
        rod = np.array([d.centre[n], d.centre[n] + 1.6 * d.radius * d.R[n][:, k]])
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
    d = _ReplayData(body_chains(plan, hand), plate_faces(plan, hand), object_rotations(plan),
                    plan.object_pos, plan.contact_points, hand.object_radius)
    grid = _sphere_grid()
    pattern = np.sign(grid[..., 0]) * np.sign(grid[..., 1]) * np.sign(grid[..., 2])
    idx = _replay_frame_indices(plan.n_samples)
    plates = plate_indices(plan, hand)
    static = [
        _lines(d.contacts[:, j], FINGER_COLOURS[plates[j] % 3], 2, "whole contact path",
               opacity=0.6, showlegend=j == 0, legendgroup="path")
        for j in range(d.contacts.shape[1])
    ]
    first = _replay_traces(d, idx[0], pattern, grid)
    moving = list(range(len(first)))
    frames = [{"name": str(k), "data": _replay_traces(d, n, pattern, grid), "traces": moving}
              for k, n in enumerate(idx)]
    return {"data": first + static, "layout": _replay_layout(plan, d.chains, idx),
            "frames": frames}


def _replay_layout(plan: PlanFile, chains: FloatArray, idx: list[int]) -> dict[str, Any]:
    pts = np.concatenate([chains.reshape(-1, 3), plan.object_pos + 0.16, plan.object_pos - 0.16])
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
        f"<td>{html.escape(c.unit)}</td><td>{html.escape(c.limit)}</td>"
        f"<td class='{'pass' if c.passed else 'fail'}'>{'pass' if c.passed else 'FAIL'}</td>"
        f"<td>{html.escape(c.description)}</td></tr>"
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
         "Each contact point's path on the contact face of its finger's third link, in the "
         "plate frame (x along the link, y across it); the rectangle is the plate face "
         f"({2e3 * hand.plate_half_size[0]:.0f} x {2e3 * hand.plate_half_size[1]:.0f} mm).",
         lambda: figure_contact_paths(plan, hand)),
        ("fig15_gauss_sphere.png", "Fig. 15: Gauss spherical representation of the subgoals",
         "Where each unit axis of the object frame meets the unit sphere at each node of the "
         "plan (0 = C_init, numbers = subgoals in order, G = goal), with the axes' traced "
         "paths; small dots are the other nodes of the search tree.",
         lambda: figure_gauss_sphere(plan)),
        ("forces.png", "Contact forces",
         "Normal force (along the inward sphere normal, recomputed from the geometry), "
         "tangential force magnitude and the friction limit mu f_n for each finger.",
         lambda: figure_forces(plan, hand)),
        ("torques.png", "Joint torques",
         "Driving torque of each joint; dotted lines at the actuator limits.",
         lambda: figure_torques(plan, hand)),
        ("failures.png", "Failed CONNECT calls", "Why CONNECT calls failed, by reason.",
         lambda: figure_failures(plan)),
    ]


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
    require_drawable(hand)
    final = Path(out_dir)
    with atomic_folder(final) as folder:  # a temporary folder, moved into place at the end
        figures, notes = _write_snapshots(plan, folder)
        for name, title, caption, make in _figure_specs(plan, hand):
            target = folder / name
            width, height = _save_figure(make(), target)
            figures.append(FigureFile(name, target, width, height, title, caption))
        if simulate and plan.success and plan.n_samples:
            figures.append(_simulation_figure(plan, folder))
        validated: list[CheckResult] = []
        own: list[CheckResult] = []
        if plan.success and plan.n_samples:
            validated = validation_checks(plan, path) or []
            own = trajectory_checks(plan, hand)
        _write_text(folder / "index.html",
                    _plan_page(plan, path, figures, (validated, own), notes, hand))
    moved = [replace(f, path=final / f.name) for f in figures]
    return ReportResult(final / "index.html", tuple(moved), tuple(validated + own),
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
               checks: tuple[Sequence[CheckResult], Sequence[CheckResult]],
               notes: Sequence[str], hand: HandModel) -> str:
    status = ("plan found" if plan.success else "no plan found within the candidate limit")
    parts = [f"<h1>reorient plan report: {html.escape(path.name)} ({status})</h1>"]
    parts += [f"<p class='note'>{html.escape(n)}</p>" for n in notes]
    if not plan.success:
        parts.append("<p class='note'>The search failed: the file holds C_init, the search "
                     "tree and the statistics, but no trajectory. The pictures show the tree.</p>")
    parts.append("<h2>Summary</h2>" + _summary_html(plan))
    validated, own = checks
    if validated:
        parts.append("<h3>validity checks (reorient validate)</h3>"
                     + _checks_html(validated, "reorient.validation, from the plan file and "
                                    "the model embedded in it"))
    if own:
        parts.append("<h3>worst values over the trajectory</h3>"
                     + _checks_html(own, "the report from the plan file's samples and its "
                                    "model (contact normal recomputed from the geometry)"))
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
