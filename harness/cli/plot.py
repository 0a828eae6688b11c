"""``harness plot``: the paper's figures from a results file, as PNG and SVG."""

from __future__ import annotations

import click

from ..errors import HarnessError
from ..results.declarations import DEFAULT_PANELS
from .output import make_folder


@click.command("plot")
@click.argument("results", type=click.Path(dir_okay=False))
@click.option("--out", required=True, help="Folder for results.png/.svg and strategy-usage.png/.svg.")
@click.option(
    "--metrics",
    default=",".join(DEFAULT_PANELS),
    show_default=True,
    help="Panels of results.png: SR, MS, SOC, runtime and any figure or statistic plugins declare.",
)
def command(results: str, out: str, metrics: str) -> None:
    """Plot SR, MS, IU and runtime against agent count per map, and strategy usage."""
    from ..results.frame import read_results  # pandas: loaded by the commands that need it
    from ..results.plots import plot_all

    panels = tuple(part.strip() for part in metrics.split(",") if part.strip())
    runs = read_results(results)
    folder = make_folder(out)
    try:
        written = plot_all(runs, folder, panels)
    except OSError as error:  # the folder took no new file after all (full, or made read-only meanwhile)
        what = error.filename or "the figures"
        raise HarnessError(f"--out {out}: cannot write {what}: {error.strerror or error}") from None
    for path in written:
        click.echo(f"Wrote {path}", err=True)
