"""The MAPF model every part of the harness shares.

Coordinates: a cell is ``(row, col)`` with ``(0, 0)`` the top-left cell, the
way numpy indexes the grid. MovingAI files and the mapf-visualizer format write
``x = col, y = row``; only the readers and writers of those files convert.

Agents move 4-connected or wait. The model is the paper's *stay-at-target*: an
agent whose path has ended keeps occupying its last cell (its goal) until every
agent has finished.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

Cell = tuple[int, int]
Path = Sequence[Cell]

#: The four moves, as (d_row, d_col): up, down, left, right.
MOVES: tuple[Cell, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))


class GridMap:
    """A 4-connected grid; ``free[row, col]`` is True where an agent may stand."""

    def __init__(self, name: str, free: np.ndarray) -> None:
        self._set(name, free)

    def _set(self, name: str, free: np.ndarray) -> None:
        if free.ndim != 2:
            raise ValueError("a grid map is two-dimensional")
        self.name = name
        self.free = np.ascontiguousarray(free, dtype=bool)
        self.height, self.width = self.free.shape

    def __repr__(self) -> str:
        return f"GridMap({self.name!r}, {self.height}x{self.width}, {self.free_cells} free)"

    def __getstate__(self) -> dict[str, Any]:
        # Derived tables are rebuilt where they are used, not pickled to children.
        return {"name": self.name, "free": self.free}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._set(state["name"], state["free"])

    @property
    def free_cells(self) -> int:
        return int(self.free.sum())

    def in_bounds(self, cell: Cell) -> bool:
        return 0 <= cell[0] < self.height and 0 <= cell[1] < self.width

    def is_free(self, cell: Cell) -> bool:
        return self.in_bounds(cell) and bool(self.free[cell[0], cell[1]])

    def index(self, cell: Cell) -> int:
        """Flat index used by the search library's hot loops."""
        return cell[0] * self.width + cell[1]

    def cell(self, index: int) -> Cell:
        return divmod(index, self.width)

    @cached_property
    def moves(self) -> tuple[tuple[int, ...], ...]:
        """For each flat index, itself (a wait) then its ``neighbors``."""
        return tuple((index, *near) for index, near in enumerate(self.neighbors))

    @cached_property
    def neighbors(self) -> tuple[tuple[int, ...], ...]:
        """For each flat index, the flat indices one move away (no wait)."""
        height, width, free = self.height, self.width, self.free
        table: list[tuple[int, ...]] = []
        for row in range(height):
            for col in range(width):
                if not free[row, col]:
                    table.append(())
                    continue
                near = []
                for d_row, d_col in MOVES:
                    r, c = row + d_row, col + d_col
                    if 0 <= r < height and 0 <= c < width and free[r, c]:
                        near.append(r * width + c)
                table.append(tuple(near))
        return tuple(table)

    def adjacent(self, a: Cell, b: Cell) -> bool:
        """True for one 4-connected move (not a wait)."""
        return abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1


@dataclass(frozen=True)
class Provenance:
    """Where an instance came from, precise enough to rebuild it."""

    dataset: str
    map: str
    agents: int
    scen_type: str | None = None
    scen: int | None = None
    seed: int | None = None

    @property
    def label(self) -> str:
        source = f"{self.scen_type}-{self.scen}" if self.scen is not None else f"seed-{self.seed}"
        return f"{self.map} {source} n={self.agents}"


@dataclass(frozen=True)
class Instance:
    grid: GridMap
    starts: tuple[Cell, ...]
    goals: tuple[Cell, ...]
    provenance: Provenance = field(default_factory=lambda: Provenance("adhoc", "adhoc", 0))
    #: The files the instance was read from, as ``(name, sha256)`` pairs (the
    #: map, then the scenario): stored with each run, so that a command redrawing
    #: the run can tell when the files changed since. Empty for generated ones.
    sources: tuple[tuple[str, str], ...] = field(default=(), compare=False)

    def __post_init__(self) -> None:
        if len(self.starts) != len(self.goals):
            raise ValueError("an instance needs one goal per start")

    @property
    def agents(self) -> int:
        return len(self.starts)


def arrival_time(path: Path, goal: Cell) -> int | None:
    """The first timestep from which the agent stays at its goal for good.

    ``None`` when the path does not end at the goal.
    """
    if not path or tuple(path[-1]) != tuple(goal):
        return None
    t = len(path) - 1
    while t > 0 and tuple(path[t - 1]) == tuple(goal):
        t -= 1
    return t


def costs(paths: Sequence[Path], goals: Sequence[Cell]) -> list[int]:
    """Each agent's cost: the time it reaches its goal and never leaves again."""
    result = []
    for agent, (path, goal) in enumerate(zip(paths, goals)):
        t = arrival_time(path, goal)
        if t is None:
            raise ValueError(f"agent {agent} does not end at its goal")
        result.append(t)
    return result


def sum_of_costs(paths: Sequence[Path], goals: Sequence[Cell]) -> int:
    return sum(costs(paths, goals))


def makespan(paths: Sequence[Path], goals: Sequence[Cell]) -> int:
    return max(costs(paths, goals), default=0)


def position(path: Path, t: int) -> Cell:
    """Where an agent is at time t under stay-at-target (last cell once done)."""
    cell = path[t] if t < len(path) else path[-1]
    return (cell[0], cell[1])
