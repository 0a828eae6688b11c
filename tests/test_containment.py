"""Contained runs: no process a solver starts outlives its run, a lower hard
memory limit is met and noted, a solver's output is its run's log and never
the harness's, junk returned by a solver is a recorded verdict, and runs start
from daemonic processes (Dask workers)."""

from __future__ import annotations

import json
import multiprocessing
import os
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from misbehaving import Chaos, Chatty, Garbage, Spawner, running, spawned, still_running, wait_for_pid

from harness import plugins
from harness.interfaces import Dataset
from harness.results.store import ResultStore
from harness.runner import LOG_BYTES, run_isolated

TESTS = Path(__file__).resolve().parent


@pytest.fixture(scope="module")
def lab() -> Dataset:
    return plugins.DATASETS.get("builtin")()


END_STATUS = {"return": "unsolved", "hang": "timeout", "raise": "error"}


@pytest.mark.parametrize("end", ["return", "hang", "raise"])
@pytest.mark.parametrize("spawn", ["popen", "session", "fork", "daemon"])
def test_no_process_a_solver_started_outlives_its_run(lab: Dataset, tmp_path: Path, spawn: str, end: str) -> None:
    params = {"spawn": spawn, "end": end, "pidfile": str(tmp_path / "pids")}
    result = run_isolated(Spawner, params, lab.generated("lab-6x6", 2, 0), time_limit=0.5 if end == "hang" else 10)
    assert result.status == END_STATUS[end], result.error
    pids = spawned(tmp_path / "pids")
    assert len(pids) == 1 and pids[0] != os.getpid()
    assert still_running(pids) == []


@pytest.mark.parametrize("spawn", ["popen", "fork"])
def test_what_a_run_that_died_started_in_its_session_is_killed(lab: Dataset, tmp_path: Path, spawn: str) -> None:
    params = {"spawn": spawn, "end": "exit", "pidfile": str(tmp_path / "pids")}
    result = run_isolated(Spawner, params, lab.generated("lab-6x6", 2, 0), time_limit=10)
    assert (result.status, result.error) == ("error", "solver process exited with code 3 without a result")
    assert still_running(spawned(tmp_path / "pids")) == []


def test_a_forked_copy_returning_from_solve_does_not_report(lab: Dataset, tmp_path: Path) -> None:
    params = {"spawn": "fork-returns", "end": "return", "pidfile": str(tmp_path / "pids")}
    result = run_isolated(Spawner, params, lab.generated("lab-6x6", 2, 0), time_limit=10)
    assert (result.status, result.error) == ("unsolved", "the run")
    assert still_running(spawned(tmp_path / "pids")) == []


SAID = "print to stdout\nprint to stderr\nos.write to fd 1\nos.write to fd 2\necho from a subprocess\n"


@pytest.mark.parametrize(("end", "status"), [("return", "unsolved"), ("hang", "timeout"), ("segfault", "error")])
def test_what_a_solver_writes_is_its_runs_log(lab: Dataset, end: str, status: str) -> None:
    limit = 0.5 if end == "hang" else 10
    result = run_isolated(Chatty, {"end": end}, lab.generated("lab-6x6", 2, 0), time_limit=limit)
    assert (result.status, result.log) == (status, SAID)


def test_a_flooded_log_keeps_its_last_64_kib(lab: Dataset) -> None:
    result = run_isolated(Chatty, {"flood": 200_000}, lab.generated("lab-6x6", 2, 0), time_limit=10)
    written = 200_001 + len(SAID)
    marker = f"[{written - LOG_BYTES} earlier bytes not kept]\n"
    assert result.log == marker + ("x" * (LOG_BYTES - len(SAID) - 1)) + "\n" + SAID


CHATTY_CLI = textwrap.dedent(
    f"""
    import sys

    sys.path.insert(0, {str(TESTS)!r})
    import misbehaving
    from harness import hookimpl, plugins
    from harness.cli import main


    @hookimpl
    def register_solvers(register):
        register(misbehaving.Chatty)


    if __name__ == "__main__":
        plugins.register_plugin(sys.modules[__name__], "chatty")
        main()
    """
)


