"""Fault injection (issue 26): the run's contract when things go wrong.

Two runs on one results file, a disk that fills during the appends, an I/O error, damaged
or foreign rows, a results file of the older format, a model edited between runs, tasks
that fail, workers that die or fail while starting, a slow model build under a timeout,
a worker whose parent is gone. Short runs of the executor's test tasks
(``executor_tasks``) and tiny real runs of the commands (goals of 20 degrees, 40
candidates: plans of milliseconds). A full disk is a fake write that stores part of a row
and then fails with ENOSPC (``benchmarks/bench_faults.py`` runs the longer versions, with
a real short write of the kernel).
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import pytest

from cli_helpers import run_cli
from executor_tasks import (
    CheckedTask,
    ContentTask,
    DyingStartTask,
    RaisingPrepareTask,
    SlowStartTask,
    calls,
    task,
)
from reorient.errors import ReorientError
from reorient.model.hand_model import HandModel
from reorient.studies.executor import (
    ExecutorOptions,
    RunAborted,
    TaskStatus,
    execute,
    item_keys,
    results_file,
    task_key,
)
from reorient.studies.executor.file_lock import lock_path

TESTS_DIR = Path(__file__).parents[1]
#: A reach run of 4 plans of milliseconds (2 axes x 2 strategies).
REACH = ["reach", "--angles", "20", "--axes", "2", "--seeds", "1", "--max-candidates", "40"]


def _rows(path: Path) -> list[dict[str, Any]]:
    """The rows of a results file (every line must parse: only whole rows)."""
    lines = path.read_bytes().split(b"\n")
    assert lines[-1] == b"", "the file ends with a whole line"
    return [json.loads(line) for line in lines[1:-1]]


def _one_error_line(err: str, *words: str) -> str:
    lines = _quiet(err)
    assert len(lines) == 1, err
    assert "Traceback" not in err
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


def _quiet(err: str) -> list[str]:
    """The lines of stderr less the notice of a first compilation of CONNECT's kernels."""
    return [x for x in err.strip().splitlines() if not x.startswith("compiling CONNECT's")]


def _timing_free(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in ("wall_time_s", "cpu_time_s")} for r in rows]


# ------------------------------------------------------------ 1. one owner per results file


