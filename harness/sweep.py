"""Sweeps: every run of an experiment, in parallel, on this machine or a Dask cluster.

Workers only run (each run is the core's isolated, bounded child process); the
driver alone writes the results store, one transaction per finished run, so a
killed sweep loses only the runs in flight and a rerun skips what is recorded.
A run that a worker could not complete (a worker lost three times, a plugin
missing on a worker) is reported and left unrecorded, so the next sweep retries
it instead of storing a failure that is not the solver's.
"""

from __future__ import annotations

import concurrent.futures
import threading
import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

from .campaign import record, remeasure
from .errors import HarnessError
from .experiment import Job
from .results.store import ResultStore
from .runner import RunResult, limit_threads, preload, run_isolated


def execute(job: Job, stop: threading.Event | None = None) -> RunResult:
    """What a worker does with one job. Module-level, so that Dask can ship it;
    any worker will do, daemonic ones (``dask worker``, dask-jobqueue's) too.
    Setting ``stop`` kills the run (``RunStopped``)."""
    limit_threads()
    job_args = (job.solver_cls, job.params, job.instance, job.time_limit, job.memory_limit_mb, job.seed)
    return run_isolated(*job_args, stop=stop)


class Backend(ABC):
    """Where runs execute. ``slots`` is how many run at once."""

    slots: int = 1

    @abstractmethod
    def submit(self, job: Job) -> Any: ...

    @abstractmethod
    def wait(self, pending: set[Any]) -> tuple[set[Any], set[Any]]:
        """Block until at least one of ``pending`` is done: ``(done, still pending)``."""

    def close(self) -> None:  # noqa: B027  # optional: only backends holding resources override it
        """Release what the backend holds (a cluster client); nothing by default."""


class LocalBackend(Backend):
    """Threads that each wait on one isolated child process: the children use the
    cores. Closing it kills the runs still in flight (an interrupted sweep ends
    at once: each run's child is in a session of its own, out of reach of the
    terminal's Ctrl-C)."""

    def __init__(self, workers: int) -> None:
        self.slots = workers
        self.pool = concurrent.futures.ThreadPoolExecutor(workers, thread_name_prefix="harness-run")
        self.stop = threading.Event()

    def submit(self, job: Job) -> Any:
        return self.pool.submit(execute, job, self.stop)

    def wait(self, pending: set[Any]) -> tuple[set[Any], set[Any]]:
        done, rest = concurrent.futures.wait(pending, return_when=concurrent.futures.FIRST_COMPLETED)
        return set(done), set(rest)

    def close(self) -> None:
        self.stop.set()
        self.pool.shutdown(wait=False, cancel_futures=True)


class DaskBackend(Backend):
    """A Dask distributed scheduler: ``tcp://host:port`` of a running one, or
    ``local`` for a cluster of worker processes started here (and stopped after)."""

    def __init__(self, address: str, workers: int) -> None:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise HarnessError("--dask needs the dask extra: pip install 'mapf-harness[dask]'") from None
        self.cluster = None
        if address == "local":
            self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
            self.client = Client(self.cluster)
        else:
            try:
                self.client = Client(address, timeout="10s")
            except (OSError, TimeoutError) as error:
                raise HarnessError(f"--dask {address}: no Dask scheduler answered ({error})") from None
        self.slots = max(1, sum(self.client.nthreads().values()))

    def submit(self, job: Job) -> Any:
        return self.client.submit(execute, job, pure=False, key=f"run-{job.key.digest}")

    def wait(self, pending: set[Any]) -> tuple[set[Any], set[Any]]:
        from distributed import wait

        done, rest = wait(list(pending), return_when="FIRST_COMPLETED")
        return set(done), set(rest)

    def close(self) -> None:
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()


@dataclass
class Tally:
    """Counts per solver label, for the progress display."""

    total: int = 0
    done: int = 0
    skipped: int = 0
    failed: int = 0  # recorded with a status other than solved
    lost: int = 0  # not recorded: the worker could not run it
    statuses: dict[str, int] = field(default_factory=dict)


@dataclass
class Progress:
    """What a display needs: per-label tallies, in-flight count and timing."""

    labels: dict[str, Tally]
    slots: int
    started: float = field(default_factory=time.monotonic)
    running: int = 0
    new_done: int = 0
    new_total: int = 0

    def eta_s(self) -> float | None:
        if not self.new_done:
            return None
        elapsed = time.monotonic() - self.started
        return elapsed / self.new_done * (self.new_total - self.new_done)


Event = Callable[[str, Job, Any, Progress], None]  # kind: skipped, finished, lost


def run_sweep(jobs: Iterable[Job], store: ResultStore, backend: Backend, on_event: Event) -> Progress:
    """Run every job not yet recorded; record each as it finishes."""
    todo, seen = [], set()
    all_jobs = list(jobs)
    preload(sorted({job.solver_cls.__module__ for job in all_jobs}))
    progress = Progress({}, backend.slots)
    for job in all_jobs:
        progress.labels.setdefault(job.label, Tally()).total += 1
    for job in all_jobs:
        tally = progress.labels[job.label]
        existing = store.get(job.key)
        if existing is not None:
            existing = remeasure(store, existing, job.instance, job.meters)
        if existing is not None or job.key.digest in seen:
            tally.skipped += 1
            tally.done += 1
            if existing is not None:
                _count(tally, existing["status"])
            on_event("skipped", job, existing, progress)
            continue
        seen.add(job.key.digest)
        todo.append(job)
    progress.new_total = len(todo)
    futures = {backend.submit(job): job for job in todo}
    pending = set(futures)
    try:
        while pending:
            progress.running = min(len(pending), backend.slots)
            done, pending = backend.wait(pending)
            progress.running = min(len(pending), backend.slots)
            for future in done:
                job = futures.pop(future)
                tally = progress.labels[job.label]
                progress.new_done += 1
                tally.done += 1
                try:
                    result = future.result()
                except Exception as error:  # the worker, not the solver, failed: leave it for a rerun
                    tally.lost += 1
                    on_event("lost", job, f"{type(error).__name__}: {error}", progress)
                    continue
                row = record(
                    store, job.key, job.solver_cls, job.memory_limit_mb, job.instance, result, job.meters or None
                )
                _count(tally, row["status"])
                on_event("finished", job, row, progress)
        progress.running = 0
    finally:
        backend.close()
    return progress


def _count(tally: Tally, status: str) -> None:
    tally.statuses[status] = tally.statuses.get(status, 0) + 1
    if status != "solved":
        tally.failed += 1
