"""Issue 13: the friction margin, perturbed execution, ``reorient robustness`` and the
closed-loop controller. Real plans of the paper's task (seed 2, with and without margin), real
MuJoCo runs; no mocks.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import run_cli
from reorient import so3
from reorient.connect.contact_forces import friction_margins
from reorient.connect.local_planner import ConnectSettings
from reorient.errors import ReorientError
from reorient.execution.simulation import ContactParameters, Perturbation, PhysicsRun, simulate_plan
from reorient.plans.plan_file import PlanFile, plan_to_dict, read_plan, write_plan
from reorient.plans.validation import validate_plan_file
from reorient.search.subgoal_planner import Plan, PlannerParameters, Task, generate_subgoal
from reorient.studies.robustness import (
    PerturbationBounds,
    draw_perturbation,
    make_trials,
    run_robustness,
    summarize,
)

MARGIN = 0.4
SEED = 2


@pytest.fixture(scope="module")
def margin_plan(paper_task: Task) -> Plan:
    """The paper's task planned with friction margin 0.4 (seed 2)."""
    task = Task(paper_task.hand, paper_task.start, paper_task.R_base_goal,
                paper_task.p_base_goal,
                PlannerParameters(connect=ConnectSettings(friction_margin=MARGIN)))  # fmt: skip
    plan = generate_subgoal(task, np.random.default_rng(SEED), seed=SEED)
    assert plan.success, plan.stats
    return plan


