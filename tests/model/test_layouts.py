"""The packed arrays of the compiled kernels follow reorient.model.layouts.

Each reader indexes through the layout's names; these tests check the writers put each
quantity where the names say, against the quantities themselves (a shifted block would
hand a kernel the wrong numbers).
"""

from __future__ import annotations

import math

import numpy as np

from reorient.connect.trajectory import ObjectTrajectory
from reorient.model import layouts as L
from reorient.model.configuration import Configuration
from reorient.model.contact_kinematics import contact_system
from reorient.model.hand_model import HandModel
from reorient.so3 import equivalent_axis_matrix


def test_packed_trajectory_layout() -> None:
    R_A = equivalent_axis_matrix(np.array([0.3, -0.5, 0.8]), 0.4)
    R_B = R_A @ equivalent_axis_matrix(np.array([1.0, 2.0, -0.5]), 0.7)
    x_A, x_B = np.array([0.01, 0.02, 0.03]), np.array([-0.02, 0.01, 0.05])
    traj = ObjectTrajectory.between(R_A, x_A, R_B, x_B, 1.3)
    packed = traj.packed()
    assert packed.shape == (L.TRAJ_SIZE,)
    np.testing.assert_array_equal(packed[L.TRAJ_R : L.TRAJ_R + 9], R_A.ravel())
    np.testing.assert_array_equal(packed[L.TRAJ_X_START : L.TRAJ_X_START + 3], x_A)
    np.testing.assert_array_equal(packed[L.TRAJ_X_END : L.TRAJ_X_END + 3], x_B)
    assert packed[L.TRAJ_DURATION] == 1.3
    # The angle, axis and R_A K, R_A K^2 rebuild R_B by Rodrigues' formula at the end.
    a = packed[L.TRAJ_ANGLE]
    RK = packed[L.TRAJ_RK : L.TRAJ_RK + 9].reshape(3, 3)
    RK2 = packed[L.TRAJ_RK2 : L.TRAJ_RK2 + 9].reshape(3, 3)
    np.testing.assert_allclose(R_A + math.sin(a) * RK + (1 - math.cos(a)) * RK2, R_B, atol=1e-14)
    axis = packed[L.TRAJ_AXIS : L.TRAJ_AXIS + 3]
    np.testing.assert_allclose(np.linalg.norm(axis), 1.0, atol=1e-15)
    # The axis is the base-frame equivalent axis of R_B R_A^T.
    np.testing.assert_allclose(equivalent_axis_matrix(axis, a) @ R_A, R_B, atol=1e-14)


def test_contact_row_layout(hand: HandModel, c_init: Configuration) -> None:
    system = contact_system(hand, c_init.contacts)
    assert system.static.shape == (hand.n_fingers, L.N_STATIC)
    for i, pair in enumerate(c_init.contacts):
        row = system.static[i]
        assert np.array_equal(row[L.S_OBJECT : L.S_OBJECT_END], pair.object_surface.params())
        assert np.array_equal(row[L.S_FINGER : L.S_FINGER_END], pair.finger_surface.params())
        placed = row[L.S_OBJECT_PLACEMENT : L.S_OBJECT_PLACEMENT + 12]
        np.testing.assert_array_equal(placed[:9], np.ravel(pair.R_object_surface))
        np.testing.assert_array_equal(placed[9:], pair.p_object_surface)
        placed = row[L.S_FINGER_PLACEMENT : L.S_FINGER_PLACEMENT + 12]
        np.testing.assert_array_equal(placed[:9], np.ravel(pair.R_contact_geom_surface))
        np.testing.assert_array_equal(placed[9:], pair.p_contact_geom_surface)
    assert L.S_FINGER_PLACEMENT + 12 == L.N_STATIC
