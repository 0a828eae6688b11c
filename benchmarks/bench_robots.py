"""A 5-robot, 20-step TurtleBot4 rehearsal: wall time on ``--sim kinematic``
and on ``--sim ros`` (default speedup), noise and slip off, same plan.

    python benchmarks/bench_robots.py [--repeats 3]

The plan: on the 6x6 lab grid, robot ``i`` walks row ``i`` from column 0 to 5
and back, twice (20 steps, three 180-degree turns each). ``--sim ros`` needs
the ``ros`` extra and ``harness robots setup``; it runs on this host with a
random ``ROS_DOMAIN_ID`` and localhost-only discovery.
"""

from __future__ import annotations

import argparse
import os
import random
import statistics
import time

from harness import Instance
from harness.testing import grid


def plan() -> tuple[Instance, list[list[tuple[int, int]]]]:
    there = list(range(6))
    columns = there + there[-2::-1] + there[1:] + there[-2:0:-1] + [0]  # 0..5..0..5..1,0: 21 cells, 20 steps
    paths = [[(row, col) for col in columns] for row in range(5)]
    lab = grid(*["......"] * 6, name="lab-6x6")
    return Instance(lab, tuple(p[0] for p in paths), tuple(p[-1] for p in paths)), paths


def rehearse(sim: str) -> tuple[float, float, int]:
    """Wall seconds, simulated seconds and execution messages of one rehearsal."""
    from harness_turtlebot4 import TurtleBot4

    instance, paths = plan()
    options = TurtleBot4.options({"sim": sim, "noise": 0.0, "slip": 0.0})
    started = time.perf_counter()
    report = TurtleBot4().execute(instance, paths, options)
    wall = time.perf_counter() - started
    assert report.completed, report.problems
    return wall, report.details["execution_time_s"], report.details["execution_messages"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 101)))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    for sim in ("kinematic", "ros"):
        runs = [rehearse(sim) for _ in range(args.repeats)]
        walls = [wall for wall, _, _ in runs]
        print(
            f"--sim {sim}: wall median {statistics.median(walls):.2f} s (min {min(walls):.2f}, max {max(walls):.2f}), "
            f"simulated {runs[0][1]:.1f} s, execution messages {runs[0][2]}"
        )


if __name__ == "__main__":
    main()
