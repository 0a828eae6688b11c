"""Stored runs as a pandas DataFrame: the one path every table, figure and
summary aggregates through, and what notebooks read (``harness.read_results``).

One row per run. Columns:

- the run's key and outcome: ``id``, ``solver``, ``solver_version``,
  ``method`` (the solver's name, plus the parameters that differ between its
  stored configurations: ``icmapf[tiers=static]``), ``dataset``, ``map``,
  ``scen_type``, ``scen``, ``seed``, ``agents``, ``solver_seed``,
  ``time_limit``, ``memory_limit_mb``, ``central``, ``status``, ``solved``,
  ``makespan``, ``sum_of_costs``, ``runtime_s``, ``peak_memory_mb``,
  ``error``, ``violations`` (a list), ``harness_version``, ``recorded_at``,
  ``host``;
- every meter figure under its own name (``information_units``), a breakdown
  as one column per key under its prefix (``iu.static-cells``: one column per
  IU kind, 0 where a measured run had none of that kind);
- ``param.NAME`` for every solver parameter and ``stat.NAME`` for every solver
  statistic (``stat.NAME.KEY`` for a breakdown).

``paths=True`` adds ``paths``, each run's decoded solution (None if unsolved).

A row whose stored values cannot be decoded is left out, with one line on
stderr naming its id (``store.readable``).
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import pandas as pd

from .declarations import meter_figures
from .rows import readable

KEY_COLUMNS = (
    *("id", "solver", "solver_version", "dataset", "map", "scen_type", "scen", "seed", "agents", "solver_seed"),
    *("time_limit", "memory_limit_mb", "central", "status", "makespan", "sum_of_costs", "runtime_s"),
    *("peak_memory_mb", "error", "harness_version", "recorded_at", "host", "run_key"),
)
NULLABLE_INTEGERS = ("scen", "seed", "memory_limit_mb", "makespan", "sum_of_costs")


def read_results(path: str | Path, paths: bool = False) -> pd.DataFrame:
    """Every run of the results file at ``path``, one row each (see the module docstring)."""
    from .stored import open_results

    with open_results(str(path)) as store:
        return frame(store.runs(), paths=paths, source=str(path))


def frame(rows: Iterable[sqlite3.Row], paths: bool = False, source: str = "results") -> pd.DataFrame:
    """Stored rows as the results frame (``source`` names them in the line about a corrupt one)."""
    prefixes = {figure.name: figure.column_prefix for figure in meter_figures() if figure.breakdown}
    columns = ("params", "stats", "metrics", "violations", *(("solution",) if paths else ()))
    records = [_flatten(row, values, prefixes) for row, values in readable(rows, columns, source)]
    table = pd.DataFrame.from_records(records) if records else pd.DataFrame(columns=[*KEY_COLUMNS, "solved"])
    _zero_absent_breakdowns(table, records, list(prefixes.values()))
    for column in NULLABLE_INTEGERS:
        if column in table:
            table[column] = table[column].astype("Int64")
    if len(table):
        table.insert(2, "method", method_names(table))
        return table.drop(columns="_params")
    table["method"] = pd.Series(dtype=object)
    return table


def _flatten(row: sqlite3.Row, values: dict[str, Any], prefixes: dict[str, str]) -> dict[str, Any]:
    record: dict[str, Any] = {name: row[name] for name in KEY_COLUMNS}
    record["central"] = bool(record["central"])
    record["solved"] = record["status"] == "solved"
    record["violations"] = values["violations"]
    for name, value in values["metrics"].items():
        record.update(_spread_out(prefixes.get(name, name), value))
    params = values["params"]
    record["_params"] = json.dumps(params, sort_keys=True)
    for name, value in params.items():
        record[f"param.{name}"] = value
    for name, value in values["stats"].items():
        record.update(_spread_out(f"stat.{name}", value))
    if "solution" in values:
        record["paths"] = values["solution"]
    return record


def _spread_out(name: str, value: Any) -> dict[str, Any]:
    if isinstance(value, dict):
        return {f"{name}.{key}": inner for key, inner in value.items()}
    return {name: value}


def _zero_absent_breakdowns(table: pd.DataFrame, records: list[dict[str, Any]], prefixes: list[str]) -> None:
    """A measured run without a key of a breakdown had none of it: 0, not NaN."""
    for prefix in prefixes:
        columns = [c for c in table.columns if c.startswith(prefix + ".")]
        if not columns:
            continue
        measured = pd.Series([any(k.startswith(prefix + ".") for k in r) for r in records], index=table.index)
        for column in columns:
            table.loc[measured & table[column].isna(), column] = 0


def method_names(table: pd.DataFrame) -> pd.Series:
    """Each run's method: its solver's name, plus ``[k=v,...]`` for the parameters
    that differ between that solver's stored configurations."""
    names = pd.Series(table["solver"], index=table.index, dtype=object)
    for solver, runs in table.groupby("solver", sort=False):
        configs = [json.loads(text) for text in dict.fromkeys(runs["_params"])]
        if len(configs) < 2:
            continue
        keys = sorted({k for c in configs for k in c})
        varying = [k for k in keys if len({json.dumps(c.get(k)) for c in configs}) > 1]
        for text, members in runs.groupby("_params", sort=False):
            params = json.loads(str(text))
            suffix = ",".join(f"{k}={params.get(k)}" for k in varying)
            names.loc[members.index] = f"{solver}[{suffix}]"
    return names
