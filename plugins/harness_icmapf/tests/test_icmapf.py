"""IC-MAPF: the kit, each tier on an instance that needs it, the information
boundary, IU counted exactly as the paper defines it, and the typed pieces the
solver is built from (the tier table, the settings)."""

from __future__ import annotations

import dataclasses
import random
from dataclasses import fields
from typing import Any

import pytest

from harness import InformationLedger, Instance, Planner, PlanRequest, plugins
from harness.errors import HarnessError
from harness.model import Cell, GridMap
from harness.testing import Check, Solved, grid, instance, undisclosed
from harness.testing import solve as run_solver
from harness.validate import validate
from harness_icmapf import ICMAPF, TIER_ORDER, TIERS
from harness_icmapf import agent as agent_module
from harness_icmapf.agent import Agent, AgentView, Alert
from harness_icmapf.coordinator import StandIn
from harness_icmapf.detect import Occupancy, Passing, detect, rest_time
from harness_icmapf.planner import SpaceTimeAStar
from harness_icmapf.repair import draft
from harness_icmapf.settings import Policy, Reentry, Settings
from harness_icmapf.tiers import (
    DEFAULT_TIERS,
    DynamicTier,
    JointTier,
    Repair,
    StaticTier,
    Told,
    WaitTier,
    YieldTier,
    parse_tiers,
)

# Defaults, and every non-default choice at once: tiers reordered without yield.
KIT_PARAMS = [
    {},
    {"tiers": "static,dynamic,joint", "policy": "farthest", "reenter": "after", "try_other": False},
    {"tiers": "yield,static,dynamic,joint", "planner": "st-astar"},  # the paper's order, no traffic rules
]
#: The paper's escalation (S4.0 to S4.3), for the tests of one tier at a time.
PAPER = {"tiers": "yield,static,dynamic,joint"}


@pytest.mark.harness_kit(solver=ICMAPF, params=KIT_PARAMS)
def test_conformance(harness_check: Check) -> None:
    harness_check()


def solve(inst: Instance, **params: Any) -> Solved:
    return run_solver(ICMAPF, inst, **params)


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
    output, ledger, stats = solve(inst, **PAPER)
    assert output.status == "solved"
    assert dict(stats["resolved_by_tier"]) == {"yield": 1}
    assert output.paths[0][:3] == [(1, 1), (0, 1), (0, 1)] or (0, 1) in output.paths[0]
    # It was shown agent 1 standing next to it at the rewind time (one other agent's cell), and the
    # conflict cell with agent 1's state there at the conflict time: 2 IU.
    assert by_kind(ledger) == {"occupancy": 2}


def test_static_replanning_when_yield_cannot_help() -> None:
    # Two agents swap ends of a ring's top side; both take the top and meet
    # head-on. No parking cell within reach works, but forbidding the conflict
    # cells (a few IU, no path shared) sends one agent round the bottom.
    # (No traffic rules: under them the agent going west would take the bottom from the start.)
    g = grid("......", ".@@@@.", ".@@@@.", "......")
    inst = instance(g, [(0, 0), (0, 5)], [(0, 5), (0, 0)])
    output, ledger, stats = solve(inst, **PAPER, planner="st-astar")
    assert output.status == "solved"
    assert dict(stats["resolved_by_tier"]) == {"static": 1}
    assert stats["attempts_by_tier"]["yield"] == 2  # both agents tried to yield first
    # Each yield was rehearsed on a stand-in and failed there, so neither agent was told the occupancy.
    assert set(by_kind(ledger)) == {"static-cells"}
    assert any((1, 0) in p or (2, 0) in p or (1, 5) in p for p in output.paths)  # someone went round


R3 = {"rewind": 3, "window": 3, "lookahead": 3, **PAPER}  # the window the hand counts below assume


def corridor_swap(pocket_column: int) -> Instance:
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


def test_dynamic_sharing_over_its_budget_is_not_sent() -> None:
    # The far-pocket swap again, with no sub-path state allowed: S4.2 rehearses a share that
    # would work, but it is over the budget, so no sub-path is disclosed and a later tier resolves it.
    output, ledger, stats = solve(corridor_swap(3), **R3, dynamic_budget=0)
    assert output.status == "solved"
    assert stats["attempts_by_tier"]["dynamic"] >= 1 and "dynamic" not in stats["resolved_by_tier"]
    assert "dynamic-subpath" not in by_kind(ledger)


def test_a_corridor_swap_with_the_pocket_in_the_middle_needs_joint_planning() -> None:
    # Both reach the pocket's cell at t=4: with either agent's plan fixed the
    # other cannot get out of the way in time, so every single-agent tier fails;
    # planned together, one waits a step and the other ducks in.
    inst = corridor_swap(4)
    output, ledger, stats = solve(inst, **PAPER)
    assert output.status == "solved"
    assert dict(stats["resolved_by_tier"]) == {"joint": 1}
    assert stats["deferred"] == 0
    for tier in ("yield", "static", "dynamic"):
        assert stats["attempts_by_tier"][tier] >= 1


