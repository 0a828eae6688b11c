"""Core benchmarks, side by side with pymapf where it has the same thing.

    python benchmarks/bench_core.py [--quick]

Both sides run in this one process, interleaved (ours, theirs, ours, ...), and
each figure is the median of several repeats; the ratio column is
pymapf time / our time (above 1: we are faster). The data comes from the
MovingAI dataset through the harness (set HARNESS_MOVINGAI_URL to a mirror).
"""

from __future__ import annotations

import argparse
import platform
import random
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
import pymapf

from harness import InformationLedger, SolveContext, plugins
from harness.instances import from_scen, generate
from harness.model import Provenance
from harness.movingai import read_map, read_scen
from harness.search import ReservationTable, astar, space_time_astar
from harness.validate import validate
from harness_pp import PrioritizedPlanning

PAPER_MAPS = ["random-32-32-20", "random-64-64-20", "den312d", "warehouse-10-20-10-2-1"]


def timed(fn: Callable[[], Any], repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def pair(ours: Callable[[], Any], theirs: Callable[[], Any], repeats: int) -> tuple[float, float]:
    """Medians of interleaved repeats, so machine noise hits both sides alike."""
    a, b = [], []
    for _ in range(repeats):
        a.append(timed(ours, 1))
        b.append(timed(theirs, 1))
    return statistics.median(a), statistics.median(b)


def row(label: str, ours: float, theirs: float | None, unit: str = "ms") -> str:
    scale = 1000.0 if unit == "ms" else 1.0
    if theirs is None:
        return f"| {label} | {ours * scale:.2f} | - | - |"
    return f"| {label} | {ours * scale:.2f} | {theirs * scale:.2f} | {theirs / ours:.1f}x |"


def their_grid(grid) -> pymapf.GridMap:  # type: ignore[no-untyped-def]
    return pymapf.GridMap((~grid.free).astype(int).tolist())


def bench_parsing(dataset, repeats: int) -> list[str]:  # type: ignore[no-untyped-def]
    lines = ["", "### Parsing and instance building (pymapf has no MovingAI reader)", "",
             "| what | ours ms | pymapf ms | ratio |", "|---|---|---|---|"]  # fmt: skip
    maps, scens = dataset.index
    for name in PAPER_MAPS:
        lines.append(row(f"read `{name}.map`", timed(lambda: read_map(maps[name]), repeats), None))
    scen_path = scens[("random-32-32-20", "random", 1)]
    lines.append(row("read `random-32-32-20-random-1.scen`", timed(lambda: read_scen(scen_path), repeats), None))
    grid, rows = read_map(maps["random-32-32-20"]), read_scen(scen_path)
    prov = Provenance("movingai", "random-32-32-20", 100)
    lines.append(row("instance, 100 agents from scenario rows", timed(lambda: from_scen(grid, rows, 100, prov), repeats), None))
    den = read_map(maps["den312d"])
    lines.append(row("generated instance, den312d, 128 agents", timed(lambda: generate(den, 128, 0, prov), repeats), None))
    return lines


def bench_validator(dataset, repeats: int) -> list[str]:  # type: ignore[no-untyped-def]
    lines = ["", "### Validator on pp solutions of random-32-32-20 scenario 1", "",
             "| what | ours ms | pymapf ms | ratio |", "|---|---|---|---|"]  # fmt: skip
    for agents in (50, 100):
        inst = dataset.scenario("random-32-32-20", "random", 1, agents)
        out = PrioritizedPlanning().solve(inst, SolveContext(float("inf"), 60, 0, InformationLedger(agents)))
        paths = out.paths
        states = sum(len(p) for p in paths)
        named = {str(i): [tuple(c) for c in p] for i, p in enumerate(paths)}
        ours, theirs = pair(lambda: validate(inst, paths), lambda: pymapf.Solution(named).is_valid(), repeats)
        lines.append(row(f"{agents} agents, {states} states (ours: all checks; pymapf: conflicts only)", ours, theirs))
    return lines


def bench_search(dataset, pairs_per_map: int, repeats: int) -> list[str]:  # type: ignore[no-untyped-def]
    lines = ["", f"### A* and space-time A*, {pairs_per_map} start/goal pairs per map (scenario 1 rows), total time",
             "", "| what | ours ms | pymapf ms | ratio |", "|---|---|---|---|"]  # fmt: skip
    for name in PAPER_MAPS:
        grid = dataset.load_map(name)
        theirs_grid = their_grid(grid)
        if dataset.scenarios(name, "random"):
            inst = dataset.scenario(name, "random", 1, pairs_per_map)
        else:
            inst = dataset.generated(name, pairs_per_map, 0)
        tasks = list(zip(inst.starts, inst.goals))

        def ours_astar() -> None:
            for s, g in tasks:
                astar(grid, s, g)

        def theirs_astar() -> None:
            for s, g in tasks:
                pymapf.astar(theirs_grid, s, g)

        grid.__dict__.pop("_distance_tables", None)
        a, b = pair(ours_astar, theirs_astar, repeats)
        lines.append(row(f"A* `{name}`", a, b))

        def ours_st() -> None:
            grid.__dict__.pop("_distance_tables", None)  # count the heuristic's cost too
            for s, g in tasks:
                space_time_astar(grid, s, g)

        def theirs_st() -> None:
            for s, g in tasks:
                pymapf.space_time_astar(theirs_grid, s, g)

        a, b = pair(ours_st, theirs_st, repeats)
        lines.append(row(f"space-time A* `{name}`, no constraints", a, b))

        # Around 20 other agents' paths, as prioritized planning would see them.
        others = [astar(grid, s, g) for s, g in tasks[:20]]
        table = ReservationTable(grid)
        constraints = pymapf.Constraints()
        horizon = grid.free_cells + sum(len(p) for p in others)
        for path in others:
            table.reserve_path(path)
            for t, cell in enumerate(path):
                constraints.add_vertex(cell, t)
            for t in range(1, len(path)):
                constraints.add_edge(path[t], path[t - 1], t)
        probes = [(s, g) for s, g in tasks[20:] if s not in {p[-1] for p in others} and g not in {p[-1] for p in others}]

        def ours_res() -> None:
            for s, g in probes:
                space_time_astar(grid, s, g, table)

        def theirs_res() -> None:
            for s, g in probes:
                pymapf.space_time_astar(theirs_grid, s, g, constraints, max_timestep=horizon)

        a, b = pair(ours_res, theirs_res, repeats)
        lines.append(row(f"space-time A* `{name}`, {len(probes)} searches around 20 paths", a, b))
    return lines


def bench_pp(dataset, scens: list[int], repeats: int) -> list[str]:  # type: ignore[no-untyped-def]
    lines = ["", "### Prioritized planning on random-32-32-20, scenario order, no restarts (pymapf's algorithm)", "",
             "| agents | scen | ours s | pymapf s | ratio | ours SOC | pymapf SOC |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    ratios: dict[int, list[float]] = {}
    for agents in (50, 100):
        for scen in scens:
            inst = dataset.scenario("random-32-32-20", "random", scen, agents)
            problem = pymapf.MAPFProblem(their_grid(inst.grid), [
                pymapf.Agent(str(i), s, g) for i, (s, g) in enumerate(zip(inst.starts, inst.goals))])  # fmt: skip
            found: dict[str, Any] = {}

            def ours() -> None:
                inst.grid.__dict__.pop("_distance_tables", None)
                ledger = InformationLedger(agents)
                found["ours"] = PrioritizedPlanning(restarts=0).solve(inst, SolveContext(float("inf"), 600, 0, ledger))

            def theirs() -> None:
                found["theirs"] = pymapf.PrioritizedPlanning().solve(problem)

            a, b = pair(ours, theirs, repeats)
            mine, peer = found["ours"], found["theirs"]
            soc_ours = _soc(inst, mine.paths) if mine.status == "solved" else "failed"
            soc_theirs = peer.sum_of_costs if peer is not None else "failed"
            if peer is not None and mine.status == "solved":
                ratios.setdefault(agents, []).append(b / a)
            lines.append(f"| {agents} | {scen} | {a:.3f} | {b:.3f} | {b / a:.1f}x | {soc_ours} | {soc_theirs} |")
    for agents, values in ratios.items():
        lines.append(f"| {agents} | median ratio over instances both solved | | | {statistics.median(values):.1f}x | | |")
    return lines


def _soc(inst, paths) -> int:  # type: ignore[no-untyped-def]
    from harness.model import sum_of_costs

    return sum_of_costs(paths, inst.goals)


def machine() -> str:
    cpu = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return (f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, numpy {np.__version__}, "
            f"pymapf {pymapf.__version__ if hasattr(pymapf, '__version__') else '0.9'}")  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer repeats and instances")
    args = parser.parse_args()
    repeats = 3 if args.quick else 7
    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: print(line, file=sys.stderr))
    random.seed(0)
    out = [f"Machine: {machine()}", f"Date: {time.strftime('%Y-%m-%d')}"]
    out += bench_parsing(dataset, repeats)
    out += bench_validator(dataset, repeats)
    out += bench_search(dataset, 40, max(3, repeats // 2))
    out += bench_pp(dataset, [1, 2, 3] if args.quick else [1, 2, 3, 4, 5], 3)
    print("\n".join(out))


if __name__ == "__main__":
    main()
