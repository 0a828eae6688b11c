"""Running a list of instances with one solver: skip what is recorded, run the
rest one isolated child at a time, meter (``metering``) and store each run as
it ends; a recorded run lacking a requested meter's figures is measured again
from its stored paths and ledger (``remeasure``).
"""

from __future__ import annotations

import sqlite3
from collections.abc import Callable, Sequence
from typing import Any

from .interfaces import Solver
from .metering import MeterSpec, figures, measure, merged, meters, unmeasured
from .model import Instance
from .results.rows import CorruptRow, decode
from .results.store import ResultStore, RunKey
from .runner import RunResult, preload, run_isolated

Event = Callable[[str, Instance, "sqlite3.Row | None"], None]


def record(
    store: ResultStore,
    key: RunKey,
    solver_cls: type[Solver],
    memory_limit_mb: int | None,
    instance: Instance,
    result: RunResult,
    specs: Sequence[MeterSpec] | None = None,
) -> sqlite3.Row:
    """Meter one finished run (``specs``; default: the always-on meters and
    the solver's) and store it with its figures."""
    chosen = meters(solver_cls) if specs is None else specs
    metrics = measure(instance, result, chosen)
    return store.record(key, solver_cls.central, memory_limit_mb, result, metrics, figures(chosen), instance.sources)


def remeasure(store: ResultStore, row: sqlite3.Row, instance: Instance, specs: Sequence[MeterSpec]) -> sqlite3.Row:
    """``row`` with the figures of the ``specs`` it lacks measured from its
    stored paths and ledger and stored in place (same id, same record); the
    row as it was when nothing is lacking, when the run has no ledger (it died
    before reporting one: nothing is measured), or when its stored values
    cannot be decoded (readers report such a row)."""
    try:
        lacking = unmeasured(decode(row, ("metrics",))["metrics"], specs)
        if not lacking or row["ledger"] is None:
            return row
        stored = decode(row, ("metrics", "solution", "ledger"))
    except CorruptRow:
        return row
    result = RunResult(row["status"], row["runtime_s"], paths=stored["solution"], ledger=stored["ledger"])
    metrics = merged(stored["metrics"], measure(instance, result, lacking), lacking)
    if metrics == stored["metrics"]:
        return row
    return store.update_metrics(int(row["id"]), metrics, figures(lacking))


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
    requested: Sequence[MeterSpec] = (),
) -> list[tuple[sqlite3.Row, bool]]:
    """Rows for every instance, in order, with whether each was reused from the
    store; ``requested`` meters (``--meter``) join the always-on and the
    solver's, and a reused run lacking one's figures is measured again."""
    resolved = solver_cls(**params).params  # unknown or malformed parameters fail before any run
    chosen = meters(solver_cls, requested)
    preload([solver_cls.__module__])
    done: list[tuple[sqlite3.Row, bool]] = []
    for instance in instances:
        key = RunKey(
            solver_cls.name, solver_cls.version, resolved, instance.provenance, time_limit, seed, memory_limit_mb
        )
        existing = None if force else store.get(key)
        if existing is not None:
            existing = remeasure(store, existing, instance, chosen)
            on_event("skipped", instance, existing)
            done.append((existing, True))
            continue
        on_event("started", instance, None)
        result = run_isolated(solver_cls, resolved, instance, time_limit, memory_limit_mb, seed)
        row = record(store, key, solver_cls, memory_limit_mb, instance, result, chosen)
        on_event("finished", instance, row)
        done.append((row, False))
    return done
