"""Contact forces under Coulomb friction (paper section IV-B, eqs. (7)-(9)).

Frames:
    * ``{B}``, the base frame: positions, the object's centre of mass ``c`` and the
      object wrench are expressed in it.
    * ``{LOi}``, the contact frame of contact ``i`` (the paper's frame on the object):
      origin at the contact point ``p_i``, columns of ``R_base_contact[i]`` are
      ``(x_i, y_i, z_i)`` in ``{B}``, ``z_i`` is the OBJECT's outward surface normal.

Variables:
    ``f_i = (f_x, f_y, f_z)`` in ``{LOi}`` [N] is the force of the finger ON the object.
    A push into the object has ``f_z < 0``.

Math:
    * Rolling contact, eq. (7): ``sqrt(f_x^2 + f_y^2) <= -mu f_z``, ``f_z <= 0``.
    * Sliding contact, eq. (8): ``f_x = mu_x f_z``, ``f_y = mu_y f_z`` with
      ``(mu_x, mu_y) = mu v / |v|`` and ``v`` the slip velocity of the object's material
      point relative to the finger's, in ``{LOi}``: the tangential force lies on the cone
      boundary and opposes the slip. One unknown (``f_z``) per sliding contact.
    * Object wrench, eq. (9): ``f_O = sum_i G_i f_i`` with
      ``G_i = [[R_i], [skew(p_i - c) R_i]]`` (6x3); wrench order (force, moment about
      ``c``), both in ``{B}``.
    * Grasp margin: ``-f_z >= f_min`` at every contact.

Among all admissible forces with ``sum_i G_i f_i = w`` (``w`` = the required wrench,
``M_O Vdot_O + h_O`` by eq. (11)) the one of least weighted norm
``1/2 sum_i f_i^T W_i f_i`` is chosen (the quadratic program the paper cites as [10]).

Solver: the rolling cone of eq. (7) is replaced by an INSCRIBED pyramid of
``n_facets`` facets (its vertices on the circle), so that every force the pyramid admits
satisfies the exact cone; the price is friction lost between vertices, at worst a factor
``cos(pi / n_facets)`` (0.924 for 8 facets, 0.981 for 16). The QP is then solved by
quadprog (Goldfarb-Idnani dual active set), whose equality constraints hold to machine
precision. Every solution is verified against the exact cone, the eq. (8) line, the
margin and the wrench equation (:data:`VERIFY_ATOL`); one that fails is reported as
infeasible, never returned. See ``docs/contact_forces.md``.

:func:`build_contact_force_problem` assembles the matrices (testable without a solver);
:func:`solve_contact_forces` solves and verifies them.
"""

from __future__ import annotations

import enum
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import quadprog
from numpy.typing import ArrayLike, NDArray

from reorient.errors import ReorientError
from reorient.model.contact_kinematics import ContactMode

FloatArray = NDArray[np.float64]

#: Friction coefficient of the paper's simulation (section V).
DEFAULT_FRICTION = 0.8

#: Default grasp margin [N]: the least push of every finger into the object. 0.1 N is 1 %
#: of the weight of the paper's 1 kg sphere: large enough that no finger is planned with
#: a vanishing normal force (which would let it lose contact under any modelling error),
#: small enough not to change the least-norm forces of a normal grasp noticeably.
DEFAULT_MIN_NORMAL_FORCE = 0.1

#: Default number of facets of the inscribed friction pyramid: friction lost at worst
#: ``1 - cos(pi / 16)`` = 1.9 % (8 facets: 7.6 %), for ~1 us more per solve (benchmark).
DEFAULT_PYRAMID_FACETS = 16

#: Verification tolerance: absolute [N, N m] for forces and wrenches up to 1 N (1 N m),
#: relative to ``max(|w|_inf, max |f|)`` above that.
VERIFY_ATOL = 1e-8

#: Below this slip speed [m/s] the slip direction of a sliding contact is undefined.
MIN_SLIP_SPEED = 1e-12

#: Largest allowed ``|R^T R - I|`` entry for a contact frame.
_ORTHONORMAL_TOLERANCE = 1e-6

_EYE3 = np.eye(3)
_EYE3.flags.writeable = False


class ContactForceStatus(enum.Enum):
    """Outcome of :func:`solve_contact_forces`."""

    SOLVED = "solved"
    INFEASIBLE = "infeasible"
    VERIFICATION_FAILED = "verification failed"


