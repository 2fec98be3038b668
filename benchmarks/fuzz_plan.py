"""The large fuzz profile of issue 15: hostile plan files and arguments against the CLI.

    .venv/bin/python benchmarks/fuzz_plan.py [--examples 200] [--seed S] [--commands ...]

Plans the paper's task (seed 2) once, then draws a fresh corpus (random seed unless given)
of mutated plan files (tests/fuzz_strategies.py: types, shapes, NaN/inf/huge values,
missing and extra keys, nesting, damaged text) for ``validate``, ``simulate`` and
``report``, and drawn values of numeric options of ``plan``, ``sample`` and ``simulate``.
Every run is checked against the CLI's contract (no traceback, exit 0/1/2, one stderr line
on 2, nothing left behind). Prints per command the exit codes, the contract violations
(with their first arguments), and the median and largest time of a run. Exit 1 if any case
broke the contract. Times are of this (shared) machine.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import random
import statistics
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import numpy as np  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import seed as hypothesis_seed  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from fuzz_strategies import check_contract, cli_number, mutated_plan_text, plan_paths  # noqa: E402
from reorient import so3  # noqa: E402
from reorient.model.configuration import initial_configuration  # noqa: E402
from reorient.model.hand_model import HandModel  # noqa: E402
from reorient.plans.plan_file import plan_to_dict  # noqa: E402
from reorient.search.subgoal_planner import PlannerParameters, Task, generate_subgoal  # noqa: E402

PLAN_SEED = 2


def real_plan() -> dict[str, Any]:
    """The paper's task planned with seed 2 (the tests' fixture plan)."""
    hand = HandModel.default()
    c_init = initial_configuration(hand)
    R_goal = so3.equivalent_axis_matrix(np.array([-0.5, 0.5, 0.5**0.5]), np.radians(30.0))
    task = Task(hand, c_init, R_goal, c_init.p_base_object.copy(), PlannerParameters())
    plan = generate_subgoal(task, np.random.default_rng(PLAN_SEED), seed=PLAN_SEED)
    assert plan.success
    return plan_to_dict(plan)


class Capture:
    """stdout and stderr of in-process runs, read and reset by calling it."""

    def __init__(self) -> None:
        self.out = io.StringIO()
        self.err = io.StringIO()

    def __call__(self) -> tuple[str, str]:
        out, err = self.out.getvalue(), self.err.getvalue()
        for buffer in (self.out, self.err):
            buffer.seek(0)
            buffer.truncate()
        return out, err


class Tally:
    """Exit codes, violations and times of one command's runs."""

    def __init__(self) -> None:
        self.codes: Counter[int] = Counter()
        self.violations: list[str] = []
        self.times: list[float] = []


def run_case(tally: Tally, argv: list[str], folder: Path, outputs: tuple[str, ...]) -> None:
    capture = Capture()
    started = time.perf_counter()
    try:
        with contextlib.redirect_stdout(capture.out), contextlib.redirect_stderr(capture.err):
            outcome = check_contract(argv, folder, capture, outputs, hang_seconds=600)
        tally.codes[outcome.code] += 1
    except AssertionError as exc:
        tally.violations.append(f"{' '.join(a[:60] for a in argv)[:200]}: {str(exc)[:300]}")
    except Exception as exc:  # noqa: BLE001 - a hang, or a bug in the harness
        tally.violations.append(f"{argv[:3]}: {exc.__class__.__name__}: {exc}"[:300])
    tally.times.append(time.perf_counter() - started)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else "")
    parser.add_argument("--examples", type=int, default=200, help="plan files per command")
    parser.add_argument("--options", type=int, default=200, help="drawn option values")
    parser.add_argument("--seed", type=int, default=None, help="corpus seed (default: random)")
    parser.add_argument("--commands", nargs="+", default=["validate", "simulate", "report"])
    args = parser.parse_args()
    corpus_seed = args.seed if args.seed is not None else random.SystemRandom().randrange(2**32)
    print(f"corpus seed {corpus_seed}; {args.examples} plan files per command, "
          f"{args.options} option values")  # fmt: skip
    base = real_plan()
    paths = plan_paths(base)
    root = Path(tempfile.mkdtemp(prefix="reorient-fuzz-"))
    counter = iter(range(10**9))
    tallies: dict[str, Tally] = {}
    common = settings(deadline=None, database=None,
                      suppress_health_check=list(HealthCheck))  # fmt: skip

    def fuzz_command(command: str, tally: Tally) -> None:
        @hypothesis_seed(corpus_seed)
        @settings(common, max_examples=args.examples)
        @given(text=mutated_plan_text(base, paths))
        def one(text: str) -> None:
            folder = root / f"case{next(counter)}"
            folder.mkdir()
            plan = folder / "plan.json"
            plan.write_text(text)
            extra = {"validate": [], "simulate": ["--out", str(folder / "sim.json")],
                     "report": ["--out", str(folder / "report"), "--no-simulate"]}[command]
            run_case(tally, [command, str(plan), *extra], folder, ("sim.json", "report"))

        one()

    for command in args.commands:
        tally = tallies.setdefault(command, Tally())
        fuzz_command(command, tally)
        print(f"  {command}: done", flush=True)

    good = root / "good.json"
    good.write_text(json.dumps(base))
    options = {"plan": ["--goal-angle", "--phi-max", "--r-max", "--segment-time", "--seed",
                        "--max-candidates"],
               "sample": ["--n", "--phi-max", "--seed"],
               "simulate": ["--tolerance-deg", "--hold-time"]}  # fmt: skip
    tally = tallies.setdefault("options", Tally())

    @hypothesis_seed(corpus_seed)
    @settings(common, max_examples=args.options)
    @given(command=st.sampled_from(sorted(options)), data=st.data())
    def option(command: str, data: st.DataObject) -> None:
        name = data.draw(st.sampled_from(options[command]))
        value = data.draw(cli_number)
        folder = root / f"case{next(counter)}"
        folder.mkdir()
        out = str(folder / "o")
        if command == "plan":
            limit = [] if name == "--max-candidates" else ["--max-candidates", "1"]
            argv = ["plan", *limit, name, value, "--out", out]
        elif command == "simulate":
            argv = ["simulate", str(good), name, value, "--out", out]
        else:
            argv = ["sample", "rotations", name, value, "--out", out]
        run_case(tally, argv, folder, ("o",))

    option()

    broken = 0
    print(f"\n{'command':<10} {'cases':>6} {'exit 0':>7} {'exit 1':>7} {'exit 2':>7} "
          f"{'broken':>7} {'median s':>9} {'max s':>7}")  # fmt: skip
    for name, t in tallies.items():
        n = len(t.times)
        print(f"{name:<10} {n:>6} {t.codes[0]:>7} {t.codes[1]:>7} {t.codes[2]:>7} "
              f"{len(t.violations):>7} {statistics.median(t.times):>9.2f} {max(t.times):>7.1f}")
        broken += len(t.violations)
    for name, t in tallies.items():
        for v in t.violations[:10]:
            print(f"BROKEN {name}: {v}")
    print(f"\n(times on this shared machine; temporary cases in {root})")
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
