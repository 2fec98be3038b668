"""Plan files as untrusted data: the one validating reader of the ``reorient-plan`` v1 schema.

A plan file travels (mail, papers, downloads), so every field is checked before any
command uses it: its type, its shape, its range (:mod:`reorient.limits`) and its
consistency with the other fields. An error names the file and the field::

    plan file 'p.json': task.segment_time must be a number in [0.05, 2] s, got 1e+300

The checks, by section (N samples, n_j joints, n_c contacts, n_s subgoals):

* top level: ``format`` = "reorient-plan", ``version`` = the integer 1, ``success`` a boolean.
* ``model``: ``xml`` a self-contained MJCF string (:func:`check_embedded_mjcf`: no
  ``<include>``, no file outside ``model.assets``), optional ``assets`` mapping bare file
  names to base64 bytes; the model compiles with finite options and values, and
  ``hand_joints``, ``object_body``, ``object_geom``, ``contact_geoms`` are its names.
* ``task``: rotations (3, 3) orthonormal with det +1 (1e-6), positions (3,) and q_init (n_j,)
  finite and bounded, numbers in the bounds of the CLI options that made them.
* ``stats``: non-negative integers, ``tree_nodes`` = the tree's length, failure counts per
  reason, ``wall_time_s`` a number >= 0 or null (``plan --no-timing``).
* ``subgoals`` (1 to 1001 nodes) and ``tree`` (C_init first, each parent an earlier node).
* ``trajectory``: empty when ``success`` is false, else N >= 2 samples of each array with its
  shape, finite and bounded; unit quaternions (1e-6); ``segment`` the integers
  0, ..., n_s - 2 in order; ``t`` strictly increasing within a segment, non-decreasing
  across, each segment's local time within [0, segment_time], and no denser than
  segment_time / 10000 (median spacing), which bounds every later loop over the grid.

JSON itself: the file must be a regular file of at most 256 MiB, UTF-8, with integers of at
most 30 digits and a nesting depth Python's parser accepts.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
import os
import stat
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from xml.parsers import expat

import numpy as np
from numpy.typing import NDArray

from reorient import limits
from reorient.errors import ModelError, PlanFileError, ReorientError
from reorient.limits import Bound

FloatArray = NDArray[np.float64]

FORMAT = "reorient-plan"
VERSION = 1

TOP_KEYS = ("format", "version", "success", "model", "task", "stats", "subgoals", "tree",
            "trajectory")  # fmt: skip
MODEL_KEYS = ("xml", "object_body", "object_geom", "hand_joints", "contact_geoms")
TASK_KEYS = ("R_init", "x_init", "q_init", "R_goal", "x_goal", "phi_max_deg", "r_max",
             "segment_time", "sampler", "max_candidates", "seed")  # fmt: skip
STATS_KEYS = ("candidates", "tree_nodes", "intermediate_subgoals", "connect_calls",
              "failures", "direct_connection", "wall_time_s")  # fmt: skip
TRAJECTORY_FIELDS = (
    "t", "segment", "object_quat", "object_pos", "q", "qd", "qdd",
    "contact_points", "contact_forces", "torques",
)  # fmt: skip

#: Embedded MJCF: characters, element count and nesting depth.
MAX_XML_CHARS = 16 * 2**20
MAX_XML_ELEMENTS = 100_000
MAX_XML_DEPTH = 64
MAX_NAME_CHARS = 255
MAX_JSON_INT_DIGITS = 30
#: Rotation matrices: |R^T R - I| and |det R - 1|; quaternions: |norm - 1|.
ROTATION_TOLERANCE = 1e-6
#: Local sample times may leave [0, segment_time] by this fraction of segment_time.
TIME_SLACK = 1e-9
#: Median sample spacing within a segment, at least segment_time / this.
MAX_SAMPLES_PER_SEGMENT = 10_000

_FILE_ATTRIBUTES = frozenset(
    ("file", "fileright", "fileleft", "fileup", "filedown", "filefront", "fileback")
)
_DIR_ATTRIBUTES = frozenset(("meshdir", "texturedir", "assetdir"))


# ============================================================================ messages
def describe(value: Any) -> str:
    """A short description of a JSON value for an error message."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return f"{value:.6g}" if isinstance(value, float) else _short(str(value))
    if isinstance(value, str):
        return _short(repr(value))
    if isinstance(value, list):
        return f"a list of {len(value)} items"
    if isinstance(value, dict):
        return f"an object with {len(value)} keys"
    return type(value).__name__


