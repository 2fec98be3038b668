"""The compiled contact kernels against the per-contact reference functions (eqs. (3)-(6)).

CONNECT's inner loop runs :class:`reorient.model.contact_kinematics.ContactSystem` (numba
kernels); the readable per-contact functions (``contact_frame``, ``constraint_matrices``,
``relative_velocity``, ``montana_rates``, ``eta_from_geometry``) implement the same
equations. Both must agree to round-off at random states, for rolling and sliding modes.
"""

from __future__ import annotations

import numpy as np
import pytest

from reorient import so3
from reorient.model.configuration import Configuration, contact_pairs
from reorient.model.contact_kinematics import (
    ContactMode,
    ContactSystem,
    constraint_matrices,
    contact_frame,
    eta_from_geometry,
    montana_rates,
    relative_velocity,
)
from reorient.model.hand_model import HandModel


def _random_state(
    rng: np.random.Generator, c_init: Configuration
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    R = so3.exp_map(rng.normal(0.0, 0.3, 3))
    x = c_init.p_base_object + rng.normal(0.0, 0.01, 3)
    V = rng.normal(0.0, 0.5, 6)
    q = c_init.q + rng.normal(0.0, 0.05, 9)
    eta = c_init.eta + rng.normal(0.0, 0.02, (3, 5))
    return R, x, V, q, eta


@pytest.mark.parametrize(
    "modes",
    [
        (ContactMode.ROLLING,) * 3,
        (ContactMode.SLIDING, ContactMode.ROLLING, ContactMode.ROLLING),
    ],
    ids=["rolling", "one-sliding"],
)
def test_kernel_rates_equal_reference(
    hand: HandModel, c_init: Configuration, modes: tuple[ContactMode, ...]
) -> None:
    contacts = contact_pairs(hand, modes)
    system = ContactSystem(hand, contacts)
    rng = np.random.default_rng(7)
    for _ in range(10):
        R, x, V, q, eta = _random_state(rng, c_init)
        fast = system.rates(hand, R, x, V, q, eta, want_condition=True)
        hand.set_state(q, R, x)
        frames = [contact_frame(hand, p, eta[i], R, x) for i, p in enumerate(contacts)]
        GT, J = constraint_matrices(frames, list(modes), x)
        qd = np.linalg.lstsq(J, GT @ V, rcond=None)[0]  # min-norm: J_A^# of eq. (6)
        eta_dot = np.array(
            [
                montana_rates(
                    f.forms_object, f.forms_finger, eta[i, 4], *relative_velocity(f, x, V, qd)
                )
                for i, f in enumerate(frames)
            ]
        )
        # Round-off of a well-conditioned 9 x 9 (or 7 x 9) solve: ~1e-13 relative.
        scale = max(1.0, float(np.max(np.abs(qd))))
        np.testing.assert_allclose(fast.qd, qd, atol=1e-11 * scale)
        np.testing.assert_allclose(fast.eta_dot, eta_dot, atol=1e-10 * scale)
        np.testing.assert_allclose(fast.J_A, J, atol=1e-14)
        np.testing.assert_allclose(fast.gaps, [f.gap for f in frames], atol=1e-15)
        np.testing.assert_allclose(fast.points, [f.p_base_object_point for f in frames], atol=1e-15)
        np.testing.assert_allclose(fast.R_base_Oi, [f.R_base_Oi for f in frames], atol=1e-15)
        np.testing.assert_allclose(fast.R_base_Fi, [f.R_base_Fi for f in frames], atol=1e-15)
        assert fast.condition == pytest.approx(float(np.linalg.cond(J)), rel=1e-9)
        for i, f in enumerate(frames):
            v, _ = relative_velocity(f, x, V, qd)
            expected = v[0:2] if modes[i] is ContactMode.SLIDING else np.zeros(2)
            np.testing.assert_allclose(fast.slip[i], expected, atol=1e-11 * scale)


def test_kernel_projection_equals_reference(hand: HandModel, c_init: Configuration) -> None:
    system = ContactSystem(hand, c_init.contacts)
    rng = np.random.default_rng(11)
    for _ in range(10):
        R, x, _, q, eta = _random_state(rng, c_init)
        fast_eta, fast_gaps = system.project(hand, R, x, q, eta, iterations=3)
        for i, pair in enumerate(c_init.contacts):
            ref_eta, ref_gap = eta_from_geometry(hand, pair, R, x, eta[i], iterations=3)
            np.testing.assert_allclose(fast_eta[i], ref_eta, atol=1e-13)
            assert fast_gaps[i] == pytest.approx(ref_gap, abs=1e-15)


def test_the_plate_names_of_release_0_1_warn_and_answer_as_the_new_ones() -> None:
    from reorient.model.configuration import plate_contact_pairs

    hand = HandModel.default()
    with pytest.warns(DeprecationWarning, match="plate_contact_pairs is deprecated"):
        old = plate_contact_pairs(hand)
    new = contact_pairs(hand)
    for a, b in zip(old, new, strict=True):
        with pytest.warns(DeprecationWarning, match="R_plate_surface is deprecated"):
            np.testing.assert_array_equal(a.R_plate_surface, b.R_contact_geom_surface)
        with pytest.warns(DeprecationWarning, match="p_plate_surface is deprecated"):
            np.testing.assert_array_equal(a.p_plate_surface, b.p_contact_geom_surface)


def test_a_contact_system_is_built_once_per_hand_tuple_and_gain() -> None:
    import gc

    from reorient.model import contact_kinematics as ck
    from reorient.model.configuration import initial_configuration
    from reorient.model.hand_model import DEFAULT_NULLSPACE_GAIN

    hand = HandModel.default()
    contacts = initial_configuration(hand).contacts
    first = ck.contact_system(hand, contacts)
    assert ck.contact_system(hand, contacts) is first
    assert ck.contact_system(hand, tuple(contacts)) is first  # the same tuple
    assert ck.contact_system(hand, (*contacts,)) is not first  # an equal, other tuple
    hand.set_nullspace_gain(0.5)
    assert ck.contact_system(hand, contacts) is not first  # the gain is in the system
    hand.set_nullspace_gain(DEFAULT_NULLSPACE_GAIN)
    assert ck.contact_system(hand, contacts) is first  # still cached
    other = HandModel.default()
    assert ck.contact_system(other, contacts) is not first  # per hand
    n = len(ck._SYSTEMS)
    del other
    gc.collect()
    assert len(ck._SYSTEMS) == n - 1  # a hand's systems go with the hand
