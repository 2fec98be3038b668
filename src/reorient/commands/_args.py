"""Argument types shared by subcommands: each rejects bad values with a one-line message.

Numeric options take their bounds from :mod:`reorient.limits` (one table for the CLI and
the plan-file reader) through :func:`bounded`, which also writes the bound into the
option's help (:func:`help_with`). Values are checked by argparse, before any work starts.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from reorient import limits
from reorient.limits import Bound


def _number(text: str, integer: bool) -> float | int:
    try:
        if integer:
            if len(text.strip().lstrip("+-")) > 30:
                raise argparse.ArgumentTypeError(f"expected an integer, got {text[:40]!r}...")
            return int(text)
        return float(text)
    except ValueError:
        kind = "an integer" if integer else "a number"
        raise argparse.ArgumentTypeError(f"expected {kind}, got {text[:40]!r}") from None


def bounded(bound: Bound) -> Callable[[str], float | int]:
    """An argparse ``type`` accepting exactly the numbers of ``bound``."""

    def parse(text: str) -> float | int:
        value = _number(text, bound.integer)
        if not bound.contains(value):
            shown = value if bound.integer else f"{value:g}"
            raise argparse.ArgumentTypeError(f"must be {bound.describe()}, got {shown}")
        return value

    parse.__name__ = bound.name.replace(" ", "_")
    return parse


def help_with(text: str, bound: Bound) -> str:
    """``text`` followed by the bound, e.g. ``"duration dT (default 1 s); 0.05 to 10 s"``."""
    return f"{text}; {bound.describe()}"


def positive_int(text: str) -> int:
    """An integer >= 1 (no upper bound: prefer :func:`bounded`)."""
    value = _number(text, True)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return int(value)


def finite_float(text: str) -> float:
    """A finite float."""
    value = float(_number(text, False))
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text[:40]!r}")
    return value


def nonnegative_float(text: str) -> float:
    """A finite float >= 0."""
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value:g}")
    return value


def stage_angle(text: str) -> float:
    """``--stage-angle``: degrees > 0, or ``inf`` for one tree per goal."""
    if text.strip().lower() in ("inf", "infinity"):
        return math.inf
    value = finite_float(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0 degrees or inf, got {value:g}")
    return value


def positive_float(text: str) -> float:
    """A finite float > 0."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {value:g}")
    return value


#: The bounded types of the table in :mod:`reorient.limits`.
angle_deg = bounded(Bound("angle", 0.0, 180.0, "deg"))
seed = bounded(limits.SEED)
segment_time = bounded(limits.SEGMENT_TIME)
r_max = bounded(limits.R_MAX)
phi_max_deg = bounded(limits.PHI_MAX_DEG)
goal_angle_deg = bounded(limits.GOAL_ANGLE_DEG)
goal_axis_component = bounded(limits.GOAL_AXIS_COMPONENT)
max_candidates = bounded(limits.MAX_CANDIDATES)
trials = bounded(limits.TRIALS)
jobs = bounded(limits.JOBS)
n_samples = bounded(limits.N_SAMPLES)
hold_time = bounded(limits.HOLD_TIME)
tolerance_deg = bounded(limits.TOLERANCE_DEG)
