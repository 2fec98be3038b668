"""reorient: randomized manipulation planning for object re-orientation by a multi-fingered hand.

Implements, on MuJoCo, the planner of M. Yashima, "Manipulation Planning for Object
Re-orientation based on Randomized Techniques": random orientations on SO(3)
(section III), GENERATE_SUBGOAL (section IV-A) and CONNECT (section IV-B).
"""

import hashlib
import os
from pathlib import Path

from reorient.errors import ModelError, PlanFileError, ReorientError

__version__ = "0.1.0"

__all__ = ["ModelError", "PlanFileError", "ReorientError", "__version__"]


def _kernel_cache_dir() -> Path:
    """Where numba caches the compiled kernels: one folder per version of the sources.

    Numba's own cache checks only the source file of each compiled function, not the files
    of the functions it inlines, so editing (or upgrading) one module could leave another
    module's cached kernel running the old code. Keying the folder by a hash of every
    source file of the package recompiles everything after any change instead.
    """
    package = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode())
        digest.update(path.read_bytes())
    folder = package / "__pycache__" / f"numba-{digest.hexdigest()[:16]}"
    if not folder.exists():  # a new version of the sources: drop the caches of old ones
        _prune_kernel_caches(folder.parent, keep=folder.name)
    return folder


def _prune_kernel_caches(parent: Path, keep: str, age_s: float = 3600.0) -> None:
    """Remove the kernel caches of other source versions unused for ``age_s`` seconds
    (about 8 MB each; a process of an older version still running keeps its own)."""
    import shutil
    import time

    try:
        old = [p for p in parent.glob("numba-*") if p.name != keep and p.is_dir()]
        for path in old:
            if time.time() - path.stat().st_mtime > age_s:
                shutil.rmtree(path, ignore_errors=True)
    except OSError:  # a read-only install or a race with another process: keep them
        pass


# Before any module of the package imports numba (a user's own NUMBA_CACHE_DIR wins).
os.environ.setdefault("NUMBA_CACHE_DIR", str(_kernel_cache_dir()))

# The module paths of release 0.1 (reorient.hand_model, ...) stay importable for one release.
from reorient import _moved  # noqa: E402

_moved.install()
