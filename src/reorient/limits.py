"""Bounds on every number a user gives: CLI options and the fields of plan files.

One table, read by the CLI's argument types (:mod:`reorient.commands._args`, which also
prints each bound in ``--help``) and by the plan-file reader (:mod:`reorient.plans.plan_schema`),
so that a value ``reorient plan`` accepts is one that ``validate``, ``report`` and
``simulate`` accept in the file it writes. Each bound is physical or a resource limit,
with its reason beside it:

==================  ===================  ==============================================
name                range                why
==================  ===================  ==============================================
segment_time        [0.05, 2] s          a segment of the paper's task takes 1 s; below
                                         0.3 s no plan is found (torque limits); above
                                         2 s validate's Hermite check rejects the plans
                                         (measured 1.1e-3 rad at 3 and 5 s, limit 1e-3)
r_max               [0, 0.1] m           the positional search ball; the hand's
                                         workspace is a few centimetres
phi_max_deg         [0, 180] deg         a rotation angle
goal_angle_deg      [0, 180] deg         a rotation angle
goal_axis           |component| <= 1e3   a direction (normalized; not all zero)
max_candidates      [1, 1e6]             about 1 ms of CONNECT per candidate
seed                [0, 2**63 - 1]       numpy's generators take any such integer
trials              [1, 10000]           bench trials
jobs                [1, 64]              worker processes
n_samples           [1, 1e6]             ``sample --n``: 72 MB of rotations at 1e6
hold_time           [0, 60] s            ``simulate --hold-time``
tolerance_deg       [0, 180] deg         an angle
simulated_time      (0, 300] s           plan duration + hold time of one simulation:
                                         0.5 ms steps, ~140 MB of reference at 300 s
==================  ===================  ==============================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Bound:
    """A closed (or half-open) interval for one number.

    Attributes:
        name: the quantity (used in messages).
        lo, hi: the interval's ends, in ``unit``.
        unit: SI unit or ``"deg"``; empty for counts.
        integer: the value must be an integer.
        lo_open: the lower end is excluded (``lo < value``).
    """

    name: str
    lo: float
    hi: float
    unit: str = ""
    integer: bool = False
    lo_open: bool = False

    def describe(self) -> str:
        """The interval as text, e.g. ``"in [0.05, 2] s"``."""
        unit = f" {self.unit}" if self.unit else ""
        kind = "an integer" if self.integer else "a number"
        left = "(" if self.lo_open else "["
        return f"{kind} in {left}{_fmt(self.lo)}, {_fmt(self.hi)}]{unit}"

    def contains(self, value: float) -> bool:
        """Whether ``value`` (a finite number; integers compared exactly) lies in the interval."""
        if not isinstance(value, int) and not math.isfinite(value):
            return False
        if self.integer and (not isinstance(value, int) and value != int(value)):
            return False
        above = value > self.lo if self.lo_open else value >= self.lo
        return above and value <= self.hi


def _fmt(x: float) -> str:
    if x == int(x) and abs(x) >= 1e6:
        exponent = math.log10(abs(x))
        if exponent == int(exponent):
            return f"1e{int(exponent)}"
        return str(int(x))
    return f"{x:g}"


#: Up to 2 s: longer segments fail validate's Hermite check of q against qd (1.1e-3 rad at 3 and
#: 5 s against its 1e-3 rad tolerance; issue 15), so the planner does not accept them.
SEGMENT_TIME = Bound("segment_time", 0.05, 2.0, "s")
R_MAX = Bound("r_max", 0.0, 0.1, "m")
PHI_MAX_DEG = Bound("phi_max_deg", 0.0, 180.0, "deg")
GOAL_ANGLE_DEG = Bound("goal_angle_deg", 0.0, 180.0, "deg")
GOAL_AXIS_COMPONENT = Bound("goal_axis component", -1e3, 1e3)
MAX_CANDIDATES = Bound("max_candidates", 1, 1_000_000, integer=True)
SEED = Bound("seed", 0, 2**63 - 1, integer=True)
TRIALS = Bound("trials", 1, 10_000, integer=True)
JOBS = Bound("jobs", 1, 64, integer=True)
N_SAMPLES = Bound("n", 1, 1_000_000, integer=True)
HOLD_TIME = Bound("hold_time", 0.0, 60.0, "s")
TOLERANCE_DEG = Bound("tolerance_deg", 0.0, 180.0, "deg")
SIMULATED_TIME = Bound("simulated time", 0.0, 300.0, "s", lo_open=True)
FRICTION_MARGIN = Bound("friction_margin", 0.0, 0.95)
MIN_NORMAL_FORCE_N = Bound("min_normal_force_N", 0.0, 1e4, "N")
NULLSPACE_GAIN = Bound("nullspace_gain", 0.0, 2.0)

#: Resource limits of a plan file (see :mod:`reorient.plans.plan_schema`).
MAX_PLAN_BYTES = 256 * 2**20
MAX_SAMPLES = 100_000
MAX_SUBGOALS = 1_001
MAX_TREE_NODES = MAX_CANDIDATES.hi + 1
#: Positions [m], joint angles [rad] and their rates in a plan file: far beyond any hand.
MAX_POSITION_M = 10.0
MAX_JOINT_ANGLE_RAD = 100.0
MAX_RATE = 1e6
#: Contact forces [N] and torques [N m].
MAX_FORCE = 1e6
