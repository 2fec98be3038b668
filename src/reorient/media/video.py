"""Videos of plans: MuJoCo's offscreen renderer, frame by frame, to MP4 or GIF (issue 16).

:func:`write_video` replays a plan (:func:`reorient.execution.playback.plan_track`) and, on request,
its execution in MuJoCo's physics (:func:`reorient.execution.playback.simulation_track`) side by
side
or overlaid (the plan as a translucent ghost over the simulated hand). Each frame shows

* the hand and the object as :func:`reorient.media.report.render_xml` prepares them for rendering
  (a checkered object with its x, y, z axes as red, green and blue rods), the plates
  translucent;
* the contact traces: the path each contact has traced so far on the object's surface (drawn
  in the object frame, so it turns with the object) and on its plate (in the plate frame),
  in the finger's colour (darker on the plate), recorded at :data:`TRACE_RATE` whatever the
  frame rate;
* on request the plan's contact forces as arrows pushing on the object (length proportional
  to the force, the largest planned force drawn 1.2 object radii long);
* the plan time and the subgoal being approached in the top-left corner.

The file format follows the extension: ``.mp4`` is H.264 (yuv420p, written by the ffmpeg
binary that the ``imageio-ffmpeg`` package ships: no system ffmpeg needed), ``.gif`` an
animated GIF written by Pillow. Files are written to a temporary file beside the target and
renamed when complete, so a failed or interrupted run leaves no partial video.

Rendering runs offscreen, as the report's snapshots do (:class:`reorient.media.report.
OffscreenRenderer`: EGL by default, OSMesa with ``MUJOCO_GL=osmesa``), so it works on a
machine without a display.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import tempfile
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from reorient import so3
from reorient.atomic_io import check_writable
from reorient.errors import ReorientError
from reorient.execution.playback import (
    Track,
    check_playable,
    frame_times,
    plan_track,
    simulation_track,
)
from reorient.media.report import FINGER_COLOURS, OffscreenRenderer, render_xml
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import PlanFile

FloatArray = NDArray[np.float64]
ImageArray = NDArray[np.uint8]

#: Output formats by file extension.
FORMATS = {".mp4": "mp4", ".gif": "gif"}
LAYOUTS = ("side", "overlay")
#: Largest frame side [px] (MuJoCo's offscreen buffer is sized to the frame).
MAX_SIDE = 4096
#: Smallest frame side [px] (the corner text needs some room).
MIN_SIDE = 32
#: The free camera's defaults (the report's snapshot view of the paper's hand).
DEFAULT_AZIMUTH = 240.0
DEFAULT_ELEVATION = -18.0
#: Default camera distance in units of the model's extent (``MjModel.stat.extent``).
DISTANCE_PER_EXTENT = 1.15
#: Alpha of the plan's ghost in the overlay layout.
GHOST_ALPHA = 0.3
#: Default multisample anti-aliasing samples of the offscreen buffer, and the shadow map size
#: [px]: software OpenGL spends most of a frame on these (a 1280x720 frame takes about 0.09 s
#: with 0 samples, 0.2 s with 2 and 0.3 s with 4 on this machine's CPU renderer).
DEFAULT_SAMPLES = 2
SHADOW_SIZE = 1024
#: Alpha of the plates, so that the contact traces on their faces show through.
PLATE_ALPHA = 0.5
#: Rate at which the contact traces are recorded, whatever the frame rate [Hz].
TRACE_RATE = 50.0
#: At most this many points per drawn contact trace (older points are thinned evenly).
MAX_TRACE_POINTS = 120


# ============================================================================ settings
@dataclass(frozen=True)
class CameraSettings:
    """Where the video is seen from.

    Attributes:
        name: a camera of the model by name, or None for the free camera below.
        azimuth: free camera azimuth [deg] (MuJoCo's convention).
        elevation: free camera elevation [deg] (negative looks down).
        distance: free camera distance from ``lookat`` [m]; None = 1.15 times the model's
            extent (``MjModel.stat.extent``).
        lookat: the point the free camera looks at, base frame [m]; None = midway between
            the model's centre (``MjModel.stat.center``) and the object's initial centre.
    """

    name: str | None = None
    azimuth: float = DEFAULT_AZIMUTH
    elevation: float = DEFAULT_ELEVATION
    distance: float | None = None
    lookat: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        values = [self.azimuth, self.elevation]
        values += [self.distance] if self.distance is not None else []
        values += list(self.lookat) if self.lookat is not None else []
        if not all(math.isfinite(v) for v in values):
            raise ReorientError(f"camera settings must be finite, got {self}")
        if self.distance is not None and self.distance <= 0:
            raise ReorientError(f"camera distance must be > 0 m, got {self.distance:g}")


@dataclass(frozen=True)
class VideoSettings:
    """What :func:`write_video` makes.

    Attributes:
        fps: frames per second, > 0 (at most 240).
        size: (width, height) of a frame [px]; with the side-by-side layout each panel has
            half the width. MP4 (H.264, yuv420p) needs both even.
        speed: plan seconds per video second, > 0 (2 = twice as fast).
        camera: the view.
        simulation: None for the plan alone, or a controller (``"ff"``, ``"pd"``,
            ``"ff+pd"``) to show the plan's execution in MuJoCo's physics as well.
        layout: ``"side"`` (plan left, simulation right) or ``"overlay"`` (the simulated
            hand, with the plan as a translucent ghost); used with ``simulation`` only.
        traces: draw the contact traces.
        forces: draw the plan's contact forces as arrows (ending at the contact points).
        samples: multisample anti-aliasing samples per pixel, 0 to 8 (0 = none: fastest).
    """

    fps: float = 30.0
    size: tuple[int, int] = (1280, 720)
    speed: float = 1.0
    camera: CameraSettings = CameraSettings()
    simulation: str | None = None
    layout: str = "side"
    traces: bool = True
    forces: bool = False
    samples: int = DEFAULT_SAMPLES

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fps) and 0 < self.fps <= 240):
            raise ReorientError(f"fps must be in (0, 240], got {self.fps!r}")
        if not (math.isfinite(self.speed) and self.speed > 0):
            raise ReorientError(f"speed must be > 0, got {self.speed!r}")
        w, h = self.size
        if not all(isinstance(v, int) and MIN_SIDE <= v <= MAX_SIDE for v in (w, h)):
            raise ReorientError(
                f"size must be WIDTHxHEIGHT with each side in [{MIN_SIDE}, {MAX_SIDE}] px, "
                f"got {w}x{h}"
            )
        if not (isinstance(self.samples, int) and 0 <= self.samples <= 8):
            raise ReorientError(f"samples must be an integer in [0, 8], got {self.samples!r}")
        if self.layout not in LAYOUTS:
            raise ReorientError(f"layout {self.layout!r} unknown; expected one of {LAYOUTS}")


def video_xml(plan: PlanFile, size: tuple[int, int], samples: int) -> str:
    """The plan's MJCF prepared for rendering frames of ``size`` = (width, height) [px].

    The report's rendering aids (:func:`reorient.media.report.render_xml`: object texture and axes,
    sky, offscreen buffer size), with ``samples`` anti-aliasing samples and a
    :data:`SHADOW_SIZE` shadow map.
    """
    m = plan.model
    root = ET.fromstring(render_xml(m["xml"], m["object_body"], m["object_geom"], size))
    visual = root.find("visual")
    if visual is None:  # render_xml always adds one
        visual = ET.SubElement(root, "visual")
    quality = visual.find("quality")
    if quality is None:
        quality = ET.SubElement(visual, "quality")
    quality.set("offsamples", str(samples))
    quality.set("shadowsize", str(SHADOW_SIZE))
    return ET.tostring(root, encoding="unicode")


def parse_size(text: str) -> tuple[int, int]:
    """``"1280x720"`` -> (1280, 720).

    Raises:
        ReorientError: not two positive integers joined by ``x``, or a side out of range.
    """
    parts = text.lower().split("x")
    try:
        w, h = (int(p) for p in parts)
    except ValueError:
        raise ReorientError(
            f"size must be WIDTHxHEIGHT in pixels, e.g. 1280x720, got {text!r}"
        ) from None
    if not (MIN_SIDE <= w <= MAX_SIDE and MIN_SIDE <= h <= MAX_SIDE):
        raise ReorientError(
            f"size must have each side in [{MIN_SIDE}, {MAX_SIDE}] px, got {w}x{h}"
        )
    return w, h


def video_format(path: str | os.PathLike[str]) -> str:
    """``"mp4"`` or ``"gif"`` from the file's extension.

    Raises:
        ReorientError: another extension.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise ReorientError(
            f"cannot tell the video format of {str(path)!r}: expected one of "
            f"{', '.join(FORMATS)} as its extension"
        )
    return FORMATS[suffix]


