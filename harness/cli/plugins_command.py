"""``harness plugins [NAME]``: what is loaded, where it came from, which hooks
it implements; with NAME, one plugin class's parameters and declared numbers."""

from __future__ import annotations

import json
import sys
from dataclasses import asdict
from typing import Any

import click
from rich.console import Console
from rich.table import Table

from .. import plugins
from ..interfaces import Meter, Planner, Plugin, Solver, Statistic


@click.command("plugins")
@click.argument("name", required=False)
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
def command(name: str | None, as_json: bool) -> None:
    """List plugins: name, version, built-in or external, what each provides.

    With NAME (a solver, meter, executor, dataset or planner), show its
    parameters (type, default, accepted values, help) and the statistics or
    figures it declares.
    """
    if name is not None:
        _describe(name, as_json)
        return
    records = plugins.records()
    if as_json:
        click.echo(json.dumps([asdict(r) for r in records], indent=2))
        return
    out = Table()
    for heading in ("plugin", "version", "origin", "provides", "hooks", "status"):
        out.add_column(heading)
    for r in records:
        origin = "built-in" if r.builtin else f"external ({r.distribution})"
        out.add_row(r.name, r.version, origin, "\n".join(r.provides), "\n".join(r.hooks), r.status)
    Console().print(out)


def description(cls: type[Plugin], kind: str) -> dict[str, Any]:
    """What ``harness plugins NAME --json`` prints for one plugin class."""
    doc = (cls.__doc__ or sys.modules[cls.__module__].__doc__ or "").strip().split("\n\n")[0]
    entry: dict[str, Any] = {"name": cls.name, "kind": kind, "summary": " ".join(doc.split())}
    entry["parameters"] = {
        key: {"type": p.type_name, "default": p.default, "accepts": p.describe(), "help": p.help}
        for key, p in cls.parameters.items()
    }
    if issubclass(cls, Solver):
        entry["version"] = cls.version
        entry["statistics"] = [_declared(s) for s in cls.statistics]
    if issubclass(cls, Planner):
        entry["statistics"] = [_declared(s) for s in cls.statistics]
    if issubclass(cls, Meter):
        entry["figures"] = [_declared(s) for s in cls.figures]
    missing = plugins.missing_requirements(cls)
    entry["status"] = f"unavailable: needs {', '.join(missing)}" if missing else "available"
    return entry


def _declared(statistic: Statistic) -> dict[str, Any]:
    return {
        "name": statistic.name,
        "label": statistic.heading,
        "help": statistic.help,
        "breakdown": statistic.breakdown,
        "order": list(statistic.order),
    }


def _describe(name: str, as_json: bool) -> None:
    kind, cls = plugins.find(name)
    entry = description(cls, kind.name)
    if as_json:
        click.echo(json.dumps(entry, indent=2, default=str))
        return
    click.echo(f"{kind.name} {entry['name']}: {entry['summary']} ({entry['status']})")
    if entry.get("parameters"):
        table = Table(title="parameters (--param KEY=VALUE)" if kind is plugins.SOLVERS else "parameters")
        for heading in ("parameter", "type", "default", "accepts", "help"):
            table.add_column(heading, overflow="fold")
        for key, p in entry["parameters"].items():
            table.add_row(key, p["type"], str(p["default"]), p["accepts"], p["help"])
        Console().print(table)  # long help folds onto more lines, never cut
    numbers = entry.get("statistics") or entry.get("figures")
    if numbers:
        table = Table(title="statistics" if "statistics" in entry else "figures")
        for heading in ("name", "label", "help"):
            table.add_column(heading, overflow="fold")
        for s in numbers:
            suffix = " (by key" + (": " + ", ".join(s["order"]) if s["order"] else "") + ")" if s["breakdown"] else ""
            table.add_row(s["name"], s["label"], s["help"] + suffix)
        Console().print(table)  # long help folds onto more lines, never cut
