"""The compiled kinematic pass (kinematic_kernel) against its Python second paths.

* ``object_pose``: eq. (13) with the cubic time scaling, against ObjectTrajectory.
* ``evaluate``: eqs. (3)-(6) with MuJoCo called natively, against ContactSystem.rates
  (the bindings' set_state / mj_jacBody and the same rates kernel).
* ``run_kinematic_pass`` through ``connect``: re-charting of the sphere (status RECHART,
  handled in Python) must not change the physics; step refinement puts samples on the
  dyadic grid dT / steps / 2^k.
* ``solve_rolling_sequence`` (the batched all-rolling force QP of the dynamic pass)
  against build_contact_force_problem + solve_contact_forces per sample.
"""

from __future__ import annotations

import math
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from reorient import so3
from reorient.connect import contact_forces as cf
from reorient.connect import kinematic_kernel as kk
from reorient.connect.clearance import DISTANCE_ACCURACY
from reorient.connect.dynamics import required_wrench
from reorient.connect.local_planner import ConnectResult, ConnectSettings, FailureReason, connect
from reorient.connect.trajectory import ObjectTrajectory
from reorient.model.configuration import Configuration, plate_contact_pairs
from reorient.model.contact_kinematics import ContactMode, ContactPair, ContactSystem
from reorient.model.geom_bounds import motion_levers, swept_spheres
from reorient.model.hand_model import HandModel
from reorient.model.surfaces import Sphere
from reorient.search.subgoal_planner import Plan

FloatArray = NDArray[np.float64]

ROLL, SLIDE = ContactMode.ROLLING, ContactMode.SLIDING


def random_rotation(rng: np.random.Generator) -> FloatArray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return so3.exp_map(axis * rng.uniform(0.0, math.pi))


# ----------------------------------------------------------------------- object pose


def trajectories(rng: np.random.Generator) -> list[ObjectTrajectory]:
    """Segments with a generic angle, no rotation at all, angles near 0 and near / at pi
    (where the axis-angle of R_A^T R_B is delicate), each with a random translation."""
    out = []
    for angle in (None, 0.0, 1e-12, 1e-7, math.pi - 1e-7, math.pi):
        R_A = random_rotation(rng)
        if angle is None:
            R_B = random_rotation(rng)
        else:
            axis = rng.normal(size=3)
            R_B = R_A @ so3.exp_map(axis / np.linalg.norm(axis) * angle)
        out.append(
            ObjectTrajectory.between(
                R_A, rng.normal(0.0, 0.1, 3), R_B, rng.normal(0.0, 0.1, 3), rng.uniform(0.2, 2.0)
            )
        )
    return out


def test_object_pose_equals_the_trajectory_bit_for_bit() -> None:
    """The kernel evaluates ObjectTrajectory.pose / .twist from packed() with the same
    arithmetic in the same order (no fast-math), so R, x and V_O are identical, at t = 0,
    dT, inside, and outside [0, dT] (clipped to rest at the end poses)."""
    rng = np.random.default_rng(201)
    R, x, V = np.empty((3, 3)), np.empty(3), np.empty(6)
    for traj in trajectories(rng):
        packed = traj.packed()
        dT = traj.duration
        times = [0.0, dT, 0.5 * dT, -0.3 * dT, -1e-300, 1.7 * dT, dT * (1 + 1e-15)]
        times += list(rng.uniform(0.0, dT, 20))
        for t in times:
            kk.object_pose(packed, t, R, x, V)
            R_ref, x_ref = traj.pose(t)
            np.testing.assert_array_equal(R, R_ref)
            np.testing.assert_array_equal(x, x_ref)
            np.testing.assert_array_equal(V, traj.twist(t))
        # and they are the trajectory's ends and rest there
        kk.object_pose(packed, 0.0, R, x, V)
        np.testing.assert_array_equal(R, traj.R_base_start)
        np.testing.assert_array_equal(V, 0.0)
        kk.object_pose(packed, 2.0 * dT, R, x, V)
        np.testing.assert_allclose(R, traj.R_base_end, rtol=0, atol=1e-14)
        np.testing.assert_allclose(x, traj.p_base_end, rtol=0, atol=1e-16)  # x_A + (x_B - x_A)
        np.testing.assert_array_equal(V, 0.0)


def test_object_acceleration_equals_the_trajectory_bit_for_bit() -> None:
    """The compiled twin of ObjectTrajectory.acceleration (the reference) that the dynamic
    pass uses for eq. (11): the same numbers, at the ends, inside and outside [0, dT]."""
    rng = np.random.default_rng(202)
    Vdot = np.empty(6)
    for traj in trajectories(rng):
        dT = traj.duration
        for t in [0.0, dT, 0.5 * dT, -0.3 * dT, 1.7 * dT, *rng.uniform(0.0, dT, 20)]:
            kk.object_acceleration(traj.packed(), t, Vdot)
            np.testing.assert_array_equal(Vdot, traj.acceleration(t))


# -------------------------------------------------------------------------- evaluate


