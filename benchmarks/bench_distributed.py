"""IC-MAPF planning in process against ``transport=ros`` (each agent its own
ROS 2 node, started here): wall time per instance, and the alerts and IU the
ledger recorded beside those the agent nodes counted.

    python benchmarks/bench_distributed.py [--repeats 2]

Instances: the five lab problems (5 robots, 6x6) and the builtin 8x8 maze with
6 agents generated with seed 28 (with IC-MAPF 0.1.0 every tier resolved a conflict there). Needs
the ``ros`` extra; runs on this host with a random ``ROS_DOMAIN_ID`` and
localhost-only discovery.
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import time
from typing import Any

from harness import InformationLedger, Instance, SolveContext, plugins
from harness.selection import Selection, instances


def chosen() -> list[tuple[str, Instance]]:
    lab = plugins.DATASETS.get("lab")()
    selection = Selection(maps=[lab.default_map], agents=[5], scen_type="random", scens=[1, 2, 3, 4, 5], seed=0)
    found = [(f"lab {i.provenance.label.split()[1]}", i) for i in instances(lab, selection, lambda line: None)]
    return [*found, ("maze-8-8 n=6 seed 28", plugins.DATASETS.get("builtin")().generated("maze-8-8", 6, 28))]


def plan(instance: Instance, transport: str) -> tuple[float, int, int, dict[str, Any]]:
    solver = plugins.SOLVERS.get("icmapf")(transport=transport)
    ledger, stats = InformationLedger(len(instance.starts)), {}
    context = SolveContext(ledger=ledger, seed=0, deadline=time.monotonic() + 300, stats=stats, time_limit=300)
    started = time.perf_counter()
    output = solver.solve(instance, context)
    wall = time.perf_counter() - started
    assert output.status == "solved", output.message
    return wall, len(ledger), ledger.information_units, stats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=2)
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 101)))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print("| instance | in process, wall | transport=ros, wall | alerts (ledger / heard) | IU (ledger / heard) |")
    print("|---|---|---|---|---|")
    for name, instance in chosen():
        local = [plan(instance, "in-process")[0] for _ in range(args.repeats)]
        remote = [plan(instance, "ros") for _ in range(args.repeats)]
        _, alerts, units, stats = remote[0]
        print(
            f"| {name} | {statistics.median(local) * 1000:.0f} ms | "
            f"{statistics.median(r[0] for r in remote):.2f} s | {alerts} / {stats['alerts_heard']} | "
            f"{units} / {stats['iu_heard']} |"
        )


if __name__ == "__main__":
    main()
