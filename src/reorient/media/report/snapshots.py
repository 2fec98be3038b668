"""MuJoCo offscreen snapshots of a plan (Figs. 2 and 13) from the model embedded in it."""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import mujoco
import numpy as np
from matplotlib.figure import Figure as MplFigure
from numpy.typing import NDArray

from reorient.errors import ReorientError
from reorient.media.report._common import _RENDER_PREFIX, DPI, SNAPSHOT_SIZE
from reorient.media.report.quantities import finger_chain_bodies, subgoal_times
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import PlanFile

FloatArray = NDArray[np.float64]


# ============================================================================ snapshots
def render_xml(xml: str, object_body: str, object_geom: str, size: tuple[int, int]) -> str:
    """The plan's MJCF with drawing aids for rendering (the plan itself is not changed).

    Adds a checkered texture on the object, three axis rods fixed to the object (x red,
    y green, z blue; no mass, no collisions), a light gradient sky, and an offscreen buffer
    of at least ``size`` = (width, height) pixels.

    Raises:
        ReorientError: the XML cannot be parsed or lacks the object body or geom.
    """
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise ReorientError(f"plan model XML does not parse: {exc}") from None
    body = root.find(f".//body[@name='{object_body}']")
    geom = root.find(f".//geom[@name='{object_geom}']")
    label = object_geom.removeprefix("body:")
    if geom is None and body is not None and label != object_geom and "#" in label:
        # An unnamed geom, labelled body:<body>#<k> by the hand description.
        owner, _, index = label.rpartition("#")
        geoms = body.findall("geom") if owner == object_body else []
        geom = geoms[int(index)] if index.isdigit() and int(index) < len(geoms) else None
    if body is None or geom is None:
        raise ReorientError(f"plan model has no body {object_body!r} or geom {object_geom!r}")
    asset = root.find("asset")
    if asset is None:
        asset = ET.SubElement(root, "asset")
    has_sky = any(t.get("type") == "skybox" for t in root.iter("texture"))
    if not has_sky:
        ET.SubElement(asset, "texture", type="skybox", builtin="gradient", rgb1="1 1 1",
                      rgb2="0.78 0.82 0.88", width="256", height="256")
    ET.SubElement(asset, "texture", name=f"{_RENDER_PREFIX}checker", type="cube",
                  builtin="checker", rgb1="0.96 0.84 0.35", rgb2="0.62 0.42 0.16",
                  width="128", height="128")
    ET.SubElement(asset, "material", name=f"{_RENDER_PREFIX}object",
                  texture=f"{_RENDER_PREFIX}checker", specular="0.2")
    geom.attrib.pop("rgba", None)
    geom.set("material", f"{_RENDER_PREFIX}object")
    radius = float((geom.get("size") or "0.1").split()[0])
    for k, colour in enumerate(("0.85 0.1 0.1 1", "0.1 0.7 0.1 1", "0.1 0.25 0.9 1")):
        end = np.zeros(3)
        end[k] = 1.45 * radius
        ET.SubElement(body, "geom", name=f"{_RENDER_PREFIX}axis{k}", type="capsule",
                      fromto="0 0 0 " + " ".join(f"{v:.6g}" for v in end),
                      size=f"{0.06 * radius:.6g}", rgba=colour, contype="0", conaffinity="0",
                      density="0", group="2")
    visual = root.find("visual")
    if visual is None:
        visual = ET.SubElement(root, "visual")
    glob = visual.find("global")
    if glob is None:
        glob = ET.SubElement(visual, "global")
    glob.set("offwidth", str(max(int(glob.get("offwidth", "640")), size[0])))
    glob.set("offheight", str(max(int(glob.get("offheight", "480")), size[1])))
    return ET.tostring(root, encoding="unicode")


def _gl_context_class() -> Any:
    """The GLContext class of the backend named by ``MUJOCO_GL`` (``egl`` when unset)."""
    backend = (os.environ.get("MUJOCO_GL") or "egl").strip().lower()
    if backend == "osmesa":
        from mujoco.osmesa import GLContext as OsmesaContext

        return OsmesaContext
    if backend == "glfw":
        from mujoco.glfw import GLContext as GlfwContext

        return GlfwContext
    from mujoco.egl import GLContext as EglContext

    return EglContext


