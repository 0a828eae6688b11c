"""Exports read back with each format's own rules give the stored solutions."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest

from harness.model import position
from harness.results.formats import read_tracker_plan, read_visualizer, tracker_plan
from harness.results.store import ResultStore, unpack_paths
from harness.testing.fixtures import harness, run_into, user_error
from harness.validate import validate


@pytest.fixture(scope="module")
def results(movingai, tmp_path_factory) -> Path:  # type: ignore[no-untyped-def]
    out = tmp_path_factory.mktemp("export") / "r.db"
    run_into(out, ("icmapf", "cbs"), "--map", "random-32-32-20", "--scen", "1:2", "--agents", "10,20")
    run_into(out, ("pp",), "--map", "random-32-32-20", "--instances", "1", "--agents", "5")
    return out


def stored(results: Path) -> dict[int, list[list[tuple[int, int]]]]:
    with ResultStore(results) as store:
        return {r["id"]: unpack_paths(r["solution"]) for r in store.runs()}


def test_the_papers_tracker_example() -> None:
    # (x,y): (0,0)->(0,1)->(1,1)->(2,1)->(2,0)->(2,0)->(1,0) is drruwl; our cells are (row, col) = (y, x).
    path = [(y, x) for x, y in [(0, 0), (0, 1), (1, 1), (2, 1), (2, 0), (2, 0), (1, 0)]]
    assert tracker_plan(path) == "drruwl"
    assert tracker_plan([(0, 0), (0, 1), (0, 2), (0, 3), (0, 3), (1, 3)], rle=True) == "3rwd"
    assert read_tracker_plan("3rwd", (0, 0)) == [(0, 0), (0, 1), (0, 2), (0, 3), (0, 3), (1, 3)]


def test_visualizer_export_round_trips(results: Path, tmp_path: Path) -> None:
    for run_id, paths in stored(results).items():
        if paths is None:
            continue
        out = tmp_path / f"{run_id}.txt"
        assert (
            harness("export", str(results), "--run", str(run_id), "--format", "visualizer", "--out", str(out)).exit_code
            == 0
        )
        back = read_visualizer(out)
        horizon = max(len(p) for p in paths)
        assert back == [[position(p, t) for t in range(horizon)] for p in paths]  # finished agents padded
        header = dict(line.split("=", 1) for line in out.read_text().splitlines() if "=" in line and ":(" not in line)
        assert header["agents"] == str(len(paths)) and header["map_file"] == "random-32-32-20.map"
    folder = tmp_path / "all"
    done = harness("export", str(results), "--all", "--format", "visualizer", "--out", str(folder))
    assert done.exit_code == 0 and len(list(folder.glob("run-*.txt"))) == sum(
        p is not None for p in stored(results).values()
    )


@pytest.mark.parametrize("rle", [False, True])
def test_tracker_export_round_trips(results: Path, movingai, rle: bool) -> None:  # type: ignore[no-untyped-def]
    args = ["export", str(results), "--all", "--format", "tracker"] + (["--rle"] if rle else [])
    rows = list(csv.DictReader(io.StringIO(harness(*args).stdout)))
    assert rows and all(
        set(r) == {"map_name", "scen_type", "type_id", "agents", "solution_cost", "solution_plan"} for r in rows
    )
    for row in rows:
        inst = movingai.scenario(row["map_name"], row["scen_type"], int(row["type_id"]), int(row["agents"]))
        plans = row["solution_plan"].split("\n")
        assert len(plans) == inst.agents
        paths = [read_tracker_plan(plan, start) for plan, start in zip(plans, inst.starts)]
        assert validate(inst, paths) == []
        assert sum(len(p) - 1 for p in paths) == int(row["solution_cost"])  # each plan stops where its agent rests


def test_tracker_refuses_generated_instances_and_json_carries_paths(results: Path) -> None:
    ids = {i for i, p in stored(results).items()}
    generated = max(ids)  # the pp run on a generated instance came last
    user_error(
        harness("export", str(results), "--run", str(generated), "--format", "tracker"),
        "random-32-32-20 seed-0 n=5: the MAPF tracker takes MovingAI scenario instances, not generated ones",
    )
    lines = harness("export", str(results), "--all", "--format", "json").stdout.splitlines()
    records = [json.loads(line) for line in lines]
    assert {r["id"] for r in records} == ids
    assert all(
        r["paths"] == ([list(map(list, p)) for p in stored(results)[r["id"]]] if r["paths"] else None) for r in records
    )
    user_error(harness("export", str(results), "--format", "json"), "give --run ID or --all")
    user_error(
        harness("export", str(results), "--run", "999", "--format", "json"),
        f"--run 999: no run with this id in {results}",
    )


def test_an_invalid_stored_solution_is_one_line_for_the_tracker(results: Path, tmp_path: Path) -> None:
    import shutil
    import sqlite3

    from harness.results.store import pack_paths

    copy = tmp_path / "r.db"
    shutil.copy(results, copy)
    first, paths = next((i, p) for i, p in stored(results).items() if p is not None)
    jumping = [[path[0], *path[2:]] if len(path) > 2 else path for path in paths]  # a skipped cell: not a unit move
    with sqlite3.connect(copy) as db:
        db.execute("UPDATE runs SET status = 'invalid', solution = ? WHERE id = ?", (pack_paths(jumping), first))
    db.close()
    done = harness("export", str(copy), "--run", str(first), "--format", "tracker")
    user_error(done, f"run {first} (invalid): not a unit move", prefix=True)
    assert done.stderr.splitlines()[-1].endswith("; the tracker takes valid solutions")
