"""EPH (Tang, Berto, Park, "Ensembling Prioritized Hybrid Policies for
Multi-agent Pathfinding", 2024): DCC's selective request/reply communication
with a gated communication block (``nets.dcc.EPHNet``), and four inference
additions, each a parameter, on as the paper runs EPH:

- ``escape``: an agent oscillating (back on the cell it left two steps ago,
  off its goal) does not step back again: it takes its best-Q action other
  than that move. It reads only its own history, so it records nothing.
- ``guidance`` (hybrid A* guidance): an agent off its goal with no unfinished
  agent within ``active_agent_radius`` follows A* on the whole map (first
  step of ``harness.search.astar``) with other agents as obstacles (all, or
  the finished ones: ``guidance_obstacles``). Reading their positions is
  global information: one ``global`` item per other agent read, per step.
  With ``active_agent_radius`` 5 the check reaches past the 9x9 view: each
  agent read there is one ``global`` item too. Whether an agent in view has
  finished is taken as part of what the agent senses.
- ``conflict_resolution``: before moving, where two agents would collide
  (same cell, or a swap) the higher Q value of the chosen action wins (agents
  on their goals always win, as they cannot move) and each loser re-picks its
  next-best action, repeated until no conflict is left or no loser can
  re-pick. Every agent in a conflict reads the others' Q values: one
  ``global`` item per other agent in it, per round.
- ``ensemble``: the solver runs that many configurations (``CONFIGURATIONS``:
  the given parameters first, then ``active_agent_radius`` 2-5 crossed with
  both ``guidance_obstacles``) and keeps the successful run with the fewest
  steps. The paper uses 22 configurations, which the reference does not list:
  the default here is 1 (one run) for speed. All runs' disclosures stay in
  the ledger (each run sensed and talked), and choosing one reads every
  agent's outcome: one ``global`` item per other agent per agent.

The order within a step: greedy actions, escape, guidance, then conflict
resolution (on the final choices).
"""

from __future__ import annotations

import time
from itertools import product
from typing import TYPE_CHECKING, Any

import numpy as np

from harness import Instance, Parameter
from harness.interfaces import RolloutState, SolveContext, SolverOutput, Statistic
from harness.ledger import InformationLedger
from harness.models import EPH, resolve_weights
from harness.rollout import DELTAS, Collisions, Rollout, rollout, step_limit
from harness.search import DeadlineExceeded, astar

from .checkpoint import NETWORK_PARAMETERS, CheckpointSolver
from .dcc import METHOD_ACTIONS, VIEW_RADIUS, DCCPolicy

if TYPE_CHECKING:
    import torch

__version__ = "0.1.0"

#: Each method action's ``(d_row, d_col)`` (up, down, left, right, stay).
METHOD_DELTAS = DELTAS[METHOD_ACTIONS]
STAY = 4

#: The ensemble's members after the first (the given parameters).
CONFIGURATIONS: tuple[dict[str, Any], ...] = tuple(
    {"active_agent_radius": radius, "guidance_obstacles": obstacles}
    for radius, obstacles in product((2, 3, 4, 5), ("all", "finished"))
)

EPH_PARAMETERS = {
    **NETWORK_PARAMETERS,
    "conflict_resolution": Parameter(True, "resolve collisions before moving: the higher Q wins (reads others' Q)"),
    "guidance": Parameter(True, "follow A* on the whole map when no unfinished agent is near (reads all positions)"),
    "active_agent_radius": Parameter(
        4, "how near (Chebyshev) an unfinished agent must be to keep the network in charge", minimum=1, maximum=5
    ),
    "guidance_obstacles": Parameter("all", "agents A* guidance avoids: all, or the finished ones", ("all", "finished")),
    "escape": Parameter(True, "an oscillating agent does not step back to the cell it just left"),
    "ensemble": Parameter(
        1,
        f"configurations run per instance, the best successful kept (paper: 22; here 1 to {1 + len(CONFIGURATIONS)})",
        minimum=1,
        maximum=1 + len(CONFIGURATIONS),
    ),
}


