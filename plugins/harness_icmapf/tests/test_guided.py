"""Guided re-entry (``guided.py``): routes checked against a brute-force
space-time search written here, and what they state counted from the plain
plans, not from the coordinator's index."""

from __future__ import annotations

import random
from typing import Any

import pytest

from harness.model import Cell, GridMap
from harness.testing import grid, instance
from harness.testing import solve as run_solver
from harness.validate import validate
from harness_icmapf import ICMAPF
from harness_icmapf.detect import Occupancy, at, rest_time
from harness_icmapf.guided import GUIDED_KIND, GuidedReentry

PAPER = {"tiers": "yield,static,dynamic,joint"}


def free(path: list[Cell], others: list[list[Cell]], t: int) -> bool:
    """Whether stepping from ``path[t - 1]`` to ``path[t]`` meets no other plan (vertex or swap)."""
    here, there = at(path, t - 1), at(path, t)
    return all(at(o, t) != there and not (at(o, t) == here and at(o, t - 1) == there) for o in others)


def earliest_rest(g: GridMap, start: Cell, goal: Cell, others: list[list[Cell]], latest: int) -> int | None:
    """Breadth-first over (cell, time): the first time at ``goal`` from which no
    other plan ever enters it, reached without meeting any other plan."""
    horizon = max([len(o) for o in others] + [1])
    frontier = {start} if all(at(o, 0) != start for o in others) else set()
    for t in range(latest + 1):
        if goal in frontier and all(at(o, u) != goal for o in others for u in range(t, horizon + 1)):
            return t
        nxt: set[Cell] = set()
        for cell in frontier:
            for index in (g.index(cell), *g.neighbors[g.index(cell)]):
                step = g.cell(index)
                if free([cell, step], [[at(o, t), at(o, t + 1)] for o in others], 1):
                    nxt.add(step)
        frontier = nxt
    return None


def stated(g: GridMap, route: list[Cell], others: dict[int, list[Cell]]) -> set[tuple[int, int, int, int]]:
    """Every other-agent state that blocks a move or wait out of ``route[t - 1]``
    into ``t`` (a resting agent stamped with its rest time), and the last pass
    through the goal before the route rests there."""
    found = set()
    for t in range(1, len(route)):
        here = route[t - 1]
        for there in [here] + [g.cell(i) for i in g.neighbors[g.index(here)]]:
            for b, path in others.items():
                rest = rest_time(path)
                if at(path, t) == there:
                    found.add((b, *there, min(t, rest)))
                if there != here and t - 1 < rest and at(path, t - 1) == there and at(path, t) == here:
                    found.add((b, *here, t))
    passes = [(u, b) for b, p in others.items() for u in range(min(len(route) - 1, rest_time(p))) if p[u] == route[-1]]
    if passes:
        u, b = max(passes)
        found.add((b, *route[-1], u))
    return found


def random_walk(rng: random.Random, g: GridMap, start: Cell, steps: int) -> list[Cell]:
    path = [start]
    for _ in range(steps):
        options = [g.cell(i) for i in g.neighbors[g.index(path[-1])]] + [path[-1]]
        path.append(rng.choice(options))
    return path


def true_state(others: dict[int, list[Cell]], item: tuple[int, int, int, int]) -> bool:
    """Whether ``item`` is where its agent is at its timestep (a resting agent's stamped with its rest time)."""
    other, row, col, t = item
    path = others[other]
    return at(path, t) == (row, col) and (t < rest_time(path) or t == rest_time(path))