#: (out, J_A, jacp, residual, cond(J_A), R, x, V_O) of one kernel evaluation.
Evaluation = tuple[
    FloatArray, FloatArray, FloatArray, float, float, FloatArray, FloatArray, FloatArray
]


def kernel_evaluate(
    hand: HandModel, system: ContactSystem, traj: ObjectTrajectory, t: float, q: FloatArray,
    eta: FloatArray, want_condition: bool,
) -> Evaluation:  # fmt: skip
    """kinematic_kernel.evaluate at (t, q, eta): (out, J, jacp, residual, cond, R, x, V)."""
    nat = hand.native()
    n, nq, nv = len(system.contacts), hand.n_joints, hand.model.nv
    out = np.full(nq + 29 * n, np.nan)
    J = np.full((system.n_rows, nq), np.nan)
    jacp = np.full((n, 3, nq), np.nan)
    jp, jr = np.zeros((n, 3, nv)), np.zeros((n, 3, nv))
    R, x, V = np.empty((3, 3)), np.empty(3), np.empty(6)
    y = np.concatenate((q, eta.ravel()))
    residual, cond = kk.evaluate(
        nat.model, nat.data, nat.qpos, nat.hand_qpos, nat.object_qpos, nat.quat,
        nat.geom_xmat, nat.geom_xpos, nat.xpos, nat.hand_dofs, jp, jr, system.kinds,
        system.static, system.finger_geoms, system.finger_bodies, traj.packed(), t, y, out, J,
        jacp, R, x, V, want_condition,
    )  # fmt: skip
    return out, J, jacp, float(residual), float(cond), R, x, V


@pytest.mark.parametrize(
    ("modes", "order"),
    [((ROLL,) * 3, (0, 1, 2)), ((SLIDE, ROLL, ROLL), (0, 1, 2)), ((ROLL, SLIDE, ROLL), (2, 0, 1))],
    ids=["rolling", "one-sliding", "one-sliding-permuted"],
)
def test_evaluate_equals_contact_system_rates(
    hand: HandModel, c_init: Configuration, modes: tuple[ContactMode, ...],
    order: tuple[int, ...],
) -> None:  # fmt: skip
    """At random (t, theta, eta) near C_init on a rolling-and-translating segment: theta_dot,
    eta_dot, contact points and frames, gaps, slip, residual, cond(J_A), J_A and the plate
    Jacobians. Same kinematics bit for bit (test_mujoco_native), then the same rates kernel
    on the same numbers: equal to round-off (1e-15 of O(1) values; LAPACK's solve may take
    a different path for different buffer alignment). Contacts may be listed in any
    finger order (``order``): the kernel's Jacobians are per contact, rates' per finger."""
    pairs = plate_contact_pairs(hand, modes)
    contacts = tuple(pairs[i] for i in order)
    eta0 = c_init.eta[list(order)]
    system = ContactSystem(hand, contacts)
    R_B = Rotation.from_rotvec([0.2, -0.3, 0.25]).as_matrix()
    traj = ObjectTrajectory.between(
        c_init.R_base_object, c_init.p_base_object, R_B, c_init.p_base_object + [0.01, 0, 0], 1.0
    )
    rng = np.random.default_rng(202)
    for t in [0.0, 1.0] + list(rng.uniform(0.0, 1.0, 10)):
        q = c_init.q + rng.normal(0.0, 0.05, 9)
        eta = eta0 + rng.normal(0.0, 0.02, (3, 5))
        want = bool(rng.integers(2))
        out, J, jacp, residual, cond, R, x, V = kernel_evaluate(hand, system, traj, t, q, eta, want)
        R_ref, x_ref = traj.pose(t)
        V_ref = traj.twist(t)
        np.testing.assert_array_equal(R, R_ref)
        np.testing.assert_array_equal(x, x_ref)
        np.testing.assert_array_equal(V, V_ref)
        ref = system.rates(hand, R_ref, x_ref, V_ref, q, eta, want_condition=want)
        scale = max(1.0, float(np.abs(ref.qd).max()))
        np.testing.assert_allclose(out[:9], ref.qd, rtol=0, atol=1e-14 * scale)
        np.testing.assert_allclose(
            out[9 : 9 + 15].reshape(3, 5), ref.eta_dot, rtol=0, atol=1e-13 * scale
        )
        np.testing.assert_allclose(out[: 9 + 15], ref.ydot, rtol=0, atol=1e-13 * scale)
        geo = out[9 + 15 :].reshape(3, 24)
        np.testing.assert_allclose(geo[:, 0:3], ref.points, rtol=0, atol=1e-15)
        np.testing.assert_allclose(geo[:, 3:12].reshape(3, 3, 3), ref.R_base_Oi, atol=1e-15)
        np.testing.assert_allclose(geo[:, 12:21].reshape(3, 3, 3), ref.R_base_Fi, atol=1e-15)
        np.testing.assert_allclose(geo[:, 21], ref.gaps, rtol=0, atol=1e-16)
        np.testing.assert_allclose(geo[:, 22:24], ref.slip, rtol=0, atol=1e-14 * scale)
        np.testing.assert_allclose(J, ref.J_A, rtol=0, atol=1e-15)
        np.testing.assert_allclose(jacp, ref.jacp, rtol=0, atol=1e-15)
        assert residual == pytest.approx(ref.residual, abs=1e-15)
        if want:
            assert cond == pytest.approx(ref.condition, rel=1e-12)
            assert cond == pytest.approx(float(np.linalg.cond(ref.J_A)), rel=1e-9)
        else:
            assert cond == ref.condition == 0.0
        # not a vacuous comparison: off contact, and moving except at rest at t = 0, dT
        assert np.abs(ref.gaps).max() > 1e-4
        if 0.0 < t < 1.0:
            assert np.abs(ref.qd).max() > 0.01
            if SLIDE in modes:
                assert np.abs(ref.slip).max() > 1e-3


