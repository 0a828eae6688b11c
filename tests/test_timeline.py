"""The array index of plans against ``detect`` run pair by pair, and its soft
obstacles against a reservation table filled path by path."""

from __future__ import annotations

import random

import numpy as np
import pytest

from harness.model import Cell, GridMap
from harness.search import ReservationTable, space_time_astar
from harness.search.conflicts import Conflict, detect
from harness.search.timeline import SoftCounts, SoftObstacles, Timeline, flat_row


def random_plans(rng: random.Random, size: int, agents: int) -> list[list[tuple[int, int]]]:
    """Random walks (waits included) on an open square with distinct last cells."""
    while True:
        plans = []
        for _ in range(agents):
            cell = (rng.randrange(size), rng.randrange(size))
            plan = [cell]
            for _ in range(rng.randrange(0, 9)):
                r, c = plan[-1]
                steps = [(r + dr, c + dc) for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))]
                options = [(r, c)] + [(nr, nc) for nr, nc in steps if 0 <= nr < size and 0 <= nc < size]
                plan.append(rng.choice(options))
            plans.append(plan)
        if len({p[-1] for p in plans}) == agents:
            return plans


ConflictKey = tuple[int, str, tuple[Cell, ...], tuple[int, int], int | None]


def key(c: Conflict) -> ConflictKey:
    return (c.time, c.kind, c.cells, c.agents, c.resting)


@pytest.mark.parametrize("seed", range(40))
def test_conflicts_of_one_plan_match_pairwise_detection(seed: int) -> None:
    rng = random.Random(seed)
    plans = random_plans(rng, 3, 5)  # crowded: triples, swaps and target conflicts happen
    timeline = Timeline(plans, 3, 3)
    for agent in range(len(plans)):
        expected = set()
        for other in range(len(plans)):
            if other == agent:
                continue
            lo, hi = sorted((agent, other))
            pair = (lo, hi)
            for c in detect([plans[lo], plans[hi]]):
                rest = None if c.resting is None else pair[c.resting]
                first, second = (pair[c.agents[0]], pair[c.agents[1]]) if c.kind == "target" else pair
                expected.add((c.time, c.kind, c.cells, first, second, rest))
        got = {(c.time, c.kind, c.cells, *c.agents, c.resting) for c in timeline.conflicts_of(agent, plans[agent])}
        assert got == expected
        # Against the full detection, which names every pair.
        assert got == {(c.time, c.kind, c.cells, *c.agents, c.resting) for c in detect(plans) if agent in c.agents}


@pytest.mark.parametrize("seed", range(10))
def test_a_longer_new_plan_is_checked_to_its_end(seed: int) -> None:
    rng = random.Random(seed)
    plans = random_plans(rng, 3, 4)
    timeline = Timeline(plans, 3, 3)
    longer = [plans[0][0]] * (timeline.positions.shape[1] + 3) + plans[0]  # waiting first: a later moving part
    changed = [longer] + plans[1:]
    assert {key(c) for c in timeline.conflicts_of(0, longer)} == {key(c) for c in detect(changed) if 0 in c.agents}


@pytest.mark.parametrize("seed", range(10))
def test_soft_obstacles_equal_a_reservation_table_of_the_others(seed: int) -> None:
    rng = random.Random(seed)
    plans = random_plans(rng, 4, 5)
    grid = GridMap("open", np.ones((4, 4), dtype=bool))
    timeline = Timeline(plans, 4, 4)
    for agent in range(len(plans)):
        table = ReservationTable(grid)
        for other, plan in enumerate(plans):
            if other != agent:
                table.reserve_path(_trimmed(plan))
        vertex, edge, forever, _ = timeline.avoiding(agent).exact()
        want_vertex, want_edge, want_forever, _ = table.soft_tables()
        assert vertex == want_vertex
        assert edge == {k for k in want_edge if (k // 16) % 16 != k % 16}  # the table also lists waits
        assert forever == want_forever


def _trimmed(plan: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The plan up to the moment it comes to rest (what a planner returns)."""
    end = len(plan)
    while end > 1 and plan[end - 2] == plan[-1]:
        end -= 1
    return plan[:end]


def test_a_search_reads_the_shared_view_as_the_exact_one() -> None:
    """``space_time_astar`` given one agent's view (all rows' tables less its
    exempt keys) returns the path it returns given plain exact tables."""
    grid = GridMap("open", np.ones((4, 4), dtype=bool))
    steered = 0
    for seed in range(40):
        rng = random.Random(300 + seed)
        plans = random_plans(rng, 4, 6)
        timeline = Timeline(plans, 4, 4)
        for agent in range(len(plans)):
            view = timeline.avoiding(agent)
            goal = (rng.randrange(4), rng.randrange(4))
            exact = space_time_astar(grid, plans[agent][0], goal, avoid=SoftObstacles(*view.exact()))
            assert space_time_astar(grid, plans[agent][0], goal, avoid=view) == exact
            steered += exact != space_time_astar(grid, plans[agent][0], goal)
    assert steered > 10  # the soft obstacles do change paths, so the comparison means something


def test_counts_carried_between_row_sets_equal_tables_built_afresh() -> None:
    """``SoftCounts`` moved through row sets that differ in a few paths (and
    sometimes in most) gives every agent the view a fresh ``Timeline`` gives."""
    rng = random.Random(11)
    plans = random_plans(rng, 4, 6)
    rows = [flat_row(p, 4, 4) for p in plans]
    counts, updated = SoftCounts(), 0
    for _ in range(60):
        for _ in range(rng.choice((1, 1, 2, 5))):
            agent = rng.randrange(len(plans))
            fresh = random_plans(rng, 4, len(plans))[agent]
            if fresh[-1] in {p[-1] for i, p in enumerate(plans) if i != agent}:
                continue  # keep last cells distinct
            plans[agent] = fresh
            rows[agent] = flat_row(fresh, 4, 4)
            updated += 1
        counts.load(list(rows))
        timeline = Timeline(plans, 4, 4)
        for agent in range(len(plans)):
            assert counts.view(agent).exact() == timeline.avoiding(agent).exact()
    assert updated > 30
