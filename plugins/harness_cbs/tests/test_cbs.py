"""CBS: optimal sum of costs, checked against a brute-force joint search written
here and against pymapf's CBS; the conformance kit; honest limits."""

from __future__ import annotations

import dataclasses
import gc
import heapq
import itertools
import random
import time
import weakref
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import pymapf
import pytest

from harness import InformationLedger, Instance, plugins
from harness.errors import HarnessError
from harness.model import Cell, GridMap, sum_of_costs
from harness.search import detect
from harness.search.timeline import flat_row
from harness.testing import Solved, grid, instance, solve
from harness.validate import validate
from harness_cbs import ConflictBasedSearch
from harness_cbs.choice import ConflictClass
from harness_cbs.constraints import WITH_TO, Constraint, ConstraintKind, disclosed_cells, reservation_table
from harness_cbs.joint import components, pair_delta
from harness_cbs.search import CBS, Node, Parent, Shared, search_stats
from harness_cbs.settings import Heuristic, Settings, Variant

ONE = {"independence": False}  # one search over all agents
CONFIGS: dict[str, dict[str, Any]] = {
    "wdg": ONE,
    "groups": {**ONE, "heuristic": "groups"},
    "cg": {**ONE, "heuristic": "cg"},
    "no-heuristic": {**ONE, "heuristic": "none"},
    "no-corridor": {**ONE, "corridor": False},
    "no-rectangle": {**ONE, "rectangle": False},
    "no-disjoint": {**ONE, "disjoint": False},
    "cardinal-first": {**ONE, "choice": "cardinal"},
    "default": {},
    "independence-groups": {"heuristic": "groups"},
    "independence-cardinal-first": {"choice": "cardinal"},
    "basic": {"variant": "basic"},
}
configs = pytest.mark.parametrize("config", list(CONFIGS.values()), ids=list(CONFIGS))


@pytest.mark.harness_kit(solver=ConflictBasedSearch, params=[{}, {"variant": "basic"}, ONE])
def test_conformance(harness_check: Callable[[], None]) -> None:
    harness_check()


def cbs(inst: Instance, **params: Any) -> Solved:
    return solve(ConflictBasedSearch, inst, **params)


def search_over(inst: Instance, stats: dict[str, Any] | None = None, limit: float = 30, **settings: Any) -> CBS:
    """A CBS over all of ``inst``'s agents with these settings (by field name)."""
    return CBS(inst, Settings(**settings), Shared(InformationLedger(inst.agents), time.monotonic() + limit), stats)


def planned_alone(search: CBS) -> list[list[Cell]] | None:
    """Each agent's cheapest path alone, or ``None`` if one has none."""
    paths = [search.plan(a, (), None) for a in range(search.instance.agents)]
    found = [path for path in paths if path is not None]
    return found if len(found) == len(paths) else None


def root_node(search: CBS, paths: list[list[Cell]]) -> Node:
    grid = search.instance.grid
    rows = [flat_row(p, grid.width, grid.height) for p in paths]
    return search._node(tuple(() for _ in paths), paths, rows, detect(paths))


def brute_force_soc(g: GridMap, starts: list[Cell], goals: list[Cell]) -> int | None:
    """Dijkstra over joint states (positions, which agents have stopped at their
    goal for good); each agent not yet stopped costs 1 per timestep."""
    n = len(starts)

    def moves(cell: Cell) -> list[Cell]:
        r, c = cell
        return [x for x in ((r, c), (r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)) if g.is_free(x)]

    def stops(positions: tuple[Cell, ...], done: tuple[bool, ...]) -> Iterator[tuple[bool, ...]]:
        optional = [a for a in range(n) if not done[a] and positions[a] == goals[a]]
        for k in range(len(optional) + 1):
            for chosen in itertools.combinations(optional, k):
                yield tuple(done[a] or a in chosen for a in range(n))

    start = tuple(starts)
    heap = [(0, start, d) for d in stops(start, (False,) * n)]
    best: dict[tuple[tuple[Cell, ...], tuple[bool, ...]], int] = {}
    while heap:
        cost, positions, done = heapq.heappop(heap)
        if all(done):
            return cost
        if best.get((positions, done), 1 << 30) <= cost:
            continue
        best[(positions, done)] = cost
        options = [[positions[a]] if done[a] else moves(positions[a]) for a in range(n)]
        step = cost + sum(not d for d in done)
        for nxt in itertools.product(*options):
            if len(set(nxt)) < n:
                continue
            if any(nxt[a] == positions[b] and nxt[b] == positions[a] and a != b for a in range(n) for b in range(n)):
                continue
            for d in stops(nxt, done):
                if best.get((nxt, d), 1 << 30) > step:
                    heapq.heappush(heap, (step, nxt, d))
    return None


