"""Corridor reasoning (Li et al. 2020): one split for a head-on meeting in a
corridor, instead of one split per timestep the two agents could trade.

Two agents crossing a corridor (length ``k``) in opposite directions cannot
overlap in it, so in every solution one of them reaches its exit late: agent
1 reaches its exit ``x1`` no earlier than ``min(b1, t2 + k + 1)``, or agent 2
reaches ``x2`` no earlier than ``min(b2, t1 + k + 1)``, where ``t`` is an
agent's earliest arrival at its exit and ``b`` its earliest arrival there
around the corridor. Each child forbids its agent's exit up to that bound.
Both children exclude the current paths, and every solution keeps to one.
"""

from __future__ import annotations

from typing import Callable

from harness.model import Cell, GridMap
from harness.search.conflicts import Conflict, at
from harness.search.corridor import Corridor, corridor

# arrival(agent, cell, avoid): the agent's earliest arrival at ``cell`` under
# its constraints, keeping out of ``avoid``; None if it cannot get there.
Arrival = Callable[[int, Cell, frozenset[Cell] | None], int | None]


def corridor_split(grid: GridMap, conflict: Conflict, paths: list[list[Cell]], starts: tuple[Cell, ...],
                   goals: tuple[Cell, ...], arrival: Arrival) -> list[tuple[int, Cell, int]] | None:  # fmt: skip
    """``[(agent, exit, last), (other, exit, last)]``: each child keeps its agent
    off its exit during ``0..last``. ``None`` when the conflict is not a
    head-on meeting in a corridor the reasoning applies to."""
    if conflict.kind not in ("vertex", "edge"):
        return None
    found: Corridor | None = None
    for cell in conflict.cells:
        found = corridor(grid, cell)
        if found is not None:
            break
    if found is None:
        return None
    zone = found.interior | set(found.ends)
    if any(starts[a] in zone or goals[a] in zone for a in conflict.agents):
        return None  # an agent that starts or stops in the corridor need not cross it
    after = conflict.time + (1 if conflict.kind == "edge" else 0)
    exits = [_exit(paths[a], after, found) for a in conflict.agents]
    if None in exits or exits[0] == exits[1]:
        return None  # not heading out at opposite ends
    earliest = [arrival(a, x, None) for a, x in zip(conflict.agents, exits)]  # type: ignore[arg-type]
    if None in earliest:
        return None
    around = [arrival(a, x, found.interior) for a, x in zip(conflict.agents, exits)]  # type: ignore[arg-type]
    split = []
    for i, agent in enumerate(conflict.agents):
        other_first = earliest[1 - i] + found.length  # type: ignore[operator]
        last = other_first if around[i] is None else min(around[i] - 1, other_first)  # type: ignore[operator]
        if _first_visit(paths[agent], exits[i]) > last:  # type: ignore[arg-type]
            return None  # this child would keep the current path: no progress
        split.append((agent, exits[i], last))
    return split  # type: ignore[return-value]


def _exit(path: list[Cell], after: int, found: Corridor) -> Cell | None:
    """The first end of the corridor the path reaches from ``after`` on."""
    for t in range(after, len(path)):
        if at(path, t) in found.ends:
            return at(path, t)
    return None


def _first_visit(path: list[Cell], cell: Cell) -> int:
    return next((t for t, here in enumerate(path) if here == cell), 1 << 30)