# ============================================================================ writing
@contextlib.contextmanager
def _temporary_beside(path: Path) -> Iterator[Path]:
    """A temporary file name beside ``path`` (same extension); renamed to ``path`` on success.

    On any exception (including KeyboardInterrupt) the temporary file is removed and ``path``
    is untouched.
    """
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=f".tmp{path.suffix}",
                               dir=path.parent)  # fmt: skip
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


class _Mp4Writer:
    """H.264 through the ffmpeg binary of ``imageio-ffmpeg``, fed frame by frame."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float) -> None:
        import imageio_ffmpeg

        self._gen = imageio_ffmpeg.write_frames(
            str(path), size, fps=fps, codec="libx264", pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p", quality=7, macro_block_size=2, ffmpeg_log_level="error",
            output_params=["-f", "mp4", "-movflags", "+faststart"],
        )  # fmt: skip
        self._gen.send(None)

    def add(self, frame: ImageArray) -> None:
        self._gen.send(np.ascontiguousarray(frame))

    def close(self) -> None:
        """Finish the file: ffmpeg encodes what it holds and writes the MP4's index."""
        self._gen.close()

    def abort(self) -> None:
        """Stop at once: imageio-ffmpeg kills ffmpeg on a KeyboardInterrupt sent in."""
        with contextlib.suppress(KeyboardInterrupt, StopIteration):
            self._gen.throw(KeyboardInterrupt())