def random_instance(rng: random.Random, rows: int, cols: int, agents: int, density: float) -> Instance:
    while True:
        g = grid(*["".join("@" if rng.random() < density else "." for _ in range(cols)) for _ in range(rows)])
        free = [tuple(map(int, rc)) for rc in np.argwhere(g.free)]
        if len(free) >= agents + 1:
            return instance(g, rng.sample(free, agents), rng.sample(free, agents))


@configs
@pytest.mark.parametrize("seed", range(25))
def test_optimal_against_brute_force(seed: int, config: dict[str, Any]) -> None:
    agrees_with_brute_force(random_instance(random.Random(seed), 3, 4, 3 if seed % 2 else 2, 0.15), config)


@configs
@pytest.mark.parametrize("seed", range(12))
def test_optimal_against_brute_force_when_crowded(seed: int, config: dict[str, Any]) -> None:
    agrees_with_brute_force(random_instance(random.Random(500 + seed), 4, 4, 3, 0.25), config)


def agrees_with_brute_force(inst: Instance, config: dict[str, Any]) -> None:
    truth = brute_force_soc(inst.grid, list(inst.starts), list(inst.goals))
    output, _, _ = cbs(inst, **config)
    if truth is None:
        assert output.status in ("infeasible", "timeout")
    else:
        assert output.status == "solved", output.message
        assert sum_of_costs(output.paths, inst.goals) == truth


def test_pair_weights_are_the_exact_extra_cost_of_planning_together() -> None:
    """WDG's edge weight against the brute-force joint optimum of the pair."""
    checked = 0
    for seed in range(60):
        inst = random_instance(random.Random(900 + seed), 4, 4, 2, 0.2)
        truth = brute_force_soc(inst.grid, list(inst.starts), list(inst.goals))
        search = search_over(inst, max_nodes=10_000)
        paths = planned_alone(search)
        if truth is None or paths is None:
            continue
        root = root_node(search, paths)
        if ConflictClass.CARDINAL not in root.classes:
            continue  # no cardinal conflict: no WDG edge
        checked += 1
        assert pair_delta(search, root, 0, 1)[0] == truth - root.cost
    assert checked >= 5


def test_group_bound_is_the_exact_extra_cost_of_a_small_group() -> None:
    """The groups heuristic at the root of three-agent instances whose agents
    all conflict in one chain: a lower bound; where the group's own search
    finishes, exactly the brute-force optimum's extra cost, with its plans a
    solution at that cost kept as the incumbent."""
    checked = exact = 0
    for seed in range(80):
        inst = random_instance(random.Random(700 + seed), 4, 4, 3, 0.2)
        truth = brute_force_soc(inst.grid, list(inst.starts), list(inst.goals))
        search = search_over(inst, max_nodes=10_000, heuristic=Heuristic.GROUPS)
        paths = planned_alone(search)
        if truth is None or paths is None:
            continue
        root = root_node(search, paths)
        agents = {a for c in root.conflicts for a in c.agents}
        if len(agents) < 3 or len(components([c.agents for c in root.conflicts])) != 1:
            continue  # not one group of three
        checked += 1
        assert root.cost + root.h <= truth  # admissible even when the group's search runs out of nodes
        incumbent = search.incumbent
        if incumbent is not None:  # the group was solved: its bound is exact and its plans a solution
            exact += 1
            assert root.cost + root.h == incumbent[0] == truth
            assert validate(inst, incumbent[1]) == []
    assert checked >= 5 and exact >= 3


def test_failed_low_level_searches_are_not_run_again() -> None:
    # Agent 0 must pass (0, 1) to reach its goal: kept off it from t = 0, it has no path.
    g = grid("....", "@.@.")
    inst = instance(g, [(0, 0), (1, 3)], [(1, 1), (1, 3)])
    stats: dict[str, Any] = {}
    search = search_over(inst, stats, max_nodes=100)
    blocked = Constraint(ConstraintKind.VERTEX_FROM, 1, (0, 1), 0)
    assert search.plan(0, (blocked,), None) is None and stats["ll_calls"] == 1
    assert search.plan(0, (Constraint(ConstraintKind.VERTEX, 1, (0, 0), 5), blocked), None) is None
    assert stats["ll_calls"] == 1  # a superset of a failed set: known to fail, not searched
    later = Constraint(ConstraintKind.VERTEX_FROM, 1, (0, 1), 3)
    assert search.plan(0, (later,), None) is not None and stats["ll_calls"] == 2


