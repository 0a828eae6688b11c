"""``harness sweep``: every run of an experiment file, in parallel, resumable."""

from __future__ import annotations

import os
import re
import sys
from typing import Any

import click
from rich.console import Console
from rich.live import Live
from rich.table import Table

from .. import limits
from ..errors import HarnessError
from ..experiment import Job, jobs, load
from ..limits import checked
from ..results.files import check_writable
from ..results.store import ResultStore
from ..runner import limit_threads
from ..sweep import Backend, DaskBackend, LocalBackend, Progress, run_sweep

#: The most runs at once: far more than any machine's cores, few enough that threads start.
MAX_WORKERS = 4096
#: ``local``, or a scheduler address: ``[tcp|tls|ucx|inproc|ws|wss://]host[:port]``.
DASK_ADDRESS = re.compile(
    r"^(?:local|(?:(?:tcp|tls|ucx|inproc|ws|wss)://)?(?:[A-Za-z0-9_.-]+|\[[0-9A-Fa-f:.]+\])(?::(?P<port>\d{1,5}))?)$"
)


@click.command("sweep")
@click.argument("experiment", type=click.Path(dir_okay=False))
@click.option("--workers", type=int, help="Runs at once (default: the CPU count); with --dask local, worker processes.")
@click.option("--dask", "dask_address", help="Dask scheduler address tcp://host:port, or 'local' to start one here.")
@click.option("--out", help="Results database (default: results/<experiment name>.db).")
def command(experiment: str, workers: int | None, dask_address: str | None, out: str | None) -> None:
    """Run every (solver, instance, repetition) of EXPERIMENT.toml not yet recorded."""
    limit_threads()
    spec = load(experiment)
    if workers is not None:
        checked("--workers", limits.count, workers, MAX_WORKERS, "workers")
    address = DASK_ADDRESS.match(dask_address) if dask_address is not None else None
    if dask_address is not None and (address is None or int(address["port"] or 0) > 65535):
        raise HarnessError(f"--dask {dask_address!r}: expected 'local' or a scheduler address like tcp://host:8786")
    count = workers or os.cpu_count() or 1
    path = out or f"results/{spec.name}.db"
    check_writable(path)
    planned = jobs(spec, lambda line: click.echo(line, err=True))
    with ResultStore(path) as store:
        backend: Backend = DaskBackend(dask_address, count) if dask_address else LocalBackend(count)
        display = _Display(Console(stderr=True))
        with display:
            progress = run_sweep(planned, store, backend, display.event)
    lost = sum(t.lost for t in progress.labels.values())
    summary = ", ".join(f"{label}: {t.done - t.lost}/{t.total}" for label, t in progress.labels.items())
    click.echo(
        f"Sweep {spec.name}: {progress.new_done - lost} runs made, "
        f"{sum(t.skipped for t in progress.labels.values())} already recorded ({summary}) -> {path}",
        err=True,
    )
    if lost:
        raise HarnessError(f"{lost} runs could not be completed by the workers (see above); rerun to retry them")


class _Display:
    """A live table per solver on a terminal; one plain line per run elsewhere."""

    def __init__(self, console: Console) -> None:
        self.console = console
        self.live: Live | None = Live(console=console, transient=False) if console.is_terminal else None

    def __enter__(self) -> _Display:
        if self.live:
            self.live.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.live:
            self.live.stop()

    def event(self, kind: str, job: Job, detail: Any, progress: Progress) -> None:
        if self.live:
            self.live.update(self._table(progress))
            if kind == "lost":
                self.console.print(f"Lost {job.label} {job.instance.provenance.label}: {detail}")
            return
        where = f"{job.label} {job.instance.provenance.label} seed {job.seed}"
        if kind == "skipped":
            line = f"Skipped {where}: already recorded"
        elif kind == "lost":
            line = f"Lost {where}: {detail}"
        else:
            line = f"Finished {where}: {detail['status']} in {detail['runtime_s']:.2f} s"
        eta = progress.eta_s()
        suffix = f" [{progress.new_done}/{progress.new_total}" + (f", ETA {eta:.0f} s]" if eta is not None else "]")
        print(line + (suffix if kind != "skipped" else ""), file=sys.stderr, flush=True)

    @staticmethod
    def _table(progress: Progress) -> Table:
        eta = progress.eta_s()
        table = Table(
            title=f"sweep: {progress.new_done}/{progress.new_total} new runs, {progress.running} running"
            + (f", ETA {eta:.0f} s" if eta is not None else "")
        )
        for heading in ("solver", "done", "of", "failed", "not run by a worker"):
            table.add_column(heading, justify="left" if heading == "solver" else "right")
        for label, tally in progress.labels.items():
            table.add_row(label, str(tally.done), str(tally.total), str(tally.failed), str(tally.lost))
        return table
