"""Where the third-party models of ``shared/models`` are (they are not copied into the repo).

``REORIENT_SHARED_MODELS`` names the folder; otherwise ``../shared/models`` beside the
checkout, then ``/work/shared/models``. Tests that need a model skip when it is absent.
"""

from __future__ import annotations

import os
from pathlib import Path


def shared_models() -> Path:
    """The folder of the shared models (may not exist)."""
    env = os.environ.get("REORIENT_SHARED_MODELS")
    candidates = [Path(env)] if env else []
    candidates += [
        Path(__file__).resolve().parents[2] / "shared" / "models",
        Path("/work/shared/models"),
    ]
    for folder in candidates:
        if folder.is_dir():
            return folder
    return candidates[0]


ALLEGRO = shared_models() / "wonik_allegro"
ALLEGRO_SCENE = ALLEGRO / "scene_right.xml"
