"""``reorient report`` and :mod:`reorient.media.report` on a real plan of the paper's task (issue
6).

Figures are checked as files (PNG of the stated size, not blank); the page is opened in
headless Chromium (Debian's ``chromium`` + ``chromedriver``, driven by selenium) where it
must load without console errors, show the 3D view, and change the shown frame when the
slider is moved. The browser tests skip, with the reason, only where Chromium or selenium
is missing (``tools/ensure_chromium.sh`` installs Chromium for ``make test``).
"""

from __future__ import annotations

import dataclasses
import html
import io
import json
import math
import re
import shutil
import struct
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib import image as mpimg

from reorient import so3
from reorient.cli import main
from reorient.media import report
from reorient.plans.plan_file import read_plan

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
PLAN_FIGURES = {
    "fig02_snapshots.png", "fig11_orientation.png", "fig12_contact_paths.png",
    "fig15_gauss_sphere.png", "forces.png", "torques.png", "failures.png",
    "simulation_orientation_error.png",
}  # fmt: skip


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from a PNG's IHDR chunk; fails if the file is not a PNG."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name} is not a PNG"
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return int(width), int(height)


def pixel_std(source: Path | bytes) -> float:
    """Standard deviation of the RGB pixel values in [0, 1]."""
    img = mpimg.imread(io.BytesIO(source) if isinstance(source, bytes) else source)
    return float(np.asarray(img)[..., :3].std())


@pytest.fixture(scope="module")
def built(paper_plan_path: Path, tmp_path_factory: pytest.TempPathFactory) -> report.ReportResult:
    """The report of the real plan, written once for this module."""
    return report.build_report(paper_plan_path, tmp_path_factory.mktemp("report"))


@pytest.fixture
def failed_plan_path(paper_plan_path: Path, tmp_path: Path) -> Path:
    """The documented shape of a failed search: success false, [C_init], empty trajectory."""
    data = json.loads(paper_plan_path.read_text())
    data["success"] = False
    data["subgoals"] = data["subgoals"][:1]
    data["trajectory"] = {k: [] for k in data["trajectory"]}
    path = tmp_path / "failed.json"
    path.write_text(json.dumps(data))
    return path


# ----------------------------------------------------------------------------- figures
def test_every_figure_is_a_png_of_its_stated_size_and_not_blank(
    built: report.ReportResult,
) -> None:
    names = {f.name for f in built.figures}
    assert names == PLAN_FIGURES, built.notes
    page = built.index.read_text()
    for f in built.figures:
        assert f.path.parent == built.index.parent
        assert png_size(f.path) == (f.width, f.height), f.name
        assert f'src="{f.name}" width="{f.width}" height="{f.height}"' in page
        assert pixel_std(f.path) > 0.03, f"{f.name} looks blank"
    snapshots = next(f for f in built.figures if f.name == "fig02_snapshots.png")
    # six snapshots (C_init, four subgoals, goal for seed 2) in a grid of 4 columns
    assert snapshots.width >= 4 * report.SNAPSHOT_SIZE[0] * 0.7


def test_no_temporary_files_are_left(built: report.ReportResult) -> None:
    leftovers = [p.name for p in built.index.parent.iterdir() if p.name.startswith(".")]
    assert leftovers == []


def test_equivalent_axis_speed_matches_the_closed_form_of_eq_13(paper_plan_path: Path) -> None:
    """Finite differences of the file's quaternions against phi_E d'(t) of eq. (13)."""
    plan = read_plan(paper_plan_path)
    speed = report.equivalent_axis_speed(plan)
    dT = float(plan.task["segment_time"])
    R = report.object_rotations(plan)
    for s in report.segment_slices(plan):
        phi_E = so3.geodesic_angle(R[s.start], R[s.stop - 1])
        tau = (plan.t[s] - plan.t[s.start]) / dT
        closed = phi_E * 6.0 * (tau - tau**2) / dT
        # The angle phi_E d(t) is a cubic with third derivative -12 phi_E / dT^3, so the
        # second-order differences of np.gradient err by at most h^2 / 3 times that (the
        # one-sided end formula; h^2 / 6 inside), h the largest sample spacing.
        h = float(np.max(np.diff(plan.t[s])))
        bound = h * h / 3.0 * 12.0 * phi_E / dT**3
        assert np.max(np.abs(speed[s] - closed)) <= 1.01 * bound + 1e-9


