"""Every validity condition of a CONNECT segment, in one table.

:data:`CONDITIONS` is the one list of what a segment must satisfy, in the order CONNECT
checks it: a key, the condition, the stage that checks it, the :class:`FailureReason` a
violation gives, the measured quantity and its unit, the threshold (the
:class:`~reorient.connect.segments.ConnectSettings` field that holds it, or the model quantity),
the compiled kernel's failure code and metrics column, the key of
:attr:`ConnectResult.worst <reorient.connect.segments.ConnectResult.worst>` and why the condition
exists. Everything else reads it:

- the compiled kinematic kernel takes its failure codes from it
  (:mod:`reorient.connect.kinematic_kernel`);
- CONNECT maps the kernel's codes to failure reasons and fills ``ConnectResult.worst``
  from it (:mod:`reorient.connect.local_planner`), and ``Failure.condition`` looks a
  failure's row up;
- ``reorient validate`` names its checks and takes its tolerances from :data:`VALIDATION`
  (:mod:`reorient.plans.validation`);
- the tables of ``docs/connect.md`` are :func:`markdown` of it, and the table of
  ``docs/validate.md`` is :func:`validation_markdown` of :data:`VALIDATION` (a test keeps
  them equal; ``python -m reorient.connect.checks`` prints them).

This module imports nothing of the package but the error types, so that the compiled
kernels can read it at import time.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass


class FailureReason(enum.Enum):
    """Why a connection failed (the value is the text used in reports and plan files)."""

    CONTACT_LEFT_PLATE = "contact left plate"
    JOINT_RANGE = "joint range exceeded"
    SINGULAR = "J_A near singular"
    UNSOLVABLE = "eq. (6) not solvable"
    CONTACT_LOST = "contact lost"
    COLLISION = "collision"
    WORKSPACE = "object outside workspace"
    NO_FORCES = "no friction-feasible contact forces"
    TORQUE_LIMIT = "torque limit"
    UNRESOLVED_STEP = "step unresolved after the last halving"


#: Stages, in the order a segment goes through them.
KINEMATIC = "kinematic (every sample)"
BETWEEN = "between samples"
DYNAMIC = "dynamic (every sample, after a valid kinematic pass)"
STAGES = (KINEMATIC, BETWEEN, DYNAMIC)


@dataclass(frozen=True)
class Condition:
    """One validity condition of a segment.

    Attributes:
        key: stable identifier (``"joint_range"``).
        number: its number in the docs' tables (``"1"``, ``"1b"``).
        condition: what must hold, in words.
        stage: one of :data:`STAGES`.
        reason: the failure a violation gives.
        metric: the quantity measured.
        unit: its unit ("" for a ratio).
        threshold: the threshold in words; ``{field}`` is replaced by the default of that
            :class:`~reorient.connect.segments.ConnectSettings` field.
        setting: the ConnectSettings field holding the threshold, or None when the model
            gives it (joint ranges, torque limits, friction).
        code: the compiled kinematic kernel's failure code, 0 when another stage checks it.
        metric_column: column of the kernel's per-sample metrics record, -1 when none.
        worst: key of ``ConnectResult.worst`` (the worst value over the samples), or None.
        worst_is_max: whether the worst value is the largest (else the smallest).
        why: why the condition exists and how the threshold was chosen.
    """

    key: str
    number: str
    condition: str
    stage: str
    reason: FailureReason
    metric: str
    unit: str
    threshold: str
    setting: str | None
    code: int
    metric_column: int
    worst: str | None
    worst_is_max: bool
    why: str


CONDITIONS: tuple[Condition, ...] = (
    Condition(
        "joint_range", "1", "every joint inside its range", KINEMATIC, FailureReason.JOINT_RANGE,
        "largest excess of a joint over its range", "rad",
        "the model's joint ranges (`hand.joint_range`, the paper's hand: docs/model.md); "
        "no margin", None, 1, 0, "joint_range_excess_rad", True,
        "hardware limits of the model",
    ),
    Condition(
        "finger_edge", "2", "the contact point stays on its finger surface", KINEMATIC,
        FailureReason.CONTACT_LEFT_PLATE,
        "smallest distance of a contact to its finger surface's edge (a plate's rectangle, "
        "a capsule's or an ellipsoid's usable patch)", "m",
        "`plate_margin` = {plate_margin} m inside the edge", "plate_margin", 2, 1,
        "plate_edge_distance_m", False,
        "a contact at the very edge has no room left for the next segment nor for tracking "
        "errors",
    ),
    Condition(
        "condition_J_A", "3", "J_A well conditioned", KINEMATIC, FailureReason.SINGULAR,
        "cond(J_A), from the eigenvalues of J_A^T J_A (relative error about eps cond^2, "
        "4e-12 at 200)", "",
        "`cond(J_A) < max_condition` = {max_condition}", "max_condition", 3, 2,
        "condition_J_A", True,
        "J_A^# amplifies errors by cond; at the paper's C_init cond = 5.74",
    ),
    Condition(
        "eq6_residual", "4", "eq. (6) solvable", KINEMATIC, FailureReason.UNSOLVABLE,
        "residual max |J_A theta_dot - G_A^T V_O|", "m/s",
        "`residual_tolerance` = {residual_tolerance} m/s", "residual_tolerance", 4, 3,
        "eq6_residual", True,
        "with a sliding contact J_A has fewer rows than joints and is solved in least "
        "squares; a residual means the object motion cannot be followed",
    ),
    Condition(
        "contact_gap", "5", "contact kept", KINEMATIC, FailureReason.CONTACT_LOST,
        "normal gap or penetration before the drift correction", "m",
        "`gap_tolerance` = {gap_tolerance} m; a step that drifts farther (or over which "
        "theta_dot changes by more than `max_qd_change` = {max_qd_change} rad/s) is first "
        "redone in halves, up to `max_halvings` = {max_halvings} times, and its half steps "
        "are checked and recorded", "gap_tolerance", 5, 4, "gap_before_correction_m", True,
        "beyond RK4's error a gap means the integration is not following the contact",
    ),
    Condition(
        "contact_tangent", "5c", "a curved fingertip's contact on both surfaces", KINEMATIC,
        FailureReason.CONTACT_LOST, "normal gap after the drift correction", "m",
        "`tangency_tolerance` = {tangency_tolerance} m, after up to 3 more Newton steps of "
        "the correction (a plate's one step is not checked)", "tangency_tolerance", 5, -1,
        None, True,
        "one linearized correction leaves a gap of about kappa gap^2 on a curved tip (8e-9 m "
        "for a 12 mm capsule at a 1e-5 m gap); validate checks contacts on both surfaces",
    ),
    Condition(
        "workspace", "6", "object inside the positional workspace", KINEMATIC,
        FailureReason.WORKSPACE, "distance of the object's centre from the workspace centre",
        "m",
        "`workspace_radius` = {workspace_radius} m about `workspace_center` (the planner "
        "sets x_init; None: the segment's start)", "workspace_radius", 6, -1, None, True,
        "the paper's positional subgoals live in a ball of r_max = 0.03 m around x_init; with "
        "`workspace_center=None` the centre is the segment's start position (test "
        "`test_default_workspace_is_a_ball_about_the_start`)",
    ),
    Condition(
        "collision", "7", "no other contact", KINEMATIC, FailureReason.COLLISION,
        "MuJoCo's mj_geomDistance of every checked geom pair (hand.checked_geom_pairs, all "
        "but the finger-object contacts)", "m",
        "a pair at distance <= `collision_margin` = {collision_margin} m (touching or "
        "penetrating) fails; pairs whose bounding spheres are farther apart are skipped; "
        "every `collision_every` = {collision_every} steps and at the end",
        "collision_margin", 7, -1, None, False,
        "MuJoCo's collision detection on links, fingertips and the object; the same pairs "
        "and distances as hand.unexpected_contacts",
    ),
    Condition(
        "joint_range_between", "1b", "every joint inside its range between samples", BETWEEN,
        FailureReason.JOINT_RANGE,
        "exact extrema of each joint's cubic Hermite interpolant of (theta, theta_dot)", "rad",
        "the model's joint ranges (`between_samples` = {between_samples})", "between_samples",
        1, -1, None, True,
        "validate integrates and simulate tracks the same interpolant; the extrema are the "
        "roots in (0, 1) of its derivative",
    ),
    Condition(
        "collision_between", "7b", "no other contact between samples", BETWEEN,
        FailureReason.COLLISION,
        "mj_geomDistance at sub-samples of each step, less both geoms' motion bounds over the "
        "stretch each sub-sample stands for (reorient.connect.clearance)", "m",
        "every instant proven farther apart than `collision_margin`: each sub-sample (no joint "
        "moves more than `between_resolution` = {between_resolution} rad between two, at most "
        "64 per step) proves the stretch to its neighbours' midpoints by distance > margin + "
        "motion + 1e-6 m, else it is narrowed about the sub-sample and the stretches beside it "
        "are proven from their midpoints, until proven or a pair at distance <= margin is "
        "found; a pair within 1e-6 m of the margin, or not proven after 16 halvings (or 1024 "
        "added windows in a step), fails as unresolved", "between_resolution", 7, -1, None,
        False,
        "a link can dip into the object between two clear samples (0.42 mm measured), and two "
        "plates into each other between two clear sub-samples (59 um measured)",
    ),
    Condition(
        "step_resolved", "5b", "the step resolves the motion", BETWEEN,
        FailureReason.UNRESOLVED_STEP,
        "change of theta_dot over the finest step", "rad/s",
        "<= `max_qd_change` = {max_qd_change} rad/s after `max_halvings` = {max_halvings} "
        "halvings (`strict_steps` = {strict_steps})", "strict_steps", 8, -1, None, True,
        "a step still refined after the last halving would otherwise be accepted silently",
    ),
    Condition(
        "contact_forces", "8", "friction-feasible contact forces exist for the required "
        "wrench w = M_O Vdot_O + h_O (eq. (11))", DYNAMIC, FailureReason.NO_FORCES,
        "least normal force of the least-norm solution of the force QP", "N",
        "rolling: the Coulomb cone (7) with mu = (1 - `friction_margin`) mu_model "
        "(`friction_margin` = {friction_margin} here, 0.4 in `reorient plan`) through an "
        "inscribed 16-facet pyramid; sliding: eq. (8); every normal force >= "
        "`min_normal_force` = {min_normal_force} N (and `normal_force_ratio` x the weight); "
        "verified against the exact cone to 1e-8", "friction_margin", 0, -1,
        "min_normal_force_N", False,
        "least-norm forces, the paper's QP [10]; docs/contact_forces.md",
    ),
    Condition(
        "torque_limit", "9", "joint torques within the actuator limits", DYNAMIC,
        FailureReason.TORQUE_LIMIT, "largest |tau_j| / torque limit_j", "",
        "<= 1 with the model's torque limits (`hand.torque_limit`: actuator force ranges, "
        "or --torque-limit)", None, 0, -1, "torque_ratio", True,
        "tau = M_H theta_ddot + h_H - tau_H (eqs. (10), (12)) plus passive joint torques",
    ),
    Condition(
        "hermite_rule", "10", "the samples resolve q = integral of qd", DYNAMIC,
        FailureReason.UNRESOLVED_STEP,
        "largest |q1 - q0 - h (qd0 + qd1) / 2 - h^2 (qdd0 - qdd1) / 12| over consecutive "
        "samples (the cubic Hermite rule)", "rad",
        "`hermite_tolerance` = {hermite_tolerance} rad, validate's tolerance",
        "hermite_tolerance", 0, -1, "hermite_residual_rad", True,
        "validate checks the same rule on the plan file; a steep null-space objective once "
        "changed theta_dot faster than the samples resolve, in segments CONNECT accepted and "
        "validate refused (the paper's task: at most 2.8e-4 rad in every segment of seeds 0-5)",
    ),
)


@dataclass(frozen=True)
class ValidationCheck:
    """One check of ``reorient validate`` on a plan file.

    Attributes:
        key: stable identifier.
        name: the name printed in validate's table.
        tolerance: the largest allowed value of the checked quantity (in ``unit``).
        unit: its unit.
        how: how it is computed, for the docs.
    """

    key: str
    name: str
    tolerance: float
    unit: str
    how: str


#: The checks of ``reorient validate`` with their tolerances, in the order printed
#: (reorient.plans.validation, which derives each tolerance in its module docstring; the report
#: shows the same results). ``{reserve}`` (1 - the plan's friction margin) and ``{f_min}``
#: (its least normal force [N]) in a name are filled in from the plan.
VALIDATION: tuple[ValidationCheck, ...] = (
    ValidationCheck("start_pose", "start pose = C_init", 1e-12, "rad|m",
                    "first sample against the task's R_init, x_init, q_init (copied poses: "
                    "rounding of 17 written digits)"),
    ValidationCheck("goal_pose", "goal pose reached", 1e-12, "rad|m",
                    "last sample against the task's R_goal, x_goal"),
    ValidationCheck("subgoals", "segments start and end at the subgoals", 1e-12, "rad|m",
                    "each segment's first and last sample against the file's chain of "
                    "subgoals"),
    ValidationCheck("trajectory_fit", "object follows eq. (13): cubic fit residual", 1e-12,
                    "rad|m", "residual of least-squares cubics in time fitted to the object's "
                    "poses of each segment (log(R_k^T R) charts): eq. (13)'s time law is "
                    "cubic, so rounding only"),
    ValidationCheck("rest", "object at rest at the subgoals", 1e-10, "m/s|rad/s",
                    "the fitted object twist at every segment's ends (eq. (13): d'(0) = "
                    "d'(dT) = 0)"),
    ValidationCheck("grid", "sample times on the segment grid", 1e-9, "s",
                    "local times start at 0, end at dT and hold every regular step"),
    ValidationCheck("hermite", "q = integral of qd (Hermite)", 1e-3, "rad",
                    "cubic Hermite rule between consecutive samples (its own error "
                    "h^5 q^(5) / 720, measured 3e-4 rad)"),
    ValidationCheck("qdd", "qdd = d^2/dt^2 of the joint path (q, qd)", 1.0, "rad/s^2",
                    "qdd at every sample against the second derivative of the quintic "
                    "Hermite interpolant of (q, qd) at it and its neighbours, qdd unused (error "
                    "h^4 |q^(6)| / 360, at a segment's end / 90; measured <= 0.19 rad/s^2 on "
                    "the paper's hand, 0.47 on Allegro's)"),
    ValidationCheck("on_object", "contact on the object surface |distance|", 1e-9, "m",
                    "contact point to the object geom's surface (its implicit equation); "
                    "CONNECT re-projects contacts to 1e-12 m"),
    ValidationCheck("on_finger", "contact on the finger surface |distance|", 1e-9, "m",
                    "contact point to the finger geom's surface (a plate: its face plane)"),
    ValidationCheck("plate", "contact inside plate (excess)", 1e-9, "m",
                    "contact point beyond a plate face's rectangle"),
    ValidationCheck("tangency", "plate tangency |distance| (mj_geomDistance)", 1e-6, "m",
                    "MuJoCo's distance of each contact pair: its convex solver's "
                    "ccd_tolerance; VALIDATION_EXACT_TANGENCY where MuJoCo's distance is "
                    "closed-form (plates on a sphere)"),
    ValidationCheck("normals", "surface normals opposite at the contact", 1e-6, "rad",
                    "angle between the object's normal and the finger's reversed normal"),
    ValidationCheck("rolling", "rolling: material points move together", 1e-8, "m/s",
                    "|v_O + omega_O x (p - x_O) - J_p qd| with the twist differentiated from "
                    "the poses (CONNECT's residual_tolerance)"),
    ValidationCheck("arc_length", "rolling: equal arc lengths on object and finger", 1e-3, "m",
                    "per sample interval, the contact path's length on the object against on "
                    "the finger; bound |J_p| times this [rad] (the Hermite check's accuracy "
                    "of the joint path between samples) + 1e-9 m"),
    ValidationCheck("spin", "spin about the contact normal (free in eq. (5))", math.inf,
                    "rad/s", "relative angular velocity about the normal: reported, not "
                    "bounded (eq. (5)'s rolling contact constrains the velocity only)"),
    ValidationCheck("balance", "object force balance eq. (11)", 1e-8, "N|N m",
                    "sum of contact wrenches - (M_O Vdot + h_O) with the differentiated "
                    "twist; times max(1, largest |f|), the force solver's acceptance"),
    ValidationCheck("cone", "friction cone |f_t| - {reserve} mu f_n", 1e-8, "N",
                    "eq. (7) with the plan's friction margin s; times max(1, largest |f|)"),
    ValidationCheck("normal", "pushing contact -f_n", 0.0, "N",
                    "normal force along the finger's outward normal"),
    ValidationCheck("f_min", "normal force margin {f_min} N - f_n", 1e-8, "N",
                    "the plan's task.min_normal_force_N; times max(1, largest |f|)"),
    ValidationCheck("torque_err", "torques = MuJoCo inverse dynamics", 1e-9, "N m",
                    "file torques against mj_inverse with the contact forces (two paths "
                    "through one model: rounding)"),
    ValidationCheck("torque_ratio", "torque / limit", 1.0, "",
                    "largest |tau| / actuator limit"),
    ValidationCheck("joint", "joint range excess", 0.0, "rad", "q beyond the joints' ranges"),
    ValidationCheck("joint_between", "joint range excess between samples", 0.0, "rad",
                    "exact extrema of each joint's cubic Hermite interpolant of (q, qd) over "
                    "every interval (the roots of its derivative)"),
    ValidationCheck("collision", "other collisions", 0.0, "",
                    "contacts other than the planned ones (MuJoCo's mj_collision)"),
    ValidationCheck("collision_between", "geoms apart between samples: {clearance} m - distance",
                    0.0, "m", "conservative advancement of every checked pair along the Hermite "
                    "joint path and eq. (13): a pair at distance d is measured again after "
                    "(d - clearance) / V, V a configuration-independent bound on its points' "
                    "approach speed (mj_geomDistance; bounding spheres where they suffice)"),
)
#: validate's tangency tolerance where MuJoCo's distance is closed-form (box on sphere) [m].
VALIDATION_EXACT_TANGENCY = 1e-9
#: validate's least distance of any checked geom pair between samples [m]: MuJoCo's convex
#: solver tolerance (``opt.ccd_tolerance``), so that its error cannot hide a touching pair.
VALIDATION_CLEARANCE = 1e-6

_BY_KEY = {c.key: c for c in CONDITIONS}
_BY_REASON: dict[FailureReason, Condition] = {}
for _c in CONDITIONS:  # the first row of a reason is its main one (1 before 1b)
    _BY_REASON.setdefault(_c.reason, _c)
_BY_CODE: dict[int, FailureReason] = {c.code: c.reason for c in CONDITIONS if c.code}
_VALIDATION_BY_KEY = {v.key: v for v in VALIDATION}


def condition(key: str) -> Condition:
    """The row of ``key`` (``KeyError`` naming the keys that exist)."""
    try:
        return _BY_KEY[key]
    except KeyError:
        raise KeyError(f"no condition {key!r}; expected one of {', '.join(_BY_KEY)}") from None


def for_reason(reason: FailureReason) -> Condition:
    """The (main) condition whose violation gives ``reason``."""
    return _BY_REASON[reason]


def reason_of_code(code: int) -> FailureReason:
    """The failure reason of the kinematic kernel's failure ``code``."""
    return _BY_CODE[code]


