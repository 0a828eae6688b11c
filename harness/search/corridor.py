"""Corridors: chains of cells with exactly two free neighbours, where two
agents going opposite ways cannot pass each other (CBS's corridor reasoning)."""

from __future__ import annotations

from dataclasses import dataclass

from ..model import Cell, GridMap


@dataclass(frozen=True)
class Corridor:
    """A corridor of the grid: an agent inside can only go on or back."""

    interior: frozenset[Cell]  # the chain of two-neighbour cells
    ends: tuple[Cell, Cell]  # the first cell past each end of the chain
    length: int  # moves from one end to the other


def corridor(grid: GridMap, cell: Cell) -> Corridor | None:
    """The corridor ``cell`` lies in, or ``None`` if it is not in one, the
    chain closes on itself, or an end is a dead end (one free neighbour)."""
    width, neighbours = grid.width, grid.neighbors
    start = cell[0] * width + cell[1]
    if len(neighbours[start]) != 2:
        return None
    interior = {start}
    ends = []
    for first in neighbours[start]:
        previous, here = start, first
        while len(neighbours[here]) == 2:
            if here in interior:
                return None  # a ring of two-neighbour cells: no ends
            interior.add(here)
            previous, here = here, next(n for n in neighbours[here] if n != previous)
        if len(neighbours[here]) < 2:
            return None  # a dead end
        ends.append(here)
    if ends[0] == ends[1]:
        return None  # a loop back to one cell: both ways lead out through it
    cells = frozenset(divmod(i, width) for i in interior)
    return Corridor(cells, (divmod(ends[0], width), divmod(ends[1], width)), len(interior) + 1)