def test_contact_points_lie_on_the_plate_faces(paper_plan_path: Path, built: Any) -> None:
    plan = read_plan(paper_plan_path)
    from reorient.model.hand_model import HandModel

    hand = HandModel.from_xml_string(plan.model["xml"])
    local = report.contact_points_in_fingers(plan, hand)
    np.testing.assert_allclose(local[..., 2], hand.contact_box_half_size[2], atol=1e-7)
    assert np.all(np.abs(local[..., 0]) <= hand.contact_box_half_size[0])
    assert np.all(np.abs(local[..., 1]) <= hand.contact_box_half_size[1])
    f_n, f_t = report.contact_force_components(plan)
    assert f_n.min() > 0
    assert np.max(f_t / (hand.friction * f_n)) <= 1 + 1e-6
    # The 0.1 names warn and answer as the new ones.
    for old, new in ((report.contact_points_in_plates, report.contact_points_in_fingers),
                     (report.plate_indices, report.contact_finger_indices),
                     (report.plate_faces, report.contact_face_corners)):  # fmt: skip
        with pytest.warns(DeprecationWarning, match="is deprecated; use"):
            value = old(plan, hand)
        np.testing.assert_equal(value, new(plan, hand))


def test_the_report_shows_validates_checks_one_suite(
    paper_plan_path: Path, built: report.ReportResult
) -> None:
    """The page's checks are ``reorient validate``'s, the same results (one suite)."""
    from reorient.plans.validation import validate_plan_file

    checks = validate_plan_file(read_plan(paper_plan_path))
    assert built.validated and list(built.checks) == checks
    assert all(c.passed for c in checks)
    page = built.index.read_text()
    assert f"VALID ({len(checks)}/{len(checks)} checks passed)" in page
    for c in built.checks:
        assert html.escape(c.name) in page
    assert not hasattr(report, "trajectory_checks")  # no second list of checks


def test_the_report_shows_a_tampered_plan_invalid(paper_plan_path: Path) -> None:
    plan = read_plan(paper_plan_path)
    forces = plan.contact_forces.copy()
    forces[10, 0] *= -1.0  # one finger pulls on the object
    tampered = dataclasses.replace(plan, contact_forces=forces, torques=plan.torques * 10.0)
    result = {c.key: c.passed for c in report.validation_checks(tampered)}
    assert not result["normal"] and not result["balance"] and not result["torque_err"]
    assert result["joint"] and result["plate"] and result["on_finger"]


def test_the_page_is_self_contained(built: report.ReportResult) -> None:
    page = built.index.read_text()
    assert "<script src=" not in page and "<link " not in page, "page loads a resource"
    assert 'id="replay"' in page
    for src in re.findall(r'<img src="([^"]+)"', page):
        assert (built.index.parent / src).is_file(), src


