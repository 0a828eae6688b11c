"""The ``dry-run`` executor: the paper's lockstep protocol without robots.

Each step the controller sends every robot its next cell; a robot rotates in
place (acknowledges), drives one cell forward (acknowledges), and the
controller advances only when every robot has done both. It counts the
messages a real fleet would exchange and re-checks each step for collisions,
so a plan can be rehearsed before a lab session.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from harness import ExecutionReport, Executor, Instance, Parameter, hookimpl
from harness.model import Cell, Path, position

__version__ = "0.1.0"

HEADINGS = {(-1, 0): 90, (1, 0): 270, (0, -1): 180, (0, 1): 0}


class DryRun(Executor):
    name = "dry-run"
    parameters = {
        "initial_heading": Parameter(
            0, "degrees every robot faces at the start (0: +col, 90: -row)", choices=(0, 90, 180, 270)
        ),
    }

    def execute(self, instance: Instance, paths: Sequence[Path], options: dict[str, Any]) -> ExecutionReport:
        robots = len(paths)
        horizon = max((len(p) for p in paths), default=1)
        heading = [options["initial_heading"]] * robots
        trace: list[list[Cell]] = [[position(p, 0) for p in paths]]
        problems: list[str] = []
        messages = 0
        rotations = 0
        for t in range(1, horizon):
            before, after = trace[-1], [position(p, t) for p in paths]
            for robot in range(robots):
                messages += 1  # step command
                move = (after[robot][0] - before[robot][0], after[robot][1] - before[robot][1])
                if move == (0, 0):
                    messages += 2  # both acknowledgements, nothing to do
                    continue
                if move not in HEADINGS:
                    problems.append(f"t={t}: robot {robot} asked to jump {before[robot]} -> {after[robot]}")
                    continue
                if HEADINGS[move] != heading[robot]:
                    rotations += 1
                    heading[robot] = HEADINGS[move]
                messages += 2
            if len(set(after)) < robots:
                problems.append(f"t={t}: two robots in one cell")
            for a in range(robots):
                for b in range(a + 1, robots):
                    if after[a] == before[b] and after[b] == before[a] and after[a] != before[a]:
                        problems.append(f"t={t}: robots {a} and {b} swap cells")
            trace.append(after)
        return ExecutionReport(not problems, horizon - 1, messages, trace, problems, {"rotations": rotations})


@hookimpl
def register_executors(register: Callable[[type[Executor]], None]) -> None:
    register(DryRun)
