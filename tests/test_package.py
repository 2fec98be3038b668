"""The package's import-time setup: the compiled kernels' cache folders."""

from __future__ import annotations

from pathlib import Path


def test_old_kernel_caches_are_pruned_and_recent_ones_kept(tmp_path: Path) -> None:
    """A new version of the sources drops other versions' kernel caches unused for an hour;
    the current one and one still in use (recently written) stay."""
    import os
    import time

    from reorient import _prune_kernel_caches

    for name in ("numba-current", "numba-old", "numba-recent"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "k.nbi").write_text("x")
    (tmp_path / "other").mkdir()
    hour_ago = time.time() - 7200
    for name in ("numba-current", "numba-old", "other"):
        os.utime(tmp_path / name, (hour_ago, hour_ago))
    _prune_kernel_caches(tmp_path, keep="numba-current")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["numba-current", "numba-recent", "other"]