def test_a_deadlock_is_broken_by_deferral() -> None:
    # Agent 0 leaves its pocket for a goal deep in the corridor, where agent 1
    # must pass to reach the dead end. Under the paper's tiers, by the time they meet, agent 0
    # cannot get back to the pocket within any repair window: it is deferred (parked in its
    # pocket), agent 1 goes through, and agent 0 is solved in the second phase.
    g = grid("@@@@@@@@@.@@@", ".............")
    inst = instance(g, [(0, 9), (1, 12)], [(1, 1), (1, 0)])
    output, ledger, stats = solve(inst, **PAPER)
    assert output.status == "solved"
    assert stats["deferred"] == 1 and stats["phases"] == 2
    single, _, single_stats = solve(inst, phases=1, reenter="start", **PAPER)
    assert single.status == "unsolved" and single_stats["deferred"] == 1
    # guided (the default) adds final phases for what the last phase could not settle, as
    # start-last-after and when-clear do; the first re-enters it once the others rest:
    # makespan spent instead of information.
    late, _, late_stats = solve(inst, phases=1, **PAPER)
    assert late.status == "solved" and late_stats["phases"] == 2
    assert len(late.paths[0]) > len(output.paths[0])
    # The default tiers need no deferral: agent 0 holds in its pocket and arrives after agent 1
    # has passed its goal, told that one state; the makespan is agent 1's shortest plan's.
    waited, ledger, stats = solve(inst)
    assert waited.status == "solved" and stats["deferred"] == 0 and stats["phases"] == 1
    assert [(d.recipient, d.kind, d.items.tolist()) for d in ledger] == [(0, "wait", [[1, 1, 1, 11]])]
    assert [len(p) for p in waited.paths] == [13, 13]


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
    seen: list[tuple[int, PlanRequest]] = []
    original = agent_module.Agent.__init__

    def spying_init(self: Agent, view: AgentView, planner: Planner) -> None:
        class Spy(Planner):
            def plan(self_, g: GridMap, request: PlanRequest, deadline: float | None) -> list[Cell] | None:
                seen.append((view.agent, request))
                return planner.plan(g, request, deadline)

        original(self, view, Spy())

    monkeypatch.setattr(agent_module.Agent, "__init__", spying_init)
    dataset = plugins.DATASETS.get("builtin")()
    inst = dataset.generated("maze-8-8", 8, 3)
    output, ledger, stats = solve(inst)
    assert output.status == "solved" and ledger.information_units > 0
    assert seen and not undisclosed(seen, ledger)


def test_detection_agrees_with_the_core_validator() -> None:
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
                path.append(
                    rng.choice([n for n in ((r, c), (r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)) if g.is_free(n)])
                )
            paths.append(path)
        inst = instance(g, [p[0] for p in paths], [p[-1] for p in paths])
        if len(set(inst.goals)) < 3:
            continue
        ours = {(c.time + (c.kind == "edge"), "edge" if c.kind == "edge" else "vertex") for c in detect(paths)}
        theirs = {
            (v.timestep, "edge" if v.kind == "edge_conflict" else "vertex") for v in validate(inst, paths, limit=1000)
        }
        assert ours == theirs


def test_registered_with_its_planner() -> None:
    assert plugins.SOLVERS.get("icmapf") is ICMAPF
    assert plugins.PLANNERS.get("st-astar").name == "st-astar"


# --- the typed pieces ----------------------------------------------------------------------


def test_the_tier_table_is_in_escalation_order() -> None:
    assert TIER_ORDER == ("wait", "yield", "static", "dynamic", "joint")
    assert [type(t) for t in TIERS] == [WaitTier, YieldTier, StaticTier, DynamicTier, JointTier]
    assert sorted(DEFAULT_TIERS) == sorted(TIER_ORDER)
    assert tuple(t.name for t in TIERS) == TIER_ORDER
    assert len({t.kind for t in TIERS}) == len(TIERS)  # each tier's IU can be told apart in the ledger
    assert [t.name for t in TIERS if t.prefers_anchored] == ["yield"]
    (resolved,) = [s for s in ICMAPF.statistics if s.name == "resolved_by_tier"]
    assert resolved.breakdown and resolved.order == TIER_ORDER


def test_the_tiers_parameter_is_parsed_into_the_table_when_the_solver_is_built() -> None:
    assert parse_tiers(" joint, static ") == (TIERS[4], TIERS[2])
    assert tuple(t.name for t in ICMAPF().settings.tiers) == DEFAULT_TIERS
    assert [t.name for t in ICMAPF(tiers="dynamic,yield").settings.tiers] == ["dynamic", "yield"]


@pytest.mark.parametrize("value", ["yield,hover", ",", ""])
def test_an_unknown_tier_is_refused_before_any_run(value: str) -> None:
    message = f"--param tiers={value}: tiers are wait, yield, static, dynamic, joint"
    with pytest.raises(HarnessError, match=f"^{message}$"):
        ICMAPF(tiers=value)


