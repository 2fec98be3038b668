"""reorient: randomized manipulation planning for object re-orientation by a multi-fingered hand.

Implements, on MuJoCo, the planner of M. Yashima, "Manipulation Planning for Object
Re-orientation based on Randomized Techniques": random orientations on SO(3)
(section III), GENERATE_SUBGOAL (section IV-A) and CONNECT (section IV-B).
"""

from reorient.errors import ModelError, PlanFileError, ReorientError

__version__ = "0.1.0"

__all__ = ["ModelError", "PlanFileError", "ReorientError", "__version__"]
