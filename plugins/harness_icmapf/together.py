"""Moving together: when alerts have failed for most agents, the coordinator
steps every agent at once (PIBT, ``harness.search.pibt``) instead of
re-entering the deferred ones one by one.

Once more than ``together_share`` of the agents are deferred (parked at their
starts), repairing one conflict at a time has failed for most of them, and
planning them back one after another around every other plan (guided
re-entry) is prioritized planning at its most crowded: on the warehouse at 512
agents that took minutes, where PIBT takes seconds (BENCHMARKS.md).
The settled agents keep to their plans as long as the others can make way;
the deferred ones, and any settled agent that had to leave its plan, head for
their goals.

Each agent whose path changed is handed its new path as an instruction the
coordinator computed from other agents' states, counted as ``joint-step``: the
other agents' states it steps around (``guided.stepped_around`` against
everyone's final paths: at every timestep each move or wait out of its cell
that another agent blocks, and the last pass through its goal). An agent
still on its own plan is told nothing.
"""

from __future__ import annotations

from collections.abc import Sequence

from harness.model import Cell, GridMap
from harness.search import distance_table, pibt

from .detect import Occupancy, rest_time
from .guided import stepped_around
from .repair import Item

#: The ledger kind of what a path from the joint step states about other agents.
JOINT_STEP_KIND = "joint-step"
#: PIBT steps allowed, per timestep of the longest plan or shortest route:
#: room for the detours of a crowd (on the warehouse at 512 agents, scenarios
#: 1-5, everyone was home after 315 to 402 steps), and an end to a PIBT that
#: has livelocked.
STEPS_PER_TIMESTEP = 4


def move_together(
    grid: GridMap,
    occupancy: Occupancy,
    ends: Sequence[tuple[Cell, Cell]],
    deferred: set[int],
    deadline: float,
    seed: int,
) -> dict[int, tuple[list[Cell], list[Item]]] | None:
    """New paths for the agents whose paths change, each with the other
    agents' states it is told (``stepped_around``); None if PIBT does not
    bring every agent home. Settled agents start on their plans, deferred ones
    from their starts."""
    starts, goals = [s for s, _ in ends], [g for _, g in ends]
    plans = [None if a in deferred else occupancy.paths[a] for a in range(len(ends))]
    width = grid.width
    longest = max(occupancy.horizon(), *(distance_table(grid, g)[s[0] * width + s[1]] for s, g in ends))
    paths = pibt(grid, starts, goals, plans=plans, max_steps=STEPS_PER_TIMESTEP * longest, deadline=deadline, seed=seed)
    if paths is None:
        return None
    final = Occupancy(paths)
    return {
        agent: (path, stepped_around(grid, final, agent, path))
        for agent, path in enumerate(paths)
        if agent in deferred or _resting(path) != _resting(occupancy.paths[agent])
    }


def _resting(path: Sequence[Cell]) -> list[Cell]:
    """``path`` up to when it comes to rest."""
    return list(path[: rest_time(path) + 1])
