"""Choosing meters: ``harness run --meter NAME:KEY=VALUE``, a solver's own
``meters``, an experiment's ``meters``; meters with choices measure only the
runs they are asked for, and a recorded run is measured again, in place, from
its stored paths and ledger when a meter (or other parameters) is asked for."""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

import harness_sensing
from harness import hookimpl, plugins
from harness.campaign import remeasure
from harness.errors import HarnessError
from harness.experiment import jobs, load
from harness.metering import meter_spec, meters
from harness.model import Provenance
from harness.results.store import ResultStore, RunKey, unpack_paths
from harness.runner import RunResult
from harness.testing import grid, instance
from harness.testing.fixtures import harness, user_error
from harness_pp import PrioritizedPlanning

ROOT = Path(__file__).resolve().parent.parent
RUN = ("run", "--solver", "pp", "--dataset", "builtin", "--map", "maze-8-8", "--agents", "3,5", "--instances", "2")


@pytest.fixture(autouse=True)
def sensing() -> Iterator[None]:
    """The sensing meters, registered in this process when no installed entry point has."""
    mine = "fov" not in plugins.METERS.all()
    if mine:
        plugins.register_plugin(harness_sensing, "sensing-under-test")
    yield
    if mine:
        plugins.unregister_plugin("sensing-under-test")


def seen(paths: list[list[tuple[int, int]]], goals: list[tuple[int, int]], radius: int) -> int:
    """Other agents within ``radius`` (Chebyshev) of each agent, per timestep
    0 .. makespan-1, agents waiting on their last cell: counted one by one."""

    def at(i: int, t: int) -> tuple[int, int]:
        return paths[i][min(t, len(paths[i]) - 1)]

    arrivals = [min(t for t in range(len(p)) if all(c == g for c in p[t:])) for p, g in zip(paths, goals)]
    return sum(
        max(abs(at(i, t)[0] - at(j, t)[0]), abs(at(i, t)[1] - at(j, t)[1])) <= radius
        for t in range(max(arrivals))
        for i in range(len(paths))
        for j in range(len(paths))
        if i != j
    )  # fmt: skip


def stored(out: Path) -> list[dict[str, Any]]:
    with ResultStore(out, readonly=True) as store:
        return [{**dict(row), "metrics": json.loads(row["metrics"])} for row in store.runs()]


def goals_of(row: dict[str, Any]) -> list[tuple[int, int]]:
    return [tuple(path[-1]) for path in unpack_paths(row["solution"])]  # type: ignore[misc]  # solved: ends on goals


def test_meters_with_choices_measure_only_the_runs_they_are_asked_for(tmp_path: Path) -> None:
    out = tmp_path / "r.db"
    assert harness(*RUN, "--out", str(out)).exit_code == 0
    for row in stored(out):
        assert "fov_iu" not in row["metrics"] and "message_iu" not in row["metrics"]
        assert row["metrics"]["meter_params"] == {"ledger": {}}
        assert row["metrics"]["information_units"] > 0  # the always-on ledger meter


def test_meter_parameters_reach_the_figures_and_are_stored_with_them(tmp_path: Path) -> None:
    out = tmp_path / "r.db"
    done = harness(*RUN, "--out", str(out), "--meter", "fov:radius=2", "--meter", "messages", "--json")
    assert done.exit_code == 0, done.output
    rows = stored(out)
    assert len(rows) == 4 and {row["status"] for row in rows} == {"solved"}
    for row in rows:
        paths = unpack_paths(row["solution"])
        assert paths is not None
        assert row["fov_iu"] == row["metrics"]["fov_iu"] == seen(paths, goals_of(row), 2)
        assert row["metrics"]["message_iu"] == 0  # prioritized planning sends no messages
        assert row["metrics"]["meter_params"]["fov"]["radius"] == 2
        assert row["metrics"]["meter_params"]["messages"] == {"pair_once": False}
    assert sum(row["fov_iu"] for row in rows) > 0  # the instances do bring agents near each other
    printed = [json.loads(line) for line in done.stdout.splitlines()]
    assert [p["fov_iu"] for p in printed] == [row["fov_iu"] for row in rows]


