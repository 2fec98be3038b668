"""``reorient view``: the replay clock, the headless exit, and (under Xvfb) a real window."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from cli_helpers import run_cli
from reorient.media.viewer import (
    KEY_END,
    KEY_EQUAL,
    KEY_HOME,
    KEY_LEFT,
    KEY_MINUS,
    KEY_RIGHT,
    KEY_SPACE,
    SCRUB_STEP,
    Playback,
)


def test_playback_runs_at_speed_and_stops_at_the_end() -> None:
    clock = Playback(0.0, 7.0, speed=2.0)
    assert clock.advance(1.0) == 2.0
    assert clock.advance(10.0) == 7.0 and clock.paused
    clock.key(KEY_SPACE)  # at the end: restart
    assert clock.t == 0.0 and not clock.paused


def test_playback_keys_pause_scrub_and_jump() -> None:
    clock = Playback(1.0, 3.0)
    clock.key(KEY_SPACE)
    assert clock.paused and clock.advance(5.0) == 1.0  # paused: wall time does not move t
    clock.key(KEY_RIGHT)
    clock.key(KEY_RIGHT)
    assert clock.t == pytest.approx(1.0 + 2 * SCRUB_STEP)
    clock.key(KEY_LEFT)
    assert clock.t == pytest.approx(1.0 + SCRUB_STEP)
    for _ in range(100):
        clock.key(KEY_LEFT)
    assert clock.t == 1.0  # clamped at the start
    clock.key(KEY_END)
    assert clock.t == 3.0 and clock.paused
    clock.key(KEY_HOME)
    assert clock.t == 1.0
    clock.key(KEY_EQUAL)
    assert clock.speed == 2.0
    clock.key(KEY_MINUS)
    clock.key(KEY_MINUS)
    assert clock.speed == 0.5
    clock.key(ord("q"))  # other keys: ignored
    assert clock.t == 1.0 and clock.speed == 0.5
    assert clock.index(200.0) == 0


def test_headless_view_exits_2_with_one_line(
    paper_plan_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    code, out, err = run_cli(["view", str(paper_plan_path)], capsys)
    assert code == 2 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "no display" in lines[0] and "reorient video" in lines[0]


def test_view_of_a_missing_plan_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, _, err = run_cli(["view", str(tmp_path / "none.json")], capsys)
    assert code == 2 and "does not exist" in err


@pytest.fixture()
def virtual_display(monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """A private Xvfb display, or a skip where Xvfb is not installed."""
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        pytest.skip("Xvfb is not installed (apt-get install xvfb) for the viewer's window test")
    display = f":{200 + os.getpid() % 500}"
    proc = subprocess.Popen([xvfb, display, "-screen", "0", "800x600x24", "-nolisten", "tcp"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        socket = Path(f"/tmp/.X11-unix/X{display[1:]}")
        for _ in range(100):
            if socket.exists() or proc.poll() is not None:
                break
            time.sleep(0.05)
        if not socket.exists():
            pytest.skip(f"Xvfb did not start on {display}")
        monkeypatch.setenv("DISPLAY", display)
        yield display
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_viewer_plays_the_plan_in_a_window(paper_plan_path: Path, virtual_display: str) -> None:
    """The passive viewer opens on a display, the clock moves, and it closes cleanly.

    It runs in a child process: GLFW keeps its X connection open until the process exits,
    and the display must outlive it.
    """
    script = (
        "import sys\n"
        "from reorient.plans.plan_file import read_plan\n"
        "from reorient.media.viewer import view_plan\n"
        "clock = view_plan(read_plan(sys.argv[1]), close_after=1.5)\n"
        "print(clock.t_start, clock.t, clock.t_end)\n"
    )
    proc = subprocess.run([sys.executable, "-c", script, str(paper_plan_path)],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    t_start, t, t_end = (float(v) for v in proc.stdout.split()[-3:])
    assert t_start < t <= t_end
