"""``harness table``: the paper-style table of a results file."""

from __future__ import annotations

import click

from ..errors import HarnessError
from .output import print_table


def _split(text: str | None) -> list[str]:
    return [part.strip() for part in text.split(",") if part.strip()] if text else []


@click.command("table")
@click.argument("results", type=click.Path(dir_okay=False))
@click.option("--by", default="map,agents", show_default=True, help="Row fields: map, agents, or both.")
@click.option("--group", help="Agent ranges pooled into one row, e.g. 10-30,40-60,70-90,100,128.")
@click.option("--solvers", help="Methods (columns) to show, in order; default: all in the results.")
@click.option(
    "--metrics",
    default="SR,MS,IU",
    show_default=True,
    help="Any of SR, MS, SOC, runtime and the figures and statistics plugins declare (`harness plugins NAME`).",
)
@click.option(
    "--relative-to",
    help="Show IU as N× this method's IU in the same row (the paper's style): a method, a solver, or IC-MAPF.",
)
@click.option(
    "--relative-metrics", help="The metrics --relative-to shows as multiples (default: IU), e.g. IU,FOV,messages."
)
@click.option("--spread", type=click.Choice(["std", "ci"]), help="Add the standard deviation or a 95 % CI half-width.")
@click.option(
    "--compare", type=click.Choice(["paper"]), help="Put the IC-MAPF paper's Table 1 beside the measured values."
)
@click.option(
    "--format", "fmt", default="rich", show_default=True, type=click.Choice(["rich", "md", "csv", "latex", "json"])
)
@click.option(
    "--width",
    type=click.IntRange(20, 100_000),
    help="Characters per line of the rich table (default: the terminal's, or the table's own width in a pipe or file).",
)
def command(
    results: str,
    by: str,
    group: str | None,
    solvers: str | None,
    metrics: str,
    relative_to: str | None,
    relative_metrics: str | None,
    spread: str | None,
    compare: str | None,
    fmt: str,
    width: int | None,
) -> None:
    """Print RESULTS as a table: rows by map and agents, a column group per method."""
    from ..results import render  # pandas: loaded by the commands that need it, not by `harness --help`
    from ..results.frame import read_results
    from ..results.tables import build

    runs = read_results(results)
    table = build(
        runs,
        tuple(_split(by)),
        group,
        _split(solvers) or None,
        tuple(_split(metrics)),
        relative_to,
        spread,
        compare == "paper",
        tuple(_split(relative_metrics)) if relative_metrics is not None else None,
    )
    if not table.rows:
        raise HarnessError(f"{results}: no runs of the chosen solvers")
    title = f"{results}: {len(runs)} runs" + (" beside the IC-MAPF paper's Table 1" if compare else "")
    if fmt == "rich":
        print_table(render.to_rich(table, title), width)
    elif fmt == "md":
        click.echo(render.to_markdown(table), nl=False)
    elif fmt == "csv":
        click.echo(render.to_csv(table), nl=False)
    elif fmt == "latex":
        click.echo(render.to_latex(table, title), nl=False)
    else:
        click.echo(render.to_json(table), nl=False)
