"""Tests of ``reorient sample`` and ``reorient run``, in-process and once as a subprocess."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib import image

from cli_helpers import run_cli

os.environ.setdefault("MPLBACKEND", "Agg")


_run = run_cli


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def _assert_not_blank_png(path: Path) -> None:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    pixels = image.imread(path)[..., :3]
    dark = np.mean(pixels.min(axis=-1) < 0.5)
    assert 0.01 < dark < 0.5  # points, circle, labels drawn; not an all-black image


# ---------------------------------------------------------------- success


@pytest.mark.parametrize("method", ["latlong", "lambert"])
def test_sample_axes_writes_unit_vectors(
    method: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "points.dat"  # not .npy: the path must be kept exactly
    code, stdout, err = _run(
        ["sample", "axes", "--method", method, "--n", "200", "--seed", "3", "--out", str(out)],
        capsys,
    )
    assert code == 0, err
    assert _files(tmp_path) == {"points.dat"}
    points = np.load(out)
    assert points.shape == (200, 3) and points.dtype == np.float64
    np.testing.assert_allclose(np.linalg.norm(points, axis=1), 1.0, atol=1e-15)
    assert len(stdout.splitlines()) == 1 and method in stdout and str(out) in stdout


def test_sample_axes_same_seed_same_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for name, seed in [("a.npy", "5"), ("b.npy", "5"), ("c.npy", "6")]:
        assert (
            _run(
                ["sample", "axes", "--n", "50", "--seed", seed, "--out", str(tmp_path / name)],
                capsys,
            )[0]
            == 0
        )
    a, b, c = (np.load(tmp_path / name) for name in ("a.npy", "b.npy", "c.npy"))
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_sample_axes_plot_is_a_non_blank_png(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code, stdout, err = _run(
        [
            "sample",
            "axes",
            "--method",
            "latlong",
            "--n",
            "3000",
            "--out",
            str(tmp_path / "p.npy"),
            "--plot",
            str(tmp_path / "fig.png"),
        ],
        capsys,
    )
    assert code == 0, err
    assert _files(tmp_path) == {"p.npy", "fig.png"}
    _assert_not_blank_png(tmp_path / "fig.png")
    assert "fig.png" in stdout


@pytest.mark.parametrize("method", ["paper", "haar"])
@pytest.mark.parametrize("phi_max_deg", [None, "30"])
def test_sample_rotations_writes_rotations(
    method: str, phi_max_deg: str | None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "R.npy"
    extra = [] if phi_max_deg is None else ["--phi-max", phi_max_deg]
    code, stdout, err = _run(
        [
            "sample",
            "rotations",
            "--method",
            method,
            "--n",
            "300",
            "--seed",
            "1",
            "--out",
            str(out),
            *extra,
        ],
        capsys,
    )
    assert code == 0, err
    R = np.load(out)
    assert R.shape == (300, 3, 3) and R.dtype == np.float64
    np.testing.assert_allclose(
        np.transpose(R, (0, 2, 1)) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    angles = np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1))
    limit = math.radians(float(phi_max_deg or 180))
    assert angles.max() <= limit + 1e-9
    assert angles.max() > 0.8 * limit  # the default really is 180 deg, not something smaller
    assert f"phi_max {phi_max_deg or 180} deg" in stdout


# ---------------------------------------------------------------- bad arguments

BAD_ARGUMENTS = {
    "n zero": ["sample", "rotations", "--n", "0", "--out", "{tmp}/R.npy"],
    "n negative": ["sample", "axes", "--n", "-5", "--out", "{tmp}/p.npy"],
    "n not an integer": ["sample", "axes", "--n", "ten", "--out", "{tmp}/p.npy"],
    "phi_max above 180": ["sample", "rotations", "--phi-max", "181", "--out", "{tmp}/R.npy"],
    "phi_max negative": ["sample", "rotations", "--phi-max", "-1", "--out", "{tmp}/R.npy"],
    "phi_max nan": ["sample", "rotations", "--phi-max", "nan", "--out", "{tmp}/R.npy"],
    "unknown axis method": ["sample", "axes", "--method", "gauss", "--out", "{tmp}/p.npy"],
    "unknown rotation method": ["sample", "rotations", "--method", "euler", "--out", "{tmp}/R.npy"],
    "unknown kind": ["sample", "quaternions", "--out", "{tmp}/q.npy"],
    "out folder missing": ["sample", "rotations", "--out", "{tmp}/missing/R.npy"],
    "out is a directory": ["sample", "axes", "--out", "{tmp}/adir"],
    "plot folder missing": [
        "sample",
        "axes",
        "--out",
        "{tmp}/p.npy",
        "--plot",
        "{tmp}/missing/fig.png",
    ],
    "plot is a directory": ["sample", "axes", "--out", "{tmp}/p.npy", "--plot", "{tmp}/adir"],
    "plot same as out": ["sample", "axes", "--out", "{tmp}/p.npy", "--plot", "{tmp}/p.npy"],
    "out missing": ["sample", "axes", "--n", "3"],
}


@pytest.mark.parametrize("argv", BAD_ARGUMENTS.values(), ids=BAD_ARGUMENTS.keys())
def test_bad_argument_one_line_exit_2_no_file(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "adir").mkdir()
    before = _files(tmp_path)
    code, stdout, err = _run([a.format(tmp=tmp_path) for a in argv], capsys)
    assert code == 2
    assert len(err.strip().splitlines()) == 1, err
    assert "error" in err and "Traceback" not in err
    assert stdout == ""
    assert _files(tmp_path) == before  # no output, no left-over temporary file


def test_subprocess_success_and_bad_argument(tmp_path: Path) -> None:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    base = [sys.executable, "-m", "reorient.cli", "sample", "rotations", "--method", "haar"]
    ok = subprocess.run(
        [*base, "--n", "7", "--phi-max", "45", "--out", str(tmp_path / "R.npy")],
        capture_output=True,
        text=True,
        env=env,
        check=False,
        timeout=60,
    )
    assert ok.returncode == 0, ok.stderr
    assert np.load(tmp_path / "R.npy").shape == (7, 3, 3)
    assert len(ok.stdout.splitlines()) == 1
    bad = subprocess.run(
        [*base, "--out", str(tmp_path / "no" / "R.npy")],
        capture_output=True,
        text=True,
        env=env,
        check=False,
        timeout=60,
    )
    assert bad.returncode == 2
    assert len(bad.stderr.splitlines()) == 1 and "Traceback" not in bad.stderr
    assert "does not exist" in bad.stderr
    assert _files(tmp_path) == {"R.npy"}


# ---------------------------------------------------------------- reorient run


def test_run_writes_fig5_and_fig6(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "out" / "nested"  # created when missing
    code, stdout, err = _run(["run", "--out", str(folder), "--seed", "2"], capsys)
    assert code == 0, err
    assert {"fig5_latlong.png", "fig6_lambert.png", "plan.json", "report"} <= _files(folder)
    for name in ("fig5_latlong.png", "fig6_lambert.png"):
        _assert_not_blank_png(folder / name)
        assert name in stdout
    assert (folder / "report" / "index.html").is_file()


def test_run_refuses_a_file_as_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "afile").write_text("x")
    code, _, err = _run(["run", "--out", str(tmp_path / "afile")], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "it is not a folder" in err


@pytest.mark.parametrize("kind", ["axes", "rotations"])
def test_output_path_is_checked_before_sampling(
    kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from reorient.search import sampling

    def must_not_run(*args: object, **kwargs: object) -> None:
        raise AssertionError("sampled before the output path was checked")

    monkeypatch.setattr(sampling, "sample_axes", must_not_run)
    monkeypatch.setattr(sampling, "make_rotation_sampler", must_not_run)
    code, _, err = _run(["sample", kind, "--out", str(tmp_path / "missing" / "x.npy")], capsys)
    assert code == 2 and "does not exist" in err
