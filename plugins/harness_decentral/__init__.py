"""``fov-astar``: a weight-free decentralized baseline, run by the rollout
engine (``harness.rollout``) like the learned methods, so that a learned-style
row runs on any machine.

Each agent follows a shortest path of the static map to its goal (the BFS
distance map of ``harness.search``) and avoids the other agents it sees: those
inside the ``(2r+1) x (2r+1)`` box around it (``radius``). Of a visible agent
it knows the cell, the index and whether it is done (on its goal for good, as
pogema shows by removing finished agents). It sends no messages and reads
nothing beyond its view, so its information use is the engine's ``fov``
record alone. Every step, for each agent not on its goal:

1. Its next cell: the next one of its detour when it has one (below), else a
   neighbour one step closer to its goal, the first free of them in the
   agent's own order of the four moves (a seeded shuffle, ``--seed``). A cell
   where it sees an agent is not free; a detour whose next cell is not free
   is dropped.
2. After a move that failed (it collided: the engine sent it back), for the
   next ``patience`` steps it does not enter that cell while it sees an
   unfinished agent of a lower index next to it: the lowest index goes first.
3. With no free next cell it waits. Once it has waited ``patience`` steps in a
   row it plans a detour: A* on the static map to its goal around every agent
   it sees, followed until it ends or is blocked; but an unfinished agent of a
   higher index in its way is left to make way itself, for up to twice
   ``patience`` steps. With no detour, blocked by an unfinished agent, it
   steps out of the way: to a free neighbour, first one beside the line to
   that agent, then one closer to its goal.

It is deterministic under the seed, and complete for nothing: an agent on its
goal never moves (the engine's rule), so an instance needing one to make way
is out of reach, and it cannot prove an instance infeasible (it reports
``unsolved`` after the step limit). See ``README.md`` in this folder.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from harness import Instance, Parameter, hookimpl
from harness.interfaces import Policy, RolloutState, Solver
from harness.ledger import InformationLedger
from harness.model import Cell, GridMap
from harness.observations import neighbours_in_view
from harness.rollout import DELTAS, Action, RolloutSolver
from harness.search import astar, distance_map

__version__ = "0.1.0"

MOVES = (Action.UP, Action.DOWN, Action.LEFT, Action.RIGHT)
ACTION_OF = {(int(DELTAS[a][0]), int(DELTAS[a][1])): a for a in Action}


@dataclass(frozen=True)
class Sight:
    """What one agent sees of the others: who stands where, and who is done."""

    agent: int
    at: dict[Cell, int]
    done: frozenset[int]

    def unfinished_below(self, cell: Cell) -> bool:
        """Whether an unfinished agent of a lower index stands next to ``cell``."""
        return any(
            other < self.agent and other not in self.done and abs(r - cell[0]) + abs(c - cell[1]) == 1
            for (r, c), other in self.at.items()
        )


class FovAStar(Policy):
    name = "fov-astar"
    parameters = {
        "radius": Parameter(
            4,
            "view radius: an agent sees the agents inside the (2r+1)x(2r+1) box around it "
            "(2 at least: it must see every agent that could enter the cell it enters)",
            minimum=2,
            maximum=64,
        ),
        "patience": Parameter(
            3, "steps an agent waits for a blocked cell before it plans around the agents it sees", minimum=1
        ),
    }

    def reset(self, instance: Instance, seed: int) -> None:
        self.grid: GridMap = instance.grid
        self.goals: list[Cell] = [(int(r), int(c)) for r, c in instance.goals]
        self.distance = [distance_map(instance.grid, goal) for goal in self.goals]
        rng = np.random.default_rng(seed)
        self.order = [[MOVES[i] for i in rng.permutation(len(MOVES))] for _ in self.goals]
        self.waited = np.zeros(len(self.goals), dtype=np.int64)
        self.tried: list[Cell | None] = [None] * len(self.goals)
        self.yielding: list[tuple[Cell, int] | None] = [None] * len(self.goals)  # (cell, until step)
        self.detours: list[list[Cell]] = [[] for _ in self.goals]
        self.last: np.ndarray | None = None

    def act(self, state: RolloutState, ledger: InformationLedger) -> np.ndarray:
        positions = state.positions
        moved = np.ones(len(positions), dtype=bool) if self.last is None else (positions != self.last).any(axis=1)
        self.waited = np.where(moved, 0, self.waited + 1)
        seen = neighbours_in_view(positions, int(self.params["radius"]))
        done = frozenset(int(a) for a in np.flatnonzero(state.arrived))
        actions = np.full(len(positions), int(Action.STAY), dtype=np.int64)
        for agent in np.flatnonzero(~state.arrived):
            here = (int(positions[agent, 0]), int(positions[agent, 1]))
            others = {(int(positions[j, 0]), int(positions[j, 1])): int(j) for j in np.flatnonzero(seen[agent])}
            sight = Sight(int(agent), others, done)
            tried = self.tried[agent]
            if tried is not None and tried != here and not moved[agent]:  # its move failed: it collided
                self.yielding[agent] = (tried, state.t + int(self.params["patience"]))
            there = self._choose(sight, here, state.t)
            self.tried[agent] = there
            actions[agent] = ACTION_OF[(there[0] - here[0], there[1] - here[1])]
        self.last = positions.copy()
        return actions

    def _choose(self, sight: Sight, here: Cell, t: int) -> Cell:
        """Where the agent goes next (``here``: it waits)."""
        agent = sight.agent
        detour = self.detours[agent]
        if detour and detour[0] == here:
            detour.pop(0)
        if detour and detour[0] in sight.at:
            detour.clear()
        there, blocker = (detour[0], None) if detour else self._closer(agent, here, sight)
        if there is not None:
            held = self.yielding[agent]
            if held is not None and held[0] == there and t < held[1] and sight.unfinished_below(there):
                return here  # it collided there: the lowest index goes first
            return there
        owner = None if blocker is None else sight.at[blocker]
        patience, waited = self.params["patience"], self.waited[agent]
        # An unfinished blocker of a higher index makes way itself, unless that takes twice the patience.
        makes_way = owner is not None and owner > agent and owner not in sight.done and waited < 2 * patience
        if waited < patience or makes_way:
            return here
        path = astar(self.grid, here, self.goals[agent], blocked=set(sight.at))
        if path is not None and len(path) > 1:
            self.detours[agent] = path[1:]
            return path[1]
        if blocker is not None and owner not in sight.done:
            return self._aside(agent, here, blocker, sight) or here
        return here

    def _closer(self, agent: int, here: Cell, sight: Sight) -> tuple[Cell | None, Cell | None]:
        """The first free neighbour one step closer to the goal, in the agent's
        order of moves; else ``None`` and the first of them taken (the blocker)."""
        distance = self.distance[agent]
        blocker = None
        for cell in self._neighbours(agent, here):
            if 0 <= distance[cell] < distance[here]:
                if cell not in sight.at:
                    return cell, None
                blocker = blocker or cell
        return None, blocker

    def _aside(self, agent: int, here: Cell, blocker: Cell, sight: Sight) -> Cell | None:
        """A free neighbour out of ``blocker``'s way: beside the line to it first, then closer to the goal."""
        axis = (blocker[0] - here[0], blocker[1] - here[1])
        free = [cell for cell in self._neighbours(agent, here) if cell not in sight.at]
        if not free:
            return None

        def rank(cell: Cell) -> tuple[bool, int]:
            behind = (here[0] - cell[0], here[1] - cell[1]) == axis
            return behind, int(self.distance[agent][cell])

        return min(free, key=rank)

    def _neighbours(self, agent: int, here: Cell) -> list[Cell]:
        """The free cells next to ``here``, in the agent's order of moves."""
        cells = [(here[0] + int(DELTAS[a][0]), here[1] + int(DELTAS[a][1])) for a in self.order[agent]]
        return [cell for cell in cells if self.grid.is_free(cell)]


class FovAStarSolver(RolloutSolver):
    """``fov-astar`` as a solver: the policy run by the rollout engine."""

    name = "fov-astar"
    version = __version__
    policy = FovAStar


@hookimpl
def register_policies(register: Callable[[type[Policy]], None]) -> None:
    register(FovAStar)


@hookimpl
def register_solvers(register: Callable[[type[Solver]], None]) -> None:
    register(FovAStarSolver)


__all__ = ["FovAStar", "FovAStarSolver"]
