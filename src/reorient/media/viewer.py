"""Replay a plan in MuJoCo's interactive viewer, at real time, with pause and scrub keys.

:func:`view_plan` opens ``mujoco.viewer.launch_passive`` on a rendering copy of the plan's
model (the object with its axes, as the report draws it) and moves it along the plan (or its
execution in MuJoCo's physics, ``simulation=...``) at ``speed`` plan seconds per second. The
plan's current contact points are drawn as dots in the fingers' colours (with a simulation,
they show where the plan wanted the contacts while the simulated hand moves).

Keys (:class:`Playback`): space pauses and resumes (at the end it restarts), the left and
right arrows step back and forward by 0.1 s of plan time (and pause), Home and End jump to
the start and the end, ``-`` and ``=`` halve and double the speed.

Where no display exists (no ``DISPLAY``/``WAYLAND_DISPLAY`` on Linux, or GLFW cannot start),
:func:`display_problem` says why and :func:`view_plan` raises a one-line ReorientError.
"""

from __future__ import annotations

import os
import sys
import threading
import time
import warnings
from dataclasses import dataclass

import numpy as np

from reorient.errors import ReorientError
from reorient.execution.playback import (
    Track,
    check_playable,
    frame_times,
    plan_track,
    simulation_track,
)
from reorient.plans.plan_file import PlanFile

#: Rate of the precomputed tracks the viewer shows [Hz].
TRACK_RATE = 200.0
#: Plan time stepped by one press of an arrow key [s].
SCRUB_STEP = 0.1
#: Slowest and fastest playback speeds.
SPEED_RANGE = (1.0 / 64.0, 64.0)

# GLFW key codes (the viewer's key callback receives them).
KEY_SPACE = 32
KEY_MINUS = 45
KEY_EQUAL = 61
KEY_RIGHT = 262
KEY_LEFT = 263
KEY_HOME = 268
KEY_END = 269

KEYS_HELP = ("space: pause/resume   left/right: -/+ 0.1 s   Home/End: start/end   "
             "-/=: half/double speed")  # fmt: skip


@dataclass
class Playback:
    """The replay clock: plan time, pause and speed, moved by wall time and by keys.

    Attributes:
        t_start, t_end: the plan's time span [s].
        speed: plan seconds per wall second.
        t: the plan time shown [s].
        paused: whether wall time moves ``t``.
    """

    t_start: float
    t_end: float
    speed: float = 1.0
    t: float = float("nan")
    paused: bool = False

    def __post_init__(self) -> None:
        if not self.t_end >= self.t_start:
            raise ReorientError(f"t_end {self.t_end} < t_start {self.t_start}")
        if not (SPEED_RANGE[0] <= self.speed <= SPEED_RANGE[1]):
            raise ReorientError(f"speed must be in [{SPEED_RANGE[0]:g}, {SPEED_RANGE[1]:g}], "
                                f"got {self.speed:g}")  # fmt: skip
        if self.t != self.t:  # NaN: start at the beginning
            self.t = self.t_start
        self._lock = threading.Lock()

    def advance(self, wall_seconds: float) -> float:
        """Move ``t`` by ``speed * wall_seconds`` unless paused; stop (pause) at the end."""
        with self._lock:
            if not self.paused:
                self.t = min(self.t_end, self.t + self.speed * max(0.0, wall_seconds))
                if self.t >= self.t_end:
                    self.paused = True
            return self.t

    def key(self, keycode: int) -> None:
        """React to one key press (GLFW key code); other keys are ignored."""
        with self._lock:
            if keycode == KEY_SPACE:
                if self.paused and self.t >= self.t_end:
                    self.t = self.t_start
                self.paused = not self.paused
            elif keycode in (KEY_LEFT, KEY_RIGHT):
                step = SCRUB_STEP if keycode == KEY_RIGHT else -SCRUB_STEP
                self.t = min(self.t_end, max(self.t_start, self.t + step))
                self.paused = True
            elif keycode == KEY_HOME:
                self.t = self.t_start
            elif keycode == KEY_END:
                self.t = self.t_end
                self.paused = True
            elif keycode == KEY_MINUS:
                self.speed = max(SPEED_RANGE[0], self.speed / 2)
            elif keycode == KEY_EQUAL:
                self.speed = min(SPEED_RANGE[1], self.speed * 2)

    def index(self, rate: float) -> int:
        """Index of the shown time in a track sampled at ``rate`` [Hz] from ``t_start``."""
        return int(round((self.t - self.t_start) * rate))


