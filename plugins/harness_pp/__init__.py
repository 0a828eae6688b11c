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
from harness.model import Cell
from harness.search import DeadlineExceeded, ReservationTable, distance_table, space_time_astar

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
        context.stats.update(restarts=0, expansions_calls=0)
        try:
            for attempt in range(self.params["restarts"] + 1):
                paths = self._attempt(instance, order, context)
                if paths is not None:
                    return SolverOutput.solved(paths)
                context.stats["restarts"] = attempt + 1
                rng.shuffle(order)
        except DeadlineExceeded:
            return SolverOutput("timeout", message=f"deadline passed after {context.stats['restarts']} restarts")
        return SolverOutput("unsolved", message=f"no order of {self.params['restarts'] + 1} tried worked")

    def _attempt(self, instance: Instance, order: list[int], context: SolveContext) -> list[list[Cell]] | None:
        table = ReservationTable(instance.grid)
        paths: list[list[Cell]] = [[] for _ in range(instance.agents)]
        planned: list[int] = []
        for agent in order:
            context.ledger.disclose(
                agent,
                "reservation",
                [(other, r, c, t) for other in planned for t, (r, c) in enumerate(paths[other])],
            )
            context.stats["expansions_calls"] += 1
            path = space_time_astar(
                instance.grid, instance.starts[agent], instance.goals[agent], table, deadline=context.deadline
            )
            if path is None:
                return None
            table.reserve_path(path)
            paths[agent] = path
            planned.append(agent)
        return paths


@hookimpl
def register_solvers(register: Callable[[type[Solver]], None]) -> None:
    register(PrioritizedPlanning)
