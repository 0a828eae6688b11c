"""A stored run brought back: its row, the instance it ran on, its solution
and its ledger. Exports and animations start here.

The instance is rebuilt from the dataset's files; when the run recorded their
checksums, a file that changed since is refused (the drawing would show a
solution on other data)."""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import plugins
from ..errors import HarnessError
from ..interfaces import Dataset
from ..ledger import InformationLedger
from ..model import Instance
from .rows import CorruptRow, decode, readable, warn
from .store import ResultStore

#: The stored values checked before a run is redrawn or exported (all of them).
DECODED = ("params", "stats", "metrics", "violations", "sources", "notes", "solution", "ledger")


@dataclass
class StoredRun:
    row: sqlite3.Row
    instance: Instance
    paths: list[list[tuple[int, int]]] | None
    ledger: InformationLedger | None
    notes: tuple[str, ...] = ()

    @property
    def id(self) -> int:
        return int(self.row["id"])


def open_results(path: str | Path) -> ResultStore:
    """An existing results file, opened read-only: reading commands create and
    change nothing."""
    return ResultStore(path, readonly=True)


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


def check_sources(row: sqlite3.Row, recorded: tuple[tuple[str, str], ...], instance: Instance) -> None:
    """Refuse a run whose dataset files changed since it was recorded. A run
    recorded without checksums, or a dataset that gives none, is not checked."""
    if not recorded or not instance.sources:
        return
    now = dict(instance.sources)
    for name, digest in recorded:
        if now.get(name) != digest:
            raise HarnessError(
                f"{row['dataset']} file {name} changed since run {row['id']} was recorded; refetch or rerun"
            )


def _solution_fits(paths: list[list[tuple[int, int]]] | None, instance: Instance) -> None:
    """A stored solution has a path per agent, on the map's cells."""
    grid = instance.grid
    if paths is None:
        return
    inside = all(0 <= r < grid.height and 0 <= c < grid.width for path in paths for r, c in path)
    if len(paths) != instance.agents or not inside:
        raise CorruptRow(f"corrupt solution blob (does not fit {instance.provenance.label})")


def select(store: ResultStore, run_id: int | None, everything: bool, option: str = "--run") -> list[StoredRun]:
    """The run with ``run_id``, or every run with ``everything`` (a corrupt one
    reported and skipped; the one run asked for, refused)."""
    if (run_id is None) == (not everything):
        raise HarnessError(f"give {option} ID or --all")
    datasets: dict[str, Dataset] = {}
    if run_id is not None:
        row = store.run(run_id)
        if row is None:
            raise HarnessError(f"{option} {run_id}: no run with this id in {store.path}")
        try:
            return [_bring_back(row, decode(row, DECODED), datasets)]
        except CorruptRow as problem:
            raise HarnessError(f"{store.path}: run {run_id}: {problem}") from None
    runs = []
    for row, values in readable(store.runs(), DECODED, str(store.path)):
        try:
            runs.append(_bring_back(row, values, datasets))
        except CorruptRow as problem:
            warn(f"{store.path}: run {row['id']}: {problem}; skipped")
    return runs


def _bring_back(row: sqlite3.Row, values: dict[str, Any], datasets: dict[str, Dataset]) -> StoredRun:
    instance = rebuild(row, datasets)
    check_sources(row, values["sources"], instance)
    _solution_fits(values["solution"], instance)
    return StoredRun(row, instance, values["solution"], values["ledger"], values["notes"])
