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
import copy
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any
from xml.etree import ElementTree

import mujoco
import numpy as np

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


# ----------------------------------------------------------------------------- dead weight

#: Name of the custom text by which a model says that its visual meshes were left out.
CUSTOM_LEFT_OUT = "reorient:left_out"
#: Prefix of the temporary names given to unnamed geoms while they are classified.
_TEMP_GEOM = "__reorient_geom_"
#: The geom that stands in for a left-out visual geom: invisible, massless, colliding with
#: nothing, so that every geom keeps its id (and an unnamed geom its ``body:NAME#k`` label).
_PLACEHOLDER = {"type": "sphere", "size": "1e-6", "contype": "0", "conaffinity": "0",
                "mass": "0", "rgba": "0 0 0 0"}  # fmt: skip


@dataclass(frozen=True)
class LeftOut:
    """What :func:`without_visual_meshes` left out of a model.

    Attributes:
        geoms: how many visual geoms were replaced by placeholders.
        meshes: the mesh assets removed (their names in the MJCF).
        files: the asset files removed, and
        bytes: their total size [bytes].
    """

    geoms: int
    meshes: tuple[str, ...]
    files: tuple[str, ...]
    bytes: int

    def note(self) -> str:
        """One line for the model's custom text and the commands' summaries."""
        geoms = f"{self.geoms} visual geom{'s' if self.geoms != 1 else ''}"
        meshes = f"{len(self.meshes)} mesh{'es' if len(self.meshes) != 1 else ''}"
        return (
            f"left out of this model: {geoms} drawn with {meshes} that collide with nothing "
            f"({self.bytes / 1e6:.2f} MB: {', '.join(self.files)}); a drawing of it shows "
            "the other geoms only (the colliding ones, where every visual mesh was left out)"
        )


def _geom_elements(root: ElementTree.Element) -> list[ElementTree.Element]:
    """Every ``<geom>`` of the model's bodies (not those of ``<default>`` classes)."""
    found: list[ElementTree.Element] = []

    def walk(element: ElementTree.Element) -> None:
        for child in element:
            if child.tag == "default":
                continue
            if child.tag == "geom":
                found.append(child)
            walk(child)

    for body in root.iter("worldbody"):
        walk(body)
    return found


def _referenced_geoms(m: mujoco.MjModel) -> set[int]:
    """Geoms that a pair, a sensor or a tendon's wrap names: they stay whatever they are."""
    geom = int(mujoco.mjtObj.mjOBJ_GEOM)
    out = {int(g) for g in m.pair_geom1} | {int(g) for g in m.pair_geom2}
    for s in range(m.nsensor):
        if int(m.sensor_objtype[s]) == geom:
            out.add(int(m.sensor_objid[s]))
        if int(m.sensor_reftype[s]) == geom:
            out.add(int(m.sensor_refid[s]))
    for w in range(m.nwrap):
        if int(m.wrap_type[w]) in (int(mujoco.mjtWrap.mjWRAP_SPHERE),
                                   int(mujoco.mjtWrap.mjWRAP_CYLINDER)):  # fmt: skip
            out.add(int(m.wrap_objid[w]))
    return out


_SAME_GEOM = ("geom_type", "geom_size", "geom_pos", "geom_quat", "geom_bodyid",
              "geom_contype", "geom_conaffinity", "geom_condim", "geom_priority",
              "geom_friction", "geom_solmix", "geom_solref", "geom_solimp", "geom_margin",
              "geom_gap", "geom_rbound", "geom_aabb", "geom_group", "geom_rgba")  # fmt: skip
_SAME_MODEL = ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos",
               "body_quat", "body_subtreemass", "qpos0", "key_qpos", "key_ctrl",
               "jnt_range", "dof_armature", "dof_damping", "actuator_gainprm",
               "actuator_biasprm")  # fmt: skip


