"""Traffic rules read off the static map: information-free coordination.

A one-cell-wide corridor (free along one axis, walled on both sides of the
other) is a lane, and lanes are one-way: the lanes of each row alternate east
and west, and those of each column south and north, by their rank among the
rows (columns) that hold lanes. This is Cohen et al.'s highway idea for MAPF,
derived from the map's own corridors rather than laid over it as a fixed
pattern. Every agent derives the same rules from the map alone, so following
them uses no information about any other agent (no IU); agents planning alone
under them meet head-on in a corridor less often.

``highway_path`` plans alone under the rules: a move against a lane's
direction costs ``weight`` instead of 1 (Cohen et al.'s w), so an agent takes
a lane against the traffic only where going round costs more than that.
"""

from __future__ import annotations

import heapq

from harness.model import Cell, GridMap
from harness.search import distance_table

__all__ = ["against_traffic", "highway_path"]


def against_traffic(grid: GridMap) -> frozenset[tuple[int, int]]:
    """The moves ``(from, to)`` (flat indices) against a lane's direction:
    leaving a lane cell backwards, or entering it backwards (kept with the map)."""
    cached: frozenset[tuple[int, int]] | None = grid.__dict__.get("_against_traffic")
    if cached is None:
        cached = grid.__dict__["_against_traffic"] = _against(grid)
    return cached


def _against(grid: GridMap) -> frozenset[tuple[int, int]]:
    width = grid.width
    against: set[tuple[int, int]] = set()
    for horizontal in (True, False):
        lanes = _lanes(grid, horizontal)
        lines = sorted({r if horizontal else c for r, c in lanes})
        forward = {line: rank % 2 == 0 for rank, line in enumerate(lines)}  # east / south on even ranks
        for r, c in lanes:
            sign = 1 if forward[r if horizontal else c] else -1
            step = sign if horizontal else sign * width
            here = r * width + c
            for a, b in ((here, here - step), (here + step, here)):
                if _free(grid, a) and _free(grid, b) and _adjacent(a, b, width):
                    against.add((a, b))
    return frozenset(against)


def _free(grid: GridMap, index: int) -> bool:
    return 0 <= index < grid.width * grid.height and grid.is_free(divmod(index, grid.width))


def _adjacent(a: int, b: int, width: int) -> bool:
    (ra, ca), (rb, cb) = divmod(a, width), divmod(b, width)
    return abs(ra - rb) + abs(ca - cb) == 1


def _lanes(grid: GridMap, horizontal: bool) -> list[Cell]:
    """Cells of one-cell-wide corridors along the axis: walled across it, open along it."""
    found = []
    for r in range(grid.height):
        for c in range(grid.width):
            if not grid.is_free((r, c)):
                continue
            across = ((r - 1, c), (r + 1, c)) if horizontal else ((r, c - 1), (r, c + 1))
            along = ((r, c - 1), (r, c + 1)) if horizontal else ((r - 1, c), (r + 1, c))
            if not any(grid.is_free(x) for x in across) and any(grid.is_free(x) for x in along):
                found.append((r, c))
    return found


def highway_path(grid: GridMap, start: Cell, goal: Cell, weight: float, salt: int) -> list[Cell] | None:
    """The cheapest path alone from ``start`` to ``goal`` when a move against
    the traffic costs ``weight`` (A* on the static map; the exact distance is
    the heuristic, admissible as every move costs at least 1); ties between
    equally cheap routes broken by ``salt``."""
    h = distance_table(grid, goal)
    width = grid.width
    source, target = start[0] * width + start[1], goal[0] * width + goal[1]
    if h[source] < 0:
        return None
    against = against_traffic(grid)
    best = {source: 0.0}
    parent: dict[int, int] = {source: -1}
    heap = [(float(h[source]), 0, 0.0, source)]
    while heap:
        _, _, g, here = heapq.heappop(heap)
        if here == target:
            return _trace(parent, target, width)
        if g > best[here]:
            continue
        for there in grid.neighbors[here]:
            cost = g + (weight if (here, there) in against else 1.0)
            if cost < best.get(there, float("inf")):
                best[there], parent[there] = cost, here
                order = ((there + 1) * 0x9E3779B1 + salt) & 0xFFFFFFFF
                heapq.heappush(heap, (cost + h[there], order, cost, there))
    return None


def _trace(parent: dict[int, int], target: int, width: int) -> list[Cell]:
    path = []
    while target >= 0:
        path.append(divmod(target, width))
        target = parent[target]
    return path[::-1]
