"""An example third-party solver plugin for mapf-harness.

Agents whose shortest path is longest go first (they have the least slack),
each planned by the harness's space-time A* around the agents before it. One
order only, so it can fail where ``pp`` would restart: an honest ``unsolved``.
"""

from __future__ import annotations

from typing import Callable

from harness import Instance, Parameter, SolveContext, Solver, SolverOutput, hookimpl
from harness.instances import obvious_infeasibility
from harness.search import DeadlineExceeded, distance_table, plan_in_order

__version__ = "0.1.0"


class LongestFirst(Solver):
    name = "longest-first"
    version = __version__
    central = True
    parameters = {
        "ties": Parameter("index", "how equal lengths are ordered: 'index' or 'reverse'", choices=("index", "reverse")),
    }

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        reason = obvious_infeasibility(instance)
        if reason:
            return SolverOutput("infeasible", message=reason)
        grid = instance.grid
        length = [distance_table(grid, g)[grid.index(s)] for s, g in zip(instance.starts, instance.goals)]
        sign = 1 if self.params["ties"] == "index" else -1
        order = sorted(range(instance.agents), key=lambda a: (-length[a], sign * a))
        try:
            paths = plan_in_order(grid, instance.starts, instance.goals, order, context.ledger, context.deadline)
        except DeadlineExceeded:
            return SolverOutput("timeout")
        return SolverOutput.solved(paths) if paths else SolverOutput("unsolved", message="the order failed")


@hookimpl
def register_solvers(register: Callable[[type[Solver]], None]) -> None:
    register(LongestFirst)
