"""``harness show``: an animation of one stored solution, with its alerts."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import HarnessError
from ..results.animate import alerts, gif, svg
from ..results.stored import open_results, select


@click.command("show")
@click.argument("results", type=click.Path(dir_okay=False))
@click.option("--run", "run_id", type=int, required=True, help="Id of the run to animate.")
@click.option("--out", required=True, help="FILE.gif or FILE.svg.")
def command(results: str, run_id: int, out: str) -> None:
    """Animate a run of RESULTS: agents, goals, and who was alerted when."""
    target = Path(out)
    if target.suffix.lower() not in (".gif", ".svg"):
        raise HarnessError(f"--out {out}: the animation is written as .gif or .svg")
    with open_results(results) as store:
        (run,) = select(store, run_id, False)
    if run.paths is None:
        raise HarnessError(f"--run {run_id}: this run has no solution to show ({run.row['status']})")
    horizon = max(len(p) for p in run.paths)
    found = alerts(run.ledger, horizon)
    title = f"{run.row['solver']} {run.instance.provenance.label}"
    if target.suffix.lower() == ".svg":
        target.write_text(svg(run.instance, run.paths, found, title))
    else:
        gif(run.instance, run.paths, found, title, target)
    click.echo(f"Wrote {target}: {horizon} timesteps, {len(found)} alerts", err=True)
