"""Prioritized planning: the conformance kit, its IU accounting, and its results."""

from __future__ import annotations

from typing import Any

import pytest

from harness import plugins
from harness.errors import HarnessError
from harness.model import sum_of_costs
from harness.testing import Check, Solved, grid, instance
from harness.testing import solve as run_solver
from harness_pp import FirstOrder, PrioritizedPlanning


@pytest.mark.harness_kit(solver=PrioritizedPlanning, params=[{}, {"order": "distance", "restarts": 5}])
def test_conformance(harness_check: Check) -> None:
    harness_check()


def solve(inst: Any, **params: Any) -> Solved:
    return run_solver(PrioritizedPlanning, inst, limit=60, **params)


def test_each_agent_receives_the_paths_before_it_as_reservations() -> None:
    inst = instance(grid(".....", "....."), [(0, 0), (1, 4), (0, 4)], [(0, 4), (1, 0), (1, 2)])
    output, ledger, _ = solve(inst)
    assert output.status == "solved" and output.paths is not None
    lengths = [len(p) for p in output.paths]
    # Agent 0 gets nothing, agent 1 gets agent 0's path, agent 2 gets both: one IU per (cell, t).
    assert [d.information_units for d in ledger] == [0, lengths[0], lengths[0] + lengths[1]]
    assert all(d.kind == "reservation" for d in ledger)
    assert {int(a) for a in ledger.addressed_to(2)[0].items[:, 0]} == {0, 1}


def test_restarts_under_a_new_order_when_the_first_fails() -> None:
    # Scenario order plans agent 0 first straight through the corridor, then agent 1
    # (whose goal is on agent 0's way at the bay) cannot finish; another order works.
    g = grid("@@@.@@@", ".......")
    inst = instance(g, [(1, 0), (1, 6)], [(1, 6), (0, 3)])
    output, ledger, stats = solve(inst)
    assert output.status == "solved" and output.paths is not None
    assert stats["restarts"] >= 1  # scenario order failed
    last = list(ledger)[-2:]  # the order that worked planned agent 1 first
    assert [(d.recipient, d.information_units) for d in last] == [(1, 0), (0, len(output.paths[1]))]
    failing = instance(grid("....."), [(0, 0), (0, 4)], [(0, 4), (0, 0)])  # a swap in a corridor: impossible
    output, ledger, stats = solve(failing, restarts=3)
    assert output.status == "unsolved" and stats["restarts"] == 4 and stats["attempts"] == 4
    assert len(ledger) == 8  # every attempt's disclosures stay on the record


def test_the_distance_order_plans_the_longest_trip_first() -> None:
    inst = instance(grid("......", "......"), [(0, 0), (1, 0)], [(0, 1), (1, 5)])
    output, ledger, _ = solve(inst, order="distance")
    assert output.status == "solved"
    assert [(d.recipient, d.information_units) for d in ledger] == [(1, 0), (0, 6)]


def test_shared_goals_are_proved_infeasible() -> None:
    output, _, _ = solve(instance(grid("...."), [(0, 0), (0, 3)], [(0, 1), (0, 1)]))
    assert output.status == "infeasible" and "share a goal" in output.message


def test_first_ten_agents_of_random_32_scenario_1(movingai: Any) -> None:
    inst = movingai.scenario("random-32-32-20", "random", 1, 10)
    output, ledger, _ = solve(inst)
    assert output.status == "solved" and output.paths is not None
    # 200 is the optimal sum of costs here (pymapf's CBS): prioritized planning is suboptimal.
    assert sum_of_costs(output.paths, inst.goals) >= 200
    assert ledger.information_units == sum(len(output.paths[a]) * (9 - a) for a in range(10))


def test_statistics_and_parameters_are_declared() -> None:
    stats = solve(instance(grid("....."), [(0, 0)], [(0, 4)])).stats
    assert set(stats) == {s.name for s in PrioritizedPlanning.statistics}
    assert PrioritizedPlanning(order="distance").first_order is FirstOrder.DISTANCE
    with pytest.raises(HarnessError, match="^--param restarts=-1: "):
        PrioritizedPlanning(restarts=-1)
    with pytest.raises(HarnessError, match="^--param order=random: "):
        PrioritizedPlanning(order="random")


def test_registered_through_its_entry_point() -> None:
    assert plugins.SOLVERS.get("pp") is PrioritizedPlanning
