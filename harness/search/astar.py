"""A* on the static grid (no time dimension)."""

from __future__ import annotations

import heapq
from collections.abc import Collection

from ..model import Cell, GridMap


def astar(grid: GridMap, start: Cell, goal: Cell, blocked: Collection[Cell] = ()) -> list[Cell] | None:
    """A shortest path from ``start`` to ``goal`` avoiding ``blocked`` cells.

    Manhattan distance is the heuristic, so this works for blocked sets that
    change the true distances. ``None`` when no path exists.
    """
    if not grid.is_free(start) or not grid.is_free(goal):
        return None
    width = grid.width
    neighbors = grid.neighbors
    forbidden = {grid.index(c) for c in blocked}
    source, target = grid.index(start), grid.index(goal)
    if source in forbidden or target in forbidden:
        return None
    goal_row, goal_col = goal
    parent = {source: source}
    best = {source: 0}
    heap = [(abs(start[0] - goal_row) + abs(start[1] - goal_col), 0, source)]
    while heap:
        _, neg_g, here = heapq.heappop(heap)
        g = -neg_g
        if here == target:
            path = [here]
            while path[-1] != source:
                path.append(parent[path[-1]])
            return [divmod(i, width) for i in reversed(path)]
        if g > best[here]:
            continue
        for there in neighbors[here]:
            if there in forbidden:
                continue
            cost = g + 1
            if cost < best.get(there, 1 << 30):
                best[there] = cost
                parent[there] = here
                row, col = divmod(there, width)
                heapq.heappush(heap, (cost + abs(row - goal_row) + abs(col - goal_col), -cost, there))
    return None
