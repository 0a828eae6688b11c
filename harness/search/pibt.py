"""PIBT: every agent steps at once, by priority inheritance with backtracking.

After Okumura, Machida, Défago and Tamura, "Priority Inheritance with
Backtracking for Iterative Multi-agent Path Finding" (IJCAI 2019), with the
swap Okumura added in "Engineering LaCAM*: Towards Real-Time, Large-Scale, and
Near-Optimal Multi-Agent Pathfinding" (AAMAS 2024) for agents that meet head-on
in a corridor. Each step, agents in priority order (the longest away from
their goals first) take the free neighbouring cell nearest their goal; one that
wants a cell held by an agent that has not stepped yet lends it its priority,
and takes its next choice if that agent finds no way out. A step costs a few
dictionary operations per agent, so hundreds of agents move together where
planning them one after another in space-time would search for minutes.

Agents may be given plans to keep to (``plans``): while an agent is where its
plan has it, it steps before the others, to its plan's next cell if it can;
one that had to leave its plan heads for its goal like the rest from then on.

PIBT is not complete: a run that has not brought every agent to its goal (and
every plan to its end) within ``max_steps`` returns ``None``.
"""

from __future__ import annotations

import random
import sys
import time
from collections.abc import Sequence

from ..model import Cell, GridMap
from .conflicts import rest_time
from .distance import distance_table
from .spacetime import DeadlineExceeded


def pibt(
    grid: GridMap,
    starts: Sequence[Cell],
    goals: Sequence[Cell],
    *,
    max_steps: int,
    plans: Sequence[Sequence[Cell] | None] | None = None,
    deadline: float | None = None,
    seed: int = 0,
) -> list[list[Cell]] | None:
    """One path per agent, from ``starts`` at time 0 to ``goals``, meeting no
    other (no shared cell, no swap), each ending when its agent comes to rest;
    ``None`` if PIBT does not get there in ``max_steps`` steps. A plan in
    ``plans`` starts at the agent's start. ``deadline`` is a
    ``time.monotonic()`` value; passing it raises ``DeadlineExceeded``."""
    width = grid.width
    run = _Run(grid, [c[0] * width + c[1] for c in goals], seed)
    if any(run.dist[i][c[0] * width + c[1]] < 0 for i, c in enumerate(starts)):
        return None
    follow = [None if p is None else [c[0] * width + c[1] for c in p] for p in (plans or [None] * len(starts))]
    here = [c[0] * width + c[1] for c in starts]
    history = [here]
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 2 * len(starts) + 200))  # a push can pass through every agent
    try:
        for t in range(max_steps + 1):
            if run.done(here, follow, t):
                return _paths(history, width)
            if deadline is not None and time.monotonic() > deadline:
                raise DeadlineExceeded
            here = run.step(here, follow, t)
            history.append(here)
    finally:
        sys.setrecursionlimit(limit)
    return None


def _paths(history: list[list[int]], width: int) -> list[list[Cell]]:
    """Per agent, its cells over time, up to the step it comes to rest."""
    paths = []
    for agent in range(len(history[0])):
        cells = [divmod(state[agent], width) for state in history]
        paths.append(cells[: rest_time(cells) + 1])
    return paths


class _Run:
    """What lasts from one step to the next: goals, their distances, priorities."""

    def __init__(self, grid: GridMap, goals: list[int], seed: int) -> None:
        self.grid, self.goals = grid, goals
        self.dist = [distance_table(grid, divmod(g, grid.width)) for g in goals]
        self.rng = random.Random(seed)
        # PIBT's priority: steps spent away from the goal, plus a tie-break in [0, 1)
        self.priority = [self.rng.random() for _ in goals]

    def done(self, here: list[int], follow: list[list[int] | None], t: int) -> bool:
        return here == self.goals and all(p is None or t >= len(p) - 1 for p in follow)

    def step(self, here: list[int], follow: list[list[int] | None], t: int) -> list[int]:
        for agent, cell in enumerate(here):
            if cell == self.goals[agent]:
                self.priority[agent] %= 1.0
            else:
                self.priority[agent] += 1.0
        for agent, plan in enumerate(follow):
            if plan is not None and t >= len(plan) - 1:
                follow[agent] = None  # at rest: from now on it makes way like any agent at its goal
        on_plan = [p is not None and p[t] == here[a] for a, p in enumerate(follow)]
        planned = {a: p[t + 1] for a, p in enumerate(follow) if p is not None and on_plan[a]}
        order = sorted(range(len(here)), key=lambda a: (not on_plan[a], -self.priority[a]))
        step = _Step(self, here, planned)
        for agent in order:
            if step.to[agent] < 0:
                step.move(agent, None)
        for agent, plan in enumerate(follow):
            if plan is not None and (not on_plan[agent] or step.to[agent] != plan[t + 1]):
                follow[agent] = None  # it left its plan: from now on it heads for its goal
        return step.to


