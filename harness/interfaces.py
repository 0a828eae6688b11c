"""The abstract base classes plugins implement: Solver, Meter, Executor, Dataset.

Each registered class carries a ``name``; the registries refuse a missing or
duplicate one. ``requires`` lists optional modules (torch, rclpy, ...) a plugin
needs: when one is missing the plugin is reported unavailable in one line and
everything else keeps working.
"""

from __future__ import annotations

import sys
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, ClassVar, Literal

from .errors import HarnessError
from .ledger import InformationLedger
from .model import Cell, GridMap, Instance, Path, Provenance


@dataclass(frozen=True)
class Parameter:
    """A solver parameter: its default (whose type converts ``--param`` strings),
    why it exists, and the values it accepts (``choices``, or the inclusive
    ``minimum``/``maximum`` of a number). Checked when the solver is built,
    before any run starts."""

    default: Any
    help: str
    choices: tuple[Any, ...] | None = None
    minimum: float | None = None
    maximum: float | None = None

    @property
    def type_name(self) -> str:
        return type(self.default).__name__

    def describe(self) -> str:
        """The accepted values in words: ``one of a, b`` or ``0 to 10``."""
        if self.choices is not None:
            return "one of " + ", ".join(str(c) for c in self.choices)
        if self.minimum is not None or self.maximum is not None:
            low = "-inf" if self.minimum is None else f"{self.minimum:g}"
            high = "inf" if self.maximum is None else f"{self.maximum:g}"
            return f"{low} to {high}"
        return "any " + self.type_name

    def convert(self, name: str, raw: Any) -> Any:
        if not isinstance(raw, str):
            value = raw
        elif isinstance(self.default, bool):
            lowered = raw.lower()
            if lowered not in ("1", "0", "true", "false", "yes", "no"):
                raise HarnessError(f"--param {name}={raw}: expected true or false")
            value = lowered in ("1", "true", "yes")
        elif isinstance(self.default, int):
            try:
                value = int(raw)
            except ValueError:
                raise HarnessError(f"--param {name}={raw}: expected an integer") from None
        elif isinstance(self.default, float):
            try:
                value = float(raw)
            except ValueError:
                raise HarnessError(f"--param {name}={raw}: expected a number") from None
        else:
            value = raw
        if self.choices is not None and value not in self.choices:
            options = ", ".join(str(c) for c in self.choices)
            raise HarnessError(f"--param {name}={raw}: expected one of {options}")
        if (self.minimum is not None and value < self.minimum) or (self.maximum is not None and value > self.maximum):
            raise HarnessError(f"--param {name}={raw}: expected {self.describe()}")
        return value


class Better(Enum):
    """Which way a figure improves: tables bold the best value in a row by it."""

    HIGHER = "higher"
    LOWER = "lower"


@dataclass(frozen=True)
class Statistic:
    """A number (or a breakdown of numbers by key) a plugin reports for each run.

    Solvers declare their ``statistics`` (put into ``context.stats``) and
    meters their ``figures`` (returned by ``measure``). The results frame gets
    one column per declaration (``stat.NAME`` for solver statistics, ``NAME``
    for meter figures); a ``breakdown`` (a dict from key to number) gets one
    column per key, ``PREFIX.KEY``, and ``order`` is the order figures show its
    keys in (keys not listed follow, sorted). ``label`` is the short heading
    tables and plots use (``--metrics LABEL``); ``log`` draws it on a log
    scale, and ``axis`` (default: ``help``) is its axis title. A solver
    statistic that is a breakdown with a ``figure`` name gets a stacked-bar
    figure of that name from ``harness plot`` (IC-MAPF's repair tiers:
    ``strategy-usage``); a plain statistic naming the same figure is drawn
    over its bars as markers (IC-MAPF's deferred agents).
    """

    name: str
    help: str
    label: str | None = None
    better: Better = Better.LOWER
    breakdown: bool = False
    prefix: str | None = None
    order: tuple[str, ...] = ()
    log: bool = False
    figure: str | None = None
    axis: str | None = None

    @property
    def heading(self) -> str:
        return self.label or self.name

    @property
    def column_prefix(self) -> str:
        return self.prefix or self.name


class Plugin(ABC):
    """What every registered plugin class has in common."""

    name: ClassVar[str]
    requires: ClassVar[tuple[str, ...]] = ()


Status = Literal["solved", "unsolved", "infeasible", "timeout"]


@dataclass
class SolverOutput:
    """What a solver hands back; the harness validates ``paths`` itself."""

    status: Status
    paths: list[list[Cell]] | None = None
    message: str = ""

    @classmethod
    def solved(cls, paths: Sequence[Path]) -> SolverOutput:
        return cls("solved", [[(int(r), int(c)) for r, c in p] for p in paths])


@dataclass
class SolveContext:
    """The run's budget and bookkeeping, handed to ``Solver.solve``.

    ``deadline`` is a ``time.monotonic()`` value: the cooperative limit. The
    harness also kills the process a little after it, so honouring it is how a
    solver gets to report its own statistics.
    """

    deadline: float
    time_limit: float
    seed: int
    ledger: InformationLedger
    stats: dict[str, Any] = field(default_factory=dict)

    def time_left(self) -> float:
        return self.deadline - time.monotonic()

    def expired(self) -> bool:
        return time.monotonic() >= self.deadline