def _short(text: str, limit: int = 40) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


class _Reader:
    """Error messages for one file: ``plan file NAME: WHERE must be WHAT, got GOT``."""

    def __init__(self, name: str) -> None:
        self.name = name

    def error(self, message: str) -> PlanFileError:
        return PlanFileError(f"plan file {self.name!r}: {message}")

    def fail(self, where: str, what: str, got: Any = None, *, raw: str | None = None) -> None:
        seen = raw if raw is not None else describe(got)
        raise self.error(f"{where} must be {what}, got {seen}")

    # ------------------------------------------------------------- structure
    def section(self, data: Any, where: str, keys: tuple[str, ...]) -> dict[str, Any]:
        if not isinstance(data, dict):
            self.fail(where, "a JSON object", data)
        missing = [k for k in keys if k not in data]
        if missing:
            raise self.error(f"{where} is missing {', '.join(missing)}")
        return data  # type: ignore[no-any-return]

    def boolean(self, value: Any, where: str) -> bool:
        if not isinstance(value, bool):
            self.fail(where, "true or false", value)
        return bool(value)

    def string(self, value: Any, where: str, max_chars: int = MAX_NAME_CHARS) -> str:
        if not isinstance(value, str) or not value or len(value) > max_chars:
            self.fail(where, f"a non-empty string of at most {max_chars} characters", value)
        return str(value)

    def names(self, value: Any, where: str, max_items: int) -> list[str]:
        if not isinstance(value, list) or not 1 <= len(value) <= max_items:
            self.fail(where, f"a list of 1 to {max_items} names", value)
        names = [self.string(v, f"{where}[{i}]") for i, v in enumerate(value)]
        if len(set(names)) != len(names):
            self.fail(where, "a list of distinct names", raw=repr(names)[:80])
        return names

    def number(self, value: Any, where: str, bound: Bound) -> float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if bound.integer:
            ok = ok and isinstance(value, int)
        if not ok or not bound.contains(value):
            self.fail(where, bound.describe(), value)
        return float(value)

    def integer(self, value: Any, where: str, lo: int, hi: int) -> int:
        if not isinstance(value, int) or isinstance(value, bool) or not lo <= value <= hi:
            self.fail(where, f"an integer in [{lo}, {hi}]", value)
        return int(value)

    # ------------------------------------------------------------- arrays
    def array(
        self, value: Any, where: str, shape: tuple[int, ...], magnitude: float,
        *, integer: bool = False,
    ) -> NDArray[Any]:
        """A numeric array of exactly ``shape`` (-1: any length), finite, |x| <= magnitude."""
        expected = _shape_text(shape)
        if not isinstance(value, list):
            self.fail(where, f"a numeric array of shape {expected}", value)
        try:
            obj = np.array(value, dtype=object)
        except (ValueError, TypeError, RecursionError):
            self.fail(where, f"a numeric array of shape {expected}", raw="a ragged array")
        if obj.ndim != len(shape) or any(
            s >= 0 and s != a for s, a in zip(shape, obj.shape, strict=True)
        ):
            if obj.size == 0 and shape and shape[0] <= 0 and obj.shape[:1] == (0,):
                obj = np.zeros((0, *shape[1:]), dtype=object)
            elif "[*]" in where:
                k = next((i for i, v in enumerate(value) if _shape(v) != shape[1:]), 0)
                self.fail(where.replace("[*]", f"[{k}]"), f"a numeric array of shape "
                          f"{_shape_text(shape[1:])}", value[k])  # fmt: skip
            else:
                self.fail(where, f"a numeric array of shape {expected}",
                          raw=f"shape {obj.shape}" if obj.ndim > 1 else describe(value))
        flat = obj.ravel()
        allowed = (int,) if integer else (int, float)
        types = set(map(type, flat))
        if not types <= set(allowed):
            k = next(i for i, v in enumerate(flat) if type(v) not in allowed)
            index = _index(where, np.unravel_index(k, obj.shape))
            self.fail(index, "an integer" if integer else "a number", flat[k])
        arr = obj.astype(np.int64 if integer else np.float64)
        bad = ~np.isfinite(arr) | (np.abs(arr) > magnitude)
        if np.any(bad):
            index = _index(where, tuple(np.argwhere(bad)[0]))
            self.fail(index, f"finite with magnitude <= {magnitude:g}",
                      float(arr[tuple(np.argwhere(bad)[0])]))  # fmt: skip
        return arr

    def rotations(self, arr: FloatArray, where: str) -> None:
        """Each (3, 3) block of ``arr`` is a rotation matrix (orthonormal, det +1)."""
        R = arr.reshape(-1, 3, 3)
        gram = np.einsum("nji,njk->nik", R, R) - np.eye(3)
        error = np.max(np.abs(gram), axis=(1, 2)) if len(R) else np.zeros(0)
        det = np.linalg.det(R) if len(R) else np.zeros(0)
        bad = (error > ROTATION_TOLERANCE) | (np.abs(det - 1.0) > ROTATION_TOLERANCE)
        if np.any(bad):
            k = int(np.argmax(bad))
            label = where.replace("*", str(k))
            self.fail(label, f"a rotation matrix (R^T R = I, det R = 1 within "
                      f"{ROTATION_TOLERANCE:g})", raw=f"|R^T R - I| = {error[k]:.3g}, "
                      f"det = {det[k]:.6g}")  # fmt: skip


