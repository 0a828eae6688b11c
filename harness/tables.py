"""From stored runs to the paper's table: rows by map and agent count (or
agent ranges), one column group per method, each metric with its spread.

Definitions (the paper's): SR is the share of runs solved; MS, SOC and IU are
means over solved runs only; runtime is the mean over all runs. Spread is the
sample standard deviation, or the half-width of a normal-approximation 95 %
confidence interval (1.96 s / sqrt(n)), of the same values.
"""

from __future__ import annotations

import csv
import json
import math
import sqlite3
from dataclasses import dataclass, field
from importlib import resources
from statistics import mean, stdev
from typing import Any, Iterable

from .errors import HarnessError

METRICS = ("SR", "MS", "SOC", "IU", "runtime")
HIGHER_IS_BETTER = {"SR"}
COLUMN = {"MS": "makespan", "SOC": "sum_of_costs", "IU": "information_units", "runtime": "runtime_s"}
PAPER_METHODS = {"cbs": "CBS", "icmapf": "IC-MAPF", "scrimp": "SCRIMP", "dcc": "DCC", "eph": "EPH"}


@dataclass
class Value:
    mean: float | None
    spread: float | None = None
    n: int = 0


@dataclass
class Table:
    by: tuple[str, ...]
    metrics: tuple[str, ...]
    methods: list[str]
    rows: list[tuple[str, ...]] = field(default_factory=list)  # row labels, one per ``by`` field
    cells: dict[tuple[tuple[str, ...], str], dict[str, Value]] = field(default_factory=dict)
    paper: dict[tuple[tuple[str, ...], str], dict[str, float | None]] = field(default_factory=dict)
    relative_to: str | None = None
    spread: str | None = None

    def best(self, row: tuple[str, ...], metric: str) -> set[str]:
        """Methods with the best value of ``metric`` in ``row`` (ties all count)."""
        values = {m: self.cells[(row, m)][metric].mean for m in self.methods if (row, m) in self.cells}
        present = {m: v for m, v in values.items() if v is not None}
        if not present:
            return set()
        target = max(present.values()) if metric in HIGHER_IS_BETTER else min(present.values())
        return {m for m, v in present.items() if math.isclose(v, target)}


def parse_groups(text: str | None) -> list[tuple[int, int]]:
    """``10-30,40-60,100`` -> inclusive agent ranges."""
    if not text:
        return []
    groups = []
    for part in text.split(","):
        low, _, high = part.strip().partition("-")
        try:
            first, last = int(low), int(high or low)
        except ValueError:
            raise HarnessError(f"--group {text!r}: expected ranges like 10-30,40-60,100") from None
        if last < first:
            raise HarnessError(f"--group {text!r}: {part.strip()} runs backwards")
        for other in groups:
            if first <= other[1] and other[0] <= last:
                raise HarnessError(f"--group {text!r}: {part.strip()} overlaps {other[0]}-{other[1]}")
        groups.append((first, last))
    return groups


def method_names(runs: list[sqlite3.Row]) -> dict[int, str]:
    """Each run's method (keyed by ``id(run)``): the solver's name, plus the
    parameters that differ between its stored configurations when it has several."""
    configs: dict[str, list[dict[str, Any]]] = {}
    for run in runs:
        params = json.loads(run["params"])
        if params not in configs.setdefault(run["solver"], []):
            configs[run["solver"]].append(params)
    names = {}
    for solver, options in configs.items():
        varying = sorted({k for p in options for k in p if len({json.dumps(q.get(k)) for q in options}) > 1})
        for params in options:
            suffix = ",".join(f"{k}={params.get(k)}" for k in varying)
            names[(solver, json.dumps(params, sort_keys=True))] = f"{solver}[{suffix}]" if suffix else solver
    return {id(r): names[(r["solver"], json.dumps(json.loads(r["params"]), sort_keys=True))] for r in runs}