# ----------------------------------------------------------------------------- CLI
def test_cli_writes_the_report_and_says_where_to_open_it(
    paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "new" / "folder"
    assert main(["report", str(paper_plan_path), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"file://{(out / 'index.html').resolve()}" in printed
    assert {p.name for p in out.glob("*.png")} == PLAN_FIGURES


def _bad_plans(good: Path, folder: Path) -> dict[str, Path]:
    text = good.read_text()
    truncated = folder / "truncated.json"
    truncated.write_text(text[: len(text) // 2])
    data = json.loads(text)
    data["version"] = 2
    wrong = folder / "v2.json"
    wrong.write_text(json.dumps(data))
    return {"missing": folder / "missing.json", "truncated": truncated, "wrong version": wrong}


@pytest.mark.parametrize("kind", ["missing", "truncated", "wrong version"])
def test_bad_plan_file_gives_one_line_and_exit_2_and_writes_nothing(
    kind: str, paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = _bad_plans(paper_plan_path, tmp_path)[kind]
    out = tmp_path / "out"
    assert main(["report", str(plan), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "reorient report: error:" in err
    assert not out.exists()


@pytest.mark.parametrize("kind", ["is a file", "under a file"])
def test_unwritable_output_folder_gives_exit_2_and_writes_nothing(
    kind: str, paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    blocker = tmp_path / "blocker"
    blocker.write_text("not a folder")
    out = blocker if kind == "is a file" else blocker / "sub"
    assert main(["report", str(paper_plan_path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "reorient report: error:" in err
    assert blocker.read_text() == "not a folder"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blocker"]


def test_an_unsuccessful_plan_still_gets_a_report_of_its_search_tree(
    failed_plan_path: Path, tmp_path: Path
) -> None:
    result = report.build_report(failed_plan_path, tmp_path / "failed")
    names = {f.name for f in result.figures}
    assert {"fig15_search_tree.png", "failures.png"} <= names
    for f in result.figures:
        assert png_size(f.path) == (f.width, f.height)
        assert pixel_std(f.path) > 0.03
    page = result.index.read_text()
    assert "no plan found" in page and 'id="replay"' not in page
    assert "tree_nodes" in page


def test_bench_report_puts_the_trials_beside_the_papers_numbers(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    results = [
        {"scenario": name, "seed": s, "success": bool(s % 7), "wall_time_s": float(rng.gamma(2)),
         "candidates": int(rng.integers(5, 200)), "intermediate_subgoals": int(rng.integers(1, 9)),
         "direct_connection": False}
        for name in ("r_max 0.03 paper", "r_max 0.005 paper") for s in range(20)
    ]
    index = report.bench_report(results, tmp_path / "bench")
    page = index.read_text()
    for text in ("95", "2490", "111.4", "4.5", "never", "r_max 0.005 paper"):
        assert text in page
    png = index.parent / report.BENCH_HISTOGRAMS
    width, height = png_size(png)
    assert (width, height) == (1200, 400)
    assert pixel_std(png) > 0.03
    ok = [r for r in results if r["scenario"] == "r_max 0.03 paper" and r["success"]]
    assert f"{np.mean([r['candidates'] for r in ok]):.4g}" in page


# ----------------------------------------------------------------------------- browser
@pytest.fixture(scope="module")
def browser() -> Any:
    """Headless Chromium through selenium, or a skip with the reason."""
    if not (CHROMIUM.exists() and CHROMEDRIVER.exists()):
        pytest.skip(f"{CHROMIUM} or {CHROMEDRIVER} missing (run tools/ensure_chromium.sh)")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("selenium is not installed (pip install 'selenium>=4.20,<5')")
    profile = tempfile.mkdtemp(prefix="reorient-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic",
                 "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--window-size=1300,1800",
                 "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                 f"--user-data-dir={profile}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    driver.set_page_load_timeout(60)
    yield driver
    driver.quit()
    shutil.rmtree(profile, ignore_errors=True)


def _wait(condition: Any, timeout: float = 20.0) -> Any:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = condition()
        if value:
            return value
        time.sleep(0.2)
    return condition()


def _replay_state(driver: Any) -> dict[str, Any]:
    return driver.execute_script(  # type: ignore[no-any-return]
        "const gd = document.getElementById('replay');"
        "if (!gd || !gd._fullLayout) return null;"
        "const canvas = gd.querySelector('.gl-container canvas, canvas');"
        "return {active: gd._fullLayout.sliders[0].active, hasScene: !!gd._fullLayout.scene,"
        " canvas: canvas ? [canvas.width, canvas.height] : null, frames: gd._transitionData"
        " ? gd._transitionData._frames.length : 0,"
        " contacts: JSON.stringify(gd.data[gd.data.length - 4].x)};"
    )


def test_page_in_chromium_loads_shows_3d_and_the_slider_changes_the_frame(
    browser: Any, built: report.ReportResult
) -> None:
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.by import By

    browser.get(built.index.resolve().as_uri())
    state = _wait(lambda: _replay_state(browser))
    assert state, "the replay did not render"
    assert state["hasScene"] and state["canvas"] and min(state["canvas"]) > 100
    assert state["frames"] > 10 and state["active"] == 0
    images = browser.execute_script(
        "return Array.from(document.images).map(i => i.complete && i.naturalWidth > 0);")
    assert images and all(images), "a figure did not load"
    replay = browser.find_element(By.ID, "replay")
    browser.execute_script("arguments[0].scrollIntoView();", replay)
    time.sleep(1.0)
    before = replay.screenshot_as_png
    rail = browser.find_element(By.CSS_SELECTOR, "#replay .slider-rail-touch-rect")
    ActionChains(browser).move_to_element_with_offset(
        rail, int(rail.size["width"] * 0.25), 0).click().perform()
    moved = _wait(lambda: (s := _replay_state(browser)) and s["active"] > 0 and s)
    assert moved and moved["active"] > 0, "the slider did not move"
    shown = _wait(lambda: (s := _replay_state(browser)) and s["contacts"] != state["contacts"])
    assert shown, "the shown frame did not change"
    time.sleep(1.0)
    after = replay.screenshot_as_png
    top_before = mpimg.imread(io.BytesIO(before))[:500]
    top_after = mpimg.imread(io.BytesIO(after))[:500]
    assert top_before.shape == top_after.shape
    assert np.abs(top_before - top_after).mean() > 1e-3, "the 3D view looks the same"
    errors = [e for e in browser.get_log("browser") if e["level"] == "SEVERE"]
    assert errors == [], errors
    assert math.isfinite(pixel_std(after))


# ----------------------------------------------------------------------------- any hand
@pytest.fixture(scope="module")
def allegro_plan_path() -> Path:
    """A real plan on the Allegro hand (4 capsule tips, the scene's ellipsoid)."""
    from allegro_plans import allegro_plan_file

    return allegro_plan_file()


def test_report_on_the_allegro_hand_writes_every_figure(
    allegro_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "report"
    assert main(["report", str(allegro_plan_path), "--out", str(out), "--no-simulate"]) == 0
    capsys.readouterr()
    names = {p.name for p in out.iterdir()}
    assert PLAN_FIGURES - {"simulation_orientation_error.png"} | {"index.html"} == names
    for name in names - {"index.html"}:
        width, height = png_size(out / name)
        assert width > 100 and height > 100 and pixel_std(out / name) > 0.01, name
    page = (out / "index.html").read_text()
    assert re.search(r">VALID \((\d+)/\1 checks passed\)<", page), "validate's verdict"


def test_allegro_figure_data_against_the_geometry(allegro_plan_path: Path) -> None:
    """What the figures draw, checked against the model's geometry."""
    import mujoco

    from reorient.plans.validation import surface_distance

    plan = read_plan(allegro_plan_path)
    hand = plan.hand()
    m = hand.model
    # Contact points in the fingertip frames lie on the capsules (distance r from the axis
    # segment), within the validate tolerance.
    local = report.contact_points_in_fingers(plan, hand)
    for i, g in enumerate(hand.contact_geom_ids):
        assert int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_CAPSULE)
        r, h = m.geom_size[g, 0], m.geom_size[g, 1]
        foot = np.zeros_like(local[:, i])
        foot[:, 2] = np.clip(local[:, i, 2], -h, h)
        np.testing.assert_allclose(np.linalg.norm(local[:, i] - foot, axis=1), r, atol=1e-9)
        # The chart is the capsule's side unrolled: z and r phi, with phi = atan2(y, x).
        chart = report.finger_chart(hand, i)
        flat = report.chart_coordinates(chart, hand, i, local[:, i])
        np.testing.assert_allclose(flat[:, 0], 1e3 * local[:, i, 2])
        np.testing.assert_allclose(flat[:, 1] / (1e3 * r),
                                   np.arctan2(local[:, i, 1], local[:, i, 0]))  # fmt: skip
    # The normals of the force figure are the ellipsoid's: gradient of its implicit equation.
    normals = report.object_normals(plan, hand)
    a = m.geom_size[hand.object_geom_id]
    R = report.object_rotations(plan)
    for n in (0, plan.n_samples // 2, plan.n_samples - 1):
        for j in range(len(hand.contact_geom_ids)):
            p = R[n].T @ (plan.contact_points[n, j] - plan.object_pos[n])
            assert abs(float(np.sum((p / a) ** 2)) - 1.0) < 1e-9  # on the ellipsoid
            grad = R[n] @ (p / a**2)
            np.testing.assert_allclose(normals[n, j], grad / np.linalg.norm(grad), atol=1e-12)
            assert abs(surface_distance(int(mujoco.mjtGeom.mjGEOM_ELLIPSOID), a, p)[0]) < 1e-9
    f_n, f_t = report.contact_force_components(plan, hand)
    assert f_n.min() > 0 and np.max(f_t / (hand.friction * f_n)) <= 1.0 + 1e-9  # cone edge
    # The finger polylines run along the chains' bodies: 4 fingers, each its 4 joints' bodies
    # (one body per joint here) and the tip geom's body, then the tip.
    chains = report.body_chains(plan, hand)
    bodies = report.finger_chain_bodies(hand)
    assert len(chains) == 4 and [len(b) for b in bodies] == [5, 5, 5, 5]
    hand.set_state(plan.q[-1], R[-1], plan.object_pos[-1])
    for i, chain in enumerate(chains):
        np.testing.assert_allclose(chain[-1, :-1], hand.data.xpos[bodies[i]], atol=1e-12)
        np.testing.assert_allclose(chain[-1, -1], hand.data.geom_xpos[hand.contact_geom_ids[i]])
    assert len(set(report.finger_colours(4))) == 4
    assert report.finger_colours(3) == list(report.FINGER_COLOURS)
