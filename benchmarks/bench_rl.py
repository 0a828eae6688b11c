"""The paper's learned single-agent planner (``rl``) against space-time A*.

    python benchmarks/bench_rl.py single [--weights FILE] [--requests 200]
    python benchmarks/bench_rl.py icmapf [--weights FILE] [--agents 10:100:10] [--scens 1:5]
    python benchmarks/bench_rl.py inference [--weights FILE]

``single``: one agent, no other agents: on 11x11 mazes of the training
environment at each curriculum density (no dynamic obstacles) and on the
four paper maps (MovingAI random scenario 1, its first ``--requests`` rows),
the share of requests the policy planned to the goal itself (no fallback) and
its path length over A*'s (the optimum) on those.

``icmapf``: IC-MAPF with ``planner=rl`` beside ``planner=st-astar`` on
random-32-32-20 random scenarios, through the harness (isolated runs, stored
in ``results/bench-rl.db``, so an interrupted benchmark resumes): SR, mean MS
and IU over solved runs, the planner's fallbacks, median runtime.

``inference``: policy steps per second, every agent's step in one forward
pass against one agent at a time, on random-32-32-20 scenario 1 at 100 agents.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from harness import PlanRequest, plugins
from harness.model import Cell, GridMap
from harness.runner import limit_threads
from harness.search import astar
from harness.selection import parse_list

PAPER_MAPS = ("random-32-32-20", "random-64-64-20", "den312d", "warehouse-10-20-10-2-1")
DENSITIES = (0.0, 0.1, 0.2, 0.3)
PAPER_ICMAPF = {10: (100, 50.5, 3.6), 20: (100, 56.0, 18.8), 30: (100, 55.5, 66.3), 40: (100, 107.0, 48.8),
                50: (100, 61.4, 221.4), 60: (100, 128.2, 214.2), 70: (100, 65.5, 2158.2), 80: (100, 71.8, 1405.5),
                90: (95, 82.8, 1909.0), 100: (85, 76.5, 3553.8)}  # fmt: skip


ALGO = "ddqn"  # --algo


def rl_planner(weights: str | None) -> Any:
    params = {"weights": weights} if weights else {}
    return plugins.PLANNERS.get("rl")(algo=ALGO, **params)


def single(tasks: Sequence[tuple[GridMap, Cell, Cell]], weights: str | None) -> tuple[float, float, int]:
    """Share planned by the policy, mean length over A*'s on those, and how many tasks."""
    planner = rl_planner(weights)
    own, ratios = 0, []
    for grid, start, goal in tasks:
        before = planner.counts()["fallbacks"]
        path = planner.plan(grid, PlanRequest(start, 0, goal, park=True), None)
        if path is None or planner.counts()["fallbacks"] > before:
            continue
        own += 1
        optimum = astar(grid, start, goal)
        assert optimum is not None
        ratios.append((len(path) - 1) / max(1, len(optimum) - 1))
    return own / len(tasks), statistics.mean(ratios) if ratios else float("nan"), len(tasks)


def maze_tasks(density: float, count: int, seed: int) -> list[tuple[GridMap, Cell, Cell]]:
    from harness_rl.env import Stage, generate_maze

    rng = np.random.default_rng(seed)
    mazes = [generate_maze(rng, Stage(density, 0)) for _ in range(count)]
    return [(m.grid, m.start, m.goal) for m in mazes]


def map_tasks(dataset: Any, map_name: str, count: int) -> list[tuple[GridMap, Cell, Cell]]:
    from harness.selection import Selection, instances

    has_scenarios = bool(dataset.scenarios(map_name, "random")) if hasattr(dataset, "scenarios") else True
    if has_scenarios:
        selection = Selection(maps=[map_name], agents=[count], scen_type="random", scens=[1], seed=0)
    else:  # den312d has no scenario files in the mirror: a seeded generated instance
        selection = Selection(maps=[map_name], agents=[count], instances=1, seed=0)
    [inst] = instances(dataset, selection, lambda line: None)
    return [(inst.grid, s, g) for s, g in zip(inst.starts, inst.goals) if s != g]