@pytest.mark.parametrize(
    ("params", "named"),
    [
        ({"planner": "no-such-planner"}, "planner=no-such-planner"),
        ({"phases": 0}, "phases=0"),
        ({"joint_agents": 1}, "joint_agents=1"),
        ({"rewind": -1}, "rewind=-1"),
        ({"policy": "nearest"}, "policy=nearest"),
    ],
)
def test_bad_parameters_are_refused_when_the_solver_is_built(params: dict[str, Any], named: str) -> None:
    with pytest.raises(HarnessError, match=f"^--param {named}: "):
        ICMAPF(**params)


def test_settings_are_built_by_field_name_from_the_parameters() -> None:
    # the planner and where agents run (transport, agent_nodes) are not coordination settings
    assert {f.name for f in fields(Settings)} == set(ICMAPF.parameters) - {"planner", "transport", "agent_nodes"}
    solver = ICMAPF(rewind=5, joint_budget=7, policy="farthest", reenter="after", try_other=False)
    settings = Settings.from_params(solver.params)
    assert settings == solver.settings
    assert (settings.rewind, settings.window, settings.joint_budget, settings.try_other) == (5, 2, 7, False)
    assert settings.policy is Policy.FARTHEST_FROM_GOAL and settings.reenter is Reentry.AFTER_OTHERS


def test_the_longest_wait_grows_with_the_plans_made_alone() -> None:
    settings = ICMAPF().settings  # max_wait 12, wait_share 0.16
    assert settings.for_plans_alone(50).max_wait == 12  # 8 is less than the floor
    assert settings.for_plans_alone(200).max_wait == 32
    assert settings.for_plans_alone(200) == dataclasses.replace(settings, max_wait=32)
    assert ICMAPF(wait_share=0.0).settings.for_plans_alone(1000).max_wait == 12


def test_every_statistic_written_is_declared() -> None:
    inst = corridor_swap(4)  # goes all the way to the joint tier
    stats = solve(inst, **PAPER).stats
    over_ros = {"alerts_heard", "iu_heard"}  # written only with transport=ros (tests/test_distributed.py)
    assert set(stats) == {s.name for s in ICMAPF.statistics} - over_ros
    assert set(stats["resolved_by_tier"]) | set(stats["attempts_by_tier"]) <= set(TIER_ORDER)


class Workspace:
    """Only what the ``Workspace`` protocol lists, around hand-made plans: a tier
    that needed anything else from the coordinator would fail here."""

    def __init__(self, inst: Instance, **params: Any) -> None:
        self.instance, self.grid = inst, inst.grid
        self.settings = ICMAPF(**params).settings
        self.ledger = InformationLedger(inst.agents)
        planner = SpaceTimeAStar()
        self.agents = [
            Agent(AgentView(inst.grid, a, s, g), planner) for a, (s, g) in enumerate(zip(inst.starts, inst.goals))
        ]
        for agent in self.agents:
            agent.view.plan = agent.plan_alone() or []
        self.occupancy = Occupancy([a.view.plan for a in self.agents])
        self.deferred: set[int] = set()
        self.deadline = float("inf")
        self.committed: list[int] = []

    def disclose(self, agent: int, kind: str, items: Any) -> Any:
        return self.ledger.disclose(agent, kind, items)

    def commit(self, agent: int, path: list[Cell]) -> None:
        self.occupancy.replace(agent, path)
        self.agents[agent].view.plan = list(path)
        self.committed.append(agent)

    def check_end(self, agent: int, candidate: list[Cell], end: int, old: list[Cell] | None = None) -> int:
        before = old if old is not None else self.occupancy.paths[agent]
        return end + max(0, len(candidate) - len(before)) + self.settings.lookahead

    def standin(self, agent: int, latest: int | None = None) -> Agent:
        view = self.agents[agent].view
        return StandIn(AgentView(self.grid, agent, view.start, view.goal, list(view.plan)), SpaceTimeAStar(), latest)


def test_a_bounded_rehearsal_plans_what_the_agent_would_or_nothing() -> None:
    # A stand-in searching no later than `latest` must return the agent's own (unbounded) replan
    # whenever that one arrives by then, and nothing otherwise: the bound only cuts the search
    # short, so what the coordinator rehearses is what the agent, told the same, plans.
    rng = random.Random(5)
    g = grid(*["......", ".@@.@.", ".@....", "...@@.", ".@....", "...@.."], name="bounded")
    free = [(r, c) for r in range(6) for c in range(6) if g.is_free((r, c))]
    compared = {"equal": 0, "none": 0}
    for _ in range(60):
        start, goal = rng.sample(free, 2)
        view = AgentView(g, 0, start, goal)
        agent = Agent(view, SpaceTimeAStar())
        view.plan = agent.plan_alone()
        cells = [(1, *rng.choice(free), rng.randrange(-1, 12)) for _ in range(rng.randrange(1, 5))]
        alert = Alert(
            rewind_to=0, window_end=len(view.plan) - 1, to_goal=True, static=(draft(0, "static-cells", cells),)
        )
        alone = agent.replan(alert)
        for latest in range(0, 16, 3):
            rehearsed = StandIn(AgentView(g, 0, start, goal, list(view.plan)), SpaceTimeAStar(), latest).replan(alert)
            if alone is not None and len(alone) - 1 <= latest:
                assert rehearsed == alone
                compared["equal"] += 1
            else:
                assert rehearsed is None
                compared["none"] += 1
    assert min(compared.values()) > 20  # both cases were met


