"""The observation builders against per-agent loops written here, one agent and one cell at a time."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

from harness.interfaces import RolloutState
from harness.model import GridMap
from harness.observations import (
    agent_channel,
    crop,
    goal_channel,
    goal_projection,
    goal_vector,
    heuristic_channels,
    heuristic_map,
    neighbours_in_view,
    observe_dcc,
    observe_follower,
    observe_scrimp,
    obstacle_channel,
    path_channel,
)

SEEDS = range(6)
RADII = range(0, 6)


def _map(rows: list[str]) -> np.ndarray:
    return np.array([[c == "." for c in row] for row in rows])


def state(free: np.ndarray, positions: np.ndarray, goals: np.ndarray) -> RolloutState:
    n = len(positions)
    return RolloutState(
        GridMap("test", free), np.asarray(positions), np.asarray(goals), 0, np.zeros(n, bool), np.zeros(n, int)
    )


# --- independent references: plain loops over agents and cells ------------------------------------------------


def on_map(free: np.ndarray, row: int, col: int) -> bool:
    return 0 <= row < free.shape[0] and 0 <= col < free.shape[1]


def loop_crop(layer: np.ndarray, centre: tuple[int, int], radius: int, pad: float) -> np.ndarray:
    """One agent's view of one (H, W) layer."""
    side = 2 * radius + 1
    view = np.full((side, side), pad, dtype=float)
    for a in range(side):
        for b in range(side):
            row, col = centre[0] - radius + a, centre[1] - radius + b
            if 0 <= row < layer.shape[0] and 0 <= col < layer.shape[1]:
                view[a, b] = layer[row, col]
    return view


def loop_agents(shape: tuple[int, int], positions: np.ndarray, radius: int, exclude_self: bool) -> np.ndarray:
    side = 2 * radius + 1
    views = np.zeros((len(positions), side, side))
    for i, (row, col) in enumerate(positions):
        for j, (other_row, other_col) in enumerate(positions):
            if exclude_self and i == j:
                continue
            a, b = other_row - row + radius, other_col - col + radius
            if 0 <= a < side and 0 <= b < side:
                views[i, a, b] = 1
    return views


def bfs(free: np.ndarray, goal: tuple[int, int]) -> dict[tuple[int, int], int]:
    """Distance of every cell that can reach ``goal``; unreachable cells are absent."""
    distance = {goal: 0} if free[goal] else {}
    queue = deque(distance)
    while queue:
        row, col = queue.popleft()
        for d_row, d_col in ((-1, 0), (1, 0), (0, -1), (0, 1)):
            there = (row + d_row, col + d_col)
            if on_map(free, *there) and free[there] and there not in distance:
                distance[there] = distance[(row, col)] + 1
                queue.append(there)
    return distance


def loop_heuristic(free: np.ndarray, goal: tuple[int, int]) -> np.ndarray:
    distance = bfs(free, (int(goal[0]), int(goal[1])))
    marks = np.zeros((4, *free.shape), dtype=bool)
    for (row, col), here in distance.items():
        for channel, (d_row, d_col) in enumerate(((-1, 0), (1, 0), (0, -1), (0, 1))):
            there = distance.get((row + d_row, col + d_col))
            marks[channel, row, col] = there is not None and there < here
    return marks


def loop_projection(positions: np.ndarray, goals: np.ndarray, radius: int) -> np.ndarray:
    """Each other agent in view marks the view cell nearest (Euclidean) to its goal, searched cell by cell."""
    side = 2 * radius + 1
    views = np.zeros((len(positions), side, side))
    for i, (row, col) in enumerate(positions):
        for j, (other_row, other_col) in enumerate(positions):
            if i == j or max(abs(other_row - row), abs(other_col - col)) > radius:
                continue
            goal_row, goal_col = goals[j]
            cells = [(a, b) for a in range(side) for b in range(side)]
            nearest = min(
                cells, key=lambda ab: (row - radius + ab[0] - goal_row) ** 2 + (col - radius + ab[1] - goal_col) ** 2
            )
            views[i][nearest] = 1
    return views


def loop_path(free: np.ndarray, paths: list[np.ndarray], positions: np.ndarray, radius: int) -> np.ndarray:
    side = 2 * radius + 1
    views = np.zeros((len(positions), side, side))
    for i, (row, col) in enumerate(positions):
        views[i] = -loop_crop(~free, (row, col), radius, pad=1)
        for path_row, path_col in paths[i]:
            a, b = path_row - row + radius, path_col - col + radius
            if not (0 <= a < side and 0 <= b < side):
                break
            views[i, a, b] = 1
    return views


