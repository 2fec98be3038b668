"""Fuzz tests of the CLI's contract on hostile plan files and arguments (issue 15).

The small profile of ``make test``: a few dozen mutated copies of the real plan of the
paper's task against ``validate``, ``simulate`` and ``report``, and drawn values of every
numeric option of ``plan``, ``sample`` and ``simulate``. Each run must keep the contract of
:func:`fuzz_strategies.check_contract` (no traceback, exit 0/1/2, one stderr line on 2,
nothing left behind). The examples are derandomized (the same every run); the larger,
random profile is ``benchmarks/fuzz_plan.py``.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fuzz_strategies import check_contract, cli_number, mutated_plan_text, plan_paths

_counter = itertools.count()


def _settings(examples: int) -> settings:
    return settings(
        max_examples=examples,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                               HealthCheck.data_too_large],  # fmt: skip
    )


@pytest.fixture(scope="module")
def base(paper_plan_path: Path) -> dict[str, Any]:
    """The real plan's JSON (not to be changed)."""
    return json.loads(paper_plan_path.read_text())  # type: ignore[no-any-return]


def _folder(factory: pytest.TempPathFactory) -> Path:
    return factory.mktemp(f"fuzz{next(_counter)}")


def _case(
    factory: pytest.TempPathFactory, text: str, capsys: pytest.CaptureFixture[str],
    command: str, extra: list[str] | None = None, outputs: tuple[str, ...] = (),
) -> int:  # fmt: skip
    folder = _folder(factory)
    path = folder / "plan.json"
    path.write_text(text)
    argv = [command, str(path), *(extra or [])]
    argv = [a.replace("{folder}", str(folder)) for a in argv]
    outcome = check_contract(argv, folder, lambda: capsys.readouterr(), outputs)
    return outcome.code


def test_validate_keeps_the_contract_on_mutated_plans(
    base: dict[str, Any], tmp_path_factory: pytest.TempPathFactory,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    paths = plan_paths(base)
    codes: list[int] = []

    @_settings(80)
    @given(text=mutated_plan_text(base, paths))
    def run(text: str) -> None:
        codes.append(_case(tmp_path_factory, text, capsys, "validate"))

    run()
    assert 2 in codes  # the mutations reach the reader ...
    assert len(set(codes)) >= 2  # ... and some get past it


def test_simulate_keeps_the_contract_on_mutated_plans(
    base: dict[str, Any], tmp_path_factory: pytest.TempPathFactory,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    paths = plan_paths(base)

    @_settings(8)
    @given(text=mutated_plan_text(base, paths))
    def run(text: str) -> None:
        _case(tmp_path_factory, text, capsys, "simulate", ["--out", "{folder}/sim.json"],
              ("sim.json",))  # fmt: skip

    run()


def test_report_keeps_the_contract_on_mutated_plans(
    base: dict[str, Any], tmp_path_factory: pytest.TempPathFactory,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    paths = plan_paths(base)

    @_settings(6)
    @given(text=mutated_plan_text(base, paths))
    def run(text: str) -> None:
        _case(tmp_path_factory, text, capsys, "report",
              ["--out", "{folder}/report", "--no-simulate"], ("report",))  # fmt: skip

    run()


OPTIONS = {
    "plan": ["--goal-angle", "--phi-max", "--r-max", "--segment-time", "--seed"],
    "sample rotations": ["--n", "--phi-max", "--seed"],
    "simulate": ["--tolerance-deg", "--hold-time"],
}


def test_numeric_options_keep_the_contract(
    paper_plan_path: Path, tmp_path_factory: pytest.TempPathFactory,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    """A drawn value for one option: exit 2 in one line, or a run that works (small work)."""

    @_settings(50)
    @given(command=st.sampled_from(sorted(OPTIONS)), data=st.data())
    def run(command: str, data: st.DataObject) -> None:
        option = data.draw(st.sampled_from(OPTIONS[command]))
        value = data.draw(cli_number)
        folder = _folder(tmp_path_factory)
        if command == "plan":
            argv = ["plan", "--max-candidates", "1", option, value, "--out", str(folder / "o")]
        elif command == "simulate":
            if option == "--hold-time" and _between(value, 1.0, 60.0):
                value = "1"  # accepted, but a long hold only makes the run slow
            argv = ["simulate", str(paper_plan_path), option, value, "--out", str(folder / "o")]
        else:
            argv = ["sample", "rotations", option, value, "--out", str(folder / "o")]
        check_contract(argv, folder, lambda: capsys.readouterr(), ("o",))

    run()


def _between(text: str, lo: float, hi: float) -> bool:
    try:
        return lo < float(text) <= hi
    except ValueError:
        return False
