"""The results store: round trips, skipping, versions, and surviving kill -9."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from harness import plugins
from harness.campaign import run_all
from harness.errors import HarnessError
from harness.results.store import FORMAT_VERSION, ResultStore, unpack_ledger, unpack_paths
from harness.testing.fixtures import kill_after_finished
from harness.validate import validate


@pytest.fixture
def lab():  # type: ignore[no-untyped-def]
    return plugins.DATASETS.get("builtin")()


def test_a_run_round_trips_with_its_solution_and_ledger(lab, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    inst = lab.generated("maze-8-8", 4, 2)
    pp = plugins.SOLVERS.get("pp")
    with ResultStore(tmp_path / "r.db") as store:
        ((row, reused),) = run_all(pp, {"restarts": 5}, [inst], store, time_limit=10, memory_limit_mb=None)
    assert not reused and row["status"] == "solved"
    paths = unpack_paths(row["solution"])
    assert paths is not None and validate(inst, paths) == []
    ledger = unpack_ledger(row["ledger"])
    assert ledger is not None and ledger.information_units == row["information_units"]
    assert (row["dataset"], row["map"], row["seed"], row["agents"]) == ("builtin", "maze-8-8", 2, 4)
    assert row["params"] == '{"order": "index", "restarts": 5}'


def test_rerun_skips_and_force_reruns(lab, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    chosen = [lab.generated("lab-6x6", n, 0) for n in (2, 3)]
    pp = plugins.SOLVERS.get("pp")
    with ResultStore(tmp_path / "r.db") as store:
        first = run_all(pp, {}, chosen, store, 10, None)
        second = run_all(pp, {}, chosen, store, 10, None)
        assert [reused for _, reused in second] == [True, True]
        assert [r["id"] for r, _ in second] == [r["id"] for r, _ in first]
        other_limit = run_all(pp, {}, chosen, store, 5, None)
        assert [reused for _, reused in other_limit] == [False, False]  # a different experiment
        other_seed = run_all(pp, {}, chosen, store, 10, None, seed=1)
        assert [r["solver_seed"] for r, reused in other_seed if not reused] == [1, 1]
        forced = run_all(pp, {}, chosen, store, 10, None, force=True)
        assert [reused for _, reused in forced] == [False, False]
        assert len(list(store.runs())) == 6


def test_other_format_version_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "r.db"
    ResultStore(path).close()
    with sqlite3.connect(path) as db:
        db.execute("UPDATE meta SET value = '99' WHERE key = 'format_version'")
    with pytest.raises(HarnessError, match=f"results format version 99, this harness reads version {FORMAT_VERSION}"):
        ResultStore(path)


def test_a_file_that_is_not_a_store(tmp_path: Path) -> None:
    (tmp_path / "notes.db").write_text("hello, this is not sqlite" * 100)
    with pytest.raises(HarnessError, match="not a harness results database"):
        ResultStore(tmp_path / "notes.db")
    with sqlite3.connect(tmp_path / "other.db") as db:
        db.execute("CREATE TABLE t (x)")
    with pytest.raises(HarnessError, match="an SQLite file that is not a harness results store"):
        ResultStore(tmp_path / "other.db")


def test_kill_9_mid_run_loses_only_runs_in_flight(movingai, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "r.db"
    command = [sys.executable, "-m", "harness", "run", "--solver", "pp", "--map", "random-32-32-20",
               "--scen", "1:3", "--agents", "10:100:10", "--out", str(out)]  # fmt: skip
    kill_after_finished(command, 4)
    with ResultStore(out) as store:
        recorded = len(list(store.runs()))
    assert 4 <= recorded < 30
    again = subprocess.run(command, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert again.stderr.count("Skipped") == recorded
    with ResultStore(out) as store:
        rows = list(store.runs())
    assert len(rows) == 30
    assert len({r["run_key"] for r in rows}) == 30
    assert {(r["scen"], r["agents"]) for r in rows} == {(s, n) for s in (1, 2, 3) for n in range(10, 101, 10)}


def test_a_ledger_stored_before_disclosure_times_still_loads() -> None:
    import numpy as np

    from harness.ledger import InformationLedger

    old = {"agents": np.array([3]), "kinds": np.array(["occupancy"]), "heads": np.array([[1, 0, 2]], dtype=np.int32),
           "items": np.array([[0, 4, 5, -1], [2, 4, 6, 7]], dtype=np.int32)}  # fmt: skip
    (disclosure,) = InformationLedger.from_arrays(old)
    assert (disclosure.recipient, disclosure.kind, disclosure.at, disclosure.information_units) == (
        1,
        "occupancy",
        -1,
        2,
    )
    ledger = InformationLedger(3)
    ledger.disclose(2, "occupancy", [(0, 1, 1, -1)], at=9)
    assert [d.at for d in InformationLedger.from_arrays(ledger.to_arrays())] == [9]


# The runs table as stores were first written: the ledger meter's figures had fixed columns.
FIRST_LAYOUT = (
    "run_key TEXT UNIQUE NOT NULL, solver TEXT NOT NULL, solver_version TEXT NOT NULL, params TEXT NOT NULL, "
    "harness_version TEXT NOT NULL, central INTEGER NOT NULL, dataset TEXT NOT NULL, map TEXT NOT NULL, "
    "scen_type TEXT, scen INTEGER, seed INTEGER, agents INTEGER NOT NULL, solver_seed INTEGER NOT NULL, "
    "time_limit REAL NOT NULL, memory_limit_mb INTEGER, status TEXT NOT NULL, makespan INTEGER, "
    "sum_of_costs INTEGER, information_units INTEGER, iu_by_kind TEXT, iu_per_agent_mean REAL, "
    "iu_per_agent_max INTEGER, iu_exposed_max INTEGER, runtime_s REAL NOT NULL, peak_memory_mb REAL, error TEXT, "
    "violations TEXT, stats TEXT, metrics TEXT, solution BLOB, ledger BLOB, recorded_at TEXT NOT NULL, host TEXT"
)


def test_a_store_in_the_first_layout_loads_and_takes_new_runs(tmp_path: Path) -> None:
    import sqlite3

    from harness import read_results
    from harness.testing.fixtures import harness

    path = tmp_path / "old.db"
    db = sqlite3.connect(path)
    db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
    db.execute("INSERT INTO meta VALUES ('format_version', '1')")
    db.execute(f"CREATE TABLE runs (id INTEGER PRIMARY KEY, {FIRST_LAYOUT})")
    metrics = '{"information_units": 12, "iu_by_kind": {"static-cells": 5, "occupancy": 7}, "iu_per_agent_mean": 6.0}'
    db.execute(
        "INSERT INTO runs (run_key, solver, solver_version, params, harness_version, central, dataset, map, "
        "scen_type, scen, seed, agents, solver_seed, time_limit, status, makespan, sum_of_costs, information_units, "
        "iu_by_kind, runtime_s, stats, metrics, recorded_at) VALUES ('k', 'icmapf', '0.9', '{}', '0.1.0', 0, "
        "'builtin', 'lab-6x6', NULL, NULL, 3, 2, 0, 60.0, 'solved', 6, 11, 12, '{}', 0.5, '{}', ?, 'then')",
        (metrics,),
    )
    db.commit()
    db.close()
    frame = read_results(path)
    assert frame.loc[0, "information_units"] == 12
    assert (frame.loc[0, "iu.static-cells"], frame.loc[0, "iu.occupancy"]) == (5, 7)
    assert harness("table", str(path), "--metrics", "SR,IU", "--format", "csv").stdout.splitlines()[1] == (
        "lab-6x6,2,100,12.0"
    )
    done = harness("run", "--solver", "pp", "--dataset", "builtin", "--agents", "2", "--out", str(path))
    assert done.exit_code == 0, done.output
    both = read_results(path)
    assert list(both["solver"]) == ["icmapf", "pp"] and both.loc[1, "information_units"] >= 0
