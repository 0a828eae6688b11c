"""Breadth-first distance maps: the exact heuristic of every grid search."""

from __future__ import annotations

from collections import deque
from collections.abc import Set as AbstractSet

import numpy as np

from ..model import Cell, GridMap

UNREACHABLE = -1


def _breadth_first(grid: GridMap, goal: Cell, walls: AbstractSet[int] = frozenset()) -> list[int]:
    # A deque over the grid's neighbour lists: faster here than a numpy
    # wavefront (one vectorised step per ring), whose per-ring overhead dominates.
    width = grid.width
    dist = [UNREACHABLE] * (grid.height * width)
    if not grid.is_free(goal):
        return dist
    neighbors = grid.neighbors
    source = goal[0] * width + goal[1]
    dist[source] = 0
    queue = deque((source,))
    pop, push = queue.popleft, queue.append
    while queue:
        here = pop()
        ring = dist[here] + 1
        for there in neighbors[here]:
            if dist[there] < 0 and there not in walls:
                dist[there] = ring
                push(there)
    return dist


def distance_table(grid: GridMap, goal: Cell) -> list[int]:
    """Shortest 4-connected distance from every flat index to ``goal`` (-1: none).

    Cached on the grid per goal: solvers ask for the same goal many times (every
    replan), and a list is what the search loops index fastest.
    """
    cache: dict[Cell, list[int]] = grid.__dict__.setdefault("_distance_tables", {})
    key = (int(goal[0]), int(goal[1]))
    table = cache.get(key)
    if table is None:
        table = _breadth_first(grid, key)
        cache[key] = table
    return table


def distance_table_around(grid: GridMap, goal: Cell, walls: AbstractSet[int]) -> list[int]:
    """``distance_table`` through no flat index in ``walls``: exact for a search
    that can never enter them (cells blocked for good from before its first
    move), where the plain table would send it towards each one and around.
    Not cached: the walls differ from one search to the next."""
    return _breadth_first(grid, (int(goal[0]), int(goal[1])), walls)


def distance_map(grid: GridMap, goal: Cell) -> np.ndarray:
    """``distance_table`` as an int32 array indexed ``[row, col]``."""
    return np.array(distance_table(grid, goal), dtype=np.int32).reshape(grid.height, grid.width)
