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
from xml.etree import ElementTree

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


_TEXTURE_FILES = (
    "file", "fileright", "fileleft", "fileup", "filedown", "filefront", "fileback",
)  # fmt: skip
#: Deepest nesting of ``<include>`` followed.
MAX_INCLUDE_DEPTH = 16


def _parse(path: Path, where: str) -> ElementTree.Element:
    try:
        return ElementTree.parse(path).getroot()
    except (ElementTree.ParseError, OSError) as exc:
        raise ModelError(f"model {where}: cannot read {path}: {one_line(str(exc))}") from exc


def _expanded_tree(path: Path, base: Path, where: str) -> ElementTree.Element:
    """The MJCF tree of ``path`` with every ``<include>`` replaced by the included file's
    children (MuJoCo resolves include paths against the main file's folder ``base``)."""
    root = _parse(path, where)

    def expand(element: ElementTree.Element, depth: int) -> None:
        k = 0
        while k < len(element):
            child = element[k]
            if child.tag == "include":
                if depth >= MAX_INCLUDE_DEPTH:
                    raise ModelError(f"model {where}: includes nested deeper than {depth}")
                file = child.get("file", "")
                sub = _parse(_asset_path(base, "", file), where)
                expand(sub, depth + 1)
                element.remove(child)
                for j, grandchild in enumerate(list(sub)):
                    element.insert(k + j, grandchild)
                k += len(sub)
            else:
                expand(child, depth)
                k += 1

    expand(root, 0)
    return root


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

    # The text itself is rewritten (includes expanded, files renamed), never regenerated:
    # MuJoCo's own writer (MjSpec.to_xml) rounds numbers to 6 significant digits.
    root = _expanded_tree(p, base, where)
    for element in root.iter():
        tag = element.tag
        if tag == "compiler":
            for key in ("meshdir", "texturedir", "assetdir"):
                element.attrib.pop(key, None)
        elif tag in ("mesh", "hfield", "skin") and element.get("file"):
            element.set("file", embed(spec.meshdir, element.get("file", "")))
        elif tag == "texture":
            for key in _TEXTURE_FILES:
                if element.get(key):
                    element.set(key, embed(spec.texturedir, element.get(key, "")))
        elif tag == "model" and element.get("file"):
            raise ModelError(f"model {where}: <model file=...> sub-models are not supported")
    xml = ElementTree.tostring(root, encoding="unicode")
    # The rewritten text must compile to the model MuJoCo builds from the file itself.
    compile_model(ModelSource(xml=xml, assets=assets, source=where))
    return ModelSource(xml=xml, assets=assets, source=where)