# -------------------------------------------------------------------------- re-chart


def with_chart_limit(contacts: tuple[ContactPair, ...], limit: float) -> tuple[ContactPair, ...]:
    """The same pairs with the object sphere's chart used only up to latitude ``limit``."""
    out = []
    for pair in contacts:
        assert isinstance(pair.object_surface, Sphere)
        out.append(replace(pair, object_surface=replace(pair.object_surface, max_latitude=limit)))
    return tuple(out)


def object_point(pair: ContactPair, eta: FloatArray, R: FloatArray, x: FloatArray) -> FloatArray:
    """The contact point on the object from xi_O in the pair's own chart (base frame)."""
    local = pair.R_object_surface @ pair.object_surface.point(eta[0:2]) + pair.p_object_surface
    return x + R @ local


CHART_LIMIT = 0.02  # rad; the contacts roll ~0.27 rad over the segment


@pytest.fixture(scope="module")
def chart_runs(
    hand: HandModel, c_init: Configuration, paper_plan: Plan
) -> tuple[ConnectResult, ConnectResult, ConnectResult, int]:
    """The first segment of the paper's plan from C_init, in the default charts and with
    a chart limit of 0.02 rad (RECHART returns counted), and the default run at 20 steps
    (for the RK4 error estimate)."""
    seg = paper_plan.segments[0]
    R_B, x_B = seg.end.R_base_object, seg.end.p_base_object
    reference = connect(hand, c_init, R_B, x_B)
    doubled = connect(hand, c_init, R_B, x_B, ConnectSettings(steps=20))
    statuses: list[int] = []
    kernel = kk.run_kinematic_pass

    def counting(*args: object) -> int:
        status = int(kernel(*args))
        statuses.append(status)
        return status

    start = replace(c_init, contacts=with_chart_limit(c_init.contacts, CHART_LIMIT))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(kk, "run_kinematic_pass", counting)
        limited = connect(hand, start, R_B, x_B)
    return reference, limited, doubled, statuses.count(kk.RECHART)


def test_chart_changes_happen_where_the_chart_runs_out(
    chart_runs: tuple[ConnectResult, ConnectResult, ConnectResult, int],
) -> None:
    """The kernel returns RECHART once per step end at which some contact's latitude left
    +-0.02 rad; samples.contacts records the new chart from that sample on, the new chart
    puts the contact on its equator, and no sample uses a chart beyond its limit."""
    reference, limited, _, n_recharts = chart_runs
    assert reference.success and limited.success, (reference.failure, limited.failure)
    s = limited.samples
    assert len(s.contacts) == len(s.t)
    switches = [
        k for k in range(1, len(s.t))
        if any(a.object_surface is not b.object_surface
               for a, b in zip(s.contacts[k - 1], s.contacts[k], strict=True))
    ]  # fmt: skip
    assert n_recharts == len(switches) >= 5, (n_recharts, switches)
    per_contact = [
        sum(s.contacts[k - 1][i].object_surface is not s.contacts[k][i].object_surface
            for k in range(1, len(s.t)))
        for i in range(3)
    ]  # fmt: skip
    assert sum(per_contact) >= 8 and min(per_contact) >= 1, per_contact
    assert reference.samples.contacts[0] is reference.samples.contacts[-1]  # none there
    # a chart change re-enters the kernel at the accepted step end: no step is redone
    assert limited.integration_steps == reference.integration_steps == 10
    for k in range(len(s.t)):
        for i, pair in enumerate(s.contacts[k]):
            assert pair.object_surface.chart_limit() == CHART_LIMIT
            assert abs(s.eta[k, i, 1]) <= CHART_LIMIT
    for k in switches:
        for i in range(3):
            old, new = s.contacts[k - 1][i], s.contacts[k][i]
            if old.object_surface is new.object_surface:
                continue
            # re-charted at this sample: the (corrected) contact is on the new equator
            # at longitude 0, up to the drift correction (< 1e-6 rad), and the point is
            # beyond the old chart's limit
            assert np.abs(s.eta[k, i, 0:2]).max() < 1e-6
            p = object_point(new, s.eta[k, i], s.R_base_object[k], s.p_base_object[k])
            local = s.R_base_object[k].T @ (p - s.p_base_object[k])
            assert abs(old.object_surface.project(local)[1]) > CHART_LIMIT - 1e-6