class OffscreenRenderer:
    """MuJoCo offscreen rendering of a :class:`HandModel`'s current state.

    Reads the hand's ``model``/``data`` (set by :meth:`HandModel.set_state`) and only draws;
    it runs no ``mj_*`` computation.
    """

    def __init__(self, hand: HandModel, width: int, height: int) -> None:
        """Create the OpenGL context and MuJoCo's render context.

        Raises:
            RuntimeError: no OpenGL context can be made (no EGL/OSMesa available).
        """
        self.hand = hand
        self.width, self.height = width, height
        try:
            self._gl = _gl_context_class()(width, height)
            self._gl.make_current()
        except Exception as exc:  # the backends raise various errors
            raise RuntimeError(f"no offscreen OpenGL context: {exc}") from exc
        self._context = mujoco.MjrContext(hand.model, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._scene = mujoco.MjvScene(hand.model, maxgeom=1000)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[2] = 1
        self.camera = mujoco.MjvCamera()

    def render(self) -> NDArray[np.uint8]:
        """The current state as an RGB image, shape (height, width, 3)."""
        self._gl.make_current()
        mujoco.mjv_updateScene(self.hand.model, self.hand.data, self._option, None,
                               self.camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        viewport = mujoco.MjrRect(0, 0, self.width, self.height)
        mujoco.mjr_render(viewport, self._scene, self._context)
        rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, viewport, self._context)
        return rgb[::-1].copy()

    def close(self) -> None:
        """Free MuJoCo's render context and the OpenGL context."""
        self._gl.make_current()
        self._context.free()
        self._gl.free()


@contextmanager
def offscreen(hand: HandModel, width: int, height: int) -> Iterator[OffscreenRenderer]:
    """An :class:`OffscreenRenderer`, closed on exit."""
    renderer = OffscreenRenderer(hand, width, height)
    try:
        yield renderer
    finally:
        renderer.close()


def snapshot_states(plan: PlanFile) -> list[tuple[str, FloatArray, FloatArray, FloatArray]]:
    """(title, q, R_base_object, p_base_object) of C_init, each subgoal and the goal."""
    chain = plan.data["subgoals"]
    times = subgoal_times(plan)
    states = []
    for n, node in enumerate(chain):
        if n == 0:
            title = "initial grasp C_init, t = 0 s"
        elif plan.success and n == len(chain) - 1:
            title = f"goal, t = {times[n - 1]:.1f} s"
        else:
            t = f", t = {times[n - 1]:.1f} s" if n - 1 < len(times) else ""
            title = f"subgoal {n}{t}"
        states.append((title, np.asarray(node["q"], dtype=np.float64),
                       np.asarray(node["R"], dtype=np.float64),
                       np.asarray(node["x"], dtype=np.float64)))
    return states


def render_snapshots(plan: PlanFile) -> list[tuple[str, NDArray[np.uint8]]]:
    """MuJoCo pictures of C_init, each subgoal and the goal, titled (Figs. 2 and 13)."""
    m = plan.model
    xml = render_xml(m["xml"], m["object_body"], m["object_geom"], SNAPSHOT_SIZE)
    hand = plan.hand("plan model (rendering copy)", xml)
    images = []
    with offscreen(hand, *SNAPSHOT_SIZE) as renderer:
        centre = np.asarray(plan.task["x_init"], dtype=np.float64)
        renderer.camera.lookat[:] = centre - np.array([0.0, 0.0, 0.09])
        renderer.camera.distance = 0.8
        if any(f.contact_geom_type != "box" for f in hand.description.fingers):
            # Another hand than the paper's: frame the object and the finger chains.
            q0, R0, p0 = snapshot_states(plan)[0][1:]
            hand.set_state(q0, R0, p0)
            bodies = [b for chain in finger_chain_bodies(hand) for b in chain]
            reach = float(np.max(np.linalg.norm(hand.data.xpos[bodies] - centre, axis=1)))
            renderer.camera.lookat[:] = centre
            renderer.camera.distance = 3.0 * max(reach, 1e-3)
        renderer.camera.elevation = -18.0
        renderer.camera.azimuth = 240.0
        for title, q, R, p in snapshot_states(plan):
            hand.set_state(q, R, p)
            images.append((title, renderer.render()))
    return images


def figure_snapshots(images: Sequence[tuple[str, NDArray[np.uint8]]]) -> MplFigure:
    """Figs. 2/13: the snapshots in a grid of up to four columns, titled."""
    n = len(images)
    cols = min(4, n)
    rows = math.ceil(n / cols)
    w_in = SNAPSHOT_SIZE[0] / DPI
    h_in = SNAPSHOT_SIZE[1] / DPI
    fig = MplFigure(figsize=(cols * w_in * 0.75, rows * (h_in * 0.75 + 0.3)), dpi=DPI,
                    layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    for ax, (title, image) in zip(axes, images, strict=False):
        ax.imshow(image)
        ax.set_title(title, fontsize=9)
    for ax in axes:
        ax.set_axis_off()
    fig.suptitle("object axes: x red, y green, z blue", fontsize=9, color="0.3")
    return fig