class Rechecked(CBS):
    """A CBS that, at every node, checks the conflict classes and WDG weights
    the node took over from its parent against ones computed afresh."""

    inherited = 0

    def _heuristic(self, node: Node, parent: Parent | None = None) -> int:
        h = super()._heuristic(node, parent)
        fresh = [self._classify(node, c) for c in node.conflicts]
        assert node.classes == fresh
        cardinal = {tuple(sorted(c.agents)) for c, rank in zip(node.conflicts, fresh) if rank == ConflictClass.CARDINAL}
        recomputed = {(a, b): pair_delta(self, node, a, b, int((a, b) in cardinal))[0] for a, b in node.weights}
        assert node.weights == recomputed
        if parent is not None:
            Rechecked.inherited += sum(id(c) in {id(d) for d in parent[0].conflicts} for c in node.conflicts)
        return h


def test_classes_and_weights_taken_over_from_the_parent_are_exact(movingai: Any) -> None:
    for scenario, agents in ((1, 40), (5, 40)):
        inst = movingai.scenario("random-32-32-20", "random", scenario, agents)
        search = Rechecked(inst, Settings(), Shared(InformationLedger(agents), time.monotonic() + 60))
        paths = search.solve()
        assert paths is not None and validate(inst, paths) == []
    assert Rechecked.inherited > 100  # conflicts kept from parents, so their classes were reused


class Forgetful(dict[Any, int]):
    def __setitem__(self, key: Any, value: int) -> None:
        pass


def test_searches_kept_to_known_mdds_change_nothing(movingai: Any) -> None:
    """Replanning inside the MDD of an already known cost returns the same
    paths, so the whole search is the same as with every search run in full."""
    inst = movingai.scenario("random-32-32-20", "random", 1, 40)
    runs = []
    for remember in (True, False):
        stats: dict[str, Any] = {}
        search = search_over(inst, stats, limit=60)
        if not remember:
            search.caches.costs = Forgetful()
        paths = search.solve()
        assert paths is not None
        runs.append((sum_of_costs(paths, inst.goals), stats["hl_expanded"], stats["ll_expansions"]))
    assert runs[0][:2] == runs[1][:2] and runs[0][1] > 100
    assert runs[0][2] < runs[1][2]  # fewer low-level expansions with the cache


def test_disjoint_splitting_pins_one_agent_and_keeps_optimal() -> None:
    """Two agents meeting head-on in an open 3-wide strip: the pinned child
    gives the pinned agent its conflict cell as a positive constraint."""
    g = grid(".....", ".....", ".....")
    inst = instance(g, [(1, 0), (1, 4)], [(1, 4), (1, 0)])
    search = search_over(inst, max_nodes=1000)
    paths = planned_alone(search)
    assert paths is not None
    root = root_node(search, paths)
    conflict = search._choose(root)
    (first, keep_off, none), (second, _, kept) = search._split(root, conflict)
    assert none is None and {first, second} == {0, 1} and kept is not None
    pinned, pin = kept
    assert pinned == first
    assert pin.kind in (ConstraintKind.POSITIVE_VERTEX, ConstraintKind.POSITIVE_EDGE)
    assert (pin.cell, pin.time) == (keep_off.cell, keep_off.time)
    truth = brute_force_soc(g, list(inst.starts), list(inst.goals))
    for disjoint in (True, False):
        output, _, _ = cbs(inst, disjoint=disjoint)
        assert sum_of_costs(output.paths, inst.goals) == truth


@configs
def test_target_conflict_stays_optimal(config: dict[str, Any]) -> None:
    # Agent 0's goal (1,2) is on agent 1's only way; parking there at t=1 would trap
    # agent 1. Agent 0 waits until agent 1 has passed (t=2) and steps in behind it
    # at t=3: costs 3 + 3 = 6, by hand and by the brute force.
    g = grid("@@.@", "....")
    inst = instance(g, [(0, 2), (1, 0)], [(1, 2), (1, 3)])
    assert brute_force_soc(g, list(inst.starts), list(inst.goals)) == 6
    output, _, _ = cbs(inst, **config)
    assert output.status == "solved" and sum_of_costs(output.paths, inst.goals) == 6
    assert output.paths[0][:4] == [(0, 2), (0, 2), (0, 2), (1, 2)]


