"""Tests of the contact-force QP (paper eqs. (7)-(9)): physics, geometry, optimality."""

from __future__ import annotations

import math

import clarabel
import numpy as np
import pytest
import scipy.sparse as sp
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

import reorient.connect.contact_forces as cf
from reorient.connect.contact_forces import (
    ContactForceProblem,
    ContactForceStatus,
    ContactMode,
    build_contact_force_problem,
    pyramid_facet_normals,
    solve_contact_forces,
    wrench_matrix,
)
from reorient.errors import ReorientError

MASS = 1.0  # [kg], the paper's sphere
RADIUS = 0.1  # [m]
GRAVITY = 9.81  # [m/s^2]
#: Required finger wrench for a static hold: it cancels gravity, w = -m g.
HOLD = np.array([0.0, 0.0, MASS * GRAVITY, 0.0, 0.0, 0.0])
ROLL3 = [ContactMode.ROLLING] * 3
TOL = 1e-8


def sphere_grasp(
    elevation_deg: float, twist: float = 0.0, center: ArrayLike | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Three contacts 120 deg apart in azimuth on the sphere, at the given elevation.

    z_i = outward normal; x_i = the meridian tangent pointing up, rotated by ``twist``
    [rad] about z_i. Returns (p_base_contact, R_base_contact, center_base).
    """
    c = np.zeros(3) if center is None else np.asarray(center, dtype=float)
    e = math.radians(elevation_deg)
    ps, Rs = [], []
    for k in range(3):
        a = 2.0 * math.pi * k / 3.0
        n = np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e)])
        up = np.array([-math.sin(e) * math.cos(a), -math.sin(e) * math.sin(a), math.cos(e)])
        x = math.cos(twist) * up + math.sin(twist) * np.cross(n, up)
        Rs.append(np.column_stack((x, np.cross(n, x), n)))
        ps.append(c + RADIUS * n)
    return np.array(ps), np.array(Rs), c


def moment_about(p: np.ndarray, c: np.ndarray, forces_base: np.ndarray) -> np.ndarray:
    return np.cross(p - c, forces_base).sum(axis=0)


def solve(*args: object, **kwargs: object) -> cf.ContactForceSolution:
    return solve_contact_forces(build_contact_force_problem(*args, **kwargs))  # type: ignore[arg-type]


# ----------------------------------------------------------------- matrices, no solver


def test_wrench_matrix_maps_a_known_force_to_its_wrench() -> None:
    rng = np.random.default_rng(1)
    R = Rotation.random(2, random_state=rng).as_matrix()
    p = rng.normal(size=(2, 3))
    c = rng.normal(size=3)
    G = wrench_matrix(p, R, c)
    assert G.shape == (6, 6)
    # A pure normal push of 3 N at contact 1: force -3 z_1, moment (p_1 - c) x force.
    f = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -3.0])
    force = -3.0 * R[1][:, 2]
    np.testing.assert_allclose(G @ f, np.concatenate((force, np.cross(p[1] - c, force))))
    # A general force at contact 0.
    f0 = rng.normal(size=3)
    F = R[0] @ f0
    np.testing.assert_allclose(
        G[:, :3] @ f0, np.concatenate((F, np.cross(p[0] - c, F))), atol=1e-14
    )


def test_problem_matrices_have_the_documented_shapes_and_meaning() -> None:
    p, R, c = sphere_grasp(30.0)
    modes = [ContactMode.ROLLING, ContactMode.SLIDING, ContactMode.ROLLING]
    slip = np.array([[0.0, 0.0], [3.0, -4.0], [0.0, 0.0]])
    prob = build_contact_force_problem(p, R, c, HOLD, modes, 0.8, slip, f_min=0.5, n_facets=8)
    assert isinstance(prob, ContactForceProblem)
    n = 3 + 1 + 3
    assert prob.P.shape == (n, n) and prob.q.shape == (n,)
    assert prob.A_eq.shape == (6, n) and prob.b_eq.shape == (6,)
    assert prob.G_ineq.shape == (2 * (8 + 1) + 1, n) and prob.h_ineq.shape == (19,)
    assert prob.force_map.shape == (9, n) and prob.wrench_matrix.shape == (6, 9)
    np.testing.assert_allclose(prob.A_eq, wrench_matrix(p, R, c) @ prob.force_map)
    np.testing.assert_array_equal(prob.b_eq, HOLD)
    # The sliding unknown is f_z; its tangential force is mu * (v / |v|) * f_z (eq. (8)).
    np.testing.assert_allclose(prob.force_map[3:6, 3], [0.8 * 0.6, 0.8 * -0.8, 1.0])
    # Margin rows: f_z <= -f_min.
    assert np.count_nonzero(prob.h_ineq == -0.5) == 3
    np.testing.assert_allclose(np.diag(prob.P)[3], 0.48**2 + 0.64**2 + 1.0)


@pytest.mark.parametrize("n_facets", [3, 8, 16])
def test_pyramid_is_inscribed_in_the_exact_cone(n_facets: int) -> None:
    normals, cos_half = pyramid_facet_normals(n_facets)
    mu = 0.8
    # Vertices mu (cos 2pi k/N, sin 2pi k/N) at f_z = -1 lie on the circle and on the pyramid.
    k = np.arange(n_facets)
    vertices = mu * np.column_stack(
        (np.cos(2 * np.pi * k / n_facets), np.sin(2 * np.pi * k / n_facets))
    )
    slack = vertices @ normals.T - mu * cos_half  # n_k . f_t + mu cos(pi/N) f_z, f_z = -1
    assert slack.max() <= 1e-12
    assert np.count_nonzero(np.abs(slack) < 1e-12) == 2 * n_facets  # two facets per vertex
    # Random points of the pyramid are inside the exact cone.
    rng = np.random.default_rng(2)
    pts = rng.uniform(-mu, mu, size=(20000, 2))
    inside = (pts @ normals.T <= mu * cos_half).all(axis=1)
    assert inside.any()
    assert (np.hypot(pts[inside, 0], pts[inside, 1]) <= mu + 1e-12).all()
    # Facet midpoints (the friction lost): on their facet, mu cos(pi/N) from the axis.
    midpoints = mu * cos_half * normals
    np.testing.assert_allclose(np.diag(midpoints @ normals.T), mu * cos_half, atol=1e-15)
    assert (midpoints @ normals.T <= mu * cos_half + 1e-15).all()
    np.testing.assert_allclose(np.hypot(*midpoints.T), mu * math.cos(math.pi / n_facets))


# -------------------------------------------------------------------------- static hold


def test_static_hold_balances_gravity_with_mu_08() -> None:
    p, R, c = sphere_grasp(30.0)  # contacts above the equator: friction must carry the weight
    sol = solve(p, R, c, HOLD, ROLL3, 0.8)
    assert sol.feasible, sol.message
    assert sol.status is ContactForceStatus.SOLVED
    np.testing.assert_allclose(sol.forces_in_base.sum(axis=0), [0.0, 0.0, MASS * GRAVITY], atol=TOL)
    np.testing.assert_allclose(moment_about(p, c, sol.forces_in_base), np.zeros(3), atol=TOL)
    f = sol.forces_in_contact
    assert (np.hypot(f[:, 0], f[:, 1]) + 0.8 * f[:, 2] <= TOL).all()  # exact cone (7)
    assert (f[:, 2] < 0.0).all()  # fingers push
    np.testing.assert_allclose(sol.forces_in_base, np.einsum("nab,nb->na", R, f), atol=1e-14)
    assert sol.wrench_residual <= TOL and sol.cone_violation <= TOL
    # By symmetry every finger carries a third of the weight.
    np.testing.assert_allclose(sol.forces_in_base[:, 2], MASS * GRAVITY / 3.0, atol=1e-9)


def test_static_hold_is_infeasible_with_mu_005() -> None:
    p, R, c = sphere_grasp(30.0)  # needs mu >= tan(30 deg) = 0.577
    sol = solve(p, R, c, HOLD, ROLL3, 0.05)
    assert not sol.feasible
    assert sol.status is ContactForceStatus.INFEASIBLE
    assert "no friction-feasible contact forces" in sol.message
    assert np.isnan(sol.forces_in_contact).all() and np.isnan(sol.forces_in_base).all()


def test_contacts_below_the_equator_cradle_the_sphere_without_friction() -> None:
    # Pushes from below point up: a hold needs no friction at all, even mu = 0 works.
    p, R, c = sphere_grasp(-30.0)
    sol = solve(p, R, c, HOLD, ROLL3, 0.0)
    assert sol.feasible, sol.message
    np.testing.assert_allclose(sol.forces_in_contact[:, :2], 0.0, atol=TOL)
    np.testing.assert_allclose(sol.forces_in_contact[:, 2], -MASS * GRAVITY / 1.5, atol=1e-9)


def test_friction_threshold_and_pyramid_conservatism() -> None:
    """Above the equator the exact-cone threshold is mu = tan(30 deg).

    With a pyramid vertex on the needed (meridian) direction the threshold is exact; with
    a facet midpoint there it is tan(30 deg) / cos(pi / N): the documented loss.
    """
    n_facets = 8
    mu_star = math.tan(math.radians(30.0))
    loss = math.cos(math.pi / n_facets)
    p, R, c = sphere_grasp(30.0)
    assert solve(p, R, c, HOLD, ROLL3, mu_star + 0.01, n_facets=n_facets).feasible
    assert not solve(p, R, c, HOLD, ROLL3, mu_star - 0.01, n_facets=n_facets).feasible
    p, R, c = sphere_grasp(30.0, twist=math.pi / n_facets)
    assert not solve(p, R, c, HOLD, ROLL3, mu_star + 0.01, n_facets=n_facets).feasible
    assert solve(p, R, c, HOLD, ROLL3, mu_star / loss + 0.01, n_facets=n_facets).feasible


def test_minimum_normal_force_is_respected() -> None:
    p, R, c = sphere_grasp(30.0)
    free = solve(p, R, c, HOLD, ROLL3, 0.8, f_min=0.0)
    assert free.feasible and free.min_normal_force < 20.0
    sol = solve(p, R, c, HOLD, ROLL3, 0.8, f_min=20.0)
    assert sol.feasible, sol.message
    assert sol.min_normal_force >= 20.0 - 1e-9
    np.testing.assert_allclose(-sol.forces_in_contact[:, 2], 20.0, atol=1e-9)  # active
    np.testing.assert_allclose(sol.forces_in_base.sum(axis=0), HOLD[:3], atol=TOL)


# --------------------------------------------------------------------------- symmetries


def general_grasp() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    p, R, c = sphere_grasp(20.0, twist=0.3, center=[0.01, -0.02, 0.15])
    w = np.array([0.4, -0.3, 9.81, 0.02, -0.01, 0.015])
    return p, R, c, w


def test_rotating_the_grasp_rotates_the_forces() -> None:
    p, R, c, w = general_grasp()
    sol = solve(p, R, c, w, ROLL3, 0.8)
    assert sol.feasible, sol.message
    rng = np.random.default_rng(3)
    for Q in Rotation.random(5, random_state=rng).as_matrix():
        w_rot = np.concatenate((Q @ w[:3], Q @ w[3:]))
        rot = solve(p @ Q.T, Q @ R, Q @ c, w_rot, ROLL3, 0.8)
        assert rot.feasible, rot.message
        np.testing.assert_allclose(rot.forces_in_contact, sol.forces_in_contact, atol=1e-9)
        np.testing.assert_allclose(rot.forces_in_base, sol.forces_in_base @ Q.T, atol=1e-9)
    # Translating the whole grasp changes nothing either.
    moved = solve(p + [1.0, 2.0, 3.0], R, c + [1.0, 2.0, 3.0], w, ROLL3, 0.8)
    np.testing.assert_allclose(moved.forces_in_contact, sol.forces_in_contact, atol=1e-9)


# ------------------------------------------------------------------------------ sliding


def test_sliding_force_is_on_the_cone_boundary_opposite_the_slip() -> None:
    p, R, c = sphere_grasp(30.0)
    modes = [ContactMode.SLIDING, ContactMode.ROLLING, ContactMode.ROLLING]
    slip = np.array([[-1.0, 0.5], [0.0, 0.0], [0.0, 0.0]])  # object slides down and sideways
    sol = solve(p, R, c, HOLD, modes, 0.8, slip)
    assert sol.feasible, sol.message
    f = sol.forces_in_contact
    f_t = f[0, :2]
    cos_angle = f_t @ slip[0] / (np.linalg.norm(f_t) * np.linalg.norm(slip[0]))
    assert cos_angle == pytest.approx(-1.0, abs=1e-12)  # opposite to the slip
    assert np.linalg.norm(f_t) == pytest.approx(-0.8 * f[0, 2], abs=TOL)  # on the boundary
    assert f[0, 2] < 0.0
    assert (np.hypot(f[1:, 0], f[1:, 1]) + 0.8 * f[1:, 2] <= TOL).all()  # rolling: inside
    np.testing.assert_allclose(sol.forces_in_base.sum(axis=0), HOLD[:3], atol=TOL)
    np.testing.assert_allclose(moment_about(p, c, sol.forces_in_base), 0.0, atol=TOL)


def test_all_sliding_has_dependent_wrench_rows_and_still_solves() -> None:
    # 3 unknowns for 6 equations: the object slides down all three fingers, friction up.
    p, R, c = sphere_grasp(30.0)
    slip = np.tile([-1.0, 0.0], (3, 1))
    sol = solve(p, R, c, HOLD, [ContactMode.SLIDING] * 3, 0.8, slip)
    assert sol.feasible, sol.message
    per_finger = MASS * GRAVITY / (3.0 * (0.8 * math.cos(math.pi / 6) - 0.5))
    np.testing.assert_allclose(sol.forces_in_contact[:, 2], -per_finger, atol=1e-9)
    # A wrench the sliding forces cannot make (a sideways push) is infeasible, no raise.
    bad = solve(p, R, c, HOLD + [1.0, 0, 0, 0, 0, 0], [ContactMode.SLIDING] * 3, 0.8, slip)
    assert not bad.feasible and "no friction-feasible" in bad.message


# --------------------------------------------------------------------------- optimality


def clarabel_solve(prob: ContactForceProblem, exact_cone: bool) -> tuple[np.ndarray, float]:
    """Independent solution of the same least-norm problem (all contacts rolling).

    exact_cone=False: the same pyramid QP; True: the exact second-order cones of eq. (7).
    Returns (stacked contact-frame forces, objective).
    """
    n = prob.n_variables
    rows: list[np.ndarray] = [prob.A_eq]
    rhs: list[np.ndarray] = [prob.b_eq]
    cones: list[object] = [clarabel.ZeroConeT(6)]
    if exact_cone:
        margin = np.zeros((prob.n_contacts, n))
        margin[np.arange(prob.n_contacts), 3 * np.arange(prob.n_contacts) + 2] = 1.0
        rows.append(margin)
        rhs.append(np.full(prob.n_contacts, -prob.f_min))
        cones.append(clarabel.NonnegativeConeT(prob.n_contacts))
        for i in range(prob.n_contacts):
            soc = np.zeros((3, n))  # s = (-mu f_z, f_x, f_y) in the second-order cone
            soc[0, 3 * i + 2] = prob.mu[i]
            soc[1, 3 * i] = -1.0
            soc[2, 3 * i + 1] = -1.0
            rows.append(soc)
            rhs.append(np.zeros(3))
            cones.append(clarabel.SecondOrderConeT(3))
    else:
        rows.append(prob.G_ineq)
        rhs.append(prob.h_ineq)
        cones.append(clarabel.NonnegativeConeT(prob.G_ineq.shape[0]))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
    solver = clarabel.DefaultSolver(
        sp.csc_matrix(np.triu(prob.P)),
        prob.q,
        sp.csc_matrix(np.vstack(rows)),
        np.concatenate(rhs),
        cones,
        settings,
    )
    result = solver.solve()
    assert str(result.status) == "Solved", result.status
    x = np.asarray(result.x)
    return x, 0.5 * float(x @ prob.P @ x)


def test_solution_is_the_weighted_least_norm_one() -> None:
    p, R, c, w = general_grasp()
    weights = np.array([[1.0, 2.0, 0.5], [3.0, 1.0, 1.0], [0.7, 0.7, 2.0]])
    prob = build_contact_force_problem(p, R, c, w, ROLL3, 0.8, weights=weights, f_min=1.0)
    sol = solve_contact_forces(prob)
    assert sol.feasible, sol.message
    x_ref, obj_ref = clarabel_solve(prob, exact_cone=False)
    np.testing.assert_allclose(sol.forces_in_contact.reshape(-1), x_ref, atol=1e-5)
    assert sol.objective == pytest.approx(obj_ref, rel=1e-7)
    assert sol.objective == pytest.approx(
        0.5 * float((weights * sol.forces_in_contact**2).sum()), rel=1e-12
    )


def test_pyramid_objective_converges_to_the_exact_cone_from_above() -> None:
    p, R, c = sphere_grasp(30.0, twist=0.2)
    prob = build_contact_force_problem(p, R, c, HOLD, ROLL3, 0.65, n_facets=64)
    _, obj_cone = clarabel_solve(prob, exact_cone=True)
    objectives = []
    for n_facets in (8, 16, 64):
        sol = solve(p, R, c, HOLD, ROLL3, 0.65, n_facets=n_facets)
        assert sol.feasible, sol.message
        objectives.append(sol.objective)
    assert objectives[0] >= objectives[1] >= objectives[2] >= obj_cone * (1 - 1e-6)
    assert objectives[2] == pytest.approx(obj_cone, rel=0.02)


# ------------------------------------------------------------------ verification, errors


def test_a_bad_solver_answer_is_rejected_not_returned(monkeypatch: pytest.MonkeyPatch) -> None:
    p, R, c = sphere_grasp(30.0)
    prob = build_contact_force_problem(p, R, c, HOLD, ROLL3, 0.8)
    good = cf._solve_qp(prob)
    assert not isinstance(good, str)
    monkeypatch.setattr(cf, "_solve_qp", lambda problem: good + 1e-6)
    sol = solve_contact_forces(prob)
    assert not sol.feasible
    assert sol.status is ContactForceStatus.VERIFICATION_FAILED
    assert "wrench residual" in sol.message
    assert np.isnan(sol.forces_in_contact).all()


def test_bad_inputs_raise_reorient_error() -> None:
    p, R, c = sphere_grasp(30.0)
    sliding = [ContactMode.SLIDING] + ROLL3[1:]
    with pytest.raises(ReorientError, match="slip_velocity_in_contact is required"):
        build_contact_force_problem(p, R, c, HOLD, sliding, 0.8)
    with pytest.raises(ReorientError, match="sliding contact 0"):
        build_contact_force_problem(p, R, c, HOLD, sliding, 0.8, np.zeros((3, 2)))
    with pytest.raises(ReorientError, match="not a rotation"):
        build_contact_force_problem(p, 2.0 * R, c, HOLD, ROLL3, 0.8)
    with pytest.raises(ReorientError, match="modes must have 3"):
        build_contact_force_problem(p, R, c, HOLD, ROLL3[:2], 0.8)
    with pytest.raises(ReorientError, match="wrench_base"):
        build_contact_force_problem(p, R, c, HOLD[:3], ROLL3, 0.8)
    with pytest.raises(ReorientError, match="mu"):
        build_contact_force_problem(p, R, c, HOLD, ROLL3, -0.1)
    with pytest.raises(ReorientError, match="weights"):
        build_contact_force_problem(p, R, c, HOLD, ROLL3, 0.8, weights=[1.0, 0.0, 1.0])
    with pytest.raises(ReorientError, match="f_min"):
        build_contact_force_problem(p, R, c, HOLD, ROLL3, 0.8, f_min=-1.0)
