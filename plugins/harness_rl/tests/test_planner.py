"""The ``rl`` planner: every plan it gives satisfies its request exactly as
st-astar's would (an independent checker, fuzzed against st-astar), batched
scores equal one-at-a-time scores, the fallback and its reasons are counted
by the rules the module states, the agent sees only its request, and IC-MAPF
runs with it, S1 as one batch, its counts stored as declared statistics.

Networks here have fixed-seed random weights, or weights set by hand: the
"compass" network scores each move by how far it points towards the goal
(the features' unit vector), so it reaches a goal in the open in exactly the
Manhattan distance and waits in front of a wall."""

from __future__ import annotations

import random
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from hypothesis import HealthCheck, assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import harness_rl  # noqa: E402
from harness import Planner, PlanRequest, plugins  # noqa: E402
from harness.errors import HarnessError  # noqa: E402
from harness.model import Cell, GridMap  # noqa: E402
from harness.rollout import Action  # noqa: E402
from harness.testing import grid, instance, solve, undisclosed  # noqa: E402
from harness.testing.fixtures import harness, user_error  # noqa: E402
from harness.validate import validate  # noqa: E402
from harness_icmapf import ICMAPF  # noqa: E402
from harness_icmapf import agent as agent_module  # noqa: E402
from harness_icmapf.agent import Agent, AgentView  # noqa: E402
from harness_icmapf.planner import SpaceTimeAStar  # noqa: E402
from harness_rl import planner as planner_module  # noqa: E402
from harness_rl.env import AGENT, DYNAMIC, GOAL, OBSTACLES, observe  # noqa: E402
from harness_rl.nets import CPU, PPOActorCritic, ResNetDQN  # noqa: E402
from harness_rl.planner import LOOP_PERIOD, LOOP_VISITS, Network, RLPlanner, Walk  # noqa: E402

COUNTS = ("policy_plans", "policy_steps", "fallbacks", "loops", "dead_ends", "step_limits")


@pytest.fixture(scope="module", autouse=True)
def rl_registered() -> Iterator[None]:
    """The planner as IC-MAPF finds it by name (registered here where no entry point does it)."""
    added = "rl" not in plugins.PLANNERS.all()
    if added:
        plugins.register_plugin(harness_rl, "harness-rl-test")
    yield
    if added:
        plugins.unregister_plugin("harness-rl-test")


def random_net(algo: str, seed: int) -> torch.nn.Module:
    torch.manual_seed(seed)
    net = ResNetDQN(CPU) if algo == "ddqn" else PPOActorCritic(CPU)
    for module in net.modules():  # BatchNorm statistics other than 0 and 1, so eval mode matters
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.uniform_(-0.5, 0.5)
            module.running_var.uniform_(0.5, 2.0)
    return net


def compass_net() -> ResNetDQN:
    """Q(move) = how far the move points towards the goal (0 if away), Q(WAIT) = 0.001."""
    net = ResNetDQN(CPU)
    with torch.no_grad():
        for parameter in net.parameters():
            parameter.zero_()
        encoder = net.encoder
        for unit, (feature, sign) in enumerate([(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)]):  # +dx, -dx, +dy, -dy
            encoder.late_features.weight[unit, feature] = sign
            encoder.late.weight[unit, unit] = 1.0
        for unit, action in enumerate([Action.RIGHT, Action.LEFT, Action.DOWN, Action.UP]):
            net.q.weight[action, unit] = 1.0
        net.q.bias[Action.STAY] = 0.001
    return net


def saved(net: torch.nn.Module, path: Path) -> str:
    torch.save(net.state_dict(), path)
    return str(path)