def _shape_text(shape: tuple[int, ...]) -> str:
    """``(N, 3)``, ``(9,)``: a shape as numpy prints it, N for any length."""
    parts = ["N" if s < 0 else str(s) for s in shape]
    return "(" + ", ".join(parts) + ("," if len(parts) == 1 else "") + ")"


def _shape(value: Any) -> tuple[int, ...]:
    try:
        return tuple(np.shape(np.array(value, dtype=object)))
    except (ValueError, TypeError, RecursionError):
        return (-1,)


def _index(where: str, index: tuple[Any, ...]) -> str:
    """``where`` with an element's index: ``tree[*].q`` and (4, 2) give ``tree[4].q[2]``."""
    parts = [int(j) for j in index]
    if "[*]" in where and parts:
        where = where.replace("[*]", f"[{parts.pop(0)}]")
    return where + "".join(f"[{j}]" for j in parts)


# ============================================================================ reading
def read_plan_json(path: str | os.PathLike[str]) -> tuple[Any, str]:
    """Read a plan file's JSON safely: a regular file, bounded size, bounded integers.

    Returns:
        (the parsed JSON value, the file's name for messages).

    Raises:
        PlanFileError: missing, not a regular file (a folder, FIFO or device is never
            opened for reading), too large, not UTF-8, or not JSON.
    """
    p = Path(path)
    name = str(p)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise PlanFileError(f"plan file {name!r} does not exist") from None
    except OSError as exc:
        raise PlanFileError(
            f"cannot read plan file {_short(name, 80)!r}: {exc.strerror or exc.__class__.__name__}"
        ) from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = "a directory" if stat.S_ISDIR(info.st_mode) else "not a regular file"
            raise PlanFileError(f"cannot read plan file {name!r}: it is {kind}")
        if info.st_size > limits.MAX_PLAN_BYTES:
            raise PlanFileError(
                f"plan file {name!r} is {info.st_size} bytes; at most "
                f"{limits.MAX_PLAN_BYTES} are read"
            )
        with os.fdopen(fd, "rb", closefd=False) as handle:
            raw = handle.read(limits.MAX_PLAN_BYTES + 1)
    except OSError as exc:
        raise PlanFileError(
            f"cannot read plan file {name!r}: {exc.strerror or exc.__class__.__name__}"
        ) from None
    finally:
        os.close(fd)
    if len(raw) > limits.MAX_PLAN_BYTES:
        raise PlanFileError(f"plan file {name!r} has more than {limits.MAX_PLAN_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PlanFileError(
            f"cannot read plan file {name!r}: not UTF-8 text (byte {exc.start})"
        ) from None
    return parse_plan_json(text, name), name


def _parse_int(text: str) -> int:
    digits = len(text.lstrip("-"))
    if digits > MAX_JSON_INT_DIGITS:
        raise _BigInteger(digits)
    return int(text)


class _BigInteger(ValueError):
    def __init__(self, digits: int) -> None:
        super().__init__(digits)
        self.digits = digits


