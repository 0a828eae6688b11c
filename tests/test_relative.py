"""``harness table --relative-to``: IU (or any chosen metric) of every other
method as the paper's "N×" multiple of the base method's value in the same
row, on a made-up store whose ratios are worked out here by hand."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

import harness_sensing
from harness import plugins
from harness.model import Provenance
from harness.results.store import ResultStore, RunKey
from harness.runner import RunResult
from harness.testing.fixtures import harness, user_error


@pytest.fixture(autouse=True)
def sensing() -> Iterator[None]:
    """The sensing meters (the FOV figure's label), registered here when no installed entry point has."""
    mine = "fov" not in plugins.METERS.all()
    if mine:
        plugins.register_plugin(harness_sensing, "sensing-under-test")
    yield
    if mine:
        plugins.unregister_plugin("sensing-under-test")


R32, DEN = "random-32-32-20", "den312d"
# (solver, params, map, agents, scen, IU, FOV IU)
RUNS = [
    ("cbs", {}, R32, 10, 1, None, None),
    ("icmapf", {}, R32, 10, 1, 8, 40),
    ("icmapf", {}, R32, 10, 2, 12, 60),  # IU 10, FOV 50
    ("scrimp", {}, R32, 10, 1, 100, 500),
    ("scrimp", {}, R32, 10, 2, 146, 700),  # IU 123 = 12.3 x 10, FOV 600 = 12 x 50
    ("icmapf", {}, R32, 20, 1, 0, 0),  # a base of 0: no multiple
    ("scrimp", {}, R32, 20, 1, 50, 90),
    ("scrimp", {}, DEN, 8, 1, 317, 400),  # no base in this row
]


def make_store(path: Path, runs: list[tuple[Any, ...]]) -> Path:
    with ResultStore(path) as store:
        for solver, params, map_name, agents, scen, iu, fov in runs:
            key = RunKey(solver, "1", params, Provenance("movingai", map_name, agents, "random", scen), 60.0)
            result = RunResult("solved", 1.0, makespan=50, sum_of_costs=200)
            store.record(key, solver == "cbs", None, result, {"information_units": iu, "fov_iu": fov})
    return path


@pytest.fixture
def results(tmp_path: Path) -> Path:
    return make_store(tmp_path / "r.db", RUNS)


def table(results: Path, *args: str) -> list[str]:
    done = harness("table", str(results), "--format", "md", *args)
    assert done.exit_code == 0, done.output
    return done.stdout.splitlines()


def test_iu_as_multiples_of_the_base_in_each_row(results: Path) -> None:
    lines = table(results, "--metrics", "IU", "--relative-to", "icmapf")
    assert lines[0] == "| map | agents | cbs IU↓ | icmapf IU↓ | scrimp IU↓ |"
    assert lines[2:] == [
        "| den312d | 8 | - | - | - |",  # no base: no multiple
        "| random-32-32-20 | 10 | - | **10.0** | 12.3× |",  # the base shows its own IU, as in the paper
        "| random-32-32-20 | 20 | - | **0.0** | - |",  # a base of 0: no multiple
    ]
    assert table(results, "--metrics", "IU", "--relative-to", "IC-MAPF") == lines  # the paper's name for it
    other_way = table(results, "--metrics", "IU", "--relative-to", "scrimp")
    assert other_way[3] == "| random-32-32-20 | 10 | - | **0.0813×** | 123.0 |"  # 10 / 123
    assert table(results, "--metrics", "IU")[3] == "| random-32-32-20 | 10 | - | **10.0** | 123.0 |"


def test_any_chosen_metric_can_be_relative(results: Path) -> None:
    lines = table(results, "--metrics", "SR,IU,FOV", "--relative-to", "icmapf", "--relative-metrics", "IU,fov_iu")
    assert lines[0].endswith("| scrimp SR↑ | scrimp IU↓ | scrimp FOV↓ |")
    assert (
        lines[3]
        == "| random-32-32-20 | 10 | **100** | - | - | **100** | **10.0** | **50.0** | **100** | 12.3× | 12.0× |"
    )
    only_fov = table(results, "--metrics", "IU,FOV", "--relative-to", "icmapf", "--relative-metrics", "FOV")
    assert only_fov[3] == "| random-32-32-20 | 10 | - | - | **10.0** | **50.0** | 123.0 | 12.0× |"


def test_relative_spread_json_and_latex(results: Path) -> None:
    lines = table(results, "--metrics", "IU", "--relative-to", "icmapf", "--spread", "std")
    # scrimp's IU: 100 and 146, sample standard deviation 32.53, in units of the base's 10
    assert lines[3] == "| random-32-32-20 | 10 | - | **10.0 ± 2.8** | 12.3× ± 3.25× |"
    data = json.loads(harness("table", str(results), "--metrics", "IU", "--relative-to", "icmapf",
                              "--format", "json").stdout)  # fmt: skip
    assert (data["relative_to"], data["relative"]) == ("icmapf", ["IU"])
    ten = next(row for row in data["rows"] if row["agents"] == "10")["methods"]
    assert ten["scrimp"]["IU"]["relative"] == pytest.approx(12.3) and ten["scrimp"]["IU"]["mean"] == 123.0
    assert "relative" not in ten["icmapf"]["IU"]  # the base
    latex = harness("table", str(results), "--metrics", "IU", "--relative-to", "icmapf", "--format", "latex").stdout
    assert r"random-32-32-20 & 10 & - & \textbf{10.0} & 12.3$\times$ \\" in latex


def test_beside_the_paper_the_papers_multiples(results: Path) -> None:
    lines = table(results, "--metrics", "IU", "--relative-to", "icmapf", "--compare", "paper")
    head = lines[0].split(" | ")
    at = {name: i for i, name in enumerate(head)}
    ten = lines[3].split(" | ")
    # Table 1 (appendix), random-32-32-20 at 10 agents: IC-MAPF 3.6, SCRIMP 262.2 IU: 72.8x
    assert ten[at["icmapf IU paper"]] == "3.6" and ten[at["icmapf IU Δ"]] == "+6.4"
    assert ten[at["scrimp IU↓"]] == "12.3×" and ten[at["scrimp IU paper"]] == "72.8×"
    assert ten[at["scrimp IU Δ"]] == "-60.5×"  # 12.3 - 72.83


def test_relative_mistakes_are_one_line(results: Path, tmp_path: Path) -> None:
    base = ("table", str(results), "--metrics", "IU")
    user_error(
        harness(*base, "--relative-to", "nope"), "--relative-to nope: not a method in the table (cbs, icmapf, scrimp)"
    )
    user_error(harness(*base, "--relative-to", "icmapf", "--relative-metrics", "SOC"),
               "--relative-metrics SOC: not a metric of the table (IU)")  # fmt: skip
    user_error(harness(*base, "--relative-metrics", "IU"),
               "--relative-metrics needs --relative-to, the method the metrics are multiples of")  # fmt: skip
    two = make_store(tmp_path / "two.db", [
        ("icmapf", {"tiers": "all"}, R32, 10, 1, 10, 50), ("icmapf", {"tiers": "static"}, R32, 10, 1, 20, 50),
    ])  # fmt: skip
    user_error(harness("table", str(two), "--metrics", "IU", "--relative-to", "icmapf"),
               "--relative-to icmapf: icmapf has several configurations here; name one of icmapf[tiers=all], "
               "icmapf[tiers=static]")  # fmt: skip
    named = harness("table", str(two), "--metrics", "IU", "--relative-to", "icmapf[tiers=all]", "--format", "md")
    assert named.stdout.splitlines()[2] == "| random-32-32-20 | 10 | **10.0** | 2.00× |"