def test_chart_changes_do_not_change_the_physics(
    hand: HandModel, chart_runs: tuple[ConnectResult, ConnectResult, ConnectResult, int]
) -> None:
    """The same segment under the default charts and under charts changed 14 times
    (at 8 step ends).

    * Up to the first change both runs are the same computation: identical.
    * Then eta is integrated in other coordinates, so the RK4 truncation error differs:
      q, contact points and theta_dot agree to twice the global RK4 error of the
      reference (its step-doubling estimate |y_10 - y_20|, ~1.5e-6 rad, ~1e-7 m), and
      theta_ddot (differences of theta_dot along the flow, which move with q: |d qdd/dq|
      ~ 10 s^-2 times |dq| ~ 1e-7 rad, plus round-off eps |qd| / 1e-6 s) to 1e-5 rad/s^2.
    * The contact forces are the least-norm forces in a 16-facet pyramid whose vertex lies
      on {Oi}'s x axis, and {Oi}'s x axis is the chart's: where a facet is active (these
      forces use nearly all the friction) two charts give forces that differ by up to the
      pyramid's friction loss (~2 %, 0.09 N here). The problem itself must be the same:
      the reference's points, centre and wrench with this run's contact frames give this
      run's forces, to the inputs' difference (normals ~1e-7, points ~1e-8 m) times
      |f| ~ 4 N times the QP's sensitivity (a few): 1e-6 N.
    * Torques (eq. (12)): the reference's tau plus sum J_p,i^T (f_i - f_i^ref) at the
      reference's state, to |dJ| |f| + |M| |d qdd| ~ 0.3 m * 1e-7 * 4 N + 1e-2 * 1e-6:
      1e-6 N m.
    """
    reference, limited, doubled, _ = chart_runs
    r, s = reference.samples, limited.samples
    np.testing.assert_array_equal(s.t, r.t)  # no step was refined in either
    first = next(k for k in range(len(s.t)) if s.contacts[k] is not s.contacts[0])
    assert first >= 1
    for name in ("q", "qd", "qdd", "contact_points", "forces_base", "torques"):
        np.testing.assert_array_equal(getattr(s, name)[:first], getattr(r, name)[:first])
    q_err = float(np.abs(r.q - doubled.samples.q[::2]).max())
    p_err = float(np.abs(r.contact_points - doubled.samples.contact_points[::2]).max())
    assert 0.0 < q_err < 1e-5 and 0.0 < p_err < 1e-6  # RK4 at 10 steps, this segment
    np.testing.assert_allclose(s.q, r.q, rtol=0, atol=2.0 * q_err)
    np.testing.assert_allclose(s.contact_points, r.contact_points, rtol=0, atol=2.0 * p_err)
    np.testing.assert_allclose(s.qd, r.qd, rtol=0, atol=2.0 * q_err)  # ~ q_err / dT
    np.testing.assert_allclose(s.qdd, r.qdd, rtol=0, atol=1e-5)
    # The object's normals at the contacts are chart-independent; the tangents are not.
    np.testing.assert_allclose(
        s.contact_frames[..., 2], r.contact_frames[..., 2], rtol=0, atol=2.0 * p_err / 0.1
    )
    assert s.forces_base is not None and r.forces_base is not None
    assert s.torques is not None and r.torques is not None
    assert np.abs(s.forces_base - r.forces_base).max() > 1e-4  # the pyramid did turn
    for k in range(len(s.t)):
        wrench = required_wrench(hand, r.R_base_object[k], r.V_object[k], r.Vdot_object[k])
        problem = cf.build_contact_force_problem(
            r.contact_points[k], s.contact_frames[k], r.p_base_object[k], wrench, [ROLL] * 3,
            hand.friction,
        )  # fmt: skip
        sol = cf.solve_contact_forces(problem)
        assert sol.feasible, sol.message
        np.testing.assert_allclose(s.forces_base[k], sol.forces_in_base, rtol=0, atol=1e-6)
        # eq. (12) at the reference's state with this run's forces
        hand.set_state(r.q[k], r.R_base_object[k], r.p_base_object[k])
        tau = r.torques[k].copy()
        for i in range(3):
            jacp, _ = hand.point_jacobian(i, r.contact_points[k, i])
            tau += jacp.T @ (s.forces_base[k, i] - r.forces_base[k, i])
        np.testing.assert_allclose(s.torques[k], tau, rtol=0, atol=1e-6)


