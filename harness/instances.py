"""Building instances: the first n rows of a scenario, or seeded generation."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import HarnessError
from .model import Cell, GridMap, Instance, Provenance
from .movingai import ScenRow, check_row
from .search import distance_map

if TYPE_CHECKING:
    import networkx as nx


def from_scen(
    grid: GridMap,
    rows: Sequence[ScenRow],
    agents: int,
    provenance: Provenance,
    scen_path: str | Path = "scenario",
) -> Instance:
    """The n-agent instance of a scenario is its first n rows."""
    if agents < 1:
        raise HarnessError(f"{scen_path}: agents must be at least 1, got {agents}")
    if agents > len(rows):
        raise HarnessError(f"{scen_path}: has {len(rows)} rows, cannot make an instance with {agents} agents")
    chosen = rows[:agents]
    for row in chosen:
        check_row(scen_path, row, grid)
    starts = tuple((r.start_y, r.start_x) for r in chosen)
    goals = tuple((r.goal_y, r.goal_x) for r in chosen)
    return Instance(grid, starts, goals, provenance)


def free_cell_graph(grid: GridMap) -> nx.Graph:
    """The free cells as a graph, one edge per 4-connected move. Nodes are
    flat indices (``grid.index(cell)``), added in row-major order, so that
    components come out in the order of their first cell. (networkx is
    imported here, not with the module: solvers' child processes import this
    module, and every object networkx brings in would be traversed by each of
    their full garbage collections.)"""
    import networkx as nx

    free = grid.free
    flat = np.arange(free.size).reshape(free.shape)
    across = free[:, :-1] & free[:, 1:]
    down = free[:-1, :] & free[1:, :]
    graph = nx.Graph()
    graph.add_nodes_from(flat[free].tolist())
    graph.add_edges_from(zip(flat[:, :-1][across].tolist(), flat[:, 1:][across].tolist()))
    graph.add_edges_from(zip(flat[:-1, :][down].tolist(), flat[1:, :][down].tolist()))
    return graph


def largest_component(grid: GridMap) -> list[Cell]:
    """Cells of the largest 4-connected free region, in row-major order; of
    equally large regions, the one whose first cell comes first."""
    import networkx as nx

    graph = free_cell_graph(grid)
    if not graph:
        return []
    largest: set[int] = max(nx.connected_components(graph), key=len)
    width = grid.width
    return [(index // width, index % width) for index in sorted(largest)]


def generate(grid: GridMap, agents: int, seed: int, provenance: Provenance) -> Instance:
    """Seeded random start/goal pairs, distinct, all in one connected component.

    Reproducible from the map, the agent count and the seed; the pairs are drawn
    in a fixed sequence, so the n-agent instance is a prefix of the (n+1)-agent
    one, as with scenario files.
    """
    if agents < 1:
        raise HarnessError(f"agents must be at least 1, got {agents}")
    region = largest_component(grid)
    if agents > len(region) - 1:
        raise HarnessError(f"map {grid.name}: its largest region has {len(region)} cells, too few for {agents} agents")
    rng = np.random.default_rng(seed)
    starts: list[Cell] = []
    goals: list[Cell] = []
    used_starts: set[Cell] = set()
    used_goals: set[Cell] = set()
    while len(starts) < agents:
        s, g = (region[int(i)] for i in rng.integers(0, len(region), size=2))
        if s == g or s in used_starts or g in used_goals:
            continue
        starts.append(s)
        goals.append(g)
        used_starts.add(s)
        used_goals.add(g)
    return Instance(grid, tuple(starts), tuple(goals), provenance)


def obvious_infeasibility(instance: Instance) -> str:
    """A reason no solution can exist, when one is obvious; '' otherwise."""
    grid = instance.grid
    if len(set(instance.starts)) < instance.agents:
        return "two agents share a start cell"
    if len(set(instance.goals)) < instance.agents:
        return "two agents share a goal cell, where both would have to stay"
    for agent, (start, goal) in enumerate(zip(instance.starts, instance.goals)):
        if not grid.is_free(start) or not grid.is_free(goal):
            return f"agent {agent} starts or ends on a blocked cell"
        if distance_map(grid, goal)[start] < 0:
            return f"agent {agent} cannot reach its goal at all"
    return ""
