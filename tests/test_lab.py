"""The ``lab`` dataset: the paper's 6x6 robot lab grid and five 5-robot problems, shipped."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

from harness import plugins
from harness.testing.fixtures import harness

LAB = Path(__file__).resolve().parent.parent / "datasets"


def _manifest() -> dict[str, object]:
    return tomllib.loads((LAB / "lab.toml").read_text())


def test_icmapf_solves_all_five_problems(tmp_path: Path, data_dir: Path) -> None:
    out = tmp_path / "lab.db"
    done = harness("run", "--solver", "icmapf", "--dataset", "lab", "--scen", "1:5", "--out", str(out), "--json")
    assert done.exit_code == 0, done.output
    runs = [json.loads(line) for line in done.stdout.splitlines()]
    assert [(r["scen"], r["agents"], r["status"]) for r in runs] == [(k, 5, "solved") for k in range(1, 6)]
    assert not data_dir.exists()  # shipped: nothing downloaded or cached


def test_instances_are_the_problems_the_manifest_lists() -> None:
    dataset = plugins.DATASETS.get("lab")()
    problems = _manifest()["problems"]
    assert isinstance(problems, dict) and sorted(problems) == ["1", "2", "3", "4", "5"]
    assert dataset.maps() == ["lab-6x6"] and dataset.default_map == "lab-6x6"
    grid = dataset.load_map("lab-6x6")
    assert (grid.height, grid.width, int(grid.free.sum())) == (6, 6, 36)
    assert dataset.scenarios("lab-6x6", "random") == [1, 2, 3, 4, 5]
    for number, problem in problems.items():
        instance = dataset.scenario("lab-6x6", "random", int(number), 5)
        assert [list(cell) for cell in instance.starts] == problem["starts"], number
        assert [list(cell) for cell in instance.goals] == problem["goals"], number
        assert instance.provenance.dataset == "lab" and instance.agents == 5


def test_lab_is_listed_with_its_description() -> None:
    done = harness("datasets", "info", "lab")
    assert done.exit_code == 0, done.output
    assert "lab-6x6" in done.stdout and "TurtleBot4" in done.stdout
