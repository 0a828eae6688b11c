"""What ``harness run`` prints: the summary table of its runs, or one JSON
object per run."""

from __future__ import annotations

import json
import math
import sqlite3
from typing import TYPE_CHECKING, Any, cast

from rich.table import Table

from .declarations import meter_figures, metrics

if TYPE_CHECKING:
    import pandas as pd

#: The summary's columns, in order, by metric label (those no loaded plugin declares are left out).
SUMMARY = ("SR", "MS", "SOC", "IU", "runtime")


def summary_table(frame: pd.DataFrame, title: str) -> Table:
    """One row per (map, agents): SR over all runs; MS, SOC and IU means over
    solved runs only (the paper's definition for MS); runtime over all runs."""
    from .tables import aggregate  # pandas, only when a summary is made: run_json needs none

    known = metrics()
    chosen = tuple(known[label] for label in SUMMARY if label in known)
    stats = aggregate(frame, ["map", "agents"], chosen, None)
    stats = stats.sort_index()
    out = Table(title=title)
    headings = {"SR": "SR %", "runtime": "runtime s"}
    for heading in ("map", "agents", "runs", *(headings.get(m.label, m.label) for m in chosen)):
        out.add_column(heading, justify="left" if heading == "map" else "right", no_wrap=True)
    runs = frame.groupby(["map", "agents"]).size()
    for key, row in stats.iterrows():
        map_name, agents = cast(tuple[str, int], key)
        cells = [_number(row[(m.label, "mean")], 3 if m.label == "runtime" else 1) for m in chosen]
        out.add_row(str(map_name), str(agents), str(runs[(map_name, agents)]), *cells)
    return out


def _number(value: Any, digits: int) -> str:
    """A cell: ``-`` for a missing value (None, NaN, or pandas' NA where no run solved)."""
    try:
        number = float(value)
    except (TypeError, ValueError):  # None, pandas.NA
        return "-"
    return "-" if math.isnan(number) else f"{number:.{digits}f}"


def run_json(run: sqlite3.Row, reused: bool) -> dict[str, Any]:
    """The ``--json`` object for one run: stable names other tools rely on. Every
    declared meter figure is present (None, or {} for a breakdown, where the run
    was not measured)."""
    measured = json.loads(run["metrics"] or "{}")
    figures = {f.name: measured.get(f.name, {} if f.breakdown else None) for f in meter_figures()}
    figures.update({k: v for k, v in measured.items() if k not in figures})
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
        **figures,
        "central": bool(run["central"]),
        "runtime_s": run["runtime_s"],
        "time_limit": run["time_limit"],
        "peak_memory_mb": run["peak_memory_mb"],
        "error": run["error"],
        "violations": json.loads(run["violations"]) if run["violations"] else [],
        "harness_version": run["harness_version"],
        "reused": reused,
    }