@pytest.fixture(scope="module")
def weights(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    folder = tmp_path_factory.mktemp("weights")
    return {
        "ddqn": saved(random_net("ddqn", 0), folder / "ddqn.pt"),
        "ppo": saved(random_net("ppo", 1), folder / "ppo.pt"),
        "compass": saved(compass_net(), folder / "compass.pt"),
    }


def rl(weights: dict[str, str], which: str, **params: Any) -> RLPlanner:
    algo = "ppo" if which == "ppo" else "ddqn"
    return RLPlanner(weights=weights[which], algo=algo, size="cpu", device="cpu", **params)


# --- the checker: what a request asks of a path, read from PlanRequest's docstring -------------


def problems(g: GridMap, request: PlanRequest, path: list[Cell]) -> list[str]:
    """Every way ``path`` fails ``request`` (nothing shared with the search library)."""
    if not path:
        return ["empty path"]
    found = []
    if path[0] != request.start or path[-1] != request.target:
        found.append(f"runs {path[0]} -> {path[-1]}, not {request.start} -> {request.target}")
    end = request.start_time + len(path) - 1
    if request.max_time is not None and end > request.max_time:
        found.append(f"ends at {end}, after max_time {request.max_time}")
    occupied = {(cell, t) for subpath in request.moving for cell, t in subpath}
    crossings = {(a, b, ta) for sub in request.moving for (a, ta), (b, tb) in zip(sub, sub[1:]) if tb == ta + 1}
    for k, cell in enumerate(path):
        t = request.start_time + k
        if not g.is_free(cell):
            found.append(f"{cell} is not a free cell")
        if request.region is not None:
            r0, c0, r1, c1 = request.region
            if not (r0 <= cell[0] <= r1 and c0 <= cell[1] <= c1):
                found.append(f"{cell} is outside the region")
        if k == 0:
            continue  # where the agent already is
        before = path[k - 1]
        if abs(cell[0] - before[0]) + abs(cell[1] - before[1]) > 1:
            found.append(f"{before} -> {cell} is not a move")
        if any(c == cell and first <= t and (last is None or t <= last) for c, first, last in request.forbidden):
            found.append(f"{cell} is forbidden at {t}")
        if (cell, t) in occupied:
            found.append(f"{cell} is another agent's at {t}")
        if cell != before and (cell, before, t - 1) in crossings:
            found.append(f"swaps with another agent on {before} -> {cell} at {t - 1}")
    if request.park:
        goal = request.target
        if any(c == goal and (last is None or last > end) for c, _, last in request.forbidden):
            found.append(f"the goal is forbidden after the arrival at {end}")
        if any(c == goal and t > end for c, t in occupied):
            found.append(f"another agent enters the goal after the arrival at {end}")
    return found


def test_the_checker_catches_each_kind_of_violation() -> None:
    g = grid("...", ".@.", "...")
    request = PlanRequest(
        (0, 0), 2, (0, 2), forbidden=(((0, 1), 3, 3),), moving=((((1, 0), 3), ((0, 0), 4)),), max_time=6
    )
    assert problems(g, request, [(0, 0), (0, 0), (0, 1), (0, 2)]) == []  # through (0, 1) at 4
    assert problems(g, request, [(0, 0), (0, 1), (0, 2)]) == ["(0, 1) is forbidden at 3"]
    assert problems(g, request, [(0, 0), (1, 0), (0, 0), (0, 1), (0, 2)]) == [
        "(1, 0) is another agent's at 3",
        "(0, 0) is another agent's at 4",
    ]
    swap = PlanRequest((0, 0), 3, (1, 0), park=False, moving=request.moving)
    assert problems(g, swap, [(0, 0), (1, 0)]) == ["swaps with another agent on (0, 0) -> (1, 0) at 3"]
    assert problems(g, request, [(0, 0), (0, 0), (0, 1), (0, 1), (0, 2), (0, 2)]) == ["ends at 7, after max_time 6"]
    assert problems(g, request, [(0, 0), (1, 1), (0, 2)]) == [
        "(1, 1) is not a free cell",
        "(0, 0) -> (1, 1) is not a move",
        "(1, 1) -> (0, 2) is not a move",
    ]
    parked = PlanRequest((0, 0), 0, (0, 1), forbidden=(((0, 1), 5, None),))
    assert problems(g, parked, [(0, 0), (0, 1)]) == ["the goal is forbidden after the arrival at 1"]


# --- fuzzing against st-astar ---------------------------------------------------------------------


@st.composite
def cases(draw: st.DrawFn) -> tuple[GridMap, PlanRequest]:
    """A small map and a request: windows, moving sub-paths, a region, a time bound, parking or not."""
    height, width = draw(st.integers(2, 6)), draw(st.integers(2, 6))
    cells = [(r, c) for r in range(height) for c in range(width)]
    free = np.array(
        draw(st.lists(st.sampled_from([True, True, True, False]), min_size=len(cells), max_size=len(cells)))
    )
    start, target = draw(st.sampled_from(cells)), draw(st.sampled_from(cells))
    free = free.reshape(height, width)
    free[start] = free[target] = True
    g = GridMap("fuzz", free)
    start_time = draw(st.integers(0, 3))
    window = st.tuples(st.sampled_from(cells), st.integers(0, 10), st.none() | st.integers(0, 5))
    windows = draw(st.lists(window, max_size=5))
    forbidden = tuple((cell, first, None if span is None else first + span) for cell, first, span in windows)
    moving = tuple(draw(subpath(g, cells)) for _ in range(draw(st.integers(0, 3))))
    region = None
    if draw(st.booleans()):
        r0, c0 = draw(st.integers(-1, start[0])), draw(st.integers(-1, start[1]))
        region = (r0, c0, draw(st.integers(start[0], height)), draw(st.integers(start[1], width)))
    max_time = draw(st.none() | st.integers(start_time, start_time + 12))
    park = draw(st.booleans())
    return g, PlanRequest(start, start_time, target, park, forbidden, moving, region, max_time)


@st.composite
def subpath(draw: st.DrawFn, g: GridMap, cells: list[Cell]) -> tuple[tuple[Cell, int], ...]:
    """Another agent's moves: consecutive timesteps, each a wait or a move onto a free cell."""
    here, t = draw(st.sampled_from(cells)), draw(st.integers(0, 8))
    steps = [(here, t)]
    for action in draw(st.lists(st.sampled_from(list(Action)), max_size=6)):
        there = planner_module.target_cell(here, action)
        here = there if g.is_free(there) else here
        t += 1
        steps.append((here, t))
    return tuple(steps)


@pytest.fixture(scope="module")
def fuzzed(weights: dict[str, str]) -> dict[str, RLPlanner]:
    return {which: rl(weights, which, max_policy_steps=24) for which in ("ddqn", "ppo", "compass")}


@pytest.mark.parametrize("which", ["ddqn", "ppo", "compass"])
@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=cases())
def test_every_plan_satisfies_its_request_as_st_astar_does(
    fuzzed: dict[str, RLPlanner], which: str, case: tuple[GridMap, PlanRequest]
) -> None:
    g, request = case
    # Another agent on the start cell at the start time is a contradictory request: there st-astar's
    # answer is valid but not always the shortest, so the length comparison below would not hold.
    assume((request.start, request.start_time) not in {state for sub in request.moving for state in sub})
    planner, before = fuzzed[which], fuzzed[which].counts()
    ours, theirs = planner.plan(g, request, None), SpaceTimeAStar().plan(g, request, None)
    counts = {name: planner.counts()[name] - before[name] for name in COUNTS}
    assert (ours is None) == (theirs is None)  # st-astar is complete: the policy finds nothing it misses
    assert counts["policy_plans"] + counts["fallbacks"] == 1
    if theirs is not None:
        assert problems(g, request, theirs) == []
    if ours is not None:
        assert theirs is not None
        assert problems(g, request, ours) == []
        assert len(ours) >= len(theirs)  # st-astar's is the shortest
    if counts["fallbacks"]:
        assert ours == theirs
        assert counts["loops"] + counts["dead_ends"] + counts["step_limits"] <= 1


