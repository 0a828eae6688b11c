"""``harness plot``: the paper's figures from a results file, as PNG and SVG."""

from __future__ import annotations

from pathlib import Path

import click

from ..plots import plot_all
from ..stored import open_results


@click.command("plot")
@click.argument("results", type=click.Path(dir_okay=False))
@click.option("--out", required=True, help="Folder for results.png/.svg and strategy-usage.png/.svg.")
def command(results: str, out: str) -> None:
    """Plot SR, MS, IU and runtime against agent count per map, and strategy usage."""
    with open_results(results) as store:
        runs = list(store.runs())
    for path in plot_all(runs, Path(out)):
        click.echo(f"Wrote {path}", err=True)
