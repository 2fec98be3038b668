"""Reading MJCF models from disk into a self-contained form (issue 12, item 1).

A model on disk may ``<include>`` other files and name meshes, textures, height fields and
skins by paths relative to its ``meshdir`` / ``texturedir``. :func:`load_mjcf` resolves all of
that once, through MuJoCo's own parser (``MjSpec``), and returns a :class:`ModelSource`: one
MJCF text with every include expanded and every asset named by a bare file name, plus the
bytes of those assets. That pair alone rebuilds the same model anywhere (plan files embed
it), and compiling it reads no file: :func:`compile_model` passes the assets to MuJoCo
through its in-memory ``assets`` dictionary.

Example::

    source = load_mjcf("scene_right.xml")       # includes and meshes resolved
    model = compile_model(source)               # reads nothing from disk
"""

from __future__ import annotations

import base64
import binascii
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

import mujoco

from reorient.errors import ModelError

#: Largest asset file embedded in a plan [bytes] (Menagerie's meshes are far below this).
MAX_ASSET_BYTES = 64 * 1024 * 1024


def one_line(text: str) -> str:
    """``text`` with every run of whitespace (newlines included) made one space."""
    return " ".join(str(text).split())


@dataclass(frozen=True)
class ModelSource:
    """A self-contained MJCF model: the text and the bytes of the files it names.

    Attributes:
        xml: MJCF text without ``<include>``; asset files are named by bare names that are
            keys of :attr:`assets`.
        assets: file name -> file content.
        source: how the model is named in messages (``file scene.xml``, ``embedded in plan``).
    """

    xml: str
    assets: Mapping[str, bytes] = field(default_factory=dict)
    source: str = "<string>"

    def assets_to_json(self) -> dict[str, str]:
        """The assets as JSON-ready base64 text, sorted by name."""
        return {k: base64.b64encode(self.assets[k]).decode("ascii") for k in sorted(self.assets)}

    @staticmethod
    def assets_from_json(data: Any, where: str) -> dict[str, bytes]:
        """Decode :meth:`assets_to_json`'s form; a ModelError naming ``where`` otherwise."""
        if data is None:
            return {}
        if not isinstance(data, dict):
            raise ModelError(f"{where}: model assets must be an object of name: base64 text")
        out: dict[str, bytes] = {}
        for name, text in data.items():
            if not isinstance(name, str) or not isinstance(text, str):
                raise ModelError(f"{where}: model asset {name!r} must be base64 text")
            try:
                out[name] = base64.b64decode(text.encode("ascii"), validate=True)
            except (binascii.Error, UnicodeEncodeError):
                raise ModelError(f"{where}: model asset {name!r} is not valid base64") from None
        return out


def compile_model(source: ModelSource) -> mujoco.MjModel:
    """Compile a :class:`ModelSource` from memory.

    Raises:
        ModelError: MuJoCo cannot compile it (its message, on one line).
    """
    try:
        return mujoco.MjModel.from_xml_string(source.xml, dict(source.assets))
    except ValueError as exc:
        raise ModelError(f"model {source.source}: malformed MJCF: {one_line(str(exc))}") from exc


def _asset_path(base: Path, folder: str, file: str) -> Path:
    p = Path(file)
    if p.is_absolute():
        return p
    f = Path(folder) if folder else Path()
    return (f if f.is_absolute() else base / f) / p


def load_mjcf(path: str | os.PathLike[str]) -> ModelSource:
    """Read an MJCF file with its includes and asset files into a :class:`ModelSource`.

    Raises:
        ModelError: the file is missing or unreadable, MuJoCo cannot parse or compile it, or an
            asset file it names is missing.
    """
    p = Path(path)
    where = f"file {p}"
    if not p.is_file():
        raise ModelError(f"model file {p}: not found" + (" (it is a folder)" if p.is_dir() else ""))
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ModelError(f"model file {p}: cannot read: {one_line(str(exc))}") from exc
    try:
        spec = mujoco.MjSpec.from_file(str(p))
    except (ValueError, OSError) as exc:
        raise ModelError(f"model file {p}: malformed MJCF: {one_line(str(exc))}") from exc
    names_files = (spec.meshes, spec.hfields, spec.skins, spec.textures)
    if "<include" not in text and not any(e.file for group in names_files for e in group):
        # Self-contained already: keep the author's text verbatim (same numbers, same file).
        return ModelSource(xml=text, assets={}, source=where)
    base = Path(spec.modelfiledir or p.parent)
    assets: dict[str, bytes] = {}
    owners: dict[str, Path] = {}

    def embed(folder: str, file: str) -> str:
        full = _asset_path(base, folder, file)
        try:
            resolved = full.resolve()
        except OSError:
            resolved = full
        stem = PurePosixPath(file.replace("\\", "/")).name or "asset"
        name = stem
        k = 1
        while name in owners and owners[name] != resolved:
            name = f"{k}_{stem}"
            k += 1
        if name not in owners:
            try:
                size = full.stat().st_size
                if size > MAX_ASSET_BYTES:
                    raise ModelError(
                        f"model {where}: asset {full} is {size} bytes (limit {MAX_ASSET_BYTES})"
                    )
                assets[name] = full.read_bytes()
            except OSError as exc:
                raise ModelError(
                    f"model {where}: cannot read asset file {full}: {one_line(exc.strerror or '')}"
                ) from exc
            owners[name] = resolved
        return name

    for mesh in spec.meshes:
        if mesh.file:
            mesh.file = embed(spec.meshdir, mesh.file)
    for hfield in spec.hfields:
        if hfield.file:
            hfield.file = embed(spec.meshdir, hfield.file)
    for skin in spec.skins:
        if skin.file:
            skin.file = embed(spec.meshdir, skin.file)
    for texture in spec.textures:
        if texture.file:
            texture.file = embed(spec.texturedir, texture.file)
        cube = list(texture.cubefiles)
        if any(cube):
            texture.cubefiles = [embed(spec.texturedir, f) if f else "" for f in cube]
    spec.meshdir = ""
    spec.texturedir = ""
    spec.assets = dict(assets)
    try:
        spec.compile()
        xml = spec.to_xml()
    except ValueError as exc:
        raise ModelError(f"model {where}: malformed MJCF: {one_line(str(exc))}") from exc
    return ModelSource(xml=xml, assets=assets, source=where)
