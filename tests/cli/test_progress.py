"""The compile notice of the CLI and the planner's warm-up of CONNECT's kernels."""

from __future__ import annotations

import io
import threading

import pytest

from reorient.commands._progress import with_compile_notice
from reorient.connect.local_planner import warm_up
from reorient.model.configuration import Configuration
from reorient.model.hand_model import HandModel


class _Signalling(io.StringIO):
    """A stream that tells when something was written to it."""

    def __init__(self) -> None:
        super().__init__()
        self.written = threading.Event()

    def write(self, text: str) -> int:
        self.written.set()
        return super().write(text)


def test_slow_work_gets_a_notice() -> None:
    """Work that lasts until the notice is printed (or 60 s): no timing race."""
    out = _Signalling()
    with_compile_notice(lambda: out.written.wait(60.0), out)
    assert out.written.is_set()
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
