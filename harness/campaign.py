"""Running a list of instances with one solver: skip what is recorded, run the
rest one isolated child at a time, meter and store each run as it ends."""

from __future__ import annotations

import sqlite3
from collections.abc import Callable
from typing import Any

from . import plugins
from .interfaces import Meter, Solver, Statistic
from .model import Instance
from .results.store import ResultStore, RunKey
from .runner import RunResult, preload, run_isolated

Event = Callable[[str, Instance, "sqlite3.Row | None"], None]


def meters() -> list[type[Meter]]:
    """The meters that measure every run: the registered ones whose requirements are installed."""
    return list(plugins.METERS.available().values())


def figures() -> tuple[Statistic, ...]:
    """Every figure the meters declare (the store gives each a column)."""
    return tuple(figure for meter in meters() for figure in meter.figures)


def measure(instance: Instance, result: RunResult) -> dict[str, Any]:
    """Every meter's figures for one run, merged. A run that died before it
    reported its ledger has no figures: nothing was measured, so nothing is
    stored as zero."""
    if result.ledger is None:
        return {}
    measured: dict[str, Any] = {}
    for meter_cls in meters():
        measured.update(meter_cls().measure(instance, result.paths, result.ledger))
    return measured


def record(
    store: ResultStore,
    key: RunKey,
    solver_cls: type[Solver],
    memory_limit_mb: int | None,
    instance: Instance,
    result: RunResult,
) -> sqlite3.Row:
    """Meter one finished run and store it with its figures."""
    return store.record(key, solver_cls.central, memory_limit_mb, result, measure(instance, result), figures())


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
        row = record(store, key, solver_cls, memory_limit_mb, instance, result)
        on_event("finished", instance, row)
        done.append((row, False))
    return done
