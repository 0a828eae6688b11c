"""The abstract base classes plugins implement: Solver, Meter, Executor, Dataset.

Each registered class carries a ``name``; the registries refuse a missing or
duplicate one. ``requires`` lists optional modules (torch, rclpy, ...) a plugin
needs: when one is missing the plugin is reported unavailable in one line and
everything else keeps working.
"""

from __future__ import annotations

import math
import sys
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np

from .errors import HarnessError, ParameterError
from .ledger import InformationLedger
from .model import Cell, GridMap, Instance, Path, Provenance

if TYPE_CHECKING:
    from .models import Weights

#: Words for each parameter type, in ``expected ...`` messages.
_TYPE_WORDS = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}
_TRUE, _FALSE = ("1", "true", "yes"), ("0", "false", "no")


@dataclass(frozen=True)
class Parameter:
    """A plugin parameter: its default, why it exists, and the values it
    accepts: its type (that of the default: bool, int, float or str), then
    ``choices``, or the inclusive ``minimum``/``maximum`` of a number.

    ``parse`` reads a ``--param`` string, ``convert`` checks a typed value
    (from an experiment file or Python: a TOML ``"3"`` is a string, ``3.0``
    not an integer); either returns the value or raises ``ParameterError``
    naming the parameter, the value and what is allowed. Plugins are built,
    and so every parameter checked, before any run starts.
    """

    default: Any
    help: str
    choices: tuple[Any, ...] | None = None
    minimum: float | None = None
    maximum: float | None = None

    def __post_init__(self) -> None:
        if type(self.default) not in _TYPE_WORDS:
            raise TypeError(f"a Parameter default must be a bool, int, float or str, got {self.default!r}")

    @property
    def value_type(self) -> type:
        return type(self.default)

    @property
    def type_name(self) -> str:
        return self.value_type.__name__

    def describe(self) -> str:
        """The accepted values in words: ``one of a, b`` or ``0 to 10``."""
        if self.choices is not None:
            return "one of " + ", ".join(str(c) for c in self.choices)
        if self.minimum is not None or self.maximum is not None:
            low = "-inf" if self.minimum is None else f"{self.minimum:g}"
            high = "inf" if self.maximum is None else f"{self.maximum:g}"
            return f"{low} to {high}"
        return "any " + self.type_name

    def expected(self) -> str:
        """What a value must be, in words: its type, then its choices or range."""
        kind = _TYPE_WORDS[self.value_type]
        if self.choices is not None:
            return self.describe()
        if self.minimum is not None and self.maximum is not None:
            return f"{kind} from {self.minimum:g} to {self.maximum:g}"
        if self.minimum is not None:
            return f"{kind} of at least {self.minimum:g}"
        if self.maximum is not None:
            return f"{kind} of at most {self.maximum:g}"
        return kind

    def convert(self, name: str, raw: Any) -> Any:
        """``raw`` checked: it must have the parameter's type already (an int
        is taken for a float; a bool is not an int; NaN is not a number), then
        be one of the choices or in the range. Errors show the value as Python
        writes it (a string plain only for a string parameter)."""
        value = self._typed(raw)
        in_range = value is not None and (self.minimum is None or value >= self.minimum)
        in_range = in_range and (self.maximum is None or value <= self.maximum)
        if not in_range or (self.choices is not None and value not in self.choices):
            plain = raw if isinstance(raw, str) and self.value_type is str else None
            raise ParameterError(name, raw, self.expected(), plain)
        return value

    def parse(self, name: str, text: str) -> Any:
        """A command-line string (``--param NAME=TEXT``) as the parameter's type, checked."""
        value = text if self.value_type is str else _parse(self.value_type, text.strip())
        try:
            return self.convert(name, text if value is None else value)
        except ParameterError:
            raise ParameterError(name, text, self.expected(), shown=text) from None

    def _typed(self, raw: Any) -> Any:
        """``raw`` as this parameter's type, or None when it is not one."""
        kind = self.value_type
        if kind is float and isinstance(raw, int) and not isinstance(raw, bool):
            return float(raw)
        if type(raw) is not kind or (isinstance(raw, float) and math.isnan(raw)):
            return None
        return raw


