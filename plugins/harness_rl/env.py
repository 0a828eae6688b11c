"""The training environment of the paper's learned single-agent planner
(IC-MAPF appendix, "Training Methods"), in numpy only: one agent on an 11x11
maze reaches its goal among static obstacles and dynamic ones.

Observation (``observe``), alike on the training mazes and on any harness
``GridMap``, so that a policy trained here plans on MovingAI maps:

- ``grid``: ``(CHANNELS, H, W)`` float32, channels in this order:

  0. ``OBSTACLES``: 1 on a static obstacle;
  1. ``AGENT``: 1 on the agent's cell;
  2. ``GOAL``: 1 on the goal cell;
  3. ``DYNAMIC``: 1 on each dynamic obstacle's current cell in training, on
     each alert cell in IC-MAPF (the appendix's dynamic mask, the main text's
     AlertMask);
  4. ``X``: the column scaled to [0, 1] (``col / (W - 1)``, 0 when ``W == 1``);
  5. ``Y``: the row scaled the same way (``row / (H - 1)``).

- ``features``: ``(FEATURES,)`` float32, the unit vector to the goal as
  ``(dx, dy) = (d_col, d_row) / distance``, then the Euclidean distance in
  cells; all zero on the goal. Neither is normalised to zero mean and unit
  variance here: the DDQN procedure normalises observations with statistics
  its trainer keeps.

Actions are ``harness.rollout.Action`` with its ``DELTAS`` (STAY, UP, DOWN,
LEFT, RIGHT). The paper's ``{0, 1, 2, 3, 4}`` is the four moves and a wait
without saying which index is which, so the rollout engine's order is used: a
trained policy drives that engine as it is.

Mazes (``generate_maze``): ``round(density * size**2)`` cells, drawn uniformly
without replacement, are static obstacles (the paper's density); the start,
the goal and the dynamic obstacles' first cells are distinct cells drawn
uniformly from the largest 4-connected free region, so the goal is always
reachable and every dynamic obstacle can meet the agent.

Dynamic obstacles follow hidden trajectories fixed when the maze is made: each
walks a shortest path (ties drawn at random) to a hidden goal drawn from its
region, then to another, for the whole episode. The agent sees only their
current cells (``DYNAMIC``); they never yield, so one may walk into a waiting
agent. They may share cells with one another: they are obstacles to the agent
only.

Validity (``valid_actions``): a move off the map, into a static obstacle, or
into a dynamic obstacle's current or next cell (no swap, no vertex collision)
is invalid; WAIT is always valid, so a mask is never empty.

Rewards (``Rewards``, the paper's terms, summed per step): -0.02 every step;
-0.1 for WAIT; -3 for a collision, which is an invalid move (the agent stays
where it is) or a dynamic obstacle entering the agent's cell or swapping
with it; -0.05 when a dynamic obstacle is near, that is one move away
(Manhattan distance 1) after the step, counted once however many there are;
+20 on reaching the goal, which ends the episode; -2 at the step limit
(``STEP_LIMIT``, the paper's 50) without reaching it, which ends it too.

Curriculum (``curriculum``): over the first half of the episodes the density
rises linearly from 0 to 30 % and the number of dynamic obstacles from 0 to 4
(``floor(4 * progress)``, so each count 0..3 lasts an eighth of the episodes);
the second half is all at 30 % and 4.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from harness.model import MOVES, Cell, GridMap
from harness.rollout import DELTAS, Action
from harness.search import distance_map

SIZE = 11
STEP_LIMIT = 50
MAX_DENSITY = 0.30
MAX_DYNAMIC = 4

CHANNELS = 6
OBSTACLES, AGENT, GOAL, DYNAMIC, X, Y = range(CHANNELS)
FEATURES = 3
ACTIONS = len(Action)


@dataclass(frozen=True)
class Observation:
    """What the policy sees: ``grid`` ``(CHANNELS, H, W)`` and ``features`` ``(FEATURES,)``, float32."""

    grid: np.ndarray
    features: np.ndarray


def _check_on_map(grid: GridMap, cell: Cell, what: str) -> Cell:
    if not grid.in_bounds(cell):
        raise ValueError(f"{what} {tuple(cell)} is off the {grid.height}x{grid.width} map {grid.name!r}")
    return int(cell[0]), int(cell[1])


def goal_features(agent: Cell, goal: Cell) -> np.ndarray:
    """The unit vector ``(dx, dy)`` from ``agent`` to ``goal`` and their Euclidean distance."""
    d_row, d_col = goal[0] - agent[0], goal[1] - agent[1]
    distance = math.hypot(d_row, d_col)
    if distance == 0:
        return np.zeros(FEATURES, dtype=np.float32)
    return np.array([d_col / distance, d_row / distance, distance], dtype=np.float32)


def observe(grid: GridMap, agent: Cell, goal: Cell, alerts: Iterable[Cell] = ()) -> Observation:
    """The observation of an agent at ``agent`` going to ``goal`` on any map,
    ``alerts`` (dynamic obstacles' or alerted cells) in the ``DYNAMIC`` channel."""
    agent = _check_on_map(grid, agent, "agent")
    goal = _check_on_map(grid, goal, "goal")
    planes = np.zeros((CHANNELS, grid.height, grid.width), dtype=np.float32)
    planes[OBSTACLES] = ~grid.free
    planes[AGENT][agent] = 1.0
    planes[GOAL][goal] = 1.0
    for cell in alerts:
        planes[DYNAMIC][_check_on_map(grid, cell, "alert cell")] = 1.0
    planes[X] = np.linspace(0.0, 1.0, grid.width, dtype=np.float32)[None, :]
    planes[Y] = np.linspace(0.0, 1.0, grid.height, dtype=np.float32)[:, None]
    return Observation(planes, goal_features(agent, goal))


def target_cell(agent: Cell, action: int) -> Cell:
    """The cell ``action`` moves an agent at ``agent`` to (on the map or not)."""
    d_row, d_col = DELTAS[action]
    return int(agent[0] + d_row), int(agent[1] + d_col)


def valid_actions(grid: GridMap, agent: Cell, blocked: Collection[Cell] = ()) -> np.ndarray:
    """``(ACTIONS,)`` bool in ``Action`` order: moves that stay on the map, off
    static obstacles and out of ``blocked`` (for dynamic obstacles, their
    current and next cells); WAIT always."""
    mask = np.ones(ACTIONS, dtype=bool)
    for action in Action:
        if action != Action.STAY:
            target = target_cell(agent, action)
            mask[action] = grid.is_free(target) and target not in blocked
    return mask


@dataclass(frozen=True)
class Rewards:
    """The reward terms (see the module docstring for when each applies); the defaults are the paper's."""

    goal: float = 20.0
    collision: float = -3.0
    timeout: float = -2.0
    step: float = -0.02
    wait: float = -0.1
    near_dynamic: float = -0.05


PAPER_REWARDS = Rewards()


@dataclass(frozen=True)
class Stage:
    """A curriculum stage: static-obstacle ``density`` (a fraction of the cells) and ``dynamic`` obstacles."""

    density: float
    dynamic: int

    def __post_init__(self) -> None:
        if not 0.0 <= self.density < 1.0:
            raise ValueError(f"static-obstacle density {self.density} is outside [0, 1)")
        if self.dynamic < 0:
            raise ValueError(f"dynamic obstacle count {self.dynamic} is negative")


def curriculum(episode: int, episodes: int) -> Stage:
    """The stage of ``episode`` (0-based) out of ``episodes``: a linear ramp
    over the first half, then the hardest stage (the PPO procedure's schedule)."""
    if episodes < 1 or not 0 <= episode < episodes:
        raise ValueError(f"episode {episode} is outside 0..{episodes - 1}")
    progress = min(2 * episode / episodes, 1.0)
    dynamic = min(MAX_DYNAMIC * 2 * episode // episodes, MAX_DYNAMIC)
    return Stage(MAX_DENSITY * progress, dynamic)


@dataclass(frozen=True)
class Maze:
    """One episode's world: the map, the agent's start and goal, and each
    dynamic obstacle's cells step by step (``trajectories[k][t]``; one whose
    trajectory has ended stays on its last cell)."""

    grid: GridMap
    start: Cell
    goal: Cell
    trajectories: tuple[tuple[Cell, ...], ...] = ()

    def __post_init__(self) -> None:
        for what, cell in (("start", self.start), ("goal", self.goal)):
            if not self.grid.is_free(cell):
                raise ValueError(f"{what} {cell} is not a free cell of {self.grid.name!r}")
        if self.start == self.goal:
            raise ValueError(f"start and goal are the same cell {self.start}")
        if any(not trajectory for trajectory in self.trajectories):
            raise ValueError("a dynamic obstacle's trajectory is empty")

    def dynamic_at(self, t: int) -> tuple[Cell, ...]:
        """Every dynamic obstacle's cell at step ``t``."""
        return tuple(trajectory[min(t, len(trajectory) - 1)] for trajectory in self.trajectories)


def _largest_region(grid: GridMap) -> np.ndarray:
    """The cells ``(n, 2)`` of the largest 4-connected free region (the first found of equal ones)."""
    seen = ~grid.free
    best = np.zeros_like(grid.free)
    for row, col in np.argwhere(grid.free):
        if not seen[row, col]:
            region = distance_map(grid, (int(row), int(col))) >= 0
            seen |= region
            if region.sum() > best.sum():
                best = region
    return np.argwhere(best)


def _shortest_path(grid: GridMap, rng: np.random.Generator, source: Cell, target: Cell) -> list[Cell]:
    """A shortest path from ``source`` to ``target`` (both in one region), ties drawn with ``rng``."""
    distance = distance_map(grid, target)
    path = [source]
    while path[-1] != target:
        row, col = path[-1]
        closer = [
            (row + d_row, col + d_col)
            for d_row, d_col in MOVES
            if grid.is_free((row + d_row, col + d_col)) and distance[row + d_row, col + d_col] == distance[row, col] - 1
        ]
        path.append(closer[rng.integers(len(closer))])
    return path


def _trajectory(
    grid: GridMap, rng: np.random.Generator, region: np.ndarray, first: Cell, length: int
) -> tuple[Cell, ...]:
    """``length`` cells from ``first``: shortest paths to successive hidden goals drawn from ``region``."""
    cells = [first]
    while len(cells) < length:
        here = cells[-1]
        others = region[(region != here).any(axis=1)]
        row, col = others[rng.integers(len(others))]
        cells.extend(_shortest_path(grid, rng, here, (int(row), int(col)))[1:])
    return tuple(cells[:length])


def generate_maze(rng: np.random.Generator, stage: Stage, size: int = SIZE, step_limit: int = STEP_LIMIT) -> Maze:
    """A random ``size`` x ``size`` maze of ``stage`` whose dynamic obstacles'
    trajectories cover ``step_limit`` steps (see the module docstring)."""
    cells = size * size
    free = np.ones(cells, dtype=bool)
    free[rng.choice(cells, size=round(stage.density * cells), replace=False)] = False
    grid = GridMap(f"maze-{size}x{size}", free.reshape(size, size))
    region = _largest_region(grid)
    if len(region) < 2 + stage.dynamic:
        raise ValueError(f"no free region of {2 + stage.dynamic} cells at density {stage.density}")
    picked = [(int(row), int(col)) for row, col in region[rng.choice(len(region), 2 + stage.dynamic, replace=False)]]
    start, goal, *firsts = picked
    trajectories = tuple(_trajectory(grid, rng, region, first, step_limit + 1) for first in firsts)
    return Maze(grid, start, goal, trajectories)


class Outcome(StrEnum):
    """Where an episode stands after a step."""

    RUNNING = "running"
    GOAL = "goal"
    TIMEOUT = "timeout"


@dataclass(frozen=True)
class Transition:
    """What one step gave: the next observation, the reward, the outcome and whether the agent collided."""

    observation: Observation
    reward: float
    outcome: Outcome
    collided: bool

    @property
    def done(self) -> bool:
        return self.outcome != Outcome.RUNNING


def _ran_into(before: Cell, after: Cell, dynamic_before: Sequence[Cell], dynamic_after: Sequence[Cell]) -> bool:
    """Whether a dynamic obstacle ends in the agent's cell or swaps cells with it."""
    return any(
        after == there or (after == here and before == there) for here, there in zip(dynamic_before, dynamic_after)
    )


class MazeEnv:
    """One episode on a ``Maze``, stepped one action at a time until ``Outcome.GOAL`` or ``Outcome.TIMEOUT``."""

    def __init__(self, maze: Maze, step_limit: int = STEP_LIMIT, rewards: Rewards = PAPER_REWARDS) -> None:
        if step_limit < 1:
            raise ValueError(f"step limit {step_limit} is below 1")
        self.maze = maze
        self.step_limit = step_limit
        self.rewards = rewards
        self.agent: Cell = maze.start
        self.t = 0
        self.outcome = Outcome.RUNNING

    def dynamic(self) -> tuple[Cell, ...]:
        """The dynamic obstacles' current cells."""
        return self.maze.dynamic_at(self.t)

    def observation(self) -> Observation:
        return observe(self.maze.grid, self.agent, self.maze.goal, self.dynamic())

    def valid_actions(self) -> np.ndarray:
        """The validity mask now (the dynamic obstacles' current and next cells blocked)."""
        blocked = set(self.dynamic()) | set(self.maze.dynamic_at(self.t + 1))
        return valid_actions(self.maze.grid, self.agent, blocked)

    def step(self, action: int) -> Transition:
        """Apply ``action`` (an invalid one is a collision and leaves the agent in place)."""
        if self.outcome != Outcome.RUNNING:
            raise ValueError(f"the episode has ended ({self.outcome})")
        action = Action(action)
        valid = bool(self.valid_actions()[action])
        before, dynamic_before = self.agent, self.dynamic()
        self.agent = target_cell(before, action) if valid else before
        self.t += 1
        dynamic_after = self.dynamic()
        collided = not valid or _ran_into(before, self.agent, dynamic_before, dynamic_after)
        reward = self._reward(action, collided, dynamic_after)
        return Transition(self.observation(), reward, self.outcome, collided)

    def _reward(self, action: Action, collided: bool, dynamic: Sequence[Cell]) -> float:
        """The step's reward; sets ``outcome`` when the episode ends."""
        rewards, (row, col) = self.rewards, self.agent
        reward = rewards.step
        if action == Action.STAY:
            reward += rewards.wait
        if collided:
            reward += rewards.collision
        if any(abs(row - r) + abs(col - c) == 1 for r, c in dynamic):
            reward += rewards.near_dynamic
        if self.agent == self.maze.goal:
            self.outcome = Outcome.GOAL
            reward += rewards.goal
        elif self.t >= self.step_limit:
            self.outcome = Outcome.TIMEOUT
            reward += rewards.timeout
        return reward
