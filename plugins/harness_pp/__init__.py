"""Prioritized planning (``pp``): agents in a fixed order, each planned by
space-time A* around the paths of the agents before it; on failure, restart
under a new random order.

Each agent receives the higher-priority paths as reservations, one IU per
(cell, timestep) of another agent: that is what a centralized method consumes.
"""

from __future__ import annotations

import random
from typing import Callable

from harness import Instance, Parameter, SolveContext, Solver, SolverOutput, hookimpl
from harness.instances import obvious_infeasibility
from harness.search import DeadlineExceeded, distance_table, plan_in_order

__version__ = "0.1.0"


class PrioritizedPlanning(Solver):
    name = "pp"
    version = __version__
    central = True
    parameters = {
        "restarts": Parameter(100, "new random orders tried after the first order fails"),
        "order": Parameter(
            "index",
            "first order: 'index' (scenario order) or 'distance' (longest shortest path first)",
            choices=("index", "distance"),
        ),
    }

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        grid, starts, goals = instance.grid, instance.starts, instance.goals
        proof = obvious_infeasibility(instance)
        if proof:
            return SolverOutput("infeasible", message=proof)
        order = list(range(instance.agents))
        if self.params["order"] == "distance":
            lengths = [distance_table(grid, g)[grid.index(s)] for s, g in zip(starts, goals)]
            order.sort(key=lambda a: -lengths[a])
        rng = random.Random(context.seed)
        context.stats.update(restarts=0, attempts=0)
        try:
            for attempt in range(self.params["restarts"] + 1):
                context.stats["attempts"] = attempt + 1
                paths = plan_in_order(grid, starts, goals, order, context.ledger, context.deadline)
                if paths is not None:
                    return SolverOutput.solved(paths)
                context.stats["restarts"] = attempt + 1
                rng.shuffle(order)
        except DeadlineExceeded:
            return SolverOutput("timeout", message=f"deadline passed after {context.stats['restarts']} restarts")
        return SolverOutput("unsolved", message=f"no order of {self.params['restarts'] + 1} tried worked")


@hookimpl
def register_solvers(register: Callable[[type[Solver]], None]) -> None:
    register(PrioritizedPlanning)