# --- batching -----------------------------------------------------------------------------------


def open_requests(g: GridMap, count: int, seed: int) -> list[PlanRequest]:
    rng = random.Random(seed)
    cells = [(int(r), int(c)) for r, c in np.argwhere(g.free)]
    requests = []
    for _ in range(count):
        start, target = rng.sample(cells, 2)
        requests.append(PlanRequest(start, rng.randint(0, 2), target, park=rng.random() < 0.7))
    return requests


MAZE = grid("........", ".@@.@@@.", ".@....@.", "...@@...", ".@.@..@.", ".@....@.", ".@@.@.@.", "........")


@pytest.mark.parametrize("algo", ["ddqn", "ppo"])
def test_a_batched_forward_pass_equals_one_at_a_time(weights: dict[str, str], algo: str) -> None:
    network = planner_module.load_network(Path(weights[algo]), algo, "cpu", torch.device("cpu"))
    rng = random.Random(2)
    cells = [(int(r), int(c)) for r, c in np.argwhere(MAZE.free)]
    observations = [observe(MAZE, *rng.sample(cells, 2), rng.sample(cells, 3)) for _ in range(7)]
    state = network.start(7)
    for _ in range(3):  # PPO: the recurrent state carried too
        together, state_after = network.scores(observations, state)
        for row, observation in enumerate(observations):
            alone, alone_state = network.scores([observation], network.keep(state, [row]))
            np.testing.assert_allclose(alone[0], together[row], rtol=1e-4, atol=1e-5)
            if algo == "ppo":
                np.testing.assert_allclose(alone_state.actor[0], state_after.actor[row], rtol=1e-4, atol=1e-5)
        state = state_after
    assert together.shape == (7, len(Action)) and np.unique(together.round(4), axis=0).shape[0] == 7


