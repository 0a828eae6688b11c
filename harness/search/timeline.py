"""A set of plans as one array of positions, for solvers that replace one plan
at a time and must find what the new plan meets (CBS replans one agent per
branch) without running ``detect`` over every plan again.

Row ``a`` holds agent ``a``'s flat cell at each timestep, padded with its goal,
so vertex, edge and target conflicts of a new plan against all the others are
a few array comparisons.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..model import Cell
from .conflicts import Conflict, rest_time


class SoftObstacles:
    """Other agents' plans as ``space_time_astar``'s ``avoid`` reads them."""

    def __init__(self, vertex: set[int], edge: set[int], forever: dict[int, int], horizon: int) -> None:
        self._tables = vertex, edge, forever, horizon

    def soft_tables(self) -> tuple[set[int], set[int], dict[int, int], int]:
        return self._tables


class Timeline:
    def __init__(self, paths: Sequence[Sequence[Cell]], width: int, height: int) -> None:
        self.width, self.size = width, width * height
        self.rests = np.array([rest_time(p) for p in paths], dtype=np.int64)
        columns = max(len(p) for p in paths) + 1
        self.positions = np.empty((len(paths), columns), dtype=np.int64)
        for agent, path in enumerate(paths):
            flat = [r * width + c for r, c in path]
            self.positions[agent, : len(flat)] = flat
            self.positions[agent, len(flat) :] = flat[-1]

    def _flat(self, path: Sequence[Cell], columns: int) -> np.ndarray:
        flat = np.empty(columns, dtype=np.int64)
        flat[: len(path)] = [r * self.width + c for r, c in path]
        flat[len(path) :] = flat[len(path) - 1]
        return flat

    def conflicts_of(self, agent: int, path: Sequence[Cell]) -> list[Conflict]:
        """Every conflict between ``path``, as ``agent``'s plan, and the other
        rows, in ``detect``'s form (lower agent first; for a target conflict the
        resting agent first, and the edge's cells as the later agent moves)."""
        positions = self.positions
        columns = max(positions.shape[1], len(path) + 1)
        if columns > positions.shape[1]:
            positions = np.pad(positions, ((0, 0), (0, columns - positions.shape[1])), mode="edge")
        mine = self._flat(path, columns)
        rest = rest_time(path)
        width = self.width
        found: list[Conflict] = []
        meets = positions == mine
        meets[agent] = False
        for other, t in zip(*np.nonzero(meets)):
            other, t = int(other), int(t)
            cell = divmod(int(mine[t]), width)
            if t >= rest:
                found.append(Conflict(t, "target", (cell,), (agent, other), agent))
            elif t >= self.rests[other]:
                found.append(Conflict(t, "target", (cell,), (other, agent), other))
            else:
                found.append(Conflict(t, "vertex", (cell,), (min(agent, other), max(agent, other))))
        swaps = (positions[:, :-1] == mine[1:]) & (positions[:, 1:] == mine[:-1]) & (mine[1:] != mine[:-1])
        swaps[agent] = False
        for other, t in zip(*np.nonzero(swaps)):
            other, t = int(other), int(t)
            here, there = divmod(int(mine[t]), width), divmod(int(mine[t + 1]), width)
            cells = (here, there) if agent > other else (there, here)
            found.append(Conflict(t, "edge", cells, (min(agent, other), max(agent, other))))
        found.sort(key=lambda c: (c.time, c.agents))
        return found

    def avoiding(self, agent: int | None = None) -> SoftObstacles:
        """Every row but ``agent``'s as soft obstacles: their moving cells, the
        moves that would swap with them, and where they rest from when."""
        positions, rests, size = self.positions, self.rests, self.size
        steps = positions.shape[1] - 1
        times = np.arange(steps, dtype=np.int64)
        moving = times[None, :] < rests[:, None]
        if agent is not None:
            moving[agent] = False
        here, there = positions[:, :-1], positions[:, 1:]
        vertex = set((here + times * size)[moving].tolist())
        moved = moving & (here != there)
        edge = set(((times * size + there) * size + here)[moved].tolist())
        forever = {int(positions[b, -1]): int(rests[b]) for b in range(len(rests)) if b != agent}
        return SoftObstacles(vertex, edge, forever, int(rests.max()))
