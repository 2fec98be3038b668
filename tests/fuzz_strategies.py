"""Hostile inputs for the fuzz tests and ``benchmarks/fuzz_plan.py`` (issue 15).

Hypothesis strategies that mutate a real plan file (types, shapes, NaN/inf/huge values,
missing and extra keys, nesting, raw text damage) and draw CLI argument values, plus
:func:`check_contract`, the CLI's contract for one run: no uncaught exception (the console
script's traceback), exit code 0, 1 or 2, exactly one line on stderr and nothing on stdout
on 2, and no file left behind but the outputs asked for.
"""

from __future__ import annotations

import json
import math
import os
import signal
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hypothesis import strategies as st

from reorient import cli

Path_ = tuple[Any, ...]

#: Numbers a hostile file likes: huge, tiny, special, integers beyond int64, booleans.
SPECIAL_NUMBERS = [0, -1, 1, 2**31, 2**63, 2**64, 10**30, -(10**30), 0.0, -0.0, 1e-300, 1e300,
                   -1e300, 1e308, math.nan, math.inf, -math.inf, 0.5, 1e-9, 3.0]  # fmt: skip

json_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**40), max_value=10**40),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(SPECIAL_NUMBERS),
    st.text(max_size=12),
)
json_value = st.recursive(
    json_leaf,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner,
                                                                 max_size=4),  # fmt: skip
    max_leaves=12,
)


def plan_paths(data: Any, prefix: Path_ = ()) -> list[Path_]:
    """Paths of every key and a few list items (first, second, middle, last) of a plan."""
    out: list[Path_] = [prefix] if prefix else []
    if isinstance(data, dict):
        for key, value in data.items():
            out.extend(plan_paths(value, (*prefix, key)))
    elif isinstance(data, list) and data:
        n = len(data)
        for index in sorted({0, min(1, n - 1), n // 2, n - 1}):
            out.extend(plan_paths(data[index], (*prefix, index)))
    return out


def _parent(data: Any, path: Path_) -> tuple[Any, Any] | None:
    node = data
    for part in path[:-1]:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return None
    if isinstance(node, dict) and path[-1] in node:
        return node, path[-1]
    if isinstance(node, list) and isinstance(path[-1], int) and -len(node) <= path[-1] < len(node):
        return node, path[-1]
    return None


@dataclass(frozen=True)
class Mutation:
    """One change at one path of the plan's JSON."""

    kind: str
    path: Path_
    value: Any = None

    def apply(self, data: Any) -> None:
        """Change ``data`` in place (a path that no longer exists is skipped)."""
        if not self.path:
            return
        found = _parent(data, self.path)
        if found is None:
            return
        node, key = found
        old = node[key]
        if self.kind == "replace":
            node[key] = self.value
        elif self.kind == "delete":
            del node[key]
        elif self.kind == "wrap":  # one more level of nesting
            node[key] = [old]
        elif self.kind == "unwrap" and isinstance(old, list) and old:
            node[key] = old[0]
        elif self.kind == "scale" and isinstance(old, (int, float)) and not isinstance(old, bool):
            node[key] = old * self.value
        elif self.kind == "extra" and isinstance(old, dict):
            old[str(self.value[0])] = self.value[1]
        elif self.kind == "truncate" and isinstance(old, list):
            del old[int(self.value) % (len(old) + 1):]
        elif self.kind == "duplicate" and isinstance(old, list) and old:
            old.append(json.loads(json.dumps(old[-1])))
        elif self.kind == "reverse" and isinstance(old, list):
            old.reverse()
        elif self.kind == "stringify":
            node[key] = json.dumps(old)[:50]


def mutations(paths: Sequence[Path_]) -> st.SearchStrategy[Mutation]:
    """One :class:`Mutation` at one of ``paths``."""
    path = st.sampled_from(list(paths))
    factor = st.sampled_from([-1.0, 0.0, 1.0 + 1e-9, 1.001, 2.0, 1e10, 1e300, math.nan, math.inf])
    return st.one_of(
        st.builds(Mutation, st.just("replace"), path, json_value),
        st.builds(Mutation, st.sampled_from(["delete", "wrap", "unwrap", "duplicate", "reverse",
                                             "stringify"]), path),  # fmt: skip
        st.builds(Mutation, st.just("scale"), path, factor),
        st.builds(Mutation, st.just("truncate"), path, st.integers(0, 50)),
        st.builds(Mutation, st.just("extra"), path, st.tuples(st.text(max_size=6), json_value)),
    )


@st.composite
def mutated_plan_text(draw: Any, base: dict[str, Any], paths: Sequence[Path_]) -> str:
    """The base plan with one to three mutations, as JSON text (NaN tokens allowed), and
    sometimes damaged as text (cut short, a byte changed)."""
    data = json.loads(json.dumps(base))
    for mutation in draw(st.lists(mutations(paths), min_size=1, max_size=3)):
        mutation.apply(data)
    try:
        text = json.dumps(data)
    except (ValueError, RecursionError):
        text = "{}"
    damage = draw(st.sampled_from(["none"] * 6 + ["cut", "byte"]))
    if damage == "cut":
        text = text[: draw(st.integers(0, len(text)))]
    elif damage == "byte":
        k = draw(st.integers(0, max(len(text) - 1, 0)))
        byte = draw(st.sampled_from(["\x00", "{", "]", '"', "\\", "\u00e9"]))
        text = text[:k] + byte + text[k + 1 :]
    return text


#: Values for numeric CLI options: in and out of bounds, special, not numbers at all.
cli_number = st.one_of(
    st.sampled_from(["0", "-1", "1", "0.05", "10", "180", "181", "1e308", "1e-300", "nan",
                     "inf", "-inf", "1" + "0" * 40, "9" * 5000, "", "x", "0x10", "1_000",
                     " 3 ", "1e6", "1000001", "-0"]),  # fmt: skip
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**20), 10**20).map(str),
)