@pytest.mark.parametrize("seed", range(40))
def test_a_guided_route_is_a_shortest_one_around_every_plan_told_the_fewer_states(seed: int) -> None:
    rng = random.Random(seed)
    g = grid(*["".join(rng.choice("....@") for _ in range(6)) for _ in range(5)])
    cells = [g.cell(i) for i in range(g.height * g.width) if g.is_free(g.cell(i))]
    ends = rng.sample(cells, 5)
    agent, start, goal = 0, ends[0], ends[1]
    others = {b: random_walk(rng, g, ends[1 + b], rng.randrange(0, 9)) for b in range(1, 4)}
    paths = [[start]] + [others[b] for b in (1, 2, 3)]
    latest = 14
    full = GuidedReentry(g, Occupancy(paths), 1)
    full.table.unblock_from(start)
    around = full._search(full.table, start, goal, latest, float("inf"))
    found = GuidedReentry(g, Occupancy(paths), 1).route(agent, (start, goal), latest, float("inf"))
    expected = earliest_rest(g, start, goal, list(others.values()), latest)
    if expected is None:
        assert found is None and around is None
        return
    assert found is not None and around is not None
    route, items = found
    assert route[0] == start and route[-1] == goal and rest_time(route) == rest_time(around) == expected
    assert all(free(route, list(others.values()), t) for t in range(1, len(route) + max(map(len, paths))))
    assert len(items) == len(set(items)) and all(true_state(others, item) for item in items)
    stepped = stated(g, around, others)
    assert set(items) == stepped or len(items) < len(stepped)


def solve(inst: Any, **params: Any) -> Any:
    return run_solver(ICMAPF, inst, **params)


def test_a_deferred_agent_re_enters_on_a_route_around_the_settled_one_told_what_it_steps_around() -> None:
    # The deadlock of test_icmapf.test_a_deadlock_is_broken_by_deferral: under the paper's tiers
    # agent 0 is deferred to its pocket; guided, it re-enters in phase 2 on a route around agent 1
    # that comes to rest at 12, the earliest any route can (brute force), told the states of agent
    # 1 that block a step of that route, counted here from agent 1's plan.
    g = grid("@@@@@@@@@.@@@", ".............")
    inst = instance(g, [(0, 9), (1, 12)], [(1, 1), (1, 0)])
    output, ledger, stats = solve(inst, reenter="guided", **PAPER)
    assert output.status == "solved" and stats["deferred"] == 1 and stats["phases"] == 2
    assert not validate(inst, output.paths)
    route, other = list(output.paths[0]), list(output.paths[1])
    assert rest_time(route) == earliest_rest(g, (0, 9), (1, 1), [other], 40) == 12
    (guided,) = [d for d in ledger if d.kind == GUIDED_KIND]
    assert guided.recipient == 0 and guided.at == 0
    assert {tuple(map(int, item)) for item in guided.items} == stated(g, route, {1: other})
    assert all(int(item[0]) == 1 for item in guided.items)


def test_every_guided_route_meets_no_other_plan_and_is_told_true_states(
    monkeypatch: pytest.MonkeyPatch, movingai: Any
) -> None:
    """On den312d at 128 agents (18 deferred agents re-enter guided), each
    route the coordinator hands out, checked against every other plan when it
    was planned (the agents still deferred parked at their starts): it meets
    none of them, and its disclosure names their true states, no more than the
    route steps around."""
    routes: list[tuple[list[Cell], list[Any], dict[int, list[Cell]]]] = []
    original = GuidedReentry.route

    def spy(self: GuidedReentry, agent: int, *args: Any) -> Any:
        others = {b: list(p) for b, p in enumerate(self.occupancy.paths) if b != agent}
        found = original(self, agent, *args)
        if found is not None:
            routes.append((found[0], found[1], others))
        return found

    monkeypatch.setattr(GuidedReentry, "route", spy)
    inst = movingai.generated("den312d", 128, 1)
    output, ledger, stats = solve(inst, reenter="guided")
    assert output.status == "solved" and not validate(inst, output.paths)
    assert len(routes) >= 10
    horizon = max(len(p) for p in output.paths) + 50
    for route, items, others in routes:
        assert all(free(route, list(others.values()), t) for t in range(1, horizon))
        assert all(true_state(others, item) for item in items) and len(items) <= len(stated(inst.grid, route, others))
    told = sum(d.information_units for d in ledger if d.kind == GUIDED_KIND)
    assert told == sum(len(items) for _, items, _ in routes) > 0