def loop_neighbours(positions: np.ndarray, radius: int) -> np.ndarray:
    n = len(positions)
    seen = np.zeros((n, n), dtype=bool)
    for i in range(n):
        for j in range(n):
            rows_apart = abs(int(positions[i][0]) - int(positions[j][0]))
            cols_apart = abs(int(positions[i][1]) - int(positions[j][1]))
            seen[i, j] = i != j and rows_apart <= radius and cols_apart <= radius
    return seen


def loop_dcc(free: np.ndarray, positions: np.ndarray, goals: np.ndarray, radius: int) -> np.ndarray:
    """DCC's own way: pad each full map with 0 by the radius, then slice each agent's box."""
    side = 2 * radius + 1
    obstacles = np.pad((~free).astype(float), radius)
    agents = np.zeros(free.shape)
    agents[positions[:, 0], positions[:, 1]] = 1
    agents = np.pad(agents, radius)
    views = np.zeros((len(positions), 6, side, side))
    for i, (row, col) in enumerate(positions):
        views[i, 0] = agents[row : row + side, col : col + side]
        views[i, 0, radius, radius] = 0
        views[i, 1] = obstacles[row : row + side, col : col + side]
        marks = np.pad(loop_heuristic(free, tuple(goals[i])), ((0, 0), (radius, radius), (radius, radius)))
        views[i, 2:] = marks[:, row : row + side, col : col + side]
    return views