@pytest.fixture(scope="module")
def margin_plan_path(margin_plan: Plan, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("margin") / "plan_margin.json"
    write_plan(path, margin_plan)
    return path


# ------------------------------------------------------------------------- the margin


def test_margin_holds_at_every_sample_and_is_recorded(
    margin_plan: Plan, margin_plan_path: Path
) -> None:
    hand = margin_plan.task.hand
    mu = hand.friction
    weight = hand.object_mass * float(np.linalg.norm(hand.gravity))
    f_min = ConnectSettings(friction_margin=MARGIN).normal_force_bound(weight)
    for segment in margin_plan.segments:
        forces = segment.samples.forces_contact
        assert forces is not None
        # every planned force: |f_t| <= (1 - s) mu f_n (the QP's verification tolerance) ...
        f_t = np.hypot(forces[..., 0], forces[..., 1])
        assert np.all(f_t <= (1.0 - MARGIN) * mu * -forces[..., 2] + 1e-8)
        # ... and f_n >= f_min
        assert np.all(-forces[..., 2] >= f_min - 1e-8)
    data = json.loads(margin_plan_path.read_text())
    assert data["task"]["friction_margin"] == MARGIN
    assert data["task"]["min_normal_force_N"] == pytest.approx(f_min)
    # The smallest margin is the reserve: the least-norm forces sit on the reduced cone.
    assert data["stats"]["min_friction_margin"] == pytest.approx(MARGIN, abs=1e-9)
    plan_file = read_plan(margin_plan_path)
    checks = {c.name: c for c in validate_plan_file(plan_file)}
    assert all(c.passed for c in checks.values()), [c for c in checks.values() if not c.passed]
    assert any("0.6 mu" in name for name in checks)


def test_validate_fails_a_plan_that_claims_a_margin_it_lacks(
    paper_plan: Plan, tmp_path: Path
) -> None:
    """The margin-0 plan's forces are on the cone: claiming margin 0.4 must fail validate."""
    data = plan_to_dict(paper_plan)
    assert data["task"]["friction_margin"] == 0.0
    assert data["stats"]["min_friction_margin"] == pytest.approx(0.0, abs=1e-9)
    data["task"]["friction_margin"] = MARGIN
    path = tmp_path / "claims.json"
    path.write_text(json.dumps(data))
    failed = [c for c in validate_plan_file(read_plan(path)) if not c.passed]
    assert [c.name.split(" |")[0] for c in failed] == ["friction cone"]
    # |f_t| - 0.6 mu f_n at a force on the full cone is 0.4 |f_t| / 1: well above 1e-8 N.
    assert failed[0].worst > 0.1


def test_friction_margins_of_forces() -> None:
    mu = 0.8
    forces = np.array([[0.0, 0.0, -2.0], [0.8, 0.0, -1.0], [0.3, 0.4, -1.25], [0.1, 0.0, 0.0]])
    np.testing.assert_allclose(friction_margins(forces, mu)[:3], [1.0, 0.0, 0.5], atol=1e-15)
    assert friction_margins(forces, mu)[3] == -np.inf


@pytest.mark.parametrize("margin", [-0.1, 1.0, math.nan])
def test_bad_margin_is_rejected(margin: float) -> None:
    with pytest.raises(ReorientError, match="friction margin"):
        ConnectSettings(friction_margin=margin)


def test_plan_cli_bad_margin_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run_cli(["plan", "--friction-margin", "1.5", "--out",
                            str(tmp_path / "p.json")], capsys)  # fmt: skip
    assert code == 2 and "friction-margin" in err
    assert not (tmp_path / "p.json").exists()


def test_margin_plan_survives_the_friction_that_makes_the_plain_plan_slip(
    paper_plan_path: Path, margin_plan_path: Path
) -> None:
    """25 % less friction: the margin-0 plan's forces (on the cone) must slide, the margin-0.4
    plan's need 0.6 / 0.75 = 0.8 of the cone and stick. Slip measured in MuJoCo."""
    less = Perturbation(friction_scale=0.75)
    plain = simulate_plan(read_plan(paper_plan_path), perturbation=less)
    margin = simulate_plan(read_plan(margin_plan_path), perturbation=less)
    nominal = simulate_plan(read_plan(margin_plan_path))
    print(f"\nslip: plain {plain.max_slip_speed_m_s * 1e3:.1f} mm/s, margin "
          f"{margin.max_slip_speed_m_s * 1e3:.1f} mm/s (nominal "
          f"{nominal.max_slip_speed_m_s * 1e3:.1f}); error {plain.final_orientation_error_deg:.3f}"
          f" vs {margin.final_orientation_error_deg:.3f} deg")  # fmt: skip
    assert plain.max_friction_use > 0.999  # saturated: sliding
    assert margin.planned_max_friction_use < 0.81  # 0.6 mu of the model, 0.75 mu simulated
    assert margin.max_friction_use < 1.0  # the simulated forces never reach the cone
    # The margin plan slips no more than it does at the nominal friction (the creep of
    # MuJoCo's soft contacts), the plain plan much more.
    assert margin.max_slip_speed_m_s <= 1.05 * nominal.max_slip_speed_m_s
    assert plain.max_slip_speed_m_s > 5.0 * margin.max_slip_speed_m_s
    assert plain.final_orientation_error_deg > 10.0 * margin.final_orientation_error_deg


# ------------------------------------------------------------------------ perturbations


def test_physics_run_applies_the_model_errors(paper_plan_path: Path) -> None:
    plan = read_plan(paper_plan_path)
    nominal = PhysicsRun(plan.model["xml"], ContactParameters())
    p = Perturbation(mass_scale=1.2, friction_scale=0.75, radius_offset=0.001,
                     com_offset=(0.001, -0.002, 0.003))  # fmt: skip
    run = PhysicsRun(plan.model["xml"], ContactParameters(), p)
    m0, m1 = nominal.hand.model, run.hand.model
    b, g = run.hand.object_body_id, run.hand.object_geom_id
    assert m1.body_mass[b] == pytest.approx(1.2 * m0.body_mass[b])
    np.testing.assert_allclose(m1.body_inertia[b], 1.2 * m0.body_inertia[b])
    np.testing.assert_allclose(m1.body_ipos[b] - m0.body_ipos[b], p.com_offset)
    assert run.object_radius == pytest.approx(nominal.object_radius + 0.001)
    for geom in [*run.hand.contact_geom_ids.tolist(), g]:
        assert m1.geom_friction[geom, 0] == pytest.approx(0.75 * m0.geom_friction[geom, 0])
    # The start: object moved by 1 mm, fingers closed onto the larger sphere to tangency.
    R0 = so3.quat_to_matrix(plan.object_quat[0])
    start = plan.object_pos[0] + np.array([0.0, 0.0007, -0.0007])
    q = run.close_grasp(plan.q[0], R0, start)
    gaps = [run.hand.contact_object_distance(i) for i in range(run.hand.n_fingers)]
    np.testing.assert_allclose(gaps, 0.0, atol=1e-9)
    assert 1e-4 < float(np.abs(q - plan.q[0]).max()) < 0.2


@pytest.mark.parametrize(
    "kwargs", [{"mass_scale": 0.0}, {"friction_scale": -0.1}, {"joint_noise": -1e-3},
               {"delay": math.nan}],  # fmt: skip
)
def test_bad_perturbation_is_rejected(kwargs: dict[str, float]) -> None:
    with pytest.raises(ReorientError):
        Perturbation(**kwargs)  # type: ignore[arg-type]


BOUNDS = PerturbationBounds(
    mass=(-0.2, 0.2), friction=(-0.25, 0.0), size=(-0.001, 0.001), com=0.005,
    joint_noise=0.002, delay=0.005, start_error=0.002,
)  # fmt: skip


def test_draws_stay_within_bounds_and_are_deterministic() -> None:
    first = draw_perturbation(np.random.default_rng(7), BOUNDS)
    rng = np.random.default_rng(7)
    draws = [draw_perturbation(rng, BOUNDS) for _ in range(500)]
    assert draws[0] == first
    rng2 = np.random.default_rng(7)
    assert draws == [draw_perturbation(rng2, BOUNDS) for _ in range(500)]
    mass = np.array([d.mass_scale for d in draws]) - 1.0
    friction = np.array([d.friction_scale for d in draws]) - 1.0
    radius = np.array([d.radius_offset for d in draws])
    com = np.linalg.norm([d.com_offset for d in draws], axis=1)
    start = np.linalg.norm([d.start_offset for d in draws], axis=1)
    delay = np.array([d.delay for d in draws])
    for values, low, high in ((mass, -0.2, 0.2), (friction, -0.25, 0.0),
                              (radius, -0.001, 0.001), (delay, 0.0, 0.005)):  # fmt: skip
        assert values.min() >= low and values.max() <= high
        # uniform draws fill their interval: no 5 % end of it stays empty in 500 draws but
        # with probability 2 (0.95)^500 < 1e-10.
        width = high - low
        assert values.min() < low + 0.05 * width and values.max() > high - 0.05 * width
    for radii, bound in ((com, 0.005), (start, 0.002)):  # uniform in a ball: P(r < x) = x^3
        assert radii.max() <= bound and radii.max() > 0.95 * bound  # miss: 0.857^500
    assert all(d.joint_noise == 0.002 for d in draws)
    assert len({d.noise_seed for d in draws}) == 500


def test_robustness_runs_are_deterministic_whatever_the_jobs(
    margin_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "rob.json"
    code, stdout, err = run_cli(
        ["robustness", str(margin_plan_path), "--trials", "2", "--seed", "5", "--jobs", "2",
         "--mass", "0.2", "--friction", "-0.25", "0", "--size", "0.001", "--joint-noise",
         "0.002", "--start-error", "0.001", "--json", str(out), "--report",
         str(tmp_path / "rep")], capsys,
    )  # fmt: skip
    assert code == 0, err
    assert "within 0.1 rad" in stdout and "friction     [-25.0 %, +0.0 %]" in stdout
    data = json.loads(out.read_text())
    assert data["bounds"]["friction"] == [-0.25, 0.0] and len(data["runs"]) == 2
    png = tmp_path / "rep" / "robustness.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bounds = PerturbationBounds(mass=(-0.2, 0.2), friction=(-0.25, 0.0), size=(-0.001, 0.001),
                                joint_noise=0.002, start_error=0.001)  # fmt: skip
    again = run_robustness(make_trials([str(margin_plan_path)], bounds, 2, 5), jobs=1)
    for a, b in zip(data["runs"], again, strict=True):
        a.pop("wall_time_s")
        b.pop("wall_time_s")
        assert a == b  # same perturbations, same outcome, bit for bit
    for run in data["runs"]:
        p = run["perturbation"]
        assert -0.2 <= p["mass_scale"] - 1 <= 0.2 and -0.25 <= p["friction_scale"] - 1 <= 0
        assert abs(p["radius_offset_m"]) <= 0.001
        assert np.linalg.norm(p["start_offset_m"]) <= 0.001
    summary = summarize(again)
    assert summary["runs"] == 2 and summary["success_rate_0.1rad"] == 1.0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--mass", "-0.1"], "--mass"),
        (["--friction", "nan"], "--friction"),
        (["--friction", "-1.2", "0"], "friction <= 0"),
        (["--mass", "-1", "0"], "mass <= 0"),
        (["--joint-noise", "-0.001"], "--joint-noise"),
        (["--delay", "inf"], "--delay"),
        (["--size", "-0.2", "0"], "radius <= 0"),
        (["--friction", "0.1", "-0.1"], "low <= high"),
    ],
)
def test_bad_bounds_exit_2_with_one_line(
    paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    argv: list[str], message: str,
) -> None:  # fmt: skip
    out = tmp_path / "r.json"
    code, stdout, err = run_cli(["robustness", str(paper_plan_path), *argv, "--json", str(out)],
                                capsys)  # fmt: skip
    assert code == 2, (stdout, err)
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


# ------------------------------------------------------------------ the closed loop


def test_closed_loop_reduces_the_final_error(margin_plan_path: Path) -> None:
    """A heavier, larger object with less friction, started 1 mm off, noisy joint sensors:
    the object-pose correction ends closer to R_goal than ff+pd."""
    plan: PlanFile = read_plan(margin_plan_path)
    p = Perturbation(mass_scale=1.2, friction_scale=0.75, radius_offset=0.001,
                     joint_noise=0.002, start_offset=(0.001, 0.0, 0.0), noise_seed=1)  # fmt: skip
    open_loop = simulate_plan(plan, "ff+pd", perturbation=p)
    closed = simulate_plan(plan, "ff+pd+object", perturbation=p)
    print(f"\nfinal error: ff+pd {open_loop.final_orientation_error_deg:.3f} deg, "
          f"ff+pd+object {closed.final_orientation_error_deg:.3f} deg")
    assert not closed.dropped and not open_loop.dropped
    assert closed.final_orientation_error_deg < 0.5 * open_loop.final_orientation_error_deg
    assert closed.to_dict()["perturbation"]["mass_scale"] == 1.2
