"""``harness show``: an animation of one stored solution, with its alerts, and
the run's notes and solver log."""

from __future__ import annotations

import io
import json
from pathlib import Path

import click

from ..errors import HarnessError
from ..metering import METER_ERRORS
from ..results.animate import alerts, gif, svg
from ..results.stored import StoredRun, open_results, select
from .output import check_file, write_file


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
        check_file(target, keep=results)
        (run,) = select(store, run_id, False)
    _tell(run)
    if run.paths is None:
        raise HarnessError(f"--run {run_id}: this run has no solution to show ({run.row['status']})")
    horizon = max(len(p) for p in run.paths)
    found = alerts(run.ledger, horizon)
    title = f"{run.row['solver']} {run.instance.provenance.label}"
    if target.suffix.lower() == ".svg":
        write_file(target, svg(run.instance, run.paths, found, title), keep=results)
    else:
        frames = io.BytesIO()
        gif(run.instance, run.paths, found, title, frames)
        write_file(target, frames.getvalue(), keep=results)
    click.echo(f"Wrote {target}: {horizon} timesteps, {len(found)} alerts", err=True)


def _tell(run: StoredRun) -> None:
    """The run's notes (how it was bounded), meters that failed on it and the
    solver's log, when it has them."""
    for note in run.notes:
        click.echo(f"Note: {note}", err=True)
    failed = json.loads(run.row["metrics"] or "{}").get(METER_ERRORS, {})  # decoded once already: valid JSON
    for meter, message in sorted(failed.items()):
        click.echo(f"Note: meter {meter} failed on run {run.id}: {message}", err=True)
    log = run.row["log"]
    if log:
        click.echo(f"Solver log of run {run.id}:", err=True)
        click.echo(log.rstrip("\n"), err=True)
