"""Space-time A* with time-indexed obstacles, under stay-at-target.

A ``ReservationTable`` holds everything one agent must avoid: vertex
constraints ``(cell, t)``, edge constraints (moving ``a -> b`` between ``t``
and ``t + 1``), forbidden time windows, and cells blocked for good from some
time on (another agent resting at its goal). ``space_time_astar`` plans one
agent around it; when ``park`` is set a goal counts as reached only when no
later constraint occupies it, so the agent can stay there for good.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Collection, Mapping, Sequence
from collections.abc import Set as AbstractSet
from typing import TYPE_CHECKING, NamedTuple

from ..model import Cell, GridMap
from .distance import distance_table, distance_table_around

if TYPE_CHECKING:
    from .timeline import SoftObstacles

INFINITY = 1 << 60

#: Soft obstacles as ``space_time_astar`` reads its ``avoid``: vertex keys
#: ``t * cells + cell``, swap keys ``(t * cells + a) * cells + b``, cell -> the
#: first timestep of a stay there for good, and the last timestep they mention.
SoftTables = tuple[Collection[int], Collection[int], Mapping[int, int], int]
#: Keys of one agent's own plan that do not count against it: vertex keys,
#: swap keys, its goal (see ``SoftObstacles.exempt``).
Exempt = tuple[AbstractSet[int], AbstractSet[int], int]
#: No keys exempt.
NO_EXEMPT: Exempt = (frozenset(), frozenset(), -1)
#: No soft obstacles.
NO_SOFT: SoftTables = (frozenset(), frozenset(), {}, 0)


#: Cells blocked for good, as a share of the free cells, from which a search
#: plans with distances around them (``_heuristic``): on random-64-64-20 at
#: 512 agents, told searches around a few parked agents spent 12 of 57 s in
#: passes of their own; on the warehouse at 512, guided searches around
#: hundreds of them expanded a quarter of the states.
WALLS_WORTH_A_PASS = 0.01


class DeadlineExceeded(Exception):
    """The cooperative deadline handed to a search passed before it finished."""


class ReservationTable:
    """Time-indexed obstacles for one agent's search."""

    def __init__(self, grid: GridMap) -> None:
        self.grid = grid
        self._cells = grid.height * grid.width
        self._vertex: set[int] = set()  # t * cells + cell
        self._edge: set[int] = set()  # (t * cells + a) * cells + b
        self._forever: dict[int, int] = {}  # cell -> first t of a block that never ends
        self._last: dict[int, int] = {}  # cell -> last finite blocked t
        self._rest_after = -1  # the agent may not come to rest at its goal at or before this
        self._landmarks: dict[int, int] = {}  # t -> the one cell the agent must be at then
        self._contradicted = False  # two landmarks at one timestep
        #: The agent must have come to rest at its goal by this timestep.
        self.latest_rest = INFINITY
        #: The last timestep any time-bounded constraint mentions.
        self.horizon = 0

    def block_vertex(self, cell: Cell, t: int) -> None:
        """Forbid ``cell`` at timestep ``t``."""
        index = cell[0] * self.grid.width + cell[1]
        self._vertex.add(t * self._cells + index)
        if t > self._last.get(index, -1):
            self._last[index] = t
        if t > self.horizon:
            self.horizon = t

    def block_window(self, cell: Cell, first: int, last: int) -> None:
        """Forbid ``cell`` at every timestep of ``first..last`` (inclusive)."""
        if last < first:
            return
        index, cells = cell[0] * self.grid.width + cell[1], self._cells
        self._vertex.update(range(first * cells + index, (last + 1) * cells + index, cells))
        if last > self._last.get(index, -1):
            self._last[index] = last
        if last > self.horizon:
            self.horizon = last

    def block_edge(self, a: Cell, b: Cell, t: int) -> None:
        """Forbid moving from ``a`` at ``t`` to ``b`` at ``t + 1``."""
        width, cells = self.grid.width, self._cells
        self._edge.add((t * cells + a[0] * width + a[1]) * cells + b[0] * width + b[1])
        if t + 1 > self.horizon:
            self.horizon = t + 1

    def block_from(self, cell: Cell, t: int) -> None:
        """Block ``cell`` from ``t`` on, for good (an agent resting at its goal)."""
        index = cell[0] * self.grid.width + cell[1]
        if t < self._forever.get(index, INFINITY):
            self._forever[index] = t
        if t > self.horizon:
            self.horizon = t

    def unblock_from(self, cell: Cell) -> None:
        """Undo ``block_from`` on ``cell`` (an agent parked there leaves); its
        time-bounded blocks stay."""
        self._forever.pop(cell[0] * self.grid.width + cell[1], None)

    def require_vertex(self, cell: Cell, t: int) -> None:
        """The agent must be at ``cell`` at ``t`` (a positive constraint: CBS's
        disjoint splitting), so it is barred from every other cell then."""
        index = cell[0] * self.grid.width + cell[1]
        if self._landmarks.setdefault(t, index) != index:
            self._contradicted = True
        if t > self.horizon:
            self.horizon = t

    def landmarks(self) -> list[tuple[int, int]] | None:
        """``(t, flat cell)`` of every positive constraint, in time order; ``None``
        when they cannot all hold (two cells at one time, or one blocked)."""
        if self._contradicted:
            return None
        marks = sorted(self._landmarks.items())
        cells = self._cells
        for t, index in marks:
            if t * cells + index in self._vertex or t >= self._forever.get(index, INFINITY):
                return None
        return marks

    def forbid_rest_until(self, t: int) -> None:
        """The agent may pass its goal but not come to rest there at ``t`` or
        earlier (a length constraint: CBS's branch for an agent that parks too early)."""
        self._rest_after = max(self._rest_after, t)
        self.horizon = max(self.horizon, t + 1)

    def require_rest_by(self, t: int) -> None:
        """The agent must come to rest at its goal at ``t`` or earlier (CBS's
        other branch of a target conflict, which keeps the two branches disjoint)."""
        self.latest_rest = min(self.latest_rest, t)

    def reserve_path(self, path: Sequence[Cell], start_time: int = 0, rest: bool = True) -> None:
        """Make another agent's path an obstacle: its cells, its swaps, and its
        final cell for good when ``rest`` (stay-at-target)."""
        last = len(path) - 1
        for step, cell in enumerate(path):
            t = start_time + step
            if step < last or not rest:
                self.block_vertex(cell, t)
            if step:
                self.block_edge(cell, path[step - 1], t - 1)
        if rest:
            self.block_from(path[-1], start_time + last)

    def is_free(self, cell: Cell, t: int) -> bool:
        """Whether the agent may be at ``cell`` at ``t``."""
        index = cell[0] * self.grid.width + cell[1]
        if self._landmarks.get(t, index) != index:
            return False
        return t * self._cells + index not in self._vertex and t < self._forever.get(index, INFINITY)

    def can_move(self, a: Cell, b: Cell, t: int) -> bool:
        """Whether the agent may move from ``a`` at ``t`` to ``b`` at ``t + 1``."""
        width, cells = self.grid.width, self._cells
        key = (t * cells + a[0] * width + a[1]) * cells + b[0] * width + b[1]
        return key not in self._edge and self.is_free(b, t + 1)

    def soft_tables(self) -> tuple[set[int], set[int], dict[int, int], int]:
        """What ``space_time_astar`` reads when this table is its ``avoid``."""
        return self._vertex, self._edge, self._forever, self.horizon

    #: As an ``avoid``, every key counts.
    exempt: Exempt = NO_EXEMPT

    def hard_tables(self) -> tuple[set[int], set[int], dict[int, int]]:
        """The vertex keys, edge keys and cell -> first blocked-for-good
        timestep, as the search library's loops index them."""
        return self._vertex, self._edge, self._forever

    def earliest_rest(self, goal: Cell) -> int:
        """The first timestep from which the agent may stay at ``goal`` for good;
        ``INFINITY`` if never."""
        last = self.last_blocked(goal)
        if last >= INFINITY:
            return INFINITY
        away = self.grid.width * goal[0] + goal[1]
        elsewhere = max((t for t, index in self._landmarks.items() if index != away), default=-1)
        return max(last, self._rest_after, elsewhere) + 1

    def last_blocked(self, cell: Cell) -> int:
        """The last timestep ``cell`` is blocked; ``INFINITY`` if it never frees, -1 if never blocked."""
        index = cell[0] * self.grid.width + cell[1]
        if index in self._forever:
            return INFINITY
        return self._last.get(index, -1)


