"""S2, centralized detection (the core's ``detect``) and the occupancy index the
coordinator re-simulates repairs against. This is the coordinator's tool;
agents never see it."""

from __future__ import annotations

from collections.abc import Sequence

from harness.model import Cell
from harness.search.conflicts import Conflict, at, detect, rest_time

__all__ = ["Conflict", "Occupancy", "at", "detect", "rest_time"]


class Occupancy:
    """Where every agent is when, for re-simulating one agent's candidate plan
    against all the others (the coordinator's soundness check)."""

    def __init__(self, paths: Sequence[Sequence[Cell]]) -> None:
        self.paths = [list(p) for p in paths]
        self.cells: dict[tuple[Cell, int], set[int]] = {}
        self.moves: dict[tuple[int, Cell, Cell], set[int]] = {}
        self.resting: dict[Cell, tuple[int, int]] = {}
        for agent, path in enumerate(self.paths):
            self._add(agent, path)

    def _add(self, agent: int, path: list[Cell]) -> None:
        rest = rest_time(path)
        for t in range(rest):
            self.cells.setdefault((path[t], t), set()).add(agent)
            if path[t + 1] != path[t]:
                self.moves.setdefault((t, path[t], path[t + 1]), set()).add(agent)
        self.resting[path[-1]] = (agent, rest)

    def _remove(self, agent: int, path: list[Cell]) -> None:
        rest = rest_time(path)
        for t in range(rest):
            self.cells[(path[t], t)].discard(agent)
            if path[t + 1] != path[t]:
                self.moves[(t, path[t], path[t + 1])].discard(agent)
        if self.resting.get(path[-1], (None,))[0] == agent:
            del self.resting[path[-1]]

    def replace(self, agent: int, path: list[Cell]) -> None:
        self._remove(agent, self.paths[agent])
        self.paths[agent] = list(path)
        self._add(agent, self.paths[agent])

    def clashes(self, agent: int, path: Sequence[Cell], first: int, last: int) -> set[int]:
        """Other agents that ``path`` collides with at a timestep in ``first..last``."""
        return {other for _, _, other in self.collisions(agent, path, first, last)}

    def collisions(self, agent: int, path: Sequence[Cell], first: int, last: int) -> list[tuple[int, Cell, int]]:
        """``(t, cell, other)`` for every collision of ``path`` in ``first..last``
        (for a swap, the cell ``path`` moves into)."""
        found: list[tuple[int, Cell, int]] = []
        rest = rest_time(path)
        for t in range(first, last + 1):
            cell = at(path, t)
            for other in self.cells.get((cell, t), ()):
                if other != agent:
                    found.append((t, cell, other))
            parked = self.resting.get(cell)
            if parked is not None and parked[0] != agent and t >= parked[1]:
                found.append((t, cell, parked[0]))
            if t < rest and path[t + 1] != cell:
                for other in self.moves.get((t, path[t + 1], cell), ()):
                    if other != agent:
                        found.append((t, path[t + 1], other))
        return found
