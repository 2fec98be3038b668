"""Sweeps under injected faults (issue 26), against an undisturbed reference run.

    .venv/bin/python benchmarks/bench_faults.py [--axes 16] [--only WORD] [--no-ray]
        [--json OUT.json]

The reference is ``reorient reach --angles 30 --axes N --max-candidates 300 --jobs 2``
(2N plans: 32 by default, a few seconds each batch) with ``--results``; a ``sweep`` of 32
tasks and a ``bench`` of 4 trials serve the faults of those commands. Each fault is run on
the real command line (subprocesses; signals, kills and full disks are real: the disk is
filled with ``RLIMIT_FSIZE``, so the kernel writes part of a row and then fails with
EFBIG), and, where a run was cut short, followed by a ``--resume``. One line per fault:

- ``exit``: the exit code of the faulted run, and the one the contract documents;
- ``rows``: the whole rows of the results file after the fault, then after the resume
  (every line is checked: a cut line would show as ``BROKEN``);
- ``equal``: every finished row equals the reference's row of the same task (the plan's
  numbers; its times excluded);
- ``one line``: every error is one line on stderr (no traceback, no Ray stack dump);
- ``note``: what else was measured (seconds until a killed driver's Ray processes were
  gone, retries, the failed tasks named).

This is not a test: it prints numbers (about 10 minutes on 2 cores).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from reorient.model.hand_model import HandModel
from reorient.studies.executor.file_lock import lock_path
from reorient.studies.executor.ray_reaper import descendants

TIMES = ("wall_time_s", "cpu_time_s")
#: The bench run of the timeout faults: trials of the paper's task, a small candidate limit.
BENCH_TRIALS, BENCH_CANDIDATES = 4, 100
BENCH = ["bench", "--trials", str(BENCH_TRIALS), "--max-candidates", str(BENCH_CANDIDATES),
         "--jobs", "2"]  # fmt: skip


@dataclass
class Outcome:
    """One line of the table."""

    fault: str
    exit: int | None
    expected: str
    rows: str
    equal: str
    one_line: str
    note: str = ""


def _default_signals() -> None:
    """In the child: SIGINT at its default (a background job's shell ignores it)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(
    argv: list[str], cwd: Path, limit_bytes: int | None = None
) -> subprocess.Popen[str]:
    """Start ``reorient ARGV`` (stdout and stderr captured); ``limit_bytes``: RLIMIT_FSIZE."""

    def setup() -> None:
        _default_signals()
        if limit_bytes is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    return subprocess.Popen(
        [sys.executable, "-m", "reorient.cli", *argv], cwd=cwd, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, preexec_fn=setup,
    )  # fmt: skip


def run(argv: list[str], cwd: Path, limit_bytes: int | None = None) -> tuple[int, str, str]:
    """Run ``reorient ARGV`` to its end: (exit code, stdout, stderr)."""
    proc = start(argv, cwd, limit_bytes)
    out, err = proc.communicate(timeout=1800)
    return proc.returncode, out, err


def read_rows(path: Path) -> tuple[list[dict[str, Any]], int]:
    """The rows of a results file and the number of lines that are not whole rows."""
    if not path.exists():
        return [], 0
    data = path.read_bytes().split(b"\n")
    broken = 1 if data[-1] else 0
    rows = []
    for line in data[1:-1]:
        try:
            rows.append(json.loads(line))
        except (UnicodeDecodeError, json.JSONDecodeError):
            broken += 1
    return rows, broken


def rows_text(path: Path) -> str:
    rows, broken = read_rows(path)
    done = sum(1 for r in rows if r.get("status") == "done")
    return f"{done}" + (f" +{broken} BROKEN" if broken else "")


def plain(result: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in result.items() if k not in TIMES}


def equal_to(reference: dict[str, dict[str, Any]], path: Path, total: int) -> str:
    """``yes``/``NO``: every done row equals the reference's; with how many there are."""
    rows, broken = read_rows(path)
    done = {r["key"]: r["result"] for r in rows if r.get("status") == "done"}
    keys = [r["key"] for r in rows if r.get("status") == "done"]
    same = all(k in reference and plain(v) == plain(reference[k]) for k, v in done.items())
    duplicated = len(keys) != len(set(keys))
    text = "yes" if same and not broken and not duplicated else "NO"
    if duplicated:
        text += " (duplicated rows)"
    return f"{text} ({len(done)}/{total})"


