"""A fresh corpus of hostile models, embedded models and output paths (issue 15, classes 1-2).

    .venv/bin/python benchmarks/hostile_corpus.py [--cases 300] [--seed S]

``benchmarks/fuzz_plan.py`` mutates plan files' fields and numbers; this script draws the
other inputs a hostile user controls, combining them at random (a fresh corpus each run
unless ``--seed`` is given), and runs each through the CLI in-process:

* **embedded models** (``validate``, ``simulate``, ``report``): the paper's plan (seed 2)
  with its ``model.xml`` given an ``<include>``, a ``<mesh>``/``<texture>``/``<hfield>``/
  ``<skin>``/``<model>`` file, a ``meshdir``/``texturedir``/``assetdir``, an external or
  recursive entity, an XInclude, or ``model.assets`` keys/values that are paths or not
  base64. Targets are an existing file outside the plan (a canary), a missing one, ``..``
  paths, ``~``, ``/proc``, ``/dev``. Every such file-naming case must exit 2 with one line,
  and the message must not reveal whether the target exists (the same case against an
  existing and a missing target gives the same message, paths aside);
* **output paths** (``sample``, ``plan``, ``report``, ``simulate --out``): FIFOs, devices,
  symlinks to devices, to regular files, dangling and looping symlinks, directories,
  missing or file parents, over-long names, ``/proc`` and ``/sys`` paths, odd characters.
  Special files must stay what they were; a symlink to a regular file must stay a link
  with its target written;
* **model files** (``plan --model``, ``grasp --model``): random bytes, truncated and
  over-nested XML, entities, a FIFO or ``/dev/zero`` as the model (must not hang), a
  directory, NaN gravity, a model without a free body.

Every run is checked against the CLI's contract (tests/fuzz_strategies.check_contract: no
traceback, exit 0/1/2, one stderr line on 2, nothing left behind). Prints per class the
exit codes and any broken case; exit 1 if any case broke the contract.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import json
import os
import random
import re
import stat
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import numpy as np  # noqa: E402
from fuzz_plan import Capture, Tally  # noqa: E402 (the same capture and tally)

from fuzz_strategies import check_contract  # noqa: E402
from reorient.model.hand_model import HandModel  # noqa: E402
from reorient.plans.plan_file import plan_to_dict  # noqa: E402
from reorient.search.subgoal_planner import generate_subgoal, paper_task  # noqa: E402

CANARY_XML = ('<mujoco><worldbody><body name="canary"><geom size="0.01"/></body>'
              '</worldbody></mujoco>')


def run(
    tally: Tally, argv: list[str], folder: Path, outputs: tuple[str, ...] = ()
) -> tuple[int, str]:
    """One CLI run under the contract: (exit code, stderr); (-1, '') when it broke."""
    capture = Capture()
    started = time.perf_counter()
    code, err = -1, ""
    try:
        with contextlib.redirect_stdout(capture.out), contextlib.redirect_stderr(capture.err):
            outcome = check_contract(argv, folder, capture, outputs, hang_seconds=120)
        tally.codes[outcome.code] += 1
        code, err = outcome.code, outcome.err
    except AssertionError as exc:
        tally.violations.append(f"{' '.join(a[:50] for a in argv)[:200]}: {str(exc)[:300]}")
    except Exception as exc:  # noqa: BLE001 - a hang or a harness bug
        tally.violations.append(f"{argv[:3]}: {exc.__class__.__name__}: {exc}"[:300])
    tally.times.append(time.perf_counter() - started)
    return code, err


# ----------------------------------------------------------------- embedded models (class 1)
def file_targets(outside: Path, present: bool) -> list[str]:
    """Paths a hostile model may name: the canary outside the plan (or a missing one)."""
    canary = outside / ("canary.xml" if present else "missing.xml")
    return [str(canary), "../" * 6 + str(canary).lstrip("/"), f"../{canary.name}",
            f"sub/../../{canary.name}", f"~/{canary.name}", f"file://{canary}"]


def attack(kind: str, target: str, rng: random.Random) -> tuple[str, dict[str, str] | None]:
    """An XML fragment inserted after <mujoco ...> and/or an assets dict naming ``target``."""
    name = f"a{rng.randrange(10**6)}"
    if kind == "include":
        return f'<include file="{target}"/>', None
    if kind == "mesh":
        return f'<asset><mesh name="{name}" file="{target}"/></asset>', None
    if kind == "texture":
        return f'<asset><texture name="{name}" type="2d" file="{target}"/></asset>', None
    if kind == "hfield":
        return f'<asset><hfield name="{name}" file="{target}"/></asset>', None
    if kind == "skin":
        return f'<deformable><skin name="{name}" file="{target}"/></deformable>', None
    if kind == "model":
        return f'<asset><model name="{name}" file="{target}"/></asset>', None
    if kind == "dirs":
        attr = rng.choice(["meshdir", "texturedir", "assetdir"])
        folder = os.path.dirname(target) or "/"
        return (f'<compiler {attr}="{folder}"/>'
                f'<asset><mesh name="{name}" file="{os.path.basename(target)}"/></asset>'), None
    if kind == "asset_key":
        return (f'<asset><mesh name="{name}" file="{target}"/></asset>',
                {target: base64.b64encode(b"solid x\nendsolid x\n").decode()})
    raise ValueError(kind)


ATTACKS = ("include", "mesh", "texture", "hfield", "skin", "model", "dirs", "asset_key")


def with_fragment(xml: str, fragment: str, rng: random.Random) -> str:
    """``xml`` with ``fragment`` inserted right after the root tag or before its end."""
    if rng.random() < 0.5:
        end = xml.index(">", xml.index("<mujoco")) + 1
        return xml[:end] + fragment + xml[end:]
    cut = xml.rindex("</mujoco>")
    return xml[:cut] + fragment + xml[cut:]


def xml_tricks(xml: str, outside: Path, rng: random.Random) -> tuple[str, str]:
    """Entities, XInclude, processing instructions and DTDs: (trick, model text)."""
    body = xml[xml.index("<mujoco"):]
    trick = rng.choice(["external_entity", "laughs", "xinclude", "stylesheet", "dtd_file"])
    return trick, _trick(trick, body, outside)


def _trick(trick: str, body: str, outside: Path) -> str:
    if trick == "external_entity":
        return (f'<!DOCTYPE mujoco [<!ENTITY x SYSTEM "file://{outside}/canary.xml">]>'
                + body.replace("<worldbody>", "<worldbody>&x;", 1))
    if trick == "laughs":  # 10^9 characters if expanded
        defs = '<!ENTITY l0 "lol">' + "".join(
            f'<!ENTITY l{i} "{("&l" + str(i - 1) + ";") * 10}">' for i in range(1, 10))
        return f"<!DOCTYPE mujoco [{defs}]>" + body.replace('model="', 'model="&l9;', 1)
    if trick == "xinclude":
        return body.replace(
            "<worldbody>",
            '<worldbody><xi:include xmlns:xi="http://www.w3.org/2001/XInclude" '
            f'href="{outside}/canary.xml"/>', 1)
    if trick == "stylesheet":
        return f'<?xml-stylesheet href="{outside}/canary.xml"?>' + body
    return f'<!DOCTYPE mujoco SYSTEM "{outside}/canary.xml">' + body


def plan_argv(command: str, folder: Path) -> list[str]:
    """``command`` on ``folder/plan.json``, its outputs (if any) in ``folder``."""
    outputs = {"validate": [], "simulate": ["--out", str(folder / "sim.json")],
               "report": ["--out", str(folder / "report"), "--no-simulate"]}  # fmt: skip
    return [command, str(folder / "plan.json"), *outputs[command]]


def embedded_cases(base: dict[str, Any], root: Path, rng: random.Random, n: int,
                   tally: Tally) -> None:  # fmt: skip
    outside = root / "outside"
    outside.mkdir()
    (outside / "canary.xml").write_text(CANARY_XML)
    xml = base["model"]["xml"]
    for k in range(n):
        command = rng.choice(["validate", "simulate", "report"])
        if rng.random() < 0.15:  # tricks without a file target
            folder = root / f"embedded{k}"
            folder.mkdir()
            data = json.loads(json.dumps(base))
            trick, data["model"]["xml"] = xml_tricks(xml, outside, rng)
            (folder / "plan.json").write_text(json.dumps(data))
            argv = plan_argv(command, folder)
            code, err = run(tally, argv, folder, ("sim.json", "report"))
            # A processing instruction is ignored by MuJoCo's parser (nothing is read).
            if (code == 0 and trick != "stylesheet") or "canary" in err.replace(
                    f"{outside}/canary.xml", ""):  # fmt: skip
                tally.violations.append(f"{command} {trick}: exit {code}, or shows the file")
            continue
        kind = rng.choice(ATTACKS)
        index = rng.randrange(len(file_targets(outside, True)))
        messages = []
        for present in (True, False):
            folder = root / f"embedded{k}{'p' if present else 'm'}"
            folder.mkdir()
            target = file_targets(outside, present)[index]
            fragment, assets = attack(kind, target, random.Random(k))  # same for both
            data = json.loads(json.dumps(base))
            data["model"]["xml"] = with_fragment(xml, fragment, random.Random(k))
            if assets is not None:
                data["model"]["assets"] = assets
            (folder / "plan.json").write_text(json.dumps(data))
            argv = plan_argv(command, folder)
            code, err = run(tally, argv, folder, ("sim.json", "report"))
            if code not in (2, -1):
                tally.violations.append(f"{command} {kind} {target}: exit {code} for a model "
                                    "naming a file outside the plan")  # fmt: skip
            # The refused path is quoted (maybe truncated): compare what surrounds it.
            text = err.replace(str(folder), "<plan>").replace(str(outside), "<outside>")
            messages.append(re.sub(r"(canary|missing)[^'\s]*|(can|mis)$", "<name>", text.strip()))
        if messages[0] != messages[1]:
            tally.violations.append(f"{command} {kind}: the message reveals whether the file "
                                f"exists: {messages[0]!r} vs {messages[1]!r}")  # fmt: skip


# ----------------------------------------------------------------------- outputs (class 2)
def output_target(kind: str, folder: Path, rng: random.Random) -> tuple[str, Callable[[], bool]]:
    """An output path of ``kind`` and a check that what was there is still what it was."""
    def unchanged() -> bool:
        return True

    if kind == "fifo":
        p = folder / "fifo"
        os.mkfifo(p)
        return str(p), lambda: stat.S_ISFIFO(os.lstat(p).st_mode)
    if kind in ("/dev/null", "/dev/zero", "/dev/full"):
        mode = os.stat(kind).st_mode
        return kind, lambda: os.stat(kind).st_mode == mode
    if kind == "link_to_device":
        p = folder / "link"
        p.symlink_to("/dev/null")
        return str(p), lambda: p.is_symlink() and os.readlink(p) == "/dev/null"
    if kind == "link_to_file":
        target = folder / "real.out"
        target.write_text("old")
        p = folder / "link"
        p.symlink_to(target)
        return str(p), lambda: p.is_symlink() and target.is_file()
    if kind == "dangling_link":
        p = folder / "link"
        p.symlink_to(folder / "nowhere" / "x")
        return str(p), lambda: p.is_symlink()
    if kind == "link_loop":
        a, b = folder / "a", folder / "b"
        a.symlink_to(b)
        b.symlink_to(a)
        return str(a), lambda: a.is_symlink() and b.is_symlink()
    if kind == "directory":
        p = folder / "dir"
        p.mkdir()
        return str(p), lambda: p.is_dir()
    if kind == "missing_parent":
        return str(folder / "no" / "such" / "out"), unchanged
    if kind == "file_parent":
        (folder / "file").write_text("x")
        return str(folder / "file" / "out"), lambda: (folder / "file").read_text() == "x"
    if kind == "long_name":
        return str(folder / ("n" * rng.randrange(256, 4000))), unchanged
    if kind == "long_path":
        return str(folder / "/".join(["d" * 200] * rng.randrange(20, 40)) / "out"), unchanged
    if kind == "proc":
        return rng.choice(["/proc/self/status", "/proc/self/cmdline", "/proc/version",
                           "/sys/kernel/notes", "/proc/self/mem"]), unchanged
    if kind == "odd_chars":
        return str(folder / rng.choice(["a\nb", "-", " ", "a\tb", "\u202e.json"])), unchanged
    if kind == "empty":
        return "", unchanged
    raise ValueError(kind)


OUTPUTS = ("fifo", "/dev/null", "/dev/zero", "/dev/full", "link_to_device", "link_to_file",
           "dangling_link", "link_loop", "directory", "missing_parent", "file_parent",
           "long_name", "long_path", "proc", "odd_chars", "empty")


def output_cases(plan_path: Path, root: Path, rng: random.Random, n: int, tally: Tally) -> None:
    for k in range(n):
        folder = root / f"out{k}"
        folder.mkdir()
        kind = rng.choice(OUTPUTS)
        target, still = output_target(kind, folder, rng)
        command = rng.choices(["sample", "plan", "simulate", "report"], [4, 2, 2, 1])[0]
        argv = {
            "sample": ["sample", "rotations", "--n", "3", "--out", target],
            "plan": ["plan", "--max-candidates", "1", "--out", target],
            "simulate": ["simulate", str(plan_path), "--out", target],
            "report": ["report", str(plan_path), "--no-simulate", "--out", target],
        }[command]
        allowed = tuple(p.name for p in folder.iterdir()) + (os.path.basename(target),)
        if target.startswith(f"{folder}{os.sep}"):  # a command may create missing parents
            allowed += (Path(target).relative_to(folder).parts[0],)
        if kind == "dangling_link":  # the link's target is written, parents created
            allowed += ("nowhere",)
        run(tally, argv, folder, allowed)
        if not still():
            tally.violations.append(f"{command} --out {kind}: replaced or damaged what was there")


# ------------------------------------------------------------------- model files (class 1)
def model_file(kind: str, folder: Path, rng: random.Random, good_xml: str) -> str:
    p = folder / "model.xml"
    if kind == "random_bytes":
        p.write_bytes(rng.randbytes(rng.randrange(1, 5000)))
    elif kind == "empty":
        p.write_bytes(b"")
    elif kind == "truncated":
        p.write_text(good_xml[: rng.randrange(1, len(good_xml))])
    elif kind == "nested":
        depth = rng.randrange(200, 5000)
        p.write_text("<mujoco>" + "<body>" * depth + "</body>" * depth + "</mujoco>")
    elif kind == "laughs":
        defs = '<!ENTITY a "aaaaaaaaaa">' + "".join(
            f'<!ENTITY {chr(98 + i)} "{("&" + chr(97 + i) + ";") * 10}">' for i in range(8))
        p.write_text(f'<!DOCTYPE m [{defs}]><mujoco model="&i;"/>')
    elif kind == "fifo":
        os.mkfifo(p)
    elif kind == "dev_zero":
        return "/dev/zero"
    elif kind == "directory":
        p.mkdir()
    elif kind == "nan_gravity":
        p.write_text(re.sub(r'gravity="[^"]*"', 'gravity="0 0 nan"', good_xml))
    elif kind == "no_free_body":
        p.write_text(re.sub(r"<freejoint[^>]*/>|<joint[^>]*type=\"free\"[^>]*/>", "", good_xml))
    else:
        raise ValueError(kind)
    return str(p)


MODELS = ("random_bytes", "empty", "truncated", "nested", "laughs", "fifo", "dev_zero",
          "directory", "nan_gravity", "no_free_body")


def model_cases(root: Path, rng: random.Random, n: int, tally: Tally, good_xml: str) -> None:
    for k in range(n):
        folder = root / f"model{k}"
        folder.mkdir()
        kind = rng.choice(MODELS)
        path = model_file(kind, folder, rng, good_xml)
        command = rng.choice(["plan", "grasp"])
        out = str(folder / "out")
        argv = (["plan", "--model", path, "--max-candidates", "1", "--out", out]
                if command == "plan" else ["grasp", "--model", path, "--out", out])
        code, _ = run(tally, argv, folder, ("out",) + tuple(p.name for p in folder.iterdir()))
        if code == 0:
            tally.violations.append(f"{command} --model {kind}: accepted a broken model")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=300, help="cases in all (split 3 ways)")
    parser.add_argument("--seed", type=int, default=None, help="corpus seed (default: random)")
    args = parser.parse_args()
    seed = args.seed if args.seed is not None else random.SystemRandom().randrange(2**32)
    rng = random.Random(seed)
    print(f"corpus seed {seed}; {args.cases} cases", flush=True)
    hand = HandModel.default()
    plan = generate_subgoal(paper_task(hand), np.random.default_rng(2), seed=2)
    base = plan_to_dict(plan)
    root = Path(tempfile.mkdtemp(prefix="reorient-hostile-"))
    plan_path = root / "good.json"
    plan_path.write_text(json.dumps(base))
    tallies = {name: Tally() for name in ("embedded model", "output path", "model file")}
    third = max(args.cases // 3, 1)
    old = os.getcwd()
    os.chdir(root)  # relative targets resolve here, next to the canary's folder
    try:
        embedded_cases(base, root, rng, third // 2, tallies["embedded model"])
        print("  embedded models: done", flush=True)
        output_cases(plan_path, root, rng, third, tallies["output path"])
        print("  output paths: done", flush=True)
        model_cases(root, rng, third, tallies["model file"], hand.xml)
        print("  model files: done", flush=True)
    finally:
        os.chdir(old)
    broken = 0
    print(f"\n{'class':<16}{'cases':>7}{'exit 0':>8}{'exit 1':>8}{'exit 2':>8}{'broken':>8}"
          f"{'max s':>8}")  # fmt: skip
    for name, t in tallies.items():
        n = len(t.times)
        print(f"{name:<16}{n:>7}{t.codes[0]:>8}{t.codes[1]:>8}{t.codes[2]:>8}"
              f"{len(t.violations):>8}{max(t.times, default=0.0):>8.1f}")
        broken += len(t.violations)
    for name, t in tallies.items():
        for line in t.violations[:15]:
            print(f"BROKEN {name}: {line}")
    print(f"\n(cases in {root})")
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
