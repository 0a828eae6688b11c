"""Follower-lite (Learn to Follow, Skrynnik et al., AAAI 2024): each agent
re-plans its own path every step on the static map and a small network,
seeing a 7x7 window with that path painted in, picks the move. No messages.

The observation (``harness.observations.observe_follower``, radius 3: the
published ``config.json``'s ``network_input_radius``): obstacles and cells off
the map as -1 with the agent's planned path, from its own cell while the path
stays in the window, painted +1; and every agent in the window, the agent
itself included (pogema's ``agents`` layer), as 1. The network's five outputs
are pogema's moves in ``config.json``'s order (stay, up, down, left, right),
which is ``harness.rollout.Action``'s.

The planner is the method's own, implemented with the published
configuration's switches (``use_static_cost``, ``use_dynamic_cost``, both on):
A* from the agent's cell to its goal where entering a cell costs

* ``static_cost``: ``max_avg / avg(cell)``, ``avg`` being the cell's mean BFS
  distance to every other cell it reaches and ``max_avg`` the map's largest
  (crossing the map's central cells costs more than its outskirts); 1 when off;
* plus, with ``dynamic_cost``, the congestion heat map: how many times the
  agent has seen another agent on that cell inside its 11x11 view (pogema's
  ``obs_radius`` 5), summed over the episode (its goal never changes in a
  one-shot run, so the count is never reset).

The heuristic is the static cost-to-go from a Dijkstra run back from the goal
(with ``static_cost`` off: the BFS distance of ``harness.search``). With both
switches off the path is a plain shortest path on the static map. The full
Follower plans the same way and differs in its network (an 11x11 input, a
larger encoder; its weights are not published with the lite ones). Because
the heat map reads the 11x11 view, that is the ``radius`` (5) the rollout
engine meters as what each agent senses; the network itself sees 7x7.

Adapted to one-shot MAPF: the published policy was trained for lifelong MAPF
(a new goal on arrival) under pogema's priority collisions. Here an agent on
its goal stays there (the rollout engine freezes it), and the action is the
network's best (``sample=true``: drawn from its distribution, seeded, as the
original does). Under the engine's default rule (``collisions=send-back``)
two agents heading into one free cell are both sent back, see the same views
again and repeat the move for good: ``collisions=lowest-index`` (pogema's
soft collisions, the nearest to its training) lets the lower index through.
"""

from __future__ import annotations

import heapq
from collections import deque
from collections.abc import Sequence
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from harness import Instance, Parameter
from harness.interfaces import Policy, RolloutState
from harness.ledger import InformationLedger
from harness.model import GridMap
from harness.models import FOLLOWER_LITE, ResolvedWeights, check_state_dict, load_state_dict, resolve_weights
from harness.observations import observe_follower
from harness.rollout import Action, Collisions
from harness.search import distance_table

from .checkpoint import NETWORK_PARAMETERS, CheckpointSolver, pick_device

if TYPE_CHECKING:
    from .nets.follower import FollowerLiteNet

__version__ = "0.1.0"

#: The network's window radius and the heat map's view radius, from the published ``config.json``.
NETWORK_RADIUS, VIEW_RADIUS = 3, 5
UNREACHED = float("inf")


def mean_distances(grid: GridMap) -> np.ndarray:
    """Every free cell's mean BFS distance to the other cells it reaches
    (flat-indexed; 0 for blocked and isolated cells)."""
    neighbors, size = grid.neighbors, grid.height * grid.width
    means = np.zeros(size)
    dist = [-1] * size
    for source in np.flatnonzero(grid.free.ravel()).tolist():
        dist[source] = 0
        reached, total, queue = [source], 0, deque((source,))
        while queue:
            here = queue.popleft()
            ring = dist[here] + 1
            for there in neighbors[here]:
                if dist[there] < 0:
                    dist[there] = ring
                    total += ring
                    reached.append(there)
                    queue.append(there)
        for cell in reached:
            dist[cell] = -1
        means[source] = total / (len(reached) - 1) if len(reached) > 1 else 0.0
    return means


@lru_cache(maxsize=8)
def _static_costs(name: str, height: int, width: int, free: bytes) -> tuple[float, ...]:
    grid = GridMap(name, np.frombuffer(free, dtype=bool).reshape(height, width))
    means = mean_distances(grid)
    costs = np.ones_like(means)
    spread = means > 0
    costs[spread] = means.max() / means[spread]
    return tuple(costs.tolist())


def static_costs(grid: GridMap) -> np.ndarray:
    """Follower's static cost of entering each cell (flat-indexed; 1 for
    isolated and blocked cells), cached per map: an all-pairs BFS."""
    return np.array(_static_costs(grid.name, grid.height, grid.width, grid.free.tobytes()))


def cost_to_go(grid: GridMap, goal: int, costs: Sequence[float]) -> list[float]:
    """Dijkstra back from ``goal``: ``h[cell] = h[next] + costs[cell]`` along the
    cheapest way, the method's A* heuristic (inf where the goal is not reached)."""
    neighbors = grid.neighbors
    h = [UNREACHED] * len(costs)
    h[goal] = 0.0
    heap = [(0.0, goal)]
    while heap:
        here_h, here = heapq.heappop(heap)
        if here_h > h[here]:
            continue
        for there in neighbors[here]:
            candidate = here_h + costs[there]
            if candidate < h[there]:
                h[there] = candidate
                heapq.heappush(heap, (candidate, there))
    return h