def build(runs: Iterable[sqlite3.Row], by: tuple[str, ...] = ("map", "agents"), groups: str | None = None,
          solvers: list[str] | None = None, metrics: tuple[str, ...] = ("SR", "MS", "IU"),
          relative_to: str | None = None, spread: str | None = None, compare_paper: bool = False) -> Table:  # fmt: skip
    runs = list(runs)
    if not runs:
        raise HarnessError("the results file holds no runs yet")
    for field_name in by:
        if field_name not in ("map", "agents"):
            raise HarnessError(f"--by {','.join(by)}: each field must be 'map' or 'agents'")
    for metric in metrics:
        if metric not in METRICS:
            raise HarnessError(f"--metrics: unknown metric {metric!r} (known: {', '.join(METRICS)})")
    if spread not in (None, "std", "ci"):
        raise HarnessError(f"--spread {spread!r}: expected 'std' or 'ci'")
    ranges = parse_groups(groups)
    name_of = method_names(runs)
    methods = sorted(set(name_of.values()), key=lambda m: (m.split("[")[0] not in PAPER_METHODS, m))
    if solvers:
        unknown = [s for s in solvers if s not in methods]
        if unknown:
            raise HarnessError(f"--solvers: {', '.join(unknown)} not in the results (there: {', '.join(methods)})")
        methods = solvers
    if relative_to is not None and relative_to not in methods:
        raise HarnessError(f"--relative-to {relative_to}: not a method in the table ({', '.join(methods)})")

    def row_of(run: sqlite3.Row) -> tuple[str, ...]:
        return tuple(run["map"] if f == "map" else _agents_label(run["agents"], ranges) for f in by)

    grouped: dict[tuple[tuple[str, ...], str], list[sqlite3.Row]] = {}
    for run in runs:
        if name_of[id(run)] in methods:
            grouped.setdefault((row_of(run), name_of[id(run)]), []).append(run)
    table = Table(by, metrics, methods, relative_to=relative_to, spread=spread)
    table.rows = sorted({row for row, _ in grouped}, key=lambda row: tuple(_sort_key(v) for v in row))
    for key, members in grouped.items():
        table.cells[key] = {metric: _value(members, metric, spread) for metric in metrics}
    if compare_paper:
        _attach_paper(table, runs, row_of)
    return table


def _agents_label(agents: int, ranges: list[tuple[int, int]]) -> str:
    for first, last in ranges:
        if first <= agents <= last:
            return str(first) if first == last else f"{first}-{last}"
    return str(agents)


def _sort_key(label: str) -> tuple[int, Any]:
    head = label.split("-")[0]
    return (0, int(head)) if head.isdigit() else (1, label)


def metric_values(members: list[sqlite3.Row], metric: str) -> list[float]:
    """The values a metric averages: SR as 0/100 and runtime over all runs, the
    others over solved runs only."""
    if metric == "SR":
        return [100.0 if r["status"] == "solved" else 0.0 for r in members]
    if metric == "runtime":
        return [r["runtime_s"] for r in members]
    return [r[COLUMN[metric]] for r in members if r["status"] == "solved" and r[COLUMN[metric]] is not None]


def _value(members: list[sqlite3.Row], metric: str, spread: str | None) -> Value:
    values = metric_values(members, metric)
    if not values:
        return Value(None, None, 0)
    deviation = stdev(values) if len(values) > 1 else 0.0
    width = None if spread is None else deviation if spread == "std" else 1.96 * deviation / math.sqrt(len(values))
    return Value(mean(values), width, len(values))


def paper_reference() -> list[dict[str, Any]]:
    """Table 1 of the IC-MAPF paper per agent count (appendix version), shipped with the harness."""
    text = resources.files("harness").joinpath("reference/paper_table1.csv").read_text()
    return [{**row, "agents": int(row["agents"])} for row in csv.DictReader(text.splitlines())]


def _attach_paper(table: Table, runs: list[sqlite3.Row], row_of: Any) -> None:
    """Published values per row and method (averaged over the agent counts a row
    pools, as the paper's grouped table does); paper-only methods become columns."""
    present = {(r["map"], r["agents"]) for r in runs}
    collected: dict[tuple[tuple[str, ...], str], dict[str, list[float]]] = {}
    for entry in paper_reference():
        if (entry["map"], entry["agents"]) not in present:
            continue
        fake = {"map": entry["map"], "agents": entry["agents"]}
        row = row_of(fake)
        label = PAPER_METHODS[entry["method"]]
        for method in [m for m in table.methods if m.split("[")[0] == entry["method"]] or [label]:
            slot = collected.setdefault((row, method), {"SR": [], "MS": [], "IU": []})
            for metric in ("SR", "MS", "IU"):
                if entry[metric.lower()]:
                    slot[metric].append(float(entry[metric.lower()]))
            if method == label and label not in table.methods:
                table.methods.append(label)
    for key, values in collected.items():
        table.paper[key] = {metric: (mean(v) if v else None) for metric, v in values.items()}
