"""PIBT (``harness.search.pibt``): every answer checked by the validator;
corridor meetings that need the swap; plans kept to when nothing is in the way;
a brute-force joint search written here for what is solvable."""

from __future__ import annotations

import itertools
import random

import pytest

from harness.model import Cell, GridMap
from harness.search import pibt, plan_in_order
from harness.search.pibt import _Step
from harness.testing import grid, instance
from harness.validate import validate


def joint_bfs_makespan(g: GridMap, starts: list[Cell], goals: list[Cell], most: int) -> int | None:
    """The fewest timesteps that bring every agent to its goal at once, moving
    all together (no shared cell, no swap), by breadth-first search over joint
    states; None if not within ``most``."""
    moves = {c: [c] + [g.cell(i) for i in g.neighbors[g.index(c)]] for c in map(g.cell, range(g.height * g.width))}
    frontier, seen = [tuple(starts)], {tuple(starts)}
    for t in range(most + 1):
        if tuple(goals) in seen:
            return t
        nxt = []
        for state in frontier:
            for step in itertools.product(*(moves[c] for c in state)):
                if len(set(step)) < len(step) or step in seen:
                    continue
                if any(step[a] == state[b] and step[b] == state[a] for a in range(len(step)) for b in range(a)):
                    continue
                seen.add(step)
                nxt.append(step)
        frontier = nxt
    return None


def test_agents_head_on_in_a_corridor_pass_at_the_one_place_to_step_aside(monkeypatch: pytest.MonkeyPatch) -> None:
    # A corridor with one pocket: agents at either end swap ends. PIBT alone
    # pushes the weaker one back to its end and stays there; the swap pulls it
    # into the pocket. The joint optimum (brute force) is 8 timesteps.
    g = grid("@@@.@@@", ".......")
    starts, goals = [(1, 0), (1, 6)], [(1, 6), (1, 0)]
    paths = pibt(g, starts, goals, max_steps=60)
    assert paths is not None
    assert not validate(instance(g, starts, goals), paths)
    assert max(len(p) - 1 for p in paths) >= joint_bfs_makespan(g, starts, goals, 12) == 8
    monkeypatch.setattr(_Step, "_swap_partner", lambda self, agent, best: None)
    assert pibt(g, starts, goals, max_steps=60) is None


@pytest.mark.parametrize("seed", range(30))
def test_what_pibt_returns_is_valid_and_it_solves_what_a_joint_search_solves(seed: int) -> None:
    rng = random.Random(seed)
    g = grid(*["".join(rng.choice(".....@") for _ in range(5)) for _ in range(4)])
    cells = [g.cell(i) for i in range(g.height * g.width) if g.is_free(g.cell(i))]
    n = rng.randrange(2, 4)
    ends = rng.sample(cells, 2 * n)
    starts, goals = ends[:n], ends[n:]
    optimum = joint_bfs_makespan(g, starts, goals, 12)
    paths = pibt(g, starts, goals, max_steps=200, seed=seed)
    if optimum is None:
        assert paths is None or not validate(instance(g, starts, goals), paths)
        return
    assert paths is not None, "solvable (brute force), and PIBT with the swap solves these"
    assert not validate(instance(g, starts, goals), paths)
    assert max(len(p) - 1 for p in paths) >= optimum


def test_agents_keep_to_plans_that_meet_no_one() -> None:
    # Plans made in order around each other meet no one: every agent keeps to its plan.
    rng, kept = random.Random(7), 0
    while kept < 12:
        g = grid(*["".join(rng.choice("....@") for _ in range(8)) for _ in range(8)])
        cells = [g.cell(i) for i in range(g.height * g.width) if g.is_free(g.cell(i))]
        ends = rng.sample(cells, 12)
        starts, goals = ends[:6], ends[6:]
        plans = plan_in_order(g, starts, goals, list(range(6)))
        if plans is None:
            continue
        paths = pibt(g, starts, goals, plans=plans, max_steps=200, seed=kept)
        assert paths is not None
        assert [trimmed(p) for p in paths] == [trimmed(p) for p in plans]
        kept += 1


def test_an_agent_off_its_plan_heads_home_and_the_others_make_way() -> None:
    # Agent 1's plan (wait at its start for good) is in agent 0's only way:
    # it leaves it, and both end home.
    g = grid("@@.@@", ".....")
    starts, goals = [(1, 0), (1, 2)], [(1, 4), (1, 2)]
    paths = pibt(g, starts, goals, plans=[None, [(1, 2)]], max_steps=40)
    assert paths is not None and not validate(instance(g, starts, goals), paths)
    assert paths[1] != [(1, 2)] and paths[1][-1] == (1, 2)


def test_no_answer_for_an_unreachable_goal_or_too_few_steps() -> None:
    g = grid(".@.", "...")
    assert pibt(g, [(0, 0)], [(0, 1)], max_steps=10) is None  # a wall
    assert pibt(grid(".@."), [(0, 0)], [(0, 2)], max_steps=10) is None
    assert pibt(g, [(0, 0)], [(0, 2)], max_steps=3) is None  # needs 4
    assert pibt(g, [(0, 0)], [(0, 2)], max_steps=4) == [[(0, 0), (1, 0), (1, 1), (1, 2), (0, 2)]]


def trimmed(path: list[Cell]) -> list[Cell]:
    cells = list(path)
    while len(cells) > 1 and cells[-1] == cells[-2]:
        cells.pop()
    return cells