def plan(grid: GridMap, start: int, goal: int, costs: Sequence[float], h: Sequence[float]) -> list[int]:
    """A* from ``start`` to ``goal`` where entering a cell costs ``costs[cell]``,
    guided by ``h``; the flat cells from ``start`` to ``goal``, empty when the
    agent is on its goal or cannot reach it. Ties on ``f`` go to the lower ``g``."""
    if start == goal or h[start] == UNREACHED:
        return []
    neighbors = grid.neighbors
    best, parent = {start: 0.0}, {start: start}
    heap = [(h[start], 0.0, start)]
    while heap:
        _, g, here = heapq.heappop(heap)
        if here == goal:
            break
        if g > best[here]:
            continue
        for there in neighbors[here]:
            candidate = g + costs[there]
            if candidate < best.get(there, UNREACHED):
                best[there], parent[there] = candidate, here
                heapq.heappush(heap, (candidate + h[there], candidate, there))
    path = [goal]
    while path[-1] != start:
        path.append(parent[path[-1]])
    return path[::-1]


class FollowerLite(Policy):
    """Follower-lite's policy: plan, observe, act (see the module docstring)."""

    name = "follower-lite"
    requires = ("torch",)
    radius = VIEW_RADIUS
    weights = FOLLOWER_LITE
    parameters = {
        **NETWORK_PARAMETERS,
        "sample": Parameter(False, "sample each action from the network's distribution instead of the best one"),
        "static_cost": Parameter(True, "plan on the static cost map (config.json's use_static_cost)"),
        "dynamic_cost": Parameter(True, "plan with the congestion heat map (config.json's use_dynamic_cost)"),
    }

    def __init__(self, **params: Any) -> None:
        """Find and load the checkpoint, so that a missing or misfit one is
        refused (one line) before any run."""
        super().__init__(**params)
        self.checkpoint: ResolvedWeights = resolve_weights(FOLLOWER_LITE, self.params["weights"])
        self._device = pick_device(self.name, self.params["device"])
        self._net: FollowerLiteNet = _network(self.checkpoint).to(self._device)

    def reset(self, instance: Instance, seed: int) -> None:
        import torch

        self._generator = torch.Generator(device=self._device).manual_seed(seed)
        grid = instance.grid
        self._costs = static_costs(grid) if self.params["static_cost"] else np.ones(grid.height * grid.width)
        self._goals = [grid.index(goal) for goal in instance.goals]
        costs = self._costs.tolist()
        self._h = {goal: self._heuristic(grid, goal, costs) for goal in set(self._goals)}
        self.heat = np.zeros((instance.agents, grid.height * grid.width))

    def _heuristic(self, grid: GridMap, goal: int, costs: list[float]) -> list[float]:
        if self.params["static_cost"]:
            return cost_to_go(grid, goal, costs)
        return [UNREACHED if d < 0 else float(d) for d in distance_table(grid, grid.cell(goal))]

    def act(self, state: RolloutState, ledger: InformationLedger) -> np.ndarray:
        moving = ~state.arrived
        if self.params["dynamic_cost"]:
            self._sense(state.positions, moving, state.grid.width)
        actions = np.full(len(state.positions), int(Action.STAY), dtype=np.int64)
        if moving.any():
            obs = observe_follower(state, self._plan(state, moving), radius=NETWORK_RADIUS)
            actions[moving] = self._choose(obs[moving])
        return actions

    def _sense(self, positions: np.ndarray, moving: np.ndarray, width: int) -> None:
        """Add to each moving agent's heat map the cells of the others inside its 11x11 view."""
        offsets = np.abs(positions[:, None, :] - positions[None, :, :]).max(axis=2)
        sees = (offsets <= VIEW_RADIUS) & moving[:, None]
        np.fill_diagonal(sees, False)
        agent, other = np.nonzero(sees)
        np.add.at(self.heat, (agent, positions[other, 0] * width + positions[other, 1]), 1.0)

    def _plan(self, state: RolloutState, moving: np.ndarray) -> list[np.ndarray]:
        """Each moving agent's planned path as ``(m, 2)`` cells from its own
        (empty when it cannot reach its goal); an agent on its goal, whose view
        is not used, gets its own cell."""
        grid = state.grid
        paths = [cell[None] for cell in state.positions]
        static = None if self.params["dynamic_cost"] else self._costs.tolist()
        for agent in np.flatnonzero(moving):
            costs = static or (self._costs + self.heat[agent]).tolist()
            goal = self._goals[agent]
            cells = plan(grid, grid.index(state.positions[agent]), goal, costs, self._h[goal])
            paths[agent] = np.column_stack(np.divmod(np.array(cells, dtype=np.int64), grid.width))
        return paths

    def _choose(self, obs: np.ndarray) -> np.ndarray:
        import torch

        with torch.no_grad():
            logits, _ = self._net(torch.from_numpy(obs).to(self._device))
            if self.params["sample"]:
                chosen = torch.multinomial(torch.softmax(logits, dim=1), 1, generator=self._generator).squeeze(1)
            else:
                chosen = logits.argmax(dim=1)
        return chosen.cpu().numpy().astype(np.int64)


def _network(checkpoint: ResolvedWeights) -> FollowerLiteNet:
    """The network with the checkpoint's parameters, loaded strictly, in eval mode."""
    from .nets.follower import FollowerLiteNet

    net = FollowerLiteNet()
    check_state_dict(net, load_state_dict(FOLLOWER_LITE, checkpoint.path), str(checkpoint.path))
    return net.eval()


class FollowerLiteSolver(CheckpointSolver):
    """``follower-lite`` as a solver: the policy run by the rollout engine; the
    checkpoint's SHA-256 and origin go into every result's statistics."""

    name = "follower-lite"
    version = __version__
    policy = FollowerLite
    #: pogema's soft collisions, the closest to the environment it was trained in
    #: (under send-back, two agents heading for one cell repeat it forever).
    collision_rule = Collisions.LOWEST_INDEX
