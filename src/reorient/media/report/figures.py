"""The PNG figures (matplotlib, no pyplot): Figs. 11, 12/14 and 15, forces, torques,
failures."""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import IO, Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure as MplFigure
from numpy.typing import NDArray

from reorient.atomic_io import atomic_write
from reorient.media.report._common import AXIS_COLOURS, DPI
from reorient.media.report.quantities import (
    chart_coordinates,
    contact_finger_indices,
    contact_force_components,
    contact_points_in_fingers,
    equivalent_axis_speed,
    finger_chart,
    finger_colours,
    object_rotations,
    roll_pitch_yaw_deg,
    segment_slices,
    subgoal_times,
)
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import PlanFile

FloatArray = NDArray[np.float64]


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

    A box (the paper's plate): its face plane in the contact geom's frame [mm], the face's
    rectangle drawn; a capsule or cylinder: its unrolled side [mm], the seams to a capsule's
    ends drawn; a sphere or ellipsoid: longitude and latitude [deg] (:func:`finger_chart`).
    """
    local = contact_points_in_fingers(plan, hand)
    fingers = contact_finger_indices(plan, hand)
    colours = finger_colours(hand.n_fingers)
    ends = [s.stop - 1 for s in segment_slices(plan)]
    charts = [finger_chart(hand, i) for i in fingers]
    flat = all(c.kind == "box" for c in charts)
    fig = _new_figure(max(11.0, 3.4 * len(fingers)), 3.3)
    axes = np.atleast_1d(fig.subplots(1, len(fingers), sharey=flat))
    for j, (ax, i) in enumerate(zip(axes, fingers, strict=True)):
        chart = charts[j]
        if chart.kind == "box":
            hx, hy = chart.scale * hand.model.geom_size[int(hand.contact_geom_ids[i]), :2]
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
    fingers = contact_finger_indices(plan, hand)
    colours = finger_colours(hand.n_fingers)
    mu = hand.friction
    fig = _new_figure(8.0, 2.3 * len(fingers) + 0.6)
    axes = np.atleast_1d(fig.subplots(len(fingers), 1, sharex=True))
    times = subgoal_times(plan)
    for j, (ax, i) in enumerate(zip(axes, fingers, strict=True)):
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