@dataclass(frozen=True)
class ContactForceProblem:
    """The least-weighted-norm contact-force QP, in solver-neutral form.

    With ``n`` unknowns ``x`` (3 per rolling contact: ``(f_x, f_y, f_z)``; 1 per sliding
    contact: ``f_z``, contacts in order) and ``m`` inequalities::

        minimise    1/2 x^T P x + q^T x
        subject to  A_eq x = b_eq          (eq. (9) with (8) substituted)
                    G_ineq x <= h_ineq     (pyramid of eq. (7), grasp margin)

    and ``forces_in_contact = (force_map @ x).reshape(n_c, 3)``.

    Attributes:
        P: shape (n, n), objective Hessian [1/N^2 scaled by the weights].
        q: shape (n,), objective linear term (zero).
        A_eq: shape (6, n), wrench of the unknowns, {B}.
        b_eq: shape (6,), required wrench ``w`` (force [N], moment about c [N m]), {B}.
        G_ineq: shape (m, n), inequality rows (read-only: shared between problems).
        h_ineq: shape (m,), inequality right-hand sides [N] (read-only, shared).
        force_map: shape (3 n_c, n), unknowns -> stacked contact-frame forces
            (read-only identity, shared, when all contacts roll).
        wrench_matrix: shape (6, 3 n_c), the full ``G`` of eq. (9) (for verification).
        R_base_contact: shape (n_c, 3, 3), contact frames.
        modes: mode of each contact.
        is_sliding: shape (n_c,), ``modes[i] is ContactMode.SLIDING``.
        mu: shape (n_c,), friction coefficients.
        slip_direction_in_contact: shape (n_c, 2), unit slip direction ``v/|v|`` of the
            sliding contacts in {LOi} (zeros for rolling ones).
        f_min: grasp margin [N].
        weights: shape (n_c, 3), objective weight of each force component in {LOi}.
        n_facets: facets of the inscribed pyramid.
    """

    P: FloatArray
    q: FloatArray
    A_eq: FloatArray
    b_eq: FloatArray
    G_ineq: FloatArray
    h_ineq: FloatArray
    force_map: FloatArray
    wrench_matrix: FloatArray
    R_base_contact: FloatArray
    modes: tuple[ContactMode, ...]
    is_sliding: NDArray[np.bool_]
    mu: FloatArray
    slip_direction_in_contact: FloatArray
    f_min: float
    weights: FloatArray
    n_facets: int

    @property
    def n_contacts(self) -> int:
        """Number of contacts ``n_c``."""
        return len(self.modes)

    @property
    def n_variables(self) -> int:
        """Number of unknowns ``n = 3 n_R + n_S``."""
        return int(self.P.shape[0])


@dataclass(frozen=True)
class ContactForceSolution:
    """Result of :func:`solve_contact_forces`.

    Attributes:
        feasible: True iff the forces passed verification (exact cone (7), line (8),
            margin, wrench equation (9), all to :data:`VERIFY_ATOL`).
        forces_in_contact: shape (n_c, 3), ``f_i`` in {LOi} [N]; NaN when infeasible.
        forces_in_base: shape (n_c, 3), ``R_i f_i`` in {B} [N]; NaN when infeasible.
        wrench_residual: ``|sum_i G_i f_i - w|_inf`` [N, N m]; inf if nothing was solved.
        cone_violation: max over contacts of ``sqrt(f_x^2 + f_y^2) + mu f_z`` (rolling;
            negative = strictly inside) and ``|f_t - mu (v/|v|) f_z|`` (sliding) [N].
        min_normal_force: ``min_i (-f_z,i)`` [N]; NaN if nothing was solved.
        objective: ``1/2 sum_i f_i^T W_i f_i``; inf if nothing was solved.
        status: solved, infeasible, or verification failed.
        message: human-readable outcome.
    """

    feasible: bool
    forces_in_contact: FloatArray
    forces_in_base: FloatArray
    wrench_residual: float
    cone_violation: float
    min_normal_force: float
    objective: float
    status: ContactForceStatus
    message: str


# ---------------------------------------------------------------------------- geometry


