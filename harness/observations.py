"""Field-of-view observations of the learned MAPF methods, built for all agents at once.

Every builder works on the whole team in one numpy call (fancy indexing over the
map), because the rollout engine asks for every agent's view at every step; the
only per-agent Python steps are looking up each goal's cached heuristic map and
reading each agent's (ragged) planned path. Conventions shared by all builders:

- the ``observe_*`` helpers read a ``RolloutState`` (the map, positions, goals);
- cells are ``(row, col)`` and a view of radius ``r`` is the ``(2r+1) x (2r+1)``
  box centred on the agent: view cell ``[a, b]`` is map cell
  ``(row - r + a, col - r + b)``, so the agent itself is at ``[r, r]``;
- ``free`` is the grid's bool mask, True where an agent may stand;
- positions and goals are ``(n, 2)`` int arrays, one row per agent.

Which method reads which channel (read from each method's public code at the
commits named in ``learned-baselines.md``, which lists the channels):

- DCC, DHC, EPH (``observe_dcc``, radius 4, 6 x 9 x 9): other agents (the agent
  itself is not marked), obstacles (1 = blocked), then the four BFS heuristic
  channels up, down, left, right. Their code pads the map with 0 before cropping,
  so cells outside the map read *free* and carry no heuristic.
- SCRIMP (``observe_scrimp``, radius 1, 8 x 3 x 3): agents including itself, own
  goal, the goals of the other agents in view clamped onto the view, obstacles
  (1 = blocked, outside the map blocked too), the four heuristic channels
  (0 outside the map); plus ``goal_vector``.
- Follower (``observe_follower``, radius 3 for Follower-lite, 5 for Follower):
  obstacles as -1 with the agent's planned path painted +1 (outside the map -1),
  and agents including itself.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .interfaces import RolloutState
from .model import Cell, GridMap
from .search import distance_map

#: Order of the heuristic channels: up (row - 1), down (row + 1), left (col - 1), right (col + 1).
HEURISTIC_DIRECTIONS: tuple[Cell, ...] = ((-1, 0), (1, 0), (0, -1), (0, 1))


def view_size(radius: int) -> int:
    """Side of the square view of ``radius`` (the agent in the middle)."""
    if radius < 0:
        raise ValueError(f"a view radius is >= 0, not {radius}")
    return 2 * radius + 1


def _window(centres: np.ndarray, radius: int, height: int, width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Clipped row and column indices of each view, and which view cells lie inside the map."""
    offsets = np.arange(-radius, radius + 1)
    rows = centres[:, 0, None] + offsets
    cols = centres[:, 1, None] + offsets
    inside = ((rows >= 0) & (rows < height))[:, :, None] & ((cols >= 0) & (cols < width))[:, None, :]
    return np.clip(rows, 0, height - 1), np.clip(cols, 0, width - 1), inside


def crop(layers: np.ndarray, centres: np.ndarray, radius: int, pad: float) -> np.ndarray:
    """Each agent's ``(2r+1) x (2r+1)`` view of ``layers``, shape ``(n, C, 2r+1, 2r+1)``.

    ``layers`` is one map shared by all agents, ``(H, W)`` (then C = 1) or
    ``(C, H, W)``, or one stack per agent ``(n, C, H, W)`` of which agent i sees
    only its own ``layers[i]``. View cells outside the map read ``pad``. The
    result keeps the layers' dtype; a ``pad`` that dtype cannot hold is refused.
    """
    centres = np.asarray(centres, dtype=np.intp).reshape(-1, 2)
    if layers.ndim == 2:
        layers = layers[None]
    if layers.ndim not in (3, 4):
        raise ValueError(f"layers are (H, W), (C, H, W) or (n, C, H, W), not shape {layers.shape}")
    if layers.ndim == 4 and len(layers) != len(centres):
        raise ValueError(f"{len(layers)} per-agent layer stacks for {len(centres)} agents")
    if np.asarray(pad).astype(layers.dtype) != pad:
        raise ValueError(f"pad {pad!r} does not fit layers of dtype {layers.dtype}")
    view_size(radius)
    rows, cols, inside = _window(centres, radius, *layers.shape[-2:])
    if layers.ndim == 3:
        views = layers[:, rows[:, :, None], cols[:, None, :]].transpose(1, 0, 2, 3)
    else:
        owner = np.arange(len(centres))[:, None, None]
        # Advanced indices around a slice put the agent axes first: (n, k, k, C).
        views = layers[owner, :, rows[:, :, None], cols[:, None, :]].transpose(0, 3, 1, 2)
    views = np.ascontiguousarray(views)
    views[np.broadcast_to(~inside[:, None], views.shape)] = pad
    return views


