"""Guided re-entry: deferred agents re-enter one at a time on routes the
coordinator plans around every other plan, each told the other agents' states
its route is planned around.

Re-entering a large deferred set on plans made alone (from time 0, or when
clear) meets the settled agents again and again: at 512 agents on
random-64-64-20 the second phase re-entered 215 agents from time 0 and spent
21 s and 37,000 IU on the conflicts that followed; on the warehouse, agents
that were never clear started one after another, and the longest plan grew
past 20,000 timesteps. A route planned around the other plans (prioritized
planning, the deferred agents last, in index order) meets none of them: not
the settled agents, not the routes handed out before it, and not the deferred
agents still parked at their starts (a route that ran one over would leave it
no way out, and its deferral would park it there for good).

The route is an instruction the coordinator computed from other agents'
plans, so it counts as the cell-level constraints it states, whichever is
fewer of:

- what it steps around (``stepped_around``): at every timestep, each move (or
  wait) from the route's cell that another plan blocks at the next timestep,
  one IU for the agent there, resting there, or coming the other way; and the
  last pass through the goal before the route comes to rest there;
- the states a search under told states alone needs (``GuidedReentry._told``):
  starting from none, the first state of another plan its route meets is added
  until the route meets none. Under them alone the space-time search the
  agent's planner runs under constraints finds that route, and it is as short
  as any route around every plan, being shortest under a subset of their states.

The agent adopts the route as its plan.
"""

from __future__ import annotations

from enum import Enum

from harness.model import Cell, GridMap
from harness.search import ReservationTable, space_time_astar
from harness.search.spacetime import INFINITY

from .detect import Occupancy, at
from .planner import ends_salt
from .repair import Item

#: The ledger kind of what a guided route states about other agents.
GUIDED_KIND = "guided-route"
#: Told searches (``GuidedReentry._told``, one search per state told) one
#: re-entry may run, shared evenly by its routes, each allowed ``TOLD_LEAST``
#: at least: on random-64-64-20 scenario 1 at 512 agents, with no bound, 214 routes took
#: 10,690 searches, and the run 62.9 s against 22.1 s with 16 each, for 0.8 %
#: fewer IU; on the warehouse at 128 agents, where few agents re-enter on long
#: routes, 16 each gave 243, 206 and 251 IU on scenario 1 and generated seeds 9
#: and 11 against 204, 115 and 177 with no bound.
TOLD_SEARCHES = 1024
TOLD_LEAST = 16


class Meeting(Enum):
    """How a route meets another agent's plan."""

    VERTEX = "vertex"  # on the same cell at the same timestep
    SWAP = "swap"  # moving the other way between the same two timesteps
    REST = "rest"  # resting on the route's cell for good


