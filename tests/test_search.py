"""The search library against independent implementations written here."""

from __future__ import annotations

import random
from collections import deque

import numpy as np
import pytest

from harness import Instance, SolveContext, Solver, SolverOutput, Statistic
from harness.interfaces import Dataset
from harness.ledger import InformationLedger
from harness.model import Cell, GridMap
from harness.search import (
    DeadlineExceeded,
    ReservationTable,
    astar,
    distance_map,
    mdd,
    mdd_indices,
    plan_in_order,
    space_time_astar,
)
from harness.testing import SMALL, Check, grid, solve

MAPS = ["random-32-32-20", "den312d", "warehouse-10-20-10-2-1", "random-64-64-20"]


def free_cells(g: GridMap) -> list[Cell]:
    return [(int(r), int(c)) for r, c in np.argwhere(g.free)]


def bfs(g: GridMap, goal: tuple[int, int]) -> dict[tuple[int, int], int]:
    seen = {goal: 0}
    queue = deque([goal])
    while queue:
        r, c = queue.popleft()
        for nr, nc in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            if g.is_free((nr, nc)) and (nr, nc) not in seen:
                seen[(nr, nc)] = seen[(r, c)] + 1
                queue.append((nr, nc))
    return seen


def wavefront(g: GridMap, goal: tuple[int, int]) -> np.ndarray:
    """A second, vectorised implementation: one numpy step per distance ring."""
    free = g.free
    dist = np.full(free.shape, -1, dtype=np.int32)
    frontier = np.zeros_like(free)
    frontier[goal] = True
    seen = frontier.copy()
    ring = 0
    while frontier.any():
        dist[frontier] = ring
        step = np.zeros_like(free)
        step[1:, :] |= frontier[:-1, :]
        step[:-1, :] |= frontier[1:, :]
        step[:, 1:] |= frontier[:, :-1]
        step[:, :-1] |= frontier[:, 1:]
        frontier = step & free & ~seen
        seen |= frontier
        ring += 1
    return dist


@pytest.mark.parametrize("name", MAPS)
def test_distance_map_matches_two_other_implementations(movingai: Dataset, name: str) -> None:
    g = movingai.load_map(name)
    rng = random.Random(name)
    free = free_cells(g)
    for goal in rng.sample(free, 3):
        expected = bfs(g, goal)
        got = distance_map(g, goal)
        assert np.array_equal(got, wavefront(g, goal))
        for cell in rng.sample(free, 200):
            assert got[cell] == expected.get(cell, -1)
        assert (got >= 0).sum() == len(expected)


@pytest.mark.parametrize("name", MAPS[:2])
def test_astar_is_shortest(movingai: Dataset, name: str) -> None:
    g = movingai.load_map(name)
    rng = random.Random(1)
    free = free_cells(g)
    for _ in range(20):
        start, goal = rng.sample(free, 2)
        path = astar(g, start, goal)
        truth = bfs(g, goal).get(start)
        if truth is None:
            assert path is None
            continue
        assert path is not None and path[0] == start and path[-1] == goal
        assert len(path) - 1 == truth
        assert all(g.adjacent(a, b) for a, b in zip(path, path[1:]))


def test_astar_avoids_blocked_cells() -> None:
    g = grid("...", "...", "...")
    path = astar(g, (0, 0), (2, 2), blocked=[(1, 1), (0, 1)])
    assert path == [(0, 0), (1, 0), (2, 0), (2, 1), (2, 2)]
    assert astar(g, (0, 0), (2, 2), blocked=[(1, 0), (0, 1)]) is None


