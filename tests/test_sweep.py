"""Experiment files and sweeps: checked fields, the same rows from both
backends, and no lost or doubled run after a SIGKILL or a lost Dask worker."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from harness.errors import HarnessError
from harness.experiment import jobs, load
from harness.results.store import ResultStore
from harness.testing.fixtures import harness, kill_after_finished, user_error

ROOT = Path(__file__).resolve().parent.parent

TINY = """
name = "tiny"
[[instances]]
map = "random-32-32-20"
agents = [5, 10]
scenarios = "1:2"
[[solvers]]
solver = "pp"
time_limit = 10
[[solvers]]
solver = "cbs"
label = "CBS"
time_limit = 10
max_agents = 5
params = { variant = "basic" }
"""


def write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def rows(db: Path) -> list[tuple]:  # type: ignore[type-arg]
    with sqlite3.connect(db) as conn:
        return conn.execute(
            "SELECT solver, params, map, scen, seed, agents, solver_seed, status, makespan, sum_of_costs, "
            "information_units FROM runs ORDER BY solver, map, scen, seed, agents"
        ).fetchall()


def test_an_experiment_expands_to_its_runs(movingai, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    spec = load(write(tmp_path, TINY))
    planned = jobs(spec)
    assert [(j.label, j.instance.provenance.scen, j.instance.agents) for j in planned] == [
        ("pp", 1, 5), ("pp", 1, 10), ("pp", 2, 5), ("pp", 2, 10), ("CBS", 1, 5), ("CBS", 2, 5)]  # fmt: skip
    assert planned[-1].params["variant"] == "basic" and planned[-1].time_limit == 10.0


@pytest.mark.parametrize(
    "change, message",
    [
        (
            ("time_limit = 10\n[[solvers]]", "time_limit = 'soon'\n[[solvers]]"),
            "solvers[0].time_limit: must be a number of seconds above 0 and at most 1000000, got 'soon'",
        ),
        (
            ("agents = [5, 10]", 'agents = [5, "x"]'),
            "instances[0].agents: must be a list of integers or a range like '10:100:10', got [5, 'x']",
        ),
        (("agents = [5, 10]", 'agents = "10:5"'), "instances[0].agents: expected a list like 10,20,30 or 10:100:10"),
        (
            ('scenarios = "1:2"', 'scenarios = "1:2"\nwhoops = 3'),
            "instances[0].whoops: unknown field (known: agents, generate, map, scen_type, scenarios, seed)",
        ),
        (('label = "CBS"', 'label = "pp"'), "solvers: two entries are labelled 'pp'; give each a distinct label"),
        (("max_agents = 5", "max_agents = 0"), "solvers[1].max_agents: must be an integer of at least 1, got 0"),
        (
            ('scenarios = "1:2"', 'scenarios = "1:2"\ngenerate = 3'),
            "instances[0].generate: give either scenarios or generate, not both",
        ),
        (("[[instances]]", "x = [[[instances]]"), "not valid TOML"),
    ],
)
def test_a_bad_field_is_named_with_its_file(tmp_path: Path, change, message) -> None:  # type: ignore[no-untyped-def]
    path = write(tmp_path, TINY.replace(*change))
    with pytest.raises(HarnessError) as caught:
        load(path)
    assert str(caught.value).startswith(f"{path}: ")
    assert message in str(caught.value)


def test_unknown_solver_parameter_and_map_fail_before_any_run(movingai, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path = write(tmp_path, TINY.replace('variant = "basic"', 'variant = "fancy"'))
    out = tmp_path / "r.db"
    result = harness("sweep", str(path), "--out", str(out))
    assert result.exit_code == 2 and f"{path}: solvers[1]" in result.stderr and "fancy" in result.stderr
    assert not out.exists()
    path = write(tmp_path, TINY.replace("random-32-32-20", "random-99"))
    result = harness("sweep", str(path), "--out", str(out))
    assert result.exit_code == 2 and f"{path}: instances[0]:" in result.stderr and "random-99" in result.stderr
    user_error(harness("sweep", str(tmp_path / "nope.toml")), f"{tmp_path / 'nope.toml'}: no such experiment file")


def test_the_shipped_experiments_load(movingai) -> None:  # type: ignore[no-untyped-def]
    smoke = load(ROOT / "experiments" / "smoke.toml")
    paper = load(ROOT / "experiments" / "paper-table1.toml")
    assert len(jobs(smoke)) > 0
    assert {b.map for b in paper.blocks} == {"random-32-32-20", "random-64-64-20", "den312d", "warehouse-10-20-10-2-1"}
    assert {s.solver for s in paper.solvers} >= {"cbs", "icmapf"}
    planned = jobs(paper)
    counts = {(j.label, j.instance.provenance.map) for j in planned}
    assert ("CBS", "den312d") in counts
    per_row = {}
    for j in planned:
        per_row.setdefault((j.label, j.instance.provenance.map, j.instance.agents), 0)
        per_row[(j.label, j.instance.provenance.map, j.instance.agents)] += 1
    assert set(per_row.values()) == {20}  # the paper's 20 instances per row


def test_the_icmapf_protocol_has_20_instances_per_row_5_from_the_scenarios(movingai) -> None:  # type: ignore[no-untyped-def]
    protocol = load(ROOT / "experiments" / "paper-icmapf.toml")
    rows: dict[tuple[str, int], list[Any]] = {}
    for job in jobs(protocol):
        rows.setdefault((job.instance.provenance.map, job.instance.agents), []).append(job.instance.provenance)
    assert len(rows) == 32 and {len(v) for v in rows.values()} == {20}
    for (map_name, _), provenances in rows.items():
        from_scenarios = [p for p in provenances if p.scen is not None]
        assert len(from_scenarios) == (0 if map_name == "den312d" else 5)
        assert len({(p.scen, p.seed) for p in provenances}) == 20  # 20 distinct instances


def sweep_command(path: Path, out: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "harness", "sweep", str(path), "--out", str(out), *extra]


def test_the_smoke_experiment_gives_the_same_rows_on_workers_and_local_dask(movingai, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path = ROOT / "experiments" / "smoke.toml"
    threads, cluster = tmp_path / "threads.db", tmp_path / "dask.db"
    for out, extra in ((threads, ("--workers", "2")), (cluster, ("--workers", "2", "--dask", "local"))):
        done = subprocess.run(sweep_command(path, out, *extra), capture_output=True, text=True, timeout=600)
        assert done.returncode == 0, done.stderr
        assert "48 runs made" in done.stderr
    assert rows(threads) == rows(cluster) and len(rows(threads)) == 48
    assert {r[7] for r in rows(threads)} == {"solved"}
    again = subprocess.run(sweep_command(path, threads, "--workers", "2"), capture_output=True, text=True)
    assert again.returncode == 0 and again.stderr.count("Skipped") == 48 and "0 runs made" in again.stderr


SLOW = """
name = "slow"
[[instances]]
map = "random-32-32-20"
agents = "60:100:10"
scenarios = "1:2"
[[solvers]]
solver = "icmapf"
time_limit = 60
"""


def _keys(db: Path) -> list[str]:
    with ResultStore(db) as store:
        return [r["run_key"] for r in store.runs()]


def test_sigkill_halfway_then_rerun_completes_without_duplicates(movingai, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    path, out = write(tmp_path, SLOW), tmp_path / "r.db"
    kill_after_finished(sweep_command(path, out, "--workers", "2"), 4)
    recorded = len(_keys(out))
    assert 4 <= recorded < 10
    again = subprocess.run(sweep_command(path, out, "--workers", "2"), capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert again.stderr.count("Skipped") == recorded
    keys = _keys(out)
    assert len(keys) == 10 and len(set(keys)) == 10


def test_a_dask_worker_killed_mid_run_loses_and_doubles_nothing(movingai, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from distributed import Client, LocalCluster

    path, out = write(tmp_path, SLOW), tmp_path / "r.db"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            pids = client.run(os.getpid)
            process = subprocess.Popen(sweep_command(path, out, "--dask", cluster.scheduler_address),
                                       stderr=subprocess.PIPE, text=True)  # fmt: skip
            assert process.stderr is not None
            log = []
            for line in process.stderr:
                log.append(line)
                if line.startswith("Finished"):
                    time.sleep(0.3)  # both workers are busy: the victim is mid-run
                    os.kill(next(iter(pids.values())), signal.SIGKILL)
                    break
            log.extend(process.stderr)
            process.wait(timeout=600)
    assert process.returncode == 0, "".join(log)
    keys = _keys(out)
    assert len(keys) == 10 and len(set(keys)) == 10
    assert sum(line.startswith("Finished") for line in log) == 10


def test_a_sweep_on_the_builtin_dataset_runs(tmp_path: Path) -> None:
    spec = write(
        tmp_path,
        'name = "lab"\ndataset = "builtin"\n[[instances]]\nmap = "lab-6x6"\nagents = [2, 3]\ngenerate = 2\nseed = 0\n'
        '[[solvers]]\nsolver = "pp"\ntime_limit = 5\n',
    )
    out = tmp_path / "lab.db"
    done = harness("sweep", str(spec), "--workers", "1", "--out", str(out))
    assert done.exit_code == 0, done.output
    assert sorted((r[2], r[4], r[5], r[7]) for r in rows(out)) == [
        ("lab-6x6", seed, agents, "solved") for seed in (0, 1) for agents in (2, 3)
    ]


def test_closing_a_local_backend_kills_its_runs_in_flight(tmp_path: Path) -> None:
    from misbehaving import Spawner, running, still_running, wait_for_pid

    from harness import plugins
    from harness.experiment import Job
    from harness.results.store import RunKey
    from harness.runner import RunStopped
    from harness.sweep import LocalBackend

    instance = plugins.DATASETS.get("builtin")().generated("lab-6x6", 2, 0)
    params = {"spawn": "popen", "end": "hang", "pidfile": str(tmp_path / "pids")}
    key = RunKey(Spawner.name, Spawner.version, params, instance.provenance, 600.0, 0)
    backend = LocalBackend(1)
    future = backend.submit(Job(key, Spawner, params, instance, 600.0, None, 0, "spawner"))
    sleeper = wait_for_pid(tmp_path / "pids")
    assert running(sleeper)
    backend.close()  # what an interrupted sweep does
    assert isinstance(future.exception(timeout=30), RunStopped)
    assert still_running([sleeper]) == []
