"""A plan's trajectory resampled at a controller's rate, as CSV or NPZ (issue 16).

A real hand's controller replays a joint trajectory at a fixed rate. :func:`resample` gives
the plan's quantities at any times, by the interpolation ``reorient simulate`` tracks
(:func:`reorient.execution.simulation.reference_at`):

* ``q``, ``qd``: the cubic Hermite interpolant of the planned q with its qd, and its
  derivative; exact at the plan's samples.
* ``qdd``: the planned qdd, linearly interpolated (exact at the samples). The cubic's own
  second derivative is piecewise linear but jumps at every sample and differs there from
  the planned qdd, which the dynamics (the torques) were computed with.
* ``torques``, contact forces and contact points: linear interpolation (torques as
  ``reference_at`` does).
* object pose: the centre linearly, the orientation along the geodesic between samples
  (:func:`reorient.execution.simulation.planned_position`, ``planned_orientation``).

Frames: ``base`` is MuJoCo's world frame, in which plans are written; ``palm`` is the frame of
the hand's palm body (the lowest common ancestor of the bodies the hand joints move; the
world body for the paper's hand, whose palm is the world frame). Contact forces are those of
each finger ON the object. Quaternions are (w, x, y, z).

File formats (``reorient-trajectory`` version 1), chosen by the extension:

* ``.csv``: comment lines starting with ``#`` (the format, the plan, the rate, the frame,
  the actuators and their control type, one ``# json: {...}`` line with all of it), then one
  header row naming every column with its unit in brackets, then one row per sample. Numbers
  are written with 17 significant digits, so they read back exactly.
* ``.npz``: the arrays ``t``, ``segment``, ``q``, ``qd``, ``qdd``, ``torques``, ``ctrl``,
  ``contact_forces``, ``contact_points``, ``object_pos``, ``object_quat``, the table ``data``
  (rows as in the CSV), ``columns`` and ``units`` (strings), and ``meta`` (the JSON text).
  No pickled objects: ``numpy.load(path)`` reads it with ``allow_pickle=False``.

:func:`check_file` reads such a file back and compares every column with the plan resampled
at the file's own times.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from reorient import so3
from reorient.atomic_io import atomic_open, check_writable
from reorient.errors import ReorientError
from reorient.execution.playback import check_playable, segment_at
from reorient.execution.simulation import (
    _intervals,
    planned_orientation,
    planned_position,
    reference_at,
)
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import PlanFile

FloatArray = NDArray[np.float64]

FORMAT = "reorient-trajectory"
VERSION = 1
FRAMES = ("base", "palm")
EXTENSIONS = (".csv", ".npz")
#: Default controller rate [Hz].
DEFAULT_RATE = 500.0
_OBJ = mujoco.mjtObj


# ============================================================================ actuators
@dataclass(frozen=True)
class Actuator:
    """The actuator of one hand joint, as the model defines it.

    Attributes:
        name: MuJoCo actuator name ("" if the joint has none).
        joint: the joint it drives.
        control: ``"torque"`` (a motor: ``ctrl`` = torque / gear), ``"position"`` (a
            position servo: ``ctrl`` = target angle), ``"velocity"`` (``ctrl`` = target
            rate), ``"other"`` or ``"none"``.
        gear: transmission gear (joint torque = gear x actuator force).
        ctrl_range: (lower, upper) control range, or None if unlimited.
        force_range: (lower, upper) actuator force range [N m], or None if unlimited.
    """

    name: str
    joint: str
    control: str
    gear: float
    ctrl_range: tuple[float, float] | None
    force_range: tuple[float, float] | None

    def ctrl_unit(self) -> str:
        """Unit of this actuator's ``ctrl``."""
        return {"torque": "N m", "position": "rad", "velocity": "rad/s"}.get(self.control, "-")