class _Plan(NamedTuple):
    """What one search works out before its loop: flat endpoints, heuristic and bounds."""

    source: int
    target: int
    #: Exact distances to the goal, per flat cell (-1: unreachable).
    h: list[int]
    #: The first timestep the agent may come to rest at its goal.
    earliest_rest: int
    #: Landmarks still ahead: t -> the one flat cell the agent must be at then.
    pins: dict[int, int]
    #: ``(t, cell, distances to it)`` per landmark a parking path must meet.
    guides: list[tuple[int, int, list[int]]]
    #: From this timestep on every state looks the same as at the next (states merge).
    settle: int
    #: No state later than this is expanded.
    limit: int


def space_time_astar(
    grid: GridMap,
    start: Cell,
    goal: Cell,
    reservations: ReservationTable | None = None,
    *,
    start_time: int = 0,
    park: bool = True,
    max_time: int | None = None,
    deadline: float | None = None,
    allowed: set[int] | None = None,
    salt: int | None = None,
    counters: dict[str, int] | None = None,
    avoid: ReservationTable | SoftObstacles | None = None,
    layers: Sequence[set[int]] | None = None,
) -> list[Cell] | None:
    """A shortest path (fewest timesteps) from ``start`` at ``start_time`` to ``goal``.

    ``path[k]`` is the cell at time ``start_time + k``. With ``park`` the path
    ends at the first time from which the agent can stay at ``goal`` for good.
    ``None`` when no such path exists (the search is complete: after the last
    time-bounded constraint the problem is static, so states are merged).
    ``deadline`` is a ``time.monotonic()`` value; passing it raises
    ``DeadlineExceeded``. ``allowed`` (flat indices) confines the path to a region.
    ``salt`` breaks ties between equally good cells pseudo-randomly instead of
    by index, so agents with different salts spread over equally short routes.
    ``counters["expansions"]`` is increased by the states expanded. ``avoid``
    holds soft obstacles (other agents' current paths): among the shortest
    paths, one meeting the fewest of them is returned (a ``ReservationTable``,
    or a ``Timeline``'s ``SoftObstacles``). ``layers`` (flat cells per time,
    an ``mdd_indices`` of the cheapest cost under these reservations) confines
    the search to them: every cheapest path lies inside, so the answer is the
    same, found without the dead ends a search under many constraints visits.
    """
    table = reservations or ReservationTable(grid)
    soft = avoid.soft_tables() if avoid is not None else None
    plan = _prepare(grid, start, goal, table, start_time, park, max_time, 0 if soft is None else soft[3])
    if plan is None:
        return None
    exempt = NO_EXEMPT if avoid is None else avoid.exempt
    parent, found, expansions = _expand(grid, plan, table, start_time, deadline, allowed, salt, soft, exempt, layers)
    if counters is not None:
        counters["expansions"] = counters.get("expansions", 0) + expansions
    return None if found < 0 else _reconstruct(parent, found, plan.target, grid)


