"""A set of plans as one array of positions, for solvers that replace one plan
at a time and must find what the new plan meets (CBS replans one agent per
branch) without running ``detect`` over every plan again.

Row ``a`` holds agent ``a``'s flat cell at each timestep, padded with its goal,
so vertex, edge and target conflicts of a new plan against all the others are
a few array comparisons. ``SoftCounts`` keeps the other agents' plans as
soft obstacles for the low level from one set of plans to the next.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import NamedTuple

import numpy as np

from ..model import Cell
from .conflicts import Conflict, ConflictKind, rest_time
from .spacetime import NO_EXEMPT, Exempt


class Row(NamedTuple):
    """One path as a ``Timeline`` row: its flat cells, its rest time, and its
    vertex and swap keys while it moves, as ``space_time_astar`` indexes them."""

    flat: list[int]
    rest: int
    vertex: list[int]
    edge: list[int]


def flat_row(path: Sequence[Cell], width: int, height: int) -> Row:
    """``path`` as a ``Row`` (a search that builds a timeline per node from
    mostly the same paths keeps each path's row with it)."""
    size = width * height
    flat = [r * width + c for r, c in path]
    rest = rest_time(path)
    vertex = [t * size + flat[t] for t in range(rest)]
    edge = [(t * size + flat[t + 1]) * size + flat[t] for t in range(rest) if flat[t + 1] != flat[t]]
    return Row(flat, rest, vertex, edge)


class SoftObstacles:
    """Other agents' plans as ``space_time_astar``'s ``avoid`` reads them: the
    tables of all rows, shared by every agent's view, less ``exempt`` (the
    vertex and swap keys and the goal of the one row left out, where no other
    row has them): cheaper than copying the tables per agent."""

    def __init__(
        self,
        vertex: Collection[int],
        edge: Collection[int],
        forever: dict[int, int],
        horizon: int,
        exempt: Exempt = NO_EXEMPT,
    ) -> None:
        self._tables = vertex, edge, forever, horizon
        self.exempt = exempt

    def soft_tables(self) -> tuple[Collection[int], Collection[int], dict[int, int], int]:
        """The shared tables; keys in ``exempt`` do not count."""
        return self._tables

    def exact(self) -> tuple[set[int], set[int], dict[int, int], int]:
        """The tables with ``exempt`` taken out, as plain sets."""
        vertex, edge, forever, horizon = self._tables
        own_vertex, own_edge, goal = self.exempt
        kept_forever = {cell: t for cell, t in forever.items() if cell != goal}
        return set(vertex) - own_vertex, set(edge) - own_edge, kept_forever, horizon


class SoftCounts:
    """Soft-obstacle tables kept from one set of rows to the next: a search
    that moves between sets differing in a few paths (CBS from node to node)
    updates those rows' keys instead of rebuilding the tables. Tables count
    how many rows hold each key; a view handed out is good until the next
    ``load``."""

    def __init__(self) -> None:
        self.rows: list[Row] = []
        self.vertex: dict[int, int] = {}
        self.edge: dict[int, int] = {}
        self.forever: dict[int, int] = {}
        self.horizon = 0

    def load(self, rows: Sequence[Row]) -> None:
        """Make ``rows`` the current set: update the changed rows' keys, or
        rebuild the tables when the count changed or more than a quarter did."""
        changed = [i for i, (old, new) in enumerate(zip(self.rows, rows)) if old is not new]
        if len(rows) != len(self.rows) or 4 * len(changed) > len(rows):
            self.vertex, self.edge, self.forever = {}, {}, {}
            for row in rows:
                self._add(row)
        else:
            for i in changed:
                self._drop(self.rows[i])
            for i in changed:
                self._add(rows[i])
        self.rows = list(rows)
        self.horizon = max(row.rest for row in rows)

    def view(self, agent: int | None) -> SoftObstacles:
        """Every row but ``agent``'s (``None``: every row), as ``Timeline.avoiding`` gives them."""
        vertex, edge = self.vertex, self.edge
        if agent is None:
            return SoftObstacles(vertex, edge, self.forever, self.horizon)
        row = self.rows[agent]
        exempt = ({k for k in row.vertex if vertex[k] == 1}, {k for k in row.edge if edge[k] == 1}, row.flat[-1])
        return SoftObstacles(vertex, edge, self.forever, self.horizon, exempt)

    def _add(self, row: Row) -> None:
        vertex, edge = self.vertex, self.edge
        for key in row.vertex:
            vertex[key] = vertex.get(key, 0) + 1
        for key in row.edge:
            edge[key] = edge.get(key, 0) + 1
        self.forever[row.flat[-1]] = row.rest

    def _drop(self, row: Row) -> None:
        for table, keys in ((self.vertex, row.vertex), (self.edge, row.edge)):
            for key in keys:
                left = table[key] - 1
                if left:
                    table[key] = left
                else:
                    del table[key]
        del self.forever[row.flat[-1]]


class Timeline:
    """Plans as one array of positions (agent by timestep, padded with each
    agent's goal); ``rows`` may pass the plans' ``Row``s already built."""

    def __init__(
        self, paths: Sequence[Sequence[Cell]], width: int, height: int, rows: Sequence[Row] | None = None
    ) -> None:
        self.width, self.size = width, width * height
        self.rows = rows if rows is not None else [flat_row(path, width, height) for path in paths]
        self.rests = np.array([row.rest for row in self.rows], dtype=np.int64)
        columns = max(len(p) for p in paths) + 1
        self.positions = np.empty((len(paths), columns), dtype=np.int64)
        for agent, row in enumerate(self.rows):
            flat = row.flat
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
                found.append(Conflict(t, ConflictKind.TARGET, (cell,), (agent, other), agent))
            elif t >= self.rests[other]:
                found.append(Conflict(t, ConflictKind.TARGET, (cell,), (other, agent), other))
            else:
                found.append(Conflict(t, ConflictKind.VERTEX, (cell,), (min(agent, other), max(agent, other))))
        swaps = (positions[:, :-1] == mine[1:]) & (positions[:, 1:] == mine[:-1]) & (mine[1:] != mine[:-1])
        swaps[agent] = False
        for other, t in zip(*np.nonzero(swaps)):
            other, t = int(other), int(t)
            here, there = divmod(int(mine[t]), width), divmod(int(mine[t + 1]), width)
            cells = (here, there) if agent > other else (there, here)
            found.append(Conflict(t, ConflictKind.EDGE, cells, (min(agent, other), max(agent, other))))
        found.sort(key=lambda c: (c.time, c.agents))
        return found

    def avoiding(self, agent: int | None = None) -> SoftObstacles:
        """Every row but ``agent``'s (``None``: every row) as soft obstacles:
        their moving cells, the moves that would swap with them, and where
        they rest from when."""
        counts = SoftCounts()
        counts.load(self.rows)
        return counts.view(agent)