def _control_type(m: mujoco.MjModel, a: int) -> str:
    gain, bias = int(m.actuator_gaintype[a]), int(m.actuator_biastype[a])
    dyn = int(m.actuator_dyntype[a])
    if dyn != mujoco.mjtDyn.mjDYN_NONE or gain != mujoco.mjtGain.mjGAIN_FIXED:
        return "other"
    kp = float(m.actuator_gainprm[a, 0])
    b0, b1, b2 = (float(v) for v in m.actuator_biasprm[a, :3])
    if bias == mujoco.mjtBias.mjBIAS_NONE:
        return "torque"
    if bias == mujoco.mjtBias.mjBIAS_AFFINE and b0 == 0.0 and b1 == -kp and kp > 0:
        return "position"
    if bias == mujoco.mjtBias.mjBIAS_AFFINE and b0 == 0.0 and b1 == 0.0 and b2 == -kp and kp > 0:
        return "velocity"
    return "other"


def joint_actuators(hand: HandModel) -> tuple[Actuator, ...]:
    """The actuator driving each hand joint, in the order of ``hand.joint_names``.

    Read from the model: an actuator with a joint transmission on that joint.
    """
    m = hand.model
    out = []
    for jname in hand.joint_names:
        jid = int(mujoco.mj_name2id(m, _OBJ.mjOBJ_JOINT, jname))
        found = [
            a for a in range(m.nu)
            if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and m.actuator_trnid[a, 0] == jid
        ]  # fmt: skip
        if not found:
            out.append(Actuator("", jname, "none", 0.0, None, None))
            continue
        a = found[0]
        ctrl = tuple(float(v) for v in m.actuator_ctrlrange[a]) if m.actuator_ctrllimited[a] \
            else None  # fmt: skip
        force = tuple(float(v) for v in m.actuator_forcerange[a]) \
            if m.actuator_forcelimited[a] else None  # fmt: skip
        out.append(Actuator(
            name=mujoco.mj_id2name(m, _OBJ.mjOBJ_ACTUATOR, a) or f"actuator{a}",
            joint=jname, control=_control_type(m, a), gear=float(m.actuator_gear[a, 0]),
            ctrl_range=ctrl, force_range=force,  # type: ignore[arg-type]
        ))  # fmt: skip
    return tuple(out)


def palm_body(hand: HandModel) -> str:
    """Name of the palm body: ``hand.palm_body_name`` if the model names one, else the lowest
    common ancestor of the bodies that the hand joints move (``"world"`` for the paper's
    hand)."""
    name = getattr(hand, "palm_body_name", None)
    if isinstance(name, str):
        return name
    m = hand.model
    chains = []
    for jname in hand.joint_names:
        b = int(m.jnt_bodyid[mujoco.mj_name2id(m, _OBJ.mjOBJ_JOINT, jname)])
        chain = []
        while b != 0:
            b = int(m.body_parentid[b])
            chain.append(b)
        chains.append(chain[::-1])  # world first
    common = 0
    for level in zip(*chains, strict=False):
        if len(set(level)) != 1:
            break
        common = level[0]
    return mujoco.mj_id2name(m, _OBJ.mjOBJ_BODY, common) or "world"


