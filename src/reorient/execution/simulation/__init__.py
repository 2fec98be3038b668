"""Execute a plan in MuJoCo's physics and measure how well it works (issue 7).

The planner (paper section IV-B) solves an *inverse* problem with a quasi-exact rigid model:
rolling contacts (eq. (5) with ``B_i = [E_3 0]``), Coulomb cones (eq. (7)) and the joint
torques of eq. (12). Here the *forward* problem is solved by an independent engine: MuJoCo's
simulator with its own (soft, convex-optimisation) contact model, driven by the plan's
torques as feedforward and, optionally, joint PD tracking of the planned ``theta(t)``.

Frames: ``base`` is the palm frame {U} = MuJoCo's world frame (z up, gravity along -z);
``object`` is the object frame {O} at the sphere's centre. Quaternions are (w, x, y, z).
A MuJoCo *contact frame* has its first axis along the contact normal and the other two
spanning the tangent plane; the contact position is midway between the two surfaces.

Contact model chosen (see docs/simulation.md for the evidence):

* ``condim = 3`` -- point contact with Coulomb friction: normal force plus a 2-D tangential
  force, no torsional or rolling moment. This is exactly the paper's rolling contact: the
  relative *translational* velocity is zero (``v_x = v_y = v_z = 0``), the relative angular
  velocity is free (no rolling resistance, and the spin ``omega_z`` is not resisted either;
  the planner's forces contain no contact moments). ``condim = 4`` would add torsional
  friction the planner never budgeted for, ``condim = 6`` rolling resistance as well. Spin
  is not a free motion of the grasp: three non-collinear point contacts fix the sphere.
* ``cone = elliptic`` -- the circular cone of eq. (7) rather than MuJoCo's default pyramid.
* ``solref = (0.002, 1.0)``, ``solimp = (0.99, 0.999, 0.001)`` -- stiff, critically damped
  contacts: MuJoCo's constraints are soft, and the planner assumes rigid bodies.
* ``noslip_iterations = 20`` -- MuJoCo's soft friction lets tangential creep through; the
  no-slip post-processor removes it, so sticking contacts stick as in the paper.
* ``timestep = 0.5 ms``, ``integrator = implicitfast`` -- a time step 4x smaller than the
  contact time constant keeps the stiff contacts stable.

Nothing here calls ``mj_*`` except :class:`PhysicsRun`, which owns the simulation's
:class:`~reorient.model.hand_model.HandModel` (a separate model compiled from the plan's XML, with
the options above written into its ``MjModel``).

Modules, one concern each: :mod:`~reorient.execution.simulation.physics` (contact options,
perturbations, gains, :class:`PhysicsRun`), :mod:`~reorient.execution.simulation.reference`
(the plan as a tracking reference), :mod:`~reorient.execution.simulation.run`
(:func:`simulate_plan`: the one step loop, with its monitor and the recording hook that
:mod:`reorient.execution.playback` uses; :func:`step_times`, the times of its steps),
:mod:`~reorient.execution.simulation.result` (:class:`SimulationResult` and its figure).
Everything public is importable from ``reorient.execution.simulation``.
"""

from reorient.execution.controllers import (
    CONTROLLERS,
    DEFAULT_CONTROLLER,
    ObjectGains,
    control_torques,
)
from reorient.execution.simulation.physics import (
    MAX_PD_FREQUENCY,
    NO_PERTURBATION,
    ContactParameters,
    ContactSnapshot,
    PDGains,
    Perturbation,
    PhysicsRun,
    stable_gains,
)
from reorient.execution.simulation.reference import (
    Reference,
    _intervals,
    check_playable,
    planned_orientation,
    planned_position,
    reference_at,
)
from reorient.execution.simulation.result import SimulationResult, plot_orientation_error
from reorient.execution.simulation.run import (
    MonitorParameters,
    planned_friction_use,
    simulate_plan,
    step_times,
)

__all__ = [
    "CONTROLLERS",
    "DEFAULT_CONTROLLER",
    "MAX_PD_FREQUENCY",
    "NO_PERTURBATION",
    "ContactParameters",
    "ContactSnapshot",
    "MonitorParameters",
    "ObjectGains",
    "PDGains",
    "Perturbation",
    "PhysicsRun",
    "Reference",
    "SimulationResult",
    "_intervals",
    "check_playable",
    "control_torques",
    "plot_orientation_error",
    "planned_friction_use",
    "planned_orientation",
    "planned_position",
    "reference_at",
    "simulate_plan",
    "stable_gains",
    "step_times",
]
