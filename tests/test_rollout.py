"""The rollout engine's step rule: hand-made collisions, properties over random
maps, positions and actions, and pogema replaying the same actions.

What pogema (1.4.0, ``collision_system="soft"``, ``on_target="nothing"``,
agents on their goal made to wait) was found to do, and these tests hold it
to: it steps exactly as ``Collisions.LOWEST_INDEX`` (every position of every
step, and success, on random maps, an open map and a corridor, random and
goal-seeking actions, and every hand-made collision below); the default
``Collisions.SEND_BACK`` differs from it only at a step where agents moving
into one cell collide (pogema lets the lowest-index one through, the default
sends every one back, and whatever follows from that along a chain).

pogema cannot be installed beside this project (it pins numpy<=1.26.4 and
pydantic<=1.9.1): its interpreter is ``$HARNESS_POGEMA_PYTHON``, else
``.venv-pogema/bin/python`` in the checkout (``.ci/run`` makes it). Without
one these tests are skipped, unless ``HARNESS_REQUIRE_POGEMA=1`` (CI), where
they fail.
"""

from __future__ import annotations

import json
import os
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from harness import InformationLedger, SolveContext
from harness.interfaces import Policy, RolloutState
from harness.model import GridMap
from harness.rollout import DELTAS, Action, Collisions, rollout, step, step_limit
from harness.search import distance_map
from harness.testing import grid, instance
from harness.validate import validate

ROOT = Path(__file__).resolve().parent.parent
S, U, D, L, R = Action.STAY, Action.UP, Action.DOWN, Action.LEFT, Action.RIGHT
SEND_BACK, LOWEST = Collisions.SEND_BACK, Collisions.LOWEST_INDEX
Cells = list[tuple[int, int]]


# --- hand-made collisions ------------------------------------------------------


@dataclass(frozen=True)
class Case:
    """One step: the map, where the agents are, what they pick, who is frozen,
    and where they end under each rule (``lowest`` defaults to ``send_back``)."""

    rows: tuple[str, ...]
    positions: Cells
    actions: list[int]
    send_back: Cells
    lowest: Cells | None = None
    frozen: tuple[int, ...] = ()


CASES = {
    "vertex": Case((".....",), [(0, 1), (0, 3)], [R, L], [(0, 1), (0, 3)], [(0, 2), (0, 3)]),
    "vertex of three": Case(
        ("...", "...", "..."), [(0, 1), (1, 0), (2, 1)], [D, R, U], [(0, 1), (1, 0), (2, 1)], [(1, 1), (1, 0), (2, 1)]
    ),
    "swap": Case(("....",), [(0, 1), (0, 2)], [R, L], [(0, 1), (0, 2)]),
    "chain into an agent that stays": Case(("....",), [(0, 0), (0, 1), (0, 2)], [R, R, S], [(0, 0), (0, 1), (0, 2)]),
    "chain into the map's edge": Case(("...",), [(0, 0), (0, 1), (0, 2)], [R, R, R], [(0, 0), (0, 1), (0, 2)]),
    "chain into an obstacle": Case(("...@",), [(0, 0), (0, 1), (0, 2)], [R, R, R], [(0, 0), (0, 1), (0, 2)]),
    # Agents 1-3 move right in a line; agent 0 comes the other way into the cell
    # the front one enters: the front is sent back, then the one behind it, and
    # the one behind that (under pogema's rule agent 0 moves on) ...
    "chain of three sent back from its front": Case(
        ("......",),
        [(0, 4), (0, 0), (0, 1), (0, 2)],
        [L, R, R, R],
        [(0, 4), (0, 0), (0, 1), (0, 2)],
        [(0, 3), (0, 0), (0, 1), (0, 2)],
    ),
    # ... and with the intruder last, pogema's rule lets the chain's front win.
    "chain of three against a later intruder": Case(
        ("......",),
        [(0, 0), (0, 1), (0, 2), (0, 4)],
        [R, R, R, L],
        [(0, 0), (0, 1), (0, 2), (0, 4)],
        [(0, 1), (0, 2), (0, 3), (0, 4)],
    ),
    "into a cell being vacated": Case(("...",), [(0, 0), (0, 1)], [R, R], [(0, 1), (0, 2)]),
    "a line following its front": Case(("....",), [(0, 0), (0, 1), (0, 2)], [R, R, R], [(0, 1), (0, 2), (0, 3)]),
    "into a cell vacated by a turn": Case(("..", ".."), [(0, 0), (0, 1)], [R, D], [(0, 1), (1, 1)]),
    "off the map and into obstacles": Case(
        (".@.", "..."), [(0, 0), (1, 0), (1, 1), (0, 2)], [U, U, U, R], [(0, 0), (1, 0), (1, 1), (0, 2)]
    ),
    "off the map's left and bottom edges": Case(("..", ".."), [(0, 0), (1, 1)], [L, D], [(0, 0), (1, 1)]),
    # Agent 0 is frozen (on its goal): it does not move, and agent 1 cannot enter its cell.
    "frozen agents never move": Case(
        ("...", "..."), [(0, 0), (1, 0), (0, 2)], [R, U, L], [(0, 0), (1, 0), (0, 1)], frozen=(0,)
    ),
    # Four agents around a 2x2 block, each into the next one's cell: allowed.
    "rotation of four": Case(
        ("..", ".."), [(0, 0), (0, 1), (1, 1), (1, 0)], [R, D, L, U], [(0, 1), (1, 1), (1, 0), (0, 0)]
    ),
    # The same rotation with agent 4 entering agent 0's target: the rotation is undone
    # around the cycle (default), or agent 0 wins and it goes on (pogema's).
    "rotation against an intruder": Case(
        ("...", "..."),
        [(0, 0), (0, 1), (1, 1), (1, 0), (0, 2)],
        [R, D, L, U, L],
        [(0, 0), (0, 1), (1, 1), (1, 0), (0, 2)],
        [(0, 1), (1, 1), (1, 0), (0, 0), (0, 2)],
    ),
}
#: The hand-made cases where pogema's rule and the default differ: all vertex collisions of movers.
DIFFERENT = {
    "vertex",
    "vertex of three",
    "chain of three sent back from its front",
    "chain of three against a later intruder",
    "rotation against an intruder",
}