@functools.lru_cache(maxsize=16)
def pyramid_facet_normals(n_facets: int) -> tuple[FloatArray, float]:
    """Outward unit normals of the facets of the inscribed friction pyramid (cached).

    The pyramid's section at ``-f_z = 1`` is the regular ``n_facets``-gon with vertices
    ``mu (cos(2 pi k / N), sin(2 pi k / N))`` on the friction circle; facet ``k`` joins
    vertices ``k`` and ``k + 1``, has outward normal at angle ``(2k + 1) pi / N`` and lies
    at distance ``mu cos(pi / N)`` from the axis. A vertex lies on the contact frame's
    x axis.

    Args:
        n_facets: number of facets N, at least 3.

    Returns:
        ``(normals, cos(pi / N))``; normals of shape (N, 2), read-only.
    """
    if n_facets < 3:
        raise ReorientError(f"n_facets must be at least 3, got {n_facets}")
    angles = (2.0 * np.arange(n_facets) + 1.0) * math.pi / n_facets
    normals = np.column_stack((np.cos(angles), np.sin(angles)))
    normals.flags.writeable = False
    return normals, math.cos(math.pi / n_facets)


def _as_contacts(
    p_base_contact: ArrayLike, R_base_contact: ArrayLike, center_base: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    p = np.asarray(p_base_contact, dtype=np.float64)
    R = np.asarray(R_base_contact, dtype=np.float64)
    c = np.asarray(center_base, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 1:
        raise ReorientError(f"p_base_contact must have shape (n_c, 3), got {p.shape}")
    n_c = p.shape[0]
    if R.shape != (n_c, 3, 3):
        raise ReorientError(f"R_base_contact must have shape ({n_c}, 3, 3), got {R.shape}")
    if c.shape != (3,):
        raise ReorientError(f"center_base must have shape (3,), got {c.shape}")
    if not math.isfinite(float(p.sum()) + float(c.sum())):
        raise ReorientError(
            f"p_base_contact and center_base must be finite, got {p.tolist()}, {c.tolist()}"
        )
    # A NaN or inf in R makes err NaN or inf, which fails the test below as well.
    err = np.abs(np.matmul(R.transpose(0, 2, 1), R) - _EYE3).max(axis=(1, 2))
    if not err.max() <= _ORTHONORMAL_TOLERANCE:
        bad = int(np.argmax(np.where(np.isnan(err), np.inf, err)))
        raise ReorientError(
            f"R_base_contact[{bad}] is not a rotation: max |R^T R - I| = {err[bad]:.3g}"
            f" > {_ORTHONORMAL_TOLERANCE}"
        )
    return p, R, c


def _wrench_matrix(p: FloatArray, R: FloatArray, c: FloatArray) -> FloatArray:
    n_c = p.shape[0]
    r = p - c
    S = np.zeros((n_c, 3, 3))
    S[:, 0, 1] = -r[:, 2]
    S[:, 0, 2] = r[:, 1]
    S[:, 1, 0] = r[:, 2]
    S[:, 1, 2] = -r[:, 0]
    S[:, 2, 0] = -r[:, 1]
    S[:, 2, 1] = r[:, 0]
    G = np.empty((6, 3 * n_c))
    G[:3] = R.transpose(1, 0, 2).reshape(3, 3 * n_c)
    G[3:] = np.matmul(S, R).transpose(1, 0, 2).reshape(3, 3 * n_c)
    return G


def wrench_matrix(
    p_base_contact: ArrayLike, R_base_contact: ArrayLike, center_base: ArrayLike
) -> FloatArray:
    """The grasp matrix ``G`` of eq. (9) with every contact rolling.

    ``G[:, 3i:3i+3] = G_i = [[R_i], [skew(p_i - c) R_i]]``, so that the object wrench
    (force; moment about ``c``; both in {B}) is ``G @ f`` for the stacked contact-frame
    forces ``f = (f_1, ..., f_nc)``.

    Args:
        p_base_contact: shape (n_c, 3), contact points in {B} [m].
        R_base_contact: shape (n_c, 3, 3), contact frames {LOi} in {B}.
        center_base: shape (3,), the object's centre of mass ``c`` in {B} [m].

    Returns:
        Shape (6, 3 n_c); force rows [1], moment rows [m].
    """
    return _wrench_matrix(*_as_contacts(p_base_contact, R_base_contact, center_base))


# ------------------------------------------------------------------------ build problem


def _as_modes(modes: Sequence[ContactMode], n_c: int) -> tuple[ContactMode, ...]:
    out = tuple(modes)
    if len(out) != n_c:
        raise ReorientError(f"modes must have {n_c} entries (one per contact), got {len(out)}")
    for i, mode in enumerate(out):
        if not isinstance(mode, ContactMode):
            raise ReorientError(f"modes[{i}] must be a ContactMode, got {mode!r}")
    return out


def _as_per_contact(value: ArrayLike, n_c: int, name: str) -> FloatArray:
    if isinstance(value, (int, float)):
        if not (math.isfinite(value) and value >= 0.0):
            raise ReorientError(f"{name} must be finite and >= 0, got {value!r}")
        return np.full(n_c, float(value))
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n_c, float(arr))
    if arr.shape != (n_c,):
        raise ReorientError(f"{name} must be a scalar or have shape ({n_c},), got {arr.shape}")
    if not np.isfinite(arr).all() or (arr < 0.0).any():
        raise ReorientError(f"{name} must be finite and >= 0, got {arr.tolist()}")
    return arr


def _as_weights(weights: ArrayLike | None, n_c: int) -> FloatArray:
    if weights is None:
        return np.ones((n_c, 3))
    arr = np.asarray(weights, dtype=np.float64)
    if arr.shape == (n_c,):
        arr = np.repeat(arr[:, None], 3, axis=1)
    if arr.shape != (n_c, 3):
        raise ReorientError(f"weights must have shape ({n_c},) or ({n_c}, 3), got {arr.shape}")
    if not np.isfinite(arr).all() or (arr <= 0.0).any():
        raise ReorientError(f"weights must be finite and > 0, got {arr.tolist()}")
    return arr


def _slip_directions(
    slip_velocity_in_contact: ArrayLike | None, modes: tuple[ContactMode, ...]
) -> FloatArray:
    n_c = len(modes)
    directions = np.zeros((n_c, 2))
    sliding = [i for i, mode in enumerate(modes) if mode is ContactMode.SLIDING]
    if not sliding:
        return directions
    if slip_velocity_in_contact is None:
        raise ReorientError(f"contacts {sliding} are sliding: slip_velocity_in_contact is required")
    v = np.asarray(slip_velocity_in_contact, dtype=np.float64)
    if v.shape != (n_c, 2):
        raise ReorientError(f"slip_velocity_in_contact must have shape ({n_c}, 2), got {v.shape}")
    for i in sliding:
        speed = math.hypot(v[i, 0], v[i, 1])
        if not speed > MIN_SLIP_SPEED:  # also catches NaN
            raise ReorientError(
                f"sliding contact {i} has slip speed {speed!r} m/s <= {MIN_SLIP_SPEED}: the"
                " friction direction of eq. (8) is undefined (treat it as rolling, or pass"
                " the direction the slip starts in)"
            )
        directions[i] = v[i] / speed
    return directions


def _read_only(*arrays: FloatArray) -> None:
    for arr in arrays:
        arr.flags.writeable = False


@functools.lru_cache(maxsize=64)
def _identity(n: int) -> FloatArray:
    eye = np.eye(n)
    _read_only(eye)
    return eye


def _variable_layout(
    modes: tuple[ContactMode, ...], mu: FloatArray, directions: FloatArray
) -> FloatArray:
    """The force map ``T`` (3 n_c, n): rolling block = I_3, sliding column = (mu d, 1)."""
    if ContactMode.SLIDING not in modes:
        return _identity(3 * len(modes))
    n_var = sum(3 if mode is ContactMode.ROLLING else 1 for mode in modes)
    T = np.zeros((3 * len(modes), n_var))
    j = 0
    for i, mode in enumerate(modes):
        if mode is ContactMode.ROLLING:
            T[3 * i : 3 * i + 3, j : j + 3] = _EYE3
            j += 3
        else:
            T[3 * i : 3 * i + 2, j] = mu[i] * directions[i]
            T[3 * i + 2, j] = 1.0
            j += 1
    return T


@functools.lru_cache(maxsize=256)
def _inequalities(
    modes: tuple[ContactMode, ...], mu: tuple[float, ...], f_min: float, n_facets: int
) -> tuple[FloatArray, FloatArray]:
    """Rows ``G x <= h`` (read-only, cached): per rolling contact N pyramid facets, margin.

    Facet k of contact i: ``n_k . (f_x, f_y) + mu_i cos(pi/N) f_z <= 0``; margin:
    ``f_z <= -f_min``. Only the rolling contacts' tangential forces are unknowns.
    """
    normals, cos_half = pyramid_facet_normals(n_facets)
    n_rolling = sum(mode is ContactMode.ROLLING for mode in modes)
    n_var = 3 * n_rolling + (len(modes) - n_rolling)
    m = n_rolling * (n_facets + 1) + (len(modes) - n_rolling)
    G = np.zeros((m, n_var))
    h = np.zeros(m)
    row = 0
    j = 0
    for i, mode in enumerate(modes):
        if mode is ContactMode.ROLLING:
            G[row : row + n_facets, j : j + 2] = normals
            G[row : row + n_facets, j + 2] = mu[i] * cos_half
            row += n_facets
            j += 2  # now at f_z
        G[row, j] = 1.0
        h[row] = -f_min
        row += 1
        j += 1
    _read_only(G, h)
    return G, h


def build_contact_force_problem(
    p_base_contact: ArrayLike,
    R_base_contact: ArrayLike,
    center_base: ArrayLike,
    wrench_base: ArrayLike,
    modes: Sequence[ContactMode],
    mu: ArrayLike = DEFAULT_FRICTION,
    slip_velocity_in_contact: ArrayLike | None = None,
    f_min: float = DEFAULT_MIN_NORMAL_FORCE,
    weights: ArrayLike | None = None,
    n_facets: int = DEFAULT_PYRAMID_FACETS,
) -> ContactForceProblem:
    """Assemble the least-weighted-norm contact-force QP of eqs. (7)-(9).

    Args:
        p_base_contact: shape (n_c, 3), contact points in {B} [m].
        R_base_contact: shape (n_c, 3, 3), contact frames {LOi} in {B}; column 3 is the
            object's outward normal.
        center_base: shape (3,), the object's centre of mass in {B} [m].
        wrench_base: shape (6,), required wrench from the fingers, (force [N], moment about
            the centre [N m]) in {B}; ``M_O Vdot_O + h_O`` by eq. (11).
        modes: n_c contact modes.
        mu: friction coefficient, scalar or shape (n_c,), >= 0.
        slip_velocity_in_contact: shape (n_c, 2), slip velocity ``(v_x, v_y)`` [m/s] of the
            object's material point relative to the finger's, in {LOi}; required if any
            contact slides (rows of rolling contacts are ignored). Only its direction is
            used.
        f_min: grasp margin [N], >= 0: every ``-f_z >= f_min``.
        weights: None (all ones), shape (n_c,) per contact, or (n_c, 3) per contact-frame
            component; all > 0.
        n_facets: facets of the inscribed friction pyramid, >= 3.

    Returns:
        The problem matrices; solve with :func:`solve_contact_forces`.

    Raises:
        ReorientError: on a bad shape or value, or a sliding contact without slip.
    """
    p, R, c = _as_contacts(p_base_contact, R_base_contact, center_base)
    n_c = p.shape[0]
    w = np.asarray(wrench_base, dtype=np.float64)
    if w.shape != (6,) or not np.isfinite(w).all():
        raise ReorientError(f"wrench_base must be finite with shape (6,), got {w.tolist()}")
    if not (math.isfinite(f_min) and f_min >= 0.0):
        raise ReorientError(f"f_min must be finite and >= 0 [N], got {f_min!r}")
    mode_tuple = _as_modes(modes, n_c)
    mu_arr = _as_per_contact(mu, n_c, "mu")
    W = _as_weights(weights, n_c)
    directions = _slip_directions(slip_velocity_in_contact, mode_tuple)

    if n_facets < 3:
        raise ReorientError(f"n_facets must be at least 3, got {n_facets}")

    G_full = _wrench_matrix(p, R, c)
    T = _variable_layout(mode_tuple, mu_arr, directions)
    if T.shape[0] == T.shape[1]:  # all rolling: T = I
        A_eq, P = G_full, np.diag(W.reshape(-1))
    else:
        A_eq, P = G_full @ T, T.T @ (W.reshape(-1, 1) * T)
    G_ineq, h_ineq = _inequalities(mode_tuple, tuple(mu_arr.tolist()), float(f_min), n_facets)
    is_sliding = np.fromiter((m is ContactMode.SLIDING for m in mode_tuple), bool, n_c)
    return ContactForceProblem(
        P=P,
        q=np.zeros(T.shape[1]),
        A_eq=A_eq,
        b_eq=w.copy(),
        G_ineq=G_ineq,
        h_ineq=h_ineq,
        force_map=T,
        wrench_matrix=G_full,
        R_base_contact=R.copy(),
        modes=mode_tuple,
        is_sliding=is_sliding,
        mu=mu_arr,
        slip_direction_in_contact=directions,
        f_min=float(f_min),
        weights=W,
        n_facets=n_facets,
    )


# ------------------------------------------------------------------------------- solve


def _quadprog(
    P: FloatArray, q: FloatArray, A: FloatArray, b: FloatArray, G: FloatArray, h: FloatArray
) -> FloatArray:
    """quadprog on ``min 1/2 x^T P x + q^T x, A x = b, G x <= h``; ValueError if it fails."""
    C = np.vstack((A, -G)).T
    d = np.concatenate((b, -h))
    x: FloatArray = quadprog.solve_qp(P, -q, C, d, A.shape[0])[0]
    return x


def _reduced_equalities(A: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray] | str:
    """Independent rows spanning ``A x = b``, or why ``b`` is not in the span of ``A``."""
    U, s, _ = np.linalg.svd(A, full_matrices=False)
    rank = int((s > s[0] * 1e-10).sum()) if s.size and s[0] > 0.0 else 0
    U_r = U[:, :rank]
    residual = float(np.abs(b - U_r @ (U_r.T @ b)).max())
    if residual > VERIFY_ATOL * max(1.0, float(np.abs(b).max())):
        return (
            f"required wrench is not in the span of the contact wrenches (rank {rank} < 6,"
            f" residual {residual:.3g})"
        )
    return U_r.T @ A, U_r.T @ b


def _solve_qp(problem: ContactForceProblem) -> FloatArray | str:
    """Solution ``x`` of the problem, or a message why there is none."""
    P, q, G, h = problem.P, problem.q, problem.G_ineq, problem.h_ineq
    try:
        return _quadprog(P, q, problem.A_eq, problem.b_eq, G, h)
    except ValueError as first:
        # Inconsistent constraints, or dependent equality rows (quadprog needs independent
        # ones): retry with an independent set of rows before declaring infeasibility.
        reduced = _reduced_equalities(problem.A_eq, problem.b_eq)
        if isinstance(reduced, str):
            return reduced
        try:
            return _quadprog(P, q, reduced[0], reduced[1], G, h)
        except ValueError:
            return f"quadprog: {first}"


def _cone_violations(problem: ContactForceProblem, forces: list[float]) -> list[float]:
    """Per-contact violation of eq. (7) (rolling) or the eq. (8) line (sliding) [N].

    Args:
        problem: the problem solved.
        forces: stacked contact-frame forces, length 3 n_c (plain floats: for the few
            contacts of a hand this is several times faster than numpy).
    """
    out = []
    for i, (sliding, mu) in enumerate(
        zip(problem.is_sliding.tolist(), problem.mu.tolist(), strict=True)
    ):
        f_x, f_y, f_z = forces[3 * i : 3 * i + 3]
        if sliding:
            d_x, d_y = problem.slip_direction_in_contact[i].tolist()
            out.append(math.hypot(f_x - mu * d_x * f_z, f_y - mu * d_y * f_z))
        else:
            out.append(math.hypot(f_x, f_y) + mu * f_z)
    return out


def _infeasible(problem: ContactForceProblem, message: str) -> ContactForceSolution:
    nan = np.full((problem.n_contacts, 3), np.nan)
    return ContactForceSolution(
        feasible=False,
        forces_in_contact=nan,
        forces_in_base=nan.copy(),
        wrench_residual=math.inf,
        cone_violation=math.inf,
        min_normal_force=math.nan,
        objective=math.inf,
        status=ContactForceStatus.INFEASIBLE,
        message=f"no friction-feasible contact forces: {message}",
    )


def _verification_failures(
    residual: float, violation: float, min_normal: float, f_min: float, wrench_max: float,
    force_max: float,
) -> list[str]:  # fmt: skip
    """The acceptance rule of every contact-force solution, and why one fails it.

    Wrench residual, cone violation and margin must hold to ``VERIFY_ATOL`` scaled by
    ``max(1, |w|_inf, max |f|)``; a NaN fails every comparison.
    """
    tol = VERIFY_ATOL * max(1.0, wrench_max, force_max)
    failures = []
    if not residual <= tol:
        failures.append(f"wrench residual {residual:.3g} > {tol:.3g}")
    if not violation <= tol:
        failures.append(f"friction cone violated by {violation:.3g} > {tol:.3g}")
    if not min_normal >= f_min - tol:
        failures.append(f"normal force {min_normal:.6g} < f_min {f_min:.6g}")
    return failures


def _verified(problem: ContactForceProblem, x: FloatArray) -> ContactForceSolution:
    """Check the exact cone, the eq. (8) line, the margin and eq. (9) on the full forces."""
    n_c = problem.n_contacts
    T = problem.force_map
    stacked = x if T.shape[0] == T.shape[1] else T @ x  # T = I when all contacts roll
    # A NaN anywhere in x makes the residual NaN, which fails its check below.
    residual = float(np.abs(problem.wrench_matrix @ stacked - problem.b_eq).max())
    listed = stacked.tolist()
    violation = max(_cone_violations(problem, listed))
    min_normal = -max(listed[2::3])
    failures = _verification_failures(
        residual, violation, min_normal, problem.f_min,
        float(np.abs(problem.b_eq).max()), max(map(abs, listed)),
    )  # fmt: skip
    objective = 0.5 * float(stacked @ (problem.weights.reshape(-1) * stacked))
    if failures:
        nan = np.full((n_c, 3), np.nan)
        return ContactForceSolution(
            feasible=False,
            forces_in_contact=nan,
            forces_in_base=nan.copy(),
            wrench_residual=residual,
            cone_violation=violation,
            min_normal_force=min_normal,
            objective=objective,
            status=ContactForceStatus.VERIFICATION_FAILED,
            message="no friction-feasible contact forces: solver result rejected: "
            + "; ".join(failures),
        )
    forces = stacked.reshape(n_c, 3)
    forces_in_base = np.matmul(problem.R_base_contact, forces[:, :, None])[:, :, 0]
    return ContactForceSolution(
        feasible=True,
        forces_in_contact=forces,
        forces_in_base=forces_in_base,
        wrench_residual=residual,
        cone_violation=violation,
        min_normal_force=min_normal,
        objective=objective,
        status=ContactForceStatus.SOLVED,
        message="solved",
    )


def solve_contact_forces(problem: ContactForceProblem) -> ContactForceSolution:
    """Solve the contact-force QP with quadprog and verify the result.

    Args:
        problem: from :func:`build_contact_force_problem`.

    Returns:
        The least-weighted-norm forces in the inscribed pyramid, verified against the exact
        cone (7), the line (8), the margin and eq. (9) to :data:`VERIFY_ATOL` (scaled by
        ``max(1, |w|_inf, max |f|)``). ``feasible=False`` (never an exception) when there
        are no such forces or the solver's answer fails the check.
    """
    x = _solve_qp(problem)
    if isinstance(x, str):
        return _infeasible(problem, x)
    return _verified(problem, x)


# ------------------------------------------------------------- a sequence, all rolling


@dataclass(frozen=True)
class RollingForceSequence:
    """Contact forces along samples whose contacts all roll (:func:`solve_rolling_sequence`).

    Attributes:
        count: samples solved and verified, from the first; ``count < N`` means sample
            ``count`` has no friction-feasible forces (``failure`` says why).
        forces_in_contact: shape (count, n_c, 3) [N], in {LOi}.
        forces_in_base: shape (count, n_c, 3) [N], in {B}.
        min_normal_force: shape (count,) [N], ``min_i (-f_z,i)`` per sample.
        failure: the solution at sample ``count`` when it failed, else None.
    """

    count: int
    forces_in_contact: FloatArray
    forces_in_base: FloatArray
    min_normal_force: FloatArray
    failure: ContactForceSolution | None


def solve_rolling_sequence(
    p_base_contact: FloatArray,
    R_base_contact: FloatArray,
    center_base: FloatArray,
    wrench_base: FloatArray,
    mu: float = DEFAULT_FRICTION,
    f_min: float = DEFAULT_MIN_NORMAL_FORCE,
    n_facets: int = DEFAULT_PYRAMID_FACETS,
) -> RollingForceSequence:
    """The contact forces of N samples with every contact rolling, up to the first failure.

    The same problem as :func:`build_contact_force_problem` with unit weights and the same
    verification as :func:`solve_contact_forces`, without per-sample input checks (the
    inputs come from CONNECT, whose frames are rotations by construction): the wrench
    matrices are assembled for all samples at once and quadprog solves one sample after
    the other. A sample that quadprog rejects or whose result fails verification is handed
    to :func:`solve_contact_forces`, which retries with independent equality rows and
    reports why it fails.

    Args:
        p_base_contact: shape (N, n_c, 3) [m]; R_base_contact: shape (N, n_c, 3, 3), {LOi};
        center_base: shape (N, 3) [m]; wrench_base: shape (N, 6) [N, N m].
        mu, f_min, n_facets: as in :func:`build_contact_force_problem`.
    """
    N, n_c = p_base_contact.shape[0], p_base_contact.shape[1]
    modes = (ContactMode.ROLLING,) * n_c
    G_ineq, h_ineq = _inequalities(modes, (float(mu),) * n_c, float(f_min), n_facets)
    r = p_base_contact - center_base[:, None, :]
    A = np.empty((N, 6 + G_ineq.shape[0], 3 * n_c))  # rows: eq. (9), then -G_ineq
    R_t = R_base_contact.transpose(0, 2, 1, 3)  # (N, row a, contact, column b)
    A[:, 0:3] = R_t.reshape(N, 3, 3 * n_c)
    for a, (b, c) in enumerate(((1, 2), (2, 0), (0, 1))):  # (r x R)_a = r_b R_c - r_c R_b
        moment = r[:, :, b, None] * R_base_contact[:, :, c, :]
        moment -= r[:, :, c, None] * R_base_contact[:, :, b, :]
        A[:, 3 + a] = moment.reshape(N, 3 * n_c)
    A[:, 6:] = -G_ineq
    d = np.empty((N, A.shape[1]))
    d[:, 0:6] = wrench_base
    d[:, 6:] = -h_ineq
    P = np.eye(3 * n_c)
    zero = np.zeros(3 * n_c)
    x = np.empty((N, 3 * n_c))
    failure: ContactForceSolution | None = None
    count = N
    for k in range(N):
        try:
            x[k] = quadprog.solve_qp(P, zero, A[k].T, d[k], 6)[0]
        except ValueError:
            x[k] = np.nan  # left to the general path below
        if not _verified_rolling(A[k, 0:6], wrench_base[k], x[k], mu, f_min):
            problem = build_contact_force_problem(
                p_base_contact[k], R_base_contact[k], center_base[k], wrench_base[k], modes,
                mu, f_min=f_min, n_facets=n_facets,
            )  # fmt: skip
            sol = solve_contact_forces(problem)
            if not sol.feasible:
                failure, count = sol, k
                break
            x[k] = sol.forces_in_contact.reshape(-1)
    forces = x[:count].reshape(count, n_c, 3)
    forces_in_base = np.matmul(R_base_contact[:count], forces[..., None])[..., 0]
    return RollingForceSequence(
        count, forces, forces_in_base, -forces[:, :, 2].max(axis=1), failure
    )


def _verified_rolling(
    A_eq: FloatArray, wrench: FloatArray, x: FloatArray, mu: float, f_min: float
) -> bool:
    """:func:`_verification_failures` passes for all-rolling forces x (stacked, in {LOi})."""
    residual = float(np.abs(A_eq @ x - wrench).max())
    f = x.reshape(-1, 3)
    violation = float((np.hypot(f[:, 0], f[:, 1]) + mu * f[:, 2]).max())
    min_normal = -float(f[:, 2].max())
    return not _verification_failures(
        residual, violation, min_normal, f_min, float(np.abs(wrench).max()),
        float(np.abs(x).max()),
    )  # fmt: skip


def friction_margins(forces_in_contact: ArrayLike, mu: float) -> FloatArray:
    """Per-force friction margin ``1 - |f_t| / (mu f_n)`` (1 = no tangential force, 0 = on
    the cone, negative = outside it).

    Args:
        forces_in_contact: shape (..., 3), forces ON the object in their contact frames
            {LOi} (``f_n = -f_z``) [N].
        mu: the friction coefficient, > 0.

    Returns:
        Shape (...,); ``-inf`` where ``f_n <= 0`` (a pulling or vanishing contact).
    """
    f = np.asarray(forces_in_contact, dtype=np.float64)
    f_n = -f[..., 2]
    f_t = np.hypot(f[..., 0], f[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(f_n > 0.0, 1.0 - f_t / (mu * np.where(f_n > 0.0, f_n, 1.0)), -np.inf)
    return np.asarray(out, dtype=np.float64)
