"""The sensing meters against counts made here by hand and by brute force:
``fov`` along hand-made and random trajectories under every counting choice,
``messages`` and ``global`` on hand-made ledgers."""

from __future__ import annotations

import random
import time
from typing import Any

import numpy as np
import pytest

import harness_sensing
from harness import InformationLedger, Instance, SolveContext
from harness.interfaces import Policy, RolloutState
from harness.rollout import rollout
from harness.testing import grid, instance, meter_checks
from harness_sensing import FovMeter, GlobalMeter, MessagesMeter

Cell = tuple[int, int]
OPEN = grid(*["." * 12] * 12)


@pytest.mark.parametrize("meter", [FovMeter, MessagesMeter, GlobalMeter])
def test_conformance(meter: Any) -> None:
    for check in meter_checks(meter):
        check()


def brute_fov(paths: list[list[Cell]], goals: list[Cell], **choices: Any) -> int:
    """The stated definition, one agent pair and timestep at a time."""
    radius = choices.get("radius", 4)
    shape = choices.get("shape", "square")
    n = len(paths)

    def at(i: int, t: int) -> Cell:
        return paths[i][min(t, len(paths[i]) - 1)]

    def on_goal(i: int, t: int) -> bool:  # there from t to the end of its path
        return at(i, t) == goals[i] and all(cell == goals[i] for cell in paths[i][t:])

    def done_at(i: int) -> int:
        for t in range(len(paths[i])):
            if on_goal(i, t):
                return t
        return len(paths[i]) - 1

    def sees(a: Cell, b: Cell) -> bool:
        dr, dc = abs(a[0] - b[0]), abs(a[1] - b[1])
        if shape == "square":
            return max(dr, dc) <= radius
        if shape == "diamond":
            return dr + dc <= radius
        return dr * dr + dc * dc <= radius * radius

    end = choices.get("horizon", 0) or max(done_at(i) for i in range(n))
    count = 0
    for t in range(end + int(choices.get("final_step", False))):
        for i in range(n):
            if not choices.get("observe_at_goal", True) and on_goal(i, t):
                continue
            for j in range(n):
                if j == i or (not choices.get("count_at_goal", True) and on_goal(j, t)):
                    continue
                count += sees(at(i, t), at(j, t))
    return count


def fov(paths: list[list[Cell]], goals: list[Cell], **choices: Any) -> dict[str, Any]:
    inst = instance(OPEN, [p[0] for p in paths], goals)
    return FovMeter(**choices).measure(inst, paths, InformationLedger(len(paths)))


# A corridor: A walks to its goal (arrives at 2), B waits on its goal, C steps onto its goal (arrives at 1).
CORRIDOR = [[(0, 0), (0, 1), (0, 2)], [(0, 4)], [(0, 7), (0, 6)]]
CORRIDOR_GOALS = [(0, 2), (0, 4), (0, 6)]


@pytest.mark.parametrize(
    ("choices", "expected"),
    [
        # makespan 2: t = 0 (A0 B4 C7) and t = 1 (A1 B4 C6); within 2 only B and C at t = 1, each seeing the other
        ({"radius": 2}, 2),
        # t = 2 as well (A2 B4 C6): A-B and B-C within 2, both ways
        ({"radius": 2, "final_step": True}, 6),
        # within 3: B-C at t = 0; A-B and B-C at t = 1
        ({"radius": 3}, 6),
        # B (on its goal from 0) and C (from 1) do not look: C sees B at t = 0, A sees B at t = 1
        ({"radius": 3, "observe_at_goal": False}, 2),
        # B and C on their goals are not counted: B sees C at t = 0, B sees A at t = 1
        ({"radius": 3, "count_at_goal": False}, 2),
        # only t = 0
        ({"radius": 3, "horizon": 1}, 2),
        # t = 0 .. 3, everyone waiting on a goal at t = 3: 0 + 2 + 4 + 4
        ({"radius": 2, "horizon": 4}, 10),
        ({"radius": 0}, 0),
    ],
)
def test_fov_on_a_corridor_counted_by_hand(choices: dict[str, Any], expected: int) -> None:
    measured = fov(CORRIDOR, CORRIDOR_GOALS, **choices)
    assert measured["fov_iu"] == expected == brute_fov(CORRIDOR, CORRIDOR_GOALS, **choices)
    assert measured["fov_iu_per_agent"] == expected / 3