def _differences(m0: mujoco.MjModel, m1: mujoco.MjModel, replaced: set[int]) -> list[str]:
    """Where ``m1`` is not ``m0`` with the ``replaced`` geoms made placeholders."""
    sizes = ("ngeom", "nbody", "njnt", "nq", "nv", "nu", "ntendon", "neq", "nsensor", "nkey",
             "npair", "nexclude", "nsite")  # fmt: skip
    out = [k for k in sizes if getattr(m0, k) != getattr(m1, k)]
    if out:
        return out
    kept = np.array([g for g in range(m0.ngeom) if g not in replaced], dtype=int)
    for key in _SAME_GEOM:
        if not np.array_equal(getattr(m0, key)[kept], getattr(m1, key)[kept]):
            out.append(key)
    for key in _SAME_MODEL:
        if not np.array_equal(getattr(m0, key), getattr(m1, key)):
            out.append(key)
    if m0.stat.meaninertia != m1.stat.meaninertia:
        out.append("stat.meaninertia")
    obj = mujoco.mjtObj.mjOBJ_GEOM
    if any(mujoco.mj_id2name(m0, obj, g) != mujoco.mj_id2name(m1, obj, g) for g in range(m0.ngeom)):
        out.append("geom names")
    mesh = int(mujoco.mjtGeom.mjGEOM_MESH)
    for g in kept.tolist():
        if int(m0.geom_type[g]) != mesh:
            continue
        a, b = int(m0.geom_dataid[g]), int(m1.geom_dataid[g])
        for adr, num, data in (("mesh_vertadr", "mesh_vertnum", "mesh_vert"),
                               ("mesh_faceadr", "mesh_facenum", "mesh_face")):  # fmt: skip
            i0, n0 = int(getattr(m0, adr)[a]), int(getattr(m0, num)[a])
            i1, n1 = int(getattr(m1, adr)[b]), int(getattr(m1, num)[b])
            if n0 != n1 or not np.array_equal(getattr(m0, data)[i0 : i0 + n0],
                                              getattr(m1, data)[i1 : i1 + n1]):  # fmt: skip
                out.append(f"{data} of geom {g}")
    for g in replaced:
        if m1.geom_contype[g] or m1.geom_conaffinity[g]:
            out.append(f"placeholder {g} collides")
    return out


def _carries_mass(spec: mujoco.MjSpec, geom: Any) -> bool:
    """Whether MuJoCo's compiler adds ``geom``'s mass to its body (its ``inertiafromgeom``
    rule: always, or when the body has no explicit ``<inertial>``; a geom's ``mass``, when
    given, overrides its ``density``)."""
    rule = spec.compiler.inertiafromgeom
    if rule == mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE:
        return False
    if rule == mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_AUTO and geom.parent.explicitinertial:
        return False
    mass = float(geom.mass)
    return bool(mass > 0) if mass == mass else bool(float(geom.density) > 0)


