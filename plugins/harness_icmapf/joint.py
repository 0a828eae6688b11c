"""S4.3, local joint planning: A* in the joint space of a few agents over a
short window, everyone else a fixed reservation."""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Sequence
from typing import TypeVar

from harness.model import Cell, GridMap
from harness.search import DeadlineExceeded, ReservationTable, distance_table

Node = tuple[int, tuple[int, ...]]  # (timestep, every member's cell index)
T = TypeVar("T")


def joint_astar(
    grid: GridMap,
    starts: Sequence[Cell],
    targets: Sequence[Cell],
    start_time: int,
    table: ReservationTable,
    allowed: set[int],
    max_time: int,
    max_expansions: int,
    deadline: float | None = None,
) -> list[list[Cell]] | None:
    """Segments (one per agent, all the same length) taking every agent from its
    start at ``start_time`` to its target at one common time, no later than
    ``max_time``, without colliding with each other or with ``table``."""
    width, cells = grid.width, grid.height * grid.width
    source = tuple(s[0] * width + s[1] for s in starts)
    goal = tuple(g[0] * width + g[1] for g in targets)
    heuristics = [distance_table(grid, g) for g in targets]
    if any(h[s] < 0 for h, s in zip(heuristics, source)):
        return None
    # The reservation table's own sets, read directly: this is the hot loop, and the table is the same library's.
    vertex, edge, forever = table._vertex, table._edge, table._forever
    neighbors = grid.neighbors
    infinity = 1 << 60

    def h(state: tuple[int, ...]) -> int:
        return max(dist[c] for dist, c in zip(heuristics, state))

    size = len(starts)
    pairs = [(a, b) for a in range(size) for b in range(a + 1, size)]
    counter = itertools.count()
    heap = [(start_time + h(source), next(counter), start_time, source)]
    parent: dict[Node, Node | None] = {(start_time, source): None}
    expansions = 0
    while heap:
        _, _, t, state = heapq.heappop(heap)
        if state == goal:
            chain = trace_back(parent, (t, state))
            return [[divmod(s[k], width) for _, s in chain] for k in range(len(starts))]
        expansions += 1
        if expansions > max_expansions:
            return None
        if deadline is not None and not expansions & 255 and time.monotonic() > deadline:
            raise DeadlineExceeded
        nt = t + 1
        if nt > max_time:
            continue
        options = []
        for here in state:
            moves = []
            for there in (here, *neighbors[here]):
                if there not in allowed and there != here:
                    continue
                if nt * cells + there in vertex or nt >= forever.get(there, infinity):
                    continue
                if there != here and (t * cells + here) * cells + there in edge:
                    continue
                moves.append(there)
            if not moves:
                break
            options.append(moves)
        else:
            for combo in itertools.product(*options):
                if len(set(combo)) < size or any(combo[a] == state[b] and combo[b] == state[a] for a, b in pairs):
                    continue  # two members in one cell, or swapping
                key = (nt, combo)
                if key in parent:
                    continue
                f = nt + h(combo)
                if f > max_time:
                    continue  # cannot reach the targets inside the window
                parent[key] = (t, state)
                heapq.heappush(heap, (f, next(counter), nt, combo))
    return None


def trace_back(parent: dict[T, T | None], node: T) -> list[T]:
    """The nodes from the start (whose parent is None) to ``node``, following
    ``parent``: the joint search's states, and the agent's breadth-first routes."""
    chain = [node]
    step = parent[node]
    while step is not None:
        chain.append(step)
        step = parent[step]
    chain.reverse()
    return chain
