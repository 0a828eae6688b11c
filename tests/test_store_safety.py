"""The results store keeps what it has and stores nothing wrong: files that are
not stores are refused before anything in them changes, readers change nothing,
concurrent creation works, failed writes are one line, corrupt rows are
skipped with their id, runs carry their memory limit and their data's
checksums, and a redraw refuses data that changed."""

from __future__ import annotations

import hashlib
import json
import multiprocessing
import shutil
import sqlite3
import subprocess
import sys
import zlib
from pathlib import Path
from typing import Any

import pytest
from test_paths import locked, snapshot

from harness import plugins, read_results
from harness.campaign import run_all
from harness.errors import HarnessError
from harness.results.store import ResultStore, RunKey
from harness.runner import RunResult
from harness.testing.fixtures import harness, run_into, user_error


def sidecars(path: Path) -> list[str]:
    return sorted(p.name for p in path.parent.iterdir() if p.name.startswith(path.name + "-"))


def untouched(path: Path) -> tuple[bytes, int]:
    return path.read_bytes(), path.stat().st_mtime_ns


@pytest.fixture
def lab() -> Any:
    return plugins.DATASETS.get("builtin")()


@pytest.fixture(scope="module")
def three(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store with three solved runs (ids 1, 2, 3) on builtin data."""
    out = tmp_path_factory.mktemp("safety") / "results.db"
    run_into(out, ("pp",), "--dataset", "builtin", "--agents", "2,3,4")
    return out


# --- refused before anything changes -----------------------------------------------------------


def foreign(path: Path, wal: bool) -> Path:
    with sqlite3.connect(path) as db:
        if wal:
            db.execute("PRAGMA journal_mode=WAL")
        db.execute("CREATE TABLE notes (x)")
        db.execute("INSERT INTO notes VALUES ('mine')")
    db.close()
    assert sidecars(path) == []
    return path


@pytest.mark.parametrize("wal", [False, True], ids=["rollback", "wal"])
@pytest.mark.parametrize("readonly", [False, True], ids=["writer", "reader"])
def test_a_foreign_sqlite_file_is_refused_before_anything_changes(tmp_path: Path, wal: bool, readonly: bool) -> None:
    path = foreign(tmp_path / "other.db", wal)
    before = untouched(path)
    with pytest.raises(HarnessError, match="an SQLite file that is not a harness results store"):
        ResultStore(path, readonly=readonly)
    assert untouched(path) == before and sidecars(path) == []
    with sqlite3.connect(f"file:{path}?mode=ro", uri=True) as db:
        assert db.execute("PRAGMA journal_mode").fetchone()[0] == ("wal" if wal else "delete")


def tampered(path: Path, *statements: str) -> Path:
    ResultStore(path).close()
    db = sqlite3.connect(path)
    for statement in statements:
        db.execute(statement)
    db.commit()
    db.close()
    return path


@pytest.mark.parametrize(
    ("statements", "message"),
    [
        (["UPDATE meta SET value = 'abc' WHERE key = 'format_version'"], "results format version abc, this harness"),
        (["UPDATE meta SET value = '2' WHERE key = 'format_version'"], "results format version 2, this harness"),
        (["DELETE FROM meta"], "a results store without a format version"),
        (["DROP TABLE runs"], "a results store without its runs table"),
        (["ALTER TABLE runs DROP COLUMN status"], "the runs table lacks the columns status"),
        (["DROP TABLE meta", "CREATE TABLE meta (k, v)"], "an SQLite file that is not a harness results store"),
    ],
    ids=["version-text", "version-2", "no-version", "no-runs", "no-status", "other-meta"],
)
@pytest.mark.parametrize("readonly", [False, True], ids=["writer", "reader"])
def test_a_tampered_store_is_one_line_and_left_as_it_is(
    tmp_path: Path, statements: list[str], message: str, readonly: bool
) -> None:
    path = tampered(tmp_path / "r.db", *statements)
    before = untouched(path)
    with pytest.raises(HarnessError, match=message):
        ResultStore(path, readonly=readonly)
    assert untouched(path) == before and sidecars(path) == []


@pytest.mark.parametrize("readonly", [False, True], ids=["writer", "reader"])
def test_a_file_that_is_not_sqlite_is_left_as_it_is(tmp_path: Path, readonly: bool) -> None:
    path = tmp_path / "notes.db"
    path.write_text("my notes, not a database\n" * 50)
    before = untouched(path)
    with pytest.raises(HarnessError, match=r"notes.db: not a harness results database \(file is not a database\)"):
        ResultStore(path, readonly=readonly)
    assert untouched(path) == before and sidecars(path) == []


def test_places_a_store_cannot_be_made(tmp_path: Path) -> None:
    (tmp_path / "file.txt").write_text("x")
    with pytest.raises(HarnessError, match=f"{tmp_path / 'file.txt'} is a file, not a folder"):
        ResultStore(tmp_path / "file.txt" / "deeper" / "r.db")
    with pytest.raises(HarnessError, match=r"n\.db: File name too long"):
        ResultStore(tmp_path / ("n" * 300 + ".db"))
    with pytest.raises(HarnessError, match="is a directory"):
        ResultStore(tmp_path)
    with pytest.raises(HarnessError, match="not a regular file"):
        ResultStore("/dev/null")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


def test_a_folder_that_takes_no_new_file(tmp_path: Path, three: Path) -> None:
    shut = tmp_path / "shut"
    shut.mkdir()
    shutil.copy(three, shut / "results.db")
    with locked(shut):
        before = snapshot(shut)
        with pytest.raises(HarnessError, match="r.db: cannot create the results file: (Permission denied|Operation)"):
            ResultStore(shut / "r.db")
        with pytest.raises(HarnessError, match=f"results.db: cannot write here: {shut}: (Permission denied|Operation)"):
            ResultStore(shut / "results.db")  # SQLite needs a journal beside the store
        assert len(read_results(shut / "results.db")) == 3  # reading needs no new file
        assert snapshot(shut) == before


# --- readers change nothing --------------------------------------------------------------------


def test_reading_commands_create_and_change_nothing(three: Path, tmp_path: Path) -> None:
    path = tmp_path / "results.db"
    shutil.copy(three, path)
    before = untouched(path)
    assert harness("table", str(path), "--format", "csv").exit_code == 0
    assert harness("export", str(path), "--all", "--format", "json").exit_code == 0
    assert harness("show", str(path), "--run", "1", "--out", str(tmp_path / "a.svg")).exit_code == 0
    assert len(read_results(path)) == 3
    assert untouched(path) == before and sidecars(path) == []


def test_a_reader_beside_a_writer_sees_its_runs_and_leaves_its_files(three: Path, tmp_path: Path) -> None:
    path = tmp_path / "results.db"
    shutil.copy(three, path)
    with ResultStore(path) as writer:
        writer.db.execute("DELETE FROM runs WHERE id = 3")
        assert sidecars(path) == ["results.db-shm", "results.db-wal"]
        assert list(read_results(path)["id"]) == [1, 2]  # the writer's change, still in its WAL
        assert sidecars(path) == ["results.db-shm", "results.db-wal"]
        writer.db.execute("DELETE FROM runs WHERE id = 2")
    assert sidecars(path) == []
    assert list(read_results(path)["id"]) == [1]


# --- creation under concurrency ----------------------------------------------------------------


def _open_at_once(path: str, barrier: Any, answers: Any) -> None:
    barrier.wait()
    try:
        with ResultStore(path) as store:
            answers.put(len(store.columns()))
    except Exception as error:  # the answer under test: any failure is reported to the parent
        answers.put(f"{type(error).__name__}: {error}")


def test_processes_making_the_same_new_store_at_once_all_open_it(tmp_path: Path) -> None:
    context = multiprocessing.get_context("fork")
    for attempt in range(25):
        path = tmp_path / f"try-{attempt}" / "r.db"
        barrier, answers = context.Barrier(4), context.Queue()
        workers = [context.Process(target=_open_at_once, args=(str(path), barrier, answers)) for _ in range(4)]
        for worker in workers:
            worker.start()
        for worker in workers:
            worker.join(60)
        got = [answers.get(timeout=5) for _ in workers]
        assert got == [got[0]] * 4 and isinstance(got[0], int), got


def test_two_harness_runs_making_the_same_new_out_both_record(tmp_path: Path) -> None:
    out = tmp_path / "new" / "r.db"
    commands = [
        [sys.executable, "-m", "harness", "run", "--solver", "pp", "--dataset", "builtin", "--agents", agents,
         "--out", str(out)]
        for agents in ("2", "3")
    ]  # fmt: skip
    processes = [subprocess.Popen(c, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for c in commands]
    errors = [p.communicate(timeout=120)[1] for p in processes]
    assert [p.returncode for p in processes] == [0, 0], errors
    assert sorted(read_results(out)["agents"]) == [2, 3]


# --- a write that fails ------------------------------------------------------------------------


def test_a_write_that_fails_is_one_line_naming_the_file(
    three: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "results.db"
    shutil.copy(three, path)

    def full(*args: object) -> None:
        raise sqlite3.OperationalError("database or disk is full")

    monkeypatch.setattr(ResultStore, "_write", full)
    done = harness("run", "--solver", "pp", "--dataset", "builtin", "--agents", "5", "--out", str(path))
    user_error(done, f"{path}: cannot record the run of pp on lab-6x6 seed-0 n=5: database or disk is full")
    assert sidecars(path) == []
    assert len(read_results(path)) == 3


@pytest.mark.parametrize("change", ["removed", "replaced"])
def test_a_store_removed_or_replaced_while_running_is_one_line(lab: Any, tmp_path: Path, change: str) -> None:
    path = tmp_path / "r.db"
    chosen = [lab.generated("lab-6x6", n, 0) for n in (2, 3)]

    def change_once_started(kind: str, instance: Any, row: object) -> None:
        if kind == "started" and instance.agents == 3:
            path.unlink()
            if change == "replaced":
                path.write_text("someone else's file\n")

    message = "r.db: removed or replaced since it was opened; the run of pp on lab-6x6 seed-0 n=3 is not recorded"
    with pytest.raises(HarnessError, match=message):
        with ResultStore(path) as store:
            run_all(plugins.SOLVERS.get("pp"), {}, chosen, store, 10, None, on_event=change_once_started)
    assert sorted(p.name for p in tmp_path.iterdir()) == ([] if change == "removed" else ["r.db"])
    if change == "replaced":
        assert path.read_text() == "someone else's file\n"


# --- corrupt rows ------------------------------------------------------------------------------

#: A tampered value of run 2, and how its line names the problem.
CORRUPTIONS: dict[str, tuple[str, object, str]] = {
    "solution": ("solution", b"\x00\xff", "corrupt solution blob"),
    "solution-cells": ("solution", zlib.compress(b'[[["a", "b"]]]'), "corrupt solution blob"),
    "ledger": ("ledger", b"\x01\x02", "corrupt ledger blob"),
    "params": ("params", "{not json", "corrupt params JSON"),
    "params-list": ("params", "[1, 2]", "corrupt params JSON"),
    "stats": ("stats", "{", "corrupt stats JSON"),
    "metrics": ("metrics", "null", "corrupt metrics JSON"),
    "violations": ("violations", '{"a": 1}', "corrupt violations JSON"),
    "notes": ("notes", "[1]", "corrupt notes JSON"),
    "sources": ("sources", "x", "corrupt sources JSON"),
    "agents": ("agents", "many", "corrupt agents value 'many'"),
}
#: What tables and figures read: a row corrupt elsewhere (a blob) still counts in them.
TABLE_READS = {"params", "stats", "metrics", "violations", "agents"}


@pytest.fixture(params=CORRUPTIONS)
def corrupt(request: pytest.FixtureRequest, three: Path, tmp_path: Path) -> tuple[Path, str, str]:
    """A copy of ``three`` with run 2 tampered; the column and the problem its line names."""
    column, value, problem = CORRUPTIONS[request.param]
    path = tmp_path / "results.db"
    shutil.copy(three, path)
    with sqlite3.connect(path) as db:
        db.execute(f"UPDATE runs SET {column} = ? WHERE id = 2", (value,))
    db.close()
    return path, column, problem


def test_a_corrupt_row_is_reported_with_its_id_and_skipped(corrupt: tuple[Path, str, str], tmp_path: Path) -> None:
    path, column, problem = corrupt
    line = f"{path}: run 2: {problem}; skipped"
    skipped = column in TABLE_READS
    table = harness("table", str(path), "--metrics", "SR", "--format", "csv")
    assert table.exit_code == 0 and table.stderr.splitlines() == ([line] if skipped else []), table.output
    assert [row.split(",")[1] for row in table.stdout.splitlines()[1:]] == (["2", "4"] if skipped else ["2", "3", "4"])
    assert list(read_results(path)["id"]) == ([1, 3] if skipped else [1, 2, 3])
    assert harness("plot", str(path), "--out", str(tmp_path / "figures")).exit_code == 0
    exported = harness("export", str(path), "--all", "--format", "json")
    assert exported.exit_code == 0 and exported.stderr.splitlines() == [line], exported.output
    assert [json.loads(text)["id"] for text in exported.stdout.splitlines()] == [1, 3]
    for command in (["show", str(path), "--run", "2", "--out", str(tmp_path / "a.svg")],
                    ["export", str(path), "--run", "2", "--format", "visualizer"]):  # fmt: skip
        user_error(harness(*command), f"{path}: run 2: {problem}")
    assert harness("show", str(path), "--run", "3", "--out", str(tmp_path / "b.svg")).exit_code == 0


def test_a_solution_that_does_not_fit_its_instance_is_refused(three: Path, tmp_path: Path) -> None:
    path = tmp_path / "results.db"
    shutil.copy(three, path)
    with sqlite3.connect(path) as db:
        db.execute("UPDATE runs SET solution = ? WHERE id = 1", (zlib.compress(b"[[[0, 0]], [[99, 0]]]"),))
    db.close()
    user_error(
        harness("export", str(path), "--run", "1", "--format", "tracker"),
        f"{path}: run 1: corrupt solution blob (does not fit lab-6x6 seed-0 n=2)",
    )


# --- what a run key and a row hold -------------------------------------------------------------


def test_the_memory_limit_is_part_of_the_run_key(lab: Any, tmp_path: Path) -> None:
    inst = lab.generated("lab-6x6", 2, 0)
    pp = plugins.SOLVERS.get("pp")
    with ResultStore(tmp_path / "r.db") as store:
        (first, _), = run_all(pp, {}, [inst], store, 10, 4096)  # fmt: skip
        assert [reused for _, reused in run_all(pp, {}, [inst], store, 10, 4096)] == [True]
        assert [reused for _, reused in run_all(pp, {}, [inst], store, 10, 2048)] == [False]
        assert [reused for _, reused in run_all(pp, {}, [inst], store, 10, None)] == [False]
        assert [reused for _, reused in run_all(pp, {}, [inst], store, 10, 0)] == [True]  # 0 is no cap too
        assert sorted(r["memory_limit_mb"] or 0 for r in store.runs()) == [0, 2048, 4096]
    assert RunKey("pp", "1", {}, inst.provenance, 10, 0, 0).digest == RunKey("pp", "1", {}, inst.provenance, 10).digest


def test_a_run_keyed_without_its_memory_limit_is_found_by_it(lab: Any, tmp_path: Path) -> None:
    inst = lab.generated("lab-6x6", 2, 0)
    pp = plugins.SOLVERS.get("pp")
    with ResultStore(tmp_path / "r.db") as store:
        (row, _), = run_all(pp, {}, [inst], store, 10, 4096)  # fmt: skip
        key = RunKey(pp.name, pp.version, pp().params, inst.provenance, 10, 0, 4096)
        store.db.execute("UPDATE runs SET run_key = ?", (key.unlimited_digest,))  # as keys were made before
        assert [(r["id"], reused) for r, reused in run_all(pp, {}, [inst], store, 10, 4096)] == [(row["id"], True)]
        assert [reused for _, reused in run_all(pp, {}, [inst], store, 10, 1024)] == [False]
        run_all(pp, {}, [inst], store, 10, 4096, force=True)  # replaces the old-keyed run
        assert sorted(r["memory_limit_mb"] for r in store.runs()) == [1024, 4096]


def test_log_and_notes_are_stored_and_shown(lab: Any, tmp_path: Path) -> None:
    inst = lab.generated("lab-6x6", 2, 0)
    key = RunKey("pp", "0", {}, inst.provenance, 10)
    result = RunResult("error", 0.5, error="boom", log="printed by the solver\n", notes=("memory cap lowered",))
    with ResultStore(tmp_path / "r.db") as store:
        row = store.record(key, True, None, result, {})
    assert (row["log"], json.loads(row["notes"]), row["sources"]) == ("printed by the solver\n", ["memory cap lowered"],
                                                                      None)  # fmt: skip
    shown = harness("show", str(tmp_path / "r.db"), "--run", str(row["id"]), "--out", str(tmp_path / "a.svg"))
    user_error(shown, f"--run {row['id']}: this run has no solution to show (error)")
    assert shown.stderr.splitlines()[:3] == [
        "Note: memory cap lowered",
        "Solver log of run 1:",
        "printed by the solver",
    ]


def test_a_store_without_the_newer_columns_is_read_as_it_is_and_extended_by_a_writer(
    three: Path, tmp_path: Path
) -> None:
    path = tmp_path / "results.db"
    shutil.copy(three, path)
    with sqlite3.connect(path) as db:
        for column in ("sources", "log", "notes"):
            db.execute(f"ALTER TABLE runs DROP COLUMN {column}")
    db.close()
    before = untouched(path)
    assert harness("show", str(path), "--run", "1", "--out", str(tmp_path / "a.svg")).exit_code == 0
    assert len(read_results(path)) == 3 and untouched(path) == before
    with ResultStore(path) as store:
        assert {"sources", "log", "notes"} <= set(store.columns())


# --- the dataset's checksums -------------------------------------------------------------------


def test_runs_record_their_files_checksums_and_a_redraw_refuses_changed_files(
    mirror: Path, data_dir: Path, tmp_path: Path
) -> None:
    out = tmp_path / "r.db"
    run_into(out, ("pp",), "--map", "random-32-32-20", "--scen", "1", "--agents", "3")
    run_into(out, ("pp",), "--map", "random-32-32-20", "--instances", "1", "--agents", "3")
    root = plugins.DATASETS.get("movingai")(notify=lambda line: None).root
    scen = next(root.rglob("random-32-32-20-random-1.scen"))
    map_file = next(root.rglob("random-32-32-20.map"))
    with ResultStore(out, readonly=True) as store:
        scenario_run, generated_run = (dict(r) for r in store.runs())
    assert json.loads(scenario_run["sources"]) == [
        [str(path.relative_to(root)), hashlib.sha256(path.read_bytes()).hexdigest()] for path in (map_file, scen)
    ]
    assert generated_run["sources"] is None
    assert harness("show", str(out), "--run", "1", "--out", str(tmp_path / "a.svg")).exit_code == 0
    lines = scen.read_text().splitlines()
    lines[1] = lines[1][:-1] + ("1" if lines[1][-1] != "1" else "2")  # another optimal length: still a valid file
    scen.write_text("\n".join(lines) + "\n")
    changed = f"movingai file {scen.relative_to(root)} changed since run 1 was recorded; refetch or rerun"
    user_error(harness("show", str(out), "--run", "1", "--out", str(tmp_path / "b.svg")), changed)
    user_error(harness("export", str(out), "--run", "1", "--format", "tracker"), changed)
    assert not (tmp_path / "b.svg").exists()
    assert harness("export", str(out), "--run", "2", "--format", "visualizer").exit_code == 0  # no files to check


def test_a_dataset_hashes_each_file_once(movingai: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    import harness_movingai

    hashed: list[Path] = []
    real = harness_movingai.sha256
    monkeypatch.setattr(harness_movingai, "sha256", lambda path: hashed.append(path) or real(path))
    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: None)
    instances = [dataset.scenario("random-32-32-20", "random", 1, n) for n in range(1, 6)]
    assert len(hashed) == 2 and len({i.sources for i in instances}) == 1
