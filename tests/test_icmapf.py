"""IC-MAPF: the kit, each tier on an instance that needs it, the information
boundary, and IU counted exactly as the paper defines it."""

from __future__ import annotations

import random
import time

import pytest
from harness.testing import grid, instance

from harness import InformationLedger, SolveContext, plugins
from harness.validate import validate
from harness_icmapf import ICMAPF
from harness_icmapf import agent as agent_module
from harness_icmapf.agent import AgentView
from harness_icmapf.detect import detect


@pytest.mark.harness_kit(solver=ICMAPF)
def test_conformance(harness_check) -> None:  # type: ignore[no-untyped-def]
    harness_check()


def solve(inst, **params):  # type: ignore[no-untyped-def]
    ledger = InformationLedger(inst.agents)
    context = SolveContext(time.monotonic() + 30, 30, 0, ledger)
    output = ICMAPF(**params).solve(inst, context)
    if output.status == "solved":
        assert validate(inst, output.paths) == []
    return output, ledger, context.stats


def by_kind(ledger: InformationLedger) -> dict[str, int]:
    counts: dict[str, int] = {}
    for d in ledger:
        counts[d.kind] = counts.get(d.kind, 0) + d.information_units
    return counts


def test_no_conflict_means_no_information() -> None:
    inst = instance(grid(".....", "....."), [(0, 0), (1, 0)], [(0, 4), (1, 4)])
    output, ledger, stats = solve(inst)
    assert output.status == "solved" and ledger.information_units == 0 and len(ledger) == 0
    assert stats["initial_conflicts"] == 0


def test_yield_steps_aside_for_an_agent_passing_its_goal() -> None:
    # Agent 0 sits at its goal in a corridor; agent 1 must pass through it.
    # Agent 0 is anchored, steps into the pocket above and comes back.
    g = grid("@.@@@", ".....")
    inst = instance(g, [(1, 1), (1, 0)], [(1, 1), (1, 4)])
    output, ledger, stats = solve(inst)
    assert output.status == "solved"
    assert dict(stats["resolved_by_tier"]) == {"yield": 1}
    assert output.paths[0][:3] == [(1, 1), (0, 1), (0, 1)] or (0, 1) in output.paths[0]
    # It was shown agent 1 standing next to it at the rewind time: one other agent's cell.
    assert by_kind(ledger) == {"occupancy": 1}


def test_static_replanning_when_yield_cannot_help() -> None:
    # Two agents swap ends of a ring's top side; both take the top and meet
    # head-on. No parking cell within reach works, but forbidding the conflict
    # cells (a few IU, no path shared) sends one agent round the bottom.
    g = grid("......", ".@@@@.", ".@@@@.", "......")
    inst = instance(g, [(0, 0), (0, 5)], [(0, 5), (0, 0)])
    output, ledger, stats = solve(inst)
    assert output.status == "solved"
    assert dict(stats["resolved_by_tier"]) == {"static": 1}
    assert stats["attempts_by_tier"]["yield"] == 2  # both agents tried to yield first
    assert set(by_kind(ledger)) <= {"occupancy", "static-cells"}
    assert any((1, 0) in p or (2, 0) in p or (1, 5) in p for p in output.paths)  # someone went round


R3 = {"rewind": 3, "window": 3, "lookahead": 3}  # the window the hand counts below assume


def corridor_swap(pocket_column: int):  # type: ignore[no-untyped-def]
    top = "@" * pocket_column + "." + "@" * (8 - pocket_column)
    return instance(grid(top, "........."), [(1, 0), (1, 8)], [(1, 8), (1, 0)])


def test_a_corridor_swap_with_a_far_pocket_needs_dynamic_sharing() -> None:
    # The pocket is three cells from where either agent is at the rewind time:
    # too far to yield, and forbidding cells is not enough; with agent 0's
    # sub-path, the other agent times its dodge into the pocket.
    inst = corridor_swap(3)
    output, ledger, stats = solve(inst, **R3)
    assert output.status == "solved"
    assert dict(stats["resolved_by_tier"]) == {"dynamic": 1}
    assert by_kind(ledger)["dynamic-subpath"] > 0


def test_a_corridor_swap_with_the_pocket_in_the_middle_needs_joint_planning() -> None:
    # Both reach the pocket's cell at t=4: with either agent's plan fixed the
    # other cannot get out of the way in time, so every single-agent tier fails;
    # planned together, one waits a step and the other ducks in.
    inst = corridor_swap(4)
    output, ledger, stats = solve(inst)
    assert output.status == "solved"
    assert dict(stats["resolved_by_tier"]) == {"joint": 1}
    assert stats["deferred"] == 0
    for tier in ("yield", "static", "dynamic"):
        assert stats["attempts_by_tier"][tier] >= 1


