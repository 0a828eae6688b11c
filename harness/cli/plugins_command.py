"""``harness plugins``: what is loaded, where it came from, which hooks it implements."""

from __future__ import annotations

import json
from dataclasses import asdict

import click
from rich.console import Console
from rich.table import Table

from .. import plugins


@click.command("plugins")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
def command(as_json: bool) -> None:
    """List plugins: name, version, built-in or external, what each provides."""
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
