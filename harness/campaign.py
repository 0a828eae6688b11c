"""Running a list of instances with one solver: skip what is recorded, run the
rest one isolated child at a time, meter and store each run as it ends."""

from __future__ import annotations

import sqlite3
from typing import Any, Callable

from . import plugins
from .interfaces import Solver
from .ledger import InformationLedger
from .model import Instance
from .runner import RunResult, preload, run_isolated
from .store import ResultStore, RunKey

Event = Callable[[str, Instance, "sqlite3.Row | None"], None]


def measure(instance: Instance, result: RunResult) -> dict[str, Any]:
    """Every registered meter's figures for one run, merged."""
    ledger = result.ledger or InformationLedger(instance.agents)
    figures: dict[str, Any] = {}
    for meter_cls in plugins.METERS.all().values():
        if plugins.missing_requirements(meter_cls):
            continue
        figures.update(meter_cls().measure(instance, result.paths, ledger))
    if result.ledger is None:
        figures["information_units"] = None  # the run died before reporting its ledger
    return figures


def run_all(
    solver_cls: type[Solver],
    params: dict[str, Any],
    instances: list[Instance],
    store: ResultStore,
    time_limit: float,
    memory_limit_mb: int | None,
    seed: int = 0,
    force: bool = False,
    on_event: Event = lambda kind, instance, row: None,
) -> list[tuple[sqlite3.Row, bool]]:
    """Rows for every instance, in order, with whether each was reused from the store."""
    resolved = solver_cls(**params).params  # unknown or malformed parameters fail before any run
    preload([solver_cls.__module__])
    done: list[tuple[sqlite3.Row, bool]] = []
    for instance in instances:
        key = RunKey(solver_cls.name, solver_cls.version, resolved, instance.provenance, time_limit, seed)
        existing = None if force else store.get(key)
        if existing is not None:
            on_event("skipped", instance, existing)
            done.append((existing, True))
            continue
        on_event("started", instance, None)
        result = run_isolated(solver_cls, resolved, instance, time_limit, memory_limit_mb, seed)
        row = store.record(key, solver_cls.central, memory_limit_mb, result, measure(instance, result))
        on_event("finished", instance, row)
        done.append((row, False))
    return done
