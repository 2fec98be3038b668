"""The configuration C = (R, x, theta, eta) of the manipulation system (paper IV-A).

A configuration also carries its contact pairs, because the object surface's chart
(and so the meaning of xi_O) can change along a plan (see
:func:`reorient.contact_kinematics.rechart_if_needed`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reorient.contact_kinematics import ContactMode, ContactPair, eta_from_geometry
from reorient.errors import ReorientError
from reorient.hand_model import HandModel, InitialGrasp
from reorient.surfaces import Plane, Sphere

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Configuration:
    """C = (R, x, theta, eta).

    Attributes:
        R_base_object: shape (3, 3), the object's orientation R.
        p_base_object: shape (3,), the object's position x [m].
        q: shape (n_joints,), joint angles theta [rad].
        eta: shape (n_contacts, 5), contact coordinates (xi_O, xi_F, psi).
        contacts: the contact pairs (surfaces, current charts, modes).
    """

    R_base_object: FloatArray
    p_base_object: FloatArray
    q: FloatArray
    eta: FloatArray
    contacts: tuple[ContactPair, ...]

    @property
    def modes(self) -> list[ContactMode]:
        """Contact modes in contact order."""
        return [c.mode for c in self.contacts]


def plate_contact_pairs(
    hand: HandModel,
    modes: tuple[ContactMode, ...] | None = None,
    grasp: InitialGrasp | None = None,
) -> tuple[ContactPair, ...]:
    """The contact pairs of the paper's system: the sphere against each finger's plate face.

    The sphere's chart for contact i is chosen with the initial contact on its equator,
    far from the chart's poles. The plate surface is the +z face of the plate box.
    """
    grasp = grasp or hand.initial_grasp()
    modes = modes or tuple(ContactMode.ROLLING for _ in range(hand.n_fingers))
    if len(modes) != hand.n_fingers:
        raise ReorientError(f"need {hand.n_fingers} contact modes, got {len(modes)}")
    a, b, c = (float(v) for v in hand.plate_half_size)
    pairs = []
    R_obj = np.asarray(grasp.R_base_object)
    for i in range(hand.n_fingers):
        sphere = Sphere(hand.object_radius)
        direction_in_object = R_obj.T @ (grasp.contact_points_in_base[i] - grasp.p_base_object)
        chart, _ = sphere.rechart(sphere.project(direction_in_object))
        pairs.append(
            ContactPair(
                finger=i,
                object_surface=chart,
                finger_surface=Plane((a, b)),
                p_plate_surface=np.array([0.0, 0.0, c]),
                mode=modes[i],
            )
        )
    return tuple(pairs)


def configuration_from_pose(
    hand: HandModel,
    contacts: tuple[ContactPair, ...],
    R_base_object: FloatArray,
    p_base_object: FloatArray,
    q: FloatArray,
    eta_guess: FloatArray | None = None,
) -> tuple[Configuration, FloatArray]:
    """The configuration at a given pose and joint angles, contacts from geometry.

    Returns:
        (configuration, gaps (n_contacts,) [m] of each plate from the object).
    """
    hand.set_state(q, R_base_object, p_base_object)
    etas, gaps = [], []
    for i, pair in enumerate(contacts):
        guess = np.zeros(5) if eta_guess is None else eta_guess[i]
        eta, gap = eta_from_geometry(hand, pair, R_base_object, p_base_object, guess)
        etas.append(eta)
        gaps.append(gap)
    config = Configuration(
        np.array(R_base_object, dtype=np.float64),
        np.array(p_base_object, dtype=np.float64),
        np.array(q, dtype=np.float64),
        np.array(etas),
        contacts,
    )
    return config, np.array(gaps)


def initial_configuration(
    hand: HandModel, modes: tuple[ContactMode, ...] | None = None
) -> Configuration:
    """C_init of the paper's task: the model's initial grasp, R_init = I."""
    grasp = hand.initial_grasp()
    contacts = plate_contact_pairs(hand, modes, grasp)
    config, _ = configuration_from_pose(
        hand, contacts, grasp.R_base_object, grasp.p_base_object, grasp.q
    )
    return config
