"""A made-up solver and meter the core has never heard of: their declared
statistics and figures must reach the store, the frame, tables and figures."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from harness import InformationLedger, Instance, Meter, Parameter, SolveContext, Solver, SolverOutput, Statistic, hookimpl
from harness.model import Path
from harness.search import plan_in_order

DIRECTIONS = {(-1, 0): "up", (1, 0): "down", (0, -1): "left", (0, 1): "right"}


class InOrder(Solver):
    """Agents in index order, each around the ones before it."""

    name = "made-up"
    version = "1"
    statistics = (
        Statistic("probes", "agents planned", label="probes", figure="made-up-moves", axis="agents planned"),
        Statistic("moves_by_direction", "moves per direction", breakdown=True,
                  order=("up", "down", "left", "right"), figure="made-up-moves"),
    )  # fmt: skip

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        order = list(range(instance.agents))
        paths = plan_in_order(instance.grid, instance.starts, instance.goals, order, context.ledger, context.deadline)
        if not paths:
            return SolverOutput("unsolved")
        context.stats["probes"] = instance.agents
        moves = {name: 0 for name in DIRECTIONS.values()}
        for path in paths:
            for (r, c), (r2, c2) in zip(path, path[1:]):
                if (r, c) != (r2, c2):
                    moves[DIRECTIONS[(r2 - r, c2 - c)]] += 1
        context.stats["moves_by_direction"] = moves
        return SolverOutput.solved(paths)


class Careless(InOrder):
    """In order, but with ``careless=true`` it forgets the last agent's goal."""

    name = "careless"
    parameters = {"careless": Parameter(False, "drop the last agent's final step")}

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        output = super().solve(instance, context)
        if self.params["careless"] and output.paths and len(output.paths[-1]) > 1:
            output.paths[-1] = output.paths[-1][:-1]
        return output


class Hops(Meter):
    name = "hops"
    figures = (
        Statistic("hops", "timesteps agents spend moving", label="hops"),
        Statistic("hop_kinds", "timesteps by what agents do", breakdown=True, prefix="hop"),
    )

    def measure(self, instance: Instance, paths: Sequence[Path] | None, ledger: InformationLedger) -> dict[str, Any]:
        if paths is None:
            return {"hops": None, "hop_kinds": {}}
        moving = sum(a != b for p in paths for a, b in zip(p, p[1:]))
        waiting = sum(a == b for p in paths for a, b in zip(p, p[1:]))
        return {"hops": moving, "hop_kinds": {"move": moving, "wait": waiting}}


@hookimpl
def register_solvers(register: Callable[[type[Solver]], None]) -> None:
    register(InOrder)


@hookimpl
def register_meters(register: Callable[[type[Meter]], None]) -> None:
    register(Hops)
