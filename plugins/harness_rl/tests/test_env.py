"""The training environment: the curriculum's schedule, the observation and
the validity mask on hand-made maps, every reward term in hand-made
situations, generated mazes (obstacle count, start connected to goal by a
breadth-first search here, dynamic obstacles moving cell by cell on free
cells), and determinism under a seed."""

from __future__ import annotations

import re
from collections import deque

import numpy as np
import pytest

from harness.model import Cell, GridMap
from harness.rollout import Action
from harness_rl.env import (
    ACTIONS,
    AGENT,
    CHANNELS,
    DYNAMIC,
    GOAL,
    OBSTACLES,
    STEP_LIMIT,
    Maze,
    MazeEnv,
    Outcome,
    Stage,
    X,
    Y,
    curriculum,
    generate_maze,
    observe,
    valid_actions,
)

UP, DOWN, LEFT, RIGHT, WAIT = Action.UP, Action.DOWN, Action.LEFT, Action.RIGHT, Action.STAY


def grid_of(*rows: str) -> GridMap:
    """A map from text: ``.`` free, ``@`` obstacle."""
    return GridMap("hand-made", np.array([[ch == "." for ch in row] for row in rows]))


def env_of(
    rows: tuple[str, ...], start: Cell, goal: Cell, *trajectories: tuple[Cell, ...], step_limit: int = STEP_LIMIT
) -> MazeEnv:
    return MazeEnv(Maze(grid_of(*rows), start, goal, tuple(trajectories)), step_limit=step_limit)


# Curriculum ------------------------------------------------------------------------------------------------


def test_curriculum_endpoints_and_midpoint() -> None:
    def stage(episode: int) -> tuple[float, int]:
        reached = curriculum(episode, 30_000)
        return reached.density, reached.dynamic

    assert stage(0) == (0.0, 0)
    assert stage(7_500) == (pytest.approx(0.15), 2)  # half way up the ramp
    assert stage(15_000) == (pytest.approx(0.30), 4)  # the ramp ends at half the episodes
    assert stage(29_999) == (pytest.approx(0.30), 4)


def test_curriculum_dynamic_counts_step_up_every_eighth() -> None:
    counts = [curriculum(episode, 800).dynamic for episode in range(800)]
    assert [counts.count(n) for n in range(5)] == [100, 100, 100, 100, 400]
    densities = [curriculum(episode, 800).density for episode in range(400)]
    assert np.allclose(np.diff(densities), 0.30 / 400)  # linear


@pytest.mark.parametrize(("episode", "episodes"), [(-1, 10), (10, 10), (0, 0)])
def test_curriculum_refuses_episodes_outside_the_run(episode: int, episodes: int) -> None:
    with pytest.raises(ValueError, match="outside"):
        curriculum(episode, episodes)


@pytest.mark.parametrize(("density", "dynamic"), [(1.0, 0), (-0.1, 0), (0.1, -1)])
def test_stage_refuses_impossible_values(density: float, dynamic: int) -> None:
    with pytest.raises(ValueError):
        Stage(density, dynamic)


# Observation and validity ------------------------------------------------------------------------------------


def test_observation_channels_on_a_hand_made_map() -> None:
    grid = grid_of(
        "..@..",
        ".....",
        "@...@",
    )
    observation = observe(grid, (1, 0), (0, 4), [(1, 3), (2, 2)])
    planes = observation.grid
    assert planes.shape == (CHANNELS, 3, 5)
    assert planes.dtype == np.float32
    assert planes[OBSTACLES].tolist() == [[0, 0, 1, 0, 0], [0, 0, 0, 0, 0], [1, 0, 0, 0, 1]]
    assert planes[AGENT].tolist() == [[0, 0, 0, 0, 0], [1, 0, 0, 0, 0], [0, 0, 0, 0, 0]]
    assert planes[GOAL].tolist() == [[0, 0, 0, 0, 1], [0, 0, 0, 0, 0], [0, 0, 0, 0, 0]]
    assert planes[DYNAMIC].tolist() == [[0, 0, 0, 0, 0], [0, 0, 0, 1, 0], [0, 0, 1, 0, 0]]
    assert planes[X].tolist() == [[0, 0.25, 0.5, 0.75, 1]] * 3
    assert planes[Y].tolist() == [[0] * 5, [0.5] * 5, [1] * 5]
    # Goal 4 columns right and 1 row up: (dx, dy) = (4, -1) / sqrt(17).
    assert observation.features == pytest.approx([4 / 17**0.5, -1 / 17**0.5, 17**0.5])
    assert observation.features.dtype == np.float32