class Solver(Plugin):
    """A MAPF method. Subclasses declare ``parameters`` and implement ``solve``."""

    version: ClassVar[str] = "0"
    #: Parameters accepted through ``--param KEY=VALUE``.
    parameters: ClassVar[dict[str, Parameter]] = {}
    #: True for methods planning with every agent's state (CBS, PP): tables may
    #: show them as "full information" while still reporting the measured IU.
    central: ClassVar[bool] = False
    #: What the solver puts into ``context.stats``; ``harness plugins NAME``
    #: lists them and the results frame flattens them into ``stat.*`` columns.
    statistics: ClassVar[tuple[Statistic, ...]] = ()

    def __init__(self, **params: Any) -> None:
        unknown = sorted(set(params) - set(self.parameters))
        if unknown:
            known = ", ".join(sorted(self.parameters)) or "none"
            raise HarnessError(f"solver {self.name}: unknown parameter {unknown[0]!r} (known: {known})")
        self.params = {
            key: spec.convert(key, params[key]) if key in params else spec.default
            for key, spec in self.parameters.items()
        }

    @abstractmethod
    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        """Plan paths for every agent of ``instance``.

        Give other-agent information to an agent only through
        ``context.ledger.disclose``; return ``timeout`` when ``context.deadline``
        passes, ``infeasible`` only with a proof, ``unsolved`` otherwise.
        """


class Meter(Plugin):
    """Turns a run's ledger and trajectories into numbers.

    ``figures`` declares every key ``measure`` returns: the store keeps them,
    the results frame gives each a column and tables and plots can show them.
    """

    figures: ClassVar[tuple[Statistic, ...]] = ()

    @abstractmethod
    def measure(self, instance: Instance, paths: Sequence[Path] | None, ledger: InformationLedger) -> dict[str, Any]:
        """Figures for one run, keyed by metric name; ``paths`` is None when unsolved."""


@dataclass
class ExecutionReport:
    """What happened when a plan was executed (on robots, or in a dry run)."""

    completed: bool
    steps: int
    messages: int
    trace: list[list[Cell]]
    problems: list[str] = field(default_factory=list)
    details: dict[str, Any] = field(default_factory=dict)


class Executor(Plugin):
    """Carries a validated plan out, step by step, on robots or a simulator."""

    @abstractmethod
    def execute(self, instance: Instance, paths: Sequence[Path], options: dict[str, Any]) -> ExecutionReport:
        """Execute ``paths`` in lockstep and report; never modify the plan."""


@dataclass(frozen=True)
class PlanRequest:
    """One single-agent planning task, with everything the agent has been told.

    ``forbidden`` holds cells the agent must avoid from ``first`` to ``last``
    (inclusive; ``last`` None: for good); ``moving`` holds other agents'
    sub-paths as ``((cell, t), ...)`` sequences (time-indexed obstacles; a
    planner must also not swap with them). ``park`` means ``target`` is the
    agent's goal, where it must be able to stay for good.
    """

    start: Cell
    start_time: int
    target: Cell
    park: bool = True
    forbidden: tuple[tuple[Cell, int, int | None], ...] = ()
    moving: tuple[tuple[tuple[Cell, int], ...], ...] = ()
    region: tuple[int, int, int, int] | None = None  # row0, col0, row1, col1 (inclusive) the path must stay in
    max_time: int | None = None


class Planner(Plugin):
    """A single-agent planner: what an agent uses to plan alone and to replan
    under the constraints it is sent (the IC-MAPF agent side)."""

    @abstractmethod
    def plan(self, grid: GridMap, request: PlanRequest, deadline: float | None) -> list[Cell] | None:
        """A path from ``request.start`` at ``request.start_time`` to ``request.target``
        (``path[k]`` at time ``start_time + k``) obeying every constraint, or
        ``None``. Raise ``harness.search.DeadlineExceeded`` past ``deadline``."""


class Dataset(Plugin):
    """A source of maps and instances."""

    description: ClassVar[str] = ""
    default_map: ClassVar[str]
    #: Agent counts ``harness run`` uses when ``--agents`` is not given.
    default_agents: ClassVar[str] = "10:30:10"

    def __init__(self, notify: Callable[[str], None] = lambda line: print(line, file=sys.stderr)) -> None:
        #: Where the dataset reports progress (downloads, generated instances): one line per call.
        self.notify = notify

    @abstractmethod
    def maps(self) -> list[str]:
        """Names of the maps on offer (without fetching anything)."""

    @abstractmethod
    def load_map(self, name: str) -> GridMap:
        """The map called ``name``; a ``HarnessError`` naming it if unknown."""

    @abstractmethod
    def scenarios(self, map_name: str, scen_type: str) -> list[int]:
        """Scenario numbers available for ``map_name`` (empty: generate instances)."""

    @abstractmethod
    def scenario(self, map_name: str, scen_type: str, number: int, agents: int) -> Instance:
        """The first ``agents`` rows of one scenario file, as an instance."""

    def generated(self, map_name: str, agents: int, seed: int) -> Instance:
        """A seeded random instance, for maps without scenario files."""
        from .instances import generate

        grid = self.load_map(map_name)
        return generate(grid, agents, seed, Provenance(self.name, map_name, agents, seed=seed))

    def fetch(self, source: str | None = None) -> str:
        """Download what the dataset needs; returns a one-line summary."""
        return f"{self.name}: nothing to fetch"

    def info(self) -> dict[str, Any]:
        return {"name": self.name, "description": self.description, "maps": self.maps()}
