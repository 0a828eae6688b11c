"""IC-MAPF against the paper's own per-agent-count results.

    python benchmarks/bench_icmapf.py [--maps random-32-32-20,...] [--scens 1:5] [--time-limit 60]
    python benchmarks/bench_icmapf.py --results results/paper-icmapf.db

The second form runs nothing: it reads a sweep's results (the paper protocol,
``experiments/paper-icmapf.toml``: 20 instances per row) and prints each row's
SR, mean MS, mean / median / 90th-percentile IU and runtime beside the paper's
numbers, with the target misses.

Runs through the harness itself (isolated child per run, validated, stored in
``results/bench-icmapf.db``, so an interrupted benchmark resumes), on random
scenarios 1-5 (seeded generated instances for den312d), then prints each row
beside the paper's numbers (appendix copy of Table 1: SR % / MS / IU, mean of
20 instances) and the runtime distribution.
"""

from __future__ import annotations

import argparse
import statistics
import sys

from harness import plugins
from harness.errors import HarnessError
from harness.campaign import run_all
from harness.runner import limit_threads
from harness.selection import parse_list
from harness.results.store import ResultStore

# map -> agents -> (SR %, MS, IU) for IC-MAPF, from the paper (None: not reported).
PAPER = {
    "random-32-32-20": {10: (100, 50.5, 3.6), 20: (100, 56.0, 18.8), 30: (100, 55.5, 66.3), 40: (100, 107.0, 48.8),
                        50: (100, 61.4, 221.4), 60: (100, 128.2, 214.2), 70: (100, 65.5, 2158.2),
                        80: (100, 71.8, 1405.5), 90: (95, 82.8, 1909.0), 100: (85, 76.5, 3553.8), 128: (0, None, None)},
    "random-64-64-20": {10: (100, 108.0, 0.9), 20: (100, 115.6, 6.2), 30: (100, 118.2, 23.4), 40: (100, 122.6, 45.0),
                        50: (100, 124.0, 109.8), 60: (100, 130.2, 110.8), 70: (100, 128.2, 183.0),
                        80: (100, 128.7, 211.9), 90: (95, 130.4, 245.4), 100: (90, 130.1, 462.1),
                        128: (5, 132.0, 607.6)},
    "den312d": {8: (100, 115.3, 3.6), 16: (100, 124.0, 21.8), 32: (100, 136.7, 105.2), 64: (100, 153.1, 759.9),
                128: (0, None, None)},
    "warehouse-10-20-10-2-1": {8: (100, 192.8, 0.8), 16: (100, 215.1, 1.0), 32: (100, 220.3, 10.7),
                               64: (100, 227.6, 23.6), 128: (100, 234.7, 139.1)},
}  # fmt: skip
# The best success rate any method reached at 128 agents in the paper: the target there.
BEST_AT_128 = {"random-32-32-20": 70, "random-64-64-20": 15, "den312d": 90, "warehouse-10-20-10-2-1": 100}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--maps", default=",".join(PAPER))
    parser.add_argument("--scens", default="1:5")
    parser.add_argument("--agents", help="restrict agent counts, e.g. 10:50:10")
    parser.add_argument("--time-limit", type=float, default=60.0)
    parser.add_argument("--out", default="results/bench-icmapf.db")
    parser.add_argument("--results", help="read this results file (a sweep's) instead of running")
    args = parser.parse_args()
    if args.results:
        print(from_results(args.results))
        return
    limit_threads()
    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: print(line, file=sys.stderr))
    solver = plugins.SOLVERS.get("icmapf")
    numbers = parse_list("--scens", args.scens)
    wanted = set(parse_list("--agents", args.agents)) if args.agents else None
    lines = ["| map | agents | SR % (paper) | MS (paper) | IU (paper) | runtime s: median / p90 / max | target misses |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    with ResultStore(args.out) as store:
        for map_name in args.maps.split(","):
            for agents, paper in PAPER[map_name].items():
                if wanted is not None and agents not in wanted:
                    continue
                if dataset.scenarios(map_name, "random"):
                    chosen = [dataset.scenario(map_name, "random", k, agents) for k in numbers]
                else:
                    chosen = [dataset.generated(map_name, agents, k) for k in numbers]
                rows = [r for r, _ in run_all(solver, {}, chosen, store, args.time_limit, 4096, 0,
                                              on_event=_progress)]  # fmt: skip
                lines.append(_row(map_name, agents, paper, rows))
                print(lines[-1], file=sys.stderr, flush=True)
    print("\n".join(lines))


def from_results(path: str) -> str:
    """The protocol table of a results file: one row per (map, agents) of ``PAPER`` it holds."""
    with ResultStore(path, readonly=True) as store:
        runs = [r for r in store.runs() if r["solver"] == "icmapf"]
    lines = [
        "| map | agents | runs | SR % (paper) | MS (paper) | IU mean (paper) | IU median / p90 |"
        " runtime s: median / p90 / max | target misses |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for map_name, rows in PAPER.items():
        for agents, paper in rows.items():
            mine = [r for r in runs if r["map"] == map_name and r["agents"] == agents]
            if mine:
                lines.append(_row(map_name, agents, paper, mine, spread=True))
    return "\n".join(lines)


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def _progress(kind: str, instance, row) -> None:  # type: ignore[no-untyped-def]
    if kind == "finished":
        print(f"  {instance.provenance.label}: {row['status']} in {row['runtime_s']:.1f} s, IU {row['information_units']}",
              file=sys.stderr, flush=True)  # fmt: skip


def _row(map_name: str, agents: int, paper: tuple, rows: list, spread: bool = False) -> str:  # type: ignore[type-arg]
    solved = [r for r in rows if r["status"] == "solved"]
    sr = 100.0 * len(solved) / len(rows)
    ms = statistics.mean(r["makespan"] for r in solved) if solved else None
    iu = statistics.mean(r["information_units"] for r in solved) if solved else None
    times = sorted(r["runtime_s"] for r in rows)
    p90 = _percentile(times, 0.9)
    p_sr, p_ms, p_iu = paper
    target_sr = BEST_AT_128[map_name] if agents == 128 else p_sr
    misses = []
    if sr < target_sr:
        misses.append(f"SR {sr:.0f} < {target_sr}")
    if p_ms is not None and ms is not None and ms > p_ms:
        misses.append(f"MS +{ms - p_ms:.1f}")
    if p_iu is not None and iu is not None and iu > p_iu:
        misses.append(f"IU {iu / p_iu:.2f}x")
    if agents <= 100 and statistics.median(times) > 10:
        misses.append("median runtime > 10 s")

    def fmt(v: float | None, d: int = 1) -> str:
        return "-" if v is None else f"{v:.{d}f}"

    runtime = f"{statistics.median(times):.2f} / {p90:.2f} / {times[-1]:.2f}"
    missed = ", ".join(misses) or "none"
    if spread:
        ius = [r["information_units"] for r in solved]
        tail = f"{statistics.median(ius):.1f} / {_percentile(ius, 0.9):.1f}" if ius else "-"
        return (f"| {map_name} | {agents} | {len(rows)} | {sr:.0f} ({p_sr}) | {fmt(ms)} ({fmt(p_ms)}) | "
                f"{fmt(iu)} ({fmt(p_iu)}) | {tail} | {runtime} | {missed} |")  # fmt: skip
    return (f"| {map_name} | {agents} | {sr:.0f} ({p_sr}) | {fmt(ms)} ({fmt(p_ms)}) | {fmt(iu)} ({fmt(p_iu)}) | "
            f"{runtime} | {missed} |")  # fmt: skip


if __name__ == "__main__":
    try:
        main()
    except HarnessError as error:  # a missing or unreadable results file: one line, no traceback
        sys.exit(f"bench_icmapf: {error}")