def test_features_on_large_maps_and_on_the_goal() -> None:
    grid = GridMap("open", np.ones((64, 48), dtype=bool))
    assert observe(grid, (10, 5), (13, 9)).features == pytest.approx([0.8, 0.6, 5.0])
    assert observe(grid, (13, 9), (10, 9)).features == pytest.approx([0.0, -1.0, 3.0])
    assert observe(grid, (7, 7), (7, 7)).features.tolist() == [0.0, 0.0, 0.0]
    assert observe(grid, (0, 0), (63, 47)).grid.shape == (CHANNELS, 64, 48)


@pytest.mark.parametrize(
    ("agent", "goal", "alerts", "named"),
    [((3, 0), (0, 0), [], "agent (3, 0)"), ((0, 0), (0, 5), [], "goal (0, 5)"), ((0, 0), (1, 1), [(-1, 0)], "alert")],
)
def test_observation_refuses_cells_off_the_map(agent: Cell, goal: Cell, alerts: list[Cell], named: str) -> None:
    with pytest.raises(ValueError, match=re.escape(named) + ".* off the 3x5 map"):
        observe(grid_of(".....", ".....", "....."), agent, goal, alerts)


def test_validity_mask_on_a_hand_made_map() -> None:
    grid = grid_of(
        ".@.",
        "...",
        "..@",
    )
    assert ACTIONS == 5
    # (0, 0): up and left leave the map, right is an obstacle.
    assert valid_actions(grid, (0, 0)).tolist() == [True, False, True, False, False]
    # (1, 1): the obstacle above; below is free; blocked cells on the left.
    assert valid_actions(grid, (1, 1)).tolist() == [True, False, True, True, True]
    assert valid_actions(grid, (1, 1), {(1, 0), (2, 1)}).tolist() == [True, False, False, False, True]
    # (2, 1): right is an obstacle, down leaves the map; waiting stays valid even on a blocked cell.
    assert valid_actions(grid, (2, 1), {(2, 1)}).tolist() == [True, True, False, True, False]


def test_env_mask_blocks_dynamic_obstacles_current_and_next_cells() -> None:
    # The obstacle stands right of the agent now and moves below it next.
    env = env_of(("...", "...", "..."), (1, 1), (0, 0), ((1, 2), (2, 1), (2, 0)))
    assert env.valid_actions().tolist() == [True, True, False, True, False]
    env.step(UP)
    # Now it is at (2, 1) and moves to (2, 0): the agent at (0, 1) is free to go anywhere on the map.
    assert env.valid_actions().tolist() == [True, False, True, True, True]


# Rewards -----------------------------------------------------------------------------------------------------


def test_reaching_the_goal() -> None:
    env = env_of(("...",), (0, 0), (0, 2))
    first = env.step(RIGHT)
    assert (first.reward, first.outcome, first.collided) == (pytest.approx(-0.02), Outcome.RUNNING, False)
    last = env.step(RIGHT)
    assert last.reward == pytest.approx(20 - 0.02)
    assert last.outcome == Outcome.GOAL and last.done
    assert last.observation.grid[AGENT][0, 2] == 1
    with pytest.raises(ValueError, match="ended"):
        env.step(WAIT)


