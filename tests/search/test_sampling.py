"""Statistical and exact tests of reorient.search.sampling (paper section III, eqs. (1), (2)).

Every statistical test uses a fixed seed, so it is deterministic. The stated
false-alarm rate is the chance that a correct sampler would fail it for a seed
picked at random: ALPHA = 0.001 for the tests that must pass. The tests that must
reject a wrong law demand p < 1e-10. At these sample sizes the wrong laws give
p-values that are zero to machine precision.
"""

from __future__ import annotations

import math
from decimal import Decimal, getcontext

import numpy as np
import pytest
from scipy import stats

from reorient import so3
from reorient.errors import ReorientError
from reorient.search import sampling

#: False-alarm rate of every "the correct law passes" test.
ALPHA = 1e-3
#: Required p-value for every "the wrong law is rejected" test.
REJECT = 1e-10
N_AXES = 30_000
N_ROT = 20_000
N_BANDS = 10


def _angles(R: np.ndarray) -> np.ndarray:
    """Rotation angles [rad] of a stack (n, 3, 3), computed independently of so3."""
    vee = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    return np.arctan2(0.5 * np.linalg.norm(vee, axis=1), 0.5 * (np.trace(R, axis1=1, axis2=2) - 1))


def _axes_of(R: np.ndarray) -> np.ndarray:
    """Unit rotation axes of a stack (n, 3, 3) with angles in (0, pi)."""
    vee = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], 1)
    return vee / np.linalg.norm(vee, axis=1, keepdims=True)


def _equal_area_band_pvalue(points: np.ndarray) -> float:
    """Chi-square p-value of the counts in 10 bands of equal z-width.

    By Archimedes' hat-box theorem, equal z-widths have equal areas. So a uniform
    law puts the same expected count in each band.
    """
    counts, _ = np.histogram(points[:, 2], bins=N_BANDS, range=(-1.0, 1.0))
    return float(stats.chisquare(counts).pvalue)


def _longitude_pvalue(points: np.ndarray) -> float:
    """Chi-square p-value of the counts in 12 equal longitude sectors."""
    lon = np.arctan2(points[:, 1], points[:, 0])
    counts, _ = np.histogram(lon, bins=12, range=(-math.pi, math.pi))
    return float(stats.chisquare(counts).pvalue)


