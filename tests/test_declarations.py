"""What a plugin declares reaches every results view, with no core change: a
made-up solver's statistics and a made-up meter's figures appear in the store,
the frame, ``harness table`` and ``harness plot``, with values recomputed here
from the stored solutions."""

from __future__ import annotations

import csv
import io
import sqlite3
from collections.abc import Iterator
from pathlib import Path

import made_up
import pytest

from harness import plugins, read_results
from harness.testing import meter_checks, solver_checks
from harness.testing.fixtures import harness, run_into, user_error


@pytest.fixture
def made_up_plugins() -> Iterator[None]:
    plugins.register_plugin(made_up, "made-up")
    yield
    plugins.unregister_plugin("made-up")


@pytest.fixture
def results(made_up_plugins: None, tmp_path: Path) -> Path:
    out = tmp_path / "r.db"
    run_into(out, ("made-up", "pp"), "--dataset", "builtin", "--map", "maze-8-8", "--agents", "2,4", "--instances", "2")
    return out


def moves(path: list[tuple[int, int]]) -> int:
    return sum(a != b for a, b in zip(path, path[1:]))


def test_the_made_up_plugins_pass_their_kits(made_up_plugins: None) -> None:
    for check in [*solver_checks(made_up.InOrder), *meter_checks(made_up.Hops)]:
        check()


def test_declared_figures_get_store_columns(results: Path) -> None:
    db = sqlite3.connect(results)
    columns = {row[1] for row in db.execute("PRAGMA table_info(runs)")}
    assert {"hops", "hop_kinds", "information_units"} <= columns  # every column a meter declared
    frame = read_results(results, paths=True)
    stored = dict(db.execute("SELECT id, hops FROM runs"))
    assert stored == {row.id: sum(moves(p) for p in row.paths) for row in frame.itertuples()}


def test_the_frame_has_a_column_per_figure_kind_and_statistic(results: Path) -> None:
    frame = read_results(results, paths=True)
    assert len(frame) == 8 and set(frame["status"]) == {"solved"}
    for _, row in frame.iterrows():
        steps = sum(len(p) - 1 for p in row["paths"])
        assert row["hops"] == row["hop.move"] == sum(moves(p) for p in row["paths"])
        assert row["hop.move"] + row["hop.wait"] == steps
    ours = frame[frame["solver"] == "made-up"]
    assert list(ours["stat.probes"]) == list(ours["agents"])
    directions = ours[[f"stat.moves_by_direction.{d}" for d in ("up", "down", "left", "right")]].sum(axis=1)
    assert list(directions) == list(ours["hops"])
    assert frame.loc[frame["solver"] == "pp", "stat.probes"].isna().all()  # pp declares no such statistic


def test_tables_show_declared_figures_and_statistics(results: Path) -> None:
    text = harness("table", str(results), "--metrics", "SR,hops,probes", "--format", "csv").stdout
    rows = list(csv.reader(io.StringIO(text)))
    assert rows[0] == ["map", "agents", "made-up SR", "made-up hops", "made-up probes", "pp SR", "pp hops", "pp probes"]
    frame = read_results(results)
    for row in rows[1:]:
        agents = int(row[1])
        mine = frame[(frame["solver"] == "made-up") & (frame["agents"] == agents)]
        assert float(row[3]) == pytest.approx(mine["hops"].mean(), abs=0.05)
        assert float(row[4]) == agents
        assert row[7] == "-"
    user_error(harness("table", str(results), "--metrics", "hopz"), "--metrics: unknown metric 'hopz'", prefix=True)


def test_plots_draw_declared_figures_and_breakdowns(results: Path, tmp_path: Path) -> None:
    out = tmp_path / "figures"
    harness("plot", str(results), "--out", str(out), "--metrics", "SR,hops")
    svg = (out / "results.svg").read_text()
    assert "maze-8-8: hops" in svg and "timesteps agents spend moving" in svg
    breakdown = (out / "made-up-moves.svg").read_text()
    for direction in ("up", "down", "left", "right"):
        assert f">{direction}<" in breakdown
    assert ">agents planned<" in breakdown  # a plain statistic declared for the figure: its markers' legend
    assert not (out / "strategy-usage.svg").exists()  # no IC-MAPF run, no tier figure
