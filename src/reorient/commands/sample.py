"""``reorient sample``: random axes (Figs. 5-6) and random rotations (eq. (2)) to ``.npy`` files.

* ``reorient sample axes --method latlong|lambert --n 3000 --seed 0 --out points.npy
  [--plot fig.png]`` writes an (n, 3) float64 array of unit vectors. With ``--plot``
  it also draws the points as the paper does, seen from +z.
* ``reorient sample rotations --method paper|haar [--phi-max DEG] --n N --seed S
  --out R.npy`` writes an (n, 3, 3) float64 array of rotations ``Delta R`` around
  the identity.

Every output path is checked before anything is computed. Files are written
atomically, at exactly the path given (no ``.npy`` is appended).
"""

from __future__ import annotations

import argparse
import io
import math
from pathlib import Path
from typing import IO

import numpy as np
from numpy.typing import NDArray

from reorient import limits
from reorient.atomic_io import atomic_write, check_writable
from reorient.commands import _args
from reorient.errors import ReorientError
from reorient.search import sampling

#: The paper's figure number for each axis method.
FIGURE_NUMBER = {"latlong": 5, "lambert": 6}


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``sample axes`` and ``sample rotations`` to the ``reorient`` parser."""
    parser = subparsers.add_parser(
        "sample",
        help="draw random axes or rotations (paper section III)",
        description=__doc__.splitlines()[0] if __doc__ else None,
    )
    kinds = parser.add_subparsers(dest="kind", metavar="KIND")
    kinds.required = True

    axes = kinds.add_parser("axes", help="unit vectors on the sphere (Figs. 5-6)")
    axes.add_argument(
        "--method",
        choices=sampling.AXIS_METHODS,
        default="lambert",
        help="latlong: naive latitude/longitude (Fig. 5); "
        "lambert: eq. (1) (Fig. 6). Default: lambert",
    )
    _add_common(axes, default_n=3000, out_help="output .npy file, shape (n, 3)")
    axes.add_argument(
        "--plot",
        type=Path,
        default=None,
        help="also draw the points seen from +z into this PNG file",
    )
    axes.set_defaults(func=run_axes)

    rotations = kinds.add_parser("rotations", help="rotation matrices around the identity")
    rotations.add_argument(
        "--method",
        choices=sampling.ROTATION_METHODS,
        default="paper",
        help="paper: uniform angle through eq. (2); haar: uniform on "
        "SO(3) restricted to the ball. Default: paper",
    )
    rotations.add_argument(
        "--phi-max",
        type=_args.phi_max_deg,
        default=180.0,
        metavar="DEG",
        help=_args.help_with("largest rotation angle. Default: 180", limits.PHI_MAX_DEG),
    )
    _add_common(rotations, default_n=1000, out_help="output .npy file, shape (n, 3, 3)")
    rotations.set_defaults(func=run_rotations)


def _add_common(parser: argparse.ArgumentParser, default_n: int, out_help: str) -> None:
    parser.add_argument(
        "--n",
        type=_args.n_samples,
        default=default_n,
        help=_args.help_with(f"number of samples. Default: {default_n}", limits.N_SAMPLES),
    )
    parser.add_argument(
        "--seed", type=_args.seed, default=0,
        help=_args.help_with("seed of numpy.random.default_rng. Default: 0", limits.SEED),
    )
    parser.add_argument("--out", type=Path, required=True, help=out_help)


def run_axes(args: argparse.Namespace) -> int:
    """Body of ``reorient sample axes``; returns the exit code."""
    out = check_writable(args.out)
    plot = check_writable(args.plot) if args.plot is not None else None
    if plot is not None and plot.resolve() == out.resolve():
        raise ReorientError(f"--out and --plot are the same file {str(out)!r}")
    points = sampling.sample_axes(args.method, np.random.default_rng(args.seed), args.n)
    png = render_axes_png(points, args.method) if plot is not None else None
    save_npy(out, points)
    if plot is not None and png is not None:
        save_bytes(plot, png)
    where = f"{out}" + (f", picture {plot}" if plot is not None else "")
    print(f"wrote {args.n} {args.method} axes (seed {args.seed}) to {where}")
    return 0


def run_rotations(args: argparse.Namespace) -> int:
    """Body of ``reorient sample rotations``; returns the exit code."""
    out = check_writable(args.out)
    sampler = sampling.make_rotation_sampler(args.method, math.radians(args.phi_max))
    rotations = sampler.sample(np.random.default_rng(args.seed), args.n)
    save_npy(out, rotations)
    print(
        f"wrote {args.n} {args.method} rotations (phi_max {args.phi_max:g} deg, "
        f"seed {args.seed}) to {out}"
    )
    return 0


def save_npy(path: Path, array: NDArray[np.float64]) -> None:
    """Write ``array`` atomically as ``.npy`` data at exactly ``path``."""
    atomic_write(path, lambda handle: np.save(handle, array, allow_pickle=False), binary=True)


def save_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` atomically at exactly ``path``."""

    def write(handle: IO[bytes]) -> None:
        handle.write(data)

    atomic_write(path, write, binary=True)


def render_axes_png(points: NDArray[np.float64], method: str) -> bytes:
    """A Fig. 5/6-style picture: the visible hemisphere of the points, seen from +z.

    Only points with ``z >= 0`` are drawn, as on a globe seen from above the North
    Pole. The unit circle is the sphere's outline. The drawing uses matplotlib's Agg
    canvas directly, with no pyplot and no global backend state.

    Args:
        points: shape (n, 3) unit vectors.
        method: the axis method name, used in the title.

    Returns:
        The PNG file's bytes.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    visible = points[points[:, 2] >= 0.0]
    fig = Figure(figsize=(5.0, 5.4), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.scatter(visible[:, 0], visible[:, 1], s=2.0, c="black", linewidths=0)
    t = np.linspace(0.0, 2.0 * math.pi, 361)
    ax.plot(np.cos(t), np.sin(t), color="tab:blue", linewidth=1.0)
    ax.set_aspect("equal")
    ax.set_xlim(-1.05, 1.05)
    ax.set_ylim(-1.05, 1.05)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    figure = FIGURE_NUMBER.get(method)
    label = f"Fig. {figure}: " if figure is not None else ""
    ax.set_title(
        f"{label}{method} axes, n = {len(points)}\n"
        f"seen from +z: the {len(visible)} points with z >= 0",
        fontsize=10,
    )
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    return buffer.getvalue()
