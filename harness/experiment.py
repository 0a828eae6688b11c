"""Experiment files: which instances, which solvers with which limits, how often.

An experiment is a TOML file (``experiments/`` has ready ones; the fields are
documented in ``experiments/README.md``). Loading checks every field and names
the file and field of the first mistake, so a sweep never starts half-right.
Expanding it gives the runs: one per (solver, instance, repetition).
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import limits, plugins
from .errors import HarnessError, ParameterError
from .interfaces import Dataset, Solver, parse_texts
from .metering import MeterSpec, meter_spec, meters, split_meter
from .model import Instance
from .results.store import RunKey
from .selection import Selection, instances, parse_list


@dataclass(frozen=True)
class InstanceBlock:
    map: str
    agents: tuple[int, ...]
    scen_type: str = "random"
    scenarios: tuple[int, ...] | None = None  # scenario files by number, or
    generate: int | None = None  # this many seeded instances from ``seed`` on
    seed: int = 1


@dataclass(frozen=True)
class MeterRequest:
    """A meter an experiment asks for: ``"fov"``, ``"fov:radius=5"`` (``texts``:
    values as on the command line) or ``{name = "fov", radius = 5}`` (typed);
    ``field`` names it in messages (``meters[1]``). Checked against the
    registered meters when the runs are made (``jobs``)."""

    name: str
    params: dict[str, Any]
    field: str
    texts: bool = False


@dataclass(frozen=True)
class SolverEntry:
    solver: str
    label: str
    time_limit: float
    params: dict[str, Any] = field(default_factory=dict)
    max_agents: int | None = None  # larger instances are not run (the paper stops CBS early)
    meters: tuple[MeterRequest, ...] = ()  # besides the experiment's


@dataclass(frozen=True)
class Experiment:
    path: Path
    name: str
    dataset: str
    blocks: tuple[InstanceBlock, ...]
    solvers: tuple[SolverEntry, ...]
    repetitions: int = 1
    memory_limit_mb: int | None = 8192
    description: str = ""
    meters: tuple[MeterRequest, ...] = ()  # for every solver


@dataclass(frozen=True)
class Job:
    """One run to make: everything a worker needs, and the key it is stored under."""

    key: RunKey
    solver_cls: type[Solver]
    params: dict[str, Any]
    instance: Instance
    time_limit: float
    memory_limit_mb: int | None
    seed: int
    label: str
    #: Every meter of the run: always-on, the solver's and the experiment's (``metering.meters``).
    meters: tuple[MeterSpec, ...] = ()


#: The most repetitions of each run, and instances generated per block.
MAX_REPETITIONS = 10_000
MAX_GENERATED = 100_000

TOP = {"name", "description", "dataset", "repetitions", "memory_limit_mb", "instances", "solvers", "meters"}
BLOCK = {"map", "agents", "scen_type", "scenarios", "generate", "seed"}
SOLVER = {"solver", "label", "time_limit", "params", "max_agents", "meters"}


def load(path: str | Path) -> Experiment:
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise HarnessError(f"{path}: no such experiment file") from None
    except (OSError, UnicodeDecodeError) as error:
        raise HarnessError(f"{path}: cannot be read ({error})") from None
    except tomllib.TOMLDecodeError as error:
        raise HarnessError(f"{path}: not valid TOML ({error})") from None
    where = _Where(path)
    where.unknown(data, TOP, "")
    blocks = data.get("instances")
    if not isinstance(blocks, list) or not blocks:
        raise where.error("instances", "needs at least one [[instances]] table")
    solvers = data.get("solvers")
    if not isinstance(solvers, list) or not solvers:
        raise where.error("solvers", "needs at least one [[solvers]] table")
    memory = where.check(data, "memory_limit_mb", "", limits.memory_limit, 8192)
    experiment = Experiment(
        path=path,
        name=where.text(data, "name", "", path.stem),
        description=where.text(data, "description", "", ""),
        dataset=where.text(data, "dataset", "", "movingai"),
        repetitions=where.check(data, "repetitions", "", limits.count, 1, MAX_REPETITIONS, "repetitions"),
        memory_limit_mb=memory,
        blocks=tuple(_block(where, b, f"instances[{i}].") for i, b in enumerate(blocks)),
        solvers=tuple(_solver(where, s, f"solvers[{i}].") for i, s in enumerate(solvers)),
        meters=_meters(where, data, ""),
    )
    labels = [s.label for s in experiment.solvers]
    if len(set(labels)) != len(labels):
        duplicate = next(label for label in labels if labels.count(label) > 1)
        raise where.error("solvers", f"two entries are labelled {duplicate!r}; give each a distinct label")
    return experiment


def _block(where: _Where, data: Any, prefix: str) -> InstanceBlock:
    if not isinstance(data, dict):
        raise where.error(prefix.rstrip("."), "must be a table")
    where.unknown(data, BLOCK, prefix)
    if "map" not in data:
        raise where.error(prefix + "map", "is required")
    if "scenarios" in data and "generate" in data:
        raise where.error(prefix + "generate", "give either scenarios or generate, not both")
    scen_type = where.text(data, "scen_type", prefix, "random")
    if scen_type not in ("random", "even"):
        raise where.error(prefix + "scen_type", f"must be 'random' or 'even', got {scen_type!r}")
    generate = where.check(data, "generate", prefix, limits.count, None, MAX_GENERATED, "instances")
    return InstanceBlock(
        map=where.text(data, "map", prefix, ""),
        agents=where.counts(data, "agents", prefix),
        scen_type=scen_type,
        scenarios=where.counts(data, "scenarios", prefix) if "scenarios" in data else (None if generate else (1,)),
        generate=generate,
        seed=where.check(data, "seed", prefix, limits.seed, 1),
    )


def _solver(where: _Where, data: Any, prefix: str) -> SolverEntry:
    if not isinstance(data, dict):
        raise where.error(prefix.rstrip("."), "must be a table")
    where.unknown(data, SOLVER, prefix)
    name = where.text(data, "solver", prefix, "")
    if not name:
        raise where.error(prefix + "solver", "is required (a solver plugin name, see `harness plugins`)")
    if "time_limit" not in data:
        raise where.error(prefix + "time_limit", "is required (seconds per run)")
    limit = where.check(data, "time_limit", prefix, limits.time_limit, None)
    params = data.get("params", {})
    if not isinstance(params, dict):
        raise where.error(prefix + "params", "must be a table of solver parameters")
    return SolverEntry(
        name,
        where.text(data, "label", prefix, name),
        limit,
        dict(params),
        where.integer(data, "max_agents", prefix, None, minimum=1),
        _meters(where, data, prefix),
    )


def _meters(where: _Where, data: dict[str, Any], prefix: str) -> tuple[MeterRequest, ...]:
    """The ``meters`` list: names (``"fov"``, ``"fov:radius=5"``) or tables (``{name = "fov", radius = 5}``)."""
    entries = data.get("meters", [])
    if not isinstance(entries, list):
        raise where.error(prefix + "meters", 'must be a list of meters like ["fov", {name = "fov", radius = 5}]')
    requests = [_meter_request(where, entry, f"{prefix}meters[{i}]") for i, entry in enumerate(entries)]
    names = [request.name for request in requests]
    twice = next((name for name in names if names.count(name) > 1), None)
    if twice is not None:
        raise where.error(prefix + "meters", f"meter {twice} is given twice; give each meter once")
    return tuple(requests)


def _meter_request(where: _Where, entry: Any, name: str) -> MeterRequest:
    if isinstance(entry, str):
        try:
            meter, texts = split_meter(entry)
        except ValueError as error:
            raise where.error(name, f"{entry!r}: {error}") from None
        return MeterRequest(meter, texts, name, texts=True)
    if isinstance(entry, dict) and isinstance(entry.get("name"), str):
        return MeterRequest(entry["name"], {k: v for k, v in entry.items() if k != "name"}, name)
    raise where.error(name, f'must be a meter name or a table like {{name = "fov", radius = 5}}, got {entry!r}')


class _Where:
    """Field checks that name the file and the field."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def error(self, name: str, problem: str) -> HarnessError:
        return HarnessError(f"{self.path}: {name}: {problem}")

    def unknown(self, data: dict[str, Any], known: set[str], prefix: str) -> None:
        for key in data:
            if key not in known:
                shown = key if key.isprintable() else repr(key)
                raise self.error(prefix + shown, f"unknown field (known: {', '.join(sorted(known))})")

    def text(self, data: dict[str, Any], key: str, prefix: str, default: str) -> str:
        value = data.get(key, default)
        if not isinstance(value, str):
            raise self.error(prefix + key, f"must be a string, got {value!r}")
        return value

    def check(
        self, data: dict[str, Any], key: str, prefix: str, check: Callable[..., Any], default: Any, *args: Any
    ) -> Any:
        """``check`` (from ``harness.limits``) on the field's value, or the default when absent."""
        if key not in data:
            return default
        try:
            return check(data[key], *args)
        except HarnessError as error:
            raise self.error(prefix + key, str(error)) from None

    def integer(self, data: dict[str, Any], key: str, prefix: str, default: int | None, minimum: int) -> Any:
        value = data.get(key, default)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.error(prefix + key, f"must be an integer of at least {minimum}, got {value!r}")
        return value

    def counts(self, data: dict[str, Any], key: str, prefix: str) -> tuple[int, ...]:
        value = data.get(key)
        if isinstance(value, str):
            try:
                values = parse_list(prefix + key, value)
            except HarnessError as error:
                raise self.error(prefix + key, str(error).removeprefix(f"{prefix}{key} {value!r}: ")) from None
        elif isinstance(value, list) and value and all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            values = value
        else:
            raise self.error(prefix + key, f"must be a list of integers or a range like '10:100:10', got {value!r}")
        if not values or min(values) < 1:
            raise self.error(prefix + key, f"values must be at least 1, got {value!r}")
        return tuple(values)


