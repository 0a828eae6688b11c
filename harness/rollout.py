"""The decentralized lockstep rollout engine every learned-style method runs on.

Each step every agent picks an action from what it observes (a ``Policy``),
and all agents move at once under the learned methods' step rule (``step``):
a move into an obstacle or off the map is a wait; when two agents would end
in one cell (a vertex collision) or swap cells, every agent involved is sent
back to where it stood, and that is repeated until no collision is left (an
agent sent back can send back one that moved into its cell). An agent on its
goal stays there (``frozen``), so the episode succeeds when every agent is on
its goal at the same step. The positions of every step are the agents' paths:
a normal solution, which the core validator, store and exports take as any
other.

While it runs, the engine records in the ledger what each agent senses: per
step, every other agent inside its ``(2r+1) x (2r+1)`` view (kind ``fov``,
``Policy.radius``). Policies record their own messages (``message``) and any
global information they read (``global``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, ClassVar

import numpy as np

from .interfaces import Parameter, Policy, RolloutState, SolveContext, Solver, SolverOutput, Statistic
from .ledger import InformationLedger
from .model import Instance
from .search import DeadlineExceeded


class Action(IntEnum):
    """The five actions, in pogema's order (``MOVES``)."""

    STAY = 0
    UP = 1  # row - 1
    DOWN = 2  # row + 1
    LEFT = 3  # col - 1
    RIGHT = 4  # col + 1


#: The ``(d_row, d_col)`` of each ``Action``.
DELTAS = np.array([(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)], dtype=np.int64)

#: The reproduced paper's step limits: 256 on den312d and warehouse maps, 128 on the others.
LONG_MAPS = ("den312d", "warehouse")
SHORT_LIMIT, LONG_LIMIT = 128, 256


def step_limit(map_name: str) -> int:
    """The paper's step limit for a map."""
    return LONG_LIMIT if map_name.startswith(LONG_MAPS) else SHORT_LIMIT


def step(free: np.ndarray, positions: np.ndarray, actions: np.ndarray, frozen: np.ndarray) -> np.ndarray:
    """Where every agent is after one lockstep move (see the module docstring)."""
    wanted = positions + DELTAS[np.where(frozen, Action.STAY, actions)]
    height, width = free.shape
    inside = (wanted[:, 0] >= 0) & (wanted[:, 0] < height) & (wanted[:, 1] >= 0) & (wanted[:, 1] < width)
    moving = inside.copy()
    moving[inside] = free[wanted[inside, 0], wanted[inside, 1]]
    target = np.where(moving[:, None], wanted, positions)
    while True:
        back = _collided(positions, target)
        if not back.any():
            return target
        target[back] = positions[back]


