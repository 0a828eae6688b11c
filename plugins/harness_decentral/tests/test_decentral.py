"""fov-astar: the conformance kit, its local rules on hand-made cases, and its IU (the view only)."""

from __future__ import annotations

from typing import Any

import pytest

from harness import plugins
from harness.errors import HarnessError
from harness.testing import Check, Solved, grid, instance
from harness.testing import solve as run_solver
from harness.validate import validate
from harness_decentral import FovAStar, FovAStarSolver


@pytest.mark.harness_kit(
    solver=FovAStarSolver, params=[{}, {"radius": 2, "patience": 1}, {"collisions": "lowest-index"}]
)
def test_conformance(harness_check: Check) -> None:
    harness_check()


def solve(inst: Any, **params: Any) -> Solved:
    return run_solver(FovAStarSolver, inst, limit=60, **params)


def in_view(paths: list[list[tuple[int, int]]], radius: int, steps: int) -> int:
    """Brute force: other agents inside each agent's (2r+1) box, per agent, per step acted on."""
    return sum(
        1
        for t in range(steps)
        for i, mine in enumerate(paths)
        for j, theirs in enumerate(paths)
        if i != j and max(abs(mine[t][0] - theirs[t][0]), abs(mine[t][1] - theirs[t][1])) <= radius
    )


# A plus-shaped crossing: agent 0 comes down, agent 1 from the left, both through the centre.
PLUS = grid("@.@", "...", "@.@")


def test_after_a_collision_the_lower_index_goes_first() -> None:
    output, _, stats = solve(instance(PLUS, [(0, 1), (1, 0)], [(2, 1), (1, 2)]))
    assert output.status == "solved" and stats["steps"] == 5
    # t=0 both enter the centre and are sent back; t=1 agent 1 yields; t=2 it waits for the cell to clear.
    assert output.paths == [
        [(0, 1), (0, 1), (1, 1), (2, 1), (2, 1), (2, 1)],
        [(1, 0), (1, 0), (1, 0), (1, 0), (1, 1), (1, 2)],
    ]
    swapped, _, _ = solve(instance(PLUS, [(1, 0), (0, 1)], [(1, 2), (2, 1)]))  # now the one from the left goes first
    assert swapped.paths == [
        [(1, 0), (1, 0), (1, 1), (1, 2), (1, 2), (1, 2)],
        [(0, 1), (0, 1), (0, 1), (0, 1), (1, 1), (2, 1)],
    ]


def test_under_pogemas_rule_the_engine_lets_the_lower_index_through_at_once() -> None:
    output, _, stats = solve(instance(PLUS, [(0, 1), (1, 0)], [(2, 1), (1, 2)]), collisions="lowest-index")
    assert output.status == "solved" and stats["steps"] == 4
    assert output.paths == [[(0, 1), (1, 1), (2, 1), (2, 1), (2, 1)], [(1, 0), (1, 0), (1, 0), (1, 1), (1, 2)]]


def test_the_higher_index_makes_way_head_on_in_a_corridor() -> None:
    bay = grid("@@@@@.@", ".......")
    inst = instance(bay, [(1, 0), (1, 6)], [(1, 6), (1, 0)])
    output, _, _ = solve(inst)
    assert output.status == "solved" and output.paths is not None
    assert validate(inst, output.paths) == []
    assert (0, 5) in output.paths[1] and (0, 5) not in output.paths[0]  # agent 1 steps into the bay
    columns = [col for _, col in output.paths[0]]
    assert columns == sorted(columns)  # agent 0 never turns back
    assert output.paths[0].index((1, 6)) < output.paths[1].index((1, 0))


def test_it_plans_around_an_agent_parked_on_its_goal_after_waiting_patience_steps() -> None:
    inst = instance(grid("...", "...", "..."), [(1, 1), (1, 0)], [(1, 1), (1, 2)])
    for patience in (1, 3):
        output, _, _ = solve(inst, patience=patience)
        assert output.status == "solved" and output.paths is not None
        path = output.paths[1]
        assert path[: patience + 1] == [(1, 0)] * (patience + 1) and path[patience + 1] != (1, 0)
        assert (1, 1) not in path and len(path) == patience + 1 + 4  # the detour: 4 moves round the centre


def test_an_agent_parked_in_a_corridor_keeps_the_others_out_and_the_run_is_unsolved() -> None:
    inst = instance(grid("....."), [(0, 2), (0, 0)], [(0, 2), (0, 4)])
    output, ledger, stats = solve(inst, max_steps=20)
    assert output.status == "unsolved" and stats["steps"] == 20
    assert "after 20 steps" in output.message


def test_its_information_is_what_the_agents_see_and_nothing_else(movingai: Any) -> None:
    inst = movingai.scenario("random-32-32-20", "random", 1, 16)
    for radius in (2, 4):
        output, ledger, stats = solve(inst, radius=radius)
        assert output.status == "solved" and output.paths is not None
        assert validate(inst, output.paths) == []
        assert {d.kind for d in ledger} == {"fov"}
        expected = in_view(output.paths, radius, stats["steps"])
        assert ledger.information_units == stats["fov_sensed"] == expected > 0


def test_the_seed_orders_ties_and_the_same_seed_repeats_the_run(movingai: Any) -> None:
    inst = movingai.scenario("random-32-32-20", "random", 1, 32)
    runs = [run_solver(FovAStarSolver, inst, limit=60, seed=seed).output.paths for seed in (0, 0, 1)]
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]  # equally short moves are taken in another order


def test_registered_and_parameters_checked() -> None:
    assert plugins.SOLVERS.get("fov-astar") is FovAStarSolver
    assert plugins.POLICIES.get("fov-astar") is FovAStar
    assert set(FovAStarSolver.parameters) == {"max_steps", "collisions", "radius", "patience"}
    with pytest.raises(HarnessError, match="^--param radius=1: "):
        FovAStarSolver(radius=1)
    with pytest.raises(HarnessError, match="^--param patience=0: "):
        FovAStarSolver(patience=0)
