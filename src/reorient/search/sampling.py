"""Random orientations and positions (paper section III, eqs. (1), (2), Figs. 5-6).

Axes on the unit sphere:

* ``latlong``: latitude ``alpha`` uniform in [-pi/2, pi/2] and longitude ``beta``
  uniform in [0, 2 pi). This is the naive method of Fig. 5. The area element is
  ``dS = cos(alpha) d alpha d beta``, so the points cluster at the poles. It is kept
  only to show that clustering.
* ``lambert``: eq. (1), Lambert's cylindrical equal-area projection. ``x = beta`` is
  uniform in [0, 2 pi) and ``y = sin(alpha)`` is uniform in [-1, 1]. The points are
  uniform on the sphere (Fig. 6).

Rotations ``Delta R`` around the identity, within the rotation angle ``phi_max``:

* ``paper`` (:class:`PaperSampler`): this is the seed's NEW_SUBGOAL sampler. It draws
  a Lambert axis ``k`` and an angle ``phi`` uniform in [-phi_max, phi_max], and
  applies eq. (2).
* ``haar`` (:class:`HaarSampler`): the Haar (uniform) measure on SO(3), restricted to
  the geodesic ball of radius ``phi_max``. For ``phi_max = pi`` it uses Shoemake's
  uniform unit quaternion. For a smaller ball it uses a Lambert axis and an angle with
  density proportional to ``1 - cos(phi)`` on [0, phi_max], drawn by inverting the
  CDF.

The two rotation samplers are not the same distribution. Under the Haar measure the
rotation angle has density ``(1 - cos phi) / pi`` on [0, pi], with CDF
``(phi - sin phi) / pi`` (:func:`haar_angle_cdf`). Small rotations are rare, because
a thin shell near the identity holds little volume of SO(3). The paper's uniform
angle puts as much probability in [0, 10 deg] as in [170, 180 deg]. So it
over-samples small rotations compared with a uniform draw of orientations.
Example: at ``phi_max = 30 deg``, one third of the paper's draws turn by less than
10 deg. For the Haar ball the fraction is about 1/27 (:func:`haar_ball_angle_cdf`).
Both samplers are offered. The paper's is the default for reproducing the paper.

Every sampler takes an explicit :class:`numpy.random.Generator`; nothing here
touches global random state.
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reorient import so3
from reorient.errors import ReorientError

FloatArray = NDArray[np.float64]

#: Names accepted by :func:`sample_axes`.
AXIS_METHODS = ("latlong", "lambert")

#: Names accepted by :func:`make_rotation_sampler`.
ROTATION_METHODS = ("paper", "haar")

#: Below this angle [rad], ``phi - sin(phi)`` is computed by its Taylor series.
_SERIES_CUTOFF = 0.5

#: Taylor coefficients of ``(phi - sin phi) / phi^3`` in powers of ``phi^2``: 1/3!, -1/5!, ...
#: up to the phi^15 term; at ``|phi| < 0.5`` the first omitted one is < 1e-15 of the sum.
_SERIES_COEFFS = tuple((-1) ** j / math.factorial(2 * j + 3) for j in range(7))



# --------------------------------------------------------------------------- axes


def _check_count(n: int) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise ReorientError(f"number of samples must be an integer, got {n!r}")
    if n < 0:
        raise ReorientError(f"number of samples must be >= 0, got {n}")
    return int(n)


def _sphere_point(cos_lat: ArrayLike, sin_lat: ArrayLike, lon: ArrayLike) -> FloatArray:
    """Unit vectors from latitude (given as cos, sin) and longitude [rad]. Shape (..., 3)."""
    return np.stack([cos_lat * np.cos(lon), cos_lat * np.sin(lon), sin_lat], axis=-1)


def _lambert_from_uniforms(u_lon: ArrayLike, u_y: ArrayLike) -> FloatArray:
    """Eq. (1) applied to uniforms in [0, 1): ``beta = 2 pi u_lon``, ``sin(alpha) = 2 u_y - 1``.

    Args:
        u_lon: uniforms, shape (...).
        u_y: uniforms, same shape.

    Returns:
        Unit vectors, shape (..., 3).
    """
    sin_lat = 2.0 * np.asarray(u_y, dtype=np.float64) - 1.0
    cos_lat = np.sqrt(np.maximum(0.0, 1.0 - sin_lat * sin_lat))
    return _sphere_point(cos_lat, sin_lat, 2.0 * math.pi * np.asarray(u_lon, dtype=np.float64))


def latlong_axes(rng: np.random.Generator, n: int) -> FloatArray:
    """The naive Fig. 5 method: latitude and longitude drawn independently and uniformly.

    Not uniform on the sphere: the points cluster at the poles.

    Args:
        rng: the random generator; consumes ``rng.random((n, 2))``.
        n: the number of points.

    Returns:
        Shape (n, 3) unit vectors.
    """
    u = rng.random((_check_count(n), 2))
    lat = math.pi * (u[:, 1] - 0.5)
    return _sphere_point(np.cos(lat), np.sin(lat), 2.0 * math.pi * u[:, 0])


def lambert_axes(rng: np.random.Generator, n: int) -> FloatArray:
    """Eq. (1): x = beta uniform in [0, 2 pi), y = sin(alpha) uniform in [-1, 1].

    Uniform on the unit sphere (Lambert's cylindrical equal-area projection).

    Args:
        rng: the random generator; consumes ``rng.random((n, 2))``.
        n: the number of points.

    Returns:
        Shape (n, 3) unit vectors.
    """
    u = rng.random((_check_count(n), 2))
    return _lambert_from_uniforms(u[:, 0], u[:, 1])


_AXIS_SAMPLERS: dict[str, Callable[[np.random.Generator, int], FloatArray]] = {
    "latlong": latlong_axes,
    "lambert": lambert_axes,
}


def sample_axes(method: str, rng: np.random.Generator, n: int) -> FloatArray:
    """Draw ``n`` points on the unit sphere by the named method.

    Args:
        method: ``"latlong"`` (Fig. 5) or ``"lambert"`` (eq. (1), Fig. 6).
        rng: the random generator.
        n: the number of points, >= 0.

    Returns:
        Shape (n, 3) float64 unit vectors.

    Raises:
        ReorientError: unknown method or bad ``n``.
    """
    try:
        sampler = _AXIS_SAMPLERS[method]
    except (KeyError, TypeError):
        raise ReorientError(
            f"unknown axis sampling method {method!r}; expected one of {', '.join(AXIS_METHODS)}"
        ) from None
    return sampler(rng, n)


# ---------------------------------------------------------------- angle laws (Haar)


def _check_phi_max(phi_max: float) -> float:
    value = float(phi_max)
    if not 0.0 <= value <= math.pi:  # also rejects NaN
        raise ReorientError(f"phi_max must be within [0, pi] rad, got {phi_max!r}")
    return value


def _phi_minus_sin(phi: float) -> float:
    """``phi - sin(phi)`` [rad], accurate also near 0, where the difference cancels."""
    if abs(phi) >= _SERIES_CUTOFF:
        return phi - math.sin(phi)
    p2 = phi * phi
    series = 0.0
    for coeff in reversed(_SERIES_COEFFS):
        series = coeff + p2 * series
    return series * p2 * phi


def _elementwise(func: Callable[[float], float], x: ArrayLike) -> FloatArray:
    """Apply a scalar function to every element of ``x``; the result has the shape of ``x``."""
    arr = np.asarray(x, dtype=np.float64)
    flat = np.fromiter((func(float(v)) for v in arr.ravel()), dtype=np.float64, count=arr.size)
    return flat.reshape(arr.shape)


def haar_angle_cdf(phi: ArrayLike) -> FloatArray:
    """CDF of the rotation angle of a Haar-uniform rotation: ``(phi - sin phi) / pi``.

    The density is ``(1 - cos phi) / pi`` on [0, pi].

    Args:
        phi: angles [rad], any shape; clipped to [0, pi].

    Returns:
        The CDF values, same shape as ``phi``, in [0, 1].
    """
    return haar_ball_angle_cdf(phi, math.pi)


def haar_ball_angle_cdf(phi: ArrayLike, phi_max: float) -> FloatArray:
    """CDF of the rotation angle of a Haar-uniform rotation within angle ``phi_max`` of I.

    The CDF is ``(phi - sin phi) / (phi_max - sin phi_max)`` on [0, phi_max]. It is the
    Haar measure restricted to the geodesic ball of radius ``phi_max``. For
    ``phi_max = 0`` it is the unit step at 0.

    Args:
        phi: angles [rad], any shape; clipped to [0, phi_max].
        phi_max: the ball radius [rad], in [0, pi].

    Returns:
        The CDF values, same shape as ``phi``, in [0, 1].
    """
    phi_max = _check_phi_max(phi_max)
    if phi_max == 0.0:
        return np.where(np.asarray(phi, dtype=np.float64) >= 0.0, 1.0, 0.0)
    total = _phi_minus_sin(phi_max)
    return _elementwise(lambda p: _phi_minus_sin(min(max(p, 0.0), phi_max)) / total, phi)


def _haar_ball_quantile_one(u: float, phi_max: float) -> float:
    """Scalar :func:`haar_ball_angle_quantile`; ``phi_max`` already checked."""
    target = min(max(u, 0.0), 1.0) * _phi_minus_sin(phi_max)
    phi = min((6.0 * target) ** (1.0 / 3.0), phi_max)  # below the root, since phi^3/6 >= phi - sin
    for _ in range(60):
        slope = 2.0 * math.sin(0.5 * phi) ** 2  # 1 - cos(phi), without cancellation
        if slope == 0.0:  # target = 0
            return phi
        step = (_phi_minus_sin(phi) - target) / slope
        phi = min(max(phi - step, 0.0), phi_max)
        if abs(step) <= 1e-15 * phi:
            break
    return phi


def haar_ball_angle_quantile(u: ArrayLike, phi_max: float) -> FloatArray:
    """Inverse of :func:`haar_ball_angle_cdf`: the angle [rad] whose CDF value is ``u``.

    Solves ``phi - sin(phi) = u * (phi_max - sin phi_max)`` by Newton's method. The
    left side is increasing and convex on [0, pi]. The first step from the guess
    ``(6 t)^(1/3)``, which lies below the root, lands above it. After that the iterates
    fall to the root monotonically. About 5 steps reach round-off.

    Args:
        u: probabilities in [0, 1], any shape.
        phi_max: the ball radius [rad], in [0, pi].

    Returns:
        Angles in [0, phi_max], same shape as ``u``.
    """
    phi_max = _check_phi_max(phi_max)
    return _elementwise(lambda v: _haar_ball_quantile_one(v, phi_max), u)


# ---------------------------------------------------------------- rotation samplers


class RotationSampler(abc.ABC):
    """Draws random rotations ``Delta R`` within the rotation angle ``phi_max`` of the identity.

    Subclasses implement :meth:`sample_one`. The planner's NEW_SUBGOAL calls
    :meth:`sample_around`, which gives ``R_new = R_rand @ Delta R`` (paper step 3).
    ``sample(rng, n)`` is ``n`` calls of ``sample_one(rng)``. So any split of the same
    number of draws into calls gives the same rotations.
    """

    #: The method name as given to :func:`make_rotation_sampler`.
    name: ClassVar[str]
    #: Largest rotation angle [rad] of a draw, in [0, pi].
    phi_max: float

    @abc.abstractmethod
    def sample_one(self, rng: np.random.Generator) -> FloatArray:
        """Draw one rotation ``Delta R`` around the identity. Shape (3, 3)."""

    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        """Draw ``n`` rotations around the identity.

        Args:
            rng: the random generator.
            n: the number of rotations, >= 0.

        Returns:
            Shape (n, 3, 3) float64 rotation matrices ``Delta R``.
        """
        out = np.empty((_check_count(n), 3, 3))
        for i in range(len(out)):
            out[i] = self.sample_one(rng)
        return out

    def sample_around(self, rng: np.random.Generator, R_center: ArrayLike) -> FloatArray:
        """One rotation ``R_center @ Delta R``, with ``Delta R`` from :meth:`sample_one`.

        Args:
            rng: the random generator.
            R_center: shape (3, 3) rotation, e.g. ``R_base_object`` of R_rand.

        Returns:
            Shape (3, 3) rotation in the same frame as ``R_center``; its geodesic angle
            from ``R_center`` is at most ``phi_max``.
        """
        center = so3.validate_rotation(R_center, "center rotation")
        return center @ self.sample_one(rng)


@dataclass(frozen=True)
class PaperSampler(RotationSampler):
    """The paper's sampler: a Lambert axis (eq. (1)) and a uniform angle, through eq. (2).

    ``phi`` is uniform in [-phi_max, phi_max]. So the rotation angle ``|phi|`` is
    uniform on [0, phi_max]. This is not the Haar law: see the module docstring.
    Each draw uses ``rng.random(3)``: the longitude, ``sin(latitude)``, then the angle.

    Attributes:
        phi_max: largest rotation angle [rad], in [0, pi].
    """

    phi_max: float
    name: ClassVar[str] = "paper"

    def __post_init__(self) -> None:
        object.__setattr__(self, "phi_max", _check_phi_max(self.phi_max))

    def sample_one(self, rng: np.random.Generator) -> FloatArray:
        """Draw one rotation ``Delta R`` by eq. (2). Shape (3, 3)."""
        u_lon, u_y, u_phi = rng.random(3)
        phi = self.phi_max * (2.0 * u_phi - 1.0)
        return so3.equivalent_axis_matrix(_lambert_from_uniforms(u_lon, u_y), phi)


@dataclass(frozen=True)
class HaarSampler(RotationSampler):
    """Haar-uniform rotations in the geodesic ball of radius ``phi_max`` around the identity.

    For ``phi_max = pi`` (all of SO(3)) it uses Shoemake's method
    (:func:`shoemake_quaternions`). For ``phi_max < pi`` it draws a Lambert axis and an
    angle with density proportional to ``1 - cos phi`` on [0, phi_max]
    (:func:`haar_ball_angle_quantile`), and then applies eq. (2). In axis-angle form the
    Haar measure is ``(1 - cos phi) d phi dS(k)``, so the axis and the angle are
    independent. Each draw uses ``rng.random(3)``.

    Attributes:
        phi_max: ball radius [rad], in [0, pi].
    """

    phi_max: float
    name: ClassVar[str] = "haar"

    def __post_init__(self) -> None:
        object.__setattr__(self, "phi_max", _check_phi_max(self.phi_max))

    def sample_one(self, rng: np.random.Generator) -> FloatArray:
        """Draw one rotation ``Delta R``. Shape (3, 3)."""
        u = rng.random(3)
        if self.phi_max == math.pi:
            return so3.quat_to_matrix(_shoemake_from_uniforms(u))
        phi = _haar_ball_quantile_one(float(u[2]), self.phi_max)
        return so3.equivalent_axis_matrix(_lambert_from_uniforms(u[0], u[1]), phi)


def _shoemake_from_uniforms(u: FloatArray) -> FloatArray:
    """Shoemake's map from uniforms ``(u1, u2, u3)``, shape (..., 3), to quaternions (..., 4)."""
    u1, u2, u3 = np.moveaxis(np.asarray(u, dtype=np.float64), -1, 0)
    a, b = np.sqrt(1.0 - u1), np.sqrt(u1)
    t2, t3 = 2.0 * math.pi * u2, 2.0 * math.pi * u3
    return np.stack([a * np.sin(t2), a * np.cos(t2), b * np.sin(t3), b * np.cos(t3)], axis=-1)


def shoemake_quaternions(rng: np.random.Generator, n: int) -> FloatArray:
    """Shoemake's uniform unit quaternions: Haar measure on SO(3) via its double cover S^3.

    The quaternion is ``(sqrt(1-u1) sin(2 pi u2), sqrt(1-u1) cos(2 pi u2),
    sqrt(u1) sin(2 pi u3), sqrt(u1) cos(2 pi u3))`` for uniforms ``u1, u2, u3``.

    Args:
        rng: the random generator; consumes ``rng.random((n, 3))``.
        n: the number of quaternions.

    Returns:
        Shape (n, 4) unit quaternions (w, x, y, z), not sign-canonicalised.
    """
    return _shoemake_from_uniforms(rng.random((_check_count(n), 3)))


_ROTATION_SAMPLERS: dict[str, type[PaperSampler] | type[HaarSampler]] = {
    "paper": PaperSampler,
    "haar": HaarSampler,
}


def make_rotation_sampler(name: str, phi_max: float) -> RotationSampler:
    """Build the rotation sampler called ``name``.

    Args:
        name: ``"paper"`` or ``"haar"``.
        phi_max: largest rotation angle [rad], in [0, pi].

    Returns:
        The sampler.

    Raises:
        ReorientError: unknown name, or ``phi_max`` outside [0, pi].
    """
    try:
        cls = _ROTATION_SAMPLERS[name]
    except (KeyError, TypeError):
        raise ReorientError(
            f"unknown rotation sampler {name!r}; expected one of {', '.join(ROTATION_METHODS)}"
        ) from None
    return cls(phi_max)


# ---------------------------------------------------------------- positions


def sample_ball(rng: np.random.Generator, center: ArrayLike, radius: float) -> FloatArray:
    """One point uniform in the solid ball of ``radius`` [m] around ``center`` [m].

    It uses a Lambert direction (eq. (1)) and a distance ``radius * u^(1/3)``, all
    from one ``rng.random(3)`` call. With ``radius = 0`` it returns a copy of
    ``center`` and does not advance ``rng``.

    Args:
        rng: the random generator.
        center: shape (3,), any frame; the result is in the same frame.
        radius: ball radius [m], >= 0.

    Returns:
        Shape (3,) point.

    Raises:
        ReorientError: a bad center, or a negative or non-finite radius.
    """
    c = np.asarray(center, dtype=np.float64)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ReorientError(f"ball center must be a finite shape (3,) vector, got {center!r}")
    r = float(radius)
    if not math.isfinite(r) or r < 0.0:
        raise ReorientError(f"ball radius must be finite and >= 0, got {radius!r}")
    if r == 0.0:
        return c.copy()
    u_lon, u_y, u_r = rng.random(3)
    return c + (r * u_r ** (1.0 / 3.0)) * _lambert_from_uniforms(u_lon, u_y)
