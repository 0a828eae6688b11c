"""Multi-valued decision diagrams: every cell an agent can be at, at each
timestep, on some path of exactly a given cost that obeys its constraints.

CBS classifies conflicts with them (a conflict is cardinal for an agent when
its MDD is one cell wide there) and builds admissible heuristics from them.
"""

from __future__ import annotations

from ..model import Cell, GridMap
from .distance import distance_table
from .spacetime import INFINITY, ReservationTable


def mdd(grid: GridMap, start: Cell, goal: Cell, cost: int, table: ReservationTable) -> list[set[Cell]] | None:
    """Layers ``0..cost``: ``layers[t]`` holds the cells of all paths that reach
    ``goal`` at ``cost`` and can stay there for good. ``None`` if there is none."""
    layers = mdd_indices(grid, start, goal, cost, table)
    width = grid.width
    return None if layers is None else [{divmod(i, width) for i in layer} for layer in layers]


def mdd_indices(grid: GridMap, start: Cell, goal: Cell, cost: int, table: ReservationTable) -> list[set[int]] | None:
    """``mdd`` with flat cell indices, as ``space_time_astar(layers=...)`` takes them."""
    width, cells = grid.width, grid.height * grid.width
    h = distance_table(grid, goal)
    source, target = start[0] * width + start[1], goal[0] * width + goal[1]
    if h[source] < 0 or h[source] > cost or table.earliest_rest(goal) > cost or cost > table.latest_rest:
        return None
    marks = table.landmarks()
    if marks is None or any(t == 0 and index != source for t, index in marks):
        return None
    landmarks = dict(marks)
    vertex, edge, forever = table.hard_tables()
    neighbors = grid.neighbors
    forward: list[set[int]] = [{source}]
    for t in range(cost):
        layer: set[int] = set()
        for here in forward[-1]:
            for there in (here, *neighbors[here]):
                if h[there] > cost - t - 1 or h[there] < 0:
                    continue
                if (t + 1) * cells + there in vertex or t + 1 >= forever.get(there, INFINITY):
                    continue
                if there != here and (t * cells + here) * cells + there in edge:
                    continue
                if landmarks and landmarks.get(t + 1, there) != there:
                    continue
                layer.add(there)
        if not layer:
            return None
        forward.append(layer)
    if target not in forward[cost]:
        return None
    layers: list[set[int]] = [set() for _ in range(cost + 1)]
    layers[cost] = {target}
    for t in range(cost - 1, -1, -1):
        for here in forward[t]:
            for there in (here, *neighbors[here]):
                if there in layers[t + 1] and (there == here or (t * cells + here) * cells + there not in edge):
                    layers[t].add(here)
                    break
    return layers