def targets(free: np.ndarray, positions: np.ndarray, chosen: np.ndarray, arrived: np.ndarray) -> np.ndarray:
    """Where each agent would end alone: a move off the map or into an
    obstacle, or by an agent on its goal, stays."""
    wanted = positions + METHOD_DELTAS[np.where(arrived, STAY, chosen)]
    height, width = free.shape
    inside = (wanted >= 0).all(axis=1) & (wanted[:, 0] < height) & (wanted[:, 1] < width)
    ok = inside.copy()
    ok[inside] = free[wanted[inside, 0], wanted[inside, 1]]
    return np.where(ok[:, None], wanted, positions)


def conflicts(positions: np.ndarray, target: np.ndarray) -> list[np.ndarray]:
    """Groups of agents that would collide: each cell two or more would end
    in, then each swapping pair."""
    cells = [tuple(cell) for cell in target.tolist()]
    starts = {tuple(cell): agent for agent, cell in enumerate(positions.tolist())}
    shared: dict[tuple[int, int], list[int]] = {}
    for agent, cell in enumerate(cells):
        shared.setdefault(cell, []).append(agent)
    groups = [np.array(agents) for agents in shared.values() if len(agents) > 1]
    for agent, cell in enumerate(cells):
        other = starts.get(cell)
        if other is not None and other > agent and cells[other] == tuple(positions[agent]):
            groups.append(np.array([agent, other]))
    return groups


def read_others(
    ledger: InformationLedger, readers: np.ndarray, about: np.ndarray, positions: np.ndarray, t: int
) -> int:
    """Record that each of ``readers`` read every agent of ``about`` but itself
    (kind ``global``); the number of items."""
    total = 0
    for reader in readers.tolist():
        others = about[about != reader]
        if len(others):
            ledger.disclose(
                reader, "global", np.column_stack([others, positions[others], np.full(len(others), t)]), at=t
            )
            total += len(others)
    return total


class EPHPolicy(DCCPolicy):
    """EPH's policy (see the module docstring)."""

    name = "eph"
    weights = EPH
    parameters = EPH_PARAMETERS

    def network(self) -> torch.nn.Module:
        from .nets.dcc import EPHNet

        return EPHNet()

    def reset(self, instance: Instance, seed: int) -> None:
        super().reset(instance, seed)
        self.before: list[np.ndarray] = []  # positions one and two steps ago

    def act(self, state: RolloutState, ledger: InformationLedger) -> np.ndarray:
        import torch

        with torch.no_grad():
            q = self.q_values(state, ledger).cpu().numpy()
        chosen = q.argmax(axis=1)
        if self.params["escape"]:
            chosen = self.escape(state, q, chosen)
        if self.params["guidance"]:
            chosen = self.guide(state, chosen, ledger)
        if self.params["conflict_resolution"]:
            chosen = self.resolve(state, q, chosen, ledger)
        self.before = [state.positions, *self.before[:1]]
        return METHOD_ACTIONS[chosen]

    def escape(self, state: RolloutState, q: np.ndarray, chosen: np.ndarray) -> np.ndarray:
        """Oscillating agents' best action other than stepping back."""
        if len(self.before) < 2:
            return chosen
        last, two_ago = self.before
        here = state.positions
        oscillating = (here == two_ago).all(axis=1) & (here != last).any(axis=1) & ~state.arrived
        back = ((METHOD_DELTAS[None, :, :] == (last - here)[:, None, :]).all(axis=2)) & oscillating[:, None]
        return np.where(oscillating, np.where(back, -np.inf, q).argmax(axis=1), chosen)

    def alone(self, state: RolloutState, ledger: InformationLedger) -> np.ndarray:
        """Agents off their goal with no unfinished agent within ``active_agent_radius``."""
        radius = self.params["active_agent_radius"]
        gap = np.abs(state.positions[:, None, :] - state.positions[None, :, :]).max(axis=2)
        near = (gap <= radius) & ~state.arrived[None, :]
        np.fill_diagonal(near, False)
        beyond = (gap > VIEW_RADIUS) & (gap <= radius)
        for reader in np.flatnonzero(beyond.any(axis=1)):
            read_others(ledger, np.array([reader]), np.flatnonzero(beyond[reader]), state.positions, state.t)
        return ~state.arrived & ~near.any(axis=1)

    def guide(self, state: RolloutState, chosen: np.ndarray, ledger: InformationLedger) -> np.ndarray:
        """The first A* step of each lone agent, other agents as obstacles."""
        chosen = chosen.copy()
        obstacles = np.arange(len(state.positions))
        if self.params["guidance_obstacles"] == "finished":
            obstacles = obstacles[state.arrived]
        for agent in np.flatnonzero(self.alone(state, ledger)):
            others = obstacles[obstacles != agent]
            read_others(ledger, np.array([agent]), others, state.positions, state.t)
            blocked = [(int(r), int(c)) for r, c in state.positions[others]]
            start = (int(state.positions[agent, 0]), int(state.positions[agent, 1]))
            goal = (int(state.goals[agent, 0]), int(state.goals[agent, 1]))
            path = astar(state.grid, start, goal, blocked)
            if path is not None and len(path) > 1:
                delta = np.subtract(path[1], start)
                chosen[agent] = int(np.flatnonzero((METHOD_DELTAS == delta).all(axis=1))[0])
        return chosen

    def resolve(self, state: RolloutState, q: np.ndarray, chosen: np.ndarray, ledger: InformationLedger) -> np.ndarray:
        """Q-value conflict resolution (see the module docstring)."""
        chosen, allowed = chosen.copy(), np.ones(q.shape, dtype=bool)
        free, positions, arrived = state.grid.free, state.positions, state.arrived
        for _ in range(q.size):
            groups = conflicts(positions, targets(free, positions, chosen, arrived))
            changed = False
            for group in groups:
                read_others(ledger, group, group, positions, state.t)
                priority = np.where(arrived[group], np.inf, q[group, chosen[group]])
                for loser in np.delete(group, int(priority.argmax())).tolist():
                    allowed[loser, chosen[loser]] = False
                    if allowed[loser].any() and not arrived[loser]:
                        chosen[loser] = int(np.where(allowed[loser], q[loser], -np.inf).argmax())
                        changed = True
            if not changed:
                break
        return chosen


