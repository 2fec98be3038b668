"""``reorient report plan.json --out DIR``: the paper's figures and an interactive page of a plan.

Writes ``DIR/index.html`` (self-contained, works offline) and the figures as PNG files beside
it (see :mod:`reorient.media.report`). A missing, truncated or wrong-version plan file, or a folder
that cannot be written, gives one line on stderr and exit code 2, before anything is written.
"""

from __future__ import annotations

import os

# MuJoCo picks its OpenGL backend when it is first imported: prefer EGL (CPU through Mesa
# here) unless the user chose one (e.g. MUJOCO_GL=osmesa).
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
from pathlib import Path  # noqa: E402


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``report`` to the ``reorient`` parser."""
    parser = subparsers.add_parser(
        "report", help="figures (paper Figs. 2, 11-15) and an interactive page of a plan",
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    parser.add_argument("plan", type=Path, help="a reorient-plan file (reorient plan --out)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="output folder for index.html and the PNGs; created when missing")
    parser.add_argument("--no-simulate", action="store_true",
                        help="skip executing the plan in MuJoCo's physics (the planned vs "
                        "simulated orientation-error figure)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Body of ``reorient report``; returns the exit code (0)."""
    from reorient.media.report import build_report

    result = build_report(args.plan, args.out, simulate=not args.no_simulate)
    for note in result.notes:
        print(f"note: {note}")
    print(f"wrote {len(result.figures)} figures and the page into {args.out}")
    print(f"open file://{result.index.resolve()}")
    return 0