class _GifWriter:
    """An animated GIF by Pillow (an adaptive palette per frame), written on close."""

    def __init__(self, path: Path, size: tuple[int, int], fps: float) -> None:
        self._path = path
        self._frames: list[Any] = []
        # GIF delays are in hundredths of a second.
        self._duration_ms = 10 * max(2, round(100.0 / fps))

    def add(self, frame: ImageArray) -> None:
        from PIL import Image

        self._frames.append(Image.fromarray(frame).quantize(colors=128, dither=Image.Dither.NONE))

    def abort(self) -> None:
        """Drop the frames."""
        self._frames.clear()

    def close(self) -> None:
        first, *rest = self._frames
        first.save(self._path, format="GIF", save_all=True, append_images=rest,
                   duration=self._duration_ms, loop=0, optimize=True)  # fmt: skip


def _writer(fmt: str, path: Path, size: tuple[int, int], fps: float) -> _Mp4Writer | _GifWriter:
    if fmt == "mp4":
        return _Mp4Writer(path, size, fps)
    return _GifWriter(path, size, fps)


# ============================================================================ drawing
def _rgba(colour: str, alpha: float = 1.0) -> NDArray[np.float32]:
    c = colour.lstrip("#")
    return np.array([int(c[k : k + 2], 16) / 255 for k in (0, 2, 4)] + [alpha], np.float32)


def finger_colour(i: int) -> str:
    """Colour of finger i: the report's colours, then matplotlib's tab10 for more fingers."""
    if i < len(FINGER_COLOURS):
        return FINGER_COLOURS[i]
    tab10 = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
             "#7f7f7f", "#bcbd22", "#17becf")  # fmt: skip
    return tab10[(i - len(FINGER_COLOURS)) % len(tab10)]


def _thin(points: list[FloatArray | None], limit: int) -> list[FloatArray | None]:
    """At most about ``limit`` entries, evenly thinned, always keeping the newest."""
    if len(points) <= limit:
        return points
    step = math.ceil(len(points) / limit)
    kept = points[::-1][::step][::-1]
    return kept


