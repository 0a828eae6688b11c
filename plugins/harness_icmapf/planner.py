"""The default single-agent planner: the core's space-time A*."""

from __future__ import annotations

from collections.abc import Sequence

from harness import Parameter, Planner, PlanRequest
from harness.model import Cell, GridMap
from harness.search import ReservationTable, space_time_astar

from .traffic import highway_path

Box = tuple[int, int, int, int]  # row0, col0, row1, col1, inclusive


def reservations(grid: GridMap, request: PlanRequest) -> ReservationTable:
    """A request's constraints as the search library's reservation table."""
    table = ReservationTable(grid)
    for cell, first, last in request.forbidden:
        if last is None:
            table.block_from(cell, first)
        else:
            table.block_window(cell, first, last)
    reserve_subpaths(table, request.moving)
    return table


def reserve_subpaths(table: ReservationTable, subpaths: Sequence[Sequence[tuple[Cell, int]]]) -> None:
    """Other agents' ``((cell, t), ...)`` sub-paths as time-indexed obstacles, swaps included."""
    for subpath in subpaths:
        for index, (cell, t) in enumerate(subpath):
            table.block_vertex(cell, t)
            if index:
                before, t_before = subpath[index - 1]
                if t_before == t - 1 and before != cell:
                    table.block_edge(cell, before, t - 1)  # no swapping with it


def box_cells(grid: GridMap, box: Box) -> set[int]:
    """Indices of the map's cells inside ``box`` (clipped to the map)."""
    r0, c0, r1, c1 = box
    return {
        r * grid.width + c
        for r in range(max(r0, 0), min(r1, grid.height - 1) + 1)
        for c in range(max(c0, 0), min(c1, grid.width - 1) + 1)
    }


class SpaceTimeAStar(Planner):
    """Space-time A*; ties between equally short routes are broken by a salt
    drawn from the agent's own start and goal, so that agents planning alone do
    not all crowd onto the same one of many equal routes.

    With ``highway`` above 1, a request with no constraints (planning alone,
    S1 and re-entry) follows the map's traffic rules (``traffic.py``): a move
    against a one-way lane costs ``highway`` (on a long lane, a corridor of
    ``traffic.LONG_LANE`` cells or more, ``long_highway`` where that is
    given); with ``congestion`` above 0,
    entering a cell costs that much more times how busy the map makes it
    (``traffic.congestion``). Requests with constraints (S4's replans) are
    planned for the fewest timesteps, as without them."""

    name = "st-astar"
    parameters = {
        "highway": Parameter(
            1.0,
            "cost of a move against a one-way lane of the map when planning alone (1: no traffic rules)",
            minimum=1.0,
        ),
        "long_highway": Parameter(
            0.0,
            "cost of a move against a one-way lane of at least 3 cells when planning alone (0: as highway)",
            minimum=0.0,
        ),
        "congestion": Parameter(
            0.0,
            "extra cost of entering the busiest cells of the map when planning alone (0: none)",
            minimum=0.0,
        ),
    }

    def plan(self, grid: GridMap, request: PlanRequest, deadline: float | None) -> list[Cell] | None:
        weight, busy = self.params["highway"], self.params["congestion"]
        long_weight = self.params["long_highway"] or weight
        if (max(weight, long_weight) > 1 or busy > 0) and _alone(request):
            salt = ends_salt(request.start, request.target)
            return highway_path(grid, request.start, request.target, weight, salt, busy, long_weight)
        return space_time_astar(
            grid,
            request.start,
            request.target,
            reservations(grid, request),
            start_time=request.start_time,
            park=request.park,
            max_time=request.max_time,
            deadline=deadline,
            allowed=None if request.region is None else box_cells(grid, request.region),
            salt=ends_salt(request.start, request.target),
        )


def _alone(request: PlanRequest) -> bool:
    return not request.forbidden and not request.moving and request.region is None and request.max_time is None


def ends_salt(start: Cell, target: Cell) -> int:
    """The tie-breaking salt of a search between these ends (the same for the agent and the coordinator)."""
    (r0, c0), (r1, c1) = start, target
    return ((r0 * 7919 + c0) * 104729 + r1 * 1299709 + c1) & 0xFFFFFFFF