def apply(case: Case, collisions: Collisions) -> Cells:
    g = grid(*case.rows)
    frozen = np.isin(np.arange(len(case.positions)), case.frozen)
    after = step(g.free, np.array(case.positions), np.array(case.actions), frozen, collisions)
    return [(int(r), int(c)) for r, c in after]


@pytest.mark.parametrize("name", CASES)
def test_hand_made_collisions(name: str) -> None:
    case = CASES[name]
    for collisions, expected in ((SEND_BACK, case.send_back), (LOWEST, case.lowest or case.send_back)):
        after = apply(case, collisions)
        assert after == expected, collisions
        # The core validator accepts the step as a solution ending where the agents end.
        g = grid(*case.rows)
        paths = [[before, there] for before, there in zip(case.positions, after)]
        assert validate(instance(g, case.positions, after), paths) == []
    assert (name in DIFFERENT) == (case.lowest is not None and case.lowest != case.send_back)


def test_the_hand_made_agents_stand_on_distinct_free_cells() -> None:
    # A typo in the table would test nothing.
    for name, case in CASES.items():
        g = grid(*case.rows)
        assert all(g.is_free(cell) for cell in case.positions), name
        assert len(set(case.positions)) == len(case.positions), name


# --- properties over random maps ---------------------------------------------