def jobs(experiment: Experiment, notify: Callable[[str], None] = lambda line: None) -> list[Job]:
    """Every run of the experiment, solvers' parameters and instances checked up front."""
    try:
        source: Dataset = plugins.DATASETS.get(experiment.dataset)(notify=notify)
    except HarnessError as error:
        raise HarnessError(f"{experiment.path}: dataset: {error}") from None
    chosen: list[Instance] = []
    for i, block in enumerate(experiment.blocks):
        selection = Selection(
            [block.map], list(block.agents), block.scen_type, block.scenarios, block.generate, block.seed
        )
        try:
            chosen.extend(instances(source, selection, notify))
        except HarnessError as error:
            raise HarnessError(f"{experiment.path}: instances[{i}]: {error}") from None
    result: list[Job] = []
    for i, entry in enumerate(experiment.solvers):
        try:
            solver_cls = plugins.SOLVERS.get(entry.solver)
            params = solver_cls(**entry.params).params
        except ParameterError as error:
            field = f"solvers[{i}].params.{error.name}"
            raise HarnessError(f"{experiment.path}: {field}: {error.value!r}: expected {error.expected}") from None
        except HarnessError as error:
            raise HarnessError(f"{experiment.path}: solvers[{i}]: {error}") from None
        metering = _job_meters(experiment, entry, solver_cls, i)
        for instance in chosen:
            if entry.max_agents is not None and instance.agents > entry.max_agents:
                continue
            for seed in range(experiment.repetitions):
                key = RunKey(
                    solver_cls.name,
                    solver_cls.version,
                    params,
                    instance.provenance,
                    entry.time_limit,
                    seed,
                    experiment.memory_limit_mb,
                )
                result.append(
                    Job(
                        key,
                        solver_cls,
                        params,
                        instance,
                        entry.time_limit,
                        experiment.memory_limit_mb,
                        seed,
                        entry.label,
                        metering,
                    )
                )
    return result


def _job_meters(experiment: Experiment, entry: SolverEntry, solver_cls: type[Solver], i: int) -> tuple[MeterSpec, ...]:
    """The meters of one solver entry's runs: the experiment's and the entry's
    (whose parameters win) besides the always-on ones and the solver's."""
    requested = {request.name: request for request in (*experiment.meters, *entry.meters)}
    specs = [_meter(experiment.path, request) for request in requested.values()]
    try:
        return meters(solver_cls, specs)
    except HarnessError as error:
        raise HarnessError(f"{experiment.path}: solvers[{i}]: {error}") from None


def _meter(path: Path, request: MeterRequest) -> MeterSpec:
    """``request`` checked against the registered meter, or one line naming the field."""
    try:
        meter_cls = plugins.METERS.get(request.name)
        given = parse_texts(meter_cls.parameters, request.params) if request.texts else request.params
        return meter_spec(request.name, given)
    except ParameterError as error:
        shown = error.value if request.texts else repr(error.value)
        raise HarnessError(f"{path}: {request.field}.{error.name}: {shown}: expected {error.expected}") from None
    except HarnessError as error:
        raise HarnessError(f"{path}: {request.field}: {error}") from None