def test_a_deadlock_is_broken_by_deferral() -> None:
    # Agent 0 leaves its pocket for a goal deep in the corridor, where agent 1
    # must pass to reach the dead end. By the time they meet, agent 0 cannot get
    # back to the pocket within any repair window: it is deferred (parked in its
    # pocket), agent 1 goes through, and agent 0 is solved in the second phase.
    g = grid("@@@@@@@@@.@@@", ".............")
    inst = instance(g, [(0, 9), (1, 12)], [(1, 1), (1, 0)])
    output, ledger, stats = solve(inst)
    assert output.status == "solved"
    assert stats["deferred"] == 1 and stats["phases"] == 2
    single, _, single_stats = solve(inst, phases=1)
    assert single.status == "unsolved" and single_stats["deferred"] == 1


def test_iu_counted_by_hand_on_the_corridor_swap() -> None:
    # Shortest plans meet at (1,4) at t=4: a vertex conflict. Rewind and window
    # are 3, so the alert covers t=1..7 and a sub-path reaches 3 further, t=1..10.
    inst = corridor_swap(3)
    ledger = solve(inst, **R3)[1]
    static = [d for d in ledger if d.kind == "static-cells"]
    assert static[0].cells() == [(1, 4, -1)]  # the conflict cell: 1 IU
    (subpath,) = [d for d in ledger if d.kind == "dynamic-subpath"]
    assert subpath.information_units == 10  # one IU per (cell, timestep), t = 1..10
    assert [t for _, _, t in subpath.cells()] == list(range(1, 11))
    assert {int(a) for a in subpath.items[:, 0]} == {1} and subpath.recipient == 0  # FFC tie: agent 0 replans


def test_information_boundary(monkeypatch: pytest.MonkeyPatch) -> None:
    """Everything an agent's planner is given about other agents was disclosed to
    that agent through the ledger; an agent view holds nothing else."""
    assert set(AgentView.__dataclass_fields__) == {"grid", "agent", "start", "goal", "plan", "inbox"}
    assert not {"Coordinator", "Occupancy", "detect"} & set(vars(agent_module))
    seen: list[tuple[int, object]] = []
    original = agent_module.Agent.__init__

    def spying_init(self, view, planner):  # type: ignore[no-untyped-def]
        class Spy:
            def plan(self_, g, request, deadline):  # type: ignore[no-untyped-def]
                seen.append((view.agent, request))
                return planner.plan(g, request, deadline)

        original(self, view, Spy())

    monkeypatch.setattr(agent_module.Agent, "__init__", spying_init)
    dataset = plugins.DATASETS.get("builtin")()
    inst = dataset.generated("maze-8-8", 8, 3)
    output, ledger, stats = solve(inst)
    assert output.status == "solved" and ledger.information_units > 0
    for agent, request in seen:
        told = {(int(r), int(c)) for d in ledger.addressed_to(agent) if d.kind != "joint-window" for _, r, c, _ in d.items}
        timed = {((int(r), int(c)), int(t)) for d in ledger.addressed_to(agent) if d.kind == "dynamic-subpath"
                 for _, r, c, t in d.items}  # fmt: skip
        assert {cell for cell, _, _ in request.forbidden} <= told
        assert {step for sub in request.moving for step in sub} <= timed


def test_detection_agrees_with_the_core_validator() -> None:
    from harness.validate import validate as core_validate

    rng = random.Random(4)
    g = grid(*["....."] * 4)
    for _ in range(200):
        cells = [(r, c) for r in range(4) for c in range(5)]
        starts = rng.sample(cells, 3)
        paths = []
        for s in starts:
            path = [s]
            for _ in range(rng.randint(0, 6)):
                r, c = path[-1]
                path.append(rng.choice([n for n in ((r, c), (r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)) if g.is_free(n)]))
            paths.append(path)
        inst = instance(g, [p[0] for p in paths], [p[-1] for p in paths])
        if len(set(inst.goals)) < 3:
            continue
        ours = {(c.time + (1 if c.kind == "edge" else 0), "edge_conflict" if c.kind == "edge" else "collision")
                for c in detect(paths)}  # fmt: skip
        theirs = {(v.timestep, "edge_conflict" if v.kind == "edge_conflict" else "collision")
                  for v in core_validate(inst, paths, limit=1000)}  # fmt: skip
        assert ours == theirs


def test_registered_with_its_planner() -> None:
    assert plugins.SOLVERS.get("icmapf") is ICMAPF
    assert plugins.PLANNERS.get("st-astar").name == "st-astar"
