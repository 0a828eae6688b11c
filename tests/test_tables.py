"""``harness table`` on hand-made results whose means, spreads and bests are
known by hand, in every output format, and beside the paper's numbers."""

from __future__ import annotations

import csv
import io
import json
import math
import re
from pathlib import Path

import pandas as pd
import pytest

from harness import read_results
from harness.model import Provenance
from harness.results.render import to_latex
from harness.results.store import ResultStore, RunKey
from harness.results.tables import build, paper_reference
from harness.runner import RunResult
from harness.testing.fixtures import harness, user_error

# (solver, params, map, agents, scen, status, makespan, IU, runtime)
RUNS = [
    ("cbs", {}, "random-32-32-20", 10, 1, "solved", 40, None, 1.0),
    ("cbs", {}, "random-32-32-20", 10, 2, "solved", 50, None, 3.0),
    ("cbs", {}, "random-32-32-20", 20, 1, "timeout", None, None, 120.0),
    ("cbs", {}, "random-32-32-20", 20, 2, "solved", 60, None, 10.0),
    ("icmapf", {}, "random-32-32-20", 10, 1, "solved", 44, 2, 0.5),
    ("icmapf", {}, "random-32-32-20", 10, 2, "solved", 52, 6, 0.7),
    ("icmapf", {}, "random-32-32-20", 20, 1, "solved", 58, 10, 0.9),
    ("icmapf", {}, "random-32-32-20", 20, 2, "solved", 62, 30, 1.1),
]


@pytest.fixture
def results(tmp_path: Path) -> Path:
    path = tmp_path / "r.db"
    with ResultStore(path) as store:
        for solver, params, map_name, agents, scen, status, makespan, iu, runtime in RUNS:
            key = RunKey(solver, "1", params, Provenance("movingai", map_name, agents, "random", scen), 120.0)
            result = RunResult(status, runtime, makespan=makespan, sum_of_costs=makespan and makespan * 3)
            store.record(key, solver == "cbs", None, result, {"information_units": iu})
    return path


def runs(path: Path) -> pd.DataFrame:
    return read_results(path)


def test_means_follow_the_papers_definitions(results: Path) -> None:
    table = build(runs(results), metrics=("SR", "MS", "SOC", "IU", "runtime"))
    row20 = ("random-32-32-20", "20")
    cbs = {label: table.value(row20, "cbs", label) for label in table.labels}
    assert cbs["SR"].mean == 50.0  # one of two solved
    assert cbs["MS"].mean == 60.0 and cbs["MS"].n == 1  # over solved runs only
    assert cbs["SOC"].mean == 180.0
    assert cbs["runtime"].mean == 65.0  # over all runs
    assert cbs["IU"].mean is None
    assert table.value(row20, "icmapf", "IU").mean == 20.0
    assert table.best(row20, "SR") == {"icmapf"} and table.best(row20, "MS") == {"cbs", "icmapf"}  # a tie: both
    assert table.best(("random-32-32-20", "10"), "MS") == {"cbs"}


def test_groups_spread_and_relative_iu(results: Path) -> None:
    table = build(runs(results), groups="10-20", metrics=("MS", "IU"), spread="std", relative_to="icmapf")
    row = ("random-32-32-20", "10-20")
    assert table.rows == [row]
    ms = table.value(row, "icmapf", "MS")
    values = [44, 52, 58, 62]
    mean = sum(values) / 4
    assert ms.mean == mean and math.isclose(ms.spread, math.sqrt(sum((v - mean) ** 2 for v in values) / 3))
    ci = build(runs(results), groups="10-20", metrics=("MS",), spread="ci").value(row, "icmapf", "MS")
    assert math.isclose(ci.spread, 1.96 * ms.spread / 2)
    md = harness("table", str(results), "--group", "10-20", "--metrics", "IU", "--relative-to", "cbs", "--format", "md")
    assert md.stdout.splitlines()[2] == "| random-32-32-20 | 10-20 | - | - |"  # no reference IU: no ratio
    table_md = harness("table", str(results), "--by", "map", "--metrics", "SR,IU", "--format", "md",
                       "--relative-to", "icmapf", "--solvers", "icmapf,cbs").stdout  # fmt: skip
    assert "| random-32-32-20 | **100** | **12.0** | 75 | - |" in table_md


