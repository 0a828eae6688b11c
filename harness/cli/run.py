"""``harness run``: one solver over a selection of instances, then a table."""

from __future__ import annotations

import json
import sqlite3
import sys

import click
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from .. import limits, plugins
from ..campaign import run_all
from ..errors import HarnessError
from ..interfaces import parse_texts
from ..limits import checked
from ..metering import meters, parse_meter, requested_once
from ..model import Instance
from ..results.files import check_writable
from ..results.store import ResultStore
from ..results.summary import run_json
from ..runner import limit_threads
from ..selection import Selection, parse_list
from ..selection import instances as instances_of
from .output import print_table

#: The most instances ``--instances`` generates per map.
MAX_INSTANCES = 100_000


def _params(pairs: tuple[str, ...]) -> dict[str, str]:
    params = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise HarnessError(f"--param {pair!r}: expected KEY=VALUE")
        params[key.strip()] = value.strip()
    return params


@click.command("run")
@click.option("--solver", required=True, help="Solver plugin name (see `harness plugins`).")
@click.option("--dataset", default="movingai", show_default=True, help="Dataset plugin name.")
@click.option("--map", "maps", multiple=True, help="Map name; repeat for several. Default: the dataset's default map.")
@click.option("--scen", help="Scenario numbers, e.g. 1,2 or 1:5. Default: scenario 1 when the map has scenarios.")
@click.option("--scen-type", default="random", show_default=True, type=click.Choice(["random", "even"]))
@click.option("--agents", help="Agent counts, e.g. 10,20 or 10:50:10 (stop included). Default: the dataset's.")
@click.option("--instances", type=int, help="Generate N seeded instances per map instead of reading scenarios.")
@click.option(
    "--seed", type=int, default=0, show_default=True, help="First seed for --instances; also the solver's seed."
)
@click.option("--time-limit", type=float, help="Seconds per run, enforced by the harness. Default: 60.")
@click.option(
    "--memory-limit", type=int, default=4096, show_default=True, help="MB of address space per run (0: no cap)."
)
@click.option("--param", "param_pairs", multiple=True, help="Solver parameter KEY=VALUE; repeatable.")
@click.option(
    "--meter",
    "meter_texts",
    multiple=True,
    help="Also measure with meter NAME, or NAME:KEY=VALUE,... with parameters (fov:radius=5); repeatable.",
)
@click.option("--out", default="results/harness.db", show_default=True, help="Results database.")
@click.option("--force", is_flag=True, help="Rerun runs that are already recorded.")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object per run instead of the table.")
def command(
    solver: str,
    dataset: str,
    maps: tuple[str, ...],
    scen: str | None,
    scen_type: str,
    agents: str | None,
    instances: int | None,
    seed: int,
    time_limit: float | None,
    memory_limit: int,
    param_pairs: tuple[str, ...],
    meter_texts: tuple[str, ...],
    out: str,
    force: bool,
    as_json: bool,
) -> None:
    """Run SOLVER on instances of DATASET; every solution is validated and stored."""
    limit_threads()
    solver_cls = plugins.SOLVERS.get(solver)
    source = plugins.DATASETS.get(dataset)()
    limit = checked("--time-limit", limits.time_limit, 60.0 if time_limit is None else time_limit)
    memory = checked("--memory-limit", limits.memory_limit, memory_limit)
    checked("--seed", limits.seed, seed)
    if instances is not None:
        checked("--instances", limits.count, instances, MAX_INSTANCES, "instances")
    if instances is not None and scen is not None:
        raise HarnessError("--scen and --instances choose different instance sources; give one")
    selection = Selection(
        maps=list(maps) or [source.default_map],
        agents=parse_list("--agents", agents or source.default_agents),
        scen_type=scen_type,
        scens=parse_list("--scen", scen) if scen else None,
        instances=instances,
        seed=seed,
    )
    given = parse_texts(solver_cls.parameters, _params(param_pairs))
    params = solver_cls(**given).params  # a bad parameter fails before anything is written
    requested = requested_once([parse_meter(text) for text in meter_texts], "--meter")
    meters(solver_cls, requested)  # and so does a meter the solver asks for that is not there
    check_writable(out)
    chosen = instances_of(source, selection, lambda line: click.echo(line, err=True))
    err = Console(stderr=True)
    with ResultStore(out) as store:
        with _Progress(err, len(chosen)) as progress:
            rows = run_all(solver_cls, params, chosen, store, limit, memory, seed, force, progress.event, requested)
    if as_json:
        for row, reused in rows:
            click.echo(json.dumps(run_json(row, reused)))
        return
    from ..results.frame import frame  # pandas: loaded only when a table is printed
    from ..results.summary import summary_table

    print_table(summary_table(frame(r for r, _ in rows), f"{solver} on {dataset} ({len(rows)} runs, {out})"))


class _Progress:
    """A transient progress bar on a terminal; plain Running/Finished lines elsewhere."""

    def __init__(self, console: Console, total: int) -> None:
        self.console, self.total, self.count = console, total, 0
        self.bar: Progress | None = None
        if console.is_terminal:
            self.bar = Progress(
                TextColumn("{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                console=console,
                transient=True,
            )
            self.task = self.bar.add_task("running", total=total)

    def __enter__(self) -> _Progress:
        if self.bar:
            self.bar.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.bar:
            self.bar.stop()

    def event(self, kind: str, instance: Instance, row: sqlite3.Row | None) -> None:
        label = instance.provenance.label
        if kind == "started":
            if self.bar:
                self.bar.update(self.task, description=label)
            else:
                print(f"Running {label}", file=sys.stderr, flush=True)
            return
        self.count += 1
        if self.bar:
            self.bar.advance(self.task)
            return
        assert row is not None  # skipped and finished runs have their row
        if kind == "skipped":
            print(f"Skipped {label}: already recorded ({row['status']})", file=sys.stderr, flush=True)
        else:
            print(f"Finished {label}: {row['status']} in {row['runtime_s']:.2f} s", file=sys.stderr, flush=True)
