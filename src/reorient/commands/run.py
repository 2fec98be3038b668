"""``reorient run --out DIR``: the README's run command.

Until the planner exists, it draws the paper's Fig. 5 (``latlong``) and Fig. 6
(``lambert``) pictures, 3000 points each from seed 0, into ``DIR``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from reorient import sampling
from reorient.atomic_io import check_writable
from reorient.commands.sample import render_axes_png, save_bytes
from reorient.errors import ReorientError

#: (file name, axis method) of each picture written into DIR.
FIGURES = (("fig5_latlong.png", "latlong"), ("fig6_lambert.png", "lambert"))
N_POINTS = 3000
SEED = 0


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``run`` to the ``reorient`` parser."""
    parser = subparsers.add_parser(
        "run",
        help="make the paper's figures into a folder",
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    parser.add_argument(
        "--out", type=Path, required=True, help="output folder; created when missing"
    )
    parser.set_defaults(func=run)


def _make_folder(folder: Path) -> None:
    if folder.exists() and not folder.is_dir():
        raise ReorientError(f"cannot use {str(folder)!r} as output folder: it is a file")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReorientError(
            f"cannot create output folder {str(folder)!r}: {exc.strerror}"
        ) from None


def run(args: argparse.Namespace) -> int:
    """Body of ``reorient run``; returns the exit code."""
    folder: Path = args.out
    _make_folder(folder)
    paths = [check_writable(folder / name) for name, _ in FIGURES]
    for path, (_, method) in zip(paths, FIGURES, strict=True):
        points = sampling.sample_axes(method, np.random.default_rng(SEED), N_POINTS)
        save_bytes(path, render_axes_png(points, method))
    print(
        f"wrote Fig. 5 and Fig. 6 ({N_POINTS} points, seed {SEED}): "
        + ", ".join(str(p) for p in paths)
    )
    return 0
