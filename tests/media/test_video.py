"""``reorient video``: real offscreen renders of a real plan, decoded back (issue 16).

Frames are small (96x64) and few (a replay at high speed) to keep the suite fast on a
software OpenGL renderer; the content checks look below the corner text, so a frame that
changes only in its caption does not count as changing.
"""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest
from PIL import Image

from cli_helpers import run_cli
from reorient import so3
from reorient.errors import ReorientError
from reorient.execution.playback import frame_times, plan_track, simulation_track
from reorient.execution.simulation import (
    ContactParameters,
    MonitorParameters,
    simulate_plan,
    step_times,
)
from reorient.media.video import CameraSettings, VideoSettings, draw_text, parse_size, write_video
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import PlanFile, read_plan

SMALL = VideoSettings(fps=2.0, size=(96, 64), speed=2.0, samples=0)


@pytest.fixture(scope="module")
def plan(paper_plan_path: Path) -> PlanFile:
    return read_plan(paper_plan_path)


def _expected_frames(plan: PlanFile, settings: VideoSettings) -> int:
    return frame_times(float(plan.t[0]), float(plan.t[-1]), settings.fps, settings.speed).size


def _mp4_frames(path: Path) -> list[np.ndarray]:
    with imageio.get_reader(path, format="FFMPEG") as reader:
        return [np.asarray(f) for f in reader]


def _gif_frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as im:
        frames = []
        for k in range(im.n_frames):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB")))
    return frames