def parse_plan_json(text: str, name: str = "plan") -> Any:
    """``json.loads`` with one-line errors for truncation, deep nesting and huge integers."""
    try:
        return json.loads(text, parse_int=_parse_int)
    except _BigInteger as exc:
        raise PlanFileError(
            f"plan file {name!r}: integers must have at most {MAX_JSON_INT_DIGITS} digits, "
            f"got one of {exc.digits}"
        ) from None
    except json.JSONDecodeError as exc:
        raise PlanFileError(
            f"plan file {name!r} is not valid JSON (truncated?): {exc.msg} at line {exc.lineno}"
        ) from None
    except RecursionError:
        raise PlanFileError(
            f"plan file {name!r}: JSON nesting must be shallow, got one too deep to parse"
        ) from None
    except ValueError as exc:  # e.g. Python's own limit on integer digits
        raise PlanFileError(f"plan file {name!r} is not valid JSON: {exc}") from None


# ============================================================================ the model
def check_asset_name(name: Any, where: str = "model.assets") -> str:
    """A bare file name: no folder, no parent, not absolute.

    Raises:
        ModelError: the name is not a bare file name.
    """
    if (
        not isinstance(name, str)
        or not name
        or len(name) > MAX_NAME_CHARS
        or name in (".", "..")
        or any(c in name for c in "/\\\x00")
        or (len(name) > 1 and name[1] == ":")
    ):
        raise ModelError(f"{where}: file names must be bare names (no folder), got {name!r:.60}")
    return name


def check_embedded_mjcf(xml: str, assets: Mapping[str, bytes], where: str = "model.xml") -> None:
    """Refuse an MJCF string that could make MuJoCo read a file outside ``assets``.

    Parsed with expat (no DTD, no entities), at most ``MAX_XML_ELEMENTS`` elements nested at
    most ``MAX_XML_DEPTH`` deep. Refused: any ``<include>``; any ``meshdir``, ``texturedir``
    or ``assetdir`` that is not empty (MuJoCo joins it to every file name); any ``file*``
    attribute that is not a bare file name (absolute, ``..``, a path separator) or that
    names no entry of ``assets``. Compile the model afterwards from the string with
    ``assets=`` only.

    Args:
        xml: the MJCF text.
        assets: bare file name -> bytes of every file the model names.
        where: how the model is named in messages.

    Raises:
        ModelError: the first refused element or attribute, or malformed XML.
    """
    if not isinstance(xml, str) or not xml.strip():
        raise ModelError(f"{where} must be a non-empty MJCF string")
    if len(xml) > MAX_XML_CHARS:
        raise ModelError(f"{where} must have at most {MAX_XML_CHARS} characters, got {len(xml)}")
    state = {"depth": 0, "count": 0}

    def start(tag: str, attrs: dict[str, str]) -> None:
        state["depth"] += 1
        state["count"] += 1
        if state["depth"] > MAX_XML_DEPTH:
            raise ModelError(f"{where}: elements must nest at most {MAX_XML_DEPTH} deep")
        if state["count"] > MAX_XML_ELEMENTS:
            raise ModelError(f"{where}: must have at most {MAX_XML_ELEMENTS} elements")
        if tag == "include":
            raise ModelError(
                f"{where}: <include> is not allowed in an embedded model (the plan file must be "
                "self-contained)"
            )
        for key, value in attrs.items():
            if key in _DIR_ATTRIBUTES and value.strip():
                raise ModelError(
                    f"{where}: <{tag} {key}> must be empty in an embedded model, got {value!r:.60}"
                )
            if key in _FILE_ATTRIBUTES or key.startswith("file"):
                check_asset_name(value, f"{where}: <{tag} {key}>")
                if value not in assets:
                    present = ", ".join(sorted(assets)[:10]) or "none"
                    raise ModelError(
                        f"{where}: <{tag} {key}={value!r:.60}> names no file of model.assets "
                        f"(present: {present})"
                    )

    def end(tag: str) -> None:
        state["depth"] -= 1

    def refuse_dtd(*_: Any) -> None:
        raise ModelError(f"{where}: a DOCTYPE or entity declaration is not allowed")

    parser = expat.ParserCreate()
    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.StartDoctypeDeclHandler = refuse_dtd
    parser.EntityDeclHandler = refuse_dtd
    try:
        parser.Parse(xml, True)
    except expat.ExpatError as exc:
        reason = expat.errors.messages.get(exc.code, str(exc))
        raise ModelError(f"{where} is not well-formed XML: {reason} at line {exc.lineno}") from None


