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


#: The key of the metrics a run keeps for meters that raised: meter name -> message.
METER_ERRORS = "meter_errors"


def measure(instance: Instance, result: RunResult) -> dict[str, Any]:
    """Every meter's figures for one run, merged. A run that died before it
    reported its ledger has no figures: nothing was measured, so nothing is
    stored as zero. A meter that raises has its figures left out (stored as
    missing, not as zero) and its message kept under ``meter_errors``: the
    run itself is the solver's and is kept."""
    if result.ledger is None:
        return {}
    measured: dict[str, Any] = {}
    errors: dict[str, str] = {}
    for meter_cls in meters():
        try:
            figures = meter_cls().measure(instance, result.paths, result.ledger)
            _check_figures(meter_cls, figures)
        except Exception as error:  # the meter's bug: the run is kept, the metric marked failed
            errors[meter_cls.name] = f"{type(error).__name__}: {error}"
            continue
        measured.update(figures)
    if errors:
        measured[METER_ERRORS] = errors
    return measured


def _check_figures(meter_cls: type[Meter], figures: object) -> None:
    """Refuse (``TypeError``) what the store could not keep as the meter
    declared it: a figure that is not a number, a breakdown that is not a
    mapping from keys to numbers."""
    if not isinstance(figures, dict):
        raise TypeError(f"measure() returned {type(figures).__name__}, not a dict")
    for figure in meter_cls.figures:
        value = figures.get(figure.name)
        values = value.values() if figure.breakdown and isinstance(value, dict) else [value]
        if (figure.breakdown and not isinstance(value, dict | None)) or not all(_is_number(v) for v in values):
            raise TypeError(
                f"figure {figure.name} is {value!r}, not {'a breakdown of ' if figure.breakdown else 'a '}number"
            )


def _is_number(value: object) -> bool:
    return value is None or (isinstance(value, int | float) and not isinstance(value, bool))


def record(
    store: ResultStore,
    key: RunKey,
    solver_cls: type[Solver],
    memory_limit_mb: int | None,
    instance: Instance,
    result: RunResult,
) -> sqlite3.Row:
    """Meter one finished run and store it with its figures."""
    metrics = measure(instance, result)
    return store.record(key, solver_cls.central, memory_limit_mb, result, metrics, figures(), instance.sources)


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
        key = RunKey(
            solver_cls.name, solver_cls.version, resolved, instance.provenance, time_limit, seed, memory_limit_mb
        )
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