@pytest.mark.parametrize(
    ("shape", "radius", "seen"),
    # two agents at (0, 0) and (2, 2): Chebyshev 2, Manhattan 4, Euclidean sqrt(8)
    [("square", 2, 2), ("diamond", 2, 0), ("disc", 2, 0), ("diamond", 4, 2), ("disc", 3, 2), ("square", 1, 0)],
)
def test_fov_shapes(shape: str, radius: int, seen: int) -> None:
    paths = [[(0, 0)], [(2, 2)]]
    assert fov(paths, [(0, 0), (2, 2)], shape=shape, radius=radius, horizon=1)["fov_iu"] == seen


def test_fov_of_agents_all_on_their_goals_is_nothing_to_count() -> None:
    measured = fov([[(0, 0)], [(0, 1)]], [(0, 0), (0, 1)])
    assert measured == {"fov_iu": 0, "fov_iu_per_agent": 0.0, "fov_iu_per_step": 0.0}


def test_fov_of_an_unsolved_run_is_not_measured() -> None:
    inst = instance(OPEN, [(0, 0), (0, 1)], [(0, 2), (0, 3)])
    measured = FovMeter().measure(inst, None, InformationLedger(2))
    assert measured == {"fov_iu": None, "fov_iu_per_agent": None, "fov_iu_per_step": None}


def random_walks(rng: random.Random) -> tuple[list[list[Cell]], list[Cell]]:
    """Random walks of random lengths on a 12 x 12 grid; about half end on their goal (with a few waits there)."""
    paths, goals = [], []
    for _ in range(rng.randint(1, 9)):
        cell = (rng.randrange(12), rng.randrange(12))
        path = [cell]
        for _ in range(rng.randint(0, 14)):
            dr, dc = rng.choice([(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)])
            cell = (min(11, max(0, cell[0] + dr)), min(11, max(0, cell[1] + dc)))
            path.append(cell)
        path += [cell] * rng.randint(0, 3)
        paths.append(path)
        goals.append(cell if rng.random() < 0.5 else (rng.randrange(12), rng.randrange(12)))
    return paths, goals


def random_choices(rng: random.Random) -> dict[str, Any]:
    return {
        "radius": rng.randint(0, 6),
        "shape": rng.choice(["square", "diamond", "disc"]),
        "observe_at_goal": rng.random() < 0.5,
        "count_at_goal": rng.random() < 0.5,
        "horizon": rng.choice([0, 0, rng.randint(1, 20)]),
        "final_step": rng.random() < 0.5,
    }