def meets_moving(occupancy: Occupancy, agent: int, alone: list[Cell], begin: int) -> bool:
    """Whether ``alone`` started at ``begin`` collides with an agent on the move (re-simulated)."""
    path = [alone[0]] * begin + alone
    found = occupancy.iter_collisions(agent, path, 0, len(path) + occupancy.horizon())
    return any(t < rest_time(occupancy.paths[other]) for t, _, other in found)


def test_the_first_clear_start_is_the_one_re_simulation_finds() -> None:
    # Passing.first_clear against trying every start in turn with the occupancy's own
    # re-simulation (collisions with agents on the move; resting ones do not count), on random
    # plans of random agents on an open grid.
    rng = random.Random(11)
    g = grid(*["......"] * 6, name="clear")
    free = [(r, c) for r in range(6) for c in range(6)]
    planner = SpaceTimeAStar()
    compared = {"clear": 0, "never": 0}
    for _ in range(80):
        cells = rng.sample(free, 10)
        paths = [Agent(AgentView(g, a, cells[2 * a], cells[2 * a + 1]), planner).plan_alone() for a in range(4)]
        paths = [[*[p[0]] * rng.randrange(4), *p] for p in paths]  # some start late
        occupancy = Occupancy([*paths, [cells[8]]])  # agent 4 parked at its start
        alone = Agent(AgentView(g, 4, cells[8], cells[9]), planner).plan_alone()
        last = occupancy.horizon()
        expected = next((b for b in range(last + 1) if not meets_moving(occupancy, 4, alone, b)), None)
        assert Passing(occupancy).first_clear(alone, last) == expected
        compared["never" if expected is None else "clear"] += 1
    assert min(compared.values()) >= 5  # both outcomes were met


def test_a_tier_works_from_what_it_is_passed_alone() -> None:
    assert all(vars(tier) == {} for tier in TIERS)  # no state of their own, no coordinator to reach into
    inst = instance(grid("......", ".@@@@.", ".@@@@.", "......"), [(0, 0), (0, 5)], [(0, 5), (0, 0)])
    workspace = Workspace(inst)
    (conflict, *_) = detect(workspace.occupancy.paths)
    repair = Repair(
        agent=0, conflict=conflict, scale=1, rewind_to=max(0, conflict.time - 2), window_end=conflict.time + 2
    )
    told = Told()
    assert StaticTier().try_repair(repair, told, workspace)
    assert workspace.committed == [0] and detect(workspace.occupancy.paths) == []
    # What the agent was told is recorded for the tiers after it: the conflict cells, disclosed once.
    assert told.conflict_cells is not None and list(workspace.ledger)[0] is told.conflict_cells
    # A swap: the one cell agent 0 was about to move into, where agent 1 is then (1 IU).
    assert conflict.kind == "edge" and told.conflict_cells.information_units == 1
    assert told.conflict_cells.cells()[0][:2] in conflict.cells
    # Told all at once: the conflict cells, and at most one more disclosure of the cells the rehearsal added.
    assert len(list(workspace.ledger)) <= 2 and {d.recipient for d in workspace.ledger} == {0}


def test_the_dynamic_tier_reuses_the_conflict_cells_it_is_told_were_sent() -> None:
    workspace = Workspace(corridor_swap(3), **R3)
    (conflict, *_) = detect(workspace.occupancy.paths)
    repair = Repair(agent=0, conflict=conflict, scale=1, rewind_to=conflict.time - 3, window_end=conflict.time + 3)
    told = Told(conflict_cells=workspace.disclose(0, "static-cells", [(1, *conflict.cells[0], -1)]))
    assert DynamicTier().try_repair(repair, told, workspace)
    assert [d.kind for d in workspace.ledger] == ["static-cells", "dynamic-subpath"]
    assert told.subpaths == list(workspace.ledger)[1:] and told.shown_until == {1: conflict.time + 3 + 3}


def test_the_boundary_check_names_what_was_never_disclosed() -> None:
    from harness import PlanRequest

    ledger = InformationLedger(2)
    ledger.disclose(0, "static-cells", [(1, 2, 3, -1)])
    ledger.disclose(0, "dynamic-subpath", [(1, 4, 4, 5)])
    told = PlanRequest((0, 0), 0, (1, 1), forbidden=(((2, 3), 0, None),), moving=((((4, 4), 5),),))
    assert undisclosed([(0, told)], ledger) == []
    untold = PlanRequest((0, 0), 0, (1, 1), forbidden=(((2, 2), 0, None),), moving=((((4, 4), 6),),))
    assert undisclosed([(0, untold), (1, told)], ledger) == [
        "agent 0: forbidden (2, 2) never disclosed",
        "agent 0: moving state ((4, 4), 6) never disclosed",
        "agent 1: forbidden (2, 3) never disclosed",
        "agent 1: moving state ((4, 4), 5) never disclosed",
    ]