def test_chart_changes_without_drift_correction(
    hand: HandModel, c_init: Configuration, paper_plan: Plan
) -> None:
    """The drift correction re-projects eta onto the geometric contact after every step
    (including the one at a chart change), which would hide a wrong re-expression of the
    contact in the new chart. Without it, eta is carried across each chart change by
    rechart_if_needed alone: q, the contact points and the plate coordinates xi_F still
    agree with the default charts to twice the reference's RK4 error (step doubling), and
    the point computed from each sample's eta in its chart is the recorded one."""
    seg = paper_plan.segments[0]
    R_B, x_B = seg.end.R_base_object, seg.end.p_base_object
    plain = ConnectSettings(correct_drift=False, dynamics=False)
    reference = connect(hand, c_init, R_B, x_B, plain)
    doubled = connect(hand, c_init, R_B, x_B, replace(plain, steps=20))
    start = replace(c_init, contacts=with_chart_limit(c_init.contacts, CHART_LIMIT))
    limited = connect(hand, start, R_B, x_B, plain)
    assert reference.success and limited.success, (reference.failure, limited.failure)
    r, s = reference.samples, limited.samples
    assert s.contacts[-1][2] is not s.contacts[0][2]  # re-charted
    q_err = float(np.abs(r.q - doubled.samples.q[::2]).max())
    p_err = float(np.abs(r.contact_points - doubled.samples.contact_points[::2]).max())
    assert 0.0 < q_err < 1e-5 and 0.0 < p_err < 1e-6
    np.testing.assert_allclose(s.q, r.q, rtol=0, atol=2.0 * q_err)
    np.testing.assert_allclose(s.contact_points, r.contact_points, rtol=0, atol=2.0 * p_err)
    np.testing.assert_allclose(s.eta[:, :, 2:4], r.eta[:, :, 2:4], rtol=0, atol=2.0 * p_err)
    for k in range(len(s.t)):
        for i, pair in enumerate(s.contacts[k]):
            p = object_point(pair, s.eta[k, i], s.R_base_object[k], s.p_base_object[k])
            np.testing.assert_allclose(p, s.contact_points[k, i], rtol=0, atol=1e-15)


def test_each_sample_is_recorded_in_its_own_chart(
    hand: HandModel, chart_runs: tuple[ConnectResult, ConnectResult, ConnectResult, int]
) -> None:
    """eta of sample k means something only in samples.contacts[k]: evaluated in that
    chart it gives the recorded contact point (the dynamic pass re-evaluates the points at
    the recorded eta with the chart of each sample: the same formula, round-off 1e-16 m),
    on the plate's point from xi_F (to the corrected gap: the correction closes the
    ~1e-7 m gaps to second order, < 1e-9 m), and in the chart of the
    previous sample it would not (where the chart changed)."""
    _, limited, _, _ = chart_runs
    s = limited.samples
    for k in range(len(s.t)):
        R, x = s.R_base_object[k], s.p_base_object[k]
        hand.set_state(s.q[k], R, x)
        for i, pair in enumerate(s.contacts[k]):
            p = object_point(pair, s.eta[k, i], R, x)
            np.testing.assert_allclose(p, s.contact_points[k, i], rtol=0, atol=1e-15)
            R_plate, p_plate = hand.contact_geom_pose(pair.finger)
            local = pair.R_plate_surface @ pair.finger_surface.point(s.eta[k, i, 2:4])
            local = local + pair.p_plate_surface
            np.testing.assert_allclose(p, p_plate + R_plate @ local, rtol=0, atol=1e-9)
            if k and s.contacts[k - 1][i] is not pair:
                wrong = object_point(s.contacts[k - 1][i], s.eta[k, i], R, x)
                assert np.linalg.norm(wrong - p) > 1e-3


# ------------------------------------------------------------------------ refinement


def test_refined_samples_lie_on_the_dyadic_grid(hand: HandModel, c_init: Configuration) -> None:
    """A 20 deg roll with a 1 cm translation in 0.05 s: theta_dot changes by up to 7.4 rad/s
    per step of dT / 10, so steps are halved (max_qd_change 0.5 rad/s). Unrefined, the
    samples are k dT / 10 exactly; refined, every sample time is a multiple of
    dT / 10 / 2^4, every coarse time is still a sample, and every step not at the finest
    level meets the refinement criterion."""
    R_B = Rotation.from_rotvec([0.0, math.radians(20.0), 0.0]).as_matrix()
    x_B = c_init.p_base_object + [0.01, 0.005, -0.005]
    dT, steps = 0.05, 10
    # strict_steps off: some finest steps still change theta_dot by more than 0.5 rad/s
    # (with it on, this segment fails by name, test_connect.py)
    base = ConnectSettings(segment_time=dT, steps=steps, dynamics=False, strict_steps=False)
    coarse = connect(hand, c_init, R_B, x_B, replace(base, max_halvings=0))
    fine = connect(hand, c_init, R_B, x_B, base)
    assert coarse.success and fine.success, (coarse.failure, fine.failure)
    strict = connect(hand, c_init, R_B, x_B, replace(base, strict_steps=True))
    assert strict.failure is not None
    assert strict.failure.reason is FailureReason.UNRESOLVED_STEP
    h = dT / steps
    # (k - 1) h + h: the sums of the step lengths, exact to 1 ulp
    np.testing.assert_allclose(coarse.samples.t, np.arange(steps + 1) * h, rtol=0, atol=1e-16)
    t = fine.samples.t
    assert len(t) > 3 * (steps + 1)  # refined, and substantially
    assert t[0] == 0.0 and t[-1] == pytest.approx(dT, abs=1e-15)
    assert np.all(np.diff(t) > 0.0)
    # RK4 steps taken: every accepted step, plus each redone one; a coarse step split into
    # L accepted pieces was redone L - 1 times (the inner nodes of its binary tree)
    assert coarse.integration_steps == steps
    assert fine.integration_steps == 2 * (len(t) - 1) - steps
    assert base.max_halvings == 4
    finest = h / 2**base.max_halvings
    units = t / finest
    np.testing.assert_allclose(units, np.round(units), rtol=0, atol=1e-9)
    dt_units = np.round(np.diff(t) / finest).astype(int)
    assert set(dt_units) <= {1, 2, 4, 8, 16}  # dt = h / 2^j, j = 0..4
    assert 1 in dt_units  # the finest level was reached
    for k in range(steps + 1):
        assert np.min(np.abs(t - k * h)) < 1e-15  # coarse times are samples
    # a step was halved iff it failed the criterion; accepted steps above the finest level
    # pass it (theta_dot change <= max_qd_change, gap <= gap_tolerance)
    dqd = np.abs(np.diff(fine.samples.qd, axis=0)).max(axis=1)
    above_finest = dt_units > 1
    assert np.all(dqd[above_finest] <= base.max_qd_change)
    assert np.abs(np.diff(coarse.samples.qd, axis=0)).max() > base.max_qd_change
    # refining makes the integration better: closer to a run at 16x the steps at t = dT
    exact = connect(hand, c_init, R_B, x_B, replace(base, steps=16 * steps, max_halvings=0))
    assert exact.success
    err_fine = np.abs(fine.samples.q[-1] - exact.samples.q[-1]).max()
    err_coarse = np.abs(coarse.samples.q[-1] - exact.samples.q[-1]).max()
    assert err_fine < 0.1 * err_coarse