def test_a_second_run_on_a_held_results_file_refuses_naming_the_owner(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    results, holding, go = tmp_path / "r.jsonl", tmp_path / "holding", tmp_path / "go"
    marks = tmp_path / "marks"
    marks.mkdir()
    script = textwrap.dedent(
        f"""
        import sys, time
        from pathlib import Path
        sys.path.insert(0, {str(TESTS_DIR)!r})
        from executor_tasks import task
        from reorient.studies.executor import ExecutorOptions, execute

        def progress(done, total):
            if done == 1:  # hold the file, mid-run, until the test says go
                Path({str(holding)!r}).touch()
                deadline = time.monotonic() + 900
                while not Path({str(go)!r}).exists() and time.monotonic() < deadline:
                    time.sleep(0.05)

        items = [(v, "ok", {str(marks)!r}) for v in range(4)]
        execute(task, items, 1, progress, options=ExecutorOptions(results_path=Path(
            {str(results)!r})))
        """
    )
    first = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not holding.exists() and first.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert holding.exists(), "the first run did not start"
        items = [(v, "ok", str(marks)) for v in range(4)]
        options = ExecutorOptions(results_path=results, resume=True)
        with pytest.raises(ReorientError, match=rf"in use by process {first.pid} "):
            execute(task, items, 1, options=options)
        # The same through a command: one line, exit 2, before anything is planned.
        code, out, err = run_cli([*REACH, "--results", str(results), "--resume"], capsys)
        assert code == 2 and out == ""
        _one_error_line(err, f"in use by process {first.pid}", "another reorient run")
        go.touch()
        assert first.wait(120) == 0, first.stderr.read() if first.stderr else ""
    finally:
        if first.poll() is None:
            first.kill()
            first.wait()
    rows = _rows(results)
    assert sorted(r["result"]["value"] for r in rows) == [0, 1, 2, 3]  # every row, once
    assert calls(marks) == 4  # the refused runs ran nothing
    assert not lock_path(results).exists()  # released, and its file removed
    again = execute(task, items, 1, options=options)
    assert again.resumed == 4 and len(_rows(results)) == 4  # appended nothing


def test_a_lock_left_by_a_killed_run_is_taken_over(tmp_path: Path) -> None:
    results = tmp_path / "r.jsonl"
    lock_path(results).write_text("999999\n")  # its owner is gone: the kernel dropped the lock
    report = execute(task, [(0, "ok", "")], 1, options=ExecutorOptions(results_path=results))
    assert report.outcomes[0].ok
    assert not lock_path(results).exists()


def test_one_lock_for_every_name_of_a_results_file(tmp_path: Path) -> None:
    from reorient.studies.executor.file_lock import FileLock

    results = tmp_path / "r.jsonl"
    results.write_text("")
    (tmp_path / "link.jsonl").symlink_to(results)
    held = FileLock.acquire(results)
    try:
        with pytest.raises(ReorientError, match=f"in use by process {os.getpid()} "):
            FileLock.acquire(tmp_path / "link.jsonl")
    finally:
        held.release()
    FileLock.acquire(tmp_path / "link.jsonl").release()


# ------------------------------------------------------------ 2. I/O errors during the appends


class _FullDisk:
    """``os.write`` that stores part of the ``fail_at``-th row, then fails with ENOSPC."""

    def __init__(self, fail_at: int) -> None:
        self.fail_at = fail_at
        self.rows = 0
        self.full = False

    def __call__(self, fd: int, data: bytes) -> int:
        if self.full:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        self.rows += 1
        if self.rows == self.fail_at:  # a short write: the kernel stored what fitted
            self.full = True
            return os.write(fd, data[: len(data) // 2])
        return os.write(fd, data)


def test_a_full_disk_keeps_whole_rows_and_ends_the_run_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    results = tmp_path / "r.jsonl"
    items = [(v, "ok", "") for v in range(6)]
    monkeypatch.setattr(results_file, "os_write", _FullDisk(fail_at=3))
    with pytest.raises(RunAborted) as caught:
        execute(task, items, 1, options=ExecutorOptions(results_path=results))
    message = str(caught.value)
    assert "\n" not in message and "No space left on device" in message
    assert "--resume continues it" in message
    report = caught.value.report  # what finished: three tasks, the third not written
    assert [o.status for o in report.outcomes] == [TaskStatus.DONE] * 3 + [TaskStatus.NOT_RUN] * 3
    assert [r["result"]["value"] for r in _rows(results)] == [0, 1]  # the cut row is gone
    assert not lock_path(results).exists()
    monkeypatch.undo()
    resumed = execute(task, items, 1, options=ExecutorOptions(results_path=results, resume=True))
    assert resumed.resumed == 2 and all(o.ok for o in resumed.outcomes)
    assert [o.result["square"] for o in resumed.outcomes] == [v * v for v in range(6)]
    assert sorted(r["result"]["value"] for r in _rows(results)) == list(range(6))


def test_an_io_error_on_fsync_cuts_the_row_back(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    results = tmp_path / "r.jsonl"
    synced = []

    def fsync(fd: int) -> None:
        synced.append(fd)
        if len(synced) == 2:
            raise OSError(errno.EIO, os.strerror(errno.EIO))
        os.fsync(fd)

    monkeypatch.setattr(results_file, "os_fsync", fsync)
    with pytest.raises(RunAborted, match="Input/output error"):
        execute(task, [(v, "ok", "") for v in range(4)], 1,
                options=ExecutorOptions(results_path=results))  # fmt: skip
    assert [r["result"]["value"] for r in _rows(results)] == [0]


def test_a_command_on_a_full_disk_prints_what_finished_then_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    reference = tmp_path / "reference.json"
    code, _, err = run_cli([*REACH, "--json", str(reference)], capsys)
    assert code == 0, err
    results, out_json = tmp_path / "r.jsonl", tmp_path / "out.json"
    monkeypatch.setattr(results_file, "os_write", _FullDisk(fail_at=3))  # 2 rows fit
    code, out, err = run_cli([*REACH, "--results", str(results), "--json", str(out_json)],
                             capsys)  # fmt: skip
    assert code == 2
    _one_error_line(err, "reorient reach: error: cannot write results file",
                    "No space left on device")  # fmt: skip
    assert out.splitlines()[0].startswith("strategy")  # the table of what finished
    assert "3/4 tasks done" in out and "1 not run" in out
    assert len(_rows(results)) == 2 and not out_json.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []
    monkeypatch.undo()
    code, out, err = run_cli(
        [*REACH, "--results", str(results), "--resume", "--json", str(out_json)], capsys
    )
    assert code == 0, err
    assert "4/4 tasks done (2 resumed" in out
    plans = json.loads(out_json.read_text())["plans"]
    assert _timing_free(plans) == _timing_free(json.loads(reference.read_text())["plans"])


def test_an_out_folder_on_a_read_only_file_system_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text("seeds = 1\n[grid]\nmax_candidates = 40\ngoal_angle_deg = 20\n")
    out_dir = tmp_path / "out"
    mkdir = Path.mkdir

    def read_only(self: Path, *args: Any, **kwargs: Any) -> None:
        if self == out_dir:
            raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(self))
        mkdir(self, *args, **kwargs)

    monkeypatch.setattr(Path, "mkdir", read_only)
    code, out, err = run_cli(["sweep", str(spec), "--out", str(out_dir)], capsys)
    assert code == 2 and out == ""
    _one_error_line(err, "reorient sweep: error: cannot create --out", "Read-only file system")


def test_an_io_error_anywhere_in_a_command_is_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """E.g. numba's cache written while the kernels compile, on a full disk."""
    import reorient.commands.reach

    def full(*args: Any) -> None:
        raise OSError(errno.EFBIG, os.strerror(errno.EFBIG), "kernels.nbc")

    monkeypatch.setattr(reorient.commands.reach, "warm_up", full)
    code, out, err = run_cli(REACH, capsys)
    assert code == 2 and out == ""
    _one_error_line(err, "reorient reach: error: File too large: kernels.nbc")


# ------------------------------------------------------------ 6. failed tasks are rows


def test_reach_names_its_failed_plans_and_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import reorient.studies.reach

    plan = reorient.studies.reach.plan_reach_item

    def flaky(item: Any) -> dict[str, Any]:
        if item.strategy == "guided" and item.axis_index == 1:
            raise RuntimeError("out of memory")
        return plan(item)

    monkeypatch.setattr(reorient.studies.reach, "plan_reach_item", flaky)
    out_json = tmp_path / "r.json"
    code, out, err = run_cli([*REACH, "--json", str(out_json)], capsys)
    assert code == 1, err
    assert out.splitlines()[0].startswith("strategy")
    assert "failed: strategy guided, angle_deg 20, axis_index 1, axis [" in out
    assert "seed 0: RuntimeError: out of memory (1 attempt(s))" in out
    data = json.loads(out_json.read_text())
    assert len(data["plans"]) == 3
    (failed,) = data["failed_tasks"]
    assert (failed["strategy"], failed["angle_deg"], failed["axis_index"], failed["seed"]) == (
        "guided", 20.0, 1, 0)  # fmt: skip
    assert failed["error"] == "RuntimeError: out of memory" and len(failed["axis"]) == 3


def test_bench_names_its_failed_trials_and_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import reorient.studies.bench

    trial = reorient.studies.bench.run_trial

    def flaky(scenario: Any, seed: int, *args: Any, **kwargs: Any) -> dict[str, Any]:
        if seed == 1:
            raise RuntimeError("lost the GPU")
        return trial(scenario, seed, *args, **kwargs)

    monkeypatch.setattr(reorient.studies.bench, "run_trial", flaky)
    out_json = tmp_path / "b.json"
    code, out, err = run_cli(["bench", "--trials", "2", "--max-candidates", "40", "--json",
                              str(out_json)], capsys)  # fmt: skip
    assert code == 1, err
    assert out.splitlines()[0].split()[:2] == ["paper", "paper"]  # the table, as always
    assert "failed tasks (not counted)" in out
    assert "failed: scenario paper, seed 1: RuntimeError: lost the GPU" in out
    data = json.loads(out_json.read_text())
    assert [r["seed"] for r in data["trials"]] == [0]
    assert [(f["scenario"], f["seed"]) for f in data["failed_tasks"]] == [("paper", 1)]
    assert data["summaries"]["paper"]["failed_tasks"] == 1


def test_robustness_names_its_failed_runs_and_exits_1(
    paper_plan_path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    import reorient.studies.robustness

    simulate = reorient.studies.robustness.run_trial

    def flaky(trial: Any) -> dict[str, Any]:
        if trial.trial == 0:
            raise RuntimeError("the simulation diverged")
        return simulate(trial)

    monkeypatch.setattr(reorient.studies.robustness, "run_trial", flaky)
    out_json = tmp_path / "rob.json"
    code, out, err = run_cli(["robustness", str(paper_plan_path), "--trials", "2", "--json",
                              str(out_json)], capsys)  # fmt: skip
    assert code == 1, err
    assert "1 runs:" in out
    assert f"failed: plan {paper_plan_path}, trial 0: RuntimeError: the simulation" in out
    data = json.loads(out_json.read_text())
    assert [r["trial"] for r in data["runs"]] == [1]
    assert [(f["plan"], f["trial"]) for f in data["failed_tasks"]] == [(str(paper_plan_path), 0)]


# ------------------------------------------------------------ 7. the results file is data


def _damage(results: Path) -> None:
    """Damage rows 1-7 of a results file of 8 rows (lines 2-8), each another way."""
    lines = results.read_bytes().split(b"\n")[:-1]
    rows = [json.loads(x) for x in lines[1:]]
    damaged = [lines[0]]
    del rows[0]["result"]
    damaged.append(json.dumps(rows[0]).encode())  # line 2: no result
    rows[1]["result"] = {}
    damaged.append(json.dumps(rows[1]).encode())  # line 3: an empty result
    rows[2]["key"] = [1, 2]
    damaged.append(json.dumps(rows[2]).encode())  # line 4: a list as key
    rows[3]["elapsed_s"] = "fast"
    damaged.append(json.dumps(rows[3]).encode())  # line 5: a string as elapsed_s
    damaged.append(lines[5].replace(b'"done"', b'"d\xffne"'))  # line 6: not UTF-8
    damaged.append(b"}{ garbage")  # line 7: not JSON
    damaged.append(lines[8])  # line 8 (row 7): intact
    damaged.append(lines[7][:30])  # line 9: row 6 again, cut short by a kill (no newline)
    results.write_bytes(b"\n".join(damaged))


def test_damaged_rows_are_reported_by_line_and_rerun(tmp_path: Path) -> None:
    results, marks = tmp_path / "r.jsonl", tmp_path / "marks"
    marks.mkdir()
    items = [(v, "ok", str(marks)) for v in range(8)]
    execute(CheckedTask(), items, 1, options=ExecutorOptions(results_path=results))
    _damage(results)
    notes: list[str] = []
    options = ExecutorOptions(results_path=results, resume=True)
    report = execute(CheckedTask(), items, 1, options=options, note=notes.append)
    assert report.notes == tuple(notes)
    assert notes[:4] == [
        f"results file {results} line 2 dropped: no result",
        f"results file {results} line 3 dropped: result has no integer 'value'",
        f"results file {results} line 4 dropped: key is [1, 2], not a task key",
        f"results file {results} line 5 dropped: row 'elapsed_s' is \"fast\", expected a number",
    ]
    assert notes[4].startswith(f"results file {results} line 6 dropped: not UTF-8 text (byte ")
    assert notes[5:] == [f"... and 2 more dropped rows of {results}",
                         f"7 row(s) of {results} dropped: their tasks run again"]  # fmt: skip
    assert report.resumed == 1 and all(o.ok for o in report.outcomes)
    assert calls(marks) == 8 + 7  # the seven damaged rows ran again, the intact one did not
    assert [o.result["square"] for o in report.outcomes] == [v * v for v in range(8)]
    assert sorted(r["result"]["value"] for r in _rows(results)) == list(range(8))
    quiet: list[str] = []
    again = execute(CheckedTask(), items, 1, options=options, note=quiet.append)
    assert again.resumed == 8 and quiet == []  # rewritten: nothing left to report


def test_the_cut_and_garbage_lines_are_named(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    results = tmp_path / "r.jsonl"
    items = [(v, "ok", "") for v in range(8)]
    execute(CheckedTask(), items, 1, options=ExecutorOptions(results_path=results))
    _damage(results)
    monkeypatch.setattr(results_file, "MAX_NOTES", 10)
    header = {"run": "CheckedTask", "function": "executor_tasks:CheckedTask"}
    read = results_file.read_results(results, header)  # no check of the results: {} passes
    assert read.dropped == 6 and read.rewrite
    assert read.notes[4:6] == [
        f"results file {results} line 7 dropped: not JSON (Expecting value at column 1)",
        f"results file {results} line 9 dropped: cut short (the run writing it was killed)",
    ]
    assert len(read.kept) == 2 and len(read.finished) == 2


def test_a_row_of_another_run_refuses_the_file_in_one_line(tmp_path: Path) -> None:
    results = tmp_path / "r.jsonl"
    options = ExecutorOptions(results_path=results)
    execute(task, [(0, "ok", "")], 1, options=options)
    row = _rows(results)[0] | {"run": "bench", "key": "0123456789abcdef"}
    with results.open("a") as handle:
        handle.write(json.dumps(row) + "\n")
    before = results.read_bytes()
    resume = ExecutorOptions(results_path=results, resume=True)
    with pytest.raises(ReorientError) as caught:
        execute(task, [(0, "ok", "")], 1, options=resume)
    message = str(caught.value)
    assert "\n" not in message
    assert "line 3 is a row of reorient bench, not of reorient task" in message
    assert results.read_bytes() == before  # refused: untouched
    other = ExecutorOptions(results_path=results, resume=True, run_name="sweep other")
    with pytest.raises(ReorientError, match=r"holds the tasks of reorient task \(executor_tasks:"):
        execute(task, [(0, "ok", "")], 1, options=other)


def test_a_results_file_of_the_older_format_is_reported_and_rerun(tmp_path: Path) -> None:
    results, marks = tmp_path / "r.jsonl", tmp_path / "marks"
    marks.mkdir()
    items = [(v, "ok", str(marks)) for v in range(3)]
    old = [json.dumps({"reorient_results": 1, "function": "executor_tasks:task"})]
    old += [json.dumps({"index": i, "key": task_key(item), "status": "done", "attempts": 1,
                        "elapsed_s": 0.1, "error": None, "result": {"value": 99}})
            for i, item in enumerate(items)]  # fmt: skip
    results.write_text("\n".join(old) + "\n")
    notes: list[str] = []
    options = ExecutorOptions(results_path=results, resume=True)
    report = execute(task, items, 1, options=options, note=notes.append)
    assert notes == [f"results file {results} has the older format 1 (task keys without the "
                     "model's hash): its 3 row(s) are dropped and their tasks run again"]
    assert report.resumed == 0 and calls(marks) == 3
    assert [o.result["value"] for o in report.outcomes] == [0, 1, 2]
    assert json.loads(results.read_text().splitlines()[0])["reorient_results"] == 2


def test_a_command_reports_a_damaged_row_and_reruns_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    results = tmp_path / "r.jsonl"
    code, _, err = run_cli([*REACH, "--results", str(results)], capsys)
    assert code == 0, err
    lines = results.read_text().splitlines()
    row = json.loads(lines[2])
    row["result"] = {}
    lines[2] = json.dumps(row)
    results.write_text("\n".join(lines) + "\n")
    code, out, err = run_cli([*REACH, "--results", str(results), "--resume"], capsys)
    assert code == 0, err
    assert "Traceback" not in err
    assert _quiet(err) == [
        f"reorient reach: note: results file {results} line 3 dropped: result has no "
        "'axis_index'",
        f"reorient reach: note: 1 row(s) of {results} dropped: their tasks run again",
    ]
    assert "4/4 tasks done (3 resumed" in out


# ------------------------------------------------------------ 8. keys of the model's content


def test_a_changed_model_reruns_its_tasks(tmp_path: Path) -> None:
    model, results, marks = tmp_path / "model.txt", tmp_path / "r.jsonl", tmp_path / "marks"
    marks.mkdir()
    model.write_text("version 1")
    items = [(v, "ok", str(marks)) for v in range(3)]
    func = ContentTask(str(model))
    keys = item_keys(func, items)
    assert keys != [task_key(item) for item in items]  # the content is in the key
    execute(func, items, 1, options=ExecutorOptions(results_path=results))
    options = ExecutorOptions(results_path=results, resume=True)
    assert execute(func, items, 1, options=options).resumed == 3
    model.write_text("version 2")
    report = execute(func, items, 1, options=options)
    assert report.resumed == 0 and calls(marks) == 6
    assert {o.result["content"] for o in report.outcomes} == {"version 2"}


def test_a_sweep_reruns_the_points_of_an_edited_model_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "hand.xml").write_text(HandModel.default().xml)
    spec = tmp_path / "spec.toml"
    spec.write_text('seeds = 1\n[grid]\nmodel = ["hand.xml", "paper"]\nmax_candidates = 40\n'
                    "goal_angle_deg = 20\n")  # fmt: skip
    argv = ["sweep", str(spec), "--out", str(tmp_path / "out"), "--json"]
    code, out, err = run_cli(argv, capsys)
    assert code == 0, err
    first = json.loads(out)
    code, out, err = run_cli([*argv, "--resume"], capsys)
    assert code == 0 and json.loads(out)["resumed"] == 2
    xml = (tmp_path / "hand.xml").read_text()
    (tmp_path / "hand.xml").write_text(xml.replace("<mujoco", "<!-- edited -->\n<mujoco", 1))
    code, out, err = run_cli([*argv, "--resume"], capsys)
    assert code == 0, err
    again = json.loads(out)
    assert again["resumed"] == 1  # the packaged model's point; hand.xml's ran again
    assert [p["summary"]["found"] for p in again["points"]] == [
        p["summary"]["found"] for p in first["points"]
    ]


# ------------------------------------------------------------ 4, 5. workers and their start


def test_the_task_timeout_does_not_count_the_model_build(tmp_path: Path) -> None:
    """A worker's prepare (1.5 s) is over before its first task's timer (1 s) starts."""
    items = [(v, "ok", str(tmp_path)) for v in range(4)]
    options = ExecutorOptions(task_timeout=1.0, retries=0)
    report = execute(SlowStartTask(1.5), items, 2, options=options)
    assert all(o.ok for o in report.outcomes), [o.error for o in report.outcomes]
    assert report.retried == 0 and calls(tmp_path) == 4


def test_a_worker_that_dies_while_starting_is_replaced(tmp_path: Path) -> None:
    items = [(v, "ok", "") for v in range(4)]
    report = execute(DyingStartTask(str(tmp_path), deaths=2), items, 2,
                     options=ExecutorOptions(retries=2))  # fmt: skip
    assert all(o.ok for o in report.outcomes)
    assert report.workers == 2 + 2


@pytest.mark.parametrize("jobs", [1, 2])
def test_no_worker_that_can_start_ends_the_run_in_one_line(jobs: int, tmp_path: Path) -> None:
    items = [(v, "ok", "") for v in range(3)]
    func: Any = DyingStartTask(str(tmp_path), deaths=-1) if jobs > 1 else RaisingPrepareTask()
    with pytest.raises(RunAborted) as caught:
        execute(func, items, jobs, options=ExecutorOptions(retries=1))
    message = str(caught.value)
    assert "\n" not in message
    if jobs > 1:
        assert message == ("no worker could start (2 attempt(s) per worker): a worker process "
                           "exited while starting (exit code 3)")  # fmt: skip
        assert len(list(tmp_path.glob("start-*"))) == 2 * 2
    else:
        assert message == "the tasks could not be prepared: ValueError: the model cannot be built"
    assert [o.status for o in caught.value.report.outcomes] == [TaskStatus.NOT_RUN] * 3


def test_a_worker_that_cannot_prepare_ends_the_run_in_one_line() -> None:
    with pytest.raises(RunAborted, match=r"^no worker could start \(1 attempt\(s\) per worker\): "
                       r"a worker could not prepare the tasks: ValueError: the model cannot"):
        execute(RaisingPrepareTask(), [(0, "ok", ""), (1, "ok", "")], 2,
                options=ExecutorOptions(retries=0))  # fmt: skip


def test_the_report_says_how_many_tasks_were_retried_and_why(tmp_path: Path) -> None:
    items = [(v, "die" if v == 1 else "ok", "") for v in range(3)]
    report = execute(task, items, 2, options=ExecutorOptions(retries=1))
    assert report.outcomes[1].faults == ("worker died (exit code 7)",) * 2
    assert report.retry_reasons() == {"worker died (exit code 7)": 1}
    assert "1 retried: 1 x worker died (exit code 7), 1 failed" in report.summary()


def test_a_worker_whose_parent_is_gone_exits_without_a_traceback() -> None:
    code = (
        "from multiprocessing import Pipe\n"
        "from reorient.studies.executor.local import _send\n"
        "ours, theirs = Pipe()\n"
        "ours.close()\n"
        "_send(theirs, ('done', 0, {'value': 1}, 0.1))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    assert proc.returncode == 1 and proc.stderr == ""


# ------------------------------------------------------------ 9. what a killed driver started


def test_the_reaper_stops_what_a_killed_driver_started() -> None:
    """The Ray backend's reaper, without Ray: a driver starts a long child (standing for
    Ray's agents) and the reaper, then is SIGKILLed; the child is stopped soon after."""
    script = textwrap.dedent(
        """
        import os, subprocess, time
        from reorient.studies.executor.ray_backend import _start_reaper
        from reorient.studies.executor.ray_reaper import descendants

        before = descendants(os.getpid())
        child = subprocess.Popen(["sleep", "300"])
        reaper = _start_reaper(before)
        print(child.pid, reaper.pid, flush=True)
        time.sleep(300)
        """
    )
    from test_executor import _wait_gone

    driver = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        assert driver.stdout is not None
        child, reaper = (int(p) for p in driver.stdout.readline().split())
        os.kill(driver.pid, 9)
        driver.wait(60)
        assert _wait_gone([child, reaper], 30.0) == []
    finally:
        if driver.poll() is None:
            driver.kill()
            driver.wait()
