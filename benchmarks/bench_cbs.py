"""CBS: side by side with pymapf's CBS, and success rates beside the paper's CBS row.

    python benchmarks/bench_cbs.py peer [--limit 30]      # ours vs pymapf, same process, same limit
    python benchmarks/bench_cbs.py success [--limit 120]  # through the harness: SR per row, both variants
    python benchmarks/bench_cbs.py independence [--limit 120]  # one search vs independence detection, 40-60 agents

``peer`` runs random-32-32-20 random scenarios 1-5 with the first 10, 15, 20,
25 and 30 agents; the ratio is pymapf time / our time on instances both solve.
``success`` runs the paper's protocol rows (random-32-32-20 10-60 agents,
warehouse 8 and 16) in isolated, bounded child processes and stores them in
``results/bench-cbs.db``. ``independence`` runs ``independence=false`` (one
search over all agents) and ``independence=true`` (the default since cbs
0.8.1) on the hardest random-32-32-20 rows the same way, per instance.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import pymapf

from harness import InformationLedger, SolveContext, plugins
from harness.campaign import run_all
from harness.model import sum_of_costs
from harness.runner import limit_threads
from harness.results.store import ResultStore
from harness_cbs import ConflictBasedSearch

PAPER_SR = {("random-32-32-20", 10): 100, ("random-32-32-20", 20): 100, ("random-32-32-20", 30): 100,
            ("random-32-32-20", 40): 90, ("random-32-32-20", 50): 65, ("random-32-32-20", 60): 40,
            ("warehouse-10-20-10-2-1", 8): 100, ("warehouse-10-20-10-2-1", 16): 100}  # fmt: skip


def peer(dataset, limit: float) -> list[str]:  # type: ignore[no-untyped-def]
    lines = ["| agents | scen | ours s | pymapf s | ratio | SOC ours / pymapf |", "|---|---|---|---|---|---|"]
    ratios, ours_solved, theirs_solved = [], 0, 0
    for agents in (10, 15, 20, 25, 30):
        for scen in (1, 2, 3, 4, 5):
            inst = dataset.scenario("random-32-32-20", "random", scen, agents)
            started = time.perf_counter()
            context = SolveContext(time.monotonic() + limit, limit, 0, InformationLedger(agents))
            mine = ConflictBasedSearch().solve(inst, context)
            a = time.perf_counter() - started
            problem = pymapf.MAPFProblem(pymapf.GridMap((~inst.grid.free).astype(int).tolist()),
                                         [pymapf.Agent(str(i), s, g) for i, (s, g) in enumerate(zip(inst.starts, inst.goals))])  # fmt: skip
            started = time.perf_counter()
            theirs = pymapf.solve(problem, "cbs", time_limit=limit)
            b = time.perf_counter() - started
            ok_a = mine.status == "solved" and a <= limit
            ok_b = theirs is not None and b <= limit
            ours_solved += ok_a
            theirs_solved += ok_b
            soc_a = sum_of_costs(mine.paths, inst.goals) if ok_a else "-"
            soc_b = theirs.sum_of_costs if ok_b else "-"
            ratio = f"{b / a:.1f}x" if ok_a and ok_b else "-"
            if ok_a and ok_b:
                ratios.append(b / a)
            lines.append(f"| {agents} | {scen} | {a:.3f}{'' if ok_a else ' (unsolved)'} | "
                         f"{b:.3f}{'' if ok_b else ' (unsolved)'} | {ratio} | {soc_a} / {soc_b} |")  # fmt: skip
            print(lines[-1], file=sys.stderr, flush=True)
    median = statistics.median(ratios) if ratios else float("nan")
    lines.append(f"\nSolved within {limit:g} s: ours {ours_solved}/25, pymapf {theirs_solved}/25; "
                 f"median ratio on the {len(ratios)} both solved: {median:.1f}x")  # fmt: skip
    return lines


def success(dataset, limit: float, basic_limit: float) -> list[str]:  # type: ignore[no-untyped-def]
    limit_threads()
    solver = plugins.SOLVERS.get("cbs")
    lines = ["| map | agents | paper SR % | improved SR % (median s) | basic SR % (median s) |", "|---|---|---|---|---|"]
    with ResultStore("results/bench-cbs.db") as store:
        for (map_name, agents), paper in PAPER_SR.items():
            chosen = [dataset.scenario(map_name, "random", k, agents) for k in (1, 2, 3, 4, 5)]
            cells = []
            for variant, bound in (("improved", limit), ("basic", basic_limit)):
                if variant == "basic" and agents > 30:
                    cells.append("not run")
                    continue
                rows = [r for r, _ in run_all(solver, {"variant": variant}, chosen, store, bound, 8192)]
                sr = 100.0 * sum(r["status"] == "solved" for r in rows) / len(rows)
                cells.append(f"{sr:.0f} ({statistics.median(r['runtime_s'] for r in rows):.2f})")
            lines.append(f"| {map_name} | {agents} | {paper} | {cells[0]} | {cells[1]} |")
            print(lines[-1], file=sys.stderr, flush=True)
    return lines


def independence(dataset, limit: float) -> list[str]:  # type: ignore[no-untyped-def]
    limit_threads()
    solver = plugins.SOLVERS.get("cbs")
    lines = ["| agents | scen | one search s | independence s | largest group | SOC one search / independence |",
             "|---|---|---|---|---|---|"]  # fmt: skip
    totals = {False: 0, True: 0}
    with ResultStore("results/bench-cbs.db") as store:
        for agents in (40, 50, 60):
            chosen = [dataset.scenario("random-32-32-20", "random", k, agents) for k in (1, 2, 3, 4, 5)]
            runs = {flag: [r for r, _ in run_all(solver, {"independence": flag}, chosen, store, limit, 8192)]
                    for flag in (False, True)}  # fmt: skip
            for scen, plain, grouped in zip((1, 2, 3, 4, 5), runs[False], runs[True]):
                cells = []
                for row in (plain, grouped):
                    ok = row["status"] == "solved"
                    totals[row is grouped] += ok
                    cells.append((f"{row['runtime_s']:.1f}" if ok else row["status"], row["sum_of_costs"] if ok else "-"))
                largest = json.loads(grouped["stats"] or "{}").get("id_largest_group", "-")
                lines.append(f"| {agents} | {scen} | {cells[0][0]} | {cells[1][0]} | {largest} | "
                             f"{cells[0][1]} / {cells[1][1]} |")  # fmt: skip
                print(lines[-1], file=sys.stderr, flush=True)
    lines.append(f"\nSolved within {limit:g} s: one search {totals[False]}/15, independence {totals[True]}/15")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("part", choices=("peer", "success", "independence"))
    parser.add_argument("--limit", type=float)
    parser.add_argument("--basic-limit", type=float, default=30.0)
    args = parser.parse_args()
    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: print(line, file=sys.stderr))
    if args.part == "peer":
        print("\n".join(peer(dataset, args.limit or 30.0)))
    elif args.part == "independence":
        print("\n".join(independence(dataset, args.limit or 120.0)))
    else:
        print("\n".join(success(dataset, args.limit or 120.0, args.basic_limit)))


if __name__ == "__main__":
    main()