def test_the_last_sample_is_checked_for_collisions(hand: HandModel, c_init: Configuration) -> None:
    """ConnectSettings.collision_every: "check collisions every this many steps (and at the
    end)". Lowering the sphere 1.7 cm brings a link 2 into it only at the very end; with
    a check at every sample that is where the segment fails, so checking only every 1000th
    sample (i.e. at t = 0 and at the end) must fail there too."""
    x_B = c_init.p_base_object + [0.0, 0.0, -0.017]
    every = ConnectSettings(segment_time=0.7, collision_every=1, dynamics=False,
                            between_samples=False)  # fmt: skip
    result = connect(hand, c_init, c_init.R_base_object, x_B, every)
    assert result.failure is not None and result.failure.reason is FailureReason.COLLISION
    assert len(result.samples.t) == every.steps + 1  # the last sample
    assert result.failure.time == pytest.approx(0.7, abs=1e-12)
    sparse = connect(hand, c_init, c_init.R_base_object, x_B, replace(every, collision_every=1000))
    assert sparse.failure is not None and sparse.failure.reason is FailureReason.COLLISION
    # Checked between samples as well, the link enters the sphere before the last sample:
    # within the last step (0.63 s, 0.7 s), whether every sample is checked or only the last.
    for n in (1, 1000):
        between = connect(hand, c_init, c_init.R_base_object, x_B,
                          replace(every, collision_every=n, between_samples=True))  # fmt: skip
        assert between.failure is not None
        assert between.failure.reason is FailureReason.COLLISION
        assert 0.63 < between.failure.time < 0.7
    # the last sample is at dT exactly (the Samples docstring), not an ulp short of it
    assert sparse.samples.t[-1] == 0.7 and result.samples.t[-1] == 0.7


# ------------------------------------------------------------ collisions between samples
#: A rod on a hinge about z sweeps a thin pin (the obstacle) at 0.08 m from the axis; the
#: pin's height sets how close the rod passes. The object is a ball far away (no pair).
ROD_XML = """
<mujoco>
  <worldbody>
    <geom name="pin" type="sphere" size="0.0001" pos="{x} {y} {z}"/>
    <body name="arm">
      <joint name="hinge" type="hinge" axis="0 0 1" range="-1 1"/>
      <geom name="rod" type="capsule" fromto="0 0 0 0.1 0 0" size="0.0001"/>
    </body>
    <body name="object" pos="1 1 1">
      <freejoint/>
      <geom name="ball" type="sphere" size="0.01"/>
    </body>
  </worldbody>
</mujoco>
"""
#: The step: the hinge turns 0.1 rad at 1 rad/s in 0.1 s (its Hermite interpolant is linear).
ROD_STEP = (0.0, 1.0, 0.1, 1.0, 0.1)
ROD_RESOLUTION = ConnectSettings().between_resolution


def _rod_subsamples() -> int:
    """n of :func:`kk.between_samples` for :data:`ROD_STEP`: sub-samples at s = m / n."""
    q0, v0, q1, v1, h = ROD_STEP
    return math.ceil(max(abs(q1 - q0), h * abs(v0), h * abs(v1)) / ROD_RESOLUTION)