# --- cheap repairs first, and what a repair that fails discloses (nothing) -------------------


def test_a_crossing_is_resolved_by_one_wait_for_one_iu() -> None:
    # Two agents cross the centre of an open 5x5 grid at the same timestep. Holding one of them
    # a step before the centre resolves it; the agent is told the centre cell only: 1 IU.
    inst = instance(grid(*["....."] * 5), [(2, 0), (0, 2)], [(2, 4), (4, 2)])
    alone, _, _ = solve(inst, tiers="static")  # the plans the agents make alone, unrepaired where possible
    output, ledger, stats = solve(inst)
    assert output.status == "solved" and stats["initial_conflicts"] == 1
    assert dict(stats["resolved_by_tier"]) == {"wait": 1}
    assert by_kind(ledger) == {"wait": 1}
    (alert,) = list(ledger)
    assert alert.cells() == [(2, 2, 2)]  # the other agent's state at the conflict: the centre at t=2
    waiter = alert.recipient
    path = output.paths[waiter]
    assert len(path) == 6  # one timestep longer than its shortest path
    assert any(path[t] == path[t + 1] for t in range(2))  # it held its cell once before the centre


def test_one_late_arrival_lets_every_pass_through_the_goal_go_first_for_one_iu() -> None:
    # Agent 0 comes down a dead-end entrance and rests at (1, 5), in a one-cell corridor that
    # agents 1 and 2 (one behind the other) pass through at t=4 and t=5. Neither can go round
    # and the corridor is no place to wait: agent 0 holds at its start instead and arrives after
    # both. It is told one state, agent 2's on its goal at t=5 (the last pass it lets go), and
    # nothing about agent 1, whose conflict that one alert resolves as well.
    inst = instance(grid("@@@.@@@@@", ".........", "@@@@@@@@@"), [(0, 3), (1, 1), (1, 0)], [(1, 5), (1, 8), (1, 7)])
    output, ledger, stats = solve(inst)
    assert output.status == "solved" and stats["initial_conflicts"] == 2
    assert dict(stats["resolved_by_tier"]) == {"wait": 1}
    (alert,) = list(ledger)
    assert alert.recipient == 0 and alert.items.tolist() == [[2, 1, 5, 5]]
    path = output.paths[0]
    assert path[:4] == [(0, 3)] * 4 and path.index((1, 5)) == 6  # held at the start, arrived after both
    assert max(len(p) for p in output.paths) == 8  # the makespan stays: agents 1 and 2 take 7 moves alone


def test_a_late_arrival_replans_into_a_pocket_told_the_pass_it_lets_go_first() -> None:
    # Agent 0 rests at (1, 5) from t=2 in a one-cell corridor that agent 1 passes through at t=5;
    # a pocket (0, 4) opens above the corridor on agent 0's way. Holding anywhere on its own plan
    # would stay in agent 1's way, so S4.1 rewinds agent 0 to before it arrives and forbids its
    # goal until that pass: it waits in the pocket. It is told the pass, then (rehearsed) the
    # two cells its first replans ran into agent 1 on; agent 1 is told nothing.
    inst = instance(grid("@@@@.@@@@", ".........", "@@@@@@@@@"), [(1, 3), (1, 0)], [(1, 5), (1, 8)])
    output, ledger, stats = solve(inst, phases=1)
    assert output.status == "solved" and dict(stats["resolved_by_tier"]) == {"static": 1}
    assert {d.recipient for d in ledger} == {0} and set(by_kind(ledger)) == {"static-cells"}
    first, *rest = [d.items.tolist() for d in ledger]
    assert first == [[1, 1, 5, 5]] and sum(len(items) for items in rest) == ledger.information_units - 1 == 2
    path = output.paths[0]
    assert (0, 4) in path and path.index((1, 5)) > 5 and len(output.paths[1]) == 9  # the makespan stays


def test_a_repair_may_lengthen_the_longest_plan_only_as_much_as_a_wait_may() -> None:
    # Agent 0 rests where it starts, in the middle of the bottom row; agent 1 must go round the
    # block to cross: a detour of 16 more moves from where the window starts. It is no repair
    # while max_wait (the most a plan may grow by) is below that: nothing is disclosed and the
    # single phase ends unsolved; at 16 the same static repair goes through for one IU.
    inst = instance(grid(".........", *[".@@@@@@@."] * 5, "........."), [(6, 4), (6, 0)], [(6, 4), (6, 8)])
    refused, ledger, stats = solve(inst, tiers="static", phases=1, max_wait=15)
    assert refused.status == "unsolved" and stats["attempts_by_tier"]["static"] >= 1
    assert ledger.information_units == 0
    allowed, ledger, stats = solve(inst, tiers="static", phases=1, max_wait=16)
    assert allowed.status == "solved" and dict(stats["resolved_by_tier"]) == {"static": 1}
    assert ledger.information_units == 1 and [len(p) for p in allowed.paths] == [1, 25]


