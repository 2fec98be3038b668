"""Reports of plans: the paper's figures (Figs. 2, 11-15) and an interactive page (issue 6).

:func:`write_report` turns a ``reorient-plan`` file into ``out_dir/index.html`` (one
self-contained page that works offline: the plotly library is embedded in it) and the
figures as PNG files beside it:

* ``fig02_snapshots.png``: hand and object at C_init, at each subgoal and at the goal,
  rendered by MuJoCo offscreen from the model embedded in the plan (Figs. 2 and 13);
* ``fig11_orientation.png``: (a) angular velocity about each segment's equivalent axis,
  (b) roll, pitch and yaw of the object, subgoal times marked;
* ``fig12_contact_paths.png``: the contact points' paths on each finger surface (Figs. 12
  and 14);
* ``fig15_gauss_sphere.png``: the Gauss spherical representation of the subgoals;
* ``forces.png`` and ``torques.png``: contact forces with the friction limit, joint torques
  with their limits;
* ``failures.png``: CONNECT failures by reason.

Any hand the planner takes is drawn (any number of fingers, joints per finger, contact geoms
and object geom), from the plan's hand description: finger links along each chain's bodies,
contact paths on each finger surface in that surface's own chart (a plate's face plane, a
capsule's or cylinder's unrolled side, a sphere's or ellipsoid's longitude and latitude),
one colour per finger (the paper's three colours for up to three fingers, then a colormap).
The checks shown are ``reorient validate``'s (:mod:`reorient.plans.validation`): one suite.

Frames: ``base`` is the palm frame (MuJoCo's world frame); ``object`` the object frame at its
centre of mass; ``geom`` the frame of a finger's contact geom (for the paper's plate
``f{i}_plate``: local x along the link, y across it, z the plate normal, the contact face at
``z = size[2]``).

The parts, one concern each: :mod:`~reorient.media.report.quantities` (what the figures draw),
:mod:`~reorient.media.report.figures` (the PNGs), :mod:`~reorient.media.report.snapshots` (MuJoCo
offscreen), :mod:`~reorient.media.report.replay` (the interactive 3D replay),
:mod:`~reorient.media.report.page` (the HTML); this module holds the entry points and re-exports
every name.

MuJoCo reads ``MUJOCO_GL`` when it is first imported; this module sets it to ``egl`` when it
is unset (``osmesa`` or ``glfw`` are honoured) and creates its offscreen OpenGL context from
that backend itself, so that rendering works whichever module imported ``mujoco`` first.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before any submodule imports mujoco

import html  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402
from matplotlib.figure import Figure as MplFigure  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from numpy.typing import NDArray  # noqa: E402

from reorient.atomic_io import atomic_folder, check_writable  # noqa: E402
from reorient.errors import ReorientError  # noqa: E402
from reorient.media.report._common import (  # noqa: E402
    AXIS_COLOURS,
    DPI,
    FINGER_COLORMAP,
    FINGER_COLOURS,
    MAX_REPLAY_FRAMES,
    PAPER_RESULTS,
    SNAPSHOT_SIZE,
    FigureFile,
    ReportResult,
)
from reorient.media.report.figures import (  # noqa: E402
    _new_figure,
    _save_figure,
    figure_contact_paths,
    figure_failures,
    figure_forces,
    figure_gauss_sphere,
    figure_orientation,
    figure_search_tree,
    figure_torques,
)
from reorient.media.report.page import (  # noqa: E402
    _checks_html,
    _figure_html,
    _page,
    _summary_html,
    _table,
    _write_text,
)
from reorient.media.report.quantities import (  # noqa: E402
    SurfaceChart,
    body_chains,
    chart_coordinates,
    contact_face_corners,
    contact_finger_indices,
    contact_force_components,
    contact_points_in_fingers,
    contact_points_in_plates,
    equivalent_axis_speed,
    finger_chain_bodies,
    finger_chart,
    finger_colours,
    object_normals,
    object_rotations,
    plate_faces,
    plate_indices,
    roll_pitch_yaw_deg,
    segment_slices,
    subgoal_times,
    validation_checks,
)
from reorient.media.report.replay import (  # noqa: E402
    replay_figure,
    replay_html,
)
from reorient.media.report.snapshots import (  # noqa: E402
    OffscreenRenderer,
    figure_snapshots,
    offscreen,
    render_snapshots,
    render_xml,
    snapshot_states,
)
from reorient.model.hand_model import HandModel  # noqa: E402
from reorient.plans.plan_file import PlanFile, read_plan  # noqa: E402
from reorient.plans.validation import CheckResult  # noqa: E402

FloatArray = NDArray[np.float64]

__all__ = [
    "AXIS_COLOURS",
    "BENCH_HISTOGRAMS",
    "DPI",
    "FINGER_COLORMAP",
    "FINGER_COLOURS",
    "FigureFile",
    "FigureMaker",
    "MAX_REPLAY_FRAMES",
    "OffscreenRenderer",
    "PAPER_RESULTS",
    "ReportResult",
    "SNAPSHOT_SIZE",
    "SurfaceChart",
    "bench_report",
    "body_chains",
    "build_report",
    "chart_coordinates",
    "contact_face_corners",
    "contact_finger_indices",
    "contact_force_components",
    "contact_points_in_fingers",
    "contact_points_in_plates",
    "equivalent_axis_speed",
    "figure_bench_histograms",
    "figure_contact_paths",
    "figure_failures",
    "figure_forces",
    "figure_gauss_sphere",
    "figure_orientation",
    "figure_search_tree",
    "figure_snapshots",
    "figure_torques",
    "finger_chain_bodies",
    "finger_chart",
    "finger_colours",
    "object_normals",
    "object_rotations",
    "offscreen",
    "plate_faces",
    "plate_indices",
    "prepare_out_dir",
    "render_snapshots",
    "render_xml",
    "replay_figure",
    "replay_html",
    "roll_pitch_yaw_deg",
    "segment_slices",
    "snapshot_states",
    "subgoal_times",
    "validation_checks",
    "write_report",
]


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
        ("fig12_contact_paths.png", "Figs. 12/14: contact paths on the fingers",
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
        hx, hy = 2e3 * hand.contact_box_half_size[0], 2e3 * hand.contact_box_half_size[1]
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
        simulate: execute a successful plan in MuJoCo's physics
        (:mod:`reorient.execution.simulation`)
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
    from reorient.execution.simulation import plot_orientation_error, simulate_plan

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
                     + _checks_html(checks, "reorient validate (reorient.plans.validation), "
                                    "from the plan file and the model embedded in it"))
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
