"""S2, centralized detection (the core's ``detect``) and the occupancy index the
coordinator re-simulates repairs against. This is the coordinator's tool;
agents never see it."""

from __future__ import annotations

import heapq
import itertools
from collections import Counter
from collections.abc import Iterator, Sequence

from harness.model import Cell
from harness.search.conflicts import Conflict, ConflictKind, at, detect, rest_time

__all__ = ["Conflict", "ConflictBook", "Occupancy", "Passing", "at", "conflicts_of", "detect", "rest_time"]


class Occupancy:
    """Where every agent is when, for re-simulating one agent's candidate plan
    against all the others (the coordinator's soundness check)."""

    def __init__(self, paths: Sequence[Sequence[Cell]]) -> None:
        self.paths = [list(p) for p in paths]
        self.cells: dict[tuple[Cell, int], set[int]] = {}
        self.moves: dict[tuple[int, Cell, Cell], set[int]] = {}
        self.resting: dict[Cell, tuple[int, int]] = {}  # cell -> (agent, rest time), the earliest to rest there
        self._all_resting: dict[Cell, dict[int, int]] = {}  # cell -> every agent resting there (a deferred
        # agent parked at its start may rest on another's goal): removing one must not forget the other
        self._lengths: Counter[int] = Counter()  # plan length -> how many plans have it (for ``horizon``)
        self._longest = 0
        for agent, path in enumerate(self.paths):
            self._add(agent, path)

    def _add(self, agent: int, path: list[Cell]) -> None:
        self._lengths[len(path)] += 1
        self._longest = max(self._longest, len(path))
        rest = rest_time(path)
        for t in range(rest):
            self.cells.setdefault((path[t], t), set()).add(agent)
            if path[t + 1] != path[t]:
                self.moves.setdefault((t, path[t], path[t + 1]), set()).add(agent)
        self._all_resting.setdefault(path[-1], {})[agent] = rest
        self._set_resting(path[-1])

    def _remove(self, agent: int, path: list[Cell]) -> None:
        self._lengths[len(path)] -= 1
        if not self._lengths[len(path)]:
            del self._lengths[len(path)]
            if len(path) == self._longest:
                self._longest = max(self._lengths, default=0)
        rest = rest_time(path)
        for t in range(rest):
            self.cells[(path[t], t)].discard(agent)
            if path[t + 1] != path[t]:
                self.moves[(t, path[t], path[t + 1])].discard(agent)
        self._all_resting[path[-1]].pop(agent, None)
        self._set_resting(path[-1])

    def free_after(self, agent: int, cell: Cell, t: int, limit: int) -> int:
        """For how many timesteps after ``t`` (at most ``limit``) no other agent is on
        ``cell``: how long ``agent`` could hold it."""
        parked = [rest for a, rest in self.resting_at(cell).items() if a != agent]
        until = min([t + limit, *(rest - 1 for rest in parked)])
        for u in range(t + 1, until + 1):
            if any(other != agent for other in self.cells.get((cell, u), ())):
                return u - t - 1
        return max(0, until - t)

    def resting_at(self, cell: Cell) -> dict[int, int]:
        """Every agent at rest on ``cell``, with the time it came to rest."""
        return self._all_resting.get(cell, {})

    def _set_resting(self, cell: Cell) -> None:
        there = self._all_resting.get(cell)
        if there:
            agent = min(there, key=lambda a: (there[a], a))
            self.resting[cell] = (agent, there[agent])
        else:
            self.resting.pop(cell, None)

    def horizon(self) -> int:
        """The length of the longest plan: from then on every agent rests (kept as plans change)."""
        return self._longest

    def replace(self, agent: int, path: list[Cell]) -> None:
        self._remove(agent, self.paths[agent])
        self.paths[agent] = list(path)
        self._add(agent, self.paths[agent])

    def clashes(self, agent: int, path: Sequence[Cell], first: int, last: int) -> set[int]:
        """Other agents that ``path`` collides with at a timestep in ``first..last``."""
        return {other for _, _, other in self.collisions(agent, path, first, last)}

    def collisions(self, agent: int, path: Sequence[Cell], first: int, last: int) -> list[tuple[int, Cell, int]]:
        """``(t, cell, other)`` for every collision of ``path`` in ``first..last``
        (for a swap, the cell ``path`` moves into)."""
        return list(self.iter_collisions(agent, path, first, last))

    def collides(self, agent: int, path: Sequence[Cell], first: int, last: int) -> bool:
        """Whether ``path`` collides at all in ``first..last`` (stops at the first
        collision; the re-simulation every candidate repair goes through, so a
        plain loop rather than ``iter_collisions``)."""
        rest, end = rest_time(path), len(path) - 1
        cells, moves, resting = self.cells, self.moves, self.resting
        for t in range(first, last + 1):
            cell = path[t] if t <= end else path[end]
            there = cells.get((cell, t))
            if there and (len(there) > 1 or agent not in there):
                return True
            parked = resting.get(cell)
            if parked is not None and parked[0] != agent and t >= parked[1]:
                return True
            if t < rest:
                following = path[t + 1]
                if following != cell:
                    swapping = moves.get((t, following, cell))
                    if swapping and (len(swapping) > 1 or agent not in swapping):
                        return True
        return False

    def iter_collisions(
        self, agent: int, path: Sequence[Cell], first: int, last: int
    ) -> Iterator[tuple[int, Cell, int]]:
        """The collisions of ``collisions``, one at a time, in time order."""
        rest = rest_time(path)
        cells, moves, resting = self.cells, self.moves, self.resting
        for t in range(first, last + 1):
            cell = path[t] if t < len(path) else path[-1]
            for other in cells.get((cell, t), ()):
                if other != agent:
                    yield (t, cell, other)
            parked = resting.get(cell)
            if parked is not None and parked[0] != agent and t >= parked[1]:
                yield (t, cell, parked[0])
            if t < rest and path[t + 1] != cell:
                for other in moves.get((t, path[t + 1], cell), ()):
                    if other != agent:
                        yield (t, path[t + 1], other)


