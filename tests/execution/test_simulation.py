"""``reorient simulate`` and :mod:`reorient.execution.simulation`: plans executed in MuJoCo's
physics.

Uses the session's real plan of the paper's task (tests/conftest.py); no mocks.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from reorient import so3
from reorient.cli import main
from reorient.errors import ReorientError
from reorient.execution.simulation import (
    ContactParameters,
    PDGains,
    PhysicsRun,
    SimulationResult,
    control_torques,
    plot_orientation_error,
    reference_at,
    simulate_plan,
    step_times,
)
from reorient.plans.plan_file import PlanFile, read_plan

TOLERANCE_DEG = 2.0


@pytest.fixture(scope="module")
def plan_file(paper_plan_path: Path) -> PlanFile:
    return read_plan(paper_plan_path)


@pytest.fixture(scope="module")
def result(plan_file: PlanFile) -> SimulationResult:
    return simulate_plan(plan_file)


def _edited_copy(src: Path, dst: Path, edit) -> Path:  # type: ignore[no-untyped-def]
    data = json.loads(src.read_text())
    edit(data)
    dst.write_text(json.dumps(data))
    return dst


# ------------------------------------------------------------------ the target
def test_found_plan_executes_within_target(result: SimulationResult) -> None:
    assert not result.dropped
    assert result.final_orientation_error_deg <= TOLERANCE_DEG
    assert result.final_position_error_m < 0.005
    assert result.max_penetration_m < 1e-4  # stiff contacts: well under 0.1 mm
    assert result.max_other_contacts == 0


def test_result_dict_has_the_schema(result: SimulationResult, plan_file: PlanFile) -> None:
    d = result.to_dict()
    for key in ("final_orientation_error_deg", "final_position_error_m", "max_slip_speed_m_s",
                "max_penetration_m", "dropped", "contact_lost"):  # fmt: skip
        assert key in d
    k = len(d["t"])
    assert k == pytest.approx((plan_file.t[-1] - plan_file.t[0]) * 200 + 1, abs=1)
    assert np.asarray(d["object_quat"]).shape == (k, 4)
    assert np.asarray(d["object_pos"]).shape == (k, 3)
    assert np.asarray(d["q"]).shape == (k, 9)
    assert len(d["orientation_error_deg"]) == len(d["planned_goal_error_deg"]) == k
    assert d["planned_goal_error_deg"][-1] == pytest.approx(0.0, abs=1e-6)
    json.dumps(d, allow_nan=False)


# ------------------------------------------------------------------ the check can fail
def test_zero_torques_and_gains_drop_the_object(plan_file: PlanFile) -> None:
    r = simulate_plan(plan_file, "ff+pd", torque_scale=0.0, gains=PDGains(kp=0.0, kd=0.0))
    assert r.dropped
    assert not r.within(TOLERANCE_DEG)


def test_goal_edited_after_planning_misses(paper_plan_path: Path, tmp_path: Path) -> None:
    def rotate_goal(data: dict) -> None:  # type: ignore[type-arg]
        R = np.asarray(data["task"]["R_goal"])
        data["task"]["R_goal"] = (R @ so3.exp_map([0.0, 0.0, math.radians(20.0)])).tolist()

    edited = _edited_copy(paper_plan_path, tmp_path / "edited.json", rotate_goal)
    out = tmp_path / "sim.json"
    assert main(["simulate", str(edited), "--out", str(out)]) == 1
    data = json.loads(out.read_text())
    assert data["final_orientation_error_deg"] > TOLERANCE_DEG
    assert data["final_orientation_error_deg"] == pytest.approx(20.0, abs=2.0)
    assert not data["dropped"] and data["reached"] is False


# ------------------------------------------------------------------ CLI
def test_cli_reaches_the_goal(paper_plan_path: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "sim.json"
    assert main(["simulate", str(paper_plan_path), "--out", str(out), "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert json.loads(out.read_text()) == printed
    assert printed["reached"] is True and printed["controller"] == "ff+pd"


def _fail(data: dict) -> None:  # type: ignore[type-arg]
    """Turn a plan into a failed search: no success, an empty trajectory."""
    data["success"] = False
    data["trajectory"] = {k: [] for k in data["trajectory"]}


def test_cli_bad_input_exits_2_and_writes_nothing(
    paper_plan_path: Path,
    tmp_path: Path,
    capsys,  # type: ignore[no-untyped-def]
) -> None:
    truncated = tmp_path / "truncated.json"
    truncated.write_text(paper_plan_path.read_text()[:1000])
    failed = _edited_copy(paper_plan_path, tmp_path / "failed.json", _fail)
    out = tmp_path / "sim.json"
    bad_files = [
        [str(tmp_path / "missing.json"), "--out", str(out)],
        [str(truncated), "--out", str(out)],
        [str(failed), "--out", str(out)],
        [str(paper_plan_path), "--out", str(tmp_path / "no_such_dir" / "sim.json")],
    ]
    for args in bad_files:
        capsys.readouterr()
        assert main(["simulate", *args]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err, err
    for args in ([str(paper_plan_path), "--controller", "bang-bang"],
                 [str(paper_plan_path), "--tolerance-deg", "-1"]):  # fmt: skip
        with pytest.raises(SystemExit) as exc:
            main(["simulate", *args])
        assert exc.value.code == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["failed.json", "truncated.json"]


def test_unsuccessful_plan_raises(paper_plan_path: Path, tmp_path: Path) -> None:
    plan = read_plan(_edited_copy(paper_plan_path, tmp_path / "f.json", _fail))
    with pytest.raises(ReorientError, match="no trajectory"):
        simulate_plan(plan)
    with pytest.raises(ReorientError, match="controller"):
        simulate_plan(read_plan(paper_plan_path), "open-loop")


# ------------------------------------------------------------------ pieces
def test_reference_interpolates_samples_and_its_derivative(plan_file: PlanFile) -> None:
    # At the sample times the interpolant returns the samples (a boundary time belongs to
    # the later segment, whose first sample equals the previous segment's last).
    ref = reference_at(plan_file, plan_file.t)
    np.testing.assert_allclose(ref.q, plan_file.q, atol=1e-12)
    np.testing.assert_allclose(ref.qd, plan_file.qd, atol=1e-12)
    # qd is the derivative of q: central differences inside each sample interval.
    t = plan_file.t[0] + np.linspace(0.013, plan_file.t[-1] - 0.013, 97)
    h = 1e-6
    fd = (reference_at(plan_file, t + h).q - reference_at(plan_file, t - h).q) / (2 * h)
    np.testing.assert_allclose(reference_at(plan_file, t).qd, fd, atol=1e-6)


def test_controller_modes_and_clipping() -> None:
    z, one = np.zeros(3), np.ones(3)
    limit = np.array([2.0, 3.0, 3.0])
    ref_q = np.array([0.1, -0.2, 10.0])
    tau_ff = np.array([0.5, -0.5, 0.25])
    args = (ref_q, z, tau_ff, z, z, 10 * one, one, limit)
    np.testing.assert_allclose(control_torques("ff", *args), tau_ff)
    np.testing.assert_allclose(control_torques("pd", *args), [1.0, -2.0, 3.0])
    np.testing.assert_allclose(control_torques("ff+pd", *args), [1.5, -2.5, 3.0])
    np.testing.assert_allclose(control_torques("ff+pd", *args, torque_scale=0.0), [1, -2, 3])


def test_slip_speed_matches_mujoco_constraint_velocity(plan_file: PlanFile) -> None:
    """Second path: |tangential rows of efc_vel = J_contact qvel| (elliptic cone, condim 3)."""
    run = PhysicsRun(plan_file.model["xml"], ContactParameters())
    run.reset(plan_file.q[0], so3.quat_to_matrix(plan_file.object_quat[0]), plan_file.object_pos[0])
    ref = reference_at(plan_file, run.timestep * np.arange(400))
    kp, kd = PDGains().arrays(9)
    d = run.hand.data
    compared = 0
    for k in range(400):
        run.begin_step()
        snap = run.contacts()
        for c in range(d.ncon):
            adr = int(d.contact[c].efc_address)
            finger = [int(g) for g in run.hand.contact_geom_ids].index(
                int(d.contact[c].geom1) if d.contact[c].geom2 == run.hand.object_geom_id
                else int(d.contact[c].geom2)
            )  # fmt: skip
            efc_slip = float(np.hypot(d.efc_vel[adr + 1], d.efc_vel[adr + 2]))
            assert snap.slip_speed[finger] == pytest.approx(efc_slip, rel=1e-6, abs=1e-9)
            compared += 1
        q, qd = run.joint_state()
        tau = control_torques("ff+pd", ref.q[k], ref.qd[k], ref.torques[k], q, qd, kp, kd,
                              run.hand.torque_limit)  # fmt: skip
        run.end_step(tau)
    assert compared > 1000
    assert mujoco.mjtCone(run.hand.model.opt.cone) == mujoco.mjtCone.mjCONE_ELLIPTIC


def test_plot_orientation_error(
    result: SimulationResult, plan_file: PlanFile, tmp_path: Path, monkeypatch
) -> None:  # type: ignore[no-untyped-def]
    monkeypatch.setenv("MPLBACKEND", "Agg")
    path = plot_orientation_error(result, plan_file, tmp_path / "err.png")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert [p.name for p in tmp_path.iterdir()] == ["err.png"]


def test_contact_positions_are_the_touching_plates(plan_file: PlanFile) -> None:
    """One row per plate: MuJoCo's contact position where ``contacts`` sees a contact (the
    plan's contact point within the contact's depth at the start), NaN elsewhere."""
    run = PhysicsRun(plan_file.model["xml"], ContactParameters(margin=1e-4))
    run.reset(plan_file.q[0], so3.quat_to_matrix(plan_file.object_quat[0]), plan_file.object_pos[0])
    run.begin_step()
    points = run.contact_positions()
    assert points.shape == (run.hand.n_fingers, 3)
    np.testing.assert_array_equal(np.isfinite(points).all(axis=1), run.contacts().in_contact)
    assert run.contacts().in_contact.all()  # the plan starts touching with every plate
    np.testing.assert_allclose(points, plan_file.contact_points[0], atol=1e-4)
    run.hand.set_state(plan_file.q[0], np.eye(3), plan_file.object_pos[0] + [0, 0, 0.2])
    run.begin_step()  # the object lifted out of the hand: no contact
    assert np.isnan(run.contact_positions()).all() and not run.contacts().in_contact.any()


def test_step_times_are_the_recorded_times(plan_file: PlanFile) -> None:
    """The loop's steps: every dt from the plan's start to its end plus the hold time."""
    dt = ContactParameters().timestep
    t = step_times(plan_file, dt, hold_time=0.01)
    assert t[0] == plan_file.t[0] and t[-1] == pytest.approx(plan_file.t[-1] + 0.01)
    np.testing.assert_allclose(np.diff(t), dt, rtol=1e-9)
    held = simulate_plan(plan_file, hold_time=0.01)  # recorded at 200 Hz: every 10th step
    np.testing.assert_array_equal(held.t, t[np.unique(np.r_[0 : t.size : 10, t.size - 1])])