def _rod_model(z: float) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The pin midway (in angle) between the two middle sub-samples, at height ``z`` [m]."""
    n = _rod_subsamples()
    phi = ROD_STEP[2] * (n // 2 + 0.5) / n
    xml = ROD_XML.format(x=0.08 * math.cos(phi), y=0.08 * math.sin(phi), z=z)
    m = mujoco.MjModel.from_xml_string(xml)
    return m, mujoco.MjData(m)


def _rod_distance(m: mujoco.MjModel, d: mujoco.MjData, s: float) -> float:
    """MuJoCo's distance of rod and pin at fraction s of the step (the bindings' path)."""
    q0, v0, q1, v1, h = ROD_STEP
    d.qpos[0] = kk.hermite(q0, v0, q1, v1, h, s)
    mujoco.mj_kinematics(m, d)
    return float(mujoco.mj_geomDistance(m, d, m.geom("rod").id, m.geom("pin").id, 1.0, None))


def _rod_between(m: mujoco.MjModel, d: mujoco.MjData, margin: float) -> tuple[int, FloatArray]:
    """:func:`kk.between_samples` on the rod's step, as the kinematic pass calls it."""
    q0, v0, q1, v1, h = ROD_STEP
    hinge = m.joint("hinge").id
    joint_ids = np.array([hinge], dtype=np.int64)
    obj = m.body("object").id
    free = int(m.jnt_qposadr[m.body_jntadr[obj]])
    x_obj = np.array([1.0, 1.0, 1.0])
    traj = ObjectTrajectory.between(np.eye(3), x_obj, np.eye(3), x_obj, 1.0).packed()
    d.qpos[free : free + 3] = x_obj
    d.qpos[free + 3 : free + 7] = (1.0, 0.0, 0.0, 0.0)
    d.qpos[0] = q0
    mujoco.mj_kinematics(m, d)
    start = [a.copy() for a in (d.geom_xpos, d.geom_xmat, d.xanchor, d.xaxis)]
    d.qpos[0] = q1  # MuJoCo's state at the step's end, as the kernel expects it
    mujoco.mj_kinematics(m, d)
    pairs = np.array([[m.geom("rod").id, m.geom("pin").id]], dtype=np.int32)
    result = np.zeros(3)
    code = kk.between_samples(
        np.uint64(m._address), np.uint64(d._address), d.qpos,
        np.array([m.jnt_qposadr[hinge]], dtype=np.int64), free, np.zeros(4), d.geom_xmat,
        d.geom_xpos, m.geom_rbound.astype(np.float64), swept_spheres(m),
        motion_levers(m, joint_ids, obj), d.xanchor, d.xaxis, joint_ids, np.ones(1), pairs,
        np.array([-1.0]), np.array([1.0]), traj, 0.0, h, np.array([q0]), np.array([v0]),
        np.array([q1]), np.array([v1]), ROD_RESOLUTION, margin, True, result, *start,
        np.empty((2, 1)), np.empty((2, m.ngeom)), np.empty((2, 1), dtype=np.bool_),
    )  # fmt: skip
    return int(code), result


