"""``reorient export``: the resampled trajectory against the plan and against calculus."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest

from cli_helpers import run_cli
from reorient import so3
from reorient.media.export import (
    check_file,
    export_times,
    joint_actuators,
    palm_body,
    read_trajectory,
    resample,
    write_trajectory,
)
from reorient.model.hand_model import HandModel
from reorient.plans.plan_file import PlanFile, read_plan

EPS = np.finfo(np.float64).eps


@pytest.fixture(scope="module")
def plan(paper_plan_path: Path) -> PlanFile:
    return read_plan(paper_plan_path)


def _later_samples(plan: PlanFile) -> np.ndarray:
    """Mask of the samples that own their time (a repeated boundary time: the later one)."""
    return np.r_[np.diff(plan.t) > 0, True]


def test_exact_at_the_plans_samples(plan: PlanFile) -> None:
    keep = _later_samples(plan)
    traj = resample(plan, plan.t[keep])
    for name in ("q", "qd", "qdd", "torques", "contact_forces", "contact_points", "object_pos"):
        np.testing.assert_array_equal(getattr(traj, name), getattr(plan, name)[keep], name)
    np.testing.assert_array_equal(traj.segment, plan.segment[keep])
    dots = np.abs(np.sum(traj.object_quat * plan.object_quat[keep], axis=1))
    np.testing.assert_allclose(dots, 1.0, rtol=0, atol=1e-12)


def test_velocities_match_central_differences_to_the_hermite_bound(plan: PlanFile) -> None:
    """On one cubic piece the central difference of q is qd + h^2/6 q''' exactly.

    q''' of the Hermite cubic on [t_i, t_i + h_i] is 12 (q_i - q_i1) / h_i^3 + 6 (v_i + v_i1)
    / h_i^2 (constant), so |CD - qd| <= h^2/6 |q'''| + rounding (a few eps of q / h).
    """
    rate = 500.0
    h = 1.0 / rate
    t = export_times(plan, rate)
    inner = t[1:-1]
    traj = resample(plan, np.concatenate([inner - h, inner, inner + h]))
    n = inner.size
    q_minus, q_mid, q_plus = traj.q[:n], traj.q[n : 2 * n], traj.q[2 * n :]
    qd = traj.qd[n : 2 * n]
    cd = (q_plus - q_minus) / (2 * h)
    # the piece holding each stencil (stencils across a sample are left out)
    i_lo = np.searchsorted(plan.t, inner - h, side="right") - 1
    i_hi = np.searchsorted(plan.t, inner + h, side="left") - 1
    one_piece = (i_lo == i_hi) & (i_lo >= 0) & (i_lo < plan.t.size - 1)
    assert one_piece.sum() > 0.9 * n
    i = i_lo[one_piece]
    hi = (plan.t[i + 1] - plan.t[i])[:, None]
    jerk = 12 * (plan.q[i] - plan.q[i + 1]) / hi**3 + 6 * (plan.qd[i] + plan.qd[i + 1]) / hi**2
    err = cd[one_piece] - qd[one_piece]
    rounding = 8 * EPS * (np.abs(q_mid[one_piece]) + 1.0) / h + 8 * EPS * np.abs(qd[one_piece])
    assert np.all(np.abs(err) <= h**2 / 6 * np.abs(jerk) + rounding)
    np.testing.assert_allclose(err, h**2 / 6 * jerk, rtol=0, atol=float(rounding.max()))


def test_accelerations_and_forces_are_linear_between_samples(plan: PlanFile) -> None:
    keep = _later_samples(plan)
    i = np.flatnonzero(keep[:-1] & (np.diff(plan.t) > 0))[:5]
    mid = 0.5 * (plan.t[i] + plan.t[i + 1])
    traj = resample(plan, mid)
    np.testing.assert_allclose(traj.qdd, 0.5 * (plan.qdd[i] + plan.qdd[i + 1]), atol=1e-12)
    np.testing.assert_allclose(traj.contact_forces,
                               0.5 * (plan.contact_forces[i] + plan.contact_forces[i + 1]),
                               atol=1e-12)  # fmt: skip


def test_actuators_are_read_from_the_model(hand: HandModel) -> None:
    acts = joint_actuators(hand)
    assert [a.joint for a in acts] == list(hand.joint_names)
    m = hand.model
    for a in acts:
        aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a.name)
        assert aid >= 0 and a.control == "torque"
        assert m.actuator_trnid[aid, 0] == mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, a.joint)
        assert a.force_range is not None
        assert min(-a.force_range[0], a.force_range[1]) == hand.torque_limit[acts.index(a)]
    assert palm_body(hand) == "world"


def _palm_xml(xml: str, pos: str, quat: str) -> str:
    """The paper's model with its fingers mounted on a body 'palm_mount' at (pos, quat)."""
    root = ET.fromstring(xml)
    world = root.find("worldbody")
    assert world is not None
    mount = ET.SubElement(world, "body", name="palm_mount", pos=pos, quat=quat)
    for body in list(world.findall("body")):
        if body.get("name", "").endswith("_link1"):
            world.remove(body)
            mount.append(body)
    return ET.tostring(root, encoding="unicode")


def test_palm_frame_is_the_palm_bodys(plan: PlanFile) -> None:
    """Positions, forces and the object's pose in the palm frame, against the mount's pose."""
    quat = so3.matrix_to_quat(so3.equivalent_axis_matrix(np.array([1.0, 2.0, 2.0]) / 3, 0.4))
    p_mount = np.array([0.01, -0.02, 0.03])
    xml = _palm_xml(plan.model["xml"], " ".join(map(str, p_mount)), " ".join(map(str, quat)))
    # The mount moves the fingers away from the object: name the contacts (nothing touches).
    hand = HandModel.from_xml_string(
        xml, source="test palm mount", contacts=list(plan.model["contact_geoms"])
    )
    assert palm_body(hand) == "palm_mount"
    t = plan.t[::7]
    base = resample(plan, t, "base", hand)
    palm = resample(plan, t, "palm", hand)
    R = so3.quat_to_matrix(quat)
    np.testing.assert_allclose(palm.object_pos, (base.object_pos - p_mount) @ R, atol=1e-12)
    np.testing.assert_allclose(palm.contact_points, (base.contact_points - p_mount) @ R,
                               atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(palm.contact_forces, base.contact_forces @ R, atol=1e-12)
    for k in range(t.size):
        R_palm_obj = so3.quat_to_matrix(palm.object_quat[k])
        R_base_obj = so3.quat_to_matrix(base.object_quat[k])
        assert so3.geodesic_angle(R @ R_palm_obj, R_base_obj) < 1e-9
    np.testing.assert_array_equal(palm.q, base.q)
    assert palm.frame_body == "palm_mount" and base.frame_body == "world"


@pytest.mark.parametrize("suffix", [".csv", ".npz"])
def test_file_round_trip_and_check(plan: PlanFile, tmp_path: Path, suffix: str) -> None:
    traj = resample(plan, export_times(plan, 250.0))
    path = write_trajectory(tmp_path / f"traj{suffix}", traj, "plan.json", 250.0)
    back = read_trajectory(path)
    assert list(back.columns) == [n for n, _ in traj.columns()]
    assert list(back.units) == [u for _, u in traj.columns()]
    np.testing.assert_array_equal(back.data, traj.table())  # 17 digits: exact
    assert back.meta["rate_hz"] == 250.0 and back.meta["frame"] == "base"
    assert [a["name"] for a in back.meta["actuators"]] == [a.name for a in traj.actuators]
    result = check_file(path, plan)
    assert result.ok and all(w == 0.0 for w in result.worst.values())


def test_check_finds_a_changed_value(plan: PlanFile, tmp_path: Path) -> None:
    traj = resample(plan, export_times(plan, 100.0))
    path = write_trajectory(tmp_path / "traj.csv", traj, "plan.json", 100.0)
    lines = path.read_text().splitlines()
    header = next(k for k, line in enumerate(lines) if not line.startswith("#"))
    cols = lines[header].split(",")
    j = next(c for c, name in enumerate(cols) if name.startswith("q:"))
    row = lines[header + 50].split(",")
    row[j] = repr(float(row[j]) + 1e-6)  # one joint angle off by a micro-radian
    lines[header + 50] = ",".join(row)
    path.write_text("\n".join(lines) + "\n")
    result = check_file(path, plan)
    assert not result.ok and result.worst["q"] == pytest.approx(1e-6, rel=1e-6)
    assert any(p.startswith("q:") for p in result.problems)


def test_cli_export_and_check(
    paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "traj.csv"
    code, stdout, _ = run_cli(["export", str(paper_plan_path), "--out", str(out), "--rate",
                               "200", "--frame", "palm", "--json"], capsys)  # fmt: skip
    assert code == 0
    summary = json.loads(stdout)
    plan = read_plan(paper_plan_path)
    assert summary["samples"] == export_times(plan, 200.0).size
    header = [line for line in out.read_text().splitlines() if not line.startswith("#")][0]
    assert all(name.endswith("]") and " [" in name for name in header.split(","))
    code, stdout, _ = run_cli(["export", "--check", str(out), str(paper_plan_path)], capsys)
    assert code == 0 and stdout.strip().endswith("MATCH")


@pytest.mark.parametrize(
    "argv",
    [["--rate", "-1"], ["--rate", "0"], ["--out", "{tmp}/missing/t.csv"], ["--out", "{tmp}/t.txt"],
     ["--out", "{tmp}"]],
)  # fmt: skip
def test_cli_bad_input_exits_2(
    paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str]
) -> None:
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "t.csv")]
    before = set(tmp_path.iterdir())
    code, _, err = run_cli(["export", str(paper_plan_path), *argv], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert set(tmp_path.iterdir()) == before


def test_cli_check_bad_files_exit_2(
    paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("t [s]\n0.0\n")
    for traj in (tmp_path / "none.csv", bad):
        code, _, err = run_cli(["export", "--check", str(traj), str(paper_plan_path)], capsys)
        assert code == 2 and len(err.strip().splitlines()) == 1
