"""Summaries of stored runs: the table ``harness run`` prints."""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass
from statistics import mean
from typing import Any, Iterable

from rich.table import Table



@dataclass
class Row:
    map: str
    agents: int
    runs: int
    success_rate: float
    makespan: float | None
    sum_of_costs: float | None
    information_units: float | None
    runtime_s: float


def summarise(runs: Iterable[sqlite3.Row]) -> list[Row]:
    """One row per (map, agents). SR over all runs; MS, SOC and IU are means over
    solved runs only (the paper's definition for MS); runtime over all runs."""
    groups: dict[tuple[str, int], list[sqlite3.Row]] = {}
    for run in runs:
        groups.setdefault((run["map"], run["agents"]), []).append(run)
    rows = []
    for (map_name, agents), members in sorted(groups.items()):
        solved = [r for r in members if r["status"] == "solved"]

        def avg(column: str) -> float | None:
            values = [r[column] for r in solved if r[column] is not None]
            return mean(values) if values else None

        rows.append(
            Row(map_name, agents, len(members), 100.0 * len(solved) / len(members), avg("makespan"),
                avg("sum_of_costs"), avg("information_units"), mean(r["runtime_s"] for r in members))  # fmt: skip
        )
    return rows


def _fmt(value: float | None, digits: int = 1) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def table(rows: list[Row], title: str) -> Table:
    out = Table(title=title)
    for heading in ("map", "agents", "runs", "SR %", "MS", "SOC", "IU", "runtime s"):
        out.add_column(heading, justify="left" if heading == "map" else "right", no_wrap=True)
    for row in rows:
        out.add_row(row.map, str(row.agents), str(row.runs), _fmt(row.success_rate), _fmt(row.makespan),
                    _fmt(row.sum_of_costs), _fmt(row.information_units), _fmt(row.runtime_s, 3))  # fmt: skip
    return out


def run_json(run: sqlite3.Row, reused: bool) -> dict[str, Any]:
    """The ``--json`` object for one run: stable names other tools rely on."""
    return {
        "id": run["id"],
        "solver": run["solver"],
        "solver_version": run["solver_version"],
        "params": json.loads(run["params"]),
        "dataset": run["dataset"],
        "map": run["map"],
        "scen_type": run["scen_type"],
        "scen": run["scen"],
        "seed": run["seed"],
        "agents": run["agents"],
        "solver_seed": run["solver_seed"],
        "status": run["status"],
        "makespan": run["makespan"],
        "sum_of_costs": run["sum_of_costs"],
        "information_units": run["information_units"],
        "iu_by_kind": json.loads(run["iu_by_kind"] or "{}"),
        "iu_per_agent_mean": run["iu_per_agent_mean"],
        "iu_per_agent_max": run["iu_per_agent_max"],
        "iu_exposed_max": run["iu_exposed_max"],
        "central": bool(run["central"]),
        "runtime_s": run["runtime_s"],
        "time_limit": run["time_limit"],
        "peak_memory_mb": run["peak_memory_mb"],
        "error": run["error"],
        "violations": json.loads(run["violations"]) if run["violations"] else [],
        "harness_version": run["harness_version"],
        "reused": reused,
    }
