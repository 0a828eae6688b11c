"""PIBT alone (``harness.search.pibt``) beside prioritized planning, same process.

    python benchmarks/bench_pibt.py [--agents 256,512] [--scens 1:3] [--limit 60]

On random-64-64-20 and the warehouse, random scenarios, the given numbers of
agents: PIBT with no plans to keep to, and ``plan_in_order`` (prioritized
planning in index order, the core's) with ``--limit`` seconds; each solution
checked by the validator. Prints time, makespan and sum of costs for both, and
the ratio of their times where both solved. PIBT is the joint step of IC-MAPF
(``plugins/harness_icmapf/together.py``); prioritized planning is what guided
re-entry does one deferred agent at a time.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

from harness import plugins
from harness.model import makespan, sum_of_costs
from harness.runner import limit_threads
from harness.search import DeadlineExceeded, pibt, plan_in_order
from harness.selection import parse_list
from harness.validate import validate

MAPS = ("random-64-64-20", "warehouse-10-20-10-2-1")
#: PIBT steps allowed (its longest run here took a few hundred).
STEPS = 2000


def timed(solve: Any) -> tuple[float, list[list[tuple[int, int]]] | None]:
    began = time.perf_counter()
    try:
        paths = solve()
    except DeadlineExceeded:
        paths = None
    return time.perf_counter() - began, paths


def cells(inst: Any, paths: list[list[tuple[int, int]]] | None) -> str:
    if paths is None:
        return "- | -"
    assert not validate(inst, paths), "an invalid solution"
    return f"{makespan(paths, inst.goals)} | {sum_of_costs(paths, inst.goals)}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--agents", default="256,512")
    parser.add_argument("--scens", default="1:3")
    parser.add_argument("--limit", type=float, default=60.0)
    args = parser.parse_args()
    limit_threads()
    dataset = plugins.DATASETS.get("movingai")()
    print("| map | agents | scen | PIBT s | PIBT MS / SOC | PP s | PP MS / SOC | PP s / PIBT s |")
    print("|---|---|---|---|---|---|---|---|")
    for map_name in MAPS:
        for agents in parse_list("--agents", args.agents):
            for scen in parse_list("--scens", args.scens):
                inst = dataset.scenario(map_name, "random", scen, agents)
                g, s, t = inst.grid, inst.starts, inst.goals
                fast, joint = timed(lambda: pibt(g, s, t, max_steps=STEPS))
                deadline = time.monotonic() + args.limit
                slow, ordered = timed(lambda: plan_in_order(g, s, t, range(len(s)), deadline=deadline))
                ratio = f"{slow / fast:.1f}" if joint is not None and ordered is not None else "-"
                pp_time = f"{slow:.2f}" if ordered is not None else f"none in {slow:.0f}"
                print(f"| {map_name} | {agents} | {scen} | {fast:.2f} | {cells(inst, joint).replace(' | ', ' / ')}"
                      f" | {pp_time} | {cells(inst, ordered).replace(' | ', ' / ')} | {ratio} |", flush=True)


if __name__ == "__main__":
    main()
