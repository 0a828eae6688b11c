"""Two checkouts of the harness on the same runs, interleaved: is a change slower?

    python benchmarks/bench_side_by_side.py --base /path/to/old/.venv/bin/python \\
        cbs:random-32-32-20:1:50 icmapf:random-32-32-20:1:128 ... [--repeats 2] [--limit 120]

Each case is ``solver:map:scenario:agents``. For every case and repeat, the
base interpreter and this one (``--new``, default: the running one) each make
the run through the harness (an isolated child, validated), in alternating
order, so that the machine's noise falls on both alike. Printed: per case the
median solver runtime of each side (the child's own clock), their ratio
(base / new: above 1, the new code is faster), and whether status, sum of
costs and the solver's node counts agree.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

COUNTERS = ("hl_expanded", "hl_generated", "ll_expansions", "repairs", "iterations")


def worker(case: str, limit: float) -> dict[str, Any]:
    """One run of ``case`` with whichever harness this interpreter imports."""
    from harness import plugins
    from harness.runner import limit_threads, run_isolated

    limit_threads()  # what `harness run` does first: one BLAS thread per run, a bounded address space

    solver_name, map_name, scen, agents = case.split(":")
    registry = getattr(plugins, "SOLVERS", None)
    solver = registry.get(solver_name) if registry else plugins.get_solver(solver_name)  # type: ignore[attr-defined]
    datasets = getattr(plugins, "DATASETS", None)
    dataset_cls = datasets.get("movingai") if datasets else plugins.get_dataset("movingai")  # type: ignore[attr-defined]
    dataset = dataset_cls(notify=lambda line: None)
    if not dataset.fetched:
        dataset.fetch()
    instance = dataset.scenario(map_name, "random", int(scen), int(agents))
    params = solver().params
    result = run_isolated(solver, params, instance, limit, 8192, 0)
    counters = {k: result.stats[k] for k in COUNTERS if k in result.stats}
    return {"status": result.status, "soc": result.sum_of_costs, "runtime_s": result.runtime_s, "counters": counters}


def run_side(python: str, case: str, limit: float) -> dict[str, Any]:
    """One run with the checkout ``python`` belongs to (run from that checkout's
    root, so that nothing of the other checkout is importable)."""
    venv = Path(python).absolute().parent.parent
    root = venv.parent if venv.name == ".venv" else None
    command = [python, str(Path(__file__).resolve()), "--worker", case, "--limit", str(limit)]
    done = subprocess.run(command, capture_output=True, text=True, check=True, cwd=root)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("cases", nargs="+")
    parser.add_argument("--base", help="the interpreter of the checkout to compare against")
    parser.add_argument("--new", default=sys.executable)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--limit", type=float, default=120.0)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(worker(args.cases[0], args.limit)))
        return
    print("| case | base s | new s | base / new | same status, SOC and counters |")
    print("|---|---|---|---|---|")
    ratios = []
    for case in args.cases:
        runs: dict[str, list[dict[str, Any]]] = {"base": [], "new": []}
        for repeat in range(args.repeats):
            order = ("base", "new") if repeat % 2 == 0 else ("new", "base")
            for side in order:
                runs[side].append(run_side(args.base if side == "base" else args.new, case, args.limit))
        base, new = (statistics.median(r["runtime_s"] for r in runs[s]) for s in ("base", "new"))
        same = all(
            (a["status"], a["soc"], a["counters"]) == (b["status"], b["soc"], b["counters"])
            for a in runs["base"]
            for b in runs["new"]
        )
        ratios.append(base / new)
        status = runs["new"][0]["status"]
        print(f"| {case} ({status}) | {base:.3f} | {new:.3f} | {base / new:.2f} | {'yes' if same else 'NO'} |", flush=True)
    print(f"\nGeometric mean of base / new over {len(ratios)} cases: {statistics.geometric_mean(ratios):.3f}")


if __name__ == "__main__":
    main()