def random_instance(seed: int, most_agents: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A random map (some 1-wide), agents on distinct free cells, goals on distinct free cells."""
    rng = np.random.default_rng(seed)
    while True:
        height, width = rng.integers(1, 14, size=2)
        free = rng.random((height, width)) > rng.uniform(0.0, 0.4)
        cells = np.argwhere(free)
        if len(cells) >= 2:
            break
    n = int(rng.integers(1, min(most_agents, len(cells)) + 1))
    positions = cells[rng.choice(len(cells), size=n, replace=False)]
    goals = cells[rng.choice(len(cells), size=n, replace=False)]
    return free, positions, goals


# --- hand-made cases -------------------------------------------------------------------------------------------

HAND = _map(
    [
        "..#.",
        ".#..",
        "....",
    ]
)


def test_crop_of_a_corner_agent_pads_outside_the_map() -> None:
    view = crop(obstacle_channel(HAND), np.array([[0, 0]]), radius=1, pad=7.0)
    assert view.shape == (1, 1, 3, 3)
    assert view.dtype == np.float32
    assert view[0, 0].tolist() == [[7, 7, 7], [7, 0, 0], [7, 0, 1]]


def test_crop_keeps_each_agents_own_layers_and_the_channel_order() -> None:
    layers = np.arange(2 * 2 * 3 * 4).reshape(2, 2, 3, 4)
    views = crop(layers, np.array([[1, 1], [2, 3]]), radius=1, pad=-1)
    assert views.shape == (2, 2, 3, 3)
    assert views[0, 1].tolist() == (layers[0, 1, 0:3, 0:3]).tolist()
    assert views[1, 0].tolist() == [[30, 31, -1], [34, 35, -1], [-1, -1, -1]]  # agent 1's own stack


def test_crop_refuses_what_it_cannot_do() -> None:
    with pytest.raises(ValueError, match="does not fit"):
        crop(HAND, np.array([[0, 0]]), radius=1, pad=-1)
    with pytest.raises(ValueError, match="per-agent"):
        crop(np.zeros((3, 1, 3, 4)), np.array([[0, 0]]), radius=1, pad=0)
    with pytest.raises(ValueError, match="radius"):
        crop(HAND, np.array([[0, 0]]), radius=-1, pad=0)


def test_agent_channel_marks_others_and_optionally_itself() -> None:
    positions = np.array([[0, 0], [1, 0], [2, 3]])
    others = agent_channel(HAND.shape, positions, radius=1)
    assert others[0].tolist() == [[0, 0, 0], [0, 0, 0], [0, 1, 0]]
    assert others[1].tolist() == [[0, 1, 0], [0, 0, 0], [0, 0, 0]]
    assert not others[2].any()
    with_self = agent_channel(HAND.shape, positions, radius=1, exclude_self=False)
    assert with_self[2].tolist() == [[0, 0, 0], [0, 1, 0], [0, 0, 0]]
    with pytest.raises(ValueError, match="outside the 3x4 map"):
        agent_channel(HAND.shape, np.array([[3, 0]]), radius=1)


def test_heuristic_of_a_hand_made_map() -> None:
    grid = GridMap("hand", HAND)
    up, down, left, right = heuristic_map(grid, (0, 0))
    # Distances to (0, 0): row 0: 0 1 # 7 / row 1: 1 # 5 6 / row 2: 2 3 4 5.
    assert up.astype(int).tolist() == [[0, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0]]
    assert down.astype(int).tolist() == [[0, 0, 0, 1], [0, 0, 1, 1], [0, 0, 0, 0]]
    assert left.astype(int).tolist() == [[0, 1, 0, 0], [0, 0, 0, 1], [0, 1, 1, 1]]
    assert not right.any()  # nothing on this map is nearer to its right


def test_heuristic_marks_both_directions_at_a_tie() -> None:
    free = _map(["...", "...", "..."])
    up, down, left, right = heuristic_map(GridMap("open", free), (0, 0))
    assert up[2, 2] and left[2, 2] and not down[2, 2] and not right[2, 2]
    assert up[1:, 0].all() and not (down | left | right)[:, 0].any()  # the left column goes straight up
    assert not heuristic_map(GridMap("open", free), (0, 0))[:, 0, 0].any()  # the goal itself


def test_heuristic_leaves_cells_cut_off_from_the_goal_empty() -> None:
    free = _map([".#..", ".#.."])
    marks = heuristic_map(GridMap("split", free), (0, 0))
    assert not marks[:, :, 1:].any()
    assert marks[0, 1, 0] and marks.sum() == 1


def test_heuristic_maps_are_cached_per_goal_and_read_only() -> None:
    grid = GridMap("hand", HAND)
    first = heuristic_map(grid, (0, 0))
    assert heuristic_map(grid, (0, 0)) is first
    assert heuristic_map(grid, (2, 3)) is not first
    assert not first.flags.writeable
    stacked = heuristic_channels(grid, np.array([[0, 0], [2, 3], [0, 0]]))
    assert stacked.shape == (3, 4, 3, 4)
    assert (stacked[2] == first).all() and (stacked[1] == heuristic_map(grid, (2, 3))).all()


def test_goal_channel_marks_the_own_goal_only_in_view() -> None:
    views = goal_channel(np.array([[2, 2], [2, 2]]), np.array([[3, 1], [5, 2]]), radius=1)
    assert views[0].tolist() == [[0, 0, 0], [0, 0, 0], [1, 0, 0]]
    assert not views[1].any()


def test_goal_projection_clamps_other_goals_onto_the_view() -> None:
    positions = np.array([[5, 5], [6, 6], [4, 5], [9, 9]])
    goals = np.array([[0, 0], [0, 20], [5, 4], [5, 5]])
    views = goal_projection(positions, goals, radius=1)
    # Agent 0 sees 1 (goal up-right, far: the top-right corner) and 2 (goal in view, at its cell).
    assert views[0].tolist() == [[0, 0, 1], [1, 0, 0], [0, 0, 0]]
    # Agent 1 sees 0 (goal up-left: the top-left corner); 2 is two rows up, out of view.
    assert views[1].tolist() == [[1, 0, 0], [0, 0, 0], [0, 0, 0]]
    # Agent 2 sees 0 (goal far up-left) and not 1; agent 3 sees nobody, though its own goal is near.
    assert views[2].tolist() == [[1, 0, 0], [0, 0, 0], [0, 0, 0]]
    assert not views[3].any()
    # A goal straight below lands in the middle of the bottom row.
    below = goal_projection(np.array([[5, 5], [5, 6]]), np.array([[0, 0], [30, 5]]), radius=2)
    assert below[0, 4].tolist() == [0, 0, 1, 0, 0] and below[0, :4].sum() == 0


def test_goal_vector_is_the_unit_direction_and_length() -> None:
    vector = goal_vector(np.array([[1, 1], [4, 4]]), np.array([[4, 5], [4, 4]]))
    assert np.allclose(vector, [[0.6, 0.8, 5.0], [0, 0, 0]])


def test_path_stops_at_the_first_cell_out_of_view() -> None:
    free = _map(["......", "......", "..#...", "......"])
    path = np.array([[1, 1], [1, 2], [1, 3], [1, 4], [2, 4], [2, 3], [3, 3]])
    views = path_channel(free, [path], np.array([[1, 1]]), radius=1)
    # (1, 3) is the first cell out of view: nothing after it is painted; the obstacle (2, 2) stays -1.
    assert views[0].tolist() == [[0, 0, 0], [0, 1, 1], [0, 0, -1]]
    back_in = np.array([[1, 1], [0, 1], [0, 0], [0, 4], [1, 0]])
    views = path_channel(free, [back_in], np.array([[1, 1]]), radius=1)
    assert views[0].tolist() == [[1, 1, 0], [0, 1, 0], [0, 0, -1]]  # (1, 0) came back after (0, 4): not shown
    empty = path_channel(free, [np.zeros((0, 2), dtype=int)], np.array([[3, 5]]), radius=1)
    assert empty[0].tolist() == [[0, 0, -1], [0, 0, -1], [-1, -1, -1]]


def test_observe_follower_stacks_path_and_agents_with_self() -> None:
    free = _map(["...", "...", "..."])
    positions = np.array([[1, 1], [0, 0]])
    paths = [np.array([[1, 1], [1, 2]]), np.array([[0, 0]])]
    views = observe_follower(state(free, positions, positions), paths, radius=1)
    assert views.shape == (2, 2, 3, 3) and views.dtype == np.float32
    assert views[0, 0].tolist() == [[0, 0, 0], [0, 1, 1], [0, 0, 0]]
    assert views[0, 1].tolist() == [[1, 0, 0], [0, 1, 0], [0, 0, 0]]
    assert views[1, 0].tolist() == [[-1, -1, -1], [-1, 1, 0], [-1, 0, 0]]


def test_observe_dcc_channels_of_a_hand_made_case() -> None:
    views = observe_dcc(state(HAND, np.array([[0, 0], [2, 0]]), np.array([[2, 3], [0, 0]])), radius=1)
    assert views.shape == (2, 6, 3, 3) and views.dtype == np.float32
    assert views[0, 0].tolist() == [[0, 0, 0], [0, 0, 0], [0, 0, 0]]  # agent 1 is two rows down
    assert views[0, 1].tolist() == [[0, 0, 0], [0, 0, 0], [0, 0, 1]]  # outside the map reads free
    assert views[1, 2].tolist() == [[0, 1, 0], [0, 1, 0], [0, 0, 0]]  # "up" toward (0, 0)
    blocked = observe_dcc(state(HAND, np.array([[0, 0]]), np.array([[2, 3]])), radius=1, outside_blocked=True)
    assert blocked[0, 1].tolist() == [[1, 1, 1], [1, 0, 0], [1, 0, 1]]


def test_observe_scrimp_channels_of_a_hand_made_case() -> None:
    views = observe_scrimp(state(HAND, np.array([[2, 0], [2, 1]]), np.array([[1, 0], [0, 3]])))
    assert views.shape == (2, 8, 3, 3)
    assert views[0, 0].tolist() == [[0, 0, 0], [0, 1, 1], [0, 0, 0]]
    assert views[0, 1].tolist() == [[0, 1, 0], [0, 0, 0], [0, 0, 0]]
    assert views[0, 2].tolist() == [[0, 0, 1], [0, 0, 0], [0, 0, 0]]  # agent 1's goal (0, 3), clamped
    assert views[0, 3].tolist() == [[1, 0, 1], [1, 0, 0], [1, 1, 1]]
    assert views[0, 4].tolist() == [[0, 0, 0], [0, 1, 0], [0, 0, 0]]


def test_neighbours_in_view_hand_made() -> None:
    seen = neighbours_in_view(np.array([[0, 0], [2, 2], [3, 3], [0, 0]]), radius=2)
    assert seen.astype(int).tolist() == [[0, 1, 0, 1], [1, 0, 1, 1], [0, 1, 0, 0], [1, 1, 0, 0]]


# --- random maps against the loops -----------------------------------------------------------------------------


@pytest.mark.parametrize("seed", SEEDS)
def test_crop_equals_the_loop_on_random_maps(seed: int) -> None:
    free, positions, goals = random_instance(seed)
    rng = np.random.default_rng(seed + 100)
    shared = rng.integers(0, 9, size=(3, *free.shape))
    own = rng.integers(0, 9, size=(len(positions), 2, *free.shape))
    for radius in RADII:
        for layers in (shared[0], shared, own):
            views = crop(layers, positions, radius, pad=-3)
            for i, centre in enumerate(positions):
                stack = layers if layers.ndim == 3 else layers[None] if layers.ndim == 2 else layers[i]
                for channel, layer in enumerate(stack):
                    assert (views[i, channel] == loop_crop(layer, tuple(centre), radius, -3)).all()


@pytest.mark.parametrize("seed", SEEDS)
def test_agent_channel_equals_the_loop(seed: int) -> None:
    free, positions, _ = random_instance(seed, most_agents=30)
    for radius in RADII:
        for exclude_self in (True, False):
            views = agent_channel(free.shape, positions, radius, exclude_self)
            assert (views == loop_agents(free.shape, positions, radius, exclude_self)).all()


@pytest.mark.parametrize("seed", SEEDS)
def test_heuristic_channels_equal_a_bfs_written_here(seed: int) -> None:
    free, _, goals = random_instance(seed)
    marks = heuristic_channels(GridMap("random", free), goals)
    for i, goal in enumerate(goals):
        assert (marks[i] == loop_heuristic(free, tuple(goal))).all()


@pytest.mark.parametrize("seed", SEEDS)
def test_goal_projection_equals_the_nearest_cell_search(seed: int) -> None:
    _, positions, goals = random_instance(seed, most_agents=30)
    for radius in RADII:
        assert (goal_projection(positions, goals, radius) == loop_projection(positions, goals, radius)).all()


@pytest.mark.parametrize("seed", SEEDS)
def test_path_channel_equals_the_loop(seed: int) -> None:
    free, positions, _ = random_instance(seed)
    rng = np.random.default_rng(seed + 200)
    # Random walks from each agent's cell (obstacles ignored: painting does not check them).
    paths = []
    for row, col in positions:
        steps = np.array([(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)])[rng.integers(0, 5, size=rng.integers(0, 25))]
        paths.append(np.array([row, col]) + np.cumsum(np.vstack([[0, 0], steps]), axis=0))
    paths[0] = paths[0][:0]
    for radius in RADII:
        assert (path_channel(free, paths, positions, radius) == loop_path(free, paths, positions, radius)).all()


@pytest.mark.parametrize("seed", SEEDS)
def test_neighbours_in_view_equals_the_loop(seed: int) -> None:
    _, positions, _ = random_instance(seed, most_agents=40)
    for radius in RADII:
        assert (neighbours_in_view(positions, radius) == loop_neighbours(positions, radius)).all()


@pytest.mark.parametrize("seed", SEEDS)
def test_observe_dcc_equals_dccs_pad_and_slice(seed: int) -> None:
    free, positions, goals = random_instance(seed)
    observed = state(free, positions, goals)
    for radius in (1, 4):
        assert (observe_dcc(observed, radius) == loop_dcc(free, positions, goals, radius)).all()


@pytest.mark.parametrize("seed", SEEDS)
def test_observe_scrimp_equals_its_channels_by_loop(seed: int) -> None:
    free, positions, goals = random_instance(seed)
    views = observe_scrimp(state(free, positions, goals), radius=1)
    assert (views[:, 0] == loop_agents(free.shape, positions, 1, exclude_self=False)).all()
    assert (views[:, 2] == loop_projection(positions, goals, 1)).all()
    for i, (position, goal) in enumerate(zip(positions, goals)):
        own_goal = np.zeros(free.shape)
        own_goal[tuple(goal)] = 1
        assert (views[i, 1] == loop_crop(own_goal, tuple(position), 1, 0)).all()
        assert (views[i, 3] == loop_crop(~free, tuple(position), 1, 1)).all()
        for channel, marks in enumerate(loop_heuristic(free, tuple(goal))):
            assert (views[i, 4 + channel] == loop_crop(marks, tuple(position), 1, 0)).all()


@pytest.mark.parametrize("seed", SEEDS)
def test_observe_follower_and_goal_vector_equal_their_loops(seed: int) -> None:
    free, positions, goals = random_instance(seed)
    paths = [np.array([position, goal]) for position, goal in zip(positions, goals)]
    for radius in (3, 5):
        views = observe_follower(state(free, positions, goals), paths, radius)
        assert (views[:, 0] == loop_path(free, paths, positions, radius)).all()
        assert (views[:, 1] == loop_agents(free.shape, positions, radius, exclude_self=False)).all()
    vector = goal_vector(positions, goals)
    for i, ((row, col), (goal_row, goal_col)) in enumerate(zip(positions, goals)):
        length = math.hypot(goal_row - row, goal_col - col)
        expected = [0.0, 0.0, 0.0] if length == 0 else [(goal_row - row) / length, (goal_col - col) / length, length]
        assert np.allclose(vector[i], expected)


def test_path_channel_takes_an_empty_path_last() -> None:
    free = np.ones((3, 3), dtype=bool)
    positions = np.array([[1, 1], [0, 0]])
    paths = [np.array([[1, 1], [1, 2]]), np.zeros((0, 2), dtype=np.int64)]
    views = path_channel(free, paths, positions, 1)
    assert views[0, 1, 2] == 1.0 and views[0, 1, 1] == 1.0
    assert not (views[1] == 1.0).any()  # nothing painted for the agent without a path