class Passing:
    """When agents on the move are on each cell and make each move, read off an
    ``Occupancy`` once (plans added later with ``add``): for finding the first
    timestep a plan started later meets none of them (``first_clear``) in time
    linear in what passes along the plan, instead of re-simulating every start."""

    def __init__(self, occupancy: Occupancy) -> None:
        self.at: dict[Cell, list[int]] = {}
        self.moving: dict[tuple[Cell, Cell], list[int]] = {}
        for (cell, t), agents in occupancy.cells.items():
            if agents:
                self.at.setdefault(cell, []).append(t)
        for (t, a, b), agents in occupancy.moves.items():
            if agents:
                self.moving.setdefault((a, b), []).append(t)

    def add(self, path: Sequence[Cell]) -> None:
        """One more agent's plan, on the move until it rests."""
        for t in range(rest_time(path)):
            self.at.setdefault(path[t], []).append(t)
            if path[t + 1] != path[t]:
                self.moving.setdefault((path[t], path[t + 1]), []).append(t)

    def first_clear(self, alone: Sequence[Cell], last: int) -> int | None:
        """The least ``begin`` in ``0..last`` such that waiting at ``alone[0]`` until
        ``begin``, then following ``alone`` and resting at its end, meets no agent
        on the move (on a cell, or swapping), or None; ``alone`` has no waits."""
        start, goal, length = alone[0], alone[-1], len(alone)
        lo = max([0, *(t - length + 2 for t in self.at.get(goal, ()))])  # resting at the goal: after the last pass
        hi = min([last, *(t - 1 for t in self.at.get(start, ()))])  # waiting at the start: before the first
        bad = {t - k for k in range(1, length) for t in self.at.get(alone[k], ())}
        bad.update(t - k for k in range(length - 1) for t in self.moving.get((alone[k + 1], alone[k]), ()))
        return next((begin for begin in range(lo, hi + 1) if begin not in bad), None)


