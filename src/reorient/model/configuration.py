"""The configuration C = (R, x, theta, eta) of the manipulation system (paper IV-A).

A configuration also carries its contact pairs, because the object surface's chart
(and so the meaning of xi_O) can change along a plan (see
:func:`reorient.model.contact_kinematics.rechart_if_needed`).

The top of the model layer: building a configuration walks down, through the contact
kinematics (:mod:`reorient.model.contact_kinematics`: contact coordinates from geometry) to
the hand (:class:`~reorient.model.hand_model.HandModel`: the state, the surfaces and where
they are); neither calls back up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reorient.errors import ReorientError
from reorient.model.contact_kinematics import (
    ContactMode,
    ContactPair,
    eta_from_geometry,
    psi_from_frames,
    surface_placements,
)
from reorient.model.hand_model import HandModel, InitialGrasp
from reorient.model.renamed import renamed_function
from reorient.model.surfaces import PLANE, Surface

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


def _regular_chart(surface: Surface, local: FloatArray) -> tuple[Surface, FloatArray]:
    """``surface`` under a chart regular at the point nearest ``local``, and that point's u."""
    u = surface.project(local)
    if surface.needs_rechart(u):
        surface, u = surface.rechart(u)
    return surface, u


def contact_pairs(
    hand: HandModel,
    modes: tuple[ContactMode, ...] | None = None,
    grasp: InitialGrasp | None = None,
) -> tuple[ContactPair, ...]:
    """The contact pairs of the hand's grasp: the object's surface against each contact geom.

    Surfaces and their placements come from the hand (:meth:`HandModel.object_surface`,
    :meth:`HandModel.contact_surface`): the object's geom, and each finger's contact geom (for
    a box, the face turned towards the object, :meth:`HandModel.contact_face_towards`).
    The object's chart for contact i puts the initial contact on its equator, far from the
    chart's poles. For the paper's sphere and plates this is exactly the paper's system: the
    sphere against the +z face of each plate box.

    Args:
        hand: the model (its state is left at the grasp's).
        modes: one contact mode per finger; all rolling if None.
        grasp: the grasp whose contacts are paired; the model's initial grasp if None.

    Raises:
        ReorientError: ``modes`` does not have one mode per finger.
    """
    grasp = grasp or hand.initial_grasp()
    modes = modes or tuple(ContactMode.ROLLING for _ in range(hand.n_fingers))
    if len(modes) != hand.n_fingers:
        raise ReorientError(f"need {hand.n_fingers} contact modes, got {len(modes)}")
    obj, R_object_surface, p_object_surface = hand.object_surface()
    R_obj = np.asarray(grasp.R_base_object)
    hand.set_configuration(grasp)
    pairs = []
    for i in range(hand.n_fingers):
        point = np.asarray(grasp.contact_points_in_base[i])
        in_object = R_obj.T @ (point - grasp.p_base_object)
        local_O = R_object_surface.T @ (in_object - p_object_surface)
        object_surface = obj.surface
        object_surface, _ = object_surface.rechart(object_surface.project(local_O))
        fin = hand.contact_surface(i, hand.contact_face_towards(i, grasp.p_base_object))
        local_F = hand.point_in_contact_surface(i, fin, point)
        finger_surface, _ = _regular_chart(fin.surface, local_F)
        pairs.append(
            ContactPair(
                finger=i,
                object_surface=object_surface,
                finger_surface=finger_surface,
                R_object_surface=np.array(R_object_surface),
                p_object_surface=np.array(p_object_surface),
                R_contact_geom_surface=np.array(fin.R_geom_surface),
                p_contact_geom_surface=np.array(fin.p_geom_surface),
                mode=modes[i],
            )
        )
    return tuple(pairs)


#: The 0.1 name (reorient.model.renamed), for one release.
plate_contact_pairs = renamed_function("plate_contact_pairs", contact_pairs)


def initial_eta_guess(
    hand: HandModel, contacts: tuple[ContactPair, ...], grasp: InitialGrasp
) -> FloatArray:
    """Contact coordinates near the grasp's contacts, shape (n_contacts, 5): a start for the
    geometric re-projection (the nearest chart points to the grasp's contact points)."""
    hand.set_configuration(grasp)
    out = np.zeros((len(contacts), 5))
    for i, pair in enumerate(contacts):
        R_SO, p_SO, R_SF, p_SF = surface_placements(
            hand, pair, np.asarray(grasp.R_base_object), np.asarray(grasp.p_base_object)
        )
        point = np.asarray(grasp.contact_points_in_base[i])
        xi_O = pair.object_surface.project(R_SO.T @ (point - p_SO))
        xi_F = pair.finger_surface.project(R_SF.T @ (point - p_SF))
        psi = psi_from_frames(
            R_SO @ pair.object_surface.frame(xi_O), R_SF @ pair.finger_surface.frame(xi_F)
        )
        out[i] = (xi_O[0], xi_O[1], xi_F[0], xi_F[1], psi)
    return out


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
        (configuration, gaps (n_contacts,) [m] of each finger's surface from the object).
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
    """C_init: the model's initial grasp (for the paper's task, R_init = I)."""
    grasp = hand.initial_grasp()
    contacts = contact_pairs(hand, modes, grasp)
    # Plane fingers converge from any start (alternating projections); curved fingers need
    # a start near the contact (Newton).
    curved = any(c.finger_surface.kind != PLANE for c in contacts)
    guess = initial_eta_guess(hand, contacts, grasp) if curved else None
    config, _ = configuration_from_pose(
        hand, contacts, grasp.R_base_object, grasp.p_base_object, grasp.q, guess
    )
    return config
