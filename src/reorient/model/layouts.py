"""The packed arrays the compiled kernels read, named once.

Compiled (numba) code takes flat float arrays; every reader indexes them through these
offsets (module-level integers, constants to the compiler), never through bare numbers.

**Object trajectory** (:meth:`reorient.connect.trajectory.ObjectTrajectory.packed`, eq. (13)),
shape ``(TRAJ_SIZE,)``: ``R_A`` row-major, ``R_A K``, ``R_A K^2`` (K the skew matrix of
the equivalent axis in {U}), ``x_A``, ``x_B`` [m], the axis in the base frame, the angle
``phi_E`` [rad] and the duration ``dT`` [s].

**Contact row** (:attr:`reorient.model.contact_kinematics.ContactSystem.static`), one row of
``N_STATIC`` columns per contact: the object surface's parameters, the object surface's
placement in the object frame (R row-major, then p), the finger surface's parameters and
its placement in the finger geom's frame. Row 0 may continue with the null-space
parameters from column ``N_STATIC`` on (:func:`reorient.model.contact_kinematics.nullspace_motion`).
"""

TRAJ_R = 0  #: R_A (9)
TRAJ_RK = 9  #: R_A K (9)
TRAJ_RK2 = 18  #: R_A K^2 (9)
TRAJ_X_START = 27  #: x_A (3) [m]
TRAJ_X_END = 30  #: x_B (3) [m]
TRAJ_AXIS = 33  #: the equivalent axis in the base frame (3)
TRAJ_ANGLE = 36  #: phi_E [rad]
TRAJ_DURATION = 37  #: dT [s]
TRAJ_SIZE = 38

SURFACE_PARAMS = 10  #: parameters of one surface (reorient.model.surfaces: Surface.params())
S_OBJECT = 0  #: object surface parameters (SURFACE_PARAMS)
S_OBJECT_PLACEMENT = 10  #: object surface in the object frame: R (9), p (3)
S_FINGER = 22  #: finger surface parameters (SURFACE_PARAMS)
S_FINGER_PLACEMENT = 32  #: finger surface in its geom's frame: R (9), p (3)
N_STATIC = 44
S_OBJECT_END = S_OBJECT + SURFACE_PARAMS
S_FINGER_END = S_FINGER + SURFACE_PARAMS
