"""What every part of the report shares: sizes, colours, the paper's numbers, value types."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reorient.plans.validation import CheckResult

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
        checks: the checks of ``reorient validate``
        (:func:`reorient.plans.validation.validate_plan_file`,
            the one suite), empty for an unsuccessful plan.
        validated: whether ``checks`` were computed (a plan with a trajectory).
        notes: remarks shown on the page (e.g. why snapshots are missing).
    """

    index: Path
    figures: tuple[FigureFile, ...]
    checks: tuple[CheckResult, ...]
    validated: bool
    notes: tuple[str, ...]
