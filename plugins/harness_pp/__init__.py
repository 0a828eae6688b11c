"""Prioritized planning (``pp``): agents in a fixed order, each planned by
space-time A* around the paths of the agents before it; on failure, restart
under a new random order.

Each agent receives the higher-priority paths as reservations, one IU per
(cell, timestep) of another agent: that is what a centralized method consumes.
See ``README.md`` in this folder.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from enum import Enum
from typing import Any

from harness import Instance, Parameter, SolveContext, Solver, SolverOutput, Statistic, hookimpl
from harness.instances import obvious_infeasibility
from harness.search import DeadlineExceeded, distance_table, plan_in_order

__version__ = "0.1.0"


class FirstOrder(Enum):
    """The priority order tried first (later ones are random shuffles of it)."""

    INDEX = "index"  # scenario order
    DISTANCE = "distance"  # longest shortest path first


class PrioritizedPlanning(Solver):
    name = "pp"
    version = __version__
    central = True
    parameters = {
        "restarts": Parameter(100, "new random orders tried after the first order fails", minimum=0),
        "order": Parameter(
            FirstOrder.INDEX.value,
            "first order: 'index' (scenario order) or 'distance' (longest shortest path first)",
            choices=tuple(o.value for o in FirstOrder),
        ),
    }
    statistics = (
        Statistic("attempts", "priority orders tried (the first one included)"),
        Statistic("restarts", "orders that failed, each followed by a new random order if any are left"),
    )

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self.first_order = FirstOrder(self.params["order"])

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        proof = obvious_infeasibility(instance)
        if proof:
            return SolverOutput("infeasible", message=proof)
        grid, starts, goals = instance.grid, instance.starts, instance.goals
        order = self._first(instance)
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

    def _first(self, instance: Instance) -> list[int]:
        """The first priority order (agent indices, highest priority first)."""
        order = list(range(instance.agents))
        if self.first_order is FirstOrder.DISTANCE:
            grid = instance.grid
            lengths = [distance_table(grid, g)[grid.index(s)] for s, g in zip(instance.starts, instance.goals)]
            order.sort(key=lambda a: -lengths[a])
        return order


@hookimpl
def register_solvers(register: Callable[[type[Solver]], None]) -> None:
    register(PrioritizedPlanning)
