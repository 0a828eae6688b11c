"""The joint step (``together.py``): once too many agents are deferred, every
agent steps at once; what each agent handed a new path is told is counted
from everyone's final paths by the brute force of ``test_guided``."""

from __future__ import annotations

from typing import Any

import pytest
from test_guided import stated, true_state

from harness.model import Cell
from harness.testing import grid, instance
from harness.testing import solve as run_solver
from harness.validate import validate
from harness_icmapf import ICMAPF
from harness_icmapf import coordinator as coordinator_module
from harness_icmapf import together as together_module
from harness_icmapf.detect import rest_time
from harness_icmapf.together import JOINT_STEP_KIND

PAPER = {"tiers": "yield,static,dynamic,joint"}


def solve(inst: Any, **params: Any) -> Any:
    return run_solver(ICMAPF, inst, **params)


def plans_before_the_step(monkeypatch: pytest.MonkeyPatch) -> list[list[list[Cell]]]:
    """Every plan (deferred agents parked at their starts) as the joint step began, per run."""
    seen: list[list[list[Cell]]] = []
    original = coordinator_module.move_together

    def spy(grid: Any, occupancy: Any, *args: Any) -> Any:
        seen.append([list(p) for p in occupancy.paths])
        return original(grid, occupancy, *args)

    monkeypatch.setattr(coordinator_module, "move_together", spy)
    return seen


def check_told(inst: Any, paths: list[list[Cell]], ledger: Any, before: list[list[Cell]]) -> int:
    """Each joint-step disclosure names exactly what its path steps around among
    the final paths, all true states; agents told nothing keep their plans.
    Returns how many agents were told."""
    finals = [list(p) for p in paths]
    told = {d.recipient: d for d in ledger if d.kind == JOINT_STEP_KIND}
    for agent, path in enumerate(finals):
        others = {b: p for b, p in enumerate(finals) if b != agent}
        if agent in told:
            items = {tuple(map(int, item)) for item in told[agent].items}
            assert told[agent].at == 0 and items == stated(inst.grid, path, others)
            assert all(true_state(others, item) for item in items)
        else:  # its plan, or a new path that steps around no one
            kept = path[: rest_time(path) + 1] == before[agent][: rest_time(before[agent]) + 1]
            assert kept or not stated(inst.grid, path, others)
    return len(told)


def test_past_the_share_of_deferred_agents_every_agent_steps_at_once(monkeypatch: pytest.MonkeyPatch) -> None:
    # The deadlock of test_icmapf.test_a_deadlock_is_broken_by_deferral: under the paper's
    # tiers agent 0 is deferred to its pocket; with any deferral past the share, the joint
    # step brings both home at once in phase 1, and agent 1 (on its plan) keeps it.
    g = grid("@@@@@@@@@.@@@", ".............")
    inst = instance(g, [(0, 9), (1, 12)], [(1, 1), (1, 0)])
    before = plans_before_the_step(monkeypatch)
    output, ledger, stats = solve(inst, together_share=0.0, **PAPER)
    assert output.status == "solved" and not validate(inst, output.paths)
    assert stats["deferred"] == 1 and stats["phases"] == 1 and stats["moved_together"] >= 1
    assert len(before) == 1 and 0 < check_told(inst, output.paths, ledger, before[0]) <= stats["moved_together"]


def test_when_pibt_does_not_bring_everyone_home_the_repairs_go_on(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(together_module, "pibt", lambda *args, **kwargs: None)
    g = grid("@@@@@@@@@.@@@", ".............")
    inst = instance(g, [(0, 9), (1, 12)], [(1, 1), (1, 0)])
    output, ledger, stats = solve(inst, together_share=0.0, **PAPER)
    assert output.status == "solved" and not validate(inst, output.paths)
    assert stats["moved_together"] == 0 and stats["phases"] == 2  # guided re-entry, as without the step
    assert all(d.kind != JOINT_STEP_KIND for d in ledger)


def test_below_the_share_deferred_agents_re_enter_guided() -> None:
    g = grid("@@@@@@@@@.@@@", ".............")
    inst = instance(g, [(0, 9), (1, 12)], [(1, 1), (1, 0)])
    output, ledger, stats = solve(inst, together_share=0.5, **PAPER)  # 1 of 2 deferred: not past half
    assert output.status == "solved" and stats["moved_together"] == 0 and stats["phases"] == 2
    assert all(d.kind != JOINT_STEP_KIND for d in ledger)


def test_the_joint_step_on_a_benchmark_map_tells_each_agent_what_its_path_steps_around(
    monkeypatch: pytest.MonkeyPatch, movingai: Any
) -> None:
    """The warehouse at 48 agents (generated seed 4: one deferral), stepping together at the
    first deferral: valid, and every disclosure as the brute force counts it."""
    inst = movingai.generated("warehouse-10-20-10-2-1", 48, 4)
    before = plans_before_the_step(monkeypatch)
    output, ledger, stats = solve(inst, together_share=0.0)
    assert output.status == "solved" and not validate(inst, output.paths)
    assert len(before) == 1 and stats["moved_together"] > 0
    assert 0 < check_told(inst, output.paths, ledger, before[0]) <= stats["moved_together"]