def _parse(kind: type, text: str) -> Any:
    """A command-line string as ``kind`` (bool, int or float), or None."""
    if kind is bool:
        lowered = text.lower()
        return True if lowered in _TRUE else False if lowered in _FALSE else None
    try:
        value = kind(text)
    except (ValueError, OverflowError):
        return None
    return None if kind is float and math.isnan(value) else value


def parse_texts(parameters: dict[str, Parameter], texts: dict[str, str]) -> dict[str, Any]:
    """``--param`` strings as typed values, each by its parameter (unknown
    names are kept as given, for ``resolve`` to refuse with the known ones)."""
    return {key: parameters[key].parse(key, text) if key in parameters else text for key, text in texts.items()}


def resolve(owner: str, parameters: dict[str, Parameter], given: dict[str, Any]) -> dict[str, Any]:
    """Every parameter's value: the given ones converted, the rest defaulted.
    An unknown name or a value a parameter refuses is one ``HarnessError``."""
    unknown = sorted(set(given) - set(parameters))
    if unknown:
        known = ", ".join(sorted(parameters)) or "none"
        raise HarnessError(f"{owner}: unknown parameter {unknown[0]!r} (known: {known})")
    return {key: spec.convert(key, given[key]) if key in given else spec.default for key, spec in parameters.items()}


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
    #: Parameters the plugin accepts, each with its type, range and choices:
    #: a solver's through ``--param KEY=VALUE`` and experiment files, an
    #: executor's as its options. ``harness plugins NAME`` lists them.
    parameters: ClassVar[dict[str, Parameter]] = {}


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
    #: True for methods planning with every agent's state (CBS, PP): tables may
    #: show them as "full information" while still reporting the measured IU.
    central: ClassVar[bool] = False
    #: What the solver puts into ``context.stats``; ``harness plugins NAME``
    #: lists them and the results frame flattens them into ``stat.*`` columns.
    statistics: ClassVar[tuple[Statistic, ...]] = ()
    #: Meters (by name) that measure every run of this solver besides the
    #: always-on ones: learned methods ask for ``fov`` and ``messages``.
    meters: ClassVar[tuple[str, ...]] = ()

    def __init__(self, **params: Any) -> None:
        self.params = resolve(f"solver {self.name}", self.parameters, params)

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
    #: True: measures every run. False: only the runs it is asked for
    #: (``--meter``, an experiment's ``meters``, a solver's ``meters``).
    always: ClassVar[bool] = True

    def __init__(self, **params: Any) -> None:
        self.params = resolve(f"meter {self.name}", self.parameters, params)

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


@dataclass(frozen=True)
class RobotProgress:
    """One robot during a lockstep step, as a live view shows it."""

    name: str
    target: Cell  # the cell this step ends on
    phase: str  # what it is doing: rotate, settle, drive, done (a wait step is done at once)
    heard: bool  # its synchronisation message for this step was heard
    x: float  # world pose (m, m, degrees) from its last odometry
    y: float
    yaw_deg: float


@dataclass(frozen=True)
class Progress:
    """Where a lockstep execution stands: the step, every robot, and whom the barrier still waits for."""

    step: int
    steps: int
    elapsed_s: float  # the robots' clock since the first step began
    robots: tuple[RobotProgress, ...]

    @property
    def waiting_for(self) -> tuple[str, ...]:
        return tuple(robot.name for robot in self.robots if not robot.heard)