def test_a_wait_must_leave_fewer_collisions_than_it_found() -> None:
    # Agent 1 rests for good on the only way through: no wait of agent 0 helps, and waiting
    # agent 1 before it arrives would leave it in the way later: the wait tier declines, and
    # tells no one anything.
    inst = instance(grid("@.@@@", "....."), [(1, 1), (1, 0)], [(1, 1), (1, 4)])
    output, ledger, stats = solve(inst, tiers="wait,yield")
    assert output.status == "solved"
    assert stats["resolved_by_tier"]["wait"] == 0 and stats["resolved_by_tier"]["yield"] == 1
    assert "wait" not in by_kind(ledger)


def test_a_rehearsed_tier_that_fails_discloses_nothing() -> None:
    # The corridor swap with the pocket in the middle defeats every single-agent repair: the
    # coordinator finds that out on stand-ins, so neither agent is told any cell or sub-path; the
    # joint tier (which succeeds) is the only one that discloses.
    inst = corridor_swap(4)
    output, ledger, stats = solve(inst, tiers="static,dynamic,joint")
    assert output.status == "solved" and dict(stats["resolved_by_tier"]) == {"joint": 1}
    assert stats["attempts_by_tier"]["static"] >= 1 and stats["attempts_by_tier"]["dynamic"] >= 1
    assert set(by_kind(ledger)) == {"joint-window"}


def test_a_joint_window_that_finds_nothing_discloses_nothing() -> None:
    inst = corridor_swap(4)
    output, ledger, stats = solve(inst, tiers="joint", joint_expansions=1, phases=1)
    assert output.status == "unsolved" and stats["attempts_by_tier"]["joint"] >= 1
    assert ledger.information_units == 0


def test_a_static_repair_tells_its_cells_at_once_and_the_agent_replans_under_them() -> None:
    # The ring of test_static_replanning_when_yield_cannot_help: one disclosure of the conflict
    # cells (no failed round on the record), and the committed plan is the agent's own replan.
    g = grid("......", ".@@@@.", ".@@@@.", "......")
    inst = instance(g, [(0, 0), (0, 5)], [(0, 5), (0, 0)])
    output, ledger, stats = solve(inst, tiers="static", planner="st-astar")
    assert output.status == "solved" and dict(stats["resolved_by_tier"]) == {"static": 1}
    told = list(ledger)
    assert len(told) <= 2 and {d.kind for d in told} == {"static-cells"} and len({d.recipient for d in told}) == 1
    # First the conflict cell: of a swap, the cell the agent was about to move into.
    assert told[0].information_units == 1 and told[0].cells()[0][:2] in {(0, 2), (0, 3)}


def test_the_conflict_book_agrees_with_detect_over_random_repairs() -> None:
    from harness_icmapf.detect import ConflictBook

    rng = random.Random(7)
    g = grid(*["......"] * 6)
    cells = [(r, c) for r in range(6) for c in range(6)]

    def walk(start: Cell) -> list[Cell]:
        path = [start]
        for _ in range(rng.randint(0, 10)):
            r, c = path[-1]
            near = [n for n in ((r, c), (r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)) if g.is_free(n)]
            path.append(rng.choice(near))
        return path

    def order(c: Any) -> Any:
        return (c.time, c.agents, c.kind, c.cells)

    checked = 0
    for _ in range(200):
        starts = rng.sample(cells, 6)
        paths = [walk(s) for s in starts]
        if len({p[-1] for p in paths}) < 6:
            continue
        occupancy = Occupancy(paths)
        book = ConflictBook(occupancy)
        for _ in range(6):
            agent = rng.randrange(6)
            new = [starts[agent]] if rng.random() < 0.2 else walk(starts[agent])  # sometimes parked, as deferred
            if any(p[-1] == new[-1] for a, p in enumerate(occupancy.paths) if a != agent):
                continue  # two agents at rest on one cell: detect itself keeps one of them
            occupancy.replace(agent, new)
            book.changed(agent)
            expected = sorted(detect(occupancy.paths), key=order)
            assert book.conflicts() == expected
            assert book.earliest() == (expected[0] if expected else None)
            assert [book.involvement(a) for a in range(6)] == [sum(a in c.agents for c in expected) for a in range(6)]
            checked += 1
    assert checked > 300


def test_an_agent_parked_on_another_goal_does_not_hide_it_when_it_leaves() -> None:
    # A deferred agent parked at its start may rest on another agent's goal; when it is planned
    # again, the other agent's rest there must still be known to re-simulation.
    occupancy = Occupancy([[(0, 0), (0, 1)], [(0, 1)]])  # agent 1 parked where agent 0 will rest
    occupancy.replace(1, [(0, 1), (1, 1)])
    assert occupancy.resting[(0, 1)] == (0, 1)
    assert occupancy.clashes(1, [(1, 1), (1, 1), (0, 1)], 0, 3) == {0}


