"""A stored run brought back: its row, the instance it ran on, its solution
and its ledger. Exports and animations start here."""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass
from pathlib import Path

from .. import plugins
from ..errors import HarnessError
from ..interfaces import Dataset
from ..ledger import InformationLedger
from ..model import Instance
from .store import ResultStore, unpack_ledger, unpack_paths


@dataclass
class StoredRun:
    row: sqlite3.Row
    instance: Instance
    paths: list[list[tuple[int, int]]] | None
    ledger: InformationLedger | None

    @property
    def id(self) -> int:
        return int(self.row["id"])


def open_results(path: str) -> ResultStore:
    """An existing results file (reading commands must not create an empty one)."""
    if not Path(path).is_file():
        raise HarnessError(f"{path}: no such results file")
    return ResultStore(path)


def rebuild(row: sqlite3.Row, datasets: dict[str, Dataset] | None = None) -> Instance:
    """The instance a run was made on, from its provenance (through its dataset
    plugin; ``datasets`` keeps one per name across many runs)."""
    datasets = {} if datasets is None else datasets
    if row["dataset"] not in datasets:
        datasets[row["dataset"]] = plugins.DATASETS.get(row["dataset"])()
    dataset = datasets[row["dataset"]]
    if row["scen"] is not None:
        return dataset.scenario(row["map"], row["scen_type"], row["scen"], row["agents"])
    return dataset.generated(row["map"], row["agents"], row["seed"])


def select(store: ResultStore, run_id: int | None, everything: bool, option: str = "--run") -> list[StoredRun]:
    """The run with ``run_id``, or every run with ``everything``."""
    if (run_id is None) == (not everything):
        raise HarnessError(f"give {option} ID or --all")
    rows = list(store.runs())
    if run_id is not None:
        rows = [r for r in rows if r["id"] == run_id]
        if not rows:
            raise HarnessError(f"{option} {run_id}: no run with this id in {store.path}")
    datasets: dict[str, Dataset] = {}
    return [StoredRun(r, rebuild(r, datasets), unpack_paths(r["solution"]), unpack_ledger(r["ledger"])) for r in rows]