class _Traces:
    """The contact paths of one track, on the object and on the plates, grown frame by frame.

    Points are stored in the object frame and in each plate's frame, so that a trace moves
    with the body it was traced on.
    """

    def __init__(self, n_contacts: int) -> None:
        self.on_object: list[list[FloatArray | None]] = [[] for _ in range(n_contacts)]
        self.on_plate: list[list[FloatArray | None]] = [[] for _ in range(n_contacts)]

    def add(self, hand: HandModel, track: Track, k: int) -> None:
        """Record the contacts of time index ``k`` (``hand`` holds that state)."""
        R, p = hand.object_pose()
        for c, finger in enumerate(track.contact_fingers):
            x = track.contact_points[k, c]
            if not np.all(np.isfinite(x)):
                self.on_object[c].append(None)
                self.on_plate[c].append(None)
                continue
            Rp, pp = hand.contact_geom_pose(finger)
            self.on_object[c].append(R.T @ (x - p))
            self.on_plate[c].append(Rp.T @ (x - pp))


class _Scene:
    """Adds drawing aids (traces, force arrows) to a MuJoCo scene."""

    def __init__(self, scene: mujoco.MjvScene, radius: float, line_px: float) -> None:
        self.scene = scene
        self.width = 0.05 * radius
        self.lift = 0.02 * radius
        self.line_px = line_px
        self._eye = np.eye(3).ravel()

    def _next(self) -> mujoco.MjvGeom | None:
        if self.scene.ngeom >= self.scene.maxgeom:
            return None
        geom = self.scene.geoms[self.scene.ngeom]
        self.scene.ngeom += 1
        return geom

    def segment(self, a: FloatArray, b: FloatArray, rgba: NDArray[np.float32],
                kind: int = mujoco.mjtGeom.mjGEOM_CAPSULE, width: float | None = None) -> None:
        """A capsule (or arrow) from ``a`` to ``b`` (base frame [m])."""
        if np.linalg.norm(b - a) < 1e-9:
            return
        geom = self._next()
        if geom is None:
            return
        mujoco.mjv_initGeom(geom, kind, np.zeros(3), np.zeros(3), self._eye, rgba)
        mujoco.mjv_connector(geom, kind, width or self.width, a, b)

    def polyline(self, points: list[FloatArray | None], R: FloatArray, p: FloatArray,
                 rgba: NDArray[np.float32], centre: FloatArray, outward: bool) -> None:
        """A line through points given in a body frame (R, p: its pose), None breaking it.

        Lines (a few pixels wide) cost software OpenGL far less than capsules; each point is
        lifted off its surface by 2 % of the object radius, away from the object's
        ``centre`` (``outward``, a trace on the object) or towards it (a trace on a plate),
        so that the surface does not hide it.
        """
        prev: FloatArray | None = None
        for local in _thin(points, MAX_TRACE_POINTS):
            if local is None:
                prev = None
                continue
            x = R @ local + p
            d = centre - x
            norm = float(np.linalg.norm(d))
            if norm > 0:
                x = x + (-self.lift if outward else self.lift) * d / norm
            if prev is not None:
                self.segment(prev, x, rgba, kind=mujoco.mjtGeom.mjGEOM_LINE, width=self.line_px)
            prev = x


class _Renderer(OffscreenRenderer):
    """The report's offscreen renderer, drawing extra geoms and a second hand into its scene.

    Uses the parent's OpenGL and MuJoCo render contexts (``_gl``, ``_context``, ``_scene``,
    ``_option``) and its camera; runs no ``mj_*`` computation on any hand.
    """

    def draw(
        self,
        hand: HandModel,
        decorate: Callable[[mujoco.MjvScene], None],
        ghost: HandModel | None = None,
    ) -> ImageArray:
        """Render ``hand``'s current state, ``ghost`` translucent over it, then ``decorate``.

        Returns:
            shape (height, width, 3) RGB image.
        """
        self._gl.make_current()
        scene = self._scene
        mujoco.mjv_updateScene(hand.model, hand.data, self._option, None, self.camera,
                               mujoco.mjtCatBit.mjCAT_ALL, scene)  # fmt: skip
        if ghost is not None:
            first = scene.ngeom
            mujoco.mjv_addGeoms(ghost.model, ghost.data, self._option, mujoco.MjvPerturb(),
                                mujoco.mjtCatBit.mjCAT_DYNAMIC, scene)  # fmt: skip
            for g in range(first, scene.ngeom):
                scene.geoms[g].rgba[3] *= GHOST_ALPHA
        decorate(scene)
        viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        mujoco.mjr_render(viewport, scene, self._context)
        rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, viewport, self._context)
        return rgb[::-1].copy()


