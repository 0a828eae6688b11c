"""The one module that touches pluggy: loading plugins and building registries.

Built-in plugins (in ``plugins/``) are found through the ``harness``
entry-point group exactly like third-party ones; they are "built-in" only
because they come from this distribution. ``HARNESS_LOAD_PLUGINS`` selects the
external ones: unset loads all, an empty string none, ``a,b`` only those
(entry-point or distribution names).
"""

from __future__ import annotations

import importlib.util
import os
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any, TypeVar

import pluggy

from . import hookspecs
from .errors import HarnessError, PluginUnavailable
from .interfaces import Dataset, Executor, Meter, Planner, Plugin, Solver

ENTRY_POINT_GROUP = "harness"
DISTRIBUTION = "mapf-harness"

pm = pluggy.PluginManager("harness")
pm.add_hookspecs(hookspecs)

P = TypeVar("P", bound=Plugin)


@dataclass
class PluginRecord:
    name: str
    distribution: str
    version: str
    builtin: bool
    status: str = "loaded"  # or "unavailable: <reason>"
    hooks: list[str] = field(default_factory=list)
    provides: list[str] = field(default_factory=list)


_records: dict[str, PluginRecord] = {}
_loaded = False


def _wanted() -> set[str] | None:
    raw = os.environ.get("HARNESS_LOAD_PLUGINS")
    if raw is None:
        return None
    return {part.strip() for part in raw.split(",") if part.strip()}


def load() -> None:
    """Import every enabled entry point once; a misspelt hookimpl fails loudly."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    wanted = _wanted()
    for point in entry_points(group=ENTRY_POINT_GROUP):
        dist = point.dist
        dist_name = dist.name if dist is not None else "unknown"
        builtin = dist_name == DISTRIBUTION
        if not builtin and wanted is not None and not ({point.name, dist_name} & wanted):
            continue
        record = PluginRecord(point.name, dist_name, dist.version if dist else "?", builtin)
        _records[point.name] = record
        try:
            module = point.load()
        except ImportError as error:
            record.status = f"unavailable: {error}"
            continue
        record.version = str(getattr(module, "__version__", record.version))
        if pm.is_registered(module):
            continue
        pm.register(module, name=point.name)
    pm.check_pending()


def register_plugin(plugin: object, name: str) -> None:
    """Register an in-process plugin object (tests, notebooks)."""
    load()
    pm.register(plugin, name=name)
    pm.check_pending()
    _records[name] = PluginRecord(name, "in-process", "-", False)


def unregister_plugin(name: str) -> None:
    plugin = pm.get_plugin(name)
    if plugin is not None:
        pm.unregister(plugin)
    _records.pop(name, None)


def _collect(hook_name: str, base: type[P]) -> dict[str, tuple[type[P], str]]:
    load()
    found: dict[str, tuple[type[P], str]] = {}
    caller = getattr(pm.hook, hook_name)
    for impl in caller.get_hookimpls():

        def register(cls: type[P], _owner: str = impl.plugin_name) -> None:
            if not (isinstance(cls, type) and issubclass(cls, base)):
                raise HarnessError(f"plugin {_owner}: {cls!r} is not a subclass of harness.{base.__name__}")
            name = getattr(cls, "name", None)
            if not isinstance(name, str) or not name:
                raise HarnessError(f"plugin {_owner}: {cls.__qualname__} has no name attribute")
            if name in found:
                other = found[name][0]
                raise HarnessError(
                    f"{base.__name__.lower()} name {name!r} is registered twice: "
                    f"{other.__module__}.{other.__qualname__} and {cls.__module__}.{cls.__qualname__}"
                )
            found[name] = (cls, _owner)

        impl.function(register=register)
    return found


def solvers() -> dict[str, type[Solver]]:
    return {name: cls for name, (cls, _) in _collect("register_solvers", Solver).items()}


def meters() -> dict[str, type[Meter]]:
    return {name: cls for name, (cls, _) in _collect("register_meters", Meter).items()}


def executors() -> dict[str, type[Executor]]:
    return {name: cls for name, (cls, _) in _collect("register_executors", Executor).items()}


def datasets() -> dict[str, type[Dataset]]:
    return {name: cls for name, (cls, _) in _collect("register_datasets", Dataset).items()}


def planners() -> dict[str, type[Planner]]:
    return {name: cls for name, (cls, _) in _collect("register_planners", Planner).items()}


def missing_requirements(cls: type[Plugin]) -> list[str]:
    return [module for module in cls.requires if importlib.util.find_spec(module) is None]


def _pick(kind: str, table: dict[str, type[P]], name: str) -> type[P]:
    cls = table.get(name)
    if cls is None:
        available = ", ".join(sorted(table)) or "none"
        raise HarnessError(f"unknown {kind} {name!r} (available: {available})")
    missing = missing_requirements(cls)
    if missing:
        raise PluginUnavailable(f"{kind} {name} is unavailable: needs {', '.join(missing)}, which is not installed")
    return cls


def get_solver(name: str) -> type[Solver]:
    return _pick("solver", solvers(), name)


def get_dataset(name: str) -> type[Dataset]:
    return _pick("dataset", datasets(), name)


def get_executor(name: str) -> type[Executor]:
    return _pick("executor", executors(), name)


def get_planner(name: str) -> type[Planner]:
    return _pick("planner", planners(), name)


def add_commands(cli: Any) -> None:
    load()
    pm.hook.register_commands(cli=cli)


def records() -> list[PluginRecord]:
    """What is loaded, for ``harness plugins``: one record per plugin."""
    load()
    provided: dict[str, list[str]] = {}
    kinds: list[tuple[str, str, type[Plugin]]] = [
        ("solver", "register_solvers", Solver),
        ("meter", "register_meters", Meter),
        ("executor", "register_executors", Executor),
        ("dataset", "register_datasets", Dataset),
        ("planner", "register_planners", Planner),
    ]
    for kind, hook, base in kinds:
        for name, (cls, owner) in _collect(hook, base).items():
            missing = missing_requirements(cls)
            label = f"{kind} {name}" + (f" (unavailable: needs {', '.join(missing)})" if missing else "")
            provided.setdefault(owner, []).append(label)
    result = []
    for name, record in sorted(_records.items()):
        plugin = pm.get_plugin(name)
        if plugin is not None:
            callers = pm.get_hookcallers(plugin) or []
            record.hooks = sorted(caller.name for caller in callers)
        record.provides = provided.get(name, [])
        result.append(record)
    return result

