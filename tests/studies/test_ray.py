"""The executor's Ray backend against a real local Ray instance (``ray.init(num_cpus=2)``).

Ray is in the ``test`` extra; the instance starts once for this module (a few seconds).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from test_executor import _wait_gone

from cli_helpers import run_cli
from executor_tasks import CountingTask, DyingStartTask, SlowStartTask, calls, task
from reorient.studies.bench import SCENARIOS, Scenario, TrialTask, run_trials, trial_items
from reorient.studies.executor import ExecutorOptions, RunAborted, TaskStatus, execute, run_tasks

TESTS_DIR = Path(__file__).parents[1]
RAY = ExecutorOptions(backend="ray")


@pytest.fixture(scope="module")
def ray_instance() -> Iterator[Any]:
    """A local Ray instance with 2 CPUs whose workers can import the tests' task module."""
    ray = pytest.importorskip("ray")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")  # no reports from tests
    path = os.pathsep.join(p for p in (str(TESTS_DIR), os.environ.get("PYTHONPATH")) if p)
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        runtime_env={"env_vars": {"PYTHONPATH": path}},
    )
    yield ray
    ray.shutdown()


def _counts(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The rows less their wall times (the counts are deterministic, the times are not)."""
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def test_same_counts_as_local_on_the_papers_task(ray_instance: Any) -> None:
    scenario = Scenario("haar-500", sampler="haar", max_candidates=500)
    local = run_trials(scenario, 4, jobs=1)
    items = trial_items(scenario, 4, False)
    report = execute(TrialTask(), items, 2, options=RAY)
    assert report.backend == "ray" and report.workers == 2
    assert all(o.ok for o in report.outcomes)
    assert _counts([o.result for o in report.outcomes]) == _counts(local)  # type: ignore[misc]
    assert any(r["success"] for r in local)  # the comparison covers found plans too


def test_the_task_function_reaches_each_worker_once(ray_instance: Any) -> None:
    rows = run_tasks(CountingTask(), list(range(8)), 2, options=RAY)
    assert [r["value"] for r in rows] == list(range(8))
    assert {r["builds"] for r in rows} == {1}  # one model per worker, whatever the tasks
    assert len({r["pid"] for r in rows}) <= 2


def test_a_raising_task_is_recorded_and_the_rest_complete(ray_instance: Any) -> None:
    items = [(v, "raise" if v == 1 else "ok", "") for v in range(5)]
    report = execute(task, items, 2, options=RAY)
    assert [o.ok for o in report.outcomes] == [True, False, True, True, True]
    assert report.outcomes[1].error == "ValueError: value 1 is bad"
    assert report.outcomes[1].attempts == 1
    assert [o.result["square"] for o in report.outcomes if o.ok] == [0, 4, 9, 16]
    # results computed on Ray workers, not here
    assert os.getpid() not in {o.result["pid"] for o in report.outcomes if o.ok}


def test_a_result_that_cannot_be_sent_back_is_recorded(ray_instance: Any) -> None:
    report = execute(task, [(0, "unpicklable", ""), (1, "ok", "")], 2, options=RAY)
    assert report.outcomes[0].status is TaskStatus.FAILED
    assert report.outcomes[0].attempts == 1  # not retried: the worker is fine
    assert "pickle" in (report.outcomes[0].error or "")
    assert report.outcomes[1].ok


def test_a_task_over_its_timeout_is_retried_then_recorded(
    ray_instance: Any, tmp_path: Path
) -> None:
    items = [(v, "hang" if v == 0 else "ok", str(tmp_path)) for v in range(3)]
    report = execute(task, items, 2, options=ExecutorOptions(backend="ray", task_timeout=2.0,
                                                             retries=1))  # fmt: skip
    hung = report.outcomes[0]
    assert hung.status is TaskStatus.FAILED
    assert hung.error == "timed out after 2 s"
    assert hung.attempts == 2 and calls(tmp_path, 0) == 2
    assert report.outcomes[1].ok and report.outcomes[2].ok
    assert report.retried == 1


def test_a_dead_worker_is_replaced_and_its_task_retried(ray_instance: Any, tmp_path: Path) -> None:
    items = [(v, "die" if v == 2 else "ok", str(tmp_path)) for v in range(4)]
    report = execute(task, items, 2, options=ExecutorOptions(backend="ray", retries=1))
    dead = report.outcomes[2]
    assert dead.status is TaskStatus.FAILED and dead.error is not None
    assert dead.error.startswith("worker died")
    assert dead.attempts == 2 and calls(tmp_path, 2) == 2
    assert [o.ok for o in report.outcomes] == [True, True, False, True]


def test_resume_skips_finished_tasks(ray_instance: Any, tmp_path: Path) -> None:
    marks = tmp_path / "marks"
    marks.mkdir()
    results = tmp_path / "r.jsonl"
    items = [(v, "ok", str(marks)) for v in range(6)]
    run_tasks(task, items[:3], 2, options=ExecutorOptions(backend="ray", results_path=results))
    assert calls(marks) == 3
    resumed = execute(
        task, items, 2, options=ExecutorOptions(backend="ray", results_path=results, resume=True)
    )
    assert calls(marks) == 6  # only the three new tasks ran
    assert [o.resumed for o in resumed.outcomes] == [True] * 3 + [False] * 3
    assert [o.result["square"] for o in resumed.outcomes] == [v * v for v in range(6)]


def test_sweep_on_ray_gives_the_local_table(
    ray_instance: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    spec = tmp_path / "spec.toml"
    spec.write_text(
        'seeds = 2\n[grid]\nsampler = ["paper", "haar"]\nmax_candidates = 150\n'
    )
    code_local, _, err = run_cli(["sweep", str(spec), "--out", str(tmp_path / "l")], capsys)
    assert code_local == 0, err
    code_ray, out, err = run_cli(
        ["sweep", str(spec), "--out", str(tmp_path / "r"), "--backend", "ray", "--jobs", "2"],
        capsys,
    )
    assert code_ray == 0, err
    assert "on 2 ray workers" in out
    local = json.loads((tmp_path / "l" / "summary.json").read_text())
    ray = json.loads((tmp_path / "r" / "summary.json").read_text())
    for summary in (local, ray):
        for point in summary["points"]:
            point["summary"].pop("median_wall_time_s")
    assert ray["points"] == local["points"]
    assert ray["backend"] == "ray" and local["backend"] == "local"


def test_bench_with_the_ray_backend(
    ray_instance: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out_json = tmp_path / "bench.json"
    code, out, err = run_cli(
        ["bench", "--trials", "2", "--sampler", "haar", "--backend", "ray", "--jobs", "2",
         "--json", str(out_json)],
        capsys,
    )  # fmt: skip
    assert code == 0, err
    data = json.loads(out_json.read_text())
    assert data["backend"] == "ray" and len(data["trials"]) == 2
    local = run_trials(SCENARIOS["haar"], 2)
    assert _counts(data["trials"]) == _counts(
        [{**r, "scenario": data["trials"][0]["scenario"]} for r in local]
    )


def test_reach_with_the_ray_backend(
    ray_instance: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """reach sends its plans through the same executor as bench: the same rows as local."""
    rows = {}
    for backend in ("ray", "local"):
        out = tmp_path / f"reach_{backend}.json"
        code, _, err = run_cli(
            ["reach", "--angles", "20", "--axes", "2", "--seeds", "1", "--max-candidates", "50",
             "--backend", backend, "--jobs", "2", "--json", str(out)],
            capsys,
        )  # fmt: skip
        assert code == 0, err
        rows[backend] = [
            (r["axis"], r["success"], r["candidates"]) for r in json.loads(out.read_text())["plans"]
        ]
    assert rows["ray"] == rows["local"] and len(rows["ray"]) == 4  # 2 axes x 2 strategies


def test_missing_ray_is_one_line_and_exit_2(tmp_path: Path) -> None:
    """Without the ray package (its import blocked) --backend ray fails before any work."""
    code = (
        "import sys; sys.modules['ray'] = None\n"
        "from reorient.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    for argv in (
        ["bench", "--trials", "1", "--backend", "ray"],
        ["sweep", str(tmp_path / "none.toml"), "--backend", "ray"],
    ):
        if argv[0] == "sweep":
            (tmp_path / "none.toml").write_text("seeds = 1\n")
            argv += ["--out", str(tmp_path / "out")]
        proc = subprocess.run(
            [sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120
        )
        assert proc.returncode == 2, proc.stderr
        assert proc.stdout == ""
        lines = proc.stderr.strip().splitlines()
        assert lines == [
            f"reorient {argv[0]}: error: the ray backend needs the ray package: "
            "pip install 'reorient[ray]'"
        ]
    assert not (tmp_path / "out" / "results.jsonl").exists()


def test_an_address_where_nothing_listens_is_one_line_and_exit_2(
    capsys: pytest.CaptureFixture[str],
) -> None:
    pytest.importorskip("ray")
    with socket.socket() as sock:  # a free port on this machine, closed again
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    for address in (f"127.0.0.1:{port}", f"ray://127.0.0.1:{port}"):
        code, out, err = run_cli(
            ["bench", "--trials", "1", "--backend", "ray", "--address", address], capsys
        )
        assert code == 2 and out == ""
        assert err.strip().splitlines() == [
            f"reorient bench: error: cannot reach Ray at {address}: Connection refused "
            f"(is {'the Ray Client server' if address.startswith('ray') else 'ray start --head'}"
            " running there?)"
        ]


# ---------------------------------------------------------------- faults (issue 26)


def test_a_replacement_worker_that_dies_while_starting_is_retried(
    ray_instance: Any, tmp_path: Path
) -> None:
    """Task 1's worker dies midway; the first replacement dies while starting; the next one
    finishes the task: nothing aborts, every result is there."""
    starts, marks = tmp_path / "starts", tmp_path / "marks"
    starts.mkdir()
    marks.mkdir()
    items = [(v, "die-once" if v == 1 else "ok", str(marks)) for v in range(4)]
    func = DyingStartTask(str(starts), die_at=(1,))  # start 1: the first replacement
    report = execute(func, items, 1, options=ExecutorOptions(backend="ray", retries=2))
    assert all(o.ok for o in report.outcomes), [o.error for o in report.outcomes]
    assert [o.result["square"] for o in report.outcomes] == [0, 1, 4, 9]
    assert report.outcomes[1].attempts == 2
    assert report.outcomes[1].retry_reasons == ("worker died (ActorDiedError)",)
    assert len(list(starts.iterdir())) == 3 and report.workers == 3


def test_no_ray_worker_that_can_start_ends_the_run_in_one_line(
    ray_instance: Any, tmp_path: Path
) -> None:
    with pytest.raises(RunAborted) as caught:
        execute(DyingStartTask(str(tmp_path), deaths=-1), [(0, "ok", "")], 1,
                options=ExecutorOptions(backend="ray", retries=1))  # fmt: skip
    assert str(caught.value) == ("no worker could start (2 attempt(s) per worker): a Ray worker "
                                 "died while starting (ActorDiedError)")  # fmt: skip
    assert len(list(tmp_path.iterdir())) == 2


def test_the_task_timeout_does_not_count_the_model_build_on_ray(
    ray_instance: Any, tmp_path: Path
) -> None:
    items = [(v, "ok", str(tmp_path)) for v in range(3)]
    options = ExecutorOptions(backend="ray", task_timeout=1.0, retries=0)
    report = execute(SlowStartTask(1.5), items, 2, options=options)
    assert all(o.ok for o in report.outcomes), [o.error for o in report.outcomes]
    assert report.retried == 0 and calls(tmp_path) == 3


def _descendants(pid: int) -> list[int]:
    from reorient.studies.executor.ray_reaper import descendants

    return list(descendants(pid))


@pytest.mark.parametrize(
    ("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGKILL, -9)], ids=["TERM", "KILL"]
)
def test_a_signalled_ray_driver_leaves_no_ray_process(
    tmp_path: Path, sig: int, code: int
) -> None:
    """SIGTERM: one line, exit 143 (not Ray's 15 and its stack dump); SIGKILL: no code runs
    in the driver, and still its Ray instance (the agents too) is gone soon after."""
    pytest.importorskip("ray")
    spec = tmp_path / "spec.toml"
    spec.write_text("seeds = 16\n[grid]\nmax_candidates = 2000\n")
    results = tmp_path / "out" / "results.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "reorient.cli", "sweep", str(spec), "--out",
         str(tmp_path / "out"), "--backend", "ray", "--jobs", "2"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    ray_processes: list[int] = []
    try:
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline and proc.poll() is None:
            if results.exists() and len(results.read_text().splitlines()) >= 2:
                break
            time.sleep(0.1)
        assert proc.poll() is None, "the sweep ended before it could be signalled"
        ray_processes = _descendants(proc.pid)
        assert len(ray_processes) >= 4  # GCS, raylet, agents, workers (and the reaper)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err
    if sig == signal.SIGTERM:
        assert err.strip().splitlines()[-1:] == ["reorient sweep: terminated"], err
        assert "SIGTERM received" not in err and "Traceback" not in err
    assert _wait_gone(ray_processes, 30.0) == []  # Ray's agents alone would live 60 s
    rows = [json.loads(x) for x in results.read_text().splitlines()[1:]]
    assert rows and all(r["status"] == "done" for r in rows)  # whole rows only