def decode_assets(value: Any, where: str = "model.assets") -> dict[str, bytes]:
    """``model.assets``: bare file name -> base64 text, decoded.

    Raises:
        ModelError: not an object of bare names to base64 strings, or too large.
    """
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ModelError(f"{where} must be an object of file name -> base64 text")
    out: dict[str, bytes] = {}
    total = 0
    for name, text in value.items():
        check_asset_name(name, where)
        if not isinstance(text, str):
            raise ModelError(f"{where}[{name!r}] must be base64 text, got {describe(text)}")
        try:
            data = base64.b64decode(text, validate=True)
        except (binascii.Error, ValueError):
            raise ModelError(f"{where}[{name!r}] must be base64 text") from None
        total += len(data)
        if total > limits.MAX_PLAN_BYTES:
            raise ModelError(f"{where} must hold at most {limits.MAX_PLAN_BYTES} bytes")
        out[name] = data
    return out


#: Gravity's magnitude above which a model is refused [m/s^2] (Earth's is 9.81).
MAX_GRAVITY = 1e3


def check_model_values(model: Any, source: str) -> None:
    """Refuse a compiled ``MjModel`` with non-finite numbers or an absurd gravity.

    MuJoCo runs a NaN gravity (or mass, size, ...) and floods its log with warnings at every
    step; this check stops it before anything runs.

    Raises:
        ModelError: the first non-finite option or model array.
    """
    opt = model.opt
    options = ("timestep", "gravity", "wind", "magnetic", "density", "viscosity", "impratio",
               "tolerance", "o_margin", "o_solref", "o_solimp", "o_friction")
    for name in options:
        if not hasattr(opt, name):
            continue
        value = np.asarray(getattr(opt, name), dtype=np.float64)
        if not np.all(np.isfinite(value)):
            raise ModelError(f"model {source}: option {name} must be finite, got {value.tolist()}")
    gravity = float(np.linalg.norm(opt.gravity))
    if gravity > MAX_GRAVITY:
        raise ModelError(
            f"model {source}: gravity must have magnitude <= {MAX_GRAVITY:g} m/s^2, "
            f"got {gravity:.3g}"
        )
    for name in dir(model):
        if name.startswith("_"):
            continue
        try:
            value = getattr(model, name)
        except Exception:  # noqa: BLE001 - properties that need arguments or state
            continue
        if isinstance(value, np.ndarray) and value.dtype.kind == "f" and value.size:
            if not np.all(np.isfinite(value)):
                raise ModelError(f"model {source}: {name} must be finite (has NaN or inf)")


def compile_embedded_model(
    xml: str, assets: Mapping[str, bytes], source: str, model: Mapping[str, Any] | None = None
) -> Any:
    """Check and compile an embedded model from its string and ``assets`` only.

    Args:
        xml: the MJCF text.
        assets: bare file name -> bytes.
        source: how the model is named in messages.
        model: the plan's whole ``model`` section, when there is one: its description options
            (``object_body``, ``contact_geoms``, ``torque_limit``, ``keyframe``) are used
            (:meth:`reorient.model.hand_model.HandModel.from_plan_model`).

    Returns:
        The :class:`reorient.model.hand_model.HandModel`.

    Raises:
        ModelError: refused by :func:`check_embedded_mjcf`, does not compile, is not a hand
            model, or fails :func:`check_model_values`.
    """
    from reorient.model.hand_model import HandModel

    check_embedded_mjcf(xml, assets)
    if model is not None:
        hand = HandModel.from_plan_model(model, source)
    else:
        hand = HandModel.from_xml_string(xml, source, dict(assets))
    check_model_values(hand.model, source)
    return hand


def _one_line(text: str) -> str:
    return " ".join(text.split())[:300]