@configs
def test_corridor_swap_with_a_bay(config: dict[str, Any]) -> None:
    g = grid("@@@.@@@", ".......")
    inst = instance(g, [(1, 0), (1, 6)], [(1, 6), (1, 0)])
    truth = brute_force_soc(g, list(inst.starts), list(inst.goals))
    output, _, _ = cbs(inst, **config)
    assert output.status == "solved" and sum_of_costs(output.paths, inst.goals) == truth


@pytest.mark.parametrize("agents", [2, 3])
def test_corridor_reasoning_splits_once_and_stays_optimal(agents: int) -> None:
    # Two rooms joined by a five-cell corridor; agents 0 and 1 must cross it in
    # opposite directions, so one waits for the other (agent 2 crosses too).
    g = grid("...@@@@@...", "...........", "...@@@@@...")
    starts, goals = [(0, 0), (0, 10), (2, 1)][:agents], [(2, 10), (2, 0), (0, 9)][:agents]
    inst = instance(g, starts, goals)
    truth = brute_force_soc(g, starts, goals)
    with_corridors, _, stats = cbs(inst)
    without, _, plain = cbs(inst, corridor=False)
    assert sum_of_costs(with_corridors.paths, inst.goals) == sum_of_costs(without.paths, inst.goals) == truth
    assert stats["corridor_splits"] >= 1 and "corridor_splits" not in plain
    assert stats["hl_expanded"] < plain["hl_expanded"]


def test_rectangle_reasoning_splits_once_and_stays_optimal() -> None:
    # Two agents crossing an open grid on time, one left to right and one top to
    # bottom: every pair of their shortest paths meets somewhere in the square
    # between them, which plain splits try one cell at a time.
    g = grid(*["......"] * 6)
    inst = instance(g, [(2, 0), (0, 2)], [(4, 5), (5, 4)])
    assert brute_force_soc(g, list(inst.starts), list(inst.goals)) == 15
    with_rectangles, _, stats = cbs(inst)
    without, _, plain = cbs(inst, rectangle=False)
    assert sum_of_costs(with_rectangles.paths, inst.goals) == sum_of_costs(without.paths, inst.goals) == 15
    assert stats["rectangle_splits"] == 1 and stats["hl_expanded"] == 1 and plain["hl_expanded"] > 1


def crossing_instance(rng: random.Random) -> Instance:
    """Two agents set to cross on time (starts on one anti-diagonal, one left of
    the meeting square and one above it, goals beyond it), on a 7x7 grid with a
    few obstacles, mirrored at random so every direction is tried."""
    while True:
        rows = ["".join("@" if rng.random() < 0.1 else "." for _ in range(7)) for _ in range(7)]
        k = rng.randint(1, 3)  # how far each start lies before the square's corner
        corner = (rng.randint(k, 3), rng.randint(k, 3))
        starts = [(corner[0], corner[1] - k), (corner[0] - k, corner[1])]
        goals = [
            (rng.randint(corner[0], 6), rng.randint(corner[1] + 1, 6)),
            (rng.randint(corner[0] + 1, 6), rng.randint(corner[1], 6)),
        ]
        if rng.random() < 0.5:
            rows, starts, goals = (
                [r[::-1] for r in rows],
                [(r, 6 - c) for r, c in starts],
                [(r, 6 - c) for r, c in goals],
            )
        if rng.random() < 0.5:
            rows, starts, goals = rows[::-1], [(6 - r, c) for r, c in starts], [(6 - r, c) for r, c in goals]
        g = grid(*rows)
        if len(set(goals)) == 2 and all(g.is_free(cell) for cell in starts + goals):
            return instance(g, starts, goals)


def test_rectangle_reasoning_optimal_on_crossings() -> None:
    splits = 0
    for seed in range(40):
        inst = crossing_instance(random.Random(900 + seed))
        truth = brute_force_soc(inst.grid, list(inst.starts), list(inst.goals))
        output, _, stats = cbs(inst)
        assert output.status == "solved" and sum_of_costs(output.paths, inst.goals) == truth
        splits += stats.get("rectangle_splits", 0)
    assert splits >= 10  # the reasoning was exercised, not skipped


