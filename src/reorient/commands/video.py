"""``reorient video``: render a plan (and its execution in MuJoCo) to an MP4 or GIF.

``reorient video plan.json --out plan.mp4 [--fps 30] [--size 1280x720]
[--camera NAME | --azimuth A --elevation E --distance D --lookat X Y Z] [--speed 1.0]
[--sim [CONTROLLER]] [--layout side|overlay] [--samples N] [--no-traces] [--forces]
[--json]``

The format follows the extension of ``--out`` (``.mp4``: H.264; ``.gif``). Exit 0 when the
video is written, 2 on bad input (a missing or unsuccessful plan, ``--fps 0``, ``--size 0x0``,
an unwritable ``--out``, no offscreen OpenGL) with one line on stderr and no file written.
"""

from __future__ import annotations

import argparse
import json
import signal
from pathlib import Path

from reorient.atomic_io import check_writable
from reorient.commands import _args
from reorient.commands._progress import ProgressLine, bar
from reorient.errors import ReorientError
from reorient.execution.simulation import CONTROLLERS, DEFAULT_CONTROLLER
from reorient.media.video import (
    DEFAULT_AZIMUTH,
    DEFAULT_ELEVATION,
    DEFAULT_SAMPLES,
    LAYOUTS,
    CameraSettings,
    VideoResult,
    VideoSettings,
    parse_size,
    video_format,
    write_video,
)
from reorient.plans.plan_file import read_plan


def _size(text: str) -> tuple[int, int]:
    try:
        return parse_size(text)
    except ReorientError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _samples(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 0 <= value <= 8:
        raise argparse.ArgumentTypeError(f"must be in [0, 8], got {value}")
    return value


def _fps(text: str) -> float:
    value = _args.positive_float(text)
    if value > 240:
        raise argparse.ArgumentTypeError(f"must be <= 240, got {value:g}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``reorient video`` to the ``reorient`` parser."""
    parser = subparsers.add_parser(
        "video",
        help="render a plan (and its simulated execution) to an MP4 or GIF",
        description="Render the plan offscreen with MuJoCo's renderer: the hand, the object "
        "with its axes, the contact traces on the object and the plates (and with --forces "
        "the contact forces), the time and the subgoal in a corner. With --sim, the plan's "
        "execution in MuJoCo's physics beside it (or overlaid). The format follows the "
        "extension of --out: .mp4 (H.264) or .gif.",
    )
    parser.add_argument("plan", type=Path, help="plan file (reorient-plan v1 JSON)")
    parser.add_argument("--out", type=Path, required=True, help="output video, .mp4 or .gif")
    parser.add_argument("--fps", type=_fps, default=30.0, help="frames per second (default 30)")
    parser.add_argument("--size", type=_size, default=(1280, 720), metavar="WxH",
                        help="frame size in pixels (default 1280x720)")  # fmt: skip
    parser.add_argument("--speed", type=_args.positive_float, default=1.0,
                        help="plan seconds per video second (default 1)")  # fmt: skip
    parser.add_argument("--camera", default=None, metavar="NAME",
                        help="a camera of the model (default: a free camera)")  # fmt: skip
    parser.add_argument("--azimuth", type=_args.finite_float, default=None, metavar="DEG",
                        help=f"free camera azimuth (default {DEFAULT_AZIMUTH:g})")  # fmt: skip
    parser.add_argument("--elevation", type=_args.finite_float, default=None, metavar="DEG",
                        help=f"free camera elevation (default {DEFAULT_ELEVATION:g})")  # fmt: skip
    parser.add_argument("--distance", type=_args.positive_float, default=None, metavar="M",
                        help="free camera distance (default: from the model's size)")  # fmt: skip
    parser.add_argument("--lookat", type=_args.finite_float, nargs=3, default=None,
                        metavar=("X", "Y", "Z"),
                        help="point the free camera looks at [m]")  # fmt: skip
    parser.add_argument("--sim", nargs="?", const=DEFAULT_CONTROLLER, default=None,
                        choices=CONTROLLERS, metavar="CONTROLLER",
                        help="also show the execution in MuJoCo's physics with this "
                        f"controller (one of {', '.join(CONTROLLERS)}; default "
                        f"{DEFAULT_CONTROLLER})")  # fmt: skip
    parser.add_argument("--layout", choices=LAYOUTS, default="side",
                        help="with --sim: side by side (default) or overlaid")  # fmt: skip
    parser.add_argument("--samples", type=_samples, default=DEFAULT_SAMPLES,
                        help=f"anti-aliasing samples, 0-8 (default {DEFAULT_SAMPLES}; "
                        "0 renders fastest)")  # fmt: skip
    parser.add_argument("--no-traces", action="store_true",
                        help="draw no contact traces")  # fmt: skip
    parser.add_argument("--forces", action="store_true",
                        help="draw the plan's contact forces as arrows")  # fmt: skip
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.set_defaults(func=run)


def camera_settings(args: argparse.Namespace) -> CameraSettings:
    """The camera of the command line (``--camera`` or the free camera's arguments)."""
    free = [args.azimuth, args.elevation, args.distance, args.lookat]
    if args.camera is not None:
        if any(v is not None for v in free):
            raise ReorientError(
                "--camera names a model camera; --azimuth/--elevation/--distance/--lookat "
                "set the free camera: give one or the other"
            )
        return CameraSettings(name=args.camera)
    return CameraSettings(
        azimuth=DEFAULT_AZIMUTH if args.azimuth is None else args.azimuth,
        elevation=DEFAULT_ELEVATION if args.elevation is None else args.elevation,
        distance=args.distance,
        lookat=None if args.lookat is None else tuple(args.lookat),
    )


def format_summary(result: VideoResult) -> str:
    """A readable summary of a written video."""
    sim = (f"; with the simulation ({result.simulation}), final orientation "
           f"{result.final_orientation_error_deg:.3f} deg from the plan's"
           if result.simulation is not None else "")  # fmt: skip
    return (
        f"{result.format.upper()} {result.width}x{result.height}, {result.frames} frames at "
        f"{result.fps:g} fps ({result.duration_s:.2f} s of video for {result.plan_duration_s:.2f}"
        f" s of plan){sim}\n"
        f"  {result.bytes / 1e6:.2f} MB written to {result.path} in {result.wall_time_s:.1f} s"
    )


def _terminate(signum: int, frame: object) -> None:
    raise KeyboardInterrupt(f"signal {signum}")


def run(args: argparse.Namespace) -> int:
    """Body of ``reorient video``; returns the exit code."""
    out = check_writable(args.out)
    video_format(out)
    settings = VideoSettings(
        fps=args.fps, size=args.size, speed=args.speed, camera=camera_settings(args),
        simulation=args.sim, layout=args.layout, traces=not args.no_traces,
        forces=args.forces, samples=args.samples,
    )  # fmt: skip
    plan = read_plan(args.plan)
    line = ProgressLine()
    # A render takes minutes: let SIGTERM unwind like Ctrl-C, so the temporary file beside
    # --out is removed and the encoder closed (Python's default SIGTERM exits at once).
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        result = write_video(
            plan, out, settings,
            progress=lambda done, total: line.update(f"rendering {bar(done, total)}",
                                                     force=done == total),
        )  # fmt: skip
    finally:
        signal.signal(signal.SIGTERM, previous)
        line.close()
    if args.json:
        print(json.dumps(result.to_dict(), allow_nan=False))
    else:
        print(format_summary(result))
    return 0