def _collided(positions: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The agents in a vertex collision (two ending in one cell) or a swap."""
    width = int(max(positions[:, 1].max(), target[:, 1].max())) + 1
    cells = target[:, 0] * width + target[:, 1]
    _, inverse, counts = np.unique(cells, return_inverse=True, return_counts=True)
    vertex = counts[inverse] > 1
    starts = positions[:, 0] * width + positions[:, 1]
    where_from = {int(cell): agent for agent, cell in enumerate(starts)}
    swap = np.zeros(len(positions), dtype=bool)
    for agent in np.flatnonzero(cells != starts):
        other = where_from.get(int(cells[agent]))
        if other is not None and other != agent and cells[other] == starts[agent]:
            swap[agent] = swap[other] = True
    return vertex | swap


@dataclass
class Rollout:
    """The positions of every step (``paths[i][t]``), whether the episode succeeded, and its length."""

    paths: list[list[tuple[int, int]]]
    success: bool
    steps: int


def sense(ledger: InformationLedger, positions: np.ndarray, radius: int, t: int) -> int:
    """Record, for each agent, every other agent inside its view at ``t`` (kind
    ``fov``); the IU recorded."""
    offsets = np.abs(positions[:, None, :] - positions[None, :, :]).max(axis=2)
    sees = offsets <= radius
    np.fill_diagonal(sees, False)
    for agent in np.flatnonzero(sees.any(axis=1)):
        others = np.flatnonzero(sees[agent])
        items = np.column_stack([others, positions[others], np.full(len(others), t)])
        ledger.disclose(int(agent), "fov", items, at=t)
    return int(sees.sum())


def rollout(instance: Instance, policy: Policy, max_steps: int, context: SolveContext) -> Rollout:
    """Run ``policy`` on ``instance`` for at most ``max_steps`` lockstep moves."""
    free = instance.grid.free
    positions = np.array(instance.starts, dtype=np.int64).reshape(-1, 2)
    goals = np.array(instance.goals, dtype=np.int64).reshape(-1, 2)
    previous = np.full(len(positions), int(Action.STAY), dtype=np.int64)
    history = [positions]
    policy.reset(instance, context.seed)
    for t in range(max_steps):
        arrived = (positions == goals).all(axis=1)
        if arrived.all():
            break
        if context.expired():
            raise DeadlineExceeded
        sense(context.ledger, positions, policy.radius, t)
        state = RolloutState(instance.grid, positions, goals, t, arrived, previous)
        actions = _checked(policy.act(state, context.ledger), len(positions))
        positions = step(free, positions, actions, arrived)
        previous = actions
        history.append(positions)
    success = bool((positions == goals).all())
    paths = [[(int(r), int(c)) for r, c in np.stack(history)[:, agent]] for agent in range(len(goals))]
    return Rollout(paths, success, len(history) - 1)


def _checked(actions: Any, agents: int) -> np.ndarray:
    """A policy's actions as ``(n,)`` int codes; a wrong shape or code is its bug."""
    array = np.asarray(actions)
    if array.shape != (agents,) or not np.issubdtype(array.dtype, np.integer):
        raise ValueError(f"a policy must return ({agents},) integer actions, got {array.dtype} {array.shape}")
    if array.size and (array.min() < 0 or array.max() > Action.RIGHT):
        raise ValueError(f"actions are 0 to {int(Action.RIGHT)} (harness.rollout.Action)")
    return array.astype(np.int64)


#: The parameters every rollout solver has, before its policy's.
ROLLOUT_PARAMETERS = {
    "max_steps": Parameter(
        0, "lockstep moves before giving up (0: the paper's limit, 256 on den312d and warehouse)", minimum=0
    ),
}


class RolloutSolver(Solver):
    """A learned-style method as a solver: its ``policy`` run by the rollout
    engine. Parameters: ``max_steps`` (0: the paper's limit for the map) and the
    policy's own, which are handed to it."""

    policy: ClassVar[type[Policy]]
    statistics = (
        Statistic("steps", "lockstep moves the rollout made"),
        Statistic("fov_sensed", "other agents inside the agents' views, summed over agents and steps"),
    )

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        policy = cls.__dict__.get("policy")
        if policy is not None:
            cls.parameters = {**ROLLOUT_PARAMETERS, **policy.parameters}
            cls.requires = tuple(dict.fromkeys((*cls.requires, *policy.requires)))

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        own = {key: value for key, value in self.params.items() if key in self.policy.parameters}
        self.policy(**own)  # the policy's own checks, before any run

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        own = {key: value for key, value in self.params.items() if key in self.policy.parameters}
        policy = self.policy(**own)
        limit = self.params["max_steps"] or step_limit(instance.provenance.map)
        started = time.perf_counter()
        try:
            result = rollout(instance, policy, limit, context)
        except DeadlineExceeded:
            return SolverOutput("timeout", message=f"deadline passed after {time.perf_counter() - started:.1f} s")
        context.stats["steps"] = result.steps
        context.stats["fov_sensed"] = sum(d.information_units for d in context.ledger if d.kind == "fov")
        if result.success:
            return SolverOutput.solved(result.paths)
        return SolverOutput("unsolved", message=f"not every agent on its goal after {limit} steps")