# ============================================================================ the schema
def check_plan_dict(data: Any, name: str = "plan", *, check_model: bool = True) -> dict[str, Any]:
    """Check a plan's JSON value against the schema (see the module docstring).

    Args:
        data: the parsed JSON.
        name: the file's name, for messages.
        check_model: also check, compile and cross-check the embedded model.

    Returns:
        The trajectory as arrays: ``t`` (N,), ``segment`` (N,) int64, ``object_quat`` (N, 4),
        ``object_pos`` (N, 3), ``q``/``qd``/``qdd``/``torques`` (N, n_j),
        ``contact_points``/``contact_forces`` (N, n_c, 3).

    Raises:
        PlanFileError: the first field that breaks the schema.
    """
    r = _Reader(name)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise PlanFileError(f"{name!r} is not a {FORMAT} file")
    version = data.get("version")
    if type(version) is not int or version != VERSION:
        raise PlanFileError(
            f"plan file {name!r}: {FORMAT} version must be the integer {VERSION}, "
            f"got {describe(version)}"
        )
    r.section(data, "plan", TOP_KEYS[2:])
    success = r.boolean(data["success"], "success")

    # --- model -------------------------------------------------------------------------
    model = r.section(data["model"], "model", MODEL_KEYS)
    xml = model["xml"]
    if not isinstance(xml, str) or not xml.strip() or len(xml) > MAX_XML_CHARS:
        r.fail("model.xml", f"an MJCF string of at most {MAX_XML_CHARS} characters", xml)
    object_body = r.string(model["object_body"], "model.object_body")
    object_geom = r.string(model["object_geom"], "model.object_geom")
    joints = r.names(model["hand_joints"], "model.hand_joints", 64)
    contacts = r.names(model["contact_geoms"], "model.contact_geoms", 16)
    nq, nc = len(joints), len(contacts)

    # --- task --------------------------------------------------------------------------
    task = r.section(data["task"], "task", TASK_KEYS)
    for key in ("R_init", "R_goal"):
        r.rotations(r.array(task[key], f"task.{key}", (3, 3), 1.0 + 1e-3), f"task.{key}")
    for key in ("x_init", "x_goal"):
        r.array(task[key], f"task.{key}", (3,), limits.MAX_POSITION_M)
    r.array(task["q_init"], "task.q_init", (nq,), limits.MAX_JOINT_ANGLE_RAD)
    r.number(task["phi_max_deg"], "task.phi_max_deg", limits.PHI_MAX_DEG)
    r.number(task["r_max"], "task.r_max", limits.R_MAX)
    dT = r.number(task["segment_time"], "task.segment_time", limits.SEGMENT_TIME)
    from reorient.search.sampling import ROTATION_METHODS

    if task["sampler"] not in ROTATION_METHODS:
        r.fail("task.sampler", f"one of {', '.join(ROTATION_METHODS)}", task["sampler"])
    max_candidates = int(r.number(task["max_candidates"], "task.max_candidates",
                                  limits.MAX_CANDIDATES))  # fmt: skip
    if task["seed"] is not None:
        r.number(task["seed"], "task.seed", limits.SEED)
    # Optional fields of later issues (older files lack them: margin 0, 0.1 N, "paper").
    if "friction_margin" in task:
        r.number(task["friction_margin"], "task.friction_margin", limits.FRICTION_MARGIN)
    if "min_normal_force_N" in task:
        r.number(task["min_normal_force_N"], "task.min_normal_force_N", limits.MIN_NORMAL_FORCE_N)
    if "integration_steps" in task:
        r.integer(task["integration_steps"], "task.integration_steps", 1, 10_000)
    if "nullspace_gain" in task:
        r.number(task["nullspace_gain"], "task.nullspace_gain", limits.NULLSPACE_GAIN)
    if "strategy" in task:
        from reorient.search.subgoal_planner import STRATEGY_NAMES

        if task["strategy"] not in STRATEGY_NAMES:
            r.fail("task.strategy", f"one of {', '.join(STRATEGY_NAMES)}", task["strategy"])

    # --- subgoals and tree -------------------------------------------------------------
    subgoals = _nodes(r, data["subgoals"], "subgoals", limits.MAX_SUBGOALS, nq, False)
    tree = _nodes(r, data["tree"], "tree", int(limits.MAX_TREE_NODES), nq, True)
    parents = [node["parent"] for node in tree]
    if parents[0] != -1 or isinstance(parents[0], bool):
        r.fail("tree[0].parent", "-1 (C_init is the root)", parents[0])
    for i, parent in enumerate(parents[1:], start=1):
        r.integer(parent, f"tree[{i}].parent", 0, i - 1)

    # --- stats -------------------------------------------------------------------------
    stats = r.section(data["stats"], "stats", STATS_KEYS)
    big = int(limits.MAX_TREE_NODES) * 100
    candidates = r.integer(stats["candidates"], "stats.candidates", 0, big)
    if candidates > max_candidates:
        r.fail("stats.candidates", f"at most task.max_candidates = {max_candidates}", candidates)
    tree_nodes = r.integer(stats["tree_nodes"], "stats.tree_nodes", 1, big)
    if tree_nodes != len(tree):
        r.fail("stats.tree_nodes", f"the length of tree ({len(tree)})", tree_nodes)
    r.integer(stats["intermediate_subgoals"], "stats.intermediate_subgoals", 0, big)
    r.integer(stats["connect_calls"], "stats.connect_calls", 0, big)
    failures = stats["failures"]
    if not isinstance(failures, dict) or len(failures) > 1000:
        r.fail("stats.failures", "an object of failure reason -> count", failures)
    for reason, count in failures.items():
        r.string(reason, "stats.failures key")
        r.integer(count, f"stats.failures[{reason!r:.40}]", 0, big)
    r.boolean(stats["direct_connection"], "stats.direct_connection")
    if "stages" in stats:
        r.integer(stats["stages"], "stats.stages", 1, big)
    wall = stats["wall_time_s"]
    if wall is not None:
        r.number(wall, "stats.wall_time_s", Bound("wall_time_s", 0.0, 1e9, "s"))

    # --- trajectory --------------------------------------------------------------------
    traj = r.section(data["trajectory"], "trajectory", TRAJECTORY_FIELDS)
    t_raw = traj["t"]
    if not isinstance(t_raw, list):
        r.fail("trajectory.t", "a list of sample times", t_raw)
    n = len(t_raw)
    if not success:
        if any(not isinstance(traj[k], list) or traj[k] for k in TRAJECTORY_FIELDS):
            k = next(k for k in TRAJECTORY_FIELDS if not isinstance(traj[k], list) or traj[k])
            r.fail(f"trajectory.{k}", "empty when success is false", traj[k])
    elif not 2 <= n <= limits.MAX_SAMPLES:
        r.fail("trajectory.t", f"a list of 2 to {limits.MAX_SAMPLES} samples when success is "
               "true", t_raw)  # fmt: skip
    if success and len(subgoals) < 2:
        r.fail("subgoals", "C_init and the goal at least when success is true", data["subgoals"])
    n_segments = len(subgoals) - 1
    arrays = _trajectory(r, traj, n, nq, nc, dT, n_segments)

    if check_model:
        _check_model_names(r, model, object_body, object_geom, joints, contacts)
    return arrays