def test_a_recorded_run_is_measured_again_in_place(tmp_path: Path) -> None:
    out = tmp_path / "r.db"
    assert harness(*RUN, "--out", str(out)).exit_code == 0
    before = stored(out)
    again = harness(*RUN, "--out", str(out), "--meter", "fov:radius=2")
    assert again.exit_code == 0 and again.stderr.count("already recorded") == 4
    after = stored(out)
    assert [(r["id"], r["recorded_at"], r["runtime_s"]) for r in after] == [
        (r["id"], r["recorded_at"], r["runtime_s"]) for r in before
    ]  # the same runs, not rerun
    for old, new in zip(before, after):
        paths = unpack_paths(new["solution"])
        assert paths is not None
        assert new["fov_iu"] == new["metrics"]["fov_iu"] == seen(paths, goals_of(new), 2)
        assert new["metrics"]["information_units"] == old["metrics"]["information_units"]
        assert new["metrics"]["meter_params"]["ledger"] == {}
    assert harness(*RUN, "--out", str(out), "--meter", "fov:radius=3").exit_code == 0  # other parameters: again
    wider = stored(out)
    for row in wider:
        paths = unpack_paths(row["solution"])
        assert paths is not None
        assert row["fov_iu"] == seen(paths, goals_of(row), 3) and row["metrics"]["meter_params"]["fov"]["radius"] == 3
    assert harness(*RUN, "--out", str(out), "--meter", "fov:radius=3").exit_code == 0
    assert stored(out) == wider
    assert harness(*RUN, "--out", str(out)).exit_code == 0  # asking for nothing keeps what was measured
    assert stored(out) == wider


def test_a_run_without_a_ledger_is_not_measured_again(tmp_path: Path) -> None:
    inst = instance(grid("...."), [(0, 0)], [(0, 3)])
    key = RunKey("pp", "1", {}, Provenance("builtin", "strip", 1), 60.0)
    with ResultStore(tmp_path / "r.db") as store:
        row = store.record(key, True, None, RunResult("error", 0.1, error="died before reporting"), {})
        assert remeasure(store, row, inst, meters(None, [meter_spec("fov", {})])) is row
        (kept,) = store.runs()
        assert json.loads(kept["metrics"]) == {} and "fov_iu" not in kept.keys()  # nothing measured, no column


class Sensing(PrioritizedPlanning):
    """Prioritized planning that asks for the fov meter."""

    name = "pp-sensing"
    meters = ("fov",)


class Wanting(PrioritizedPlanning):
    name = "pp-wanting"
    meters = ("nosuch",)


@pytest.fixture
def asking() -> Iterator[None]:
    plugins.register_plugin(SimpleNamespace(register_solvers=hookimpl(lambda register: [register(Sensing),
                                                                                      register(Wanting)])),
                            "asking")  # fmt: skip
    yield
    plugins.unregister_plugin("asking")


def test_a_solver_gets_the_meters_it_asks_for(asking: None, tmp_path: Path) -> None:
    out = tmp_path / "r.db"
    run = ("run", "--solver", "pp-sensing", *RUN[3:], "--out", str(out))
    assert harness(*run).exit_code == 0
    for row in stored(out):
        paths = unpack_paths(row["solution"])
        assert paths is not None
        assert row["fov_iu"] == seen(paths, goals_of(row), 4)  # with the meter's defaults
    assert harness(*run, "--meter", "fov:radius=1").exit_code == 0  # the user's parameters win
    assert all(row["metrics"]["meter_params"]["fov"]["radius"] == 1 for row in stored(out))


def test_a_solver_asking_for_a_meter_that_is_not_there_is_one_line(asking: None, tmp_path: Path) -> None:
    out = tmp_path / "r.db"
    done = harness("run", "--solver", "pp-wanting", *RUN[3:], "--out", str(out))
    user_error(done, "solver pp-wanting: asks for meter nosuch: unknown meter 'nosuch'", prefix=True)
    assert not out.exists()


@pytest.mark.parametrize(
    ("meter", "line"),
    [
        (("nope",), "--meter nope: unknown meter 'nope' (available: "),
        (("fov:radius=x",), "--meter fov:radius=x: expected an integer of at least 0"),
        (("fov:radius=-1",), "--meter fov:radius=-1: expected an integer of at least 0"),
        (("fov:shape=round",), "--meter fov:shape=round: expected one of square, diamond, disc"),
        (("fov:radius",), "--meter 'fov:radius': expected NAME or NAME:KEY=VALUE,KEY=VALUE"),
        (("fov:colour=red",), "--meter fov:colour=red: meter fov: unknown parameter 'colour' (known: count_at_goal"),
        (("fov", "fov:radius=3"), "--meter: meter fov is given twice; give each meter once"),
    ],
)
def test_meter_mistakes_are_one_line_and_write_nothing(tmp_path: Path, meter: tuple[str, ...], line: str) -> None:
    out = tmp_path / "r.db"
    given = [part for text in meter for part in ("--meter", text)]
    user_error(harness(*RUN, "--out", str(out), *given), line, prefix=True)
    assert not out.exists()


