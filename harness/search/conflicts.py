"""Conflict detection under stay-at-target, for solvers (the validator has its own).

``detect`` finds every vertex, edge and target conflict of a set of plans in
one pass over their moving parts plus a table of resting agents: time linear in
the total path length.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum

from ..model import Cell


class ConflictKind(StrEnum):
    """How two plans collide. A ``str`` enum: each member equals its value
    (``ConflictKind.VERTEX == "vertex"``), so kinds compare equal to their names as strings."""

    #: Two agents at one cell at one timestep, lower agent first; ``cells`` is that one cell.
    VERTEX = "vertex"
    #: Two agents swap cells between ``time`` and ``time + 1``; ``cells`` is
    #: ``(from, to)`` as the second agent of ``agents`` moves.
    EDGE = "edge"
    #: An agent moves through a cell where another already rests at its goal
    #: for good; ``agents`` is ``(resting, moving)`` and ``cells`` that one cell.
    TARGET = "target"


@dataclass(frozen=True)
class Conflict:
    """One collision of two agents' plans.

    ``time`` is the vertex or target conflict's timestep, or the departure
    time of a swap. ``kind`` may be given as its string (``"vertex"``); it is
    stored as a ``ConflictKind``, so an unknown kind cannot be built.
    """

    time: int
    kind: ConflictKind
    cells: tuple[Cell, ...]  # the conflict set Δc
    agents: tuple[int, int]
    resting: int | None = None  # for a target conflict: the agent resting at its goal

    def __post_init__(self) -> None:
        if type(self.kind) is not ConflictKind:
            object.__setattr__(self, "kind", ConflictKind(self.kind))


def rest_time(path: Sequence[Cell]) -> int:
    """First timestep from which the agent never moves again."""
    t = len(path) - 1
    while t > 0 and path[t - 1] == path[-1]:
        t -= 1
    return t


def at(path: Sequence[Cell], t: int) -> Cell:
    """Where the agent following ``path`` is at ``t`` (its last cell once it has ended)."""
    return path[t] if t < len(path) else path[-1]


def detect(paths: Sequence[Sequence[Cell]]) -> list[Conflict]:
    """All conflicts, earliest first, naming every pair of agents involved
    (three agents on one cell give three conflicts).

    One pass over each path's moving part plus a table of resting agents:
    O(sum of path lengths).
    """
    vertex, edge, target = ConflictKind.VERTEX, ConflictKind.EDGE, ConflictKind.TARGET  # locals: the loop is hot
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
                found.append(Conflict(t, vertex, (cell,), (other, agent)))
            there.append(agent)
            parked = resting.get(cell)
            if parked is not None and parked[0] != agent and t >= parked[1]:
                found.append(Conflict(t, target, (cell,), (parked[0], agent), parked[0]))
            following = path[t + 1]
            if following != cell:
                for other in moves.get((t, following, cell), ()):
                    found.append(Conflict(t, edge, (cell, following), (other, agent)))
                moves.setdefault((t, cell, following), []).append(agent)
    found.sort(key=lambda c: (c.time, c.agents))
    return found