def display_problem() -> str | None:
    """Why no interactive window can open here, or None if one can.

    Linux needs ``DISPLAY`` (X11) or ``WAYLAND_DISPLAY``, and GLFW must initialise on it;
    macOS needs the script to run under ``mjpython`` (MuJoCo's rule for ``launch_passive``).
    """
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return "no display (DISPLAY and WAYLAND_DISPLAY are unset)"
    try:
        import glfw
    except Exception as exc:  # the GLFW library itself is missing
        return f"GLFW is not available ({exc.__class__.__name__}: {exc})"
    with warnings.catch_warnings():  # GLFW warns before init() returns False
        warnings.simplefilter("ignore")
        started = glfw.init()
    if not started:
        return f"GLFW cannot open a window on display {os.environ.get('DISPLAY', '?')!r}"
    return None  # GLFW stays initialised: the viewer uses it (a second init is a no-op)


def view_plan(
    plan: PlanFile,
    simulation: str | None = None,
    speed: float = 1.0,
    close_after: float | None = None,
) -> Playback:
    """Replay ``plan`` (or its simulated execution) in MuJoCo's viewer until it is closed.

    Args:
        plan: a successful plan.
        simulation: None to show the plan, or a controller (``"ff"``, ``"pd"``, ``"ff+pd"``)
            to show the plan's execution in MuJoCo's physics (computed before the window
            opens).
        speed: plan seconds per wall second.
        close_after: close the window after this many wall seconds (None: when the user
            closes it).

    Returns:
        The replay clock as the window closed (the plan time shown, paused, speed).

    Raises:
        ReorientError: an unsuccessful plan, or no display (the message says why).
    """
    check_playable(plan)
    problem = display_problem()
    if problem is not None:
        raise ReorientError(f"cannot open MuJoCo's viewer: {problem}; "
                            "use `reorient video` to render offscreen instead")  # fmt: skip
    import mujoco
    import mujoco.viewer

    from reorient.media.report import render_xml
    from reorient.media.video import finger_colour

    m = plan.model
    hand = plan.hand(
        "plan model (viewer copy)",
        render_xml(m["xml"], m["object_body"], m["object_geom"], (640, 480)),
    )
    times = frame_times(float(plan.t[0]), float(plan.t[-1]), TRACK_RATE)
    planned = plan_track(plan, hand, times)
    shown: Track = planned if simulation is None else simulation_track(plan, times, simulation)
    clock = Playback(float(times[0]), float(times[-1]), speed)
    print(f"reorient view: {shown.source}, {times[-1] - times[0]:.2f} s; {KEYS_HELP}")
    dot = np.full(3, 0.06 * hand.object_radius)
    eye = np.eye(3).ravel()
    before = set(threading.enumerate())
    with mujoco.viewer.launch_passive(hand.model, hand.data, key_callback=clock.key) as v:
        last = opened = time.perf_counter()
        while v.is_running():
            if close_after is not None and last - opened > close_after:
                break
            now = time.perf_counter()
            clock.advance(now - last)
            last = now
            k = min(max(clock.index(TRACK_RATE), 0), shown.n_times - 1)
            with v.lock():
                hand.set_state(shown.q[k], shown.rotation(k), shown.object_pos[k])
                scn = v.user_scn
                scn.ngeom = 0
                for c, finger in enumerate(planned.contact_fingers):
                    if scn.ngeom >= scn.maxgeom:
                        break
                    rgba = np.array([int(finger_colour(finger)[i:i + 2], 16) / 255
                                     for i in (1, 3, 5)] + [1.0], np.float32)  # fmt: skip
                    mujoco.mjv_initGeom(scn.geoms[scn.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE,
                                        dot, planned.contact_points[k, c], eye, rgba)  # fmt: skip
                    scn.ngeom += 1
            v.sync()
            time.sleep(max(0.0, 1.0 / 60.0 - (time.perf_counter() - now)))
    # Let the viewer's thread destroy its window before this process may exit (a daemon
    # thread cut off while swapping buffers crashes in GLX).
    for thread in set(threading.enumerate()) - before:
        thread.join(timeout=5.0)
    return clock