class _Step:
    """One PIBT step: ``to[agent]`` is where it goes (-1: not decided yet)."""

    def __init__(self, run: _Run, here: list[int], planned: dict[int, int]) -> None:
        self.run, self.here, self.planned = run, here, planned
        self.neighbors = run.grid.neighbors
        self.occupant = {cell: agent for agent, cell in enumerate(here)}
        self.claimed: dict[int, int] = {}  # cell -> the agent going there
        self.wanted = set(planned.values())  # where agents on their plans go next
        self.to = [-1] * len(here)

    def move(self, agent: int, pusher: int | None) -> bool:
        """Give ``agent`` its next cell, pushing agents that have not stepped yet
        out of the way; False when it found none and stays (if it may)."""
        here = self.here[agent]
        candidates = self._candidates(agent)
        puller = None if agent in self.planned else self._swap_partner(agent, candidates[0])
        if puller is not None:
            candidates.reverse()  # step back to let the other pass, then swap
        for rank, cell in enumerate(candidates):
            if cell in self.claimed:
                continue
            other = self.occupant.get(cell)
            if other is not None and self.to[other] == here:
                continue  # a swap
            self.to[agent], self.claimed[cell] = cell, agent
            if other is not None and other != agent and self.to[other] < 0 and not self.move(other, agent):
                continue
            if rank == 0 and puller is not None and self.to[puller] < 0 and here not in self.claimed:
                self.to[puller], self.claimed[here] = here, puller
            return True
        holder = self.claimed.get(here)
        if holder is None or holder in (agent, pusher):
            self.to[agent], self.claimed[here] = here, agent
        return False

    def _candidates(self, agent: int) -> list[int]:
        """Its cell and neighbours, nearest its goal first (at random among
        equals, and away from where agents on their plans go next); an agent on
        its plan tries its plan's next cell first."""
        here, dist, rng = self.here[agent], self.run.dist[agent], self.run.rng
        cells = [*self.neighbors[here], here]
        rng.shuffle(cells)
        cells.sort(key=lambda c: (dist[c], c in self.wanted))
        planned = self.planned.get(agent)
        if planned is not None:
            cells.remove(planned)
            cells.insert(0, planned)
        return cells

    # --- the swap (Okumura's "Engineering LaCAM*") --------------------------------------

    def _swap_partner(self, agent: int, best: int) -> int | None:
        """The agent to swap places with, when ``agent`` and it would block each
        other in a corridor: the one on ``best`` coming its way (it will be pulled
        after ``agent`` steps back), or a neighbour ``agent`` is in the way of."""
        here = self.here[agent]
        if best == here:
            return None
        other = self.occupant.get(best)
        if other is not None and self.to[other] < 0 and self._swap_required(agent, other, here, best):
            if self._swap_possible(best, here):
                return other
        for cell in self.neighbors[here]:
            other = self.occupant.get(cell)
            if other is None or cell == best:
                continue
            if self._swap_required(other, agent, here, best) and self._swap_possible(best, here):
                return other
        return None

    def _onward(self, behind: int, ahead: int) -> list[int]:
        """The cells past ``ahead`` coming from ``behind``, leaving out dead ends
        where an agent rests at its goal."""
        return [c for c in self.neighbors[ahead] if c != behind and not self._parked_in_dead_end(c)]

    def _parked_in_dead_end(self, cell: int) -> bool:
        other = self.occupant.get(cell)
        return len(self.neighbors[cell]) == 1 and other is not None and self.run.goals[other] == cell

    def _swap_required(self, pusher: int, puller: int, pushing: int, pulling: int) -> bool:
        """Whether ``pusher`` (on ``pushing``) can only get past ``puller`` (on
        ``pulling``) by swapping: along the corridor ahead of it there is no
        place to step aside before the pusher gets closer to its goal, and the
        puller wants to go the other way."""
        dist = self.run.dist[pusher]
        for _ in range(len(self.neighbors)):
            if dist[pulling] >= dist[pushing]:
                break
            onward = self._onward(pushing, pulling)
            if len(onward) >= 2:
                return False  # room to step aside
            if not onward:
                break
            pushing, pulling = pulling, onward[0]
        closer = self.run.dist[puller]
        return closer[pushing] < closer[pulling] and (dist[pushing] == 0 or dist[pulling] < dist[pushing])

    def _swap_possible(self, pushing: int, pulling: int) -> bool:
        """Whether pulling back along the corridor from ``pulling`` reaches a
        fork where the two agents can pass each other."""
        origin = pushing
        for _ in range(len(self.neighbors)):
            if pulling == origin:
                return False
            onward = self._onward(pushing, pulling)
            if len(onward) >= 2:
                return True
            if not onward:
                return False
            pushing, pulling = pulling, onward[0]
        return False
