"""Planning agents one after another, each around the paths of those before it.

The building block of prioritized planning, and of any method that replans a
group of agents in sequence (repair phases, large neighbourhood search).
"""

from __future__ import annotations

from collections.abc import Sequence

from ..ledger import InformationLedger
from ..model import Cell, GridMap
from .spacetime import ReservationTable, space_time_astar


def plan_in_order(
    grid: GridMap,
    starts: Sequence[Cell],
    goals: Sequence[Cell],
    order: Sequence[int],
    ledger: InformationLedger | None = None,
    deadline: float | None = None,
) -> list[list[Cell]] | None:
    """Paths for the agents in ``order``, or ``None`` as soon as one cannot be planned.

    Each agent treats the earlier agents' paths as reservations (resting at
    their goals for good); when a ``ledger`` is given each agent is recorded as
    receiving them, one IU per (cell, timestep) of another agent.
    """
    table = ReservationTable(grid)
    paths: list[list[Cell]] = [[] for _ in starts]
    planned: list[int] = []
    for agent in order:
        if ledger is not None:
            items = [(other, r, c, t) for other in planned for t, (r, c) in enumerate(paths[other])]
            ledger.disclose(agent, "reservation", items)
        path = space_time_astar(grid, starts[agent], goals[agent], table, deadline=deadline)
        if path is None:
            return None
        table.reserve_path(path)
        paths[agent] = path
        planned.append(agent)
    return paths
