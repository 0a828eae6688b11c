"""The decentralized lockstep rollout engine every learned-style method runs on.

Each step every agent picks an action from what it observes (a ``Policy``),
and all agents move at once under the learned methods' step rule (``step``):

- a move into an obstacle or off the map is a wait;
- an agent on its goal stays there (``frozen``): whatever it picks, it waits;
- two agents trading cells (a swap) are both sent back;
- when agents would end in one cell (a vertex collision), every one of them is
  sent back (``Collisions.SEND_BACK``, the default), and that is repeated until
  no collision is left: an agent sent back collides with one moving into the
  cell it stays in, which is sent back too, and so on along a chain;
- moving into a cell its occupant leaves in the same step is allowed, and so is
  a rotation (four agents around a 2x2 block, each into the next one's cell):
  no two agents end in one cell and none trade cells, so the validator
  (``harness.validate``) accepts the step, as it accepts any move but a vertex
  or swap conflict.

Under the default the result does not depend on the agents' order: who is
sent back follows from the cells alone. pogema's closest rule
(``collision_system="soft"``, with ``on_target="nothing"`` and agents on their
goal made to wait) differs in one respect: in a vertex collision between
moving agents, the one with the lowest index moves and only the others are
sent back (an agent that stays, or is sent back, in its cell still wins over
every agent moving into it, and the chains follow as above).
``Collisions.LOWEST_INDEX`` is that rule, so a rollout can be replayed exactly
as pogema steps it; ``tests/test_rollout.py`` checks both against pogema step
by step. pogema's other systems are further off: ``block_both`` forbids moving
into any cell occupied when the step begins (a vacated one included), and
``priority`` moves the agents one at a time in index order, each into a cell
only if it is empty at its turn.

The episode succeeds when every agent is on its goal at the same step. The
positions of every step are the agents' paths: a normal solution, which the
core validator, store and exports take as any other.

While it runs, the engine records in the ledger what each agent senses: per
step, every other agent inside its ``(2r+1) x (2r+1)`` view (kind ``fov``,
``view_radius``). Policies record their own messages (``message``) and any
global information they read (``global``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from enum import IntEnum, StrEnum
from typing import Any, ClassVar

import numpy as np

from .interfaces import Parameter, Policy, RolloutState, SolveContext, Solver, SolverOutput, Statistic
from .ledger import InformationLedger
from .model import Instance
from .observations import neighbours_in_view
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


class Collisions(StrEnum):
    """Who is sent back in a vertex collision (see the module docstring)."""

    SEND_BACK = "send-back"  # every agent in it: the learned methods' rule
    LOWEST_INDEX = "lowest-index"  # all but the lowest-index mover: pogema's collision_system="soft"


#: The reproduced paper's step limits: 256 on den312d and warehouse maps, 128 on the others.
LONG_MAPS = ("den312d", "warehouse")
SHORT_LIMIT, LONG_LIMIT = 128, 256


def step_limit(map_name: str) -> int:
    """The paper's step limit for a map."""
    return LONG_LIMIT if map_name.startswith(LONG_MAPS) else SHORT_LIMIT


def step(
    free: np.ndarray,
    positions: np.ndarray,
    actions: np.ndarray,
    frozen: np.ndarray,
    collisions: Collisions = Collisions.SEND_BACK,
) -> np.ndarray:
    """Where every agent is after one lockstep move (see the module docstring).

    ``free``: the map (``(H, W)`` bool); ``positions``: ``(n, 2)`` cells, no
    two alike; ``actions``: ``(n,)`` ``Action`` codes; ``frozen``: ``(n,)``
    bool, the agents that wait whatever they picked. A new array.
    """
    wanted = positions + DELTAS[np.where(frozen, Action.STAY, actions)]
    height, width = free.shape
    inside = (wanted[:, 0] >= 0) & (wanted[:, 0] < height) & (wanted[:, 1] >= 0) & (wanted[:, 1] < width)
    moving = inside.copy()
    moving[inside] = free[wanted[inside, 0], wanted[inside, 1]]
    target = np.where(moving[:, None], wanted, positions)
    # Agents sent back stay, and staying agents trade with no one: swaps are found once.
    swapped = _swapped(positions, target, width)
    target[swapped] = positions[swapped]
    while True:
        back = _sent_back(positions, target, width, collisions)
        if not back.any():
            return target
        target[back] = positions[back]


def _swapped(positions: np.ndarray, target: np.ndarray, width: int) -> np.ndarray:
    """The agents trading cells with another."""
    starts = positions[:, 0] * width + positions[:, 1]
    cells = target[:, 0] * width + target[:, 1]
    order = np.argsort(starts)
    found = np.searchsorted(starts[order], cells).clip(max=len(starts) - 1)
    other = order[found]
    occupied = starts[other] == cells
    return occupied & (other != np.arange(len(starts))) & (cells[other] == starts)