def _check_content(frames: list[np.ndarray], width: int, height: int) -> None:
    """Every frame has the size, none is blank, and the scene (below the caption) moves."""
    for f in frames:
        assert f.shape == (height, width, 3)
        assert f.std() > 10.0, "a blank frame"
    scene = [f[height // 2 :].astype(np.float64) for f in frames]
    change = max(np.abs(s - scene[0]).mean() for s in scene[1:])
    assert change > 1.0, f"the scene does not move (mean change {change:.2f} of 255)"


def test_frame_times_cover_the_plan() -> None:
    t = frame_times(0.0, 7.0, 30.0, 1.0)
    assert t.size == 211 and t[0] == 0.0 and t[-1] == pytest.approx(7.0)
    assert frame_times(0.0, 7.0, 2.0, 2.0).size == 8  # 0, 1, ..., 7 s of plan
    assert frame_times(0.0, 6.999, 1.0, 1.0).size == 7


def test_plan_track_is_exact_at_the_samples(plan: PlanFile, hand: HandModel) -> None:
    """At a sample time the track is the sample (a segment boundary shows the later one)."""
    last = np.r_[np.diff(plan.t) > 0, True]  # the later sample of a repeated time
    track = plan_track(plan, hand, plan.t[last])
    np.testing.assert_array_equal(track.q, plan.q[last])
    np.testing.assert_array_equal(track.object_pos, plan.object_pos[last])
    np.testing.assert_array_equal(track.contact_points, plan.contact_points[last])
    for k, quat in enumerate(plan.object_quat[last]):
        assert so3.geodesic_angle(track.rotation(k), so3.quat_to_matrix(quat)) < 1e-12


def test_simulation_track_is_simulate_plan_bit_for_bit(plan: PlanFile) -> None:
    """The simulated states the video shows are those of `reorient simulate`, at every step.

    Both come out of simulate_plan's one step loop (the track through its recording hook):
    recorded at every integration step, the track and the simulation's series are the same
    arrays; a track that ends early (its recorder stops the loop) is their beginning.
    """
    dt = ContactParameters().timestep
    result = simulate_plan(plan, monitor=MonitorParameters(record_rate=1.0 / dt))
    np.testing.assert_array_equal(result.t, step_times(plan, dt))  # every step recorded
    track = simulation_track(plan, result.t)
    np.testing.assert_array_equal(track.t, result.t)
    np.testing.assert_array_equal(track.q, result.q)
    np.testing.assert_array_equal(track.object_quat, result.object_quat)
    np.testing.assert_array_equal(track.object_pos, result.object_pos)
    touching = np.isfinite(track.contact_points[..., 0]).sum(axis=1)
    np.testing.assert_array_equal(touching, result.plates_in_contact)
    # MuJoCo's contact positions lie within the plate's tolerance of the planned ones
    every = slice(None, None, 10)
    planned = plan_track(plan, HandModel.from_xml_string(plan.model["xml"]), result.t[every])
    gap = np.linalg.norm(track.contact_points[every] - planned.contact_points, axis=-1)
    assert np.nanmax(gap) < 0.01
    # frame times between steps: the nearest step; an early end leaves the states unchanged
    head = result.t.size // 8
    early = simulation_track(plan, result.t[:head] + 0.4 * dt)
    np.testing.assert_array_equal(early.q, result.q[:head])
    np.testing.assert_array_equal(early.object_quat, result.object_quat[:head])
    np.testing.assert_array_equal(early.contact_points, track.contact_points[:head])


def test_mp4_decodes_with_the_frames_and_size(plan: PlanFile, tmp_path: Path) -> None:
    out = tmp_path / "plan.mp4"
    result = write_video(plan, out, SMALL)
    frames = _mp4_frames(out)
    assert len(frames) == result.frames == _expected_frames(plan, SMALL)
    _check_content(frames, 96, 64)
    assert result.bytes == out.stat().st_size > 0
    assert [p.name for p in tmp_path.iterdir()] == ["plan.mp4"]  # no temporary left


def test_gif_decodes_with_the_frames_and_size(plan: PlanFile, tmp_path: Path) -> None:
    out = tmp_path / "plan.gif"
    settings = VideoSettings(fps=2.0, size=(80, 60), speed=2.0, samples=0)
    result = write_video(plan, out, settings)
    frames = _gif_frames(out)
    assert len(frames) == result.frames == _expected_frames(plan, settings)
    _check_content(frames, 80, 60)
    with Image.open(out) as im:
        assert im.info["duration"] == 500 and im.info["loop"] == 0


def test_traces_forces_and_caption_are_drawn(plan: PlanFile, tmp_path: Path) -> None:
    """The drawing aids change the picture; the caption changes its corner only."""
    half = float(plan.t[-1] - plan.t[0]) / 2
    view = CameraSettings(azimuth=60.0, elevation=-25.0)  # facing finger 2's plate
    base = dict(fps=1.0, speed=half, size=(160, 120), samples=0, camera=view)  # 3 frames
    variants = {"plain": {"traces": False}, "traces": {}, "forces": {"traces": False,
                                                                    "forces": True}}
    last = {}
    for name, extra in variants.items():
        result = write_video(plan, tmp_path / f"{name}.gif", VideoSettings(**base, **extra))  # type: ignore[arg-type]
        assert result.frames == 3
        last[name] = _gif_frames(tmp_path / f"{name}.gif")[-1].astype(int)
    for aid in ("traces", "forces"):
        changed = np.any(np.abs(last[aid] - last["plain"]) > 30, axis=2)
        assert changed.sum() >= 10, f"the {aid} are not visible"
    blank = np.full((60, 80, 3), 128, np.uint8)
    text = draw_text(blank, ["t = 1.00 s"])
    changed = np.argwhere(np.any(text != blank, axis=2))
    assert changed.size and changed[:, 0].max() < 30 and changed[:, 1].max() < 79


@pytest.mark.parametrize("layout", ["side", "overlay"])
def test_simulation_beside_or_over_the_plan(plan: PlanFile, tmp_path: Path, layout: str) -> None:
    out = tmp_path / f"{layout}.mp4"
    settings = VideoSettings(fps=1.0, size=(128, 64), speed=2.0, samples=0,
                             simulation="ff+pd", layout=layout)  # fmt: skip
    result = write_video(plan, out, settings)
    frames = _mp4_frames(out)
    assert len(frames) == result.frames == _expected_frames(plan, settings)
    _check_content(frames, 128, 64)
    if layout == "side":
        for f in frames:
            assert f[:, :64].std() > 10 and f[:, 64:].std() > 10
    assert result.final_orientation_error_deg is not None
    assert result.final_orientation_error_deg < 2.0  # the simulate command's tolerance


def test_interrupted_render_leaves_no_file(plan: PlanFile, tmp_path: Path) -> None:
    out = tmp_path / "plan.mp4"

    def stop(done: int, total: int) -> None:
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_video(plan, out, SMALL, progress=stop)
    assert list(tmp_path.iterdir()) == []


def test_bad_settings_raise() -> None:
    for kwargs in ({"fps": 0.0}, {"speed": -1.0}, {"size": (0, 0)}, {"samples": 9},
                   {"layout": "stacked"}):  # fmt: skip
        with pytest.raises(ReorientError):
            VideoSettings(**kwargs)  # type: ignore[arg-type]
    for text in ("0x0", "12", "axb", "1280x-720", "99999x10"):
        with pytest.raises(ReorientError):
            parse_size(text)
    assert parse_size("1280x720") == (1280, 720)


@pytest.mark.parametrize(
    "extra",
    [["--fps", "0"], ["--size", "0x0"], ["--speed", "0"], ["--size", "95x64"],
     ["--camera", "nope"], ["--camera", "nope", "--azimuth", "10"]],
)  # fmt: skip
def test_cli_bad_input_exits_2_without_a_file(
    paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str]
) -> None:
    out = tmp_path / "v.mp4"
    code, stdout, err = run_cli(["video", str(paper_plan_path), "--out", str(out), *extra],
                                capsys)  # fmt: skip
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("out", ["missing/v.mp4", "v.avi", "."])
def test_cli_unwritable_or_unknown_out_exits_2(
    paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], out: str
) -> None:
    code, _, err = run_cli(["video", str(paper_plan_path), "--out", str(tmp_path / out)], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_cli_missing_plan_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(["video", str(tmp_path / "none.json"), "--out",
                            str(tmp_path / "v.gif")], capsys)  # fmt: skip
    assert code == 2 and "does not exist" in err


def test_cli_writes_a_gif_and_json(
    paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    out = tmp_path / "v.gif"
    code, stdout, _ = run_cli(["video", str(paper_plan_path), "--out", str(out), "--fps", "1",
                               "--size", "64x48", "--speed", "4", "--samples", "0",
                               "--azimuth", "200", "--elevation", "-30", "--json"],
                              capsys)  # fmt: skip
    assert code == 0
    data = json.loads(stdout)
    assert data["frames"] == len(_gif_frames(out)) and data["format"] == "gif"


def test_cli_unsuccessful_plan_exits_2(
    paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    data = json.loads(paper_plan_path.read_text())
    data["success"] = False
    data["trajectory"] = {k: [] for k in data["trajectory"]}
    failed = tmp_path / "failed.json"
    failed.write_text(json.dumps(data))
    for argv in (["video", str(failed), "--out", str(tmp_path / "v.gif")],
                 ["export", str(failed), "--out", str(tmp_path / "t.csv")]):  # fmt: skip
        code, _, err = run_cli(argv, capsys)
        assert code == 2 and "no trajectory" in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["failed.json"]


def test_sigterm_during_a_render_leaves_no_file(paper_plan_path: Path, tmp_path: Path) -> None:
    """A render killed with SIGTERM unwinds: exit 130, no video and no temporary file."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "v.mp4"
    proc = subprocess.Popen(
        [sys.executable, "-m", "reorient.cli", "video", str(paper_plan_path), "--out", str(out),
         "--size", "64x48", "--fps", "60", "--samples", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        for _ in range(2400):  # wait until ffmpeg writes the temporary video (at most 120 s)
            if any(p.name.startswith(".v.mp4.") and p.stat().st_size > 0
                   for p in tmp_path.iterdir()):  # fmt: skip
                break
            if proc.poll() is not None:
                pytest.fail(f"the render ended before it could be interrupted: {proc.stderr}")
            time.sleep(0.05)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert err.strip().splitlines()[-1] == "reorient video: interrupted"
    assert list(tmp_path.iterdir()) == []
