from __future__ import annotations

from collections.abc import Sequence

from harness.model import Instance, Path, arrival_time, costs, makespan, sum_of_costs
from harness.testing import grid, instance
from harness.validate import validate

CORRIDOR = grid(".....", "..@..")


def kinds(inst: Instance, paths: Sequence[Path]) -> list[str]:
    return [v.kind for v in validate(inst, paths)]


def test_cost_is_last_arrival_at_goal() -> None:
    # Reaches the goal at t=1, leaves, comes back at t=3: its cost is 3.
    path = [(0, 0), (0, 1), (0, 2), (0, 1), (0, 1)]
    assert arrival_time(path, (0, 1)) == 3
    assert arrival_time([(0, 1)], (0, 1)) == 0
    assert arrival_time(path, (0, 4)) is None
    paths = [path, [(0, 4), (0, 3)]]
    assert costs(paths, [(0, 1), (0, 3)]) == [3, 1]
    assert sum_of_costs(paths, [(0, 1), (0, 3)]) == 4
    assert makespan(paths, [(0, 1), (0, 3)]) == 3


def test_valid_solution_has_no_violations() -> None:
    inst = instance(CORRIDOR, [(0, 0), (0, 4)], [(0, 4), (1, 4)])
    paths = [[(0, 0), (0, 1), (0, 2), (0, 3), (0, 4)], [(0, 4), (1, 4)]]
    assert validate(inst, paths) == []


def test_wrong_start_and_goal() -> None:
    inst = instance(CORRIDOR, [(0, 0)], [(0, 2)])
    assert kinds(inst, [[(0, 1), (0, 2)]]) == ["wrong_start"]
    assert kinds(inst, [[(0, 0), (0, 1)]]) == ["wrong_goal"]
    assert kinds(inst, [[]]) == ["empty_path"]
    assert kinds(inst, [[(0, 0)], [(0, 0)]]) == ["wrong_agent_count"]


def test_teleport_obstacle_and_bounds() -> None:
    inst = instance(CORRIDOR, [(0, 0)], [(0, 3)])
    assert kinds(inst, [[(0, 0), (0, 1), (0, 3)]]) == ["teleport"]
    assert kinds(inst, [[(0, 0), (1, 1), (0, 2), (0, 3)]]) == ["teleport", "teleport"]
    bad = validate(instance(CORRIDOR, [(1, 1)], [(1, 2)]), [[(1, 1), (1, 2)]])
    assert [(v.kind, v.agent, v.timestep, v.cells) for v in bad] == [("obstacle", 0, 1, ((1, 2),))]
    out = instance(CORRIDOR, [(0, 0)], [(0, 0)])
    assert kinds(out, [[(0, 0), (-1, 0), (0, 0)]]) == ["out_of_bounds"]


def test_vertex_conflict_names_agents_time_and_cell() -> None:
    inst = instance(CORRIDOR, [(0, 0), (0, 2)], [(0, 2), (0, 0)])
    paths = [[(0, 0), (0, 1), (0, 2)], [(0, 2), (0, 1), (0, 0)]]
    (v,) = validate(inst, paths)
    assert (v.kind, v.agent, v.other, v.timestep, v.cells) == ("vertex_conflict", 0, 1, 1, ((0, 1),))


def test_edge_conflict_is_a_swap() -> None:
    inst = instance(CORRIDOR, [(0, 1), (0, 2)], [(0, 2), (0, 1)])
    (v,) = validate(inst, [[(0, 1), (0, 2)], [(0, 2), (0, 1)]])
    assert (v.kind, v.agent, v.other, v.timestep) == ("edge_conflict", 0, 1, 1)
    # Following (not swapping) is fine.
    follow = instance(CORRIDOR, [(0, 1), (0, 2)], [(0, 2), (0, 3)])
    assert validate(follow, [[(0, 1), (0, 2)], [(0, 2), (0, 3)]]) == []


def test_stay_at_target_agent_keeps_its_goal() -> None:
    # Agent 0 finishes at (0,2) at t=2; agent 1 passes through (0,2) at t=3.
    # Legal if agents disappeared at their targets; a conflict under stay-at-target.
    inst = instance(CORRIDOR, [(0, 0), (0, 4)], [(0, 2), (0, 0)])
    paths = [[(0, 0), (0, 1), (0, 2)], [(0, 4), (0, 4), (0, 3), (0, 2), (0, 1), (0, 0)]]
    (v,) = validate(inst, paths)[:1]
    assert (v.kind, v.agent, v.other, v.timestep, v.cells) == ("target_conflict", 0, 1, 3, ((0, 2),))


def test_passing_a_goal_before_its_agent_arrives_is_fine() -> None:
    inst = instance(CORRIDOR, [(1, 0), (0, 0)], [(0, 1), (0, 3)])
    paths = [[(1, 0), (1, 0), (0, 0), (0, 1)], [(0, 0), (0, 1), (0, 2), (0, 3)]]
    assert validate(inst, paths) == []


def test_limit_caps_the_list() -> None:
    inst = instance(CORRIDOR, [(0, 0)], [(0, 4)])
    path = [(0, 0)] + [(0, 4), (0, 0)] * 10 + [(0, 4)]
    assert len(validate(inst, [path], limit=3)) == 3
