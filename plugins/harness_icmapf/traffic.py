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

``congestion`` reads off the map, too, how busy each cell is likely to be:
how many plans alone pass it, over the cheapest routes under the rules from
sources spread evenly over the free cells to every free cell (betweenness, as
Brandes counts it, from a sample of sources). A plan alone may pay extra for
entering busy cells (``busy``), so agents that plan alone spread over quieter
routes where those cost little more: a cost from the map, again no IU.
"""

from __future__ import annotations

import heapq

from harness.model import Cell, GridMap
from harness.search import distance_table

__all__ = ["against_traffic", "congestion", "highway_path"]

#: Sources of the congestion estimate, spread evenly over the free cells; each
#: gives the routes from it to every free cell (32 on the warehouse's 5,699 free
#: cells: about 182,000 routes in 0.4 s). Chosen on the tuning set in BENCHMARKS.md.
CONGESTION_SOURCES = 32
#: A cell's congestion is its route count over this quantile's (busier cells: 1), so
#: that the cells next to a source, which every route from it crosses, do not set the scale.
CONGESTION_QUANTILE = 0.99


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


def congestion(grid: GridMap, weight: float) -> list[float]:
    """Per flat cell, how busy it is likely to be, from 0 to 1: the share of
    the cheapest routes under the traffic rules (``weight``) from
    ``CONGESTION_SOURCES`` sources, spread evenly over the free cells, to every
    free cell that passes it (a route among equally cheap ones counted as a
    fraction, as agents spread over them), over the ``CONGESTION_QUANTILE``
    count. Kept with the map."""
    cache: dict[float, list[float]] = grid.__dict__.setdefault("_congestion", {})
    if weight not in cache:
        free = [r * grid.width + c for r in range(grid.height) for c in range(grid.width) if grid.is_free((r, c))]
        step = max(1, len(free) // CONGESTION_SOURCES)
        moves = _weighted_moves(grid, weight)
        routes = [0.0] * len(moves)
        for source in free[step // 2 :: step][:CONGESTION_SOURCES]:
            routes = [a + b for a, b in zip(routes, _routes_through(moves, source))]
        busy = sorted(routes[cell] for cell in free)
        scale = max(1.0, busy[int(CONGESTION_QUANTILE * (len(busy) - 1))])
        cache[weight] = [min(1.0, count / scale) for count in routes]
    return cache[weight]


def _weighted_moves(grid: GridMap, weight: float) -> list[list[tuple[int, int]]]:
    """Per flat cell, ``(neighbour, cost of moving there)`` under the traffic
    rules, the cost against a lane rounded to a whole number of moves."""
    against, penalty = against_traffic(grid), max(1, round(weight))
    return [
        [(there, penalty if (here, there) in against else 1) for there in grid.neighbors[here]]
        for here in range(grid.width * grid.height)
    ]


def _routes_through(moves: list[list[tuple[int, int]]], source: int) -> list[float]:
    """Per flat cell, how many of the cheapest routes from ``source`` to every
    cell pass through it (its own included), each route among ``n`` equally
    cheap ones counting ``1/n`` (Brandes' dependency accumulation, over a
    Dijkstra with buckets, as every move costs a whole number)."""
    best = [-1] * len(moves)
    order: list[int] = []
    buckets: list[list[int]] = [[source]]
    cost = 0
    while cost < len(buckets):
        for here in buckets[cost]:
            if best[here] >= 0:
                continue
            best[here] = cost
            order.append(here)
            for there, step in moves[here]:
                if best[there] < 0:
                    while len(buckets) <= cost + step:
                        buckets.append([])
                    buckets[cost + step].append(there)
        cost += 1
    paths = [0.0] * len(moves)  # how many cheapest routes reach each cell
    paths[source] = 1.0
    before: list[list[int]] = [[] for _ in moves]  # the cells each is reached from on a cheapest route
    for here in order:
        for there, step in moves[here]:
            if best[there] == best[here] + step:
                paths[there] += paths[here]
                before[there].append(here)
    through = [0.0] * len(moves)
    for there in reversed(order):
        through[there] += 1.0
        share = through[there] / paths[there]
        for here in before[there]:
            through[here] += paths[here] * share
    return through


def highway_path(
    grid: GridMap, start: Cell, goal: Cell, weight: float, salt: int, busy: float = 0.0
) -> list[Cell] | None:
    """The cheapest path alone from ``start`` to ``goal`` when a move against
    the traffic costs ``weight`` and entering a cell costs ``busy`` times its
    ``congestion`` more (A* on the static map; the exact distance is the
    heuristic, admissible as every move costs at least 1); ties between
    equally cheap routes broken by ``salt``."""
    h = distance_table(grid, goal)
    width = grid.width
    source, target = start[0] * width + start[1], goal[0] * width + goal[1]
    if h[source] < 0:
        return None
    against = against_traffic(grid)
    crowded = congestion(grid, weight) if busy > 0 else None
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
            through = g + (weight if (here, there) in against else 1.0)
            if crowded is not None:
                through += busy * crowded[there]
            if through < best.get(there, float("inf")):
                best[there], parent[there] = through, here
                order = ((there + 1) * 0x9E3779B1 + salt) & 0xFFFFFFFF
                heapq.heappush(heap, (through + h[there], order, through, there))
    return None


def _trace(parent: dict[int, int], target: int, width: int) -> list[Cell]:
    path = []
    while target >= 0:
        path.append(divmod(target, width))
        target = parent[target]
    return path[::-1]