def _nodes(
    r: _Reader, value: Any, where: str, max_items: int, nq: int, with_parent: bool
) -> list[dict[str, Any]]:
    if not isinstance(value, list) or not 1 <= len(value) <= max_items:
        r.fail(where, f"a list of 1 to {int(max_items)} nodes", value)
    keys = ("R", "x", "q") + (("parent",) if with_parent else ())
    nodes = [r.section(node, f"{where}[{i}]", keys) for i, node in enumerate(value)]
    R = r.array([node["R"] for node in nodes], f"{where}[*].R", (-1, 3, 3), 1.0 + 1e-3)
    r.rotations(R, f"{where}[*].R")
    r.array([node["x"] for node in nodes], f"{where}[*].x", (-1, 3), limits.MAX_POSITION_M)
    r.array([node["q"] for node in nodes], f"{where}[*].q", (-1, nq),
            limits.MAX_JOINT_ANGLE_RAD)  # fmt: skip
    return nodes


def _trajectory(
    r: _Reader, traj: dict[str, Any], n: int, nq: int, nc: int, dT: float, n_segments: int
) -> dict[str, Any]:
    shapes: dict[str, tuple[tuple[int, ...], float]] = {
        "t": ((n,), 1e9),
        "object_quat": ((n, 4), 1.0 + 1e-3),
        "object_pos": ((n, 3), limits.MAX_POSITION_M),
        "q": ((n, nq), limits.MAX_JOINT_ANGLE_RAD),
        "qd": ((n, nq), limits.MAX_RATE),
        "qdd": ((n, nq), limits.MAX_RATE),
        "contact_points": ((n, nc, 3), limits.MAX_POSITION_M),
        "contact_forces": ((n, nc, 3), limits.MAX_FORCE),
        "torques": ((n, nq), limits.MAX_FORCE),
    }
    out: dict[str, Any] = {}
    for key, (shape, magnitude) in shapes.items():
        out[key] = r.array(traj[key], f"trajectory.{key}", shape, magnitude)
    segment = r.array(traj["segment"], "trajectory.segment", (n,), 1e9, integer=True)
    out["segment"] = segment
    if n == 0:
        return out
    norms = np.linalg.norm(out["object_quat"], axis=1)
    bad = np.abs(norms - 1.0) > ROTATION_TOLERANCE
    if np.any(bad):
        k = int(np.argmax(bad))
        r.fail(f"trajectory.object_quat[{k}]", f"a unit quaternion (within "
               f"{ROTATION_TOLERANCE:g})", raw=f"norm {norms[k]:.6g}")  # fmt: skip
    steps = np.diff(segment)
    if segment[0] != 0 or np.any((steps != 0) & (steps != 1)):
        k = 0 if segment[0] != 0 else int(np.argmax((steps != 0) & (steps != 1))) + 1
        r.fail(f"trajectory.segment[{k}]", "0 first, then equal to or one more than the "
               "previous segment index", int(segment[k]))  # fmt: skip
    if int(segment[-1]) != n_segments - 1:
        r.fail("trajectory.segment", f"the indices 0 to {n_segments - 1} (one segment between "
               f"consecutive subgoals)", raw=f"0 to {int(segment[-1])}")  # fmt: skip
    t = out["t"]
    dt = np.diff(t)
    same = steps == 0
    slack = TIME_SLACK * dT + 1e-12  # a segment's first time repeats the last, up to rounding
    bad_t = (same & (dt <= 0.0)) | (~same & (dt < -slack))
    if np.any(bad_t):
        k = int(np.argmax(bad_t)) + 1
        r.fail(f"trajectory.t[{k}]", "greater than the previous time within a segment (and "
               "not smaller across segments)", float(t[k]))  # fmt: skip
    local = t - segment * dT
    outside = (local < -slack) | (local > dT + slack)
    if np.any(outside):
        k = int(np.argmax(outside))
        r.fail(f"trajectory.t[{k}]", f"within its segment's time span [{segment[k] * dT:g}, "
               f"{(segment[k] + 1) * dT:g}] s", float(t[k]))  # fmt: skip
    spacing = dt[same]
    if spacing.size and float(np.median(spacing)) < dT / MAX_SAMPLES_PER_SEGMENT:
        r.fail("trajectory.t", f"sampled at most {MAX_SAMPLES_PER_SEGMENT} times per segment "
               "(median spacing >= segment_time / "
               f"{MAX_SAMPLES_PER_SEGMENT})", raw=f"median spacing {np.median(spacing):.3g} s")
    return out