def obstacle_channel(free: np.ndarray, blocked: float = 1.0) -> np.ndarray:
    """float32 ``(H, W)``: ``blocked`` on obstacle cells, 0 on free ones.

    1 for DCC, DHC, EPH and SCRIMP; -1 for Follower. Crop it with ``pad`` equal to
    what the method reads outside the map (``observe_*`` do).
    """
    return np.where(free, 0.0, blocked).astype(np.float32)


def _check_on_map(positions: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    positions = np.asarray(positions, dtype=np.intp).reshape(-1, 2)
    off = (positions < 0) | (positions >= np.asarray(shape))
    if off.any():
        row, col = positions[off.any(axis=1)][0].tolist()
        raise ValueError(f"cell ({row}, {col}) lies outside the {shape[0]}x{shape[1]} map")
    return positions


def agent_channel(shape: tuple[int, int], positions: np.ndarray, radius: int, exclude_self: bool = True) -> np.ndarray:
    """float32 ``(n, 2r+1, 2r+1)``: 1 where an agent stands in each agent's view.

    With ``exclude_self`` (DCC, DHC, EPH) the agent's own cell ``[r, r]`` shows only
    another agent standing on it; without (SCRIMP, Follower) it reads 1. Cells
    outside the map read 0.
    """
    positions = _check_on_map(positions, shape)
    occupancy = np.zeros(shape, dtype=np.int32)
    np.add.at(occupancy, (positions[:, 0], positions[:, 1]), 1)
    seen = crop(occupancy, positions, radius, pad=0)[:, 0]
    if exclude_self:
        seen[:, radius, radius] -= 1
    return (seen > 0).astype(np.float32)


def heuristic_map(grid: GridMap, goal: Cell) -> np.ndarray:
    """bool ``(4, H, W)`` for one goal: True where stepping that way gets strictly closer to it.

    Channels follow ``HEURISTIC_DIRECTIONS`` (up, down, left, right). Distances are
    ``harness.search.distance_map`` (4-connected BFS over free cells): a cell is
    marked when it and the neighbour are both reachable and the neighbour is one
    step nearer, so obstacles, cells cut off from the goal and the goal itself
    carry no mark. Cached on the grid per goal, as the distance tables are, since
    every step of an episode asks again.
    """
    cache: dict[Cell, np.ndarray] = grid.__dict__.setdefault("_heuristic_maps", {})
    key = (int(goal[0]), int(goal[1]))
    marks = cache.get(key)
    if marks is None:
        marks = _closer_neighbours(distance_map(grid, key))
        marks.flags.writeable = False
        cache[key] = marks
    return marks


def _closer_neighbours(distance: np.ndarray) -> np.ndarray:
    # Unreachable cells read -1, so "reachable neighbour with a smaller distance" also
    # leaves unmarked every cell that is itself unreachable (obstacles included).
    marks = np.zeros((4, *distance.shape), dtype=bool)

    def closer(here: np.ndarray, there: np.ndarray) -> np.ndarray:
        return (there >= 0) & (there < here)

    marks[0, 1:, :] = closer(distance[1:, :], distance[:-1, :])
    marks[1, :-1, :] = closer(distance[:-1, :], distance[1:, :])
    marks[2, :, 1:] = closer(distance[:, 1:], distance[:, :-1])
    marks[3, :, :-1] = closer(distance[:, :-1], distance[:, 1:])
    return marks


def heuristic_channels(grid: GridMap, goals: np.ndarray) -> np.ndarray:
    """bool ``(n, 4, H, W)``: ``heuristic_map`` of each agent's own goal (DHC, DCC, EPH, SCRIMP)."""
    goals = _check_on_map(goals, (grid.height, grid.width))
    return np.stack([heuristic_map(grid, (int(row), int(col))) for row, col in goals])


def goal_channel(positions: np.ndarray, goals: np.ndarray, radius: int) -> np.ndarray:
    """float32 ``(n, 2r+1, 2r+1)``: 1 on the agent's own goal when it lies in view (SCRIMP).

    A goal out of view leaves the channel empty: SCRIMP tells the agent the way
    to it through ``goal_vector`` instead.
    """
    offset = np.asarray(goals, dtype=np.intp) - np.asarray(positions, dtype=np.intp)
    views = np.zeros((len(offset), view_size(radius), view_size(radius)), dtype=np.float32)
    (agents,) = np.nonzero((np.abs(offset) <= radius).all(axis=1))
    views[agents, offset[agents, 0] + radius, offset[agents, 1] + radius] = 1.0
    return views


def goal_projection(positions: np.ndarray, goals: np.ndarray, radius: int) -> np.ndarray:
    """float32 ``(n, 2r+1, 2r+1)``: the goals of the other agents in view, projected onto the view (SCRIMP).

    For each other agent j standing in agent i's view, j's goal is marked at the
    view cell nearest to it: each coordinate of the goal is clamped into the view
    box, so a goal inside the view is marked where it is, one straight above,
    below, left or right of the box lands on the facing border row or column, and
    one off a diagonal lands on the corner. Agents out of view contribute nothing,
    however near their goal is.
    """
    positions = np.asarray(positions, dtype=np.intp).reshape(-1, 2)
    goals = np.asarray(goals, dtype=np.intp).reshape(-1, 2)
    views = np.zeros((len(positions), view_size(radius), view_size(radius)), dtype=np.float32)
    viewer, seen = np.nonzero(neighbours_in_view(positions, radius))
    mark = np.clip(goals[seen] - positions[viewer], -radius, radius) + radius
    views[viewer, mark[:, 0], mark[:, 1]] = 1.0
    return views


def goal_vector(positions: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """float32 ``(n, 3)``: (d_row, d_col) to the own goal divided by its length, then the length (SCRIMP).

    Euclidean length; an agent on its goal gets (0, 0, 0).
    """
    offset = (np.asarray(goals) - np.asarray(positions)).astype(np.float64)
    length = np.hypot(offset[:, 0], offset[:, 1])
    direction = offset / np.where(length > 0, length, 1.0)[:, None]
    return np.column_stack([direction, length]).astype(np.float32)


def path_channel(free: np.ndarray, paths: Sequence[np.ndarray], positions: np.ndarray, radius: int) -> np.ndarray:
    """float32 ``(n, 2r+1, 2r+1)``: obstacles -1, the agent's planned path +1, free 0 (Follower).

    ``paths[i]`` is agent i's planned path as ``(m, 2)`` cells in order, from its
    own cell on (Follower's planner includes it); it may be empty. Painting stops
    at the first path cell outside the view, as Follower's does, so a path that
    leaves the view and comes back shows only its first stretch. Cells outside
    the map read -1, as pogema pads the map with obstacles.
    """
    positions = _check_on_map(positions, (free.shape[0], free.shape[1]))
    if len(paths) != len(positions):
        raise ValueError(f"{len(paths)} paths for {len(positions)} agents")
    views = crop(obstacle_channel(free, blocked=-1.0), positions, radius, pad=-1.0)[:, 0]
    cells = [np.asarray(path, dtype=np.intp).reshape(-1, 2) for path in paths]
    lengths = np.array([len(path) for path in cells])
    if lengths.sum() == 0:
        return views
    owner = np.repeat(np.arange(len(cells)), lengths)
    offset = np.concatenate(cells) - positions[owner]
    outside = (np.abs(offset) > radius).any(axis=1)
    # Cells left out so far on each path: a running count restarted at each path's first cell.
    left_out = np.cumsum(outside)
    before_path = np.append(left_out - outside, 0)[np.cumsum(lengths) - lengths]  # 0 for an empty path at the end
    shown = (left_out - np.repeat(before_path, lengths)) == 0
    views[owner[shown], offset[shown, 0] + radius, offset[shown, 1] + radius] = 1.0
    return views


def neighbours_in_view(positions: np.ndarray, radius: int) -> np.ndarray:
    """bool ``(n, n)``: ``[i, j]`` is True when agent j (j != i) stands in agent i's ``(2r+1)`` box.

    Symmetric, since the box is: the relation the ``fov`` meter counts and DHC's
    and DCC's communication masks start from.
    """
    positions = np.asarray(positions).reshape(-1, 2)
    view_size(radius)
    gap = np.abs(positions[:, None, :] - positions[None, :, :]).max(axis=2)
    seen = gap <= radius
    np.fill_diagonal(seen, False)
    return seen


def observe_dcc(state: RolloutState, radius: int = 4, outside_blocked: bool = False) -> np.ndarray:
    """float32 ``(n, 6, 2r+1, 2r+1)``: the observation of DCC, DHC and EPH.

    Channels: 0 other agents (not the agent itself), 1 obstacles (1 = blocked),
    2-5 the heuristic channels up, down, left, right. Outside the map every
    channel reads 0, as in the three methods' code (they pad the obstacle map with
    0); ``outside_blocked`` marks it as obstacle instead. DCC and EPH add the last
    action as a separate 5-vector, which is the policy's to keep.
    """
    grid = state.grid
    positions = _check_on_map(state.positions, (grid.height, grid.width))
    views = np.empty((len(positions), 6, view_size(radius), view_size(radius)), dtype=np.float32)
    views[:, 0] = agent_channel((grid.height, grid.width), positions, radius, exclude_self=True)
    views[:, 1] = crop(obstacle_channel(grid.free), positions, radius, pad=1.0 if outside_blocked else 0.0)[:, 0]
    views[:, 2:] = crop(heuristic_channels(grid, state.goals), positions, radius, pad=False)
    return views


def observe_scrimp(state: RolloutState, radius: int = 1) -> np.ndarray:
    """float32 ``(n, 8, 2r+1, 2r+1)``: SCRIMP's view (its 7-vector's goal part is ``goal_vector``).

    Channels: 0 agents including the agent itself, 1 own goal, 2 other agents'
    goals projected onto the view (``goal_projection``), 3 obstacles (1 = blocked,
    outside the map blocked too), 4-7 the heuristic channels up, down, left, right
    (0 outside the map).
    """
    grid, goals = state.grid, state.goals
    positions = _check_on_map(state.positions, (grid.height, grid.width))
    views = np.empty((len(positions), 8, view_size(radius), view_size(radius)), dtype=np.float32)
    views[:, 0] = agent_channel((grid.height, grid.width), positions, radius, exclude_self=False)
    views[:, 1] = goal_channel(positions, goals, radius)
    views[:, 2] = goal_projection(positions, goals, radius)
    views[:, 3] = crop(obstacle_channel(grid.free), positions, radius, pad=1.0)[:, 0]
    views[:, 4:] = crop(heuristic_channels(grid, goals), positions, radius, pad=False)
    return views


def observe_follower(state: RolloutState, paths: Sequence[np.ndarray], radius: int = 3) -> np.ndarray:
    """float32 ``(n, 2, 2r+1, 2r+1)``: Follower's input ``obs`` (radius 3: Follower-lite; 5: Follower).

    Channel 0 is ``path_channel`` of ``paths`` (obstacles -1, path +1), channel 1
    the agents including the agent itself (pogema's agents map), 0 outside the map.
    """
    free = state.grid.free
    views = np.empty((len(state.positions), 2, view_size(radius), view_size(radius)), dtype=np.float32)
    views[:, 0] = path_channel(free, paths, state.positions, radius)
    views[:, 1] = agent_channel((state.grid.height, state.grid.width), state.positions, radius, exclude_self=False)
    return views