def without_visual_meshes(source: ModelSource) -> tuple[ModelSource, LeftOut | None]:
    """The model without the meshes that only draw: what a plan file needs to embed.

    A geom is *visual* when it takes part in no contact and no computation: its ``contype``
    and ``conaffinity`` are both 0 (so MuJoCo never collides it; its ``group`` is not looked
    at: groups only select what is drawn), no ``<pair>``, sensor or tendon wrap names it, and
    it adds no mass to its body (its density or mass is 0, or the body's inertia is given
    explicitly; the Allegro hand's meshes do give its links their inertia and stay). A mesh is
    left out when every geom drawn with it is visual; those geoms are replaced by an
    invisible, massless placeholder (a 1 um sphere colliding with nothing) so that every geom
    keeps its id and name, and the mesh's file leaves the assets. The model says so in its
    custom text ``reorient:left_out`` (:meth:`LeftOut.note`).

    The result is checked by compiling it: the same bodies, masses and inertias, joints,
    actuators and keyframes, and every other geom the same (type, size, pose, collision
    filters and parameters, and a mesh's vertices and faces), bit for bit; when anything
    differs the model is returned unchanged.

    Args:
        source: a self-contained model (:func:`load_mjcf`).

    Returns:
        ``(model, left_out)``: the lean model and what was left out, or ``(source, None)``
        when nothing was (no mesh only draws, or the check failed).

    Raises:
        ModelError: ``source`` does not compile.
    """
    if not source.assets:
        return source, None
    m0 = compile_model(source)
    mesh = int(mujoco.mjtGeom.mjGEOM_MESH)

    def silent(g: int) -> bool:
        return int(m0.geom_type[g]) == mesh and not (m0.geom_contype[g] or m0.geom_conaffinity[g])

    if not any(silent(g) for g in range(m0.ngeom)):
        return source, None
    try:
        root = ElementTree.fromstring(source.xml)
    except ElementTree.ParseError:
        return source, None
    elements = _geom_elements(root)
    taken = {e.get("name") for e in elements if e.get("name")}
    temporary: list[ElementTree.Element] = []
    for k, element in enumerate(elements):
        if not element.get("name"):
            if f"{_TEMP_GEOM}{k}" in taken:
                return source, None
            element.set("name", f"{_TEMP_GEOM}{k}")
            temporary.append(element)
    try:
        spec = mujoco.MjSpec.from_string(ElementTree.tostring(root, encoding="unicode"),
                                         assets=dict(source.assets))  # fmt: skip
        spec.compile()
    except ValueError:
        return source, None
    by_name = {e.get("name"): e for e in elements}
    referenced = _referenced_geoms(m0)
    visual: dict[int, ElementTree.Element] = {}
    for geom in spec.geoms:
        g, found = int(geom.id), by_name.get(geom.name)
        if found is not None and silent(g) and g not in referenced:
            if not _carries_mass(spec, geom):
                visual[g] = found
    for element in temporary:
        element.attrib.pop("name")
    users: dict[int, set[int]] = {}
    for g in range(m0.ngeom):
        if int(m0.geom_type[g]) == mesh:
            users.setdefault(int(m0.geom_dataid[g]), set()).add(g)
    dropped = sorted(i for i, geoms in users.items() if geoms <= set(visual))
    replaced = {g for i in dropped for g in users[i]}
    if not replaced:
        return source, None
    for g in replaced:
        element = visual[g]
        name = element.get("name")
        element.attrib.clear()
        element.attrib.update(_PLACEHOLDER)
        element.set("group", str(int(m0.geom_group[g])))
        if name:
            element.set("name", name)
    mesh_names = [mujoco.mj_id2name(m0, mujoco.mjtObj.mjOBJ_MESH, i) or "" for i in dropped]
    lean = _lean_text(root, source, set(mesh_names))
    if lean is None:
        return source, None
    xml, assets, files = lean
    if not files:
        return source, None  # nothing to gain: their files serve other meshes too
    try:
        m1 = compile_model(ModelSource(xml, assets, source.source))
    except ModelError:
        return source, None
    if _differences(m0, m1, replaced):
        return source, None
    size = sum(len(source.assets[f]) for f in files)
    left_out = LeftOut(len(replaced), tuple(mesh_names), tuple(files), size)
    return ModelSource(_with_note(xml, left_out.note()), assets, source.source), left_out


def _lean_text(
    root: ElementTree.Element, source: ModelSource, dropped: set[str]
) -> tuple[str, dict[str, bytes], list[str]] | None:
    """The MJCF text without the ``<mesh>`` assets named ``dropped``, the assets it still
    names, and the files left out (on a copy of ``root``)."""
    tree = copy.deepcopy(root)
    for asset in tree.iter("asset"):
        for element in list(asset):
            # MuJoCo names an unnamed mesh after its file, without folder and extension.
            name = element.get("name") or PurePosixPath(element.get("file", "")).stem
            if element.tag == "mesh" and name in dropped:
                asset.remove(element)
    named: set[str] = set()
    for element in tree.iter():
        for key, value in element.attrib.items():
            if key == "file" or key in _TEXTURE_FILES:
                named.add(value)
    if any(element.get("mesh") in dropped for element in _geom_elements(tree)):
        return None  # a placeholder or another geom still names a dropped mesh
    assets = {k: v for k, v in source.assets.items() if k in named}
    files = sorted(k for k in source.assets if k not in named)
    return ElementTree.tostring(tree, encoding="unicode"), assets, files


def _with_note(xml: str, note: str) -> str:
    root = ElementTree.fromstring(xml)
    custom = root.find("custom")
    if custom is None:
        custom = ElementTree.SubElement(root, "custom")
    ElementTree.SubElement(custom, "text", name=CUSTOM_LEFT_OUT, data=note)
    return ElementTree.tostring(root, encoding="unicode")


def left_out_note(model: mujoco.MjModel) -> str | None:
    """The note of a model whose visual meshes were left out (:func:`without_visual_meshes`),
    None for a model that has all its meshes."""
    k = int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, CUSTOM_LEFT_OUT))
    if k < 0:
        return None
    adr, size = int(model.text_adr[k]), int(model.text_size[k])
    return bytes(model.text_data[adr : adr + size]).split(b"\0", 1)[0].decode("utf-8", "replace")