@pytest.mark.parametrize("action", [UP, RIGHT], ids=["off the map", "into an obstacle"])
def test_bumping_is_a_collision_and_leaves_the_agent_in_place(action: Action) -> None:
    env = env_of((".@", ".."), (0, 0), (1, 1))
    result = env.step(action)
    assert result.reward == pytest.approx(-3 - 0.02)
    assert result.collided
    assert env.agent == (0, 0)
    assert result.observation.grid[AGENT][0, 0] == 1


def test_waiting() -> None:
    result = env_of(("...",), (0, 0), (0, 2)).step(WAIT)
    assert result.reward == pytest.approx(-0.1 - 0.02)
    assert not result.collided


def test_timeout() -> None:
    env = env_of(("....",), (0, 0), (0, 3), step_limit=2)
    assert env.step(RIGHT).outcome == Outcome.RUNNING
    result = env.step(LEFT)
    assert result.reward == pytest.approx(-2 - 0.02)
    assert result.outcome == Outcome.TIMEOUT


def test_reaching_the_goal_on_the_last_step_is_no_timeout() -> None:
    result = env_of(("..",), (0, 0), (0, 1), step_limit=1).step(RIGHT)
    assert (result.reward, result.outcome) == (pytest.approx(19.98), Outcome.GOAL)


def test_near_a_dynamic_obstacle() -> None:
    # A parked obstacle at (0, 4): at (0, 2) the agent is two moves from it, at (0, 3) one.
    env = env_of((".....",), (0, 1), (0, 0), ((0, 4),))
    assert env.step(RIGHT).reward == pytest.approx(-0.02)
    near = env.step(RIGHT)
    assert near.reward == pytest.approx(-0.02 - 0.05)
    assert not near.collided
    assert near.observation.grid[DYNAMIC][0, 4] == 1


def test_near_is_counted_once_and_diagonal_is_not_near() -> None:
    env = env_of(("...", "...", "..."), (1, 1), (2, 2), ((0, 1),), ((1, 0),), ((0, 0),))
    assert env.step(WAIT).reward == pytest.approx(-0.02 - 0.1 - 0.05)
    env = env_of(("...", "...", "..."), (1, 1), (2, 2), ((0, 0),))
    assert env.step(WAIT).reward == pytest.approx(-0.02 - 0.1)


def test_dynamic_obstacle_running_into_a_waiting_agent() -> None:
    env = env_of(("...",), (0, 1), (0, 0), ((0, 2), (0, 1), (0, 2)))
    result = env.step(WAIT)
    assert result.collided
    assert result.reward == pytest.approx(-0.02 - 0.1 - 3)
    assert result.observation.grid[DYNAMIC][0, 1] == result.observation.grid[AGENT][0, 1] == 1


@pytest.mark.parametrize(
    ("trajectory", "reward"),
    [(((0, 2), (0, 2)), -0.02 - 3 - 0.05), (((0, 2), (0, 1)), -0.02 - 3)],
    ids=["into its cell", "swapping with it"],
)
def test_moving_into_a_dynamic_obstacle_is_refused_as_a_collision(trajectory: tuple[Cell, ...], reward: float) -> None:
    # The agent stays: next to the parked obstacle (near), or in the cell the obstacle enters (one collision).
    env = env_of(("....",), (0, 1), (0, 3), trajectory)
    assert not env.valid_actions()[RIGHT]
    result = env.step(RIGHT)
    assert result.collided
    assert env.agent == (0, 1)
    assert result.reward == pytest.approx(reward)


def test_following_the_mask_avoids_the_obstacle() -> None:
    env = env_of((".....", "....."), (0, 0), (0, 4), ((0, 4), (0, 3), (0, 2), (0, 1), (0, 0), (1, 0)))
    # The agent steps down, lets the obstacle pass above it, then goes to the goal.
    actions = [DOWN, RIGHT, RIGHT, RIGHT, RIGHT, UP]
    for action in actions:
        assert env.valid_actions()[action], (env.t, action)
        result = env.step(action)
        assert not result.collided
    assert result.outcome == Outcome.GOAL