def code(key: str) -> int:
    """The kinematic kernel's failure code of condition ``key``."""
    value = condition(key).code
    if value == 0:
        raise KeyError(f"condition {key!r} is not checked by the kinematic kernel")
    return value


def validation_check(key: str) -> ValidationCheck:
    """The validate check of ``key`` (``KeyError`` naming the keys that exist)."""
    try:
        return _VALIDATION_BY_KEY[key]
    except KeyError:
        keys = ", ".join(_VALIDATION_BY_KEY)
        raise KeyError(f"no validation check {key!r}; expected one of {keys}") from None


def kernel_metrics() -> tuple[Condition, ...]:
    """The conditions whose value the kernel records per sample, by metrics column."""
    rows = [c for c in CONDITIONS if c.metric_column >= 0]
    return tuple(sorted(rows, key=lambda c: c.metric_column))


def markdown(stage: str) -> str:
    """The docs' table of the conditions of ``stage``, thresholds with the defaults filled in."""
    from dataclasses import asdict

    from reorient.connect.segments import ConnectSettings

    defaults = asdict(ConnectSettings())
    lines = [
        "| # | condition | failure reason | metric | threshold (default) | why |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for c in CONDITIONS:
        if c.stage != stage:
            continue
        unit = f" [{c.unit}]" if c.unit else ""
        threshold = c.threshold.format(**defaults)
        lines.append(f"| {c.number} | {c.condition} | `{c.reason.value}` | {c.metric}{unit} "
                     f"| {threshold} | {c.why} |")  # fmt: skip
    return "\n".join(lines)


def doc_block(stage: str) -> str:
    """The table of ``stage`` as it stands in docs/connect.md, between its markers."""
    return (f"<!-- conditions: {stage} (generated: python -m reorient.connect.checks) -->\n"
            f"{markdown(stage)}\n<!-- end conditions -->")  # fmt: skip


#: How the plan-dependent fields of a validate check's name read in the docs.
_NAME_FIELDS = {"reserve": "(1 - s)", "f_min": "f_min", "clearance": f"{VALIDATION_CLEARANCE:g}"}


def validation_markdown() -> str:
    """The docs' table of ``reorient validate``'s checks, in the order printed."""
    lines = ["| key | check | tolerance | how |", "| --- | --- | --- | --- |"]
    for v in VALIDATION:
        unit = f" {v.unit}" if v.unit else ""
        cells = (f"`{v.key}`", v.name.format(**_NAME_FIELDS), f"{v.tolerance:g}{unit}", v.how)
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines)


def validation_doc_block() -> str:
    """The table of validate's checks as it stands in docs/validate.md, between its markers."""
    return (f"<!-- validation checks (generated: python -m reorient.connect.checks) -->\n"
            f"{validation_markdown()}\n<!-- end validation checks -->")  # fmt: skip


def _main() -> None:  # pragma: no cover - a documentation helper
    for stage in STAGES:
        print(doc_block(stage))
        print()
    print(validation_doc_block())


if __name__ == "__main__":  # pragma: no cover
    _main()