def reference_arrival(
    g: GridMap,
    start: Cell,
    goal: Cell,
    vertex: set[tuple[Cell, int]],
    edges: set[tuple[Cell, Cell, int]],
    forever: dict[Cell, int],
    park: bool,
    horizon: int,
    rest_after: int = -1,
    marks: dict[int, Cell | None] | None = None,
) -> int | None:
    """Breadth-first over timesteps: the first t the agent can be (and, with park, stay) at goal,
    having stepped onto it at t (or started there) and t > rest_after; ``marks`` (t -> cell)
    are cells it must be at."""
    required = marks or {}

    def blocked(cell: Cell, t: int) -> bool:
        if required.get(t, cell) != cell:
            return True
        return (cell, t) in vertex or (cell in forever and t >= forever[cell])

    if blocked(start, 0):
        return None

    def stays(t: int) -> bool:
        return not any(blocked(goal, u) for u in range(t, horizon + 2))

    reach, fresh = {start}, {start}
    for t in range(horizon + 1):
        if goal in fresh and t > rest_after and (not park or stays(t)):
            return t
        nxt: set[Cell] = set()
        fresh = set()
        for cell in reach:
            r, c = cell
            for n in ((r, c), (r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                if g.is_free(n) and not blocked(n, t + 1) and (cell, n, t) not in edges:
                    nxt.add(n)
                    if n != cell:
                        fresh.add(n)
        reach = nxt
    return None


def random_task(
    rng: random.Random, rows: int, cols: int, density: float, least: int = 2
) -> tuple[GridMap, list[Cell], Cell, Cell] | None:
    """A random grid, its free cells and a start and goal on it; ``None`` when
    fewer than ``least`` cells are free."""
    g = grid(*["".join("." if rng.random() > density else "@" for _ in range(cols)) for _ in range(rows)])
    free = free_cells(g)
    if len(free) < least:
        return None
    start, goal = rng.sample(free, 2)
    return g, free, start, goal


@pytest.mark.parametrize("seed", range(300))
def test_space_time_astar_matches_breadth_first_reference(seed: int) -> None:
    rng = random.Random(seed)
    task = random_task(rng, 5, 6, 0.2)
    if task is None:
        return
    g, free, start, goal = task
    table = ReservationTable(g)
    vertex, edges, forever = set(), set(), {}
    for _ in range(rng.randint(0, 25)):
        cell, t = rng.choice(free), rng.randint(1, 12)
        if cell == start and t == 0:
            continue
        vertex.add((cell, t))
        table.block_vertex(cell, t)
    for _ in range(rng.randint(0, 10)):
        a = rng.choice(free)
        near = [n for n in free if g.adjacent(a, n)]
        if near:
            b, t = rng.choice(near), rng.randint(0, 12)
            edges.add((a, b, t))
            table.block_edge(a, b, t)
    if rng.random() < 0.3:
        cell, t = rng.choice(free), rng.randint(3, 12)
        forever[cell] = t
        table.block_from(cell, t)
    for _ in range(rng.choice((0, 0, 1, 3))):  # agents coming to rest early: the search goes around them
        cell, t = rng.choice(free), rng.randint(0, 4)
        if cell != start or t > 0:
            forever[cell] = min(t, forever.get(cell, t))
            table.block_from(cell, t)
    park = rng.random() < 0.7
    rest_after = -1
    if park and rng.random() < 0.4:
        rest_after = rng.randint(0, 10)  # a length constraint: come to rest only after this
        table.forbid_rest_until(rest_after)
    latest = rng.choice((None, None, rng.randint(0, 14)))
    path = space_time_astar(g, start, goal, table, park=park, max_time=latest)
    expected = reference_arrival(g, start, goal, vertex, edges, forever, park, horizon=60, rest_after=rest_after)
    if expected is not None and latest is not None and expected > latest:
        expected = None  # no arrival by the latest allowed
    if expected is None:
        assert path is None
        return
    assert path is not None, f"reference reaches the goal at t={expected}"
    assert len(path) - 1 == expected
    assert path[0] == start and path[-1] == goal
    assert len(path) == 1 or path[-2] != goal  # it stepped onto its goal at the end
    for t, (a, b) in enumerate(zip(path, path[1:])):
        assert a == b or g.adjacent(a, b)
        assert (b, t + 1) not in vertex and (a, b, t) not in edges
        assert not (b in forever and t + 1 >= forever[b])


@pytest.mark.parametrize("seed", range(120))
def test_positive_constraints_match_breadth_first_reference(seed: int) -> None:
    """Landmarks (be at this cell at this time) among vertex constraints."""
    rng = random.Random(7000 + seed)
    task = random_task(rng, 5, 6, 0.2)
    if task is None:
        return
    g, free, start, goal = task
    table = ReservationTable(g)
    vertex: set[tuple[Cell, int]] = set()
    marks: dict[int, Cell | None] = {}
    for _ in range(rng.randint(0, 12)):
        cell, t = rng.choice(free), rng.randint(1, 12)
        vertex.add((cell, t))
        table.block_vertex(cell, t)
    for _ in range(rng.randint(1, 2)):
        cell, t = rng.choice(free), rng.randint(0, 9)
        if marks.setdefault(t, cell) != cell:
            marks[t] = None  # two cells at once: nothing can meet both
        table.require_vertex(cell, t)
    park = rng.random() < 0.7
    path = space_time_astar(g, start, goal, table, park=park)
    if None in marks.values():
        assert path is None  # contradictory landmarks leave no path, whether it parks or not
        return
    expected = reference_arrival(g, start, goal, vertex, set(), {}, park, horizon=60, marks=marks)
    if expected is None:
        assert path is None
        return
    assert path is not None, f"reference reaches the goal at t={expected}"
    assert len(path) - 1 == expected
    for t, mark in marks.items():  # an agent that does not park meets those up to its arrival only
        if park or t < len(path):
            assert (path[t] if t < len(path) else path[-1]) == mark
    assert all((cell, t) not in vertex for t, cell in enumerate(path))
    layers = mdd(g, start, goal, expected, table) if park else None
    if layers is not None:  # every layer a landmark names is that one cell
        assert all(layers[t] == {cell} for t, cell in marks.items() if t <= expected)


@pytest.mark.parametrize("seed", range(60))
def test_search_confined_to_the_mdd_returns_the_same_path(seed: int) -> None:
    """Given the MDD of its cheapest cost, the search returns what it returns
    without it, soft obstacles and all."""
    rng = random.Random(5000 + seed)
    task = random_task(rng, 6, 7, 0.15, least=3)
    if task is None:
        return
    g, free, start, goal = task
    table, soft = ReservationTable(g), ReservationTable(g)
    for _ in range(rng.randint(0, 20)):
        table.block_vertex(rng.choice(free), rng.randint(1, 10))
    for _ in range(rng.randint(0, 30)):
        soft.block_vertex(rng.choice(free), rng.randint(1, 12))
    path = space_time_astar(g, start, goal, table, avoid=soft)
    if path is None:
        return
    layers = mdd_indices(g, start, goal, len(path) - 1, table)
    assert layers is not None
    assert space_time_astar(g, start, goal, table, avoid=soft, layers=layers) == path


def test_park_waits_until_the_goal_is_free_for_good() -> None:
    g = grid(".....")
    table = ReservationTable(g)
    table.block_vertex((0, 2), 6)  # someone passes through the goal at t=6
    path = space_time_astar(g, (0, 0), (0, 2), table)
    assert path is not None and len(path) - 1 == 7
    # Without parking the goal is merely visited.
    visit = space_time_astar(g, (0, 0), (0, 2), table, park=False)
    assert visit is not None and len(visit) - 1 == 2


def test_goal_blocked_forever_is_unreachable() -> None:
    g = grid("....")
    table = ReservationTable(g)
    table.block_from((0, 3), 5)
    assert space_time_astar(g, (0, 0), (0, 3), table) is None


def test_reserved_path_blocks_swaps_and_resting_cell() -> None:
    g = grid("...", "...")
    table = ReservationTable(g)
    table.reserve_path([(0, 2), (0, 1), (0, 0)])  # another agent walks left and stays at (0,0)
    assert not table.can_move((0, 0), (0, 1), 0)  # would swap with it
    assert not table.is_free((0, 0), 100)
    assert space_time_astar(g, (0, 1), (1, 2), table) == [(0, 1), (1, 1), (1, 2)]
    # With the middle of the bottom row blocked there is no escape: (0,0) is taken for good.
    assert space_time_astar(grid("...", ".@."), (0, 1), (1, 2), _reserved(grid("...", ".@."))) is None


def test_a_cell_unblocked_for_good_keeps_its_time_bounded_blocks() -> None:
    g = grid(".....")
    table = ReservationTable(g)
    table.block_from((0, 2), 0)  # an agent parked on the only way through
    assert space_time_astar(g, (0, 0), (0, 4), table) is None
    table.block_vertex((0, 2), 3)
    table.unblock_from((0, 2))  # it leaves; someone still passes at t=3
    assert table.is_free((0, 2), 0) and not table.is_free((0, 2), 3)
    path = space_time_astar(g, (0, 0), (0, 4), table)
    assert path is not None and len(path) - 1 == 4 and path[3] != (0, 2)


def _reserved(g: GridMap) -> ReservationTable:
    table = ReservationTable(g)
    table.reserve_path([(0, 2), (0, 1), (0, 0)])
    return table


def test_unreachable_goal_returns_none_fast() -> None:
    g = grid("..@..")
    assert space_time_astar(g, (0, 0), (0, 4)) is None
    assert astar(g, (0, 0), (0, 4)) is None


def test_deadline_raises() -> None:
    g = grid(*["." * 30] * 30)
    table = ReservationTable(g)
    for t in range(1, 400):
        table.block_vertex((29, 29), t)
    with pytest.raises(DeadlineExceeded):
        space_time_astar(g, (0, 0), (29, 29), table, deadline=0.0)


def test_time_window_forbids_a_cell_for_its_whole_span() -> None:
    g = grid("...", "...")
    table = ReservationTable(g)
    table.block_window((0, 1), 0, 5)  # the direct route's middle cell, t = 0..5
    path = space_time_astar(g, (0, 0), (0, 2), table)
    assert path is not None and len(path) - 1 == 4  # around through the bottom row
    assert all(not (cell == (0, 1) and t <= 5) for t, cell in enumerate(path))
    table.block_window((1, 1), 0, 9)
    path = space_time_astar(g, (0, 0), (0, 2), table)
    assert path is not None and len(path) - 1 == 7  # waits for (0,1) to open at t=6


def test_salt_spreads_ties_without_losing_optimality() -> None:
    g = grid(*["." * 8] * 8)
    plain = space_time_astar(g, (0, 0), (7, 7))
    assert plain is not None
    routes = set()
    for salt in range(20):
        path = space_time_astar(g, (0, 0), (7, 7), salt=salt)
        assert path is not None and len(path) == len(plain) == 15
        assert all(g.adjacent(a, b) for a, b in zip(path, path[1:]))
        routes.add(tuple(path))
    assert len(routes) > 5  # many equally short routes, picked differently


def all_paths(g: GridMap, start: Cell, goal: Cell, cost: int, vertex: set[tuple[Cell, int]]) -> list[list[Cell]]:
    """Every path of exactly ``cost`` steps from start to goal avoiding (cell, t) in vertex."""
    paths = [[start]]
    for t in range(1, cost + 1):
        grown = []
        for path in paths:
            r, c = path[-1]
            for n in ((r, c), (r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
                if g.is_free(n) and (n, t) not in vertex:
                    grown.append(path + [n])
        paths = grown
    return [p for p in paths if p[-1] == goal]


@pytest.mark.parametrize("seed", range(30))
def test_mdd_layers_are_the_cells_of_all_cheapest_paths(seed: int) -> None:
    rng = random.Random(seed)
    g = grid(*["".join("." if rng.random() > 0.15 else "@" for _ in range(4)) for _ in range(3)])
    free = free_cells(g)
    if len(free) < 2:
        return
    start, goal = rng.sample(free, 2)
    table = ReservationTable(g)
    vertex = set()
    for _ in range(rng.randint(0, 4)):
        cell, t = rng.choice(free), rng.randint(1, 5)
        vertex.add((cell, t))
        table.block_vertex(cell, t)
    best = space_time_astar(g, start, goal, table)
    if best is None:
        return
    cost = len(best) - 1
    layers = mdd(g, start, goal, cost, table)
    stays = not any((goal, t) in vertex for t in range(cost, 12))
    paths = all_paths(g, start, goal, cost, vertex) if stays else []
    assert layers is not None and paths
    assert layers == [{p[t] for p in paths} for t in range(cost + 1)]
    assert mdd(g, start, goal, cost - 1, table) is None if cost else True


def test_corridors_are_chains_of_two_neighbour_cells_between_open_ends() -> None:
    from harness.search.corridor import corridor

    g = grid("...@@@@@...", "...........", "...@@@@@...")
    found = corridor(g, (1, 5))
    assert found is not None
    assert found.interior == {(1, c) for c in range(3, 8)} and set(found.ends) == {(1, 2), (1, 8)} and found.length == 6
    assert corridor(g, (1, 1)) is None  # an open cell
    assert corridor(grid("@@@", "...", "@@@"), (1, 1)) is None  # both ways end in a dead end
    assert corridor(grid("...", ".@.", "..."), (1, 0)) is None  # a ring: no ends


# The worked example of the search library's reference for plugin authors
# (CONTRIBUTING.md): kept here, word for word, so that it keeps working.
class InOrder(Solver):
    """Agents plan one after another, each around the paths of those before it."""

    name = "in-order"
    statistics = (Statistic("expansions", "states space-time A* expanded"),)

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        grid, table = instance.grid, ReservationTable(instance.grid)
        paths: list[list[Cell]] = []
        counters = {"expansions": 0}
        for agent, (start, goal) in enumerate(zip(instance.starts, instance.goals)):
            # Each agent is told the earlier agents' paths: one IU per (cell, timestep).
            told = [(other, r, c, t) for other, path in enumerate(paths) for t, (r, c) in enumerate(path)]
            context.ledger.disclose(agent, "reservation", told)
            try:
                path = space_time_astar(grid, start, goal, table, deadline=context.deadline, counters=counters)
            except DeadlineExceeded:
                return SolverOutput("timeout")
            if path is None:
                return SolverOutput("unsolved", message=f"agent {agent} finds no path around the others")
            table.reserve_path(path)  # its cells, its swaps, and its goal for good from its arrival
            paths.append(path)
        context.stats.update(counters)
        return SolverOutput.solved(paths)


@pytest.mark.harness_kit(solver=InOrder)
def test_the_worked_example_passes_the_kit(harness_check: Check) -> None:
    harness_check()


def test_the_worked_example_is_plan_in_order() -> None:
    for inst in SMALL.values():
        solved = solve(InOrder, inst)
        ledger = InformationLedger(inst.agents)
        assert solved.output.paths == plan_in_order(inst.grid, inst.starts, inst.goals, range(inst.agents), ledger)
        assert solved.ledger.information_units == ledger.information_units > 0
        assert solved.stats["expansions"] > 0
