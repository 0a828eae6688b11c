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
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import Any, Generic, TypeVar

import pluggy

from . import hookspecs
from .errors import HarnessError, PluginUnavailable
from .interfaces import Dataset, Executor, Meter, Planner, Plugin, Policy, Solver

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
    status: str = "loaded"  # or "unavailable: <reason>", or "failed: <what raised>"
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
        except Exception as error:  # a broken plugin is listed, and every other command keeps working
            record.status = f"failed: {_described(error)} while importing {point.value}"
            continue
        record.version = str(getattr(module, "__version__", record.version))
        if not pm.is_registered(module):
            _register_checked(module, record)


def _register_checked(module: object, record: PluginRecord) -> None:
    """Register an entry point's module; one whose hooks do not match a hook
    specification (a misspelt name, a wrong argument) is unregistered again and
    its record says why."""
    pm.register(module, name=record.name)
    try:
        pm.check_pending()
    except pluggy.PluginValidationError as error:
        pm.unregister(module)
        record.status = f"failed: {error}"


def _described(error: BaseException) -> str:
    """An exception in one line: its type and its first line."""
    first = str(error).strip().splitlines()
    return f"{type(error).__name__}: {first[0]}" if first else type(error).__name__


def failed() -> dict[str, str]:
    """Plugins that failed to load or to register their classes, with why."""
    load()
    return {name: r.status for name, r in _records.items() if r.status.startswith("failed")}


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


class Kind(Generic[P]):
    """One plugin kind: its name, the hook that registers it and its base class.

    ``KINDS`` lists every kind; ``harness plugins``, ``get`` and ``all`` read
    it, so a new kind is one ``Kind`` here (and its hook in ``hookspecs``).
    """

    def __init__(self, name: str, hook: str, base: type) -> None:
        self.name, self.hook, self.base = name, hook, base

    def registered(self) -> dict[str, tuple[type[P], str]]:
        """Every registered class by name, with the plugin that registered it."""
        load()
        found: dict[str, tuple[type[P], str]] = {}
        for impl in getattr(pm.hook, self.hook).get_hookimpls():
            register = self._register_into(found, impl.plugin_name)
            _call_hook(impl, self.hook, register=register)
        return found

    def _register_into(self, found: dict[str, tuple[type[P], str]], owner: str) -> Callable[[type[P]], None]:
        def register(cls: type[P]) -> None:
            if not (isinstance(cls, type) and issubclass(cls, self.base)):
                raise HarnessError(f"plugin {owner}: {cls!r} is not a subclass of harness.{self.base.__name__}")
            name = getattr(cls, "name", None)
            if not isinstance(name, str) or not name:
                raise HarnessError(f"plugin {owner}: {cls.__qualname__} has no name attribute")
            if name in found:
                other = found[name][0]
                raise HarnessError(
                    f"{self.name} name {name!r} is registered twice: "
                    f"{other.__module__}.{other.__qualname__} and {cls.__module__}.{cls.__qualname__}"
                )
            found[name] = (cls, owner)

        return register

    def all(self) -> dict[str, type[P]]:
        """Every registered class by name (available or not)."""
        return {name: cls for name, (cls, _) in self.registered().items()}

    def available(self) -> dict[str, type[P]]:
        """The registered classes whose optional requirements are installed."""
        return {name: cls for name, cls in self.all().items() if not missing_requirements(cls)}

    def get(self, name: str) -> type[P]:
        """The class called ``name``; one clear error if unknown or unavailable."""
        table = self.all()
        cls = table.get(name)
        if cls is None:
            available = ", ".join(sorted(table)) or "none"
            broken = ", ".join(sorted(failed()))
            hint = f"; failed to load: {broken} (see `harness plugins`)" if broken else ""
            raise HarnessError(f"unknown {self.name} {name!r} (available: {available}){hint}")
        missing = missing_requirements(cls)
        if missing:
            raise PluginUnavailable(
                f"{self.name} {name} is unavailable: needs {', '.join(missing)}, which is not installed"
            )
        return cls


SOLVERS: Kind[Solver] = Kind("solver", "register_solvers", Solver)
METERS: Kind[Meter] = Kind("meter", "register_meters", Meter)
EXECUTORS: Kind[Executor] = Kind("executor", "register_executors", Executor)
DATASETS: Kind[Dataset] = Kind("dataset", "register_datasets", Dataset)
PLANNERS: Kind[Planner] = Kind("planner", "register_planners", Planner)
POLICIES: Kind[Policy] = Kind("policy", "register_policies", Policy)
KINDS: tuple[Kind[Any], ...] = (SOLVERS, METERS, EXECUTORS, DATASETS, PLANNERS, POLICIES)


def missing_requirements(cls: type[Plugin]) -> list[str]:
    """The optional modules ``cls.requires`` names that are not installed."""
    return [module for module in cls.requires if importlib.util.find_spec(module) is None]


def find(name: str) -> tuple[Kind[Any], type[Plugin]]:
    """The plugin class called ``name`` in any kind (``harness plugins NAME``)."""
    for kind in KINDS:
        cls = kind.all().get(name)
        if cls is not None:
            return kind, cls
    known = sorted({n for kind in KINDS for n in kind.all()})
    raise HarnessError(f"no plugin class called {name!r} (known: {', '.join(known)})")


def _call_hook(impl: Any, hook: str, **kwargs: Any) -> None:
    """Call one plugin's hook implementation. A ``HarnessError`` (a name
    registered twice) stops the command; anything else is the plugin's bug:
    its record says what raised and the other plugins go on."""
    try:
        impl.function(**kwargs)
    except HarnessError:
        raise
    except Exception as error:
        record = _records.get(impl.plugin_name)
        if record is not None:
            record.status = f"failed: {_described(error)} in {hook}"


def add_commands(cli: Any) -> None:
    load()
    for impl in pm.hook.register_commands.get_hookimpls():
        _call_hook(impl, "register_commands", cli=cli)


def records() -> list[PluginRecord]:
    """What is loaded, for ``harness plugins``: one record per plugin."""
    load()
    provided: dict[str, list[str]] = {}
    for kind in KINDS:
        for name, (cls, owner) in kind.registered().items():
            missing = missing_requirements(cls)
            label = f"{kind.name} {name}" + (f" (unavailable: needs {', '.join(missing)})" if missing else "")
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