@st.composite
def situations(draw: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A random map, distinct free start cells, random actions and frozen flags."""
    height, width = draw(st.integers(1, 6)), draw(st.integers(1, 6))
    free = np.array(draw(st.lists(st.booleans(), min_size=height * width, max_size=height * width)))
    free = free.reshape(height, width)
    cells = np.argwhere(free)
    if len(cells) == 0:
        free[0, 0], cells = True, np.array([[0, 0]])
    chosen = draw(st.lists(st.integers(0, len(cells) - 1), min_size=1, max_size=len(cells), unique=True))
    n = len(chosen)
    actions = np.array(draw(st.lists(st.integers(0, 4), min_size=n, max_size=n)))
    frozen = np.array(draw(st.lists(st.booleans(), min_size=n, max_size=n)))
    return free, cells[chosen], actions, frozen


def wanted_cells(free: np.ndarray, positions: np.ndarray, actions: np.ndarray, frozen: np.ndarray) -> np.ndarray:
    """Where each agent would go alone: its action's cell if free, else its own (an independent restatement)."""
    out = positions.copy()
    for agent, (cell, action) in enumerate(zip(positions, actions)):
        row, col = cell + DELTAS[action]
        if not frozen[agent] and 0 <= row < free.shape[0] and 0 <= col < free.shape[1] and free[row, col]:
            out[agent] = (row, col)
    return out


PROPERTY = settings(max_examples=400, deadline=None, database=None)


@PROPERTY
@given(situations(), st.sampled_from(list(Collisions)))
def test_no_two_agents_share_a_cell_or_swap_and_each_moves_as_asked_or_waits(
    situation: tuple[np.ndarray, ...], collisions: Collisions
) -> None:
    free, positions, actions, frozen = situation
    after = step(free, positions, actions, frozen, collisions)
    wanted = wanted_cells(free, positions, actions, frozen)
    n = len(positions)
    assert len({tuple(cell) for cell in after}) == n
    for i in range(n):
        assert (after[i] == positions[i]).all() or (after[i] == wanted[i]).all()  # 0 or 1 cell, the one asked for
        assert free[after[i][0], after[i][1]]
        for j in range(n):
            moved = i != j and not (positions[i] == positions[j]).all()
            assert not (moved and (after[i] == positions[j]).all() and (after[j] == positions[i]).all())
    assert (after[frozen] == positions[frozen]).all()


@PROPERTY
@given(situations(), st.sampled_from(list(Collisions)))
def test_an_agent_waits_only_when_its_move_would_collide(
    situation: tuple[np.ndarray, ...], collisions: Collisions
) -> None:
    free, positions, actions, frozen = situation
    after = step(free, positions, actions, frozen, collisions)
    wanted = wanted_cells(free, positions, actions, frozen)
    for i in range(len(positions)):
        if (wanted[i] == positions[i]).all() or (after[i] == wanted[i]).all():
            continue
        others = [j for j in range(len(positions)) if j != i]
        contested = any((after[j] == wanted[i]).all() or (wanted[j] == wanted[i]).all() for j in others)
        swap = any((positions[j] == wanted[i]).all() and (wanted[j] == positions[i]).all() for j in others)
        assert contested or swap, i


@PROPERTY
@given(situations(), st.randoms(use_true_random=False))
def test_the_default_rule_does_not_depend_on_the_agents_order(situation: tuple[np.ndarray, ...], rng: Any) -> None:
    free, positions, actions, frozen = situation
    order = list(range(len(positions)))
    rng.shuffle(order)
    after = step(free, positions, actions, frozen)
    permuted = step(free, positions[order], actions[order], frozen[order])
    back = np.empty_like(permuted)
    back[order] = permuted
    assert (back == after).all()


@PROPERTY
@given(situations())
def test_pogemas_rule_moves_every_agent_the_default_moves(situation: tuple[np.ndarray, ...]) -> None:
    free, positions, actions, frozen = situation
    default = step(free, positions, actions, frozen)
    lowest = step(free, positions, actions, frozen, LOWEST)
    moved = (default != positions).any(axis=1)
    assert (lowest[moved] == default[moved]).all()


# --- the rollout around the step ----------------------------------------------


class Scripted(Policy):
    """Test policy: the given actions step by step (then waits); records what it was handed."""

    name = "scripted"

    def __init__(self, script: list[list[int]]) -> None:
        super().__init__()
        self.script = script
        self.states: list[RolloutState] = []

    def act(self, state: RolloutState, ledger: InformationLedger) -> np.ndarray:
        self.states.append(state)
        if state.t < len(self.script):
            return np.array(self.script[state.t])
        return np.zeros(len(state.positions), dtype=np.int64)


class GoalSeeking(Policy):
    """Test policy: each agent takes a shortest-path step with probability
    ``bias`` (else a random action), seeded; records the actions it picked."""

    name = "goal-seeking"

    def __init__(self, bias: float) -> None:
        super().__init__()
        self.bias = bias
        self.picked: list[list[int]] = []

    def reset(self, instance: Any, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.distances = [distance_map(instance.grid, goal) for goal in instance.goals]

    def act(self, state: RolloutState, ledger: InformationLedger) -> np.ndarray:
        actions = self.rng.integers(0, 5, size=len(state.positions))
        for agent, (row, col) in enumerate(state.positions):
            if self.rng.random() < self.bias:
                actions[agent] = self._closer(self.distances[agent], row, col)
        self.picked.append([int(a) for a in actions])
        return actions

    @staticmethod
    def _closer(distance: np.ndarray, row: int, col: int) -> int:
        height, width = distance.shape
        for action in (U, D, L, R):
            r, c = row + DELTAS[action][0], col + DELTAS[action][1]
            if 0 <= r < height and 0 <= c < width and 0 <= distance[r, c] < distance[row, col]:
                return int(action)
        return int(S)


def context(agents: int, seed: int = 0) -> SolveContext:
    return SolveContext(time.monotonic() + 60, 60, seed, InformationLedger(agents))


def test_a_rollout_stops_when_all_are_home_and_freezes_arrived_agents() -> None:
    inst = instance(grid("....."), [(0, 0), (0, 3)], [(0, 1), (0, 4)])
    # Agent 0 arrives at step 1 and then keeps asking to move right: it stays; agent 1 arrives at step 2.
    policy = Scripted([[R, S], [R, R], [R, R], [R, R]])
    result = rollout(inst, policy, 10, context(2))
    assert result.success and result.steps == 2
    assert result.paths == [[(0, 0), (0, 1), (0, 1)], [(0, 3), (0, 3), (0, 4)]]
    assert validate(inst, result.paths) == []
    assert [s.arrived.tolist() for s in policy.states] == [[False, False], [True, False]]
    assert [s.previous_actions.tolist() for s in policy.states] == [[S, S], [R, S]]


def test_a_rollout_that_runs_out_of_steps_fails_and_policies_cannot_rewrite_the_record() -> None:
    inst = instance(grid("...."), [(0, 0)], [(0, 3)])
    policy = Scripted([[R]])
    result = rollout(inst, policy, 3, context(1))
    assert not result.success and result.steps == 3
    assert result.paths == [[(0, 0), (0, 1), (0, 1), (0, 1)]]
    with pytest.raises(ValueError, match="read-only"):
        policy.states[0].positions[0, 0] = 3


def test_the_papers_step_limits() -> None:
    assert [step_limit(m) for m in ("den312d", "warehouse-10-20-10-2-1", "random-32-32-20", "empty-8-8")] == [
        256,
        256,
        128,
        128,
    ]


# --- pogema ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def pogema_python() -> str:
    """The pogema interpreter, or a skip (a failure under ``HARNESS_REQUIRE_POGEMA=1``)."""
    path = os.environ.get("HARNESS_POGEMA_PYTHON") or str(ROOT / ".venv-pogema" / "bin" / "python")
    if not Path(path).is_file():
        why = f"no pogema interpreter at {path} (set HARNESS_POGEMA_PYTHON, or let .ci/run make .venv-pogema)"
        if os.environ.get("HARNESS_REQUIRE_POGEMA") == "1":
            pytest.fail(why + "; HARNESS_REQUIRE_POGEMA=1")
        pytest.skip(why)
    return path


def pogema(python: str, cases: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """pogema's replay of ``cases`` (see tests/pogema_replay.py)."""
    done = subprocess.run(
        [python, str(ROOT / "tests" / "pogema_replay.py")],
        input=json.dumps(cases),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    answer = json.loads(done.stdout)
    assert answer["version"] == "1.4.0"  # the version whose rules the module docstring describes
    return list(answer["results"])


def pogema_case(g: GridMap, starts: Any, goals: Any, actions: Any, radius: int = 4) -> dict[str, Any]:
    return {
        "map": (~g.free).astype(int).tolist(),
        "starts": [[int(r), int(c)] for r, c in starts],
        "goals": [[int(r), int(c)] for r, c in goals],
        "actions": [[int(a) for a in row] for row in actions],
        "collision_system": "soft",
        "obs_radius": radius,
    }


def test_pogema_steps_the_hand_made_collisions_as_the_lowest_index_rule(pogema_python: str) -> None:
    cases = []
    for case in CASES.values():
        g = grid(*case.rows)
        # A frozen agent stands on its goal; the others' goals lie elsewhere, so none waits for arriving.
        elsewhere = [tuple(int(x) for x in cell) for cell in np.argwhere(g.free)]
        goals = [
            cell if agent in case.frozen else next(c for c in elsewhere if c != cell)
            for agent, cell in enumerate(case.positions)
        ]
        cases.append(pogema_case(g, case.positions, goals, [case.actions]))
    results = pogema(pogema_python, cases)
    for (name, case), result in zip(CASES.items(), results):
        after = [tuple(cell) for cell in result["positions"][1]]
        assert after == (case.lowest or case.send_back), name
        assert (after == case.send_back) == (name not in DIFFERENT), name


def maps() -> dict[str, GridMap]:
    rng = np.random.default_rng(2024)
    obstacles = rng.random((12, 12)) < 0.25
    return {
        "open": grid(*["." * 8] * 8, name="open"),
        "random": GridMap("random", ~obstacles),
        "corridor": grid("@@@.@@@@.@@@", "............", "@@@@@@.@@@@@", name="corridor"),
    }


def episodes() -> list[tuple[str, int, int, float]]:
    """(map, agents, seed, bias): random actions (bias 0) and goal-seeking ones."""
    return [
        (name, agents, seed, bias)
        for name in ("open", "random", "corridor")
        for agents in (2, 6, 12)
        for seed in range(8)
        for bias in (0.0, 0.9)
    ]


def run_episode(g: GridMap, agents: int, seed: int, bias: float, collisions: Collisions) -> tuple[Any, Any, Any]:
    """A seeded instance on ``g`` and a rollout of the goal-seeking policy on it."""
    rng = np.random.default_rng(seed)
    cells = [tuple(int(x) for x in c) for c in np.argwhere(g.free)]
    starts = [cells[i] for i in rng.choice(len(cells), agents, replace=False)]
    goals = [cells[i] for i in rng.choice(len(cells), agents, replace=False)]
    inst = instance(g, starts, goals)
    policy = GoalSeeking(bias)
    result = rollout(inst, policy, 48, context(agents, seed), collisions)
    return inst, policy.picked, result


def test_pogema_replays_every_rollout_step_by_step_under_the_lowest_index_rule(pogema_python: str) -> None:
    grids, runs, cases = maps(), [], []
    for name, agents, seed, bias in episodes():
        inst, picked, result = run_episode(grids[name], agents, seed, bias, LOWEST)
        runs.append(result)
        cases.append(pogema_case(inst.grid, inst.starts, inst.goals, picked, radius=1 + seed % 4))
    results = pogema(pogema_python, cases)
    for (name, agents, seed, bias), ours, theirs in zip(episodes(), runs, results):
        positions = np.array(theirs["positions"]).transpose(1, 0, 2).tolist()
        assert [[list(cell) for cell in path] for path in ours.paths] == positions, (name, agents, seed, bias)
        assert ours.success == theirs["success"], (name, agents, seed, bias)
    successes = sum(r.success for r in runs)
    assert 0 < successes < len(runs)  # both outcomes were compared


def test_the_default_rule_differs_from_pogema_only_where_movers_meet_at_a_vertex(pogema_python: str) -> None:
    grids, cases, free = maps(), [], []
    for name, agents, seed, bias in episodes():
        inst, picked, _ = run_episode(grids[name], agents, seed, bias, SEND_BACK)
        cases.append(pogema_case(inst.grid, inst.starts, inst.goals, picked))
        free.append((inst.grid.free, np.array(inst.goals)))
    differing = 0
    for case, result, (grid_free, goals) in zip(cases, pogema(pogema_python, cases), free):
        trace = np.array(result["positions"])
        for t in range(len(trace) - 1):
            frozen = (trace[t] == goals).all(axis=1)
            actions = np.array(case["actions"][t])
            ours = step(grid_free, trace[t], actions, frozen)
            if (ours == trace[t + 1]).all():
                continue
            differing += 1
            wanted = wanted_cells(grid_free, trace[t], actions, frozen)
            moving = (wanted != trace[t]).any(axis=1)
            _, counts = np.unique(wanted[moving], axis=0, return_counts=True)
            assert (counts > 1).any(), (case, t)  # two movers wanted one cell
            assert (step(grid_free, trace[t], actions, frozen, LOWEST) == trace[t + 1]).all()
    assert differing > 0  # the difference was met, not avoided