def _prepare(
    grid: GridMap,
    start: Cell,
    goal: Cell,
    table: ReservationTable,
    start_time: int,
    park: bool,
    max_time: int | None,
    soft_horizon: int,
) -> _Plan | None:
    """The search's endpoints, heuristic and bounds; ``None`` when it is plain
    that no path exists (a blocked or unreachable goal, landmarks that cannot hold)."""
    if not grid.is_free(start) or not grid.is_free(goal):
        return None
    width, cells = grid.width, grid.height * grid.width
    source, target = start[0] * width + start[1], goal[0] * width + goal[1]
    h = _heuristic(grid, goal, table, start_time, source)
    if h[source] < 0:
        return None
    earliest_rest = start_time
    if park:
        earliest_rest = max(start_time, table.earliest_rest(goal))
        if earliest_rest >= INFINITY or earliest_rest > table.latest_rest:
            return None
    pins = _landmarks_ahead(table, start_time, source)
    if pins is None:
        return None
    # A path that stays at its goal must meet every landmark, so a state that
    # cannot reach one in time is dropped; one that ends at its goal
    # (``park=False``) meets those up to its end only.
    guides = [(t, index, distance_table(grid, divmod(index, width))) for t, index in pins.items()] if park else []
    settle = max(table.horizon, soft_horizon) + 1
    limit = max_time if max_time is not None else settle + cells + 1
    if park and table.latest_rest < limit:
        limit = table.latest_rest  # no arrival later than this counts
    return _Plan(source, target, h, earliest_rest, pins, guides, settle, limit)


def _heuristic(grid: GridMap, goal: Cell, table: ReservationTable, start_time: int, source: int) -> list[int]:
    """Distances to ``goal`` around the cells blocked for good by the first move
    (agents parked or at rest there), which no path can enter, when they are
    many (``WALLS_WORTH_A_PASS``); else the plain distances. Around many
    parked agents (deferred ones waiting at their starts) the plain table
    would lead the search into every dead end they close; around a few, a
    breadth-first pass of its own costs more than the detours it saves."""
    forever = table.hard_tables()[2]
    walls = {cell for cell, since in forever.items() if since <= start_time + 1 and cell != source}
    if len(walls) < WALLS_WORTH_A_PASS * grid.free_cells:
        return distance_table(grid, goal)
    return distance_table_around(grid, goal, walls)


def _landmarks_ahead(table: ReservationTable, start_time: int, source: int) -> dict[int, int] | None:
    """The table's landmarks from ``start_time`` on; ``None`` when they cannot
    all hold or the first one is not where the agent starts."""
    marks = table.landmarks()
    if marks is None:
        return None
    pins = {t: index for t, index in marks if t >= start_time}
    if pins.get(start_time, source) != source:
        return None
    return pins


