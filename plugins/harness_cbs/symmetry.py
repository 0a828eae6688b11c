"""Symmetry reasoning: one split for a whole family of conflicts CBS would
otherwise resolve one by one. Corridors here; rectangles below.

Corridor reasoning (Li et al. 2020): one split for a head-on meeting in a
corridor, instead of one split per timestep the two agents could trade.

Two agents crossing a corridor (length ``k``) in opposite directions cannot
overlap in it, so in every solution one of them reaches its exit late: agent
1 reaches its exit ``x1`` no earlier than ``min(b1, t2 + k + 1)``, or agent 2
reaches ``x2`` no earlier than ``min(b2, t1 + k + 1)``, where ``t`` is an
agent's earliest arrival at its exit and ``b`` its earliest arrival there
around the corridor. Each child forbids its agent's exit up to that bound.
Both children exclude the current paths, and every solution keeps to one.
"""

from __future__ import annotations

from collections.abc import Callable

from harness.model import Cell, GridMap
from harness.search.conflicts import Conflict, at
from harness.search.corridor import Corridor, corridor

# arrival(agent, cell, avoid): the agent's earliest arrival at ``cell`` under
# its constraints, keeping out of ``avoid``; None if it cannot get there.
Arrival = Callable[[int, Cell, frozenset[Cell] | None], int | None]


def corridor_split(
    grid: GridMap,
    conflict: Conflict,
    paths: list[list[Cell]],
    starts: tuple[Cell, ...],
    goals: tuple[Cell, ...],
    arrival: Arrival,
) -> list[tuple[int, Cell, int]] | None:
    """``[(agent, exit, last), (other, exit, last)]``: each child keeps its agent
    off its exit during ``0..last``. ``None`` when the conflict is not a
    head-on meeting in a corridor the reasoning applies to."""
    if conflict.kind not in ("vertex", "edge"):
        return None
    found: Corridor | None = None
    for cell in conflict.cells:
        found = corridor(grid, cell)
        if found is not None:
            break
    if found is None:
        return None
    zone = found.interior | set(found.ends)
    if any(starts[a] in zone or goals[a] in zone for a in conflict.agents):
        return None  # an agent that starts or stops in the corridor need not cross it
    after = conflict.time + (1 if conflict.kind == "edge" else 0)
    a, b = conflict.agents
    exit_a, exit_b = _exit(paths[a], after, found), _exit(paths[b], after, found)
    if exit_a is None or exit_b is None or exit_a == exit_b:
        return None  # not heading out at opposite ends
    exits = (exit_a, exit_b)
    earliest_a, earliest_b = arrival(a, exit_a, None), arrival(b, exit_b, None)
    if earliest_a is None or earliest_b is None:
        return None
    earliest = (earliest_a, earliest_b)
    around = [arrival(agent, x, found.interior) for agent, x in zip(conflict.agents, exits)]
    split = []
    for i, agent in enumerate(conflict.agents):
        other_first = earliest[1 - i] + found.length
        detour = around[i]
        last = other_first if detour is None else min(detour - 1, other_first)
        if _first_visit(paths[agent], exits[i]) > last:
            return None  # this child would keep the current path: no progress
        split.append((agent, exits[i], last))
    return split


def _exit(path: list[Cell], after: int, found: Corridor) -> Cell | None:
    """The first end of the corridor the path reaches from ``after`` on."""
    for t in range(after, len(path)):
        if at(path, t) in found.ends:
            return at(path, t)
    return None


def _first_visit(path: list[Cell], cell: Cell) -> int:
    return next((t for t, here in enumerate(path) if here == cell), 1 << 30)


# --- rectangles -----------------------------------------------------------------------------
#
# Rectangle reasoning (after Li et al. 2019), in the form this module can prove
# sound: both agents are on time at the conflict, i.e. have walked from their
# starts (time 0) straight towards it without a wait or a step back, so an agent
# at a cell at its Manhattan distance from its start got there that way too.
# Reflect the grid so both move towards +x and +y, and let the "left" agent L
# start at the rectangle's top row left of it and the "top" agent T at its left
# column above it (Rs = the starts' componentwise max, Rg = the monotone ends'
# componentwise min). If L is on time at a cell of the rectangle's right side
# and T on time at a cell of its bottom side, their monotone walks cross the
# rectangle left to right and top to bottom, so they share a cell, which both
# reach at the same time (their starts lie on one anti-diagonal, as the
# conflict shows): a vertex conflict. So every solution keeps L off its barrier
# (the right side at L's on-time times) or T off its own: one split for the
# whole family of crossings CBS would otherwise try one by one.

