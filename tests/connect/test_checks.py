"""The one table of validity conditions (reorient.connect.checks) and everything that reads it.

The table is only worth having if the kernel, CONNECT's results and the docs really follow
it: each test here would fail if one of them kept its own copy and the two drifted apart
(a kernel code, a metrics column, a threshold field, a docs row).
"""

from __future__ import annotations

import ast
import math
import string
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from reorient.connect import checks
from reorient.connect import kinematic_kernel as kk
from reorient.connect.checks import CONDITIONS, FailureReason
from reorient.connect.local_planner import connect
from reorient.connect.segments import ConnectSettings
from reorient.model.configuration import Configuration
from reorient.model.hand_model import HandModel

ROOT = Path(__file__).resolve().parents[2]
SETTINGS = {f.name for f in fields(ConnectSettings)}


def test_every_failure_reason_has_a_condition_and_every_code_one_reason() -> None:
    assert {c.reason for c in CONDITIONS} == set(FailureReason)
    assert len({c.key for c in CONDITIONS}) == len(CONDITIONS)
    for c in CONDITIONS:
        assert c.stage in checks.STAGES
        if c.code:
            assert checks.reason_of_code(c.code) is c.reason
    codes = {c.code: {d.reason for d in CONDITIONS if d.code == c.code} for c in CONDITIONS}
    assert all(len(reasons) == 1 for code, reasons in codes.items() if code)


def test_the_kernel_codes_are_the_tables() -> None:
    pairs = {
        "joint_range": kk.F_JOINT_RANGE, "finger_edge": kk.F_LEFT_PLATE,
        "condition_J_A": kk.F_SINGULAR, "eq6_residual": kk.F_UNSOLVABLE,
        "contact_gap": kk.F_CONTACT_LOST, "workspace": kk.F_WORKSPACE,
        "collision": kk.F_COLLISION, "step_resolved": kk.F_UNRESOLVED,
    }  # fmt: skip
    assert {key: checks.code(key) for key in pairs} == pairs
    assert kk.N_METRICS == len(checks.kernel_metrics())
    assert [c.metric_column for c in checks.kernel_metrics()] == list(range(kk.N_METRICS))


def test_thresholds_name_settings_that_exist() -> None:
    for c in CONDITIONS:
        if c.setting is not None:
            assert c.setting in SETTINGS, c.key
        named = {name for _, name, _, _ in string.Formatter().parse(c.threshold) if name}
        assert named <= SETTINGS, (c.key, named - SETTINGS)


def test_docs_tables_are_the_table() -> None:
    """docs/connect.md holds exactly the generated tables (`python -m reorient.connect.checks`)."""
    text = (ROOT / "docs" / "connect.md").read_text()
    for stage in checks.STAGES:
        assert checks.doc_block(stage) in text, f"docs/connect.md: regenerate the {stage} table"


def test_lookups_name_what_exists() -> None:
    with pytest.raises(KeyError, match="expected one of joint_range"):
        checks.condition("joint_rnage")
    with pytest.raises(KeyError, match="not checked by the kinematic kernel"):
        checks.code("torque_limit")
    assert checks.validation_check("rolling").unit == "m/s"


def test_connect_and_dynamics_do_not_import_each_other() -> None:
    """The result types live in reorient.connect.segments; dynamics needs nothing of connect."""
    pairs = (
        ("dynamics", "reorient.connect.local_planner"),
        ("segments", "reorient.connect.local_planner"),
        ("segments", "reorient.connect.dynamics"),
        ("checks", "reorient.connect.local_planner"),
    )
    for module, other in pairs:
        tree = ast.parse((ROOT / "src" / "reorient" / "connect" / f"{module}.py").read_text())
        imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
        imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        assert other not in imported, f"{module} imports {other}"


def _rolling_segment(hand: HandModel, c_init: Configuration) -> tuple[float, ...]:
    R = c_init.R_base_object @ Rotation.from_rotvec([0.0, 0.25, 0.1]).as_matrix()
    return tuple(R.ravel()) + tuple(c_init.p_base_object + np.array([0.004, -0.003, 0.002]))


def test_worst_values_are_the_conditions_measured_on_the_samples(
    hand: HandModel, c_init: Configuration
) -> None:
    """ConnectResult.worst has one entry per table row with a worst key, and each value is
    the row's metric recomputed from the samples (a column mix-up would show)."""
    pose = _rolling_segment(hand, c_init)
    R, x = np.array(pose[:9]).reshape(3, 3), np.array(pose[9:])
    result = connect(hand, c_init, R, x)
    assert result.success, result.failure
    expected_keys = {c.worst for c in CONDITIONS if c.worst is not None}
    assert set(result.worst) == expected_keys
    lo, hi = hand.joint_range[:, 0], hand.joint_range[:, 1]
    q = result.samples.q
    excess = float(np.max(np.maximum(lo - q, q - hi)))
    assert result.worst["joint_range_excess_rad"] == pytest.approx(excess, abs=1e-15)
    assert excess < 0.0  # a valid segment stays inside: the worst excess is negative
    assert result.worst["condition_J_A"] < ConnectSettings().max_condition
    assert result.worst["plate_edge_distance_m"] > ConnectSettings().plate_margin
    assert 0.0 < result.worst["torque_ratio"] <= 1.0
    tau = result.samples.torques
    assert tau is not None
    assert result.worst["torque_ratio"] == pytest.approx(
        float(np.max(np.abs(tau) / hand.torque_limit)), rel=1e-12
    )


def test_a_failure_names_its_row(hand: HandModel, c_init: Configuration) -> None:
    """20 deg about x folds a joint 3 below its limit (tests/connect/test_connect.py): the failure's
    condition is the joint-range row, whose threshold is the model's (no setting)."""
    R = c_init.R_base_object @ Rotation.from_rotvec([math.radians(20.0), 0, 0]).as_matrix()
    result = connect(hand, c_init, R, c_init.p_base_object)
    assert result.failure is not None
    assert result.failure.condition.key == "joint_range"
    assert result.failure.condition.setting is None
    assert result.worst["joint_range_excess_rad"] > 0.0



def test_the_validate_docs_table_is_the_table() -> None:
    """docs/validate.md holds exactly the generated table of validate's checks."""
    text = (ROOT / "docs" / "validate.md").read_text()
    assert checks.validation_doc_block() in text, "docs/validate.md: regenerate the table"
    assert text.count("| `") >= len(checks.VALIDATION)