def _check_model_names(
    r: _Reader, model: dict[str, Any], object_body: str, object_geom: str,
    joints: list[str], contacts: list[str],
) -> None:
    source = f"embedded in {r.name}"
    torque_limit = model.get("torque_limit")
    if torque_limit is not None:
        r.number(torque_limit, "model.torque_limit", Bound("torque_limit", 0.0, limits.MAX_FORCE,
                                                           "N m", lo_open=True))  # fmt: skip
    if model.get("keyframe") is not None:
        r.string(model["keyframe"], "model.keyframe")
    try:
        assets = decode_assets(model.get("assets"))
        hand = compile_embedded_model(model["xml"], assets, source, model)
    except ReorientError as exc:
        raise r.error(str(exc)) from None
    expected = {
        "model.hand_joints": (joints, list(hand.joint_names)),
        "model.object_body": (object_body, hand.object_body_name),
        "model.object_geom": (object_geom, hand.object_geom_name),
        "model.contact_geoms": (contacts, list(hand.contact_geom_names)),
    }
    for where, (got, names) in expected.items():
        if got != names:
            r.fail(where, f"the embedded model's {names!r:.120}", raw=f"{got!r:.120}")


def is_finite_number(value: Any) -> bool:
    """A JSON number (not a boolean) that is finite."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(
        value
    )