def _font(size: int) -> Any:
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError):  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def draw_text(image: ImageArray, lines: list[str], corner: str = "top-left") -> ImageArray:
    """``lines`` drawn on a translucent white box in a corner of ``image`` (a new array).

    Args:
        image: shape (H, W, 3) RGB.
        lines: text lines, top to bottom.
        corner: ``"top-left"`` or ``"bottom-left"``.
    """
    from PIL import Image, ImageDraw

    h = image.shape[0]
    size = max(10, h // 24)
    font = _font(size)
    base = Image.fromarray(image).convert("RGBA")
    layer = Image.new("RGBA", base.size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(layer)
    pad = max(3, size // 3)
    text = "\n".join(lines)
    box = draw.multiline_textbbox((0, 0), text, font=font, spacing=pad // 2)
    tw, th = box[2] - box[0], box[3] - box[1]
    x0 = pad
    y0 = pad if corner == "top-left" else h - th - 3 * pad
    draw.rectangle((x0 - pad // 2, y0 - pad // 2, x0 + tw + pad, y0 + th + 2 * pad // 1),
                   fill=(255, 255, 255, 190))  # fmt: skip
    draw.multiline_text((x0 + pad // 2 - box[0], y0 + pad // 2 - box[1]), text,
                        fill=(20, 20, 20, 255), font=font, spacing=pad // 2)  # fmt: skip
    return np.asarray(Image.alpha_composite(base, layer).convert("RGB"), dtype=np.uint8)


# ============================================================================ the video
@dataclass(frozen=True)
class VideoResult:
    """What :func:`write_video` wrote.

    Attributes:
        path: the video file.
        format: ``"mp4"`` or ``"gif"``.
        frames: number of frames.
        width, height: frame size [px].
        fps: frames per second.
        duration_s: playing time of the video, frames / fps [s].
        plan_duration_s: plan time covered [s].
        bytes: file size.
        wall_time_s: wall time of rendering and encoding [s].
        simulation: the controller of the simulated execution shown, or None.
        final_orientation_error_deg: simulated final orientation against the plan's last
            sample [deg], None without simulation.
    """

    path: str
    format: str
    frames: int
    width: int
    height: int
    fps: float
    duration_s: float
    plan_duration_s: float
    bytes: int
    wall_time_s: float
    simulation: str | None
    final_orientation_error_deg: float | None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict of every field."""
        return dataclasses.asdict(self)


def _camera(
    renderer: OffscreenRenderer, hand: HandModel, camera: CameraSettings, object_start: FloatArray
) -> None:
    cam = renderer.camera
    m = hand.model
    if camera.name is not None:
        cid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera.name)
        if cid < 0:
            names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_CAMERA, i) or f"#{i}"
                     for i in range(m.ncam)]  # fmt: skip
            raise ReorientError(
                f"the plan's model has no camera {camera.name!r} (cameras: "
                f"{', '.join(names) or 'none'}); use --azimuth/--elevation/--distance instead"
            )
        cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        cam.fixedcamid = cid
        return
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = (
        0.5 * (m.stat.center + object_start) if camera.lookat is None else camera.lookat
    )
    cam.distance = (camera.distance if camera.distance is not None
                    else DISTANCE_PER_EXTENT * float(m.stat.extent))  # fmt: skip
    cam.azimuth = camera.azimuth
    cam.elevation = camera.elevation


def _decorator(
    hand: HandModel,
    track: Track,
    k: int,
    traces: _Traces | None,
    force_scale: float,
    line_px: float,
) -> Callable[[mujoco.MjvScene], None]:
    """The drawing aids of time index ``k`` of ``track`` (``hand`` holds that state).

    ``line_px`` is the traces' width [px].
    """

    def decorate(scene: mujoco.MjvScene) -> None:
        aids = _Scene(scene, hand.object_radius, line_px)
        R, p = hand.object_pose()
        for c, finger in enumerate(track.contact_fingers):
            colour = finger_colour(finger)
            if traces is not None:
                solid = _rgba(colour)
                dark = solid * np.array([0.4, 0.4, 0.4, 1.0], np.float32)  # on the plate
                aids.polyline(traces.on_object[c], R, p, solid, p, outward=True)
                Rp, pp = hand.contact_geom_pose(finger)
                aids.polyline(traces.on_plate[c], Rp, pp, dark, p, outward=False)
            x = track.contact_points[k, c]
            if not np.all(np.isfinite(x)):
                continue
            if track.contact_forces is not None and force_scale > 0:
                f = track.contact_forces[k, c]
                aids.segment(x - force_scale * f, x, _rgba(colour, 0.9),
                             kind=mujoco.mjtGeom.mjGEOM_ARROW, width=1.2 * aids.width)  # fmt: skip

    return decorate


def _caption(plan: PlanFile, track: Track, k: int, n_segments: int) -> list[str]:
    seg = int(track.segment[k])
    target = "goal" if seg + 1 >= n_segments else f"subgoal {seg + 1} of {n_segments - 1}"
    return [f"t = {track.t[k]:5.2f} s", f"segment {seg + 1}/{n_segments}: to {target}"]


def _orientation_error_deg(a: Track, b: Track, k: int) -> float:
    return math.degrees(so3.geodesic_angle(a.rotation(k), b.rotation(k)))


def _rendering_hand(plan: PlanFile, xml: str) -> HandModel:
    """A rendering copy of the plan's model, its plates translucent (the traces show)."""
    hand = plan.hand("plan model (rendering copy)", xml)
    m = hand.model
    for g in hand.contact_geom_ids:
        mat = int(m.geom_matid[g])
        if mat >= 0:
            m.mat_rgba[mat, 3] = min(float(m.mat_rgba[mat, 3]), PLATE_ALPHA)
        m.geom_rgba[g, 3] = min(float(m.geom_rgba[g, 3]), PLATE_ALPHA)
    return hand


def write_video(
    plan: PlanFile,
    path: str | os.PathLike[str],
    settings: VideoSettings | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> VideoResult:
    """Render ``plan`` (and, if asked, its simulated execution) to an MP4 or GIF file.

    Args:
        plan: a successful plan.
        path: output file; ``.mp4`` or ``.gif``, written atomically.
        settings: what to render; :class:`VideoSettings` defaults if None.
        progress: called as ``progress(frames_done, frames_total)`` after each frame.

    Returns:
        The :class:`VideoResult`.

    Raises:
        ReorientError: an unsuccessful plan, an unknown extension, an unwritable path, an
            odd frame size for MP4, a camera the model lacks, or no offscreen OpenGL
            context (with the backends to try).
    """
    settings = settings or VideoSettings()
    target = check_writable(path)
    fmt = video_format(target)
    check_playable(plan)
    width, height = settings.size
    if fmt == "mp4" and (width % 2 or height % 2):
        raise ReorientError(f"MP4 (H.264, yuv420p) needs an even width and height, got "
                            f"{width}x{height}")  # fmt: skip
    wall0 = time.perf_counter()
    side = settings.simulation is not None and settings.layout == "side"
    panel = (width - width // 2, height) if side else (width, height)

    xml = video_xml(plan, panel, settings.samples)
    hand = _rendering_hand(plan, xml)
    t0, t1 = float(plan.t[0]), float(plan.t[-1])
    times = frame_times(t0, t1, settings.fps, settings.speed)
    # The tracks hold the frame times and, for smooth traces at any frame rate, a fine grid.
    rows_t = np.union1d(times, frame_times(t0, t1, TRACE_RATE)) if settings.traces else times
    frame_rows = np.searchsorted(rows_t, times)
    tracks = [plan_track(plan, hand, rows_t)]
    hands = [hand]
    if settings.simulation is not None:
        tracks.append(simulation_track(plan, rows_t, settings.simulation))
        hands.append(_rendering_hand(plan, xml))
    traces = [_Traces(len(tr.contact_fingers)) if settings.traces else None for tr in tracks]
    f_max = float(np.linalg.norm(plan.contact_forces, axis=-1).max(initial=0.0))
    force_scale = 1.2 * hand.object_radius / f_max if f_max > 0 and settings.forces else 0.0
    n_segments = int(plan.segment.max()) + 1

    try:
        renderer = _Renderer(hand, *panel)
    except RuntimeError as exc:
        raise ReorientError(
            f"cannot render offscreen: {exc}; set MUJOCO_GL=egl or MUJOCO_GL=osmesa"
        ) from None
    n = times.size
    try:
        _camera(renderer, hand, settings.camera, plan.object_pos[0])
        with _temporary_beside(target) as tmp:
            writer = _writer(fmt, tmp, (width, height), settings.fps)
            try:
                done = -1
                for k in range(n):
                    row = int(frame_rows[k])
                    for h, tr, trace in zip(hands, tracks, traces, strict=True):
                        for r in range(done + 1, row + 1):  # the rows since the last frame
                            h.set_state(tr.q[r], tr.rotation(r), tr.object_pos[r])
                            if trace is not None:
                                trace.add(h, tr, r)
                    done = row
                    writer.add(_frame(plan, settings, renderer, hands, tracks, traces, row,
                                      force_scale, n_segments, panel))  # fmt: skip
                    if progress is not None:
                        progress(k + 1, n)
            except BaseException:
                writer.abort()
                raise
            writer.close()
    finally:
        renderer.close()
    final_error = (
        _orientation_error_deg(tracks[0], tracks[1], int(frame_rows[-1]))
        if len(tracks) > 1
        else None
    )
    return VideoResult(
        path=str(target), format=fmt, frames=n, width=width, height=height,
        fps=settings.fps, duration_s=n / settings.fps,
        plan_duration_s=float(times[-1] - times[0]), bytes=target.stat().st_size,
        wall_time_s=time.perf_counter() - wall0, simulation=settings.simulation,
        final_orientation_error_deg=final_error,
    )  # fmt: skip


def _frame(
    plan: PlanFile,
    settings: VideoSettings,
    renderer: _Renderer,
    hands: list[HandModel],
    tracks: list[Track],
    traces: list[_Traces | None],
    k: int,
    force_scale: float,
    n_segments: int,
    panel: tuple[int, int],
) -> ImageArray:
    """One frame: the plan alone, or plan and simulation side by side or overlaid."""
    caption = _caption(plan, tracks[0], k, n_segments)
    px = max(2.0, panel[1] / 160)
    if len(tracks) == 1:
        aids = _decorator(hands[0], tracks[0], k, traces[0], force_scale, px)
        image = renderer.draw(hands[0], aids)
        return draw_text(image, caption)
    error = _orientation_error_deg(tracks[0], tracks[1], k)
    sim_line = f"{tracks[1].source}: {error:.2f} deg from plan"
    if settings.layout == "overlay":
        image = renderer.draw(hands[1], _decorator(hands[1], tracks[1], k, traces[1], 0.0, px),
                              ghost=hands[0])  # fmt: skip
        return draw_text(image, [*caption, sim_line, "plan: translucent"])
    plan_aids = _decorator(hands[0], tracks[0], k, traces[0], force_scale, px)
    left = renderer.draw(hands[0], plan_aids)
    right = renderer.draw(hands[1], _decorator(hands[1], tracks[1], k, traces[1], 0.0, px))
    left = draw_text(left, [*caption, "plan"])
    right = draw_text(right, [sim_line])
    width = settings.size[0]
    return np.ascontiguousarray(np.hstack([left[:, : width // 2], right]))


__all__ = [
    "CameraSettings",
    "VideoResult",
    "VideoSettings",
    "draw_text",
    "finger_colour",
    "parse_size",
    "video_format",
    "write_video",
]
