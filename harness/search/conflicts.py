"""Conflict detection under stay-at-target, for solvers (the validator has its own).

``detect`` finds every vertex, edge and target conflict of a set of plans in
one pass over their moving parts plus a table of resting agents: time linear in
the total path length.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from ..model import Cell


@dataclass(frozen=True)
class Conflict:
    """``time`` is the vertex conflict's timestep, or the departure time of a swap."""

    time: int
    kind: str  # "vertex", "edge", or "target" (one agent is resting at its goal)
    cells: tuple[Cell, ...]  # the conflict set Δc
    agents: tuple[int, int]
    resting: int | None = None  # for "target": the agent resting at its goal


def rest_time(path: Sequence[Cell]) -> int:
    """First timestep from which the agent never moves again."""
    t = len(path) - 1
    while t > 0 and path[t - 1] == path[-1]:
        t -= 1
    return t


def at(path: Sequence[Cell], t: int) -> Cell:
    return path[t] if t < len(path) else path[-1]


def detect(paths: Sequence[Sequence[Cell]]) -> list[Conflict]:
    """All conflicts, earliest first, naming every pair of agents involved (three
    agents on one cell give three conflicts). One pass over each path's moving part plus
    a table of resting agents: O(sum of path lengths)."""
    rests = [rest_time(p) for p in paths]
    resting: dict[Cell, tuple[int, int]] = {p[-1]: (a, rests[a]) for a, p in enumerate(paths)}
    occupied: dict[tuple[Cell, int], list[int]] = {}
    moves: dict[tuple[int, Cell, Cell], list[int]] = {}
    found: list[Conflict] = []
    for agent, path in enumerate(paths):
        for t in range(rests[agent]):
            cell = path[t]
            there = occupied.setdefault((cell, t), [])
            for other in there:  # every pair, so that replacing one plan loses none
                found.append(Conflict(t, "vertex", (cell,), (other, agent)))
            there.append(agent)
            parked = resting.get(cell)
            if parked is not None and parked[0] != agent and t >= parked[1]:
                found.append(Conflict(t, "target", (cell,), (parked[0], agent), parked[0]))
            following = path[t + 1]
            if following != cell:
                for other in moves.get((t, following, cell), ()):
                    found.append(Conflict(t, "edge", (cell, following), (other, agent)))
                moves.setdefault((t, cell, following), []).append(agent)
    found.sort(key=lambda c: (c.time, c.agents))
    return found
