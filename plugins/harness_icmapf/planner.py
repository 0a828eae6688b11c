"""The default single-agent planner: the core's space-time A*."""

from __future__ import annotations

from typing import Sequence

from harness import PlanRequest, Planner
from harness.model import Cell, GridMap
from harness.search import ReservationTable, space_time_astar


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


def region_cells(grid: GridMap, region: tuple[int, int, int, int] | None) -> set[int] | None:
    if region is None:
        return None
    r0, c0, r1, c1 = region
    return {r * grid.width + c for r in range(max(r0, 0), min(r1, grid.height - 1) + 1)
            for c in range(max(c0, 0), min(c1, grid.width - 1) + 1)}  # fmt: skip


class SpaceTimeAStar(Planner):
    """Space-time A*; ties between equally short routes are broken by a salt
    drawn from the agent's own start and goal, so that agents planning alone do
    not all crowd onto the same one of many equal routes."""

    name = "st-astar"

    def plan(self, grid: GridMap, request: PlanRequest, deadline: float | None) -> list[Cell] | None:
        return space_time_astar(
            grid, request.start, request.target, reservations(grid, request), start_time=request.start_time,
            park=request.park, max_time=request.max_time, deadline=deadline,
            allowed=region_cells(grid, request.region), salt=_salt(request),
        )  # fmt: skip


def _salt(request: PlanRequest) -> int:
    (r0, c0), (r1, c1) = request.start, request.target
    return ((r0 * 7919 + c0) * 104729 + r1 * 1299709 + c1) & 0xFFFFFFFF