# ============================================================================ resampling
@dataclass(frozen=True)
class Trajectory:
    """The plan's quantities at K times, in one frame.

    Attributes:
        t: shape (K,), times [s].
        segment: shape (K,), the plan's segment index at each time.
        q, qd, qdd: shape (K, n_joints), joint angles [rad], rates [rad/s], accelerations
            [rad/s^2].
        torques: shape (K, n_joints), joint torques [N m].
        ctrl: shape (K, n_joints), each joint actuator's control for the plan (torque /
            gear for a motor, q for a position servo, qd for a velocity servo, NaN otherwise).
        contact_points: shape (K, n_contacts, 3), in ``frame`` [m].
        contact_forces: shape (K, n_contacts, 3), fingers ON the object, in ``frame`` [N].
        object_pos: shape (K, 3), object centre in ``frame`` [m].
        object_quat: shape (K, 4), object orientation in ``frame`` (w, x, y, z).
        frame: ``"base"`` or ``"palm"``.
        frame_body: MuJoCo body of the frame (``"world"`` for base).
        joint_names, contact_names: names of the joints and of the contacts' plate geoms.
        actuators: the joint actuators.
    """

    t: FloatArray
    segment: NDArray[np.int64]
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    torques: FloatArray
    ctrl: FloatArray
    contact_points: FloatArray
    contact_forces: FloatArray
    object_pos: FloatArray
    object_quat: FloatArray
    frame: str
    frame_body: str
    joint_names: tuple[str, ...] = field(repr=False)
    contact_names: tuple[str, ...] = field(repr=False)
    actuators: tuple[Actuator, ...] = field(repr=False)

    def columns(self) -> list[tuple[str, str]]:
        """(name, unit) of every column of :meth:`table`, in order."""
        cols = [("t", "s"), ("segment", "-")]
        cols += [(f"q:{j}", "rad") for j in self.joint_names]
        cols += [(f"qd:{j}", "rad/s") for j in self.joint_names]
        cols += [(f"qdd:{j}", "rad/s^2") for j in self.joint_names]
        cols += [(f"tau:{j}", "N m") for j in self.joint_names]
        cols += [(f"ctrl:{a.name or a.joint}", a.ctrl_unit()) for a in self.actuators]
        f = self.frame
        for c in self.contact_names:
            cols += [(f"force:{c}:{ax}@{f}", "N") for ax in "xyz"]
        for c in self.contact_names:
            cols += [(f"contact:{c}:{ax}@{f}", "m") for ax in "xyz"]
        cols += [(f"object_pos:{ax}@{f}", "m") for ax in "xyz"]
        cols += [(f"object_quat:{ax}@{f}", "-") for ax in "wxyz"]
        return cols

    def table(self) -> FloatArray:
        """All quantities as one array, shape (K, n_columns), columns as :meth:`columns`."""
        k = self.t.size
        return np.hstack([
            self.t[:, None], self.segment[:, None].astype(np.float64), self.q, self.qd,
            self.qdd, self.torques, self.ctrl, self.contact_forces.reshape(k, -1),
            self.contact_points.reshape(k, -1), self.object_pos, self.object_quat,
        ])  # fmt: skip

    def meta(self, plan_name: str, rate: float | None) -> dict[str, Any]:
        """The JSON-ready header: format, plan, rate, frame, columns, actuators."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "plan": plan_name,
            "rate_hz": rate,
            "frame": self.frame,
            "frame_body": self.frame_body,
            "samples": int(self.t.size),
            "joints": list(self.joint_names),
            "contacts": list(self.contact_names),
            "actuators": [
                {"name": a.name, "joint": a.joint, "control": a.control, "gear": a.gear,
                 "ctrl_range": a.ctrl_range, "force_range_N_m": a.force_range}
                for a in self.actuators
            ],  # fmt: skip
            "columns": [{"name": n, "unit": u} for n, u in self.columns()],
            "interpolation": "q, qd: cubic Hermite of q with qd (as reorient simulate); qdd, "
            "torques, contact forces and points, object centre: linear; orientation: "
            "geodesic",
            "quaternion": "w, x, y, z",
            "forces": "of each finger ON the object",
        }


def export_times(plan: PlanFile, rate: float) -> FloatArray:
    """Times ``t_0 + k / rate`` from the plan's start up to its end (within 1e-9 s).

    Raises:
        ReorientError: ``rate`` not finite and > 0, or a plan without a trajectory.
    """
    if not (math.isfinite(rate) and rate > 0):
        raise ReorientError(f"rate must be > 0 Hz, got {rate!r}")
    check_playable(plan)
    t0, t1 = float(plan.t[0]), float(plan.t[-1])
    n = int(math.floor((t1 - t0) * rate + 1e-9)) + 1
    return t0 + np.arange(n, dtype=np.float64) / rate


def resample(plan: PlanFile, times: ArrayLike, frame: str = "base",
             hand: HandModel | None = None) -> Trajectory:  # fmt: skip
    """The plan's quantities at ``times`` (clamped to its span), in ``frame``.

    Args:
        plan: a successful plan.
        times: shape (K,), times [s].
        frame: ``"base"`` (MuJoCo's world frame) or ``"palm"``.
        hand: the plan's model; compiled from the plan's XML if None.

    Raises:
        ReorientError: an unsuccessful plan or an unknown frame.
    """
    if frame not in FRAMES:
        raise ReorientError(f"frame {frame!r} unknown; expected one of {FRAMES}")
    check_playable(plan)
    hand = hand or plan.hand("of the plan")
    tk = np.asarray(times, dtype=np.float64).reshape(-1)
    ref = reference_at(plan, tk)
    i, s = _intervals(plan.t, tk)
    w = s[:, None]
    qdd = (1 - w) * plan.qdd[i] + w * plan.qdd[i + 1]
    w3 = s[:, None, None]
    points = (1 - w3) * plan.contact_points[i] + w3 * plan.contact_points[i + 1]
    forces = (1 - w3) * plan.contact_forces[i] + w3 * plan.contact_forces[i + 1]
    R = np.array([planned_orientation(plan, float(t)) for t in tk]).reshape(-1, 3, 3)
    pos = np.array([planned_position(plan, float(t)) for t in tk]).reshape(-1, 3)

    actuators = joint_actuators(hand)
    ctrl = np.full_like(ref.q, np.nan)
    for j, a in enumerate(actuators):
        if a.control == "torque" and a.gear != 0:
            ctrl[:, j] = ref.torques[:, j] / a.gear
        elif a.control == "position":
            ctrl[:, j] = ref.q[:, j]
        elif a.control == "velocity":
            ctrl[:, j] = ref.qd[:, j]

    body = "world"
    if frame == "palm":
        body = palm_body(hand)
        bid = int(mujoco.mj_name2id(hand.model, _OBJ.mjOBJ_BODY, body))
        if bid < 0:
            raise ReorientError(f"the model has no palm body {body!r}")
        for k in range(tk.size):  # the palm may move with q (a wrist, an arm)
            hand.set_state(ref.q[k], R[k], pos[k])
            R_pb = hand.data.xmat[bid].reshape(3, 3).copy()  # palm -> base
            p_pb = hand.data.xpos[bid].copy()
            points[k] = (points[k] - p_pb) @ R_pb
            forces[k] = forces[k] @ R_pb
            pos[k] = R_pb.T @ (pos[k] - p_pb)
            R[k] = R_pb.T @ R[k]
    quat = np.array([so3.matrix_to_quat(Rk) for Rk in R]).reshape(-1, 4)
    return Trajectory(
        t=tk, segment=segment_at(plan, tk), q=ref.q, qd=ref.qd, qdd=qdd, torques=ref.torques,
        ctrl=ctrl, contact_points=points, contact_forces=forces, object_pos=pos,
        object_quat=quat, frame=frame, frame_body=body, joint_names=tuple(hand.joint_names),
        contact_names=tuple(plan.model["contact_geoms"]), actuators=actuators,
    )  # fmt: skip


# ============================================================================ files
def _extension(path: str | os.PathLike[str]) -> str:
    suffix = Path(path).suffix.lower()
    if suffix not in EXTENSIONS:
        raise ReorientError(
            f"cannot tell the trajectory format of {str(path)!r}: expected one of "
            f"{', '.join(EXTENSIONS)} as its extension"
        )
    return suffix


def _header_lines(meta: dict[str, Any]) -> list[str]:
    lines = [
        f"{FORMAT} v{VERSION}: the plan {meta['plan']} resampled at "
        + (f"{meta['rate_hz']:g} Hz" if meta["rate_hz"] else "given times"),
        f"frame: {meta['frame']} (MuJoCo body {meta['frame_body']!r}); quaternions w, x, y, z; "
        "forces of each finger ON the object",
        "interpolation: " + meta["interpolation"],
        "actuators (joint: actuator, control type, gear, force range [N m]):",
    ]
    for a in meta["actuators"]:
        lines.append(f"  {a['joint']}: {a['name'] or '-'}, {a['control']}, gear {a['gear']:g}, "
                     f"{a['force_range_N_m']}")  # fmt: skip
    lines.append("json: " + json.dumps(meta, allow_nan=False))
    return ["# " + line for line in lines]


def write_trajectory(path: str | os.PathLike[str], traj: Trajectory, plan_name: str,
                     rate: float | None) -> Path:  # fmt: skip
    """Write ``traj`` as CSV or NPZ (by the extension), atomically.

    Raises:
        ReorientError: another extension or an unwritable path.
    """
    target = check_writable(path)
    ext = _extension(target)
    meta = traj.meta(plan_name, rate)
    table = traj.table()
    names = [f"{n} [{u}]" for n, u in traj.columns()]
    if ext == ".csv":
        with atomic_open(target, "w") as handle:
            handle.write("\n".join(_header_lines(meta)) + "\n")
            handle.write(",".join(names) + "\n")
            for row in table:
                handle.write(",".join(_number(v) for v in row) + "\n")
        return target
    arrays = {
        "t": traj.t, "segment": traj.segment, "q": traj.q, "qd": traj.qd, "qdd": traj.qdd,
        "torques": traj.torques, "ctrl": traj.ctrl, "contact_forces": traj.contact_forces,
        "contact_points": traj.contact_points, "object_pos": traj.object_pos,
        "object_quat": traj.object_quat, "data": table,
        "columns": np.array([n for n, _ in traj.columns()]),
        "units": np.array([u for _, u in traj.columns()]),
        "meta": np.array(json.dumps(meta, allow_nan=False)),
    }  # fmt: skip

    def write(handle: IO[bytes]) -> None:
        np.savez_compressed(handle, **arrays)  # type: ignore[arg-type]

    with atomic_open(target, "wb") as handle:
        write(handle)
    return target


def _number(v: float) -> str:
    return "nan" if math.isnan(v) else repr(float(v))


@dataclass(frozen=True)
class TrajectoryFile:
    """A trajectory file read back: its header and its table.

    Attributes:
        meta: the JSON header.
        columns: the column names (without units).
        units: the columns' units.
        data: shape (K, n_columns).
    """

    meta: dict[str, Any]
    columns: tuple[str, ...]
    units: tuple[str, ...]
    data: FloatArray


def read_trajectory(path: str | os.PathLike[str]) -> TrajectoryFile:
    """Read a CSV or NPZ written by :func:`write_trajectory`.

    Raises:
        ReorientError: missing, unreadable or malformed file, or not a reorient-trajectory.
    """
    p = Path(path)
    ext = _extension(p)
    if not p.is_file():
        raise ReorientError(f"trajectory file {str(p)!r} does not exist")
    try:
        if ext == ".npz":
            with np.load(p, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                cols = tuple(str(c) for c in z["columns"])
                units = tuple(str(u) for u in z["units"])
                data = np.asarray(z["data"], dtype=np.float64)
        else:
            meta, cols, units, data = _read_csv(p)
    except ReorientError:
        raise
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
        raise ReorientError(
            f"trajectory file {str(p)!r} is malformed: {exc.__class__.__name__}: "
            f"{' '.join(str(exc).split())[:120]}"
        ) from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise ReorientError(f"{str(p)!r} is not a {FORMAT} file")
    if meta.get("version") != VERSION:
        raise ReorientError(f"{str(p)!r} has version {meta.get('version')!r}; expected {VERSION}")
    if data.ndim != 2 or data.shape[1] != len(cols) or data.shape[0] == 0:
        raise ReorientError(
            f"trajectory file {str(p)!r}: table of shape {data.shape} for {len(cols)} columns"
        )
    return TrajectoryFile(meta=meta, columns=cols, units=units, data=data)


def _read_csv(p: Path) -> tuple[dict[str, Any], tuple[str, ...], tuple[str, ...], FloatArray]:
    text = p.read_text(encoding="utf-8")
    meta: dict[str, Any] | None = None
    body = []
    for line in text.splitlines():
        if line.startswith("# json: "):
            meta = json.loads(line[len("# json: "):])
        elif line and not line.startswith("#"):
            body.append(line)
    if meta is None or not body:
        raise ReorientError(f"{str(p)!r} is not a {FORMAT} file (no '# json:' header or rows)")
    rows = list(csv.reader(io.StringIO("\n".join(body))))
    header = rows[0]
    cols, units = [], []
    for h in header:
        name, _, unit = h.partition(" [")
        cols.append(name)
        units.append(unit.rstrip("]"))
    data = np.array([[float(v) for v in r] for r in rows[1:]], dtype=np.float64)
    return meta, tuple(cols), tuple(units), data


# ============================================================================ check
@dataclass(frozen=True)
class CheckResult:
    """How a trajectory file compares with the plan at the file's times.

    Attributes:
        ok: every column within its tolerance, the same columns and frame.
        samples: number of rows compared.
        worst: per quantity (``q``, ``qd``, ``qdd``, ``tau``, ``ctrl``, ``force``,
            ``contact``, ``object_pos``, ``object_quat``, ``segment``), the largest
            absolute difference in the quantity's unit.
        tolerance: the tolerance per quantity.
        problems: readable lines on what does not match.
    """

    ok: bool
    samples: int
    worst: dict[str, float]
    tolerance: dict[str, float]
    problems: tuple[str, ...]

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        worst = {k: (v if math.isfinite(v) else None) for k, v in self.worst.items()}
        return {"ok": self.ok, "samples": self.samples, "worst": worst,
                "tolerance": self.tolerance, "problems": list(self.problems)}  # fmt: skip


def _group(name: str) -> str:
    return name.split(":", 1)[0]


def check_file(path: str | os.PathLike[str], plan: PlanFile) -> CheckResult:
    """Compare a trajectory file with ``plan`` resampled at the file's times and frame.

    The file's numbers are written with 17 significant digits, so the only difference
    expected is the floating-point rounding of recomputing them: each quantity must agree
    within 1e-9 times its largest magnitude in the plan (and 1e-12 absolute).
    A quaternion and its negative are the same rotation; they are compared up to sign.

    Raises:
        ReorientError: the file cannot be read.
    """
    f = read_trajectory(path)
    frame = f.meta.get("frame", "base")
    if "t" not in f.columns:
        raise ReorientError(f"trajectory file {str(path)!r} has no column t")
    t = f.data[:, f.columns.index("t")]
    ref = resample(plan, t, frame=frame if frame in FRAMES else "base")
    expected_cols = [n for n, _ in ref.columns()]
    problems: list[str] = []
    if list(f.columns) != expected_cols:
        missing = [c for c in expected_cols if c not in f.columns]
        extra = [c for c in f.columns if c not in expected_cols]
        problems.append(f"columns differ from the plan's: missing {missing[:4]}, extra "
                        f"{extra[:4]}")  # fmt: skip
        return CheckResult(False, int(t.size), {}, {}, tuple(problems))
    expected = ref.table()
    got = f.data.copy()
    quat_cols = [i for i, c in enumerate(f.columns) if _group(c) == "object_quat"]
    flip = np.sum(got[:, quat_cols] * expected[:, quat_cols], axis=1) < 0
    got[np.ix_(flip, quat_cols)] *= -1
    worst: dict[str, float] = {}
    tol: dict[str, float] = {}
    for g in dict.fromkeys(_group(c) for c in f.columns if c != "t"):
        idx = [i for i, c in enumerate(f.columns) if _group(c) == g]
        e, a = expected[:, idx], got[:, idx]
        both_nan = np.isnan(e) & np.isnan(a)
        diff = np.where(both_nan, 0.0, np.abs(e - a))
        diff = np.where(np.isnan(diff), np.inf, diff)
        scale = float(np.nanmax(np.abs(e), initial=0.0))
        worst[g] = float(diff.max(initial=0.0))
        tol[g] = max(1e-12, 1e-9 * scale)
        if worst[g] > tol[g]:
            row = int(np.unravel_index(np.argmax(diff), diff.shape)[0])
            problems.append(f"{g}: differs by {worst[g]:.3g} (tolerance {tol[g]:.3g}) "
                            f"at t = {t[row]:.6g} s")  # fmt: skip
    if frame not in FRAMES:
        problems.append(f"frame {frame!r} unknown; expected one of {FRAMES}")
    return CheckResult(not problems, int(t.size), worst, tol, tuple(problems))