@pytest.mark.parametrize("which", ["ddqn", "ppo", "compass"])
def test_a_batch_plans_what_each_request_alone_plans(weights: dict[str, str], which: str) -> None:
    requests = open_requests(MAZE, 12, seed=5)
    batched = rl(weights, which)
    together = batched.plan_batch(MAZE, requests, None)
    alone = rl(weights, which)
    assert together == [alone.plan(MAZE, request, None) for request in requests]
    assert batched.counts() == alone.counts()


# --- what is counted ------------------------------------------------------------------------------


def test_the_policy_plans_in_the_open_without_a_fallback(weights: dict[str, str]) -> None:
    g = grid(*["......"] * 5)
    requests = [
        PlanRequest((0, 0), 0, (4, 5)),
        PlanRequest((4, 1), 3, (1, 4), park=False),
        PlanRequest((2, 2), 0, (2, 2)),
    ]
    planner = rl(weights, "compass")
    paths = planner.plan_batch(g, requests, None)
    assert [len(p) - 1 for p in paths if p] == [9, 6, 0]  # the Manhattan distances
    assert all(p is not None and problems(g, r, p) == [] for r, p in zip(requests, paths))
    assert planner.counts() == dict.fromkeys(COUNTS, 0) | {"policy_plans": 3, "policy_steps": 15}


def test_waiting_before_a_wall_is_a_loop_and_the_fallback_is_st_astar(weights: dict[str, str]) -> None:
    g = grid(".....", ".@@@.", ".....")
    request = PlanRequest((2, 2), 0, (0, 2))
    planner = rl(weights, "compass")
    path = planner.plan(g, request, None)
    assert path == SpaceTimeAStar().plan(g, request, None) and path is not None and len(path) - 1 == 6
    # it waits (the only move towards the goal is a wall) until (start, t mod 4) is entered the third time
    steps = (LOOP_VISITS - 1) * LOOP_PERIOD
    assert planner.counts() == dict.fromkeys(COUNTS, 0) | {"fallbacks": 1, "loops": 1, "policy_steps": steps}


def test_no_valid_action_is_a_dead_end(weights: dict[str, str]) -> None:
    g = grid("@.@", "@.@")
    request = PlanRequest((1, 1), 0, (0, 1), forbidden=(((0, 1), 1, 1), ((1, 1), 1, 1)))
    planner = rl(weights, "compass")
    assert planner.plan(g, request, None) is None  # st-astar's answer: nowhere to be at t = 1
    assert planner.counts() == dict.fromkeys(COUNTS, 0) | {"fallbacks": 1, "dead_ends": 1}


def test_the_step_limit_hands_the_request_to_st_astar(weights: dict[str, str]) -> None:
    g = grid(*["....."] * 3)
    request = PlanRequest((0, 0), 0, (2, 4))
    planner = rl(weights, "compass", max_policy_steps=2)
    assert planner.plan(g, request, None) == SpaceTimeAStar().plan(g, request, None)
    assert planner.counts() == dict.fromkeys(COUNTS, 0) | {"fallbacks": 1, "step_limits": 1, "policy_steps": 2}