class GuidedReentry:
    """Routes for deferred agents, one at a time, around every plan: the settled
    agents', the routes handed out before, and the deferred agents still parked
    at their starts."""

    def __init__(self, grid: GridMap, occupancy: Occupancy, routes: int) -> None:
        self.grid, self.occupancy = grid, occupancy
        self.told_most = max(TOLD_LEAST, TOLD_SEARCHES // max(routes, 1))
        self.table = ReservationTable(grid)
        for path in occupancy.paths:
            self.table.reserve_path(path)

    def route(
        self, agent: int, ends: tuple[Cell, Cell], latest: int, deadline: float
    ) -> tuple[list[Cell], list[Item]] | None:
        """The shortest route from ``ends[0]`` at time 0 to ``ends[1]`` that
        meets no other plan and rests by ``latest``, with the other agents'
        states it is told with it (the fewer of ``stepped_around`` and
        ``_told``); every later route avoids it. None when there is none, the
        agent still parked."""
        start, goal = ends
        self.table.unblock_from(start)
        for other, rest in self.occupancy.resting_at(start).items():
            if other != agent:
                self.table.block_from(start, rest)  # another agent comes to rest on it
        route = self._search(self.table, start, goal, latest, deadline)
        if route is None:
            self.table.block_from(start, 0)
            return None
        items = stepped_around(self.grid, self.occupancy, agent, route)
        told = self._told(agent, ends, latest, deadline, min(len(items), self.told_most))
        if told is not None:
            route, items = told
        self.table.reserve_path(route)
        return route, items

    def _told(
        self, agent: int, ends: tuple[Cell, Cell], latest: int, deadline: float, most: int
    ) -> tuple[list[Cell], list[Item]] | None:
        """A route that meets no other plan, found under fewer than ``most`` of
        their states, added one at a time (the first one the last route met);
        None if that takes more."""
        told, items = ReservationTable(self.grid), set[Item]()
        salt = ends_salt(*ends)
        while True:  # no reachability test: a search around a few told states is cheap
            route = space_time_astar(self.grid, *ends, told, max_time=latest, deadline=deadline, salt=salt)
            if route is None:
                return None
            met = first_met(self.occupancy, agent, route)
            if met is None:
                return route, sorted(items)
            meeting, item, t = met
            items.add(item)  # a state met twice (on a cell, then coming the other way) counts once
            if len(items) >= most:
                return None
            forbid(told, meeting, item, route, t)

    def _search(
        self, table: ReservationTable, start: Cell, goal: Cell, latest: int, deadline: float
    ) -> list[Cell] | None:
        if not reachable(self.grid, table, start, goal, latest):
            return None
        salt = ends_salt(start, goal)
        return space_time_astar(self.grid, start, goal, table, max_time=latest, deadline=deadline, salt=salt)


def first_met(occupancy: Occupancy, agent: int, route: list[Cell]) -> tuple[Meeting, Item, int] | None:
    """The route's first meeting with another agent's plan (``Occupancy.iter_collisions``):
    how, that agent's state (a resting one stamped with when it came to rest), and the timestep."""
    for t, cell, other in occupancy.iter_collisions(agent, route, 0, max(occupancy.horizon(), len(route))):
        if cell != at(route, t):  # it reports a swap at the cell the route moves into
            return Meeting.SWAP, (other, *cell, t), t
        since = occupancy.resting_at(cell).get(other)
        if since is not None and t >= since:
            return Meeting.REST, (other, *cell, since), t
        return Meeting.VERTEX, (other, *cell, t), t
    return None


def forbid(table: ReservationTable, meeting: Meeting, item: Item, route: list[Cell], t: int) -> None:
    """Add the constraint ``item`` states to ``table``."""
    cell = (item[1], item[2])
    if meeting is Meeting.VERTEX:
        table.block_vertex(cell, t)
    elif meeting is Meeting.REST:
        table.block_from(cell, item[3])
    else:
        table.block_edge(route[t], cell, t)


def reachable(grid: GridMap, table: ReservationTable, start: Cell, goal: Cell, latest: int) -> bool:
    """Whether ``goal`` can be reached by ``latest`` past the cells blocked for
    good (agents at rest), each entered before it is blocked: every route the
    table allows passes this test, so a failing agent skips a search that would
    visit every state up to ``latest`` to find nothing."""
    forever = table.hard_tables()[2]
    source, target = grid.index(start), grid.index(goal)
    frontier, seen = [source], {source}
    for t in range(1, latest + 1):
        if target in seen:
            return True
        reached = []
        for here in frontier:
            for there in grid.neighbors[here]:
                if there not in seen and t < forever.get(there, INFINITY):
                    seen.add(there)
                    reached.append(there)
        if not reached:
            break
        frontier = reached
    return target in seen


def stepped_around(grid: GridMap, occupancy: Occupancy, agent: int, route: list[Cell]) -> list[Item]:
    """``(other, row, col, t)`` for every other agent's state that blocks a move
    (or a wait) from ``route``'s cell at ``t - 1`` into ``t``: on that cell,
    resting there (stamped with when it came to rest; a deferred agent parked
    at its start rests there from 0), or moving the other way; and the last
    pass through the goal before the route rests there. Sorted, each state once."""
    found: set[Item] = set()
    for t in range(1, len(route)):
        here = route[t - 1]
        for index in (grid.index(here), *grid.neighbors[grid.index(here)]):
            found.update(blocking(occupancy, agent, here, grid.cell(index), t))
    goal, rest = route[-1], len(route) - 1
    passes = [(u, other) for u in range(rest) for other in occupancy.cells.get((goal, u), ()) if other != agent]
    if passes:
        u, other = max(passes)
        found.add((other, *goal, u))
    return sorted(found)


def blocking(occupancy: Occupancy, agent: int, here: Cell, there: Cell, t: int) -> list[Item]:
    """The other agents' states that keep ``agent`` from moving ``here -> there`` into ``t``."""
    items = [(other, *there, t) for other in occupancy.cells.get((there, t), ()) if other != agent]
    resting = occupancy.resting_at(there).items()
    items += [(other, *there, rest) for other, rest in resting if other != agent and t >= rest]
    if there != here:
        items += [(other, *here, t) for other in occupancy.moves.get((t - 1, there, here), ()) if other != agent]
    return items