def _expand(
    grid: GridMap,
    plan: _Plan,
    table: ReservationTable,
    start_time: int,
    deadline: float | None,
    allowed: set[int] | None,
    salt: int | None,
    soft: SoftTables | None,
    exempt: Exempt,
    layers: Sequence[set[int]] | None,
) -> tuple[dict[int, int], int, int]:
    """The A* loop: ``(parents, the goal state or -1, states expanded)``.

    States are ``t * stride + cell``; the extra index ``early`` is the goal
    while a stay there began before ``earliest_rest``: staying on from such a
    stay would come to rest too early, so only a fresh arrival ends the search.
    """
    source, target, h, earliest_rest, pins, guides, settle, limit = plan
    cells = grid.height * grid.width
    vertex, edge, forever = table.hard_tables()
    moves = grid.moves
    avoiding = soft is not None
    soft_vertex, soft_edge, soft_forever, _ = soft if soft is not None else NO_SOFT
    own_vertex, own_edge, own_goal = exempt
    last_layer = -1 if layers is None else len(layers) - 1
    early, stride = cells, cells + 1
    parent: dict[int, int] = {}
    closed: set[int] = set()
    first_f = max(h[source], earliest_rest - start_time)
    first = early if source == target and start_time < earliest_rest else source
    heap = [(start_time + first_f, 0, -start_time, 0, first, -1)]
    expansions = 0
    while heap:
        _, clashes, neg_t, _, here, came_from = heapq.heappop(heap)
        t = -neg_t
        key = (t if t < settle else settle) * stride + here
        if key in closed:
            continue
        closed.add(key)
        parent[t * stride + here] = came_from
        if here == target:  # a fresh arrival at or after earliest_rest
            return parent, t * stride + here, expansions
        if deadline is not None and not expansions & 255 and time.monotonic() > deadline:
            raise DeadlineExceeded
        expansions += 1
        nt = t + 1
        if nt > limit:
            continue
        base = nt * cells
        edge_base = t * cells
        state = t * stride + here
        cell = target if here == early else here
        for there in moves[cell]:
            if base + there in vertex or (there in forever and nt >= forever[there]):
                continue
            if there != cell and (edge_base + cell) * cells + there in edge:
                continue
            if allowed is not None and there not in allowed:
                continue
            if layers is not None and (nt > last_layer or there not in layers[nt]):
                continue
            if pins:
                if pins.get(nt, there) != there or (guides and not on_course(guides, nt, there)):
                    continue
            node = there
            if there == target and (nt < earliest_rest or (here == early and there == cell)):
                node = early
            if ((nt if nt < settle else settle) * stride + node) in closed:
                continue
            g_left = h[there]
            if g_left < 0:
                continue  # the goal is out of reach from there
            if earliest_rest - nt > g_left:
                g_left = earliest_rest - nt
            if node == early and g_left < 1:
                g_left = 1  # it has to step off and back on
            if nt + g_left > limit:
                continue  # it cannot arrive by the limit
            if salt is None:
                order = there
            else:  # a cheap integer hash of (cell, salt)
                order = ((there + 1) * 0x9E3779B1 + salt) & 0xFFFFFFFF
                order = ((order ^ (order >> 15)) * 0x85EBCA77) & 0xFFFFFFFF
                order ^= order >> 13
            met = clashes
            if avoiding:
                key = base + there
                if key in soft_vertex and key not in own_vertex:
                    met += 1
                if there in soft_forever and nt >= soft_forever[there] and there != own_goal:
                    met += 1
                if there != cell:
                    key = (edge_base + cell) * cells + there
                    if key in soft_edge and key not in own_edge:
                        met += 1
            heapq.heappush(heap, (nt + g_left, met, -nt, order, node, state))
    return parent, -1, expansions


def _reconstruct(parent: dict[int, int], state: int, target: int, grid: GridMap) -> list[Cell]:
    """The cells from the first state to ``state``, following ``parent`` back."""
    width, stride = grid.width, grid.height * grid.width + 1
    early = stride - 1
    path = []
    while state >= 0:
        index = state % stride
        path.append(divmod(target if index == early else index, width))
        state = parent[state]
    path.reverse()
    return path


def on_course(guides: list[tuple[int, int, list[int]]], t: int, cell: int) -> bool:
    """Whether an agent at ``cell`` at ``t`` can still be at every landmark
    ``(time, cell, distances to it)`` still ahead on time."""
    for when, _, to_mark in guides:
        if when >= t:
            gap = to_mark[cell]
            if gap < 0 or gap > when - t:
                return False
    return True