def test_a_request_with_no_route_is_a_fallback_without_a_walk(weights: dict[str, str]) -> None:
    planner = rl(weights, "compass")
    assert planner.plan(grid(".@."), PlanRequest((0, 0), 0, (0, 2)), None) is None
    assert planner.counts() == dict.fromkeys(COUNTS, 0) | {"fallbacks": 1}


def test_a_moving_agent_is_waited_for_not_run_into(weights: dict[str, str]) -> None:
    g = grid(".....")
    crossing = (((0, 4), 0), ((0, 3), 1), ((0, 2), 2), ((0, 2), 3), ((0, 3), 4), ((0, 4), 5))
    request = PlanRequest((0, 0), 0, (0, 2), park=False, moving=(crossing,))
    path = rl(weights, "compass").plan(g, request, None)
    assert path is not None and problems(g, request, path) == []
    assert path[-1] == (0, 2) and len(path) - 1 >= 4  # (0, 2) is taken until t = 3


# --- the observation: only what the request holds ----------------------------------------------------


def test_the_alert_channel_holds_the_cells_blocked_now() -> None:
    request = PlanRequest(
        (0, 0), 2, (2, 2), forbidden=(((0, 1), 1, 3), ((1, 1), 4, None)), moving=((((2, 0), 2), ((2, 1), 3)),)
    )
    assert planner_module.blocked_at(request, 2) == [(0, 1), (2, 0)]
    assert planner_module.blocked_at(request, 4) == [(1, 1)]
    assert planner_module.blocked_at(request, 5) == [(1, 1)]
    boxed = planner_module.inside(grid("...", "...", "..."), (0, 0, 1, 1))
    assert boxed.free.tolist() == [[True, True, False], [True, True, False], [False, False, False]]


