"""IC-MAPF's information against makespan, and its growth with the number of agents.

    python benchmarks/bench_icmapf_tradeoff.py tradeoff [--instances 10]
    python benchmarks/bench_icmapf_tradeoff.py scaling [--agents 32,64,128,256,512] [--scens 1:5]

``tradeoff``: on one Table 1 row per map (random-32-32-20 at 60 agents,
random-64-64-20 at 100, den312d and the warehouse at 64), each of the
parameter settings in ``SETTINGS`` (the settings that trade one for the other:
the traffic rules' weights, the map's congestion, the longest wait and its
share of the plans, the tier order, the budgets of S4.2 and S4.3, when
deferred agents re-enter), on the row's
first instances of the paper protocol (random scenarios 1-5, then generated
seeds 1-5; generated seeds alone on den312d). Prints mean IU, mean makespan
and success per setting and draws ``benchmarks/figures/icmapf-tradeoff.png``:
IU against makespan per map, the default marked, the paper's point beside it.

``scaling``: the default IC-MAPF on random-64-64-20 and the warehouse, random
scenarios at 32 to 512 agents, 300 s limit; prints and draws
``benchmarks/figures/icmapf-scaling.png`` (median runtime and mean IU against
the number of agents).

Every run goes through the harness (isolated child, validated, stored in
``results/bench-icmapf-tradeoff.db``, so an interrupted benchmark resumes).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path
from typing import Any

from bench_icmapf import PAPER

from harness import Instance, plugins
from harness.campaign import run_all
from harness.results.store import ResultStore
from harness.runner import limit_threads
from harness.selection import parse_list

ROWS = {"random-32-32-20": 60, "random-64-64-20": 100, "den312d": 64, "warehouse-10-20-10-2-1": 64}
#: label -> parameters; "default" is IC-MAPF's defaults.
SETTINGS: dict[str, dict[str, Any]] = {
    "paper tiers, plain A*": {"tiers": "yield,static,dynamic,joint", "planner": "st-astar"},
    "no lanes, no congestion": {"planner": "st-astar"},
    "0.6.0's planner": {"planner": "st-astar:highway=10,congestion=1"},
    "no congestion": {"planner": "st-astar:highway=10,long_highway=30"},
    "congestion 2": {"planner": "st-astar:highway=10,long_highway=30,congestion=2"},
    "highway 3": {"planner": "st-astar:highway=3,long_highway=30,congestion=1"},
    "default": {},
    "highway 30": {"planner": "st-astar:highway=30,congestion=1"},
    "max_wait 2": {"max_wait": 2},
    "wait_share 0.12": {"wait_share": 0.12},
    "no wait_share": {"wait_share": 0.0},
    "wait_share 0.2": {"wait_share": 0.2},
    "no wait tier": {"tiers": "static,yield,dynamic,joint"},
    "0.6.0's budgets": {"dynamic_budget": 1000, "joint_budget": 100},
    "reenter when-clear": {"reenter": "when-clear"},
}
FIGURES = Path(__file__).parent / "figures"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("mode", choices=("tradeoff", "scaling"))
    parser.add_argument("--instances", type=int, default=10, help="tradeoff: instances per map")
    parser.add_argument("--agents", default="32,64,128,256,512", help="scaling: agent counts")
    parser.add_argument("--scens", default="1:5", help="scaling: random scenarios")
    parser.add_argument("--out", default="results/bench-icmapf-tradeoff.db")
    args = parser.parse_args()
    limit_threads()
    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: print(line, file=sys.stderr))
    with ResultStore(args.out) as store:
        if args.mode == "tradeoff":
            tradeoff(dataset, store, args.instances)
        else:
            scaling(dataset, store, [int(a) for a in args.agents.split(",")], parse_list("--scens", args.scens))


def protocol_instances(dataset: Any, map_name: str, agents: int, count: int) -> list[Instance]:
    """The paper protocol's first ``count`` instances of a row: random scenarios 1-5, then seeds 1, 2, ..."""
    chosen = []
    if dataset.scenarios(map_name, "random"):
        chosen = [dataset.scenario(map_name, "random", k, agents) for k in range(1, min(count, 5) + 1)]
    seeds = range(1, count - len(chosen) + 1)
    return chosen + [dataset.generated(map_name, agents, seed) for seed in seeds]


