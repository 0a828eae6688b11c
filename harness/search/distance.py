"""Breadth-first distance maps: the exact heuristic of every grid search."""

from __future__ import annotations

import numpy as np

from ..model import Cell, GridMap

UNREACHABLE = -1


def distance_map(grid: GridMap, goal: Cell) -> np.ndarray:
    """Shortest 4-connected distance from every cell to ``goal``; -1 where none.

    A numpy wavefront: one vectorised step per distance ring.
    """
    free = grid.free
    dist = np.full(free.shape, UNREACHABLE, dtype=np.int32)
    if not grid.is_free(goal):
        return dist
    frontier = np.zeros_like(free)
    frontier[goal] = True
    visited = frontier.copy()
    ring = 0
    step = np.empty_like(free)
    while True:
        dist[frontier] = ring
        step[:] = False
        step[1:, :] |= frontier[:-1, :]
        step[:-1, :] |= frontier[1:, :]
        step[:, 1:] |= frontier[:, :-1]
        step[:, :-1] |= frontier[:, 1:]
        step &= free
        step &= ~visited
        if not step.any():
            return dist
        visited |= step
        frontier, step = step, frontier
        ring += 1


def distance_table(grid: GridMap, goal: Cell) -> list[int]:
    """``distance_map`` flattened to a list, cached on the grid per goal.

    Solvers ask for the same goal many times (every replan); the list form is
    what the search loops index fastest.
    """
    cache: dict[Cell, list[int]] = grid.__dict__.setdefault("_distance_tables", {})
    key = (int(goal[0]), int(goal[1]))
    table = cache.get(key)
    if table is None:
        table = distance_map(grid, key).ravel().tolist()
        cache[key] = table
    return table