EXPERIMENT = """
dataset = "builtin"
meters = ["fov:radius=2", {name = "messages", pair_once = true}]
[[instances]]
map = "maze-8-8"
agents = [3]
generate = 1
[[solvers]]
solver = "pp"
time_limit = 10
[[solvers]]
solver = "pp"
label = "pp wide"
time_limit = 10
meters = [{name = "fov", radius = 3}, "global"]
"""


def experiment(tmp_path: Path, meters: str | None = None) -> Path:
    """``EXPERIMENT`` in a file, its top-level ``meters`` line replaced by ``meters``."""
    path = tmp_path / "x.toml"
    top = 'meters = ["fov:radius=2", {name = "messages", pair_once = true}]'
    path.write_text(EXPERIMENT if meters is None else EXPERIMENT.replace(top, meters))
    return path


def test_an_experiments_meters_join_each_solvers(tmp_path: Path) -> None:
    narrow, wide = jobs(load(experiment(tmp_path)))
    assert [spec.name for spec in narrow.meters] == ["ledger", "fov", "messages"]
    assert [spec.name for spec in wide.meters] == ["ledger", "fov", "messages", "global"]
    assert narrow.meters[1].params["radius"] == 2 and wide.meters[1].params["radius"] == 3
    assert narrow.meters[2].params == wide.meters[2].params == {"pair_once": True}
    assert narrow.key.digest == wide.key.digest  # meters are no part of a run's key


@pytest.mark.parametrize(
    ("text", "line"),
    [
        ('meters = "fov"', "x.toml: meters: must be a list of meters like"),
        ("meters = [3]", "x.toml: meters[0]: must be a meter name or a table like"),
        ('meters = ["fov", "fov:radius=1"]', "x.toml: meters: meter fov is given twice; give each meter once"),
        ('meters = ["fov:radius"]', "x.toml: meters[0]: 'fov:radius': expected NAME or NAME:KEY=VALUE,KEY=VALUE"),
    ],
)
def test_experiment_meter_mistakes_name_the_field_when_loaded(tmp_path: Path, text: str, line: str) -> None:
    with pytest.raises(HarnessError) as raised:
        load(experiment(tmp_path, text))
    assert str(raised.value).startswith(f"{tmp_path / line}"), raised.value


@pytest.mark.parametrize(
    ("text", "line"),
    [
        ('meters = ["nope"]', "x.toml: meters[0]: unknown meter 'nope' (available: "),
        ('meters = ["fov:radius=x"]', "x.toml: meters[0].radius: x: expected an integer of at least 0"),
        ('meters = [{name = "fov", radius = "x"}]', "x.toml: meters[0].radius: 'x': expected an integer of at least 0"),
        ('meters = [{name = "fov", colour = 1}]', "x.toml: meters[0]: meter fov: unknown parameter 'colour'"),
    ],
)
def test_experiment_meter_mistakes_name_the_field_before_any_run(tmp_path: Path, text: str, line: str) -> None:
    with pytest.raises(HarnessError) as raised:
        jobs(load(experiment(tmp_path, text)))
    assert str(raised.value).startswith(f"{tmp_path / line}"), raised.value


def test_the_learned_comparison_experiment_loads() -> None:
    spec = load(ROOT / "experiments" / "paper-learned.toml")
    assert [request.name for request in spec.meters] == ["fov", "messages"]
    solvers = [entry.solver for entry in spec.solvers]
    assert {"icmapf", "follower-lite", "fov-astar"} <= set(solvers)
    maps = {block.map: block.agents for block in spec.blocks}
    assert maps["den312d"] == (8, 16, 32, 64, 128) and maps["random-32-32-20"][0] == 10
    assert all(block.generate == 20 for block in spec.blocks)


def test_figure_columns_come_with_the_first_run_measured(tmp_path: Path) -> None:
    out = tmp_path / "r.db"
    assert harness(*RUN, "--out", str(out)).exit_code == 0
    columns = {row[1] for row in sqlite3.connect(out).execute("PRAGMA table_info(runs)")}
    assert "fov_iu" not in columns
    assert harness(*RUN, "--out", str(out), "--meter", "fov").exit_code == 0
    columns = {row[1] for row in sqlite3.connect(out).execute("PRAGMA table_info(runs)")}
    assert {"fov_iu", "fov_iu_per_agent", "fov_iu_per_step"} <= columns