def _assert_rotations(R: np.ndarray) -> None:
    eye = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(np.transpose(R, (0, 2, 1)) @ R, eye, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


# ---------------------------------------------------------------- axes (Figs. 5-6)


@pytest.mark.parametrize("method", sampling.AXIS_METHODS)
def test_axes_are_float64_unit_vectors(method: str) -> None:
    points = sampling.sample_axes(method, np.random.default_rng(1), 1000)
    assert points.shape == (1000, 3)
    assert points.dtype == np.float64
    np.testing.assert_allclose(np.linalg.norm(points, axis=1), 1.0, atol=1e-15)


def test_lambert_is_uniform_in_equal_area_bands_and_longitude() -> None:
    # False-alarm rate ALPHA for each of the two chi-square tests (9 and 11 dof).
    points = sampling.sample_axes("lambert", np.random.default_rng(0), N_AXES)
    assert _equal_area_band_pvalue(points) > ALPHA
    assert _longitude_pvalue(points) > ALPHA


def test_latlong_fails_the_equal_area_test_it_clusters_at_the_poles() -> None:
    points = sampling.sample_axes("latlong", np.random.default_rng(0), N_AXES)
    assert _equal_area_band_pvalue(points) < REJECT
    # The two polar bands hold more than the uniform 2/10 of the points.
    polar = np.mean(np.abs(points[:, 2]) > 0.8)
    assert polar > 0.35  # expected 1 - 2 asin(0.8) / pi = 0.41


def test_latlong_follows_its_own_law_uniform_latitude() -> None:
    # latlong is the Fig. 5 method, not just "some wrong sampler". Its latitude
    # asin(z) is uniform in [-pi/2, pi/2] (KS, false-alarm rate ALPHA).
    points = sampling.sample_axes("latlong", np.random.default_rng(2), N_AXES)
    lat = np.arcsin(np.clip(points[:, 2], -1.0, 1.0))
    assert stats.kstest(lat, stats.uniform(-math.pi / 2, math.pi).cdf).pvalue > ALPHA
    assert _longitude_pvalue(points) > ALPHA


def test_unknown_axis_method_names_the_valid_ones() -> None:
    with pytest.raises(ReorientError, match="latlong, lambert"):
        sampling.sample_axes("gauss", np.random.default_rng(0), 3)


@pytest.mark.parametrize("n", [-1, 2.5, True])
def test_bad_sample_count_is_rejected(n: object) -> None:
    with pytest.raises(ReorientError, match="number of samples"):
        sampling.sample_axes("lambert", np.random.default_rng(0), n)  # type: ignore[arg-type]


# ---------------------------------------------------------------- angle laws


def _phi_minus_sin_exact(phi: float) -> float:
    """phi - sin(phi) by its Taylor series in 50-digit decimal arithmetic."""
    getcontext().prec = 50
    x = Decimal(phi)
    term, total, k = x * x * x / 6, Decimal(0), 3
    while abs(term) > Decimal(10) ** -45 * abs(x) ** 3:
        total += term
        term = -term * x * x / ((k + 1) * (k + 2))
        k += 2
    return float(total)


@pytest.mark.parametrize("phi", [1e-8, 1e-3, 0.1, 0.4999999, 0.5, 0.5000001, 1.0, 2.5, math.pi])
def test_haar_angle_cdf_is_accurate_everywhere(phi: float) -> None:
    assert sampling.haar_angle_cdf(phi) == pytest.approx(
        _phi_minus_sin_exact(phi) / math.pi, rel=1e-13
    )


def test_haar_angle_cdf_has_the_haar_density() -> None:
    phi = np.linspace(0.01, math.pi - 0.01, 50)
    h = 1e-6
    density = (sampling.haar_angle_cdf(phi + h) - sampling.haar_angle_cdf(phi - h)) / (2 * h)
    np.testing.assert_allclose(density, (1 - np.cos(phi)) / math.pi, atol=1e-8)
    assert sampling.haar_angle_cdf(0.0) == 0.0
    assert sampling.haar_angle_cdf(math.pi) == pytest.approx(1.0, abs=1e-15)


def test_haar_ball_cdf_is_the_truncated_haar_cdf() -> None:
    phi_max = 0.7
    phi = np.linspace(0.0, phi_max, 20)
    expected = sampling.haar_angle_cdf(phi) / sampling.haar_angle_cdf(phi_max)
    np.testing.assert_allclose(sampling.haar_ball_angle_cdf(phi, phi_max), expected, rtol=1e-12)
    assert sampling.haar_ball_angle_cdf(5.0, phi_max) == 1.0
    assert sampling.haar_ball_angle_cdf(-1.0, phi_max) == 0.0
    np.testing.assert_array_equal(sampling.haar_ball_angle_cdf([-1.0, 0.0, 1.0], 0.0), [0, 1, 1])


@pytest.mark.parametrize("phi_max", [1e-6, 0.1, 0.5, 2.0, math.pi])
def test_haar_ball_quantile_inverts_the_cdf(phi_max: float) -> None:
    u = np.concatenate([[0.0, 1e-300, 1e-30, 1e-12, 1.0 - 1e-12, 1.0],
                        np.random.default_rng(3).random(200)])
    phi = sampling.haar_ball_angle_quantile(u, phi_max)
    assert phi[0] == 0.0
    assert phi[-201] == pytest.approx(phi_max, rel=1e-15)
    assert np.all((phi >= 0.0) & (phi <= phi_max))
    np.testing.assert_allclose(sampling.haar_ball_angle_cdf(phi, phi_max), u, rtol=1e-12,
                               atol=1e-15)


@pytest.mark.parametrize("phi_max", [-0.1, math.pi + 1e-9, math.nan])
def test_phi_max_outside_zero_pi_is_rejected(phi_max: float) -> None:
    for name in sampling.ROTATION_METHODS:
        with pytest.raises(ReorientError, match=r"phi_max must be within \[0, pi\]"):
            sampling.make_rotation_sampler(name, phi_max)
    with pytest.raises(ReorientError, match="phi_max"):
        sampling.haar_ball_angle_cdf(0.1, phi_max)


# ---------------------------------------------------------------- rotation samplers


def test_make_rotation_sampler_builds_each_kind() -> None:
    paper = sampling.make_rotation_sampler("paper", 0.5)
    haar = sampling.make_rotation_sampler("haar", 0.5)
    assert isinstance(paper, sampling.PaperSampler) and paper.name == "paper"
    assert isinstance(haar, sampling.HaarSampler) and haar.name == "haar"
    assert paper.phi_max == haar.phi_max == 0.5


def test_unknown_rotation_sampler_names_the_valid_ones() -> None:
    with pytest.raises(ReorientError, match="'uniform'.*paper, haar"):
        sampling.make_rotation_sampler("uniform", 1.0)


@pytest.mark.parametrize("name", sampling.ROTATION_METHODS)
@pytest.mark.parametrize("phi_max", [0.0, 0.3, math.pi])
def test_rotations_are_proper_and_within_phi_max(name: str, phi_max: float) -> None:
    R = sampling.make_rotation_sampler(name, phi_max).sample(np.random.default_rng(4), 500)
    assert R.shape == (500, 3, 3) and R.dtype == np.float64
    _assert_rotations(R)
    assert np.all(_angles(R) <= phi_max + 1e-12)


def test_zero_rotations_is_an_empty_stack() -> None:
    assert sampling.PaperSampler(1.0).sample(np.random.default_rng(0), 0).shape == (0, 3, 3)


def test_haar_on_all_of_so3_has_the_haar_angle_law() -> None:
    # KS against F(phi) = (phi - sin phi) / pi; false-alarm rate ALPHA.
    R = sampling.HaarSampler(math.pi).sample(np.random.default_rng(5), N_ROT)
    assert stats.kstest(_angles(R), sampling.haar_angle_cdf).pvalue > ALPHA


def test_haar_on_all_of_so3_is_left_invariant() -> None:
    # If R is Haar, A R is Haar too, for a fixed A. So A R has the Haar angle law.
    # This holds only if the axis is uniform as well. It also checks that R maps e_z
    # to a uniform point on the sphere. False-alarm rate ALPHA for each test.
    R = sampling.HaarSampler(math.pi).sample(np.random.default_rng(6), N_ROT)
    A = so3.equivalent_axis_matrix([1.0, 2.0, 3.0], 2.0)
    assert stats.kstest(_angles(A @ R), sampling.haar_angle_cdf).pvalue > ALPHA
    assert _equal_area_band_pvalue(R[:, :, 2]) > ALPHA


@pytest.mark.parametrize("phi_max_deg", [10.0, 30.0, 120.0, 179.0])
def test_haar_ball_has_the_truncated_haar_angle_law(phi_max_deg: float) -> None:
    # KS against the truncated CDF; the axis is checked too. False-alarm rate ALPHA each.
    phi_max = math.radians(phi_max_deg)
    R = sampling.HaarSampler(phi_max).sample(np.random.default_rng(7), N_ROT // 2)
    angles = _angles(R)
    cdf = lambda phi: sampling.haar_ball_angle_cdf(phi, phi_max)  # noqa: E731
    assert stats.kstest(angles, cdf).pvalue > ALPHA
    assert _equal_area_band_pvalue(_axes_of(R)) > ALPHA


@pytest.mark.parametrize("phi_max_deg", [30.0, 180.0])
def test_paper_angle_is_uniform_on_zero_phi_max(phi_max_deg: float) -> None:
    # |phi| ~ U[0, phi_max] (KS) and the axis k sign(phi) is uniform on the sphere.
    # False-alarm rate ALPHA for each test.
    phi_max = math.radians(phi_max_deg)
    R = sampling.PaperSampler(phi_max).sample(np.random.default_rng(8), N_ROT // 2)
    angles = _angles(R)
    assert stats.kstest(angles, stats.uniform(0.0, phi_max).cdf).pvalue > ALPHA
    inside = angles < math.pi - 1e-6  # at exactly pi the axis sign is undefined
    assert _equal_area_band_pvalue(_axes_of(R[inside])) > ALPHA


def test_paper_sampler_is_not_haar() -> None:
    # The point of documenting both: at phi_max = pi the paper's uniform angle is
    # rejected by KS against the Haar angle law (and vice versa).
    rng = np.random.default_rng(9)
    paper = _angles(sampling.PaperSampler(math.pi).sample(rng, N_ROT // 2))
    haar = _angles(sampling.HaarSampler(math.pi).sample(rng, N_ROT // 2))
    assert stats.kstest(paper, sampling.haar_angle_cdf).pvalue < REJECT
    assert stats.kstest(haar, stats.uniform(0.0, math.pi).cdf).pvalue < REJECT
    # And the paper over-samples small rotations (the docs' measured number).
    assert np.mean(paper < math.radians(30)) > 4 * np.mean(haar < math.radians(30))


@pytest.mark.parametrize("name", sampling.ROTATION_METHODS)
@pytest.mark.parametrize("phi_max", [0.4, math.pi])
def test_same_seed_gives_identical_rotations(name: str, phi_max: float) -> None:
    sampler = sampling.make_rotation_sampler(name, phi_max)
    a = sampler.sample(np.random.default_rng(10), 50)
    b = sampler.sample(np.random.default_rng(10), 50)
    c = sampler.sample(np.random.default_rng(11), 50)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


@pytest.mark.parametrize("method", sampling.AXIS_METHODS)
def test_same_seed_gives_identical_axes(method: str) -> None:
    a = sampling.sample_axes(method, np.random.default_rng(12), 100)
    b = sampling.sample_axes(method, np.random.default_rng(12), 100)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, sampling.sample_axes(method, np.random.default_rng(13), 100))


@pytest.mark.parametrize("name", sampling.ROTATION_METHODS)
@pytest.mark.parametrize("phi_max", [0.4, math.pi])
def test_sample_around_is_center_times_one_draw(name: str, phi_max: float) -> None:
    sampler = sampling.make_rotation_sampler(name, phi_max)
    R_center = so3.equivalent_axis_matrix([0.2, -1.0, 0.4], 1.3)
    rng_a, rng_b = np.random.default_rng(14), np.random.default_rng(14)
    for _ in range(20):
        R_new = sampler.sample_around(rng_a, R_center)
        np.testing.assert_array_equal(R_new, R_center @ sampler.sample(rng_b, 1)[0])
        assert so3.geodesic_angle(R_center, R_new) <= phi_max + 1e-12


def test_sample_around_rejects_a_non_rotation() -> None:
    with pytest.raises(ReorientError, match="center rotation has determinant"):
        sampling.PaperSampler(0.5).sample_around(np.random.default_rng(0), -np.eye(3))


# ---------------------------------------------------------------- solid ball


def test_sample_ball_is_uniform_in_the_ball() -> None:
    # Radius (|p - c| / r)^3 ~ U[0, 1] (KS) and direction uniform (bands). ALPHA each.
    rng = np.random.default_rng(15)
    center, radius = np.array([0.1, -0.2, 0.3]), 0.05
    points = np.array([sampling.sample_ball(rng, center, radius) for _ in range(N_AXES // 3)])
    offset = points - center
    dist = np.linalg.norm(offset, axis=1)
    assert np.all(dist <= radius * (1 + 1e-12))
    assert stats.kstest((dist / radius) ** 3, stats.uniform(0.0, 1.0).cdf).pvalue > ALPHA
    assert _equal_area_band_pvalue(offset / dist[:, None]) > ALPHA


def test_sample_ball_of_radius_zero_is_the_center_and_same_seed_repeats() -> None:
    center = np.array([1.0, 2.0, 3.0])
    rng = np.random.default_rng(16)
    state = rng.bit_generator.state
    np.testing.assert_array_equal(sampling.sample_ball(rng, center, 0.0), center)
    assert rng.bit_generator.state == state
    a = sampling.sample_ball(np.random.default_rng(17), center, 0.1)
    b = sampling.sample_ball(np.random.default_rng(17), center, 0.1)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("radius", [-1e-3, math.nan, math.inf])
def test_sample_ball_rejects_a_bad_radius(radius: float) -> None:
    with pytest.raises(ReorientError, match="radius"):
        sampling.sample_ball(np.random.default_rng(0), [0.0, 0.0, 0.0], radius)


@pytest.mark.parametrize("center", [[0.0, 0.0], [0.0, math.nan, 0.0]])
def test_sample_ball_rejects_a_bad_center(center: list[float]) -> None:
    with pytest.raises(ReorientError, match="center"):
        sampling.sample_ball(np.random.default_rng(0), center, 1.0)
