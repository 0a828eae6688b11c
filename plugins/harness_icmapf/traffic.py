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
a lane against the traffic only where going round costs more than that. A
long lane (a corridor of at least ``LONG_LANE`` cells, as the warehouse's
aisles between shelves) may cost more against the traffic (``long_weight``)
than a short passage between obstacles (random maps have only those, of one
or two cells): an agent met head-on in a long lane has to back out of it, one
met in a passage waits a step or two.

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

__all__ = ["against_traffic", "congestion", "highway_path", "long_lanes"]

#: Corridors of at least this many cells are long lanes (``long_weight``).
LONG_LANE = 3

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


def long_lanes(grid: GridMap) -> frozenset[tuple[int, int]]:
    """The moves of ``against_traffic`` on long lanes (corridors of ``LONG_LANE`` cells or more)."""
    cached: frozenset[tuple[int, int]] | None = grid.__dict__.get("_long_lanes")
    if cached is None:
        cached = grid.__dict__["_long_lanes"] = _against(grid, LONG_LANE)
    return cached


def _against(grid: GridMap, shortest: int = 1) -> frozenset[tuple[int, int]]:
    """The moves against the lanes of corridors ``shortest`` cells long or more."""
    width = grid.width
    against: set[tuple[int, int]] = set()
    for horizontal in (True, False):
        lanes = _lanes(grid, horizontal)
        lines = sorted({r if horizontal else c for r, c in lanes})  # ranked among every lane's lines
        forward = {line: rank % 2 == 0 for rank, line in enumerate(lines)}  # east / south on even ranks
        lanes = _long_enough(lanes, horizontal, shortest)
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


def _long_enough(lanes: list[Cell], horizontal: bool, shortest: int) -> list[Cell]:
    """The lane cells in runs of at least ``shortest`` consecutive lane cells along the axis."""
    if shortest <= 1:
        return lanes
    cells, kept = set(lanes), []
    dr, dc = (0, 1) if horizontal else (1, 0)
    for r, c in lanes:
        if (r - dr, c - dc) in cells:
            continue  # not the first cell of its run
        run = [(r, c)]
        while (run[-1][0] + dr, run[-1][1] + dc) in cells:
            run.append((run[-1][0] + dr, run[-1][1] + dc))
        kept += run if len(run) >= shortest else []
    return kept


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


def congestion(grid: GridMap, weight: float, long_weight: float | None = None) -> list[float]:
    """Per flat cell, how busy it is likely to be, from 0 to 1: the share of
    the cheapest routes under the traffic rules (``weight``, ``long_weight``) from
    ``CONGESTION_SOURCES`` sources, spread evenly over the free cells, to every
    free cell that passes it (a route among equally cheap ones counted as a
    fraction, as agents spread over them), over the ``CONGESTION_QUANTILE``
    count. Kept with the map."""
    cache: dict[tuple[float, float], list[float]] = grid.__dict__.setdefault("_congestion", {})
    key = (weight, weight if long_weight is None else long_weight)
    if key not in cache:
        free = [r * grid.width + c for r in range(grid.height) for c in range(grid.width) if grid.is_free((r, c))]
        step = max(1, len(free) // CONGESTION_SOURCES)
        moves = _weighted_moves(grid, *key)
        routes = [0.0] * len(moves)
        for source in free[step // 2 :: step][:CONGESTION_SOURCES]:
            routes = [a + b for a, b in zip(routes, _routes_through(moves, source))]
        busy = sorted(routes[cell] for cell in free)
        scale = max(1.0, busy[int(CONGESTION_QUANTILE * (len(busy) - 1))])
        cache[key] = [min(1.0, count / scale) for count in routes]
    return cache[key]


def _weighted_moves(grid: GridMap, weight: float, long_weight: float | None = None) -> list[list[tuple[int, int]]]:
    """Per flat cell, ``(neighbour, cost of moving there)`` under the traffic
    rules, the cost against a lane rounded to a whole number of moves."""
    costs = _against_costs(grid, round(weight), round(weight if long_weight is None else long_weight))
    return [
        [(there, int(max(1, costs.get((here, there), 1)))) for there in grid.neighbors[here]]
        for here in range(grid.width * grid.height)
    ]


def _against_costs(grid: GridMap, weight: float, long_weight: float) -> dict[tuple[int, int], float]:
    """The cost of each move against the traffic: ``long_weight`` on a long lane,
    ``weight`` elsewhere (kept with the map, per pair of weights)."""
    cache: dict[tuple[float, float], dict[tuple[int, int], float]] = grid.__dict__.setdefault("_against_costs", {})
    if (weight, long_weight) not in cache:
        costs = dict.fromkeys(against_traffic(grid), weight)
        costs.update(dict.fromkeys(long_lanes(grid), long_weight))
        cache[weight, long_weight] = costs
    return cache[weight, long_weight]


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
    grid: GridMap,
    start: Cell,
    goal: Cell,
    weight: float,
    salt: int,
    busy: float = 0.0,
    long_weight: float | None = None,
) -> list[Cell] | None:
    """The cheapest path alone from ``start`` to ``goal`` when a move against
    the traffic costs ``weight`` (on a long lane ``long_weight``, if given)
    and entering a cell costs ``busy`` times its
    ``congestion`` more (A* on the static map; the exact distance is the
    heuristic, admissible as every move costs at least 1); ties between
    equally cheap routes broken by ``salt``."""
    h = distance_table(grid, goal)
    width = grid.width
    source, target = start[0] * width + start[1], goal[0] * width + goal[1]
    if h[source] < 0:
        return None
    long_weight = weight if long_weight is None else long_weight
    against = _against_costs(grid, weight, long_weight)
    crowded = congestion(grid, weight, long_weight) if busy > 0 else None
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
            through = g + against.get((here, there), 1.0)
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
