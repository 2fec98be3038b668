"""The interactive 3D replay (plotly), embedded in the report's page."""

from __future__ import annotations

import base64
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reorient.media.report._common import AXIS_COLOURS, MAX_REPLAY_FRAMES
from reorient.media.report.quantities import (
    body_chains,
    contact_face_corners,
    contact_finger_indices,
    finger_colours,
    object_rotations,
)
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import PlanFile

FloatArray = NDArray[np.float64]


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
    faces: dict[int, FloatArray]  # per box finger (the paper's plates) (N, 4, 3) face corners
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
    """The interactive 3D replay: links, box faces (plates), the object with its axes, contact
    traces.

    A plotly figure as a plain dict (``data``, ``layout``, ``frames``): one frame per shown
    sample; a slider scrubs the frames and Play/Pause buttons animate them. The sphere carries
    an octant pattern fixed to the object, so that its rotation is visible.
    """
    g = hand.object_geom_id
    size = hand.model.geom_size[g].astype(np.float64)
    kind = hand.description.object_geom_type
    semi_axes = size[:3].copy() if kind == "ellipsoid" else np.full(3, hand.object_radius)
    d = _ReplayData(body_chains(plan, hand), contact_face_corners(plan, hand),
                    object_rotations(plan), plan.object_pos, plan.contact_points, semi_axes,
                    tuple(finger_colours(hand.n_fingers)))
    grid = _sphere_grid()
    pattern = np.sign(grid[..., 0]) * np.sign(grid[..., 1]) * np.sign(grid[..., 2])
    idx = _replay_frame_indices(plan.n_samples)
    fingers = contact_finger_indices(plan, hand)
    static = [
        _lines(d.contacts[:, j], d.colours[fingers[j]], 2, "whole contact path",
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