def one_line(err: str) -> str:
    """``yes`` when stderr holds at most one error line and no traceback or stack dump."""
    lines = [x for x in err.strip().splitlines() if x and not x.startswith("compiling CONNECT")
             and ": note: " not in x]  # fmt: skip
    if "Traceback" in err or "SIGTERM received" in err or "PC: @" in err:
        return "NO (traceback)"
    return "yes" if len(lines) <= 1 else f"NO ({len(lines)} lines)"


def wait_rows(path: Path, n: int, proc: subprocess.Popen[str], limit_s: float = 900) -> bool:
    """Wait until ``path`` holds ``n`` rows (False if the run ended first)."""
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline and proc.poll() is None:
        if len(read_rows(path)[0]) >= n:
            return True
        time.sleep(0.05)
    return False


def wait_gone(pids: dict[int, int], limit_s: float = 120.0) -> float | None:
    """Seconds until every process of ``pids`` ({pid: start time}) is gone; None: not in time."""
    from reorient.studies.executor.ray_reaper import _alive

    started = time.monotonic()
    while time.monotonic() - started < limit_s:
        if not any(_alive(p, s) for p, s in pids.items()):
            return time.monotonic() - started
        time.sleep(0.1)
    return None


class Bench:
    """The reference runs and the faults, in one working folder."""

    def __init__(self, folder: Path, axes: int, ray: bool) -> None:
        self.folder = folder
        self.ray = ray
        self.reach = ["reach", "--angles", "30", "--axes", str(axes), "--max-candidates",
                      "300", "--jobs", "2"]  # fmt: skip
        self.total = 2 * axes
        self.outcomes: list[Outcome] = []
        self.reference: dict[str, dict[str, Any]] = {}
        self.sweep_reference: dict[str, dict[str, Any]] = {}
        self.bench_reference: dict[str, dict[str, Any]] = {}

    # ------------------------------------------------------------------ helpers
    def fresh(self, name: str) -> Path:
        path = self.folder / f"{name}.jsonl"
        for p in (path, lock_path(path)):
            with contextlib.suppress(FileNotFoundError):
                p.unlink()
        return path

    def record(self, outcome: Outcome) -> None:
        self.outcomes.append(outcome)
        o = outcome
        print(f"  {o.fault:44} exit {o.exit!s:>4} (expected {o.expected:>5})  rows {o.rows:>10}"
              f"  equal {o.equal:>13}  one line {o.one_line:>4}  {o.note}", flush=True)

    def killed_partway(self, name: str, rows: int, backend: str = "local") -> Path:
        """A results file of a run SIGKILLed after ``rows`` rows."""
        path = self.fresh(name)
        proc = start([*self.reach, "--results", str(path), "--backend", backend], self.folder)
        wait_rows(path, rows, proc)
        proc.kill()
        proc.communicate()
        return path

    def resume(self, path: Path) -> tuple[int, str, str]:
        return run([*self.reach, "--results", str(path), "--resume"], self.folder)

    # ------------------------------------------------------------------ the references
    def references(self) -> None:
        path = self.fresh("reference")
        t0 = time.perf_counter()
        code, _, err = run([*self.reach, "--results", str(path)], self.folder)
        assert code == 0, err
        rows, _ = read_rows(path)
        self.reference = {r["key"]: r["result"] for r in rows}
        self.row_bytes = [len(line) + 1 for line in path.read_bytes().split(b"\n")[:-1]]
        self.reference_s = time.perf_counter() - t0
        print(f"reference: {len(rows)} plans in {self.reference_s:.1f} s", flush=True)
        spec = self.folder / "spec.toml"
        (self.folder / "hand.xml").write_text(HandModel.default().xml)
        spec.write_text('seeds = 16\n[grid]\nmodel = ["hand.xml"]\nsampler = ["paper", "haar"]\n'
                        "max_candidates = 300\n")  # fmt: skip
        shutil.rmtree(self.folder / "sweep-ref", ignore_errors=True)
        code, _, err = run(["sweep", str(spec), "--out", "sweep-ref", "--jobs", "2"], self.folder)
        assert code == 0, err
        rows, _ = read_rows(self.folder / "sweep-ref" / "results.jsonl")
        self.sweep_reference = {r["key"]: r["result"] for r in rows}
        bench = self.fresh("bench-ref")
        code, _, err = run([*BENCH, "--results", str(bench)], self.folder)
        assert code == 0, err
        rows, _ = read_rows(bench)
        self.bench_reference = {r["key"]: r["result"] for r in rows}
        print(f"references: sweep {len(self.sweep_reference)} tasks, bench "
              f"{len(self.bench_reference)} trials", flush=True)

    # ------------------------------------------------------------------ 1. two runs, one file
    def two_resumes(self, apart_s: float) -> None:
        path = self.killed_partway(f"two-{apart_s:g}", self.total // 4)
        first = start([*self.reach, "--results", str(path), "--resume"], self.folder)
        time.sleep(apart_s)
        second = start([*self.reach, "--results", str(path), "--resume"], self.folder)
        try:
            _, err2 = second.communicate(timeout=120)
        except subprocess.TimeoutExpired:  # it runs: interrupt it, as the issue did
            second.send_signal(signal.SIGINT)
            _, err2 = second.communicate()
        _, err1 = first.communicate()
        codes = sorted([first.returncode, second.returncode])
        refused = "in use by process" in err1 + err2
        self.record(Outcome(
            f"two --resume runs, {apart_s:g} s apart", codes[-1], "0, 2",
            rows_text(path), equal_to(self.reference, path, self.total),
            one_line(err1) if first.returncode else one_line(err2),
            f"exits {codes}; the second refused naming the PID: {'yes' if refused else 'NO'}",
        ))  # fmt: skip

    # ------------------------------------------------------------------ 2. a full disk
    def full_disk(self) -> None:
        _warm_kernels()  # numba's cache is written before the limit applies, not under it
        path = self.fresh("full-disk")
        half = len(self.row_bytes) // 2  # the header, then rows: half of them, half of one more
        limit = sum(self.row_bytes[:half]) + self.row_bytes[half] // 2
        code, out, err = run([*self.reach, "--results", str(path)], self.folder, limit)
        after = rows_text(path)
        table = out.startswith("strategy")
        code2, _, err2 = self.resume(path)
        self.record(Outcome(
            "disk full during the appends (RLIMIT_FSIZE)", code, "2", f"{after} -> "
            f"{rows_text(path)}", equal_to(self.reference, path, self.total), one_line(err),
            f"table printed: {'yes' if table else 'NO'}; resume exit {code2}; "
            f"error: {err.strip().splitlines()[-1][:70] if err.strip() else '-'}",
        ))  # fmt: skip

    def read_only_out(self) -> None:
        code, out, err = run(["sweep", str(self.folder / "spec.toml"), "--out",
                              "/sys/reorient-bench-faults"], self.folder)  # fmt: skip
        self.record(Outcome("sweep --out on a read-only file system", code, "2", "-", "-",
                            one_line(err), err.strip()[-70:]))  # fmt: skip

    # ------------------------------------------------------------------ 3, 9. signals and kills
    def signalled(self, backend: str, sig: signal.Signals, expected: int) -> None:
        path = self.fresh(f"{backend}-{sig.name}")
        proc = start([*self.reach, "--results", str(path), "--backend", backend], self.folder)
        started = wait_rows(path, self.total // 4, proc)
        family = descendants(proc.pid)
        if started:
            proc.send_signal(sig)
        try:
            _, err = proc.communicate(timeout=600 if sig != signal.SIGKILL else 5)
        except subprocess.TimeoutExpired:  # SIGKILL: a worker may still hold the pipes
            err = ""
            with contextlib.suppress(subprocess.TimeoutExpired):
                _, err = proc.communicate(timeout=30)
        gone = wait_gone(family)
        after = rows_text(path)
        code2, _, _ = self.resume(path)
        last = err.strip().splitlines()[-1] if err.strip() else "-"
        note = f"gone after {gone:.1f} s" if gone is not None else "processes LEFT"
        note += f" ({len(family)} processes); resume exit {code2}"
        if sig != signal.SIGKILL:
            note += f"; stderr: {last[:40]}"
        self.record(Outcome(
            f"{backend}: {sig.name} to the driver", proc.returncode, str(expected),
            f"{after} -> {rows_text(path)}", equal_to(self.reference, path, self.total),
            one_line(err), note,
        ))  # fmt: skip

    # ------------------------------------------------------------------ 4. workers that die
    def ray_worker_killed_then_its_replacement(self) -> None:
        path = self.fresh("ray-replacement")
        proc = start([*self.reach, "--results", str(path), "--backend", "ray"], self.folder)
        killed: list[str] = []
        wait_rows(path, self.total // 8, proc)

        def titles() -> dict[int, str]:
            out = {}
            for pid in descendants(proc.pid):
                with contextlib.suppress(OSError):
                    out[pid] = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0].decode()
            return out

        deadline = time.monotonic() + 120
        running: list[int] = []
        while not running and time.monotonic() < deadline and proc.poll() is None:
            running = [p for p, t in titles().items() if t.startswith("ray::_RayWorker.run")]
            time.sleep(0.005)
        if running:
            known = set(titles())
            os.kill(running[0], signal.SIGKILL)
            killed.append("one midway")
            while time.monotonic() < deadline and proc.poll() is None:
                new = {p: t for p, t in titles().items() if p not in known and "_RayWorker" in t}
                if new:
                    pid, title = next(iter(new.items()))
                    with contextlib.suppress(OSError):
                        os.kill(pid, signal.SIGKILL)
                    killed.append(f"its replacement as {title}")
                    break
                time.sleep(0.005)
        out, err = proc.communicate()
        retried = next((x for x in out.splitlines() if "tasks done" in x), "-")
        self.record(Outcome(
            "ray: a worker killed, then its replacement", proc.returncode, "0", rows_text(path),
            equal_to(self.reference, path, self.total), one_line(_without_ray_notes(err)),
            f"killed: {', '.join(killed) or 'none'}; {retried[:60]}",
        ))  # fmt: skip

    # ------------------------------------------------------------------ 5. timeouts, cold starts
    def cold_timeout(self, backend: str) -> None:
        warm, cold = _plan_times()
        timeout = (warm + cold) / 2  # above every warm trial, below its cold start
        path = self.fresh(f"timeout-{backend}")
        code, out, err = run([*BENCH, "--backend", backend, "--task-timeout", f"{timeout:.2f}",
                              "--results", str(path)], self.folder)  # fmt: skip
        summary = next((x for x in out.splitlines() if "tasks done" in x), "0 retried")
        self.record(Outcome(
            f"{backend}: --task-timeout {timeout:.2f} s (plan {warm:.2f} s, cold {cold:.2f} s)",
            code, "0", rows_text(path), equal_to(self.bench_reference, path, BENCH_TRIALS),
            one_line(_without_ray_notes(err)), summary.split("(")[-1][:60] if "(" in summary
            else "no retry",
        ))  # fmt: skip

    # ------------------------------------------------------------------ 6. failed tasks
    def failed_tasks(self) -> None:
        out_json = self.folder / "failed.json"
        path = self.fresh("failed")
        code, out, err = run([*self.reach, "--task-timeout", "0.1", "--retries", "1",
                              "--results", str(path), "--json", str(out_json)],
                             self.folder)  # fmt: skip
        failed = json.loads(out_json.read_text())["failed_tasks"] if out_json.exists() else []
        named = all({"strategy", "angle_deg", "axis_index", "seed"} <= set(f) for f in failed)
        self.record(Outcome(
            "reach: tasks over --task-timeout 0.1 s", code, "1", rows_text(path),
            equal_to(self.reference, path, self.total), one_line(err),
            f"table: {'yes' if out.startswith('strategy') else 'NO'}; --json names "
            f"{len(failed)} failed by goal and seed: {'yes' if failed and named else 'NO'}",
        ))  # fmt: skip

    def failed_robustness(self) -> None:
        code, _, err = run(["plan", "--seed", "2", "--out", "plan.json"], self.folder)
        assert code == 0, err
        out_json = self.folder / "rob.json"
        code, out, err = run(["robustness", "plan.json", "--trials", "4", "--jobs", "2",
                              "--task-timeout", "0.01", "--retries", "0", "--json",
                              str(out_json)], self.folder)  # fmt: skip
        failed = json.loads(out_json.read_text())["failed_tasks"] if out_json.exists() else []
        self.record(Outcome(
            "robustness: runs over --task-timeout 0.01 s", code, "1", "-", "-", one_line(err),
            f"table: {'yes' if 'runs:' in out else 'NO'}; --json names {len(failed)} failed "
            f"runs by plan and trial: {'yes' if failed and 'trial' in failed[0] else 'NO'}",
        ))  # fmt: skip

    # ------------------------------------------------------------------ 7, 8. the file as data
    def damaged(self) -> None:
        path = self.fresh("damaged")
        shutil.copy(self.folder / "reference.jsonl", path)
        lines = path.read_bytes().split(b"\n")[:-1]
        rows = [json.loads(x) for x in lines[1:]]
        del rows[0]["result"]
        rows[1]["result"] = {}
        rows[2]["key"] = [1, 2]
        rows[3]["elapsed_s"] = "fast"
        lines[1:5] = [json.dumps(r).encode() for r in rows[:4]]
        lines[5] = lines[5].replace(b'"done"', b'"d\xffne"')
        lines[6] = b"}{ garbage"
        path.write_bytes(b"\n".join(lines) + b"\n")
        code, out, err = self.resume(path)
        notes = sum(1 for x in err.splitlines() if ": note: " in x)
        self.record(Outcome(
            "six damaged rows, then --resume", code, "0", rows_text(path),
            equal_to(self.reference, path, self.total), one_line(err),
            f"{notes} note lines; "
            f"{next((x for x in out.splitlines() if 'resumed' in x), '-')[:50]}",
        ))  # fmt: skip
        foreign = dict(rows[-1]) | {"run": "bench"}
        with path.open("a") as handle:
            handle.write(json.dumps(foreign) + "\n")
        code, _, err = self.resume(path)
        self.record(Outcome("a row of another command, then --resume", code, "2", "-", "-",
                            one_line(err), err.strip()[-60:]))  # fmt: skip

    def old_format(self) -> None:
        path = self.fresh("format1")
        rows, _ = read_rows(self.folder / "reference.jsonl")
        old = [json.dumps({"reorient_results": 1, "function":
        "reorient.studies.reach:plan_reach_item"})]
        old += [json.dumps({k: v for k, v in r.items() if k not in ("run", "faults")})
                for r in rows]  # fmt: skip
        path.write_text("\n".join(old) + "\n")
        code, out, err = self.resume(path)
        self.record(Outcome(
            "a results file of format 1, --resume", code, "0", rows_text(path),
            equal_to(self.reference, path, self.total), one_line(err),
            next((x for x in out.splitlines() if "resumed" in x), "-")[:60],
        ))  # fmt: skip

    def model_edited(self) -> None:
        out_dir = self.folder / "sweep-edited"
        shutil.rmtree(out_dir, ignore_errors=True)
        shutil.copytree(self.folder / "sweep-ref", out_dir)
        for p in out_dir.glob("*.png"):
            p.unlink()
        xml = (self.folder / "hand.xml").read_text()
        (self.folder / "hand.xml").write_text(xml.replace("<mujoco", "<!-- edited -->\n<mujoco", 1))
        try:
            code, out, err = run(["sweep", "spec.toml", "--out", str(out_dir), "--resume",
                                  "--jobs", "2"], self.folder)  # fmt: skip
        finally:
            (self.folder / "hand.xml").write_text(xml)
        path = out_dir / "results.jsonl"
        rows, _ = read_rows(path)
        summary = next((x for x in out.splitlines() if "tasks done" in x), "-")
        new = {r["key"]: r["result"] for r in rows[len(self.sweep_reference):]}
        same = all(plain(r) == plain(old) for r, old in zip(
            sorted(new.values(), key=_point), sorted(self.sweep_reference.values(), key=_point),
            strict=False))  # fmt: skip
        self.record(Outcome(
            "sweep: the model file edited, --resume", code, "0", f"{len(rows)}",
            f"{'yes' if same and len(new) == 32 else 'NO'} ({len(new)}/32 rerun)",
            one_line(err), summary[:60],
        ))  # fmt: skip

    def sigkill_then_resume(self) -> None:
        path = self.killed_partway("sigkill", self.total // 3)
        after = rows_text(path)
        code, _, err = self.resume(path)
        self.record(Outcome("local: SIGKILL, then --resume (held before)", code, "0",
                            f"{after} -> {rows_text(path)}",
                            equal_to(self.reference, path, self.total), one_line(err)))


def _warm_kernels() -> None:
    """Compile CONNECT's kernels into numba's cache now if they changed (a run under
    RLIMIT_FSIZE could not write the cache: the limit is on every file of the process)."""
    code = ("from reorient.model.hand_model import HandModel\n"
            "from reorient.model.configuration import initial_configuration\n"
            "from reorient.connect.local_planner import warm_up\n"
            "hand = HandModel.default()\n"
            "warm_up(hand, initial_configuration(hand))\n")  # fmt: skip
    subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)


def _point(row: dict[str, Any]) -> tuple[Any, ...]:
    return (row["sampler"], row["seed"])


def _without_ray_notes(err: str) -> str:
    """stderr less Ray's own diagnostics of a killed worker (printed by Ray, not an error)."""
    return "\n".join(x for x in err.splitlines() if "(raylet)" not in x and "Worker" not in x)


def _plan_times() -> tuple[float, float]:
    """(the longest of BENCH's trials in a warm worker, that trial in a cold one).

    Cold: a fresh process's first task, the model's build and the kernels' loading included
    (what a task timer that starts before them counts); measured on one trial, added to the
    longest warm one.
    """
    code = (
        "import time\n"
        "from reorient.studies.bench import Scenario, TrialTask\n"
        "t = TrialTask()\n"
        f"scenario = Scenario('paper', max_candidates={BENCH_CANDIDATES})\n"
        "times = []\n"
        f"for seed in (0, *range({BENCH_TRIALS})):\n"
        "    s = time.perf_counter(); t((scenario, seed, False))\n"
        "    times.append(time.perf_counter() - s)\n"
        "print(max(times[1:]), times[0] - times[1])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()  # fmt: skip
    warm, start_up = float(out[0]), float(out[1])
    return warm, warm + start_up


FAULTS: dict[str, Callable[[Bench], None]] = {
    "sigkill": Bench.sigkill_then_resume,
    "two-apart": lambda b: b.two_resumes(3.0),
    "two-together": lambda b: b.two_resumes(0.0),
    "full-disk": Bench.full_disk,
    "read-only": Bench.read_only_out,
    "local-term": lambda b: b.signalled("local", signal.SIGTERM, 143),
    "local-int": lambda b: b.signalled("local", signal.SIGINT, 130),
    "local-kill": lambda b: b.signalled("local", signal.SIGKILL, -9),
    "ray-term": lambda b: b.signalled("ray", signal.SIGTERM, 143),
    "ray-int": lambda b: b.signalled("ray", signal.SIGINT, 130),
    "ray-kill": lambda b: b.signalled("ray", signal.SIGKILL, -9),
    "ray-replacement": Bench.ray_worker_killed_then_its_replacement,
    "timeout-local": lambda b: b.cold_timeout("local"),
    "timeout-ray": lambda b: b.cold_timeout("ray"),
    "failed": Bench.failed_tasks,
    "failed-robustness": Bench.failed_robustness,
    "damaged": Bench.damaged,
    "format1": Bench.old_format,
    "model-edited": Bench.model_edited,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--axes", type=int, default=16, help="goal axes (2 plans each)")
    parser.add_argument("--only", default="", help="run the faults whose name has this word")
    parser.add_argument("--no-ray", action="store_true", help="skip the Ray backend's faults")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    with tempfile.TemporaryDirectory(prefix="bench_faults.") as tmp:
        bench = Bench(Path(tmp), args.axes, not args.no_ray)
        bench.references()
        print(f"{'fault':46}{'exit':>5}{'':11}{'rows':>16}{'equal':>20}{'one line':>14}")
        for name, fault in FAULTS.items():
            if args.only and args.only not in name:
                continue
            if args.no_ray and "ray" in name:
                continue
            fault(bench)
        if args.json is not None:
            args.json.write_text(json.dumps([asdict(o) for o in bench.outcomes], indent=1))
    print("exit codes: 0 all done, 1 some tasks failed (named), 2 bad input or an I/O error, "
          "130 SIGINT, 143 SIGTERM, -9 killed")


if __name__ == "__main__":
    main()