def test_agrees_with_pymapf_cbs() -> None:
    compared = 0
    for seed in range(12):
        rng = random.Random(100 + seed)
        inst = random_instance(rng, 7, 7, 5, 0.2)
        agents = [pymapf.Agent(str(i), s, g) for i, (s, g) in enumerate(zip(inst.starts, inst.goals))]
        problem = pymapf.MAPFProblem(pymapf.GridMap((~inst.grid.free).astype(int).tolist()), agents)
        theirs = pymapf.solve(problem, "cbs", time_limit=20.0)
        output, _, _ = cbs(inst)
        if theirs is None:
            continue  # pymapf found nothing (two of these are walled off; ours says infeasible)
        compared += 1
        assert output.status == "solved"
        assert sum_of_costs(output.paths, inst.goals) == theirs.sum_of_costs
    assert compared >= 10


def test_first_ten_agents_of_random_32_scenario_1(movingai: Any) -> None:
    inst = movingai.scenario("random-32-32-20", "random", 1, 10)
    for config in CONFIGS.values():
        output, _, _ = cbs(inst, **config)
        assert output.status == "solved" and sum_of_costs(output.paths, inst.goals) == 200


def test_statistics_ledger_and_central_flag(movingai: Any) -> None:
    inst = movingai.scenario("random-32-32-20", "random", 1, 15)
    output, ledger, stats = cbs(inst, **ONE)
    assert output.status == "solved" and "id_largest_group" not in stats
    assert stats["hl_expanded"] >= 1 and stats["hl_generated"] >= stats["hl_expanded"]
    assert stats["ll_expansions"] > 0 and sum(stats["conflicts"].values()) == stats["hl_expanded"]
    assert {d.kind for d in ledger} == {"constraint"} and ledger.information_units > 0
    assert ConflictBasedSearch.central is True
    grouped, grouped_ledger, grouped_stats = cbs(inst, **ONE, heuristic="groups")  # solves this one at the root
    assert sum_of_costs(grouped.paths, inst.goals) == sum_of_costs(output.paths, inst.goals)
    assert grouped_stats["group_searches"] >= 1 and grouped_stats["hl_expanded"] < stats["hl_expanded"]
    assert grouped_ledger.information_units > 0  # the groups' own searches are metered too


def test_node_limit_is_reported_as_timeout(movingai: Any) -> None:
    inst = movingai.scenario("random-32-32-20", "random", 1, 20)
    output, _, stats = cbs(inst, variant="basic", max_nodes=50)
    assert output.status == "timeout" and "50 nodes" in output.message and output.paths is None


def test_registered_through_its_entry_point() -> None:
    assert plugins.SOLVERS.get("cbs") is ConflictBasedSearch


def test_independence_agrees_with_one_search_on_movingai(movingai: Any) -> None:
    replans = merges = 0
    for scen in (1, 2, 3):
        inst = movingai.scenario("random-32-32-20", "random", scen, 25)
        whole, _, _ = cbs(inst, **ONE)
        grouped, ledger, stats = cbs(inst)  # independence detection is the default
        assert whole.status == grouped.status == "solved"
        assert sum_of_costs(grouped.paths, inst.goals) == sum_of_costs(whole.paths, inst.goals)
        assert 1 <= stats["id_largest_group"] <= 25
        assert sum(stats["conflicts"].values()) == stats["hl_expanded"]  # every group's search is counted
        assert ledger.information_units > 0
        replans, merges = replans + stats["id_replans"], merges + stats["id_merges"]
    assert replans >= 1 and merges >= 1  # both ways of settling a meeting were taken


def test_independence_keeps_separate_rooms_apart() -> None:
    # Two rooms with no way between them, each holding a swap in a corridor with
    # a bay: each pair must be planned together, never the four at once.
    rows = ["@@@.@@@", ".......", "@@@@@@@", "@@@.@@@", "......."]
    g = grid(*rows)
    inst = instance(g, [(1, 0), (1, 6), (4, 0), (4, 6)], [(1, 6), (1, 0), (4, 6), (4, 0)])
    room = grid("@@@.@@@", ".......")
    one = brute_force_soc(room, [(1, 0), (1, 6)], [(1, 6), (1, 0)])
    output, _, stats = cbs(inst, independence=True)
    assert output.status == "solved" and sum_of_costs(output.paths, inst.goals) == 2 * one
    assert stats["id_largest_group"] == 2 and stats["id_merges"] == 2


