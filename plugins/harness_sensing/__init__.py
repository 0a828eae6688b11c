"""The sensing meters: what a decentralized method senses and is told, in IU.

The reproduced paper counts, for a learned method, every other agent inside an
agent's field of view at each timestep (summed over agents and time) plus every
message an agent receives. These meters count exactly that, each counting
choice a parameter whose default is the paper's reading:

- ``fov`` recounts what each agent would see along the run's own trajectories,
  so it measures any solver's paths (IC-MAPF's, CBS's), not only a rollout's;
- ``messages`` counts the ``message`` disclosures a policy recorded;
- ``global`` counts the ``global`` disclosures: what a method read beyond the
  view at test time (A* over the full map with other agents, central
  tie-breaking, ensembles), counted rather than hidden.

They measure only the runs they are asked for (``always = False``): ``harness
run --meter fov:radius=5``, an experiment's ``meters``, or a solver's own
``meters``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import numpy as np

from harness import InformationLedger, Instance, Meter, Parameter, Statistic, hookimpl
from harness.model import Path

__version__ = "0.1.0"

#: Timesteps of pairwise distances computed at once (bounds memory to about this many agent pairs).
CHUNK_PAIRS = 1_000_000


class FovMeter(Meter):
    """Other agents inside each agent's view, per timestep, along the run's paths.

    Past the end of its path an agent stays on its last cell (stay-at-target).
    An agent is *on its goal* at ``t`` when it has arrived for good: from ``t``
    to the end of its path it is at its goal. Timesteps ``0 .. H-1`` are counted,
    ``H`` being the makespan (the last timestep an agent is not yet on its goal
    for good) or ``horizon``; these are the states agents act in, which are the
    states the rollout engine senses.
    """

    name = "fov"
    always: ClassVar[bool] = False
    parameters = {
        "radius": Parameter(4, "view radius r: the view is (2r+1) x (2r+1) cells (4: the paper's 9 x 9)", minimum=0),
        "shape": Parameter(
            "square",
            "the view: square (Chebyshev distance <= r, the box), diamond (Manhattan <= r), disc (Euclidean <= r)",
            choices=("square", "diamond", "disc"),
        ),
        "observe_at_goal": Parameter(True, "agents on their goal still observe (the paper: every agent, every step)"),
        "count_at_goal": Parameter(True, "agents on their goal are counted when seen"),
        "horizon": Parameter(
            0, "timesteps counted: 0 = until the makespan; N = the first N (agents wait on their last cell)", minimum=0
        ),
        "final_step": Parameter(False, "also count the horizon's last state, where no agent acts any more"),
    }
    figures = (
        Statistic(
            "fov_iu",
            "other agents inside each agent's view per timestep, summed over agents and timesteps",
            label="FOV",
            log=True,
            axis="agents seen in the field of view",
        ),
        Statistic("fov_iu_per_agent", "FOV IU per agent (mean)", label="FOV/agent"),
        Statistic("fov_iu_per_step", "FOV IU per timestep counted (mean)", label="FOV/step"),
    )

    def measure(self, instance: Instance, paths: Sequence[Path] | None, ledger: InformationLedger) -> dict[str, Any]:
        if paths is None or not paths:
            return {figure.name: None for figure in self.figures}
        positions, done = self._trajectories(instance, paths)
        steps = positions.shape[0]
        seen = self._count(positions, done)
        return {
            "fov_iu": seen,
            "fov_iu_per_agent": seen / len(paths),
            "fov_iu_per_step": seen / steps if steps else 0.0,
        }

    def _trajectories(self, instance: Instance, paths: Sequence[Path]) -> tuple[np.ndarray, np.ndarray]:
        """Every counted timestep's positions ``(T, n, 2)`` and who is on its goal ``(T, n)``."""
        lengths = np.array([len(path) for path in paths])
        arrival = np.array([_arrival(path, goal) for path, goal in zip(paths, instance.goals)])
        makespan = int(np.where(arrival >= 0, arrival, lengths - 1).max())
        end = (self.params["horizon"] or makespan) + int(self.params["final_step"])
        times = np.arange(end)
        positions = np.empty((end, len(paths), 2), dtype=np.int64)
        for agent, path in enumerate(paths):
            cells = np.asarray(path, dtype=np.int64).reshape(-1, 2)
            positions[:, agent] = cells[np.minimum(times, len(cells) - 1)]
        done = (arrival[None, :] >= 0) & (times[:, None] >= arrival[None, :])
        return positions, done

    def _count(self, positions: np.ndarray, done: np.ndarray) -> int:
        steps, agents = positions.shape[:2]
        observers = np.ones_like(done) if self.params["observe_at_goal"] else ~done
        counted = np.ones_like(done) if self.params["count_at_goal"] else ~done
        chunk = max(1, CHUNK_PAIRS // max(1, agents * agents))
        total = 0
        for first in range(0, steps, chunk):
            span = slice(first, first + chunk)
            offsets = np.abs(positions[span, :, None, :] - positions[span, None, :, :])
            inside = _inside(offsets, self.params["shape"], self.params["radius"])
            inside &= observers[span, :, None] & counted[span, None, :]
            inside[:, np.arange(agents), np.arange(agents)] = False
            total += int(inside.sum())
        return total


def _arrival(path: Path, goal: tuple[int, int]) -> int:
    """The first timestep from which the agent stays on its goal, or -1 if its path does not end there."""
    if tuple(path[-1]) != tuple(goal):
        return -1
    t = len(path) - 1
    while t > 0 and tuple(path[t - 1]) == tuple(goal):
        t -= 1
    return t


def _inside(offsets: np.ndarray, shape: str, radius: int) -> np.ndarray:
    """Which ``(..., 2)`` absolute offsets lie inside a view of ``shape`` and ``radius``."""
    if shape == "square":
        return np.asarray(offsets.max(axis=-1) <= radius)
    if shape == "diamond":
        return np.asarray(offsets.sum(axis=-1) <= radius)
    return np.asarray((offsets * offsets).sum(axis=-1) <= radius * radius)


class MessagesMeter(Meter):
    """Messages agents received: the ledger's ``message`` disclosures, one IU
    per item (an item names the sender, where it was and the timestep)."""

    name = "messages"
    always: ClassVar[bool] = False
    parameters = {
        "pair_once": Parameter(
            False,
            "count a message and one the other way between the same two agents in one timestep (a request and "
            "its reply) once, as DCC's own count does; default: every message received",
        ),
    }
    figures = (
        Statistic("message_iu", "messages received, summed over agents", label="messages", log=True),
        Statistic("message_iu_per_agent", "messages one agent received (mean)", label="messages/agent"),
    )

    def measure(self, instance: Instance, paths: Sequence[Path] | None, ledger: InformationLedger) -> dict[str, Any]:
        rows = _received(ledger, "message")
        count = _paired(rows) if self.params["pair_once"] else len(rows)
        return {"message_iu": count, "message_iu_per_agent": count / max(1, instance.agents)}


def _received(ledger: InformationLedger, kind: str) -> np.ndarray:
    """Every item of ``kind`` as ``(recipient, about, row, col, t)``; an item
    without a timestep takes its disclosure's ``at``."""
    parts = []
    for disclosure in ledger:
        if disclosure.kind == kind and disclosure.information_units:
            items = disclosure.items.astype(np.int64)
            t = np.where(items[:, 3] >= 0, items[:, 3], disclosure.at)
            parts.append(np.column_stack([np.full(len(items), disclosure.recipient), items[:, :3], t]))
    return np.concatenate(parts) if parts else np.zeros((0, 5), dtype=np.int64)


def _paired(rows: np.ndarray) -> int:
    """Messages with those the other way in one timestep matched into pairs,
    each pair and each unmatched message counting one: per pair of agents and
    timestep, the larger of the two directions' counts. A message from an
    unnamed sender has no other way and counts one."""
    anonymous = rows[:, 1] < 0
    named = rows[~anonymous]
    low, high = np.minimum(named[:, 0], named[:, 1]), np.maximum(named[:, 0], named[:, 1])
    forward = (named[:, 0] == low).astype(np.int64)
    keys, inverse = np.unique(np.column_stack([low, high, named[:, 4]]), axis=0, return_inverse=True)
    ways = np.zeros((len(keys), 2), dtype=np.int64)
    np.add.at(ways, (inverse.reshape(-1), forward), 1)
    return int(ways.max(axis=1).sum()) + int(anonymous.sum())


class GlobalMeter(Meter):
    """Information read beyond the view at test time: the ledger's ``global``
    disclosures, one IU per other agent's state read."""

    name = "global"
    always: ClassVar[bool] = False
    parameters = {
        "distinct": Parameter(
            False, "count each other agent's state once per reader, however often it was read (default: every read)"
        ),
    }
    figures = (
        Statistic("global_iu", "other agents' states read beyond the view, summed over agents", label="global"),
        Statistic("global_iu_per_agent", "global IU one agent read (mean)", label="global/agent"),
    )

    def measure(self, instance: Instance, paths: Sequence[Path] | None, ledger: InformationLedger) -> dict[str, Any]:
        rows = _received(ledger, "global")
        count = len(np.unique(rows, axis=0)) if self.params["distinct"] and len(rows) else len(rows)
        return {"global_iu": count, "global_iu_per_agent": count / max(1, instance.agents)}


@hookimpl
def register_meters(register: Callable[[type[Meter]], None]) -> None:
    register(FovMeter)
    register(MessagesMeter)
    register(GlobalMeter)