def test_harness_run_json_prints_only_json_and_stores_the_log(tmp_path: Path) -> None:
    script, out = tmp_path / "chatty_cli.py", tmp_path / "r.db"
    script.write_text(CHATTY_CLI)
    args = ["run", "--solver", "chatty", "--dataset", "builtin", "--map", "lab-6x6", "--agents", "2,3"]
    done = subprocess.run([sys.executable, str(script), *args, "--instances", "1", "--out", str(out), "--json"],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert [json.loads(line)["status"] for line in lines] == ["unsolved", "unsolved"]
    assert "print to" not in done.stdout + done.stderr and "echo from" not in done.stdout + done.stderr
    with sqlite3.connect(out) as db:
        assert [row[0] for row in db.execute("SELECT log FROM runs ORDER BY agents")] == [SAID, SAID]


LOWERED = textwrap.dedent(
    """
    import json, resource, sys

    sys.path.insert(0, {tests!r})
    resource.setrlimit(resource.RLIMIT_AS, ({hard}, {hard}))
    from harness import plugins
    from harness.runner import run_isolated
    from misbehaving import Chaos

    lab = plugins.DATASETS.get("builtin")()
    runs = [(5, 4096), (1, 4096), (6, 4096), (5, 1024), (5, 0)]
    results = [run_isolated(Chaos, {{}}, lab.generated("lab-6x6", n, 0), 10, mb) for n, mb in runs]
    print(json.dumps([[r.status, r.error.splitlines()[:1], list(r.notes)] for r in results]))
    """
)


def test_a_lower_hard_memory_limit_is_met_and_noted_even_when_the_run_fails() -> None:
    script = LOWERED.format(tests=str(TESTS), hard=3 * 1024**3)
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    note = ["memory cap 4096 MB lowered to the hard limit 3072 MB already in force"]
    assert json.loads(done.stdout) == [
        ["solved", [], note],
        ["error", ["RuntimeError: solver bug"], note],
        ["error", ["solver process killed by SIGSEGV"], note],
        ["solved", [], []],  # 1024 MB is within the hard limit
        ["solved", [], []],  # no cap asked for: the hard limit applies as it is
    ]


@pytest.mark.parametrize(
    ("kind", "message"),
    [
        ("unknown-status", "unknown status 'done' (declared: solved, unsolved, infeasible, timeout)"),
        ("status-none", "unknown status None (declared: solved, unsolved, infeasible, timeout)"),
        ("not-an-output", "solve returned None, not a SolverOutput"),
        ("stats-a-list", "context.stats must be a dict with string keys, got [1, 2]"),
        ("stats-a-list-and-float-cell", "context.stats must be a dict with string keys, got [1, 2]"),
    ],
)
def test_an_output_breaking_the_interface_is_an_error(lab: Dataset, kind: str, message: str) -> None:
    result = run_isolated(Garbage, {"kind": kind}, lab.generated("lab-6x6", 2, 0), time_limit=10)
    assert (result.status, result.error) == ("error", f"solver output rejected: {message}")


def test_an_output_that_cannot_be_sent_is_an_error(lab: Dataset) -> None:
    result = run_isolated(Garbage, {"kind": "stats-unpicklable"}, lab.generated("lab-6x6", 2, 0), time_limit=10)
    assert result.status == "error"
    assert result.error.startswith("the solver's report cannot be sent: TypeError: cannot pickle 'generator' object")


@pytest.mark.parametrize(
    ("kind", "problem"),
    [
        ("paths-a-string", "paths must be a list of paths, got 'abc'"),
        ("path-a-number", "agent 0's path must be a list of cells, got 7"),
        ("float-cell", "agent 0 at t=1: (1.5, 2) is not a (row, col) pair of integers"),
        ("whole-float-cell", "agent 0 at t=1: (1.0, 2.0) is not a (row, col) pair of integers"),
        ("string-cell", "agent 0 at t=1: ('1', '2') is not a (row, col) pair of integers"),
        ("bool-cell", "agent 0 at t=1: (True, False) is not a (row, col) pair of integers"),
        ("none-cell", "agent 0 at t=1: None is not a (row, col) pair of integers"),
        ("triple-cell", "agent 0 at t=1: (1, 2, 3) is not a (row, col) pair of integers"),
        ("nested-cell", "agent 0 at t=1: ((1, 2), (3, 4)) is not a (row, col) pair of integers"),
    ],
)
def test_malformed_paths_are_invalid_with_the_first_problem(lab: Dataset, kind: str, problem: str) -> None:
    result = run_isolated(Garbage, {"kind": kind}, lab.generated("lab-6x6", 2, 0), time_limit=10)
    assert (result.status, result.error) == ("invalid", f"solver returned malformed paths: {problem}")
    assert result.paths is None and result.makespan is None and result.ledger is not None


@pytest.mark.parametrize("kind", ["numpy-integers", "numpy-arrays"])
def test_numpy_integer_cells_are_judged_like_ints(lab: Dataset, kind: str) -> None:
    instance = lab.generated("lab-6x6", 5, 0)
    plain = run_isolated(Chaos, {}, instance, time_limit=10)  # prioritized planning, as Garbage solves
    result = run_isolated(Garbage, {"kind": kind}, instance, time_limit=10)
    assert plain.status == "solved"
    assert (result.status, result.paths, result.sum_of_costs) == ("solved", plain.paths, plain.sum_of_costs)
    assert all(type(value) is int for path in result.paths or [] for cell in path for value in cell)


def test_out_of_bounds_cells_are_judged_by_the_validator(lab: Dataset) -> None:
    result = run_isolated(Garbage, {"kind": "out-of-bounds"}, lab.generated("lab-6x6", 2, 0), time_limit=10)
    assert result.status == "invalid"
    kinds = [(v["kind"], v["agent"], v["timestep"]) for v in result.violations]
    assert ("out_of_bounds", 0, 1) in kinds and result.makespan is None


def test_a_judging_failure_is_an_error_not_a_crash(lab: Dataset, monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(*args: object, **kwargs: object) -> list[object]:
        raise ValueError("validator bug")

    monkeypatch.setattr("harness.runner.validate", broken)
    result = run_isolated(Chaos, {}, lab.generated("lab-6x6", 5, 0), time_limit=10)
    assert (result.status, result.error) == (
        "error", "the harness could not judge the solver's output: ValueError: validator bug")  # fmt: skip


def _in_a_daemon(queue: multiprocessing.Queue) -> None:  # type: ignore[type-arg]
    lab = plugins.DATASETS.get("builtin")()
    result = run_isolated(Chaos, {}, lab.generated("lab-6x6", 5, 0), time_limit=10)
    queue.put((multiprocessing.current_process().daemon, result.status, result.error))


def test_a_run_starts_from_a_daemonic_process() -> None:
    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    process = context.Process(target=_in_a_daemon, args=(queue,), daemon=True)
    process.start()
    try:
        assert queue.get(timeout=120) == (True, "solved", "")
    finally:
        process.join(10)
    assert process.exitcode == 0


LAB = """
name = "lab"
dataset = "builtin"
[[instances]]
map = "lab-6x6"
agents = [2, 3]
generate = 2
seed = 0
[[solvers]]
solver = "pp"
time_limit = 10
"""


def test_a_sweep_runs_on_daemonic_dask_workers(tmp_path: Path) -> None:
    import dask
    from distributed import Client, LocalCluster

    from harness.experiment import jobs, load
    from harness.sweep import DaskBackend, run_sweep

    spec = tmp_path / "lab.toml"
    spec.write_text(LAB)
    events: list[tuple[str, object]] = []
    with dask.config.set({"distributed.worker.daemon": True}):  # the default, whatever an earlier test set
        with LocalCluster(n_workers=2, threads_per_worker=2, processes=True, dashboard_address=None) as cluster:
            with Client(cluster) as client:
                assert set(client.run(lambda: multiprocessing.current_process().daemon).values()) == {True}
            backend = DaskBackend(cluster.scheduler_address, 2)
            with ResultStore(tmp_path / "r.db") as store:
                run_sweep(jobs(load(spec)), store, backend, lambda kind, job, row, progress: events.append((kind, row)))
                statuses = sorted((r["agents"], r["seed"], r["status"]) for r in store.runs())
    assert [kind for kind, _ in events] == ["finished"] * 4, events
    assert statuses == [(agents, seed, "solved") for agents in (2, 3) for seed in (0, 1)]


ABANDONED = textwrap.dedent(
    """
    import sys

    sys.path.insert(0, {tests!r})
    from harness import plugins
    from harness.runner import run_isolated
    from misbehaving import Spawner

    lab = plugins.DATASETS.get("builtin")()
    params = {{"spawn": "popen", "end": "hang", "pidfile": {pidfile!r}}}
    run_isolated(Spawner, params, lab.generated("lab-6x6", 2, 0), 600)
    """
)


def test_a_run_dies_with_the_harness_process(tmp_path: Path) -> None:
    pidfile = tmp_path / "pids"
    harness = subprocess.Popen([sys.executable, "-c", ABANDONED.format(tests=str(TESTS), pidfile=str(pidfile))])
    try:
        sleeper = wait_for_pid(pidfile)
        stat = Path(f"/proc/{sleeper}/stat").read_bytes()
        run = int(stat[stat.rfind(b")") + 2 :].split()[1])  # the sleep's parent: the run's child process
        assert run != harness.pid and running(run)
    finally:
        harness.kill()
        harness.wait()
    try:
        assert still_running([run]) == []  # killed with the fork server, which ends with the harness
    finally:
        os.kill(sleeper, 9)  # what the run started in its session outlives a harness killed outright