def test_an_unknown_or_malformed_constraint_cannot_be_built() -> None:
    with pytest.raises(ValueError):
        ConstraintKind("vv")
    with pytest.raises(TypeError):
        Constraint("v", 0, (0, 0), 1)  # type: ignore[arg-type]  # a plain string, not a ConstraintKind
    with pytest.raises(ValueError):
        Constraint(ConstraintKind.EDGE, 0, (0, 0), 1)  # an edge needs its far cell
    with pytest.raises(ValueError):
        Constraint(ConstraintKind.VERTEX, 0, (0, 0), 1, (0, 1))
    vertex = Constraint(ConstraintKind.VERTEX, 0, (0, 0), 1)
    with pytest.raises(TypeError):
        vertex._replace(kind="e")
    assert vertex == (ConstraintKind.VERTEX, 0, (0, 0), 1, None) and hash(vertex) == hash(tuple(vertex))


def test_every_constraint_kind_reaches_the_low_level_and_the_ledger() -> None:
    """Each kind builds a reservation table and a disclosure, whatever it is."""
    g = grid(*["....."] * 5)
    for kind in ConstraintKind:
        to = (1, 2) if kind in WITH_TO else None
        constraint = Constraint(kind, 1, (1, 1), 2, to)
        reservation_table(g, (constraint,))
        expected = 2 if kind in (ConstraintKind.EDGE, ConstraintKind.POSITIVE_EDGE, ConstraintKind.BARRIER) else 1
        assert len(disclosed_cells((constraint,))) == expected


def test_conflict_class_statistic_keys_are_the_stored_ones(movingai: Any) -> None:
    assert [rank.label for rank in ConflictClass] == ["non-cardinal", "semi-cardinal", "cardinal"]
    assert list(search_stats()["conflicts"]) == ["cardinal", "semi-cardinal", "non-cardinal"]
    inst = movingai.scenario("random-32-32-20", "random", 1, 10)
    declared = {statistic.name for statistic in ConflictBasedSearch.statistics}
    for config in (ONE, {}, {**ONE, "heuristic": "groups"}, {"variant": "basic"}):
        _, _, stats = cbs(inst, **config)
        assert list(stats["conflicts"]) == ["cardinal", "semi-cardinal", "non-cardinal"]
        assert set(stats) <= declared, set(stats) - declared
    breakdown = next(s for s in ConflictBasedSearch.statistics if s.name == "conflicts")
    assert breakdown.breakdown and breakdown.order == ("cardinal", "semi-cardinal", "non-cardinal")


def test_settings_are_built_and_rebuilt_by_field_name() -> None:
    solver = ConflictBasedSearch(heuristic="cg", max_nodes=7, independence=False)
    assert solver.settings == Settings(heuristic=Heuristic.CG, max_nodes=7, independence=False)
    assert {f.name for f in dataclasses.fields(Settings)} == set(ConflictBasedSearch.parameters)
    assert Settings.from_params(ConflictBasedSearch().params) == Settings()
    rebuilt = dataclasses.replace(solver.settings, variant=Variant.BASIC)
    assert rebuilt.max_nodes == 7 and not rebuilt.improved and solver.settings.improved
    with pytest.raises(dataclasses.FrozenInstanceError):
        solver.settings.max_nodes = 8  # type: ignore[misc]  # frozen: the point of the test


def test_bad_parameters_are_refused_when_the_solver_is_built() -> None:
    with pytest.raises(HarnessError, match="max_nodes"):
        ConflictBasedSearch(max_nodes=0)
    with pytest.raises(HarnessError, match="heuristic"):
        ConflictBasedSearch(heuristic="wgd")


def test_searches_are_freed_without_the_cyclic_collector() -> None:
    """The cyclic collector is off during a run, so a search (and all it
    holds) must be freed by reference counting: no cycle back to it."""
    g = grid("...@@@@@...", "...........", "...@@@@@...")
    inst = instance(g, [(0, 0), (0, 10), (2, 1)], [(2, 10), (2, 0), (0, 9)])
    collecting = gc.isenabled()
    gc.disable()
    try:
        search = search_over(inst, heuristic=Heuristic.GROUPS)
        assert search.solve() is not None
        freed = weakref.ref(search)
        del search
        assert freed() is None
    finally:
        if collecting:
            gc.enable()