class Hang(Exception):  # noqa: N818 - a hang is what it reports
    """A run took longer than the hang guard allows (a loop without bound)."""


@contextmanager
def hang_guard(seconds: int) -> Iterator[None]:
    """Raise :class:`Hang` if the block runs longer than ``seconds`` (hang detection only)."""

    def alarm(signum: int, frame: Any) -> None:
        raise Hang(f"no result after {seconds} s")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


@dataclass(frozen=True)
class Outcome:
    """One CLI run: exit code, stdout, stderr."""

    code: int
    out: str
    err: str


def check_contract(
    argv: list[str],
    folder: Path,
    capture: Callable[[], tuple[str, str]],
    allowed_outputs: Sequence[str] = (),
    hang_seconds: int = 300,
) -> Outcome:
    """Run ``reorient argv`` in-process and assert the CLI's contract.

    Args:
        argv: the arguments.
        folder: the folder holding the inputs and outputs; nothing else may appear in it.
        capture: returns and resets (stdout, stderr) since the last call (pytest's capsys).
        allowed_outputs: names in ``folder`` (or below it) that a run with exit 0 or 1 may
            create.
        hang_seconds: hang guard.

    Returns:
        The :class:`Outcome`.
    """
    before = _files(folder)
    capture()
    try:
        with hang_guard(hang_seconds):
            code = cli.main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code if isinstance(exc.code, int) else 2
    except Hang:
        raise
    except BaseException as exc:  # the traceback a user would see
        raise AssertionError(f"{argv}: uncaught {exc.__class__.__name__}: {exc}") from exc
    out, err = capture()
    assert code in (0, 1, 2), (argv, code, err)
    assert "Traceback" not in err, err
    after = _files(folder)
    new = after - before
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1, (argv, err)
        assert out == "", (argv, out)
        assert not new, (argv, new)
    else:
        allowed = {a for a in allowed_outputs}
        stray = {n for n in new if n.split(os.sep)[0] not in allowed}
        assert not stray, (argv, stray)
    return Outcome(int(code), out, err)