class EPHSolver(CheckpointSolver):
    """``eph`` as a solver: the policy run by the rollout engine, once per
    ensemble member (see the module docstring)."""

    name = "eph"
    version = __version__
    policy = EPHPolicy
    statistics = (
        *CheckpointSolver.statistics,
        Statistic("ensemble_member", "which ensemble configuration gave the result (0: the given parameters)"),
    )

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        if self.params["ensemble"] == 1:
            context.stats["ensemble_member"] = 0
            return super().solve(instance, context)
        own = {key: value for key, value in self.params.items() if key in EPHPolicy.parameters}
        members = [own, *({**own, **config} for config in CONFIGURATIONS)][: self.params["ensemble"]]
        limit = self.params["max_steps"] or step_limit(instance.provenance.map)
        collisions = Collisions(self.params["collisions"])
        started, runs = time.perf_counter(), []
        try:
            for member in members:
                runs.append(rollout(instance, EPHPolicy(**member), limit, context, collisions))
        except DeadlineExceeded:
            return SolverOutput("timeout", message=f"deadline passed after {time.perf_counter() - started:.1f} s")
        return self.chosen(instance, context, runs, limit)

    def chosen(self, instance: Instance, context: SolveContext, runs: list[Rollout], limit: int) -> SolverOutput:
        """The successful run with the fewest steps (the first on a tie), the selection recorded."""
        everyone = np.arange(instance.agents)
        starts = np.array(instance.starts, dtype=np.int64).reshape(-1, 2)
        read_others(context.ledger, everyone, everyone, starts, 0)
        succeeded = [k for k, run in enumerate(runs) if run.success]
        best = min(succeeded, key=lambda k: runs[k].steps) if succeeded else 0
        context.stats["steps"] = runs[best].steps
        context.stats["fov_sensed"] = sum(d.information_units for d in context.ledger if d.kind == "fov")
        context.stats["ensemble_member"] = best if succeeded else -1
        context.stats.update(resolve_weights(EPH, self.params["weights"]).stats())
        if succeeded:
            return SolverOutput.solved(runs[best].paths)
        return SolverOutput("unsolved", message=f"no ensemble member had every agent on its goal after {limit} steps")