# --- traffic rules from the map ------------------------------------------------------------


def test_one_way_lanes_are_the_map_own_corridors_alternating() -> None:
    from harness_icmapf.traffic import against_traffic

    g = grid(*RINGS)
    against, w = against_traffic(g), g.width
    # Row 1 (the first row holding lanes) runs east, row 3 west: west on row 1 is against, east not.
    assert (1 * w + 4, 1 * w + 3) in against and (1 * w + 3, 1 * w + 4) not in against
    assert (3 * w + 3, 3 * w + 4) in against and (3 * w + 4, 3 * w + 3) not in against
    # Entering a lane backwards from an open cell is against too; the open end areas carry no rule.
    assert (1 * w + 7, 1 * w + 6) in against and (1 * w + 6, 1 * w + 7) not in against
    open_cells = {r * w + c for r in (1, 2, 3) for c in (0, 1, 7, 8)}
    assert not any(a in open_cells and b in open_cells for a, b in against)


#: Two one-cell-wide corridors (rows 1 and 3) between two open areas two cells wide.
RINGS = ("@@@@@@@@@", ".........", "..@@@@@..", ".........", "@@@@@@@@@")


def test_planning_alone_under_traffic_rules_goes_round_against_a_lane() -> None:
    # From (1,7) to (1,1): straight west along row 1 (an east lane) is 6 moves against the
    # traffic; round by row 3 (a west lane) is 10 moves with it. Weight 3: 18 against 10, go
    # round; weight 1.5: 9 against 10, go straight.
    from harness_icmapf.traffic import against_traffic

    g = grid(*RINGS)
    inst = instance(g, [(1, 7)], [(1, 1)])
    round_trip = solve(inst, planner="st-astar:highway=3")[0].paths[0]
    straight = solve(inst, planner="st-astar:highway=1.5")[0].paths[0]
    against = against_traffic(g)

    def cost(path: list[Cell], weight: float) -> float:
        return sum(weight if (g.index(a), g.index(b)) in against else 1.0 for a, b in zip(path, path[1:]))

    assert len(straight) == 7 and all(r == 1 for r, _ in straight) and cost(straight, 1.5) == 9
    assert any(r == 3 for r, _ in round_trip) and cost(round_trip, 3) == 10 < cost(straight, 3) == 18


#: Row 1 is a corridor of five cells (a long lane); row 3 is two passages of one cell each.
LONG_AND_SHORT = ("@@@@@@@@@", ".........", "..@@@@@..", ".........", "..@.@.@..", ".........")


def test_long_lanes_are_the_corridors_of_at_least_three_cells() -> None:
    from harness_icmapf.traffic import LONG_LANE, against_traffic, long_lanes

    g = grid(*LONG_AND_SHORT)
    against, long, w = against_traffic(g), long_lanes(g), g.width
    assert LONG_LANE == 3 and long < against
    assert {divmod(b, w)[0] for _, b in long} == {1} and {divmod(a, w)[0] for a, _ in long} == {1}
    short = {divmod(cell, w) for move in against - long for cell in move}
    assert {(3, 2), (3, 4), (3, 6), (4, 3), (4, 5)} <= short  # the one-cell passages keep their rules


def test_planning_alone_a_long_lane_costs_long_highway_against_the_traffic() -> None:
    # The journey of the test above, (1,7) to (1,1) along the five-cell lane of row 1: the
    # long lane's weight decides it, whatever the weight of short passages.
    g = grid(*RINGS)
    inst = instance(g, [(1, 7)], [(1, 1)])
    round_trip = solve(inst, planner="st-astar:highway=1.5,long_highway=3")[0].paths[0]
    straight = solve(inst, planner="st-astar:highway=3,long_highway=1.5")[0].paths[0]
    assert any(r == 3 for r, _ in round_trip) and all(r == 1 for r, _ in straight) and len(straight) == 7


def weighted_digraph(g: GridMap, weight: float, busy: float = 0.0) -> Any:
    """The map's moves as a networkx digraph: each costs ``weight`` against a lane, else 1,
    plus ``busy`` times the congestion of the cell it enters."""
    import networkx as nx

    from harness_icmapf.traffic import against_traffic, congestion

    against, crowded = against_traffic(g), congestion(g, weight)
    graph = nx.DiGraph()
    for here in range(g.width * g.height):
        for there in g.neighbors[here]:
            step = weight if (here, there) in against else 1.0
            graph.add_edge(here, there, weight=step + busy * crowded[there])
    return graph


def random_grid(seed: int, size: int = 12, density: float = 0.25) -> GridMap:
    rng = random.Random(seed)
    return grid(*("".join("@" if rng.random() < density else "." for _ in range(size)) for _ in range(size)))


