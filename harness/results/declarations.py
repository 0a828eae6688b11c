"""What plugins declare about the numbers they report, as the results code reads it.

Meters declare ``figures`` and solvers ``statistics`` (``harness.Statistic``);
the core names none of them. From the declarations come the metrics a table or
figure can show (``--metrics``), each with its heading, which way is better,
whether it averages over solved runs or all runs, and the order a breakdown's
keys are drawn in. The four metrics every run has (SR, MS, SOC, runtime) are
defined here; everything else is looked up.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from .. import plugins
from ..errors import HarnessError
from ..interfaces import Better, Statistic


class Over(Enum):
    """Which runs a metric's mean is taken over."""

    SOLVED = "solved"  # the paper's definition for MS, SOC and IU
    ALL = "all"


@dataclass(frozen=True)
class Metric:
    """A column of the results frame that tables and figures can show."""

    label: str
    column: str
    title: str
    better: Better = Better.LOWER
    over: Over = Over.SOLVED
    digits: int = 1
    log: bool = False

    @property
    def arrow(self) -> str:
        return "↑" if self.better is Better.HIGHER else "↓"


SR = Metric("SR", "solved", "success rate (%)", Better.HIGHER, Over.ALL, digits=0)
CORE = (
    SR,
    Metric("MS", "makespan", "makespan (timesteps)"),
    Metric("SOC", "sum_of_costs", "sum of costs"),
    Metric("runtime", "runtime_s", "runtime (s)", over=Over.ALL, digits=2),
)


#: The panels of ``harness plot``'s results figure unless ``--metrics`` says otherwise.
DEFAULT_PANELS = ("SR", "MS", "IU", "runtime")


def meter_figures() -> list[Statistic]:
    """Every figure the registered meters declare."""
    return [figure for meter in plugins.METERS.all().values() for figure in meter.figures]


def solver_statistics(solvers: list[str] | None = None) -> list[Statistic]:
    """Every statistic the registered solvers (or those named) declare, once per name."""
    found: dict[str, Statistic] = {}
    for name, cls in plugins.SOLVERS.all().items():
        if solvers is None or name in solvers:
            for statistic in cls.statistics:
                found.setdefault(statistic.name, statistic)
    return list(found.values())


def metrics() -> dict[str, Metric]:
    """Every metric by label: the core four, then meters' figures, then solvers' statistics."""
    table = {metric.label: metric for metric in CORE}
    for figure in meter_figures():
        if not figure.breakdown:
            table.setdefault(figure.heading, _metric(figure, figure.name, Over.SOLVED))
    for statistic in solver_statistics():
        if not statistic.breakdown:
            table.setdefault(statistic.heading, _metric(statistic, f"stat.{statistic.name}", Over.ALL))
    return table


def _metric(declared: Statistic, column: str, over: Over) -> Metric:
    return Metric(declared.heading, column, declared.axis or declared.help, declared.better, over, log=declared.log)


def metric(label: str) -> Metric:
    """The metric called ``label`` (a heading such as ``IU``, or a figure's name)."""
    known = metrics()
    if label in known:
        return known[label]
    for candidate in known.values():
        if label == candidate.column:  # a frame column name: ``hops``, ``stat.probes``
            return candidate
    listed = [m.label for m in known.values() if not m.column.startswith("stat.")]
    raise HarnessError(
        f"--metrics: unknown metric {label!r} (known: {', '.join(listed)}, and solver statistics: harness plugins NAME)"
    )


def breakdowns(solvers: list[str] | None = None) -> list[Statistic]:
    """The solver statistics that break a count down by key and say how to draw it."""
    return [s for s in solver_statistics(solvers) if s.breakdown and s.figure]