Barrier = tuple[Cell, Cell, int]  # first cell, last cell (one straight segment), time at the first


def rectangle_split(conflict: Conflict, paths: list[list[Cell]]) -> list[tuple[int, Barrier]] | None:
    """``[(agent, barrier), (other, barrier)]``: each child keeps its agent off
    every barrier cell at the barrier's time for it. ``None`` when the conflict
    is not a rectangle conflict of the kind above, or a child would keep the
    current path."""
    if conflict.kind != "vertex":
        return None
    t = conflict.time
    a, b = conflict.agents
    sign_a, sign_b = _on_time(paths[a], t), _on_time(paths[b], t)
    if sign_a is None or sign_b is None:
        return None
    (ra, ca), (rb, cb) = sign_a, sign_b
    dr = ra or rb
    dc = ca or cb
    if not dr or not dc or (ra and rb and ra != rb) or (ca and cb and ca != cb):
        return None

    def flip(cell: Cell) -> tuple[int, int]:  # reflected: both walk towards +x (columns) and +y (rows)
        return cell[1] * dc, cell[0] * dr

    def back(x: int, y: int) -> Cell:
        return y * dr, x * dc

    ends = [flip(_monotone_end(paths[agent], t, dr, dc)) for agent in (a, b)]
    starts = [flip(paths[agent][0]) for agent in (a, b)]
    rs = (max(starts[0][0], starts[1][0]), max(starts[0][1], starts[1][1]))
    rg = (min(ends[0][0], ends[1][0]), min(ends[0][1], ends[1][1]))
    if rs[0] > rg[0] or rs[1] > rg[1]:
        return None
    if starts[0][0] <= starts[1][0] and starts[0][1] >= starts[1][1]:
        left, top = 0, 1
    elif starts[1][0] <= starts[0][0] and starts[1][1] >= starts[0][1]:
        left, top = 1, 0
    else:
        return None  # one walks behind the other: not a crossing
    sl, st = starts[left], starts[top]
    barriers = {
        left: (back(rg[0], rs[1]), back(rg[0], rg[1]), (rg[0] - sl[0]) + (rs[1] - sl[1])),
        top: (back(rs[0], rg[1]), back(rg[0], rg[1]), (rs[0] - st[0]) + (rg[1] - st[1])),
    }
    agents = (a, b)
    split = []
    for i in (0, 1):
        barrier = barriers[i]
        if not any(at(paths[agents[i]], when) == cell for cell, when in barrier_cells(barrier)):
            return None
        split.append((agents[i], barrier))
    return split


def barrier_cells(barrier: Barrier) -> list[tuple[Cell, int]]:
    """Each cell of the segment with its time: one step later per cell."""
    (r0, c0), (r1, c1), t = barrier
    steps = abs(r1 - r0) + abs(c1 - c0)
    dr, dc = (r1 > r0) - (r1 < r0), (c1 > c0) - (c1 < c0)
    return [((r0 + k * dr, c0 + k * dc), t + k) for k in range(steps + 1)]


def _on_time(path: list[Cell], t: int) -> tuple[int, int] | None:
    """The row and column directions of a walk from the start that reaches its
    cell at ``t`` in ``t`` moves (no wait, no step back); ``None`` if it does not."""
    if t >= len(path):
        return None
    (r0, c0), (r, c) = path[0], path[t]
    if abs(r - r0) + abs(c - c0) != t:
        return None
    return (r > r0) - (r < r0), (c > c0) - (c < c0)


def _monotone_end(path: list[Cell], t: int, dr: int, dc: int) -> Cell:
    """The last cell of the walk on from ``t`` that keeps moving along ``dr``/``dc``."""
    k = t
    while k + 1 < len(path):
        (r, c), (r1, c1) = path[k], path[k + 1]
        if (r1 - r, c1 - c) not in ((dr, 0), (0, dc)):
            break
        k += 1
    return path[k]