def test_information_boundary(weights: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> None:
    """IC-MAPF's boundary test with planner=rl: everything an agent's planner is
    given about others was disclosed to it, and every observation the network
    gets holds the map, the agent, its target and its own request's cells only."""
    seen: list[tuple[int, PlanRequest]] = []
    original = agent_module.Agent.__init__

    def spying_init(self: Agent, view: AgentView, planner: Planner) -> None:
        class Spy(Planner):
            def plan(self_, g: GridMap, request: PlanRequest, deadline: float | None) -> list[Cell] | None:
                return self_.plan_batch(g, [request], deadline)[0]

            def plan_batch(self_, g: GridMap, requests: Any, deadline: float | None) -> list[list[Cell] | None]:
                seen.extend((view.agent, request) for request in requests)
                return planner.plan_batch(g, requests, deadline)

        original(self, view, Spy())

    observed: list[tuple[PlanRequest, Cell, np.ndarray]] = []
    observation = Walk.observation

    def spying_observation(walk: Walk) -> Any:
        made = observation(walk)
        observed.append((walk.request, walk.path[-1], made.grid.copy()))
        return made

    monkeypatch.setattr(agent_module.Agent, "__init__", spying_init)
    monkeypatch.setattr(Walk, "observation", spying_observation)
    inst = plugins.DATASETS.get("builtin")().generated("maze-8-8", 8, 3)
    output, ledger, stats = solve(ICMAPF, inst, planner=f"rl:algo=ddqn,weights={weights['compass']}")
    assert output.status == "solved" and ledger.information_units > 0
    assert stats["planner"]["policy_plans"] > 0 and observed
    assert seen and not undisclosed(seen, ledger)
    for request, here, planes in observed:
        held = {cell for cell, _, _ in request.forbidden} | {cell for sub in request.moving for cell, _ in sub}
        assert {(int(r), int(c)) for r, c in np.argwhere(planes[DYNAMIC])} <= held
        assert np.array_equal(planes[OBSTACLES], ~inst.grid.free)
        assert np.argwhere(planes[GOAL]).tolist() == [list(request.target)]
        assert np.argwhere(planes[AGENT]).tolist() == [list(here)]


# --- inside IC-MAPF --------------------------------------------------------------------------------


def test_icmapf_with_rl_solves_plans_s1_as_one_batch_and_declares_its_counts(
    weights: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    batches: list[int] = []
    plan_batch = RLPlanner.plan_batch

    def counting(self: RLPlanner, g: GridMap, requests: Any, deadline: float | None) -> Any:
        batches.append(len(requests))
        return plan_batch(self, g, requests, deadline)

    monkeypatch.setattr(RLPlanner, "plan_batch", counting)
    inst = plugins.DATASETS.get("builtin")().generated("maze-8-8", 8, 3)
    output, ledger, stats = solve(ICMAPF, inst, planner=f"rl:algo=ddqn,weights={weights['ddqn']},max_policy_steps=40")
    assert output.status == "solved" and output.paths is not None and validate(inst, output.paths) == []
    assert ledger.information_units > 0  # conflicts were repaired, so S4 replanned too
    assert batches[0] == 8  # S1: every agent's request in one batch
    declared = {s.name for s in ICMAPF.statistics} - {"alerts_heard", "iu_heard"}
    assert set(stats) == declared
    counts = stats["planner"]
    assert set(counts) == {s.name for s in RLPlanner.statistics} == set(COUNTS)
    assert counts["policy_plans"] + counts["fallbacks"] == sum(batches)


def test_st_astar_reports_no_counts_under_the_same_statistic() -> None:
    inst = instance(grid("....."), [(0, 0)], [(0, 4)])
    assert solve(ICMAPF, inst).stats["planner"] == {}


# --- parameters and weights ---------------------------------------------------------------------------


def test_the_planner_parameter_carries_the_planners_own(weights: dict[str, str]) -> None:
    solver = ICMAPF(planner=f"rl:weights={weights['ppo']},algo=ppo,max_policy_steps=7,device=cpu")
    planner = solver.planner()
    assert isinstance(planner, RLPlanner)
    given = {"weights": weights["ppo"], "size": "cpu", "algo": "ppo", "max_policy_steps": 7, "device": "cpu"}
    assert planner.params == given


RUN = ("run", "--solver", "icmapf", "--dataset", "builtin", "--agents", "2")


@pytest.mark.parametrize(
    ("text", "line"),
    [
        ("rl:size=huge", "--param planner=rl:size=huge: expected one of paper, cpu"),
        ("rl:max_policy_steps=0", "--param planner=rl:max_policy_steps=0: expected an integer of at least 1"),
        (
            "rl:steps=3",
            "--param planner=rl:steps=3: planner rl: unknown parameter 'steps'"
            " (known: algo, device, max_policy_steps, size, weights)",
        ),
        (
            "rl:weights=/no/such.pt",
            "--param planner=rl:weights=/no/such.pt: planner rl: weights=/no/such.pt: no such file",
        ),
        ("rl:size", "--param planner=rl:size: expected NAME or NAME:KEY=VALUE,KEY=VALUE"),
    ],
)
def test_a_bad_planner_parameter_is_one_line_before_any_run(text: str, line: str) -> None:
    user_error(harness(*RUN, "--param", f"planner={text}"), line)


def test_without_a_shipped_checkpoint_the_error_names_the_file_and_harness_train(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(planner_module, "CHECKPOINTS", tmp_path)
    missing = tmp_path / "ppo-paper.pt"
    line = (
        f"--param planner=rl:algo=ppo,size=paper: planner rl: no shipped checkpoint {missing}: "
        "train one with `harness train --algo ppo --preset paper` and pass it as weights=PATH"
    )
    user_error(harness(*RUN, "--param", "planner=rl:algo=ppo,size=paper"), line)


def test_weights_of_another_network_are_refused_in_one_line(weights: dict[str, str], tmp_path: Path) -> None:
    planner = RLPlanner(weights=weights["ppo"], algo="ddqn", device="cpu")  # a PPO state dict read as DDQN
    refused = f"planner rl: weights {weights['ppo']}: does not fit the ResNetDQN network: missing key "
    with pytest.raises(HarnessError, match="^" + re.escape(refused)):
        planner.plan(MAZE, PlanRequest((0, 0), 0, (7, 7)), None)
    pickled = tmp_path / "pickled.pt"
    torch.save({"net": compass_net()}, pickled)  # a whole module: weights_only loading refuses it
    refused = f"planner rl: weights {pickled}: not a checkpoint torch can load safely"
    with pytest.raises(HarnessError, match="^" + re.escape(refused)):
        RLPlanner(weights=str(pickled), device="cpu").plan(MAZE, PlanRequest((0, 0), 0, (7, 7)), None)


def test_the_network_is_loaded_once_in_eval_mode(weights: dict[str, str]) -> None:
    planner = rl(weights, "ddqn")
    assert isinstance(planner.network(), Network) and planner.network() is planner.network()
    assert not planner.network().net.training


def test_the_training_normalisation_beside_the_weights_is_applied_as_training_applies_it(tmp_path: Path) -> None:
    """A ``harness train`` output (``policy.pt`` with ``policy.json``): the planner's scores equal the
    network's on inputs normalised by the training code's own ``load_trained``."""
    import json

    from harness_rl.training import load_trained

    net = random_net("ddqn", 3)
    weights_file = tmp_path / "policy.pt"
    saved(net, weights_file)
    rng = np.random.default_rng(0)
    mean, std = rng.normal(size=9), rng.uniform(0.5, 2.0, size=9)
    size = {f: getattr(CPU, f) for f in CPU.__dataclass_fields__}
    metadata = {"algo": "ddqn", "size": size, "normalisation": {"mean": mean.tolist(), "std": std.tolist()}}
    weights_file.with_suffix(".json").write_text(json.dumps(metadata))
    g = grid(*["......", ".@@...", "......"])
    observations = [observe(g, (0, 0), (2, 5)), observe(g, (2, 1), (0, 4), alerts=[(1, 1)])]
    network = planner_module.load_network(weights_file, "ddqn", "cpu", torch.device("cpu"))
    ours, _ = network.scores(observations, None)
    trained = load_trained(weights_file)
    grids = torch.from_numpy(np.stack([o.grid for o in observations]))
    features = torch.from_numpy(np.stack([o.features for o in observations]))
    with torch.inference_mode():
        theirs = trained.network(*trained.inputs(grids, features)).numpy()
    assert np.allclose(ours, theirs, atol=1e-5)
    unnormalised, _ = planner_module.Network(net, torch.device("cpu")).scores(observations, None)
    assert not np.allclose(ours, unnormalised, atol=1e-3)
    metadata["algo"] = "ppo"
    weights_file.with_suffix(".json").write_text(json.dumps(metadata))
    with pytest.raises(HarnessError, match="says the weights are ppo, not algo=ddqn"):
        planner_module.load_network(weights_file, "ddqn", "cpu", torch.device("cpu"))


@pytest.mark.parametrize(("algo", "least"), [("ppo", 30), ("ddqn", 24)])
def test_the_shipped_checkpoints_load_and_plan_open_mazes_themselves(algo: str, least: int) -> None:
    """``checkpoints/ALGO-cpu.pt`` (ppo the default): loaded strictly with weights_only, its metadata
    the documented run, and on 11x11 mazes without obstacles (seeded, not the benchmark's seed) the
    policy plans most requests itself (the benchmark measured 98 % (ppo) and 88 % (ddqn) of 200),
    every path valid."""
    import json

    from harness_rl.env import Stage, generate_maze

    metadata = json.loads((planner_module.CHECKPOINTS / f"{algo}-cpu.json").read_text())
    assert (metadata["algo"], metadata["preset"], metadata["seed"], metadata["episodes"]) == (algo, "cpu", 0, 2500)
    planner = RLPlanner() if algo == "ppo" else RLPlanner(algo=algo)
    rng = np.random.default_rng(7)
    for maze in (generate_maze(rng, Stage(0.0, 0)) for _ in range(40)):
        request = PlanRequest(maze.start, 0, maze.goal, park=True)
        path = planner.plan(maze.grid, request, None)
        assert path is not None and not problems(maze.grid, request, path)
    counts = planner.counts()
    assert counts["policy_plans"] + counts["fallbacks"] == 40
    assert counts["policy_plans"] >= least