def _sent_back(positions: np.ndarray, target: np.ndarray, width: int, collisions: Collisions) -> np.ndarray:
    """The agents a vertex collision sends back this round: every agent in one
    (``SEND_BACK``), or all but its winner (``LOWEST_INDEX``: an agent staying
    in the cell, else the lowest-index one moving in)."""
    cells = target[:, 0] * width + target[:, 1]
    _, inverse, counts = np.unique(cells, return_inverse=True, return_counts=True)
    collided = counts[inverse] > 1
    if collisions is Collisions.SEND_BACK:
        return collided
    staying = (target == positions).all(axis=1)
    order = np.lexsort((np.arange(len(cells)), ~staying, cells))
    first = np.ones(len(cells), dtype=bool)
    first[1:] = cells[order][1:] != cells[order][:-1]
    winner = np.zeros(len(cells), dtype=bool)
    winner[order[first]] = True
    return collided & ~winner


@dataclass
class Rollout:
    """The positions of every step (``paths[i][t]``), whether the episode succeeded, and its length."""

    paths: list[list[tuple[int, int]]]
    success: bool
    steps: int


def view_radius(policy: Policy) -> int:
    """The radius of the view the engine records for ``policy``: its ``radius``
    parameter when it declares one (a view the user picks), else its class's."""
    return int(policy.params.get("radius", policy.radius))


def sense(ledger: InformationLedger, positions: np.ndarray, radius: int, t: int) -> int:
    """Record, for each agent, every other agent inside its view at ``t`` (kind
    ``fov``); the IU recorded."""
    sees = neighbours_in_view(positions, radius)
    for agent in np.flatnonzero(sees.any(axis=1)):
        others = np.flatnonzero(sees[agent])
        items = np.column_stack([others, positions[others], np.full(len(others), t)])
        ledger.disclose(int(agent), "fov", items, at=t)
    return int(sees.sum())


def rollout(
    instance: Instance,
    policy: Policy,
    max_steps: int,
    context: SolveContext,
    collisions: Collisions = Collisions.SEND_BACK,
) -> Rollout:
    """Run ``policy`` on ``instance`` for at most ``max_steps`` lockstep moves.

    The arrays a policy is handed are read-only: the engine keeps them as the
    record of the episode.
    """
    free = instance.grid.free
    positions = _frozen_array(np.array(instance.starts, dtype=np.int64).reshape(-1, 2))
    goals = _frozen_array(np.array(instance.goals, dtype=np.int64).reshape(-1, 2))
    previous = _frozen_array(np.full(len(positions), int(Action.STAY), dtype=np.int64))
    history = [positions]
    radius = view_radius(policy)
    policy.reset(instance, context.seed)
    for t in range(max_steps):
        arrived = _frozen_array((positions == goals).all(axis=1))
        if arrived.all():
            break
        if context.expired():
            raise DeadlineExceeded
        sense(context.ledger, positions, radius, t)
        state = RolloutState(instance.grid, positions, goals, t, arrived, previous)
        actions = _checked(policy.act(state, context.ledger), len(positions))
        positions = _frozen_array(step(free, positions, actions, arrived, collisions))
        previous = _frozen_array(actions)
        history.append(positions)
    success = bool((positions == goals).all())
    paths = [[(int(r), int(c)) for r, c in np.stack(history)[:, agent]] for agent in range(len(goals))]
    return Rollout(paths, success, len(history) - 1)


def _frozen_array(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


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
    "collisions": Parameter(
        Collisions.SEND_BACK.value,
        "who a vertex collision sends back: 'send-back' (everyone in it) or 'lowest-index' "
        "(all but the lowest-index mover, as pogema's soft collisions)",
        choices=tuple(c.value for c in Collisions),
    ),
}


class RolloutSolver(Solver):
    """A learned-style method as a solver: its ``policy`` run by the rollout
    engine. Parameters: ``max_steps`` (0: the paper's limit for the map),
    ``collisions`` (``Collisions``) and the policy's own, which are handed to it."""

    policy: ClassVar[type[Policy]]
    #: The default of the ``collisions`` parameter: the rule the method's own
    #: environment uses (Follower was trained in pogema: ``LOWEST_INDEX``).
    collision_rule: ClassVar[Collisions] = Collisions.SEND_BACK
    meters: ClassVar[tuple[str, ...]] = ("fov", "messages", "global")
    statistics: ClassVar[tuple[Statistic, ...]] = (
        Statistic("steps", "lockstep moves the rollout made"),
        Statistic("fov_sensed", "other agents inside the agents' views, summed over agents and steps"),
    )

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        policy = cls.__dict__.get("policy")
        if policy is not None:
            rule = replace(ROLLOUT_PARAMETERS["collisions"], default=cls.collision_rule.value)
            cls.parameters = {**ROLLOUT_PARAMETERS, "collisions": rule, **policy.parameters}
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
            result = rollout(instance, policy, limit, context, Collisions(self.params["collisions"]))
        except DeadlineExceeded:
            return SolverOutput("timeout", message=f"deadline passed after {time.perf_counter() - started:.1f} s")
        context.stats["steps"] = result.steps
        context.stats["fov_sensed"] = sum(d.information_units for d in context.ledger if d.kind == "fov")
        if result.success:
            return SolverOutput.solved(result.paths)
        return SolverOutput("unsolved", message=f"not every agent on its goal after {limit} steps")