@pytest.mark.parametrize("seed", range(40))
def test_fov_equals_the_brute_force_count_on_random_trajectories(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    rng = random.Random(seed)
    if seed % 2:
        monkeypatch.setattr(harness_sensing, "CHUNK_PAIRS", rng.randint(1, 200))  # many chunks of timesteps
    paths, goals = random_walks(rng)
    for choices in [{}, random_choices(rng), random_choices(rng)]:
        measured = fov(paths, goals, **choices)
        expected = brute_fov(paths, goals, **choices)
        assert measured["fov_iu"] == expected, choices
        assert measured["fov_iu_per_agent"] == pytest.approx(expected / len(paths))


class Wander(Policy):
    """Random actions (seeded per episode), or towards the goal along rows then columns."""

    name = "wander"

    def reset(self, instance: Instance, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, state: RolloutState, ledger: InformationLedger) -> np.ndarray:
        towards = np.select(
            [state.goals[:, 0] < state.positions[:, 0], state.goals[:, 0] > state.positions[:, 0],
             state.goals[:, 1] < state.positions[:, 1], state.goals[:, 1] > state.positions[:, 1]],
            [1, 2, 3, 4], 0,
        )  # fmt: skip
        return np.where(self.rng.random(len(towards)) < 0.3, self.rng.integers(0, 5, len(towards)), towards)


@pytest.mark.parametrize("seed", range(6))
def test_fov_along_a_rollout_equals_what_the_engine_sensed(seed: int) -> None:
    rng = random.Random(seed)
    cells = rng.sample([(r, c) for r in range(12) for c in range(12)], 16)
    inst = instance(OPEN, cells[:8], cells[8:])
    ledger = InformationLedger(8)
    context = SolveContext(time.monotonic() + 60, 60, seed, ledger)
    done = rollout(inst, Wander(), 60, context)
    sensed = sum(d.information_units for d in ledger if d.kind == "fov")
    assert FovMeter().measure(inst, done.paths, ledger)["fov_iu"] == sensed == brute_fov(done.paths, list(inst.goals))


def ledger_with(agents: int, kind: str, disclosures: list[tuple[int, list[tuple[int, int, int, int]]]]) -> Any:
    ledger = InformationLedger(agents)
    for recipient, items in disclosures:
        ledger.disclose(recipient, kind, items, at=items[0][3] if items else -1)
    ledger.disclose(0, "fov", [(1, 0, 0, 0), (2, 0, 0, 0)])  # another kind: never counted
    return ledger


FOUR = instance(OPEN, [(0, i) for i in range(4)], [(1, i) for i in range(4)])


def messages(ledger: InformationLedger, **choices: Any) -> Any:
    return MessagesMeter(**choices).measure(FOUR, None, ledger)


def test_messages_count_every_message_received_or_pairs_once() -> None:
    ledger = ledger_with(4, "message", [
        (1, [(0, 0, 0, 5)]), (0, [(1, 0, 1, 5)]),  # a request 0 -> 1 and its reply at t = 5
        (2, [(0, 0, 0, 5), (0, 0, 0, 5)]), (0, [(2, 0, 2, 5)]),  # two rounds 0 -> 2, one back: a pair and one more
        (3, [(0, 0, 0, 6)]), (0, [(3, 0, 3, 7)]),  # different timesteps: no pair
        (3, [(-1, 4, 4, 6)]),  # an unnamed sender
    ])  # fmt: skip
    assert messages(ledger) == {"message_iu": 8, "message_iu_per_agent": 8 / 4}
    assert messages(ledger, pair_once=True)["message_iu"] == 1 + 2 + 2 + 1
    assert messages(InformationLedger(4), pair_once=True)["message_iu"] == 0


def test_a_message_without_a_timestep_takes_its_disclosures() -> None:
    ledger = InformationLedger(2)
    ledger.disclose(1, "message", [(0, 0, 0, -1)], at=3)
    ledger.disclose(0, "message", [(1, 0, 1, 3)], at=3)
    assert messages(ledger, pair_once=True)["message_iu"] == 1


def test_global_counts_every_read_or_each_state_once() -> None:
    ledger = ledger_with(4, "global", [
        (0, [(1, 2, 2, 0), (2, 3, 3, 0), (1, 2, 2, 0)]),  # agent 1's state read twice by agent 0
        (3, [(1, 2, 2, 0)]),  # and once by agent 3
        (0, [(1, 2, 3, 1)]),  # agent 1 at the next step
    ])  # fmt: skip
    assert GlobalMeter().measure(FOUR, None, ledger) == {"global_iu": 5, "global_iu_per_agent": 5 / 4}
    assert GlobalMeter(distinct=True).measure(FOUR, None, ledger)["global_iu"] == 4  # per reader: 3 + 1


def test_sensing_meters_are_opt_in_and_registered() -> None:
    registered: list[type] = []
    harness_sensing.register_meters(registered.append)
    assert registered == [FovMeter, MessagesMeter, GlobalMeter]
    assert all(meter.always is False for meter in registered)
