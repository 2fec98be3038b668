"""The report's HTML page: tables, figures, checks, summary."""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.atomic_io import atomic_write
from reorient.media.report._common import FigureFile
from reorient.plans.plan_file import PlanFile
from reorient.plans.validation import CheckResult

FloatArray = NDArray[np.float64]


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