def measure(store: ResultStore, params: dict[str, Any], instances: list[Instance], limit: float) -> dict[str, float]:
    solver = plugins.SOLVERS.get("icmapf")
    rows = [r for r, _ in run_all(solver, params, instances, store, limit, 4096, 0)]
    solved = [r for r in rows if r["status"] == "solved"]
    mean = statistics.mean
    return {
        "sr": 100.0 * len(solved) / len(rows),
        "iu": mean(r["information_units"] for r in solved) if solved else float("nan"),
        "ms": mean(r["makespan"] for r in solved) if solved else float("nan"),
        "runtime": statistics.median(r["runtime_s"] for r in rows),
    }


def tradeoff(dataset: Any, store: ResultStore, count: int) -> None:
    found: dict[str, dict[str, dict[str, float]]] = {}
    print("| map | agents | setting | SR % | mean MS | mean IU | median runtime s |\n|---|---|---|---|---|---|---|")
    for map_name, agents in ROWS.items():
        instances = protocol_instances(dataset, map_name, agents, count)
        found[map_name] = {}
        for label, params in SETTINGS.items():
            m = found[map_name][label] = measure(store, params, instances, 60.0)
            print(f"| {map_name} | {agents} | {label} | {m['sr']:.0f} | {m['ms']:.1f} | {m['iu']:.1f} | {m['runtime']:.2f} |",
                  flush=True)  # fmt: skip
    draw_tradeoff(found)


def draw_tradeoff(found: dict[str, dict[str, dict[str, float]]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(found), figsize=(4.2 * len(found), 3.8))
    for ax, (map_name, settings) in zip(axes, found.items()):
        for label, m in settings.items():
            star = label == "default"
            ax.scatter(m["ms"], m["iu"], marker="*" if star else "o", s=160 if star else 40, zorder=3,
                       color="tab:red" if star else "tab:blue")  # fmt: skip
            ax.annotate(f"{label} ({m['sr']:.0f} %)", (m["ms"], m["iu"]), fontsize=6, xytext=(3, 3),
                        textcoords="offset points")  # fmt: skip
        sr, ms, iu = PAPER[map_name][ROWS[map_name]]
        ax.scatter(ms, iu, marker="X", s=90, color="black", zorder=3)
        ax.annotate(f"paper ({sr} %)", (ms, iu), fontsize=7, xytext=(3, -9), textcoords="offset points")
        ax.set_yscale("log")
        ax.set_title(f"{map_name}, {ROWS[map_name]} agents", fontsize=9)
        ax.set_xlabel("mean makespan")
        ax.set_ylabel("mean IU (log)")
    fig.tight_layout()
    FIGURES.mkdir(exist_ok=True)
    fig.savefig(FIGURES / "icmapf-tradeoff.png", dpi=110)


def scaling(dataset: Any, store: ResultStore, counts: list[int], scens: list[int]) -> None:
    found: dict[str, dict[int, dict[str, float]]] = {}
    print("| map | agents | SR % | mean MS | mean IU | median runtime s |\n|---|---|---|---|---|---|")
    for map_name in ("random-64-64-20", "warehouse-10-20-10-2-1"):
        found[map_name] = {}
        for agents in counts:
            instances = [dataset.scenario(map_name, "random", k, agents) for k in scens]
            m = found[map_name][agents] = measure(store, {}, instances, 300.0)
            print(f"| {map_name} | {agents} | {m['sr']:.0f} | {m['ms']:.1f} | {m['iu']:.1f} | {m['runtime']:.2f} |",
                  flush=True)  # fmt: skip
    draw_scaling(found)


def draw_scaling(found: dict[str, dict[int, dict[str, float]]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.8))
    for map_name, by_count in found.items():
        counts = sorted(by_count)
        left.plot(counts, [by_count[n]["runtime"] for n in counts], marker="o", label=map_name)
        right.plot(counts, [by_count[n]["iu"] for n in counts], marker="o", label=map_name)
    for ax, what in ((left, "median runtime, s"), (right, "mean IU")):
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("agents")
        ax.set_ylabel(what)
        ax.legend(fontsize=7)
    left.axhline(30, color="grey", linestyle=":", linewidth=1)
    fig.tight_layout()
    FIGURES.mkdir(exist_ok=True)
    fig.savefig(FIGURES / "icmapf-scaling.png", dpi=110)


if __name__ == "__main__":
    main()