class ConflictBook:
    """The conflicts of the plans in an ``Occupancy``, kept up to date as plans
    change: after a repair only the changed agents' conflicts are found again
    (against the index), where ``detect`` would go over every path. Ordered by
    time, then agents, kind and cells; the same conflicts ``detect`` finds
    (``tests/test_icmapf.py`` checks it against ``detect`` over random repairs)."""

    def __init__(self, occupancy: Occupancy) -> None:
        self.occupancy = occupancy
        self.of: dict[int, set[Conflict]] = {a: set() for a in range(len(occupancy.paths))}
        self.every: set[Conflict] = set(detect(occupancy.paths))
        for conflict in self.every:
            for a in conflict.agents:
                self.of[a].add(conflict)
        self.dirty: set[int] = set()
        # Every conflict ever added, by order; ones no longer in ``every`` are skipped when they surface.
        self._pushed = itertools.count()  # ties (a conflict gone and back) never compare conflicts
        self._heap = [(_order(c), next(self._pushed), c) for c in self.every]
        heapq.heapify(self._heap)

    def changed(self, agent: int) -> None:
        """``agent``'s plan was replaced in the occupancy."""
        self.dirty.add(agent)

    def conflicts(self) -> list[Conflict]:
        """Every conflict, in order."""
        self._refresh()
        return sorted(self.every, key=_order)

    def earliest(self) -> Conflict | None:
        """The first conflict in that order, None when there is none."""
        self._refresh()
        heap = self._heap
        while heap and heap[0][2] not in self.every:
            heapq.heappop(heap)
        return heap[0][2] if heap else None

    def involvement(self, agent: int) -> int:
        """How many conflicts ``agent`` is in (S3's fewest-future-collisions count)."""
        self._refresh()
        return len(self.of[agent])

    def _refresh(self) -> None:
        for agent in self.dirty:
            for conflict in self.of[agent]:
                self.every.discard(conflict)
                for a in conflict.agents:
                    if a != agent:
                        self.of[a].discard(conflict)
            self.of[agent] = set()
        for agent in self.dirty:
            for conflict in conflicts_of(self.occupancy, agent):
                if conflict not in self.every:
                    heapq.heappush(self._heap, (_order(conflict), next(self._pushed), conflict))
                self.every.add(conflict)
                for a in conflict.agents:
                    self.of[a].add(conflict)
        self.dirty.clear()


def _order(c: Conflict) -> tuple[int, tuple[int, int], str, tuple[Cell, ...]]:
    return (c.time, c.agents, c.kind, c.cells)


def conflicts_of(occupancy: Occupancy, agent: int) -> set[Conflict]:
    """Every conflict of ``agent``'s plan with another, in ``detect``'s form:
    a vertex conflict names the lower agent first; a swap's cells are the move
    of the higher agent; a target conflict names the resting agent first."""
    path = occupancy.paths[agent]
    rest = rest_time(path)
    found: set[Conflict] = set()
    for t in range(rest):
        cell, following = path[t], path[t + 1]
        for other in occupancy.cells.get((cell, t), ()):
            if other != agent:
                found.add(Conflict(t, ConflictKind.VERTEX, (cell,), (min(agent, other), max(agent, other))))
        parked = occupancy.resting.get(cell)
        if parked is not None and parked[0] != agent and t >= parked[1]:
            found.add(Conflict(t, ConflictKind.TARGET, (cell,), (parked[0], agent), parked[0]))
        if following != cell:
            for other in occupancy.moves.get((t, following, cell), ()):
                if other != agent:
                    cells = (cell, following) if agent > other else (following, cell)
                    found.add(Conflict(t, ConflictKind.EDGE, cells, (min(agent, other), max(agent, other))))
    goal = path[-1]
    for t in range(rest, occupancy.horizon()):
        for other in occupancy.cells.get((goal, t), ()):
            if other != agent:
                found.add(Conflict(t, ConflictKind.TARGET, (goal,), (agent, other), agent))
    return found