def test_a_graze_between_sub_samples_is_found() -> None:
    """Regression (the guided plan of HARD_GOALS[0], two plates 59 um into each other between
    two sub-samples clear by 133 and 121 um): the rod passes through the pin between two
    sub-samples that are both clear by more than the margin, which the check at sub-samples
    alone accepted. Each sub-sample must prove its neighbourhood: the check finds the
    penetration, and dense sampling confirms it at the reported time."""
    m, d = _rod_model(0.0)
    n = _rod_subsamples()
    margin = 0.0
    # the check at the samples and sub-samples alone (before): every one of them is clear
    at_subsamples = [_rod_distance(m, d, k / n) for k in range(n + 1)]
    assert min(at_subsamples) > margin + 1e-4
    dense = np.array([_rod_distance(m, d, s) for s in np.linspace(0.0, 1.0, 20001)])
    assert dense.min() < margin - 1e-4  # the rod is 0.2 mm deep in the pin at its worst
    code, (t, pair, dist) = _rod_between(m, d, margin)
    assert code == kk.F_COLLISION and pair == 0
    assert dist <= margin
    assert _rod_distance(m, d, t / ROD_STEP[4]) == pytest.approx(dist, abs=1e-12)
    # found at the middle sub-samples' gap, where dense sampling has the rod in the pin
    assert (n // 2) / n < t / ROD_STEP[4] < (n // 2 + 1) / n


@pytest.mark.parametrize(
    ("z", "proven"), [(0.00025, True), (0.0002 + 0.5 * DISTANCE_ACCURACY, False)]
)
def test_a_close_pass_between_sub_samples_is_proven_or_unresolved(z: float, proven: bool) -> None:
    """The rod passes the pin 50 um clear: proven (the windows about the sub-samples are
    bisected until each proves its stretch). It passes 0.5 um clear, within the accuracy
    the proof allows MuJoCo's distance: it cannot be proven, and fails as unresolved (a
    collision at a distance above the margin), never as clear."""
    m, d = _rod_model(z)
    dense = np.array([_rod_distance(m, d, s) for s in np.linspace(0.0, 1.0, 20001)])
    assert dense.min() == pytest.approx(z - 0.0002, abs=1e-9)
    code, (t, _, dist) = _rod_between(m, d, 0.0)
    if proven:
        assert code == 0
    else:
        assert code == kk.F_COLLISION
        assert 0.0 < dist <= 2.0 * DISTANCE_ACCURACY


def test_the_conditions_table_states_the_between_sample_constants() -> None:
    """Row 7b of the table of conditions (which imports nothing of the kernel) spells out the
    kernel's caps and the proof's accuracy; they must be the kernel's."""
    from reorient.connect.checks import condition

    threshold = condition("collision_between").threshold
    assert f"{kk.MAX_WINDOW_DEPTH} halvings" in threshold
    assert f"{kk.MAX_WINDOW_REFINEMENTS} added windows" in threshold
    assert f"at most {kk.MAX_SUBSAMPLES} per step" in threshold
    assert f"{DISTANCE_ACCURACY:.0e}".replace("e-06", "e-6") in threshold


# -------------------------------------------------------------- contact force sequence


def segment_problem(
    hand: HandModel, result: ConnectResult
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """(points, frames, centres, wrenches) of a segment's samples (eq. (11) wrench)."""
    s = result.samples
    assert s.Vdot_object is not None
    wrench = np.array([
        required_wrench(hand, s.R_base_object[k], s.V_object[k], s.Vdot_object[k])
        for k in range(len(s.t))
    ])  # fmt: skip
    return s.contact_points, s.contact_frames, s.p_base_object, wrench


def per_sample(
    points: FloatArray, frames: FloatArray, centers: FloatArray, wrench: FloatArray, mu: float
) -> list[cf.ContactForceSolution]:
    return [
        cf.solve_contact_forces(
            cf.build_contact_force_problem(points[k], frames[k], centers[k], wrench[k],
                                           [ROLL] * 3, mu)
        )
        for k in range(len(points))
    ]  # fmt: skip


def test_rolling_sequence_equals_per_sample_solves(hand: HandModel, paper_plan: Plan) -> None:
    """Every sample of every segment of the paper's plan: the batched QP equals the general
    build + solve (same QP, same quadprog; the matrices are assembled in a different order,
    so 1e-15 relative differences in the data, 1e-9 N is far above what they move the
    forces), and equals what the dynamic pass recorded."""
    count = 0
    for seg in paper_plan.segments:
        points, frames, centers, wrench = segment_problem(hand, seg)
        batch = cf.solve_rolling_sequence(points, frames, centers, wrench, hand.friction)
        reference = per_sample(points, frames, centers, wrench, hand.friction)
        assert batch.count == len(points) and batch.failure is None
        for k, sol in enumerate(reference):
            assert sol.feasible, sol.message
            np.testing.assert_allclose(batch.forces_in_contact[k], sol.forces_in_contact,
                                       rtol=0, atol=1e-9)  # fmt: skip
            np.testing.assert_allclose(batch.forces_in_base[k], sol.forces_in_base,
                                       rtol=0, atol=1e-9)  # fmt: skip
            assert batch.min_normal_force[k] == pytest.approx(sol.min_normal_force, abs=1e-9)
        s = seg.samples
        assert s.forces_contact is not None and s.forces_base is not None
        np.testing.assert_allclose(batch.forces_in_contact, s.forces_contact, atol=1e-9)
        np.testing.assert_allclose(batch.forces_in_base, s.forces_base, atol=1e-9)
        count += len(points)
    assert count >= 50


@pytest.mark.parametrize(
    ("case", "mu", "first_bad"),
    [("upside-down", 0.05, 0), ("upside-down", 0.5, 6), ("huge moment", 0.5, 4)],
)
def test_rolling_sequence_stops_at_the_first_infeasible_sample(
    hand: HandModel, paper_plan: Plan, case: str, mu: float, first_bad: int
) -> None:
    """From sample ``first_bad`` on, the hand is turned upside down (the fingers must pull
    the sphere toward the palm: needs mu >= tan 30 deg, test_dynamics) or a 50 N m moment
    about the vertical is asked for (below tan 30 deg the grasp is not force-closed: the
    squeeze, and so the friction, is bounded by the weight; above it any wrench is
    feasible); mu = 0.5 holds the upright sphere without it: the batched solve
    stops exactly where the per-sample solves first fail, with their failure, and the
    forces before it are theirs."""
    points, frames, centers, wrench = segment_problem(hand, paper_plan.segments[0])
    wrench = wrench.copy()
    if case == "upside-down":
        wrench[first_bad:, 2] -= 2.0 * hand.object_mass * 9.81
    else:
        wrench[first_bad:, 5] += 50.0
    reference = per_sample(points, frames, centers, wrench, mu)
    feasible = [sol.feasible for sol in reference]
    assert feasible.index(False) == first_bad  # the construction does what it says
    batch = cf.solve_rolling_sequence(points, frames, centers, wrench, mu)
    assert batch.count == first_bad
    assert batch.failure is not None and not batch.failure.feasible
    assert batch.failure.message == reference[first_bad].message
    assert batch.forces_in_contact.shape == (first_bad, 3, 3)
    for k in range(first_bad):
        np.testing.assert_allclose(batch.forces_in_contact[k], reference[k].forces_in_contact,
                                   rtol=0, atol=1e-9)  # fmt: skip
