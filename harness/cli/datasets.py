"""``harness datasets list|info NAME|fetch NAME [--from URL|DIR]``."""

from __future__ import annotations

import json

import click
from rich.console import Console
from rich.table import Table

from .. import plugins


@click.group("datasets")
def command() -> None:
    """List, describe and download datasets."""


@command.command("list")
def list_datasets() -> None:
    """Every registered dataset."""
    out = Table()
    for heading in ("dataset", "description"):
        out.add_column(heading)
    for name, cls in sorted(plugins.DATASETS.all().items()):
        out.add_row(name, cls().description)
    Console().print(out)


@command.command("info")
@click.argument("name")
def info(name: str) -> None:
    """What NAME holds and where it lives, as JSON."""
    click.echo(json.dumps(plugins.DATASETS.get(name)().info(), indent=2))


@command.command("fetch")
@click.argument("name")
@click.option("--from", "source", help="Base URL (http://, https://, file://) or a directory holding the archives.")
def fetch(name: str, source: str | None) -> None:
    """Download NAME into the data cache (HARNESS_DATA_DIR)."""
    click.echo(plugins.DATASETS.get(name)().fetch(source))