# Generated mazes ---------------------------------------------------------------------------------------------


def reachable(free: np.ndarray, start: Cell) -> set[Cell]:
    """Every free cell 4-connected to ``start``."""
    seen, queue = {start}, deque([start])
    while queue:
        row, col = queue.popleft()
        for cell in ((row - 1, col), (row + 1, col), (row, col - 1), (row, col + 1)):
            inside = 0 <= cell[0] < free.shape[0] and 0 <= cell[1] < free.shape[1]
            if inside and free[cell] and cell not in seen:
                seen.add(cell)
                queue.append(cell)
    return seen


STAGES = [Stage(0.0, 0), Stage(0.1, 1), Stage(0.2, 2), Stage(0.3, 4)]


@pytest.mark.parametrize("stage", STAGES, ids=str)
def test_generated_mazes(stage: Stage) -> None:
    rng = np.random.default_rng(17)
    for _ in range(60):
        maze = generate_maze(rng, stage)
        free = maze.grid.free
        assert free.shape == (11, 11)
        assert (~free).sum() == round(stage.density * 121)
        region = reachable(free, maze.start)
        assert maze.goal in region and maze.goal != maze.start
        assert len(maze.trajectories) == stage.dynamic
        firsts = [trajectory[0] for trajectory in maze.trajectories]
        assert len(set(firsts) | {maze.start, maze.goal}) == stage.dynamic + 2
        for trajectory in maze.trajectories:
            assert len(trajectory) == STEP_LIMIT + 1
            assert trajectory[0] in region
            for here, there in zip(trajectory, trajectory[1:]):
                assert free[there]
                assert abs(here[0] - there[0]) + abs(here[1] - there[1]) == 1  # one move a step


def test_episode_on_generated_mazes_shows_and_masks_dynamic_obstacles() -> None:
    rng = np.random.default_rng(5)
    for _ in range(30):
        env = MazeEnv(generate_maze(rng, Stage(0.3, 4)))
        result = None
        while result is None or not result.done:
            now, coming = set(env.dynamic()), set(env.maze.dynamic_at(env.t + 1))
            shown = env.observation().grid[DYNAMIC]
            assert {tuple(map(int, cell)) for cell in np.argwhere(shown)} == now
            moves = [Action(a) for a in np.flatnonzero(env.valid_actions()) if a != WAIT]
            action = moves[rng.integers(len(moves))] if moves else WAIT
            result = env.step(action)
            if action != WAIT:
                assert env.agent not in now | coming  # a valid move never meets a dynamic obstacle
                assert not result.collided
        assert result.outcome in (Outcome.GOAL, Outcome.TIMEOUT)
        assert env.t <= STEP_LIMIT


def maze_facts(maze: Maze) -> tuple[bytes, Cell, Cell, tuple[tuple[Cell, ...], ...]]:
    return maze.grid.free.tobytes(), maze.start, maze.goal, maze.trajectories


def test_same_seed_same_mazes_other_seed_other_mazes() -> None:
    def mazes(seed: int) -> list[tuple[bytes, Cell, Cell, tuple[tuple[Cell, ...], ...]]]:
        rng = np.random.default_rng(seed)
        return [maze_facts(generate_maze(rng, curriculum(episode, 40))) for episode in range(40)]

    assert mazes(3) == mazes(3)
    other = mazes(4)
    assert sum(a != b for a, b in zip(mazes(3), other)) >= 39  # the open first maze can differ only in start and goal


def test_maze_refuses_a_blocked_or_shared_start() -> None:
    grid = grid_of(".@", "..")
    with pytest.raises(ValueError, match=r"start \(0, 1\) is not a free cell"):
        Maze(grid, (0, 1), (1, 1))
    with pytest.raises(ValueError, match="same cell"):
        Maze(grid, (1, 1), (1, 1))
