"""``harness export``: stored solutions in the formats other tools read."""

from __future__ import annotations

import csv
import io
import json

import click

from ..errors import HarnessError
from ..results.formats import TRACKER_FIELDS, tracker_row, write_visualizer
from ..results.stored import StoredRun, open_results, select
from ..results.summary import run_json
from .output import check_file, make_folder, write_file


@click.command("export")
@click.argument("results", type=click.Path(dir_okay=False))
@click.option("--run", "run_id", type=int, help="Id of one run (see `harness run --json` or the json export).")
@click.option("--all", "everything", is_flag=True, help="Every solved run.")
@click.option("--format", "fmt", required=True, type=click.Choice(["visualizer", "tracker", "json"]))
@click.option("--rle", is_flag=True, help="Tracker plans run-length encoded (5r2d instead of rrrrrdd).")
@click.option(
    "--out", help="File to write; for --all --format visualizer a folder (one file per run). Default: stdout."
)
def command(results: str, run_id: int | None, everything: bool, fmt: str, rle: bool, out: str | None) -> None:
    """Write solutions of RESULTS as mapf-visualizer text, MAPF tracker CSV or JSON."""
    with open_results(results) as store:
        folders = fmt == "visualizer" and everything
        if out and folders:
            make_folder(out)
        elif out:
            check_file(out, keep=results)
        runs = select(store, run_id, everything)
    solved = [r for r in runs if r.paths is not None]
    if run_id is not None and not solved:
        raise HarnessError(f"--run {run_id}: this run has no solution ({runs[0].row['status']})")
    if fmt == "visualizer":
        if folders and (out or len(solved) > 1):
            if not out:
                raise HarnessError("--all --format visualizer writes one file per run: give --out FOLDER")
            folder = make_folder(out)
            for run in solved:
                write_file(folder / f"run-{run.id}.txt", _visualizer(run), keep=results)
            click.echo(f"Wrote {len(solved)} files to {folder}", err=True)
            return
        _emit(_visualizer(solved[0]) if solved else "", out, results)
    elif fmt == "tracker":
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, TRACKER_FIELDS, lineterminator="\n")
        writer.writeheader()
        if everything:
            generated = [r for r in solved if r.row["scen"] is None]
            if generated:
                click.echo(
                    f"Skipped {len(generated)} runs on generated instances: the tracker takes scenario instances",
                    err=True,
                )
            solved = [r for r in solved if r.row["scen"] is not None]
        for run in solved:
            writer.writerow(_tracker_row(run, rle))
        _emit(buffer.getvalue(), out, results)
    else:
        lines = [json.dumps({**run_json(r.row, reused=False), "paths": r.paths}) for r in runs]
        _emit("\n".join(lines) + "\n", out, results)


def _visualizer(run: StoredRun) -> str:
    comp_time = round(1000 * run.row["runtime_s"])
    return write_visualizer(run.instance, _paths(run), run.row["solver"], comp_time)


def _paths(run: StoredRun) -> list[list[tuple[int, int]]]:
    assert run.paths is not None  # only runs with a solution get here
    return run.paths


def _tracker_row(run: StoredRun, rle: bool) -> dict[str, str]:
    try:
        return tracker_row(run.instance, _paths(run), rle)
    except ValueError as error:  # a stored invalid solution: the tracker takes unit moves only
        raise HarnessError(f"run {run.id} ({run.row['status']}): {error}; the tracker takes valid solutions") from None


def _emit(text: str, out: str | None, results: str) -> None:
    if out:
        write_file(out, text, keep=results)
    else:
        click.echo(text, nl=False)
