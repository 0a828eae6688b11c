"""``harness models list|fetch NAME [--from PATH_OR_URL]``: learned methods' published weights."""

from __future__ import annotations

import json
from typing import Any

import click

from .. import models


@click.group("models")
def command() -> None:
    """List and download the published weights of learned methods."""


@command.command("list")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
def list_models(as_json: bool) -> None:
    """Every declared checkpoint: file, size, licence, source, whether it is
    fetched, and its SHA-256 (the fetched file's, else the published one)."""
    rows = [_row(weights) for _, weights in sorted(models.declared().items())]
    if as_json:
        click.echo(json.dumps(rows, indent=2))
        return
    if not rows:
        click.echo("No learned method declares weights (install mapf-harness[learned]).")
    for row in rows:
        click.echo(f"{row['name']}  {'fetched' if row['fetched'] else 'not fetched'}")
        size = "size unknown" if row["size"] is None else f"{row['size']:,} bytes"
        click.echo(f"  file     {row['file']} ({size})")
        for key in ("licence", "source", "sha256"):
            click.echo(f"  {key:<8} {row[key] or 'unknown'}")
        if row["fetched"]:
            click.echo(f"  path     {row['path']}")


def _row(weights: models.Weights) -> dict[str, Any]:
    done = models.record(weights)
    source = weights.url or f"none: {weights.manual}"
    return {
        "name": weights.method,
        "file": weights.file,
        "size": done["size"] if done else weights.size,
        "licence": weights.licence,
        "source": done["source"] if done else source,
        "fetched": done is not None,
        "sha256": done["sha256"] if done else weights.sha256,
        "path": str(models.cache_folder(weights) / weights.file) if done else None,
    }


@command.command("fetch")
@click.argument("name")
@click.option(
    "--from",
    "source",
    help="A directory or file holding the checkpoint, or a base URL (http://, https://, file://) to fetch it from.",
)
def fetch(name: str, source: str | None) -> None:
    """Download NAME's weights into the data cache (HARNESS_DATA_DIR/models/NAME)."""
    weights = models.get(name)
    done = models.fetch_weights(weights, source, notify=lambda line: click.echo(line, err=True))
    click.echo(f"Fetched {name}: {models.cache_folder(weights) / weights.file} (sha256 {done['sha256']})")
