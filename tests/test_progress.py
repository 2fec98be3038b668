"""The compile notice of the CLI and the planner's warm-up of CONNECT's kernels."""

from __future__ import annotations

import io
import time

import pytest

from reorient.commands._progress import with_compile_notice
from reorient.configuration import Configuration
from reorient.connect import warm_up
from reorient.hand_model import HandModel


def test_slow_work_gets_a_notice() -> None:
    out = io.StringIO()
    done: list[bool] = []
    with_compile_notice(lambda: (time.sleep(1.3), done.append(True)), out)
    assert done == [True]
    assert out.getvalue().startswith("compiling CONNECT's kernels")
    assert out.getvalue().count("\n") == 1


def test_fast_work_is_silent() -> None:
    out = io.StringIO()
    with_compile_notice(lambda: None, out)
    assert out.getvalue() == ""


def test_an_error_in_the_work_reaches_the_caller() -> None:
    def fail() -> None:
        raise ValueError("boom")

    with pytest.raises(ValueError, match="boom"):
        with_compile_notice(fail, io.StringIO())


def test_warm_up_runs_once_per_process(hand: HandModel, c_init: Configuration) -> None:
    warm_up(hand, c_init)  # compiled or loaded here, or earlier in the session
    assert warm_up(hand, c_init) == 0.0