@pytest.mark.parametrize("g", [grid(*RINGS), random_grid(1), random_grid(2)], ids=["rings", "random1", "random2"])
def test_congestion_counts_the_routes_through_each_cell_as_networkx_betweenness_does(g: GridMap) -> None:
    # Every cheapest route from a source to each cell it reaches, under the traffic rules, the
    # routes among equally cheap ones shared out: networkx's betweenness from that source, plus
    # the route ending at the cell itself (and every route at the source).
    import networkx as nx

    from harness_icmapf.traffic import _routes_through, _weighted_moves

    graph = weighted_digraph(g, 3.0)
    moves = _weighted_moves(g, 3.0)
    for source in list(graph.nodes)[::5]:
        ours = _routes_through(moves, source)
        theirs = nx.betweenness_centrality_subset(graph, [source], list(graph.nodes), normalized=False, weight="weight")
        reached = nx.descendants(graph, source)
        assert ours[source] == pytest.approx(len(reached) + 1)
        for cell in graph.nodes:
            if cell != source:
                expected = theirs[cell] + 1 if cell in reached else 0.0
                assert ours[cell] == pytest.approx(expected), (source, cell)


def test_congestion_is_at_most_one_and_reaches_it_on_the_busiest_cells() -> None:
    from harness_icmapf.traffic import CONGESTION_QUANTILE, congestion

    g = random_grid(3, size=20)
    crowded = congestion(g, 3.0)
    free = [crowded[g.index((r, c))] for r in range(g.height) for c in range(g.width) if g.is_free((r, c))]
    assert max(crowded) == 1.0 and min(free) > 0
    assert sum(x == 1.0 for x in free) >= (1 - CONGESTION_QUANTILE) * len(free)


@pytest.mark.parametrize("seed", [4, 5])
def test_planning_alone_with_congestion_takes_a_cheapest_route_as_networkx_finds_it(seed: int) -> None:
    import networkx as nx

    from harness_icmapf.traffic import highway_path

    g = random_grid(seed, size=14)
    graph = weighted_digraph(g, 3.0, busy=2.0)
    rng = random.Random(seed)
    cells = [g.cell(i) for i in graph.nodes]
    for _ in range(20):
        start, goal = rng.sample(cells, 2)
        path = highway_path(g, start, goal, 3.0, salt=seed, busy=2.0)
        try:
            best = nx.dijkstra_path_length(graph, g.index(start), g.index(goal))
        except nx.NetworkXNoPath:
            assert path is None
            continue
        assert path is not None and path[0] == start and path[-1] == goal
        cost = sum(graph[g.index(a)][g.index(b)]["weight"] for a, b in zip(path, path[1:]))
        assert cost == pytest.approx(best)


def test_congestion_below_zero_is_refused() -> None:
    with pytest.raises(HarnessError, match="^--param planner=st-astar:congestion=-1: "):
        ICMAPF(planner="st-astar:congestion=-1")


def test_the_highway_weight_is_refused_below_one() -> None:
    with pytest.raises(HarnessError, match="^--param planner=st-astar:highway=0.5: "):
        ICMAPF(planner="st-astar:highway=0.5")


def test_in_the_last_phase_a_deferred_agent_starts_once_its_plan_alone_is_clear() -> None:
    # The deadlock of test_a_deadlock_is_broken_by_deferral with two phases: in the second (last)
    # one agent 0 holds at its start until agent 1 has passed, then follows its own plan alone;
    # it is told the state that held it back, one IU, as a wait is.
    g = grid("@@@@@@@@@.@@@", ".............")
    inst = instance(g, [(0, 9), (1, 12)], [(1, 1), (1, 0)])
    output, ledger, stats = solve(inst, phases=2, reenter="start-last-after", **PAPER)
    assert output.status == "solved" and stats["deferred"] == 1 and stats["phases"] == 2
    (held,) = [d for d in ledger if d.kind == "wait"]
    assert held.recipient == 0 and held.information_units == 1 and int(held.items[0][0]) == 1
    path = output.paths[0]
    begin = next(t for t, cell in enumerate(path) if cell != (0, 9)) - 1
    assert begin > 0 and len(path) - begin - 1 == 9  # then straight along its shortest path (9 moves)
    # Every phase re-entering that way (when-clear) solves it the same here.
    assert solve(inst, reenter="when-clear", **PAPER).output.paths == output.paths


@pytest.mark.parametrize(
    ("reenter", "entries"),
    [
        ("start-last-after", ["start", "when-clear", "after", "start", "after"]),
        ("when-clear", ["when-clear", "when-clear", "after", "start", "after"]),
        ("guided", ["guided", "guided", "after", "start", "after"]),
        ("start", ["start", "start"]),
        ("after", ["after", "after"]),
    ],
)
def test_how_deferred_agents_re_enter_phase_by_phase(reenter: str, entries: list[str]) -> None:
    from harness_icmapf.coordinator import FINAL_PHASES, Coordinator

    solver = ICMAPF(reenter=reenter)  # 3 phases
    coordinator = Coordinator(
        corridor_swap(3), SpaceTimeAStar(), InformationLedger(2), solver.settings, 0, float("inf"), {}
    )
    finals = FINAL_PHASES if reenter in ("start-last-after", "when-clear", "guided") else 0
    assert [coordinator._entry(phase).value for phase in range(2, 4 + finals)] == entries