class Executor(Plugin):
    """Carries a validated plan out, step by step, on robots or a simulator.

    Its ``parameters`` are the options ``execute`` is given, checked with
    ``options`` before anything moves. ``watch``, when set (``harness
    execute``'s live view), is called with a ``Progress`` whenever a robot's
    phase changes or a robot is heard; an executor without robots to watch
    may ignore it.
    """

    watch: Callable[[Progress], None] | None = None

    @classmethod
    def options(cls, given: dict[str, Any]) -> dict[str, Any]:
        """Every option's value (given ones checked, the rest defaulted), or one ``HarnessError``."""
        return resolve(f"executor {cls.name}", cls.parameters, given)

    @abstractmethod
    def execute(self, instance: Instance, paths: Sequence[Path], options: dict[str, Any]) -> ExecutionReport:
        """Execute ``paths`` in lockstep and report; never modify the plan.
        ``options`` come from ``options()``: every parameter present, typed."""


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
    under the constraints it is sent (the IC-MAPF agent side).

    Its ``parameters`` are checked when it is built; ``statistics`` declares
    the counts ``counts`` reports, which the solver using it stores with the
    run (IC-MAPF: its ``planner`` statistic, one key per count).
    """

    #: The counts ``counts`` returns, each a plain number.
    statistics: ClassVar[tuple[Statistic, ...]] = ()

    def __init__(self, **params: Any) -> None:
        self.params = resolve(f"planner {getattr(self, 'name', type(self).__name__)}", self.parameters, params)

    @abstractmethod
    def plan(self, grid: GridMap, request: PlanRequest, deadline: float | None) -> list[Cell] | None:
        """A path from ``request.start`` at ``request.start_time`` to ``request.target``
        (``path[k]`` at time ``start_time + k``) obeying every constraint, or
        ``None``. Raise ``harness.search.DeadlineExceeded`` past ``deadline``."""

    def plan_batch(
        self, grid: GridMap, requests: Sequence[PlanRequest], deadline: float | None
    ) -> list[list[Cell] | None]:
        """What ``plan`` gives for each request, in order. Each request is
        planned from what it holds alone; a planner overrides this only to
        share work between them (one network forward pass for every agent's
        step), never information."""
        return [self.plan(grid, request, deadline) for request in requests]

    def counts(self) -> dict[str, int]:
        """What this planner counted since it was built, keyed by its ``statistics`` names."""
        return {}


@dataclass(frozen=True)
class RolloutState:
    """What the rollout engine hands a policy each step: the map, every agent's
    position and goal (``(n, 2)`` arrays of ``(row, col)``), the step, who is on
    its goal, and each agent's previous action (``harness.rollout.Action``).
    A decentralized policy must only use, for agent ``i``, what lies in its
    view (or record in the ledger what else it reads)."""

    grid: GridMap
    positions: np.ndarray
    goals: np.ndarray
    t: int
    arrived: np.ndarray
    previous_actions: np.ndarray


class Policy(Plugin):
    """A decentralized policy: every step, each agent's action from what it
    observes, for all agents at once (batched). The rollout engine
    (``harness.rollout``) moves the agents and records in the ledger what each
    senses inside its view of ``radius``; a policy records its messages
    (kind ``message``: one item per message an agent receives, a request and a
    reply two) and any information it reads beyond the view (kind ``global``).
    """

    #: The view radius: an agent senses the ``(2r+1) x (2r+1)`` box around it.
    radius: ClassVar[int] = 4
    #: The method's published checkpoint (``harness models``), if it has one.
    weights: ClassVar[Weights | None] = None

    def __init__(self, **params: Any) -> None:
        self.params = resolve(f"policy {self.name}", self.parameters, params)

    def reset(self, instance: Instance, seed: int) -> None:  # noqa: B027  # optional: stateless policies need none
        """Start an episode (load networks, precompute distance maps); nothing by default."""

    @abstractmethod
    def act(self, state: RolloutState, ledger: InformationLedger) -> np.ndarray:
        """Every agent's action, ``(n,)`` integer codes of ``harness.rollout.Action``."""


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