def test_markdown_csv_json_and_latex_carry_the_same_numbers(results: Path) -> None:
    common = ["table", str(results), "--metrics", "SR,MS"]
    md = harness(*common, "--format", "md").stdout.splitlines()
    assert md[0] == "| map | agents | cbs SR↑ | cbs MS↓ | icmapf SR↑ | icmapf MS↓ |"
    assert md[3] == "| random-32-32-20 | 20 | 50 | **60.0** | **100** | **60.0** |"
    rows = list(csv.reader(io.StringIO(harness(*common, "--format", "csv").stdout)))
    assert rows[0] == ["map", "agents", "cbs SR", "cbs MS", "icmapf SR", "icmapf MS"]
    assert rows[2] == ["random-32-32-20", "20", "50", "60.0", "100", "60.0"]
    data = json.loads(harness(*common, "--format", "json").stdout)
    entry = data["rows"][1]
    assert (entry["map"], entry["agents"]) == ("random-32-32-20", "20")
    assert entry["methods"]["cbs"]["SR"] == {"mean": 50.0, "spread": None, "n": 2, "best": False}
    assert entry["methods"]["icmapf"]["MS"]["best"] is True
    latex = harness(*common, "--format", "latex").stdout
    check_booktabs(latex, columns=6)
    assert r"random-32-32-20 & 20 & 50 & \textbf{60.0} & \textbf{100} & \textbf{60.0} \\" in latex


def check_booktabs(latex: str, columns: int) -> None:
    """What compiling would catch, without a TeX engine: balanced environments,
    booktabs rules in order, every row as wide as the column spec."""
    assert latex.count(r"\begin{table}") == latex.count(r"\end{table}") == 1
    assert latex.count(r"\begin{tabular}") == latex.count(r"\end{tabular}") == 1
    spec = re.search(r"\\begin\{tabular\}\{([lrc]+)\}", latex)
    assert spec and len(spec.group(1)) == columns
    order = [latex.index(r) for r in (r"\toprule", r"\midrule", r"\bottomrule")]
    assert order == sorted(order)
    body = latex[latex.index(r"\toprule") : latex.index(r"\bottomrule")]
    for line in body.splitlines():
        if line.endswith(r"\\"):
            cells = line[:-2].split(" & ")
            width = sum(int(m) for m in re.findall(r"\\multicolumn\{(\d+)\}", line)) + sum(
                "\\multicolumn" not in c for c in cells)  # fmt: skip
            assert width == columns, line
    assert latex.count("{") == latex.count("}")
    assert not re.search(r"(?<!\\)[_%&#](?![^&]*\\\\$)", latex.replace(" & ", " ").replace(r"\\", ""))


def test_latex_escapes_what_tex_would_choke_on(results: Path) -> None:
    table = build(runs(results), metrics=("SR",))
    table.methods = ["cbs"]
    text = to_latex(table, caption="50% of runs_in #1 & more")
    assert r"50\% of runs\_in \#1 \& more" in text
    check_booktabs(text, columns=3)


def test_compare_paper_puts_published_numbers_beside_ours(results: Path) -> None:
    reference = {(r["map"], r["agents"], r["method"]): r for r in paper_reference()}
    assert len(reference) == 160  # 32 rows x 5 methods
    assert reference[("random-32-32-20", 50, "cbs")]["sr"] == "65"
    assert reference[("warehouse-10-20-10-2-1", 64, "icmapf")]["iu"] == "23.6"
    table = build(runs(results), metrics=("SR", "MS", "IU"), compare_paper=True)
    assert table.paper[(("random-32-32-20", "10"), "cbs")] == {"SR": 100.0, "MS": 46.8, "IU": None}
    assert table.paper[(("random-32-32-20", "20"), "icmapf")]["IU"] == 18.8
    assert {"SCRIMP", "DCC", "EPH"} <= set(table.methods)  # published only: their own columns
    grouped = build(runs(results), groups="10-20", metrics=("MS",), compare_paper=True)
    assert math.isclose(grouped.paper[(("random-32-32-20", "10-20"), "icmapf")]["MS"], (50.5 + 56.0) / 2)
    md = harness("table", str(results), "--compare", "paper", "--metrics", "SR", "--solvers", "cbs", "--format", "md")
    assert md.stdout.splitlines()[3].startswith(
        "| random-32-32-20 | 20 | **50** | 100 | -50 | - | 100 | - |"
    )  # SCRIMP: published only


def test_bad_choices_are_one_line(results: Path, tmp_path: Path) -> None:
    user_error(harness("table", str(tmp_path / "none.db")), f"{tmp_path / 'none.db'}: no such results file")
    user_error(harness("table", str(results), "--metrics", "SR,speed"),
               "--metrics: unknown metric 'speed' (known: SR, MS, SOC, runtime, IU, IU/agent, IU max, exposed max, "
               "disclosures, FOV, FOV/agent, FOV/step, messages, messages/agent, global, global/agent, "
               "and solver statistics: harness plugins NAME)")  # fmt: skip
    user_error(
        harness("table", str(results), "--solvers", "lacam"), "--solvers: lacam not in the results (there: cbs, icmapf)"
    )
    user_error(harness("table", str(results), "--group", "10-30,20-40"), "--group '10-30,20-40': 20-40 overlaps 10-30")
    user_error(harness("table", str(results), "--by", "scen"), "--by scen: each field must be 'map' or 'agents'")
