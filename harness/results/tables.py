"""From the results frame to the paper's table: rows by map and agent count (or
agent ranges), one column group per method, each metric with its spread.

Definitions (the paper's): SR is the share of runs solved; MS, SOC and IU
(and every meter figure) are means over solved runs only; runtime and solver
statistics are means over all runs. Spread is the sample standard deviation,
or the half-width of a normal-approximation 95 % confidence interval
(1.96 s / sqrt(n)), of the same values. All of it is one pandas group-by
(``aggregate``); ``harness run``'s summary and ``harness plot`` use it too.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, cast

import pandas as pd

from ..errors import HarnessError
from ..interfaces import Better
from .declarations import SR, Metric, Over, metric

#: Methods of the IC-MAPF paper's Table 1, by solver name, as its columns name them.
PAPER_METHODS = {"cbs": "CBS", "icmapf": "IC-MAPF", "scrimp": "SCRIMP", "dcc": "DCC", "eph": "EPH"}
PAPER_METRICS = ("SR", "MS", "IU")


@dataclass(frozen=True)
class Value:
    mean: float | None
    spread: float | None = None
    n: int = 0


@dataclass
class Table:
    """An aggregated table: ``stats`` is indexed by (row label..., method) with
    columns ``(metric label, "mean" | "spread" | "n")``; ``paper`` likewise
    holds the published means where ``--compare paper`` asked for them."""

    by: tuple[str, ...]
    metrics: tuple[Metric, ...]
    methods: list[str]
    rows: list[tuple[str, ...]]
    stats: pd.DataFrame
    paper: dict[tuple[tuple[str, ...], str], dict[str, float | None]] = field(default_factory=dict)
    relative_to: str | None = None
    #: The metrics shown as multiples of ``relative_to``'s value in the same row (labels).
    relative: tuple[str, ...] = ()
    spread: str | None = None

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(m.label for m in self.metrics)

    def metric(self, label: str) -> Metric:
        return next(m for m in self.metrics if m.label == label)

    def value(self, row: tuple[str, ...], method: str, label: str) -> Value | None:
        """The aggregated value of one cell, or None where the method has no runs in the row."""
        key = (*row, method)
        if key not in self.stats.index:
            return None
        mean, spread, n = (_number(self.stats.at[key, (label, part)]) for part in ("mean", "spread", "n"))
        return Value(mean, spread, int(n or 0))

    def is_relative(self, method: str, label: str) -> bool:
        """Whether ``method``'s ``label`` is shown as a multiple of the base's (the base itself shows its value)."""
        return self.relative_to is not None and label in self.relative and method != self.relative_to

    def best(self, row: tuple[str, ...], label: str) -> set[str]:
        """Methods with the best value of ``label`` in ``row`` (ties all count)."""
        present = {}
        for method in self.methods:
            value = self.value(row, method, label)
            if value is not None and value.mean is not None:
                present[method] = value.mean
        if not present:
            return set()
        better = self.metric(label).better
        target = max(present.values()) if better is Better.HIGHER else min(present.values())
        return {m for m, v in present.items() if math.isclose(v, target)}


def _number(value: Any) -> float | None:
    return None if pd.isna(value) else float(value)


def parse_groups(text: str | None) -> list[tuple[int, int]]:
    """``10-30,40-60,100`` -> inclusive agent ranges."""
    if not text:
        return []
    groups: list[tuple[int, int]] = []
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


def aggregate(frame: pd.DataFrame, keys: list[str], metrics: tuple[Metric, ...], spread: str | None) -> pd.DataFrame:
    """Mean, spread and count of every metric per group of ``keys``: the one
    aggregation every table, summary and figure uses."""
    parts = []
    for m in metrics:
        if m.column not in frame:
            values = pd.Series(float("nan"), index=frame.index)
        elif m is SR:
            values = frame["solved"].astype(float) * 100.0
        else:
            values = pd.to_numeric(frame[m.column], errors="coerce")
        if m.over is Over.SOLVED:
            values = values.where(frame["solved"])
        grouped = values.groupby([frame[k] for k in keys], sort=False)
        mean, deviation, n = grouped.mean(), grouped.std(ddof=1), grouped.count()
        deviation = deviation.where(n > 1, 0.0).where(n > 0)
        width = (
            deviation
            if spread == "std"
            else 1.96 * deviation / n.pow(0.5)
            if spread == "ci"
            else deviation * float("nan")
        )
        parts.append(pd.DataFrame({(m.label, "mean"): mean, (m.label, "spread"): width, (m.label, "n"): n}))
    return pd.concat(parts, axis=1)


def build(
    frame: pd.DataFrame,
    by: tuple[str, ...] = ("map", "agents"),
    groups: str | None = None,
    solvers: list[str] | None = None,
    metrics: tuple[str, ...] = ("SR", "MS", "IU"),
    relative_to: str | None = None,
    spread: str | None = None,
    compare_paper: bool = False,
    relative: tuple[str, ...] | None = None,
) -> Table:
    """The table of ``frame`` (``read_results``), its choices checked first.
    ``relative_to`` (a method, a solver with one configuration here, or a
    paper column name) is the base the ``relative`` metrics (default: IU, when
    shown) are given as multiples of."""
    if frame.empty:
        raise HarnessError("the results file holds no runs yet")
    _check_choices(by, spread)
    chosen = tuple(metric(label) for label in metrics)
    if relative is not None and relative_to is None:
        raise HarnessError("--relative-metrics needs --relative-to, the method the metrics are multiples of")
    shown_relative = _relative_metrics(chosen, relative)
    methods = _methods(frame, solvers)
    ranges = parse_groups(groups)
    labelled = _with_row_labels(frame[frame["method"].isin(methods)], by, ranges)
    stats = aggregate(labelled, [*by, "method"], chosen, spread)
    rows = sorted({key[:-1] for key in stats.index}, key=lambda row: tuple(_sort_key(v) for v in row))
    table = Table(by, chosen, methods, rows, stats, spread=spread)
    if compare_paper:
        _attach_paper(table, frame, ranges)
    if relative_to is not None:
        table.relative_to, table.relative = base_method(table.methods, relative_to), shown_relative
    return table


def _relative_metrics(chosen: tuple[Metric, ...], given: tuple[str, ...] | None) -> tuple[str, ...]:
    """The labels of the metrics to show relative to the base: ``given`` (each
    must be among the table's), or IU where the table shows it."""
    labels = [m.label for m in chosen]
    if given is None:
        return ("IU",) if "IU" in labels else ()
    found = []
    for label in given:
        wanted = metric(label).label
        if wanted not in labels:
            raise HarnessError(f"--relative-metrics {label}: not a metric of the table ({', '.join(labels)})")
        found.append(wanted)
    return tuple(found)


def base_method(methods: list[str], given: str) -> str:
    """The method ``--relative-to`` names: one of the table's methods, a solver
    whose runs here are one method (``icmapf`` for ``icmapf[tiers=static]``),
    or a paper column name (``IC-MAPF``); one line when none or several match."""
    if given in methods:
        return given
    papers = {label.lower(): solver for solver, label in PAPER_METHODS.items()}
    for solver in (given, papers.get(given.lower())):
        matching = [m for m in methods if m.split("[")[0] == solver]
        if len(matching) == 1:
            return matching[0]
        if matching:
            raise HarnessError(
                f"--relative-to {given}: {solver} has several configurations here; name one of {', '.join(matching)}"
            )
    raise HarnessError(f"--relative-to {given}: not a method in the table ({', '.join(methods)})")


def _check_choices(by: tuple[str, ...], spread: str | None) -> None:
    for field_name in by:
        if field_name not in ("map", "agents"):
            raise HarnessError(f"--by {','.join(by)}: each field must be 'map' or 'agents'")
    if spread not in (None, "std", "ci"):
        raise HarnessError(f"--spread {spread!r}: expected 'std' or 'ci'")


def _methods(frame: pd.DataFrame, solvers: list[str] | None) -> list[str]:
    """The methods in column order: the paper's first, then the rest, by name."""
    present = sorted(set(frame["method"]), key=lambda m: (m.split("[")[0] not in PAPER_METHODS, m))
    if not solvers:
        return present
    unknown = [s for s in solvers if s not in present]
    if unknown:
        raise HarnessError(f"--solvers: {', '.join(unknown)} not in the results (there: {', '.join(present)})")
    return list(solvers)


def _with_row_labels(frame: pd.DataFrame, by: tuple[str, ...], ranges: list[tuple[int, int]]) -> pd.DataFrame:
    """``frame`` with its ``by`` fields as row labels (text; agents pooled into ranges)."""
    labels = {"map": frame["map"].astype(str), "agents": frame["agents"].map(lambda n: _agents_label(n, ranges))}
    return frame.assign(**{name: labels[name] for name in by})


def _agents_label(agents: int, ranges: list[tuple[int, int]]) -> str:
    for first, last in ranges:
        if first <= agents <= last:
            return str(first) if first == last else f"{first}-{last}"
    return str(agents)


def _sort_key(label: str) -> tuple[int, Any]:
    head = label.split("-")[0]
    return (0, int(head)) if head.isdigit() else (1, label)


def paper_reference() -> list[dict[str, Any]]:
    """Table 1 of the IC-MAPF paper per agent count (appendix version), shipped with the harness."""
    text = resources.files("harness").joinpath("reference/paper_table1.csv").read_text()
    return [{**row, "agents": int(row["agents"])} for row in csv.DictReader(text.splitlines())]


def _attach_paper(table: Table, frame: pd.DataFrame, ranges: list[tuple[int, int]]) -> None:
    """Published values per row and method (averaged over the agent counts a row
    pools, as the paper's grouped table does); paper-only methods become columns."""
    reference = pd.DataFrame(paper_reference())
    present = set(zip(frame["map"], frame["agents"]))
    reference = reference[[pair in present for pair in zip(reference["map"], reference["agents"])]]
    if reference.empty:
        return
    labelled = _with_row_labels(reference, table.by, ranges)
    for (row, solver), published in labelled.groupby([labelled[list(table.by)].apply(tuple, axis=1), "method"]):
        label = PAPER_METHODS[str(solver)]
        measured = [m for m in table.methods if m.split("[")[0] == solver]
        if not measured and label not in table.methods:
            table.methods.append(label)
        means = {m: _published_mean(published[m.lower()]) for m in PAPER_METRICS}
        for method in measured or [label]:
            table.paper[(cast(tuple[str, ...], row), method)] = means


def _published_mean(column: pd.Series) -> float | None:
    values = pd.to_numeric(column.replace("", float("nan")), errors="coerce").dropna()
    return float(values.mean()) if len(values) else None
