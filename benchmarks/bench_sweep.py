"""Sweeps: the harness's own cost per run, and how a CPU-bound sweep scales.

    python benchmarks/bench_sweep.py overhead [--runs 40]
    python benchmarks/bench_sweep.py scaling

``overhead``: a solver that answers at once (prioritized planning on an 8-agent
instance of a small built-in map), run through the full path a sweep uses
(isolated child, validation, metering, one store transaction) and, as the peer,
called directly in this process. Overhead = wall time per run minus the
solver's own time as the child measured it.

``scaling``: the same CPU-bound runs (IC-MAPF, random-32-32-20 scenarios 1-4,
60-100 agents) swept with 1 and 2 workers, on local threads and on a local Dask
cluster; speed-up = 1-worker wall time / 2-worker wall time.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from harness import InformationLedger, SolveContext, plugins
from harness.campaign import record
from harness.experiment import jobs, load
from harness.runner import limit_threads, preload, run_isolated
from harness.results.store import ResultStore, RunKey
from harness.sweep import DaskBackend, LocalBackend, run_sweep

SCALING = """
name = "scaling"
[[instances]]
map = "random-32-32-20"
agents = "60:100:10"
scenarios = "1:4"
[[solvers]]
solver = "icmapf"
time_limit = 120
"""


def overhead(runs: int) -> list[str]:
    lab = plugins.DATASETS.get("builtin")()
    solver = plugins.SOLVERS.get("pp")
    params = solver().params
    instance = lab.generated("maze-8-8", 8, 1)
    preload([solver.__module__])  # what run_all and sweeps do before their first run
    through, direct, own = [], [], []
    with tempfile.TemporaryDirectory() as folder, ResultStore(Path(folder) / "r.db") as store:
        for i in range(runs):  # interleaved: harness path, then the bare call
            started = time.perf_counter()
            result = run_isolated(solver, params, instance, 10.0, 4096, 0)
            key = RunKey(solver.name, solver.version, params, instance.provenance, 10.0, i)
            record(store, key, solver, 4096, instance, result)
            through.append(time.perf_counter() - started)
            own.append(result.runtime_s)
            started = time.perf_counter()
            context = SolveContext(time.monotonic() + 10, 10.0, 0, InformationLedger(instance.agents))
            solver().solve(instance, context)
            direct.append(time.perf_counter() - started)
    extra = [t - s for t, s in zip(through, own)]
    return [
        f"runs: {runs}, solver pp on {instance.provenance.label}",
        f"wall per run through the harness: median {1000 * statistics.median(through):.1f} ms",
        f"solver's own time in the child: median {1000 * statistics.median(own):.2f} ms; "
        f"the same call in process: median {1000 * statistics.median(direct):.2f} ms",
        f"harness overhead per run (wall - solver's own): median {1000 * statistics.median(extra):.1f} ms, "
        f"max {1000 * max(extra):.1f} ms (target < 50 ms)",
    ]


def scaling() -> list[str]:
    limit_threads()
    lines = ["| backend | workers | wall s | runs | speed-up |", "|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as folder:
        spec_path = Path(folder) / "scaling.toml"
        spec_path.write_text(SCALING)
        planned = jobs(load(spec_path))
        for backend_name in ("local", "dask"):
            walls = {}
            for workers in (1, 2):
                started = time.perf_counter()
                backend = LocalBackend(workers) if backend_name == "local" else DaskBackend("local", workers)
                ready = time.perf_counter()
                with ResultStore(Path(folder) / f"{backend_name}-{workers}.db") as store:
                    progress = run_sweep(planned, store, backend, lambda *args: None)
                done = time.perf_counter()
                walls[workers] = done - ready
                note = f" (+{ready - started:.1f} s cluster start)" if backend_name == "dask" else ""
                ratio = f"{walls[1] / walls[2]:.2f}x" if workers == 2 else "-"
                lines.append(f"| {backend_name} | {workers} | {walls[workers]:.1f}{note} | {progress.new_done} | {ratio} |")
                print(lines[-1], file=sys.stderr, flush=True)
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("part", choices=("overhead", "scaling"))
    parser.add_argument("--runs", type=int, default=40)
    args = parser.parse_args()
    print(f"machine: {os.cpu_count()} CPUs", file=sys.stderr)
    print("\n".join(overhead(args.runs) if args.part == "overhead" else scaling()))


if __name__ == "__main__":
    main()