def run_single(args: argparse.Namespace) -> None:
    print("| where | requests | planned by the policy | length / A* (those) |")
    print("|---|---|---|---|")
    for density in DENSITIES:
        share, ratio, n = single(maze_tasks(density, args.requests, seed=1000), args.weights)
        print(f"| 11x11 maze, {density:.0%} obstacles | {n} | {share:.0%} | {ratio:.3f} |", flush=True)
    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: print(line, file=sys.stderr))
    for map_name in PAPER_MAPS:
        share, ratio, n = single(map_tasks(dataset, map_name, args.requests), args.weights)
        print(f"| {map_name} | {n} | {share:.0%} | {ratio:.3f} |", flush=True)


def run_icmapf(args: argparse.Namespace) -> None:
    import json

    from harness.campaign import run_all
    from harness.results.store import ResultStore
    from harness.selection import Selection, instances

    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: print(line, file=sys.stderr))
    solver = plugins.SOLVERS.get("icmapf")
    rl = f"rl:algo={args.algo}" + (f",weights={args.weights}" if args.weights else "")
    print("| agents | planner | SR % (paper) | MS (paper) | IU (paper) | fallbacks / policy plans | median s |")
    print("|---|---|---|---|---|---|---|")
    with ResultStore(args.out) as store:
        for agents in parse_list("--agents", args.agents):
            selection = Selection(["random-32-32-20"], [agents], "random", parse_list("--scens", args.scens), seed=0)
            chosen = instances(dataset, selection, lambda line: None)
            for planner in ("st-astar", rl):
                params = solver(planner=planner).params
                rows = [row for row, _ in run_all(solver, params, chosen, store, args.time_limit, 4096, 0)]
                solved = [r for r in rows if r["status"] == "solved"]
                counts = [json.loads(r["stats"] or "{}").get("planner", {}) for r in rows]
                fallbacks = sum(c.get("fallbacks", 0) for c in counts)
                own = sum(c.get("policy_plans", 0) for c in counts)
                ms = statistics.mean(r["makespan"] for r in solved) if solved else float("nan")
                iu = statistics.mean(r["information_units"] for r in solved) if solved else float("nan")
                p_sr, p_ms, p_iu = PAPER_ICMAPF.get(agents, (None, None, None))
                runtime = statistics.median(r["runtime_s"] for r in rows)
                name = planner.split(":")[0]
                used = f"{fallbacks} / {own}" if name == "rl" else "-"
                print(
                    f"| {agents} | {name} | {100 * len(solved) / len(rows):.0f} ({p_sr}) | {ms:.1f} ({p_ms}) | "
                    f"{iu:.1f} ({p_iu}) | {used} | {runtime:.2f} |",
                    flush=True,
                )


def run_inference(args: argparse.Namespace) -> None:
    from harness.selection import Selection, instances

    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: print(line, file=sys.stderr))
    selection = Selection(["random-32-32-20"], [100], "random", [1], seed=0)
    [inst] = instances(dataset, selection, lambda line: None)
    requests = [PlanRequest(s, 0, g, park=True) for s, g in zip(inst.starts, inst.goals)]
    for mode in ("batched", "one at a time"):
        planner = rl_planner(args.weights)
        planner.plan(inst.grid, requests[0], None)  # load the network first
        began, steps0 = time.perf_counter(), planner.counts()["policy_steps"]
        if mode == "batched":
            planner.plan_batch(inst.grid, requests, None)
        else:
            for request in requests:
                planner.plan(inst.grid, request, None)
        seconds, steps = time.perf_counter() - began, planner.counts()["policy_steps"] - steps0
        print(f"{mode}: {steps} policy steps in {seconds:.2f} s ({steps / seconds:.0f} steps/s)", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("part", choices=("single", "icmapf", "inference"))
    parser.add_argument("--weights", help="a state dict (default: the shipped checkpoint)")
    parser.add_argument("--algo", default="ddqn", choices=("ddqn", "ppo"), help="the network the weights are for")
    parser.add_argument("--requests", type=int, default=200)
    parser.add_argument("--agents", default="10:100:10")
    parser.add_argument("--scens", default="1:5")
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--out", default="results/bench-rl.db")
    args = parser.parse_args()
    global ALGO
    ALGO = args.algo
    limit_threads()
    {"single": run_single, "icmapf": run_icmapf, "inference": run_inference}[args.part](args)


if __name__ == "__main__":
    main()
