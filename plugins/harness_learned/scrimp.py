"""SCRIMP (Wang et al., IROS 2023): every agent sees a 3x3 window and a
7-vector, keeps an LSTM memory, and every step broadcasts a 512-d message that
every agent reads at the next step through a transformer layer over the whole
team (``nets.scrimp``).

Observation, per agent each step (``observe``): the 8 x 3 x 3 view of
``harness.observations.observe_scrimp`` (agents, own goal, other agents' goals
projected onto the view, obstacles, the four BFS heuristic channels up, down,
left, right) and the 7-vector ``(d_row, d_col)`` to the goal divided by its
length, the length, extrinsic reward, intrinsic reward, the smallest distance
to the episodic buffer, and the last action (as the network's action index).
The reward and episodic-buffer entries are SCRIMP's training signals, whose
constants are not in the reference this adapter was written from: they are fed
as 0, for every agent at every step.

Communication (metered as kind ``message``): the network's ``message`` of each
agent goes to every other agent every step, N(N-1) receptions per step,
recorded when sent with the sender's cell at that step; what an agent reads at
step t is the team's messages of step t-1 (zeros at step 0).

Conflict tie-breaking (``tie_break``, on as SCRIMP runs): when two or more
agents would move into one cell that no agent stays on, each of them is tried
as the one that moves (the others stay); for each try every agent's next
cell is imagined (the engine's step rule), the network is run on every agent's
imagined observation (with the state and messages this step produced), and the
try whose extrinsic values summed over the team is highest wins. That reads
every agent's state centrally: each agent of a contested group is recorded
as reading every other agent's cell at that step (kind ``global``). The engine's
step rule then settles what is left (swaps, chains).

Actions are the greedy arg-max (``sample`` draws from the policy instead,
seeded by the run's seed). The network's action index is taken to be the
PRIMAL family's (stay, right, down, left, up in ``(row, col)``; ``ACTIONS``):
the reference does not list SCRIMP's action table, so this is a reading to
check against SCRIMP's code before trusting results with its real weights.
Agents on their goal stay (the engine freezes them; they still broadcast).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from harness import Instance, Parameter
from harness.interfaces import Policy, RolloutState
from harness.ledger import InformationLedger
from harness.models import SCRIMP, check_state_dict, load_state_dict, resolve_weights
from harness.observations import goal_vector, observe_scrimp
from harness.rollout import DELTAS, Action, step

from .checkpoint import NETWORK_PARAMETERS, CheckpointSolver, pick_device

if TYPE_CHECKING:
    import torch

    from .nets.scrimp import ScrimpNet, State

__version__ = "0.1.0"

#: The harness action of each of the network's action indices (see the module docstring).
ACTIONS = np.array([Action.STAY, Action.RIGHT, Action.DOWN, Action.LEFT, Action.UP], dtype=np.int64)
#: The network's index of each harness action.
NETWORK_INDEX = np.argsort(ACTIONS)
#: SCRIMP's view radius: a 3x3 window.
RADIUS = 1

#: The team's extrinsic value for each row of candidate actions ``(C, n)``: ``(C,)``.
TeamValue = Callable[[np.ndarray], np.ndarray]


def vectors(positions: np.ndarray, goals: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """float32 ``(n, 7)``: the 7-vector of each agent (see the module docstring)."""
    out = np.zeros((len(positions), 7), dtype=np.float32)
    out[:, :3] = goal_vector(positions, goals)
    out[:, 6] = NETWORK_INDEX[previous]
    return out


def observe(state: RolloutState) -> tuple[np.ndarray, np.ndarray]:
    """Every agent's view ``(n, 8, 3, 3)`` and 7-vector ``(n, 7)``."""
    return observe_scrimp(state, RADIUS), vectors(state.positions, state.goals, state.previous_actions)


def broadcast(ledger: InformationLedger, positions: np.ndarray, t: int) -> int:
    """Record every agent receiving every other agent's message of step ``t``;
    the receptions recorded, N(N-1)."""
    agents = len(positions)
    if agents < 2:
        return 0
    items = np.column_stack([np.arange(agents), positions, np.full(agents, t)])
    for recipient in range(agents):
        ledger.disclose(recipient, "message", np.delete(items, recipient, axis=0), at=t)
    return agents * (agents - 1)


def contested(free: np.ndarray, positions: np.ndarray, actions: np.ndarray, frozen: np.ndarray) -> list[np.ndarray]:
    """Groups (agent indices, ascending) of two or more agents moving into one
    cell no agent stays on; a move off the map or into an obstacle is staying."""
    height, width = free.shape
    wanted = positions + DELTAS[np.where(frozen, Action.STAY, actions)]
    inside = (wanted[:, 0] >= 0) & (wanted[:, 0] < height) & (wanted[:, 1] >= 0) & (wanted[:, 1] < width)
    moving = inside & (wanted != positions).any(axis=1)
    moving[moving] = free[wanted[moving, 0], wanted[moving, 1]]
    cells = wanted[:, 0] * width + wanted[:, 1]
    stayed_on = set((positions[~moving, 0] * width + positions[~moving, 1]).tolist())
    targets, counts = np.unique(cells[moving], return_counts=True)
    return [
        np.flatnonzero(moving & (cells == cell))
        for cell, count in zip(targets.tolist(), counts.tolist())
        if count > 1 and cell not in stayed_on
    ]


def break_ties(
    free: np.ndarray, positions: np.ndarray, actions: np.ndarray, frozen: np.ndarray, team_value: TeamValue
) -> tuple[np.ndarray, list[np.ndarray]]:
    """``actions`` with each contested group settled: the member whose move
    gives the highest ``team_value`` moves (the first on a tie), the others
    stay; and the groups settled."""
    settled = actions.copy()
    groups = contested(free, positions, settled, frozen)
    for group in groups:
        tries = np.repeat(settled[None], len(group), axis=0)
        for row, mover in enumerate(group):
            tries[row, group[group != mover]] = Action.STAY
        winner = group[int(np.argmax(team_value(tries)))]
        settled[group[group != winner]] = Action.STAY
    return settled, groups


def record_reads(ledger: InformationLedger, groups: list[np.ndarray], positions: np.ndarray, t: int) -> None:
    """Record, for each agent of a settled group, every other agent's cell as read (kind ``global``)."""
    agents = len(positions)
    items = np.column_stack([np.arange(agents), positions, np.full(agents, t)])
    for group in groups:
        for agent in group.tolist():
            ledger.disclose(agent, "global", np.delete(items, agent, axis=0), at=t)


class Scrimp(Policy):
    """SCRIMP's policy: observe, run the network for the team, broadcast,
    settle contested cells (see the module docstring)."""

    name = "scrimp"
    requires = ("torch",)
    radius = RADIUS
    weights = SCRIMP
    parameters = {
        **NETWORK_PARAMETERS,
        "tie_break": Parameter(
            True, "settle agents contesting a cell by the team's summed values (central: metered as global)"
        ),
        "sample": Parameter(False, "sample each action from the policy instead of taking the most likely"),
    }

    def __init__(self, **params: Any) -> None:
        """Find and load the checkpoint, so that a missing or misfit one is
        refused (one line) before any run."""
        super().__init__(**params)
        self.resolved = resolve_weights(SCRIMP, self.params["weights"])
        self._device = pick_device(self.name, self.params["device"])
        self._net = _network(str(self.resolved.path), self.resolved.sha256, str(self._device))

    def reset(self, instance: Instance, seed: int) -> None:
        from .nets.scrimp import initial_state

        self._state, self._messages = initial_state(1, instance.agents, self._device)
        self._rng = np.random.default_rng(seed)

    def act(self, state: RolloutState, ledger: InformationLedger) -> np.ndarray:
        import torch

        views, vector = observe(state)
        with torch.no_grad():
            out = self._net(*self._tensors(views, vector), self._state, self._messages)
        actions = np.where(state.arrived, Action.STAY, ACTIONS[self._choose(out.logits[0])])
        broadcast(ledger, state.positions, state.t)
        if self.params["tie_break"]:
            free, frozen = state.grid.free, state.arrived
            value = self._team_value(state, out.state, out.message)
            actions, groups = break_ties(free, state.positions, actions, frozen, value)
            record_reads(ledger, groups, state.positions, state.t)
        self._state, self._messages = out.state, out.message
        return actions

    def _tensors(self, views: np.ndarray, vector: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """A batch of teams' views and vectors (numpy, ``(n, ...)`` or ``(C, n, ...)``) on the device."""
        import torch

        batch = (-1, views.shape[-4]) if views.ndim == 5 else (1, len(views))
        device = self._device
        return (
            torch.from_numpy(views).to(device).reshape(*batch, *views.shape[-3:]),
            torch.from_numpy(vector).to(device).reshape(*batch, vector.shape[-1]),
        )

    def _choose(self, logits: torch.Tensor) -> np.ndarray:
        """The network's action index of each agent: the arg-max, or drawn with ``sample``."""
        import torch

        if not self.params["sample"]:
            return logits.argmax(dim=1).cpu().numpy()
        probabilities = torch.softmax(logits.double(), dim=1).cpu().numpy()
        draws = self._rng.random(len(probabilities))[:, None]
        return np.minimum((probabilities.cumsum(axis=1) < draws).sum(axis=1), len(ACTIONS) - 1)

    def _team_value(self, state: RolloutState, memory: State, messages: torch.Tensor) -> TeamValue:
        """The summed extrinsic value of the team at each try's imagined next cells."""
        import torch

        def value(tries: np.ndarray) -> np.ndarray:
            views, vector = [], []
            for actions in tries:
                moved = step(state.grid.free, state.positions, actions, state.arrived)
                imagined = RolloutState(state.grid, moved, state.goals, state.t + 1, state.arrived, actions)
                view, vec = observe(imagined)
                views.append(view)
                vector.append(vec)
            count = len(tries)
            team = tuple(part.expand(count, -1, -1) for part in memory)
            with torch.no_grad():
                out = self._net(*self._tensors(np.stack(views), np.stack(vector)), team, messages.expand(count, -1, -1))
            return out.value_ex.sum(dim=1).cpu().numpy()

        return value


@lru_cache(maxsize=2)
def _network(path: str, sha256: str, device: str) -> ScrimpNet:
    """The network with the checkpoint at ``path`` loaded (``strict=True``),
    in inference mode, once per file version and device; a file that does not
    load or fit is one line naming it."""
    from .nets.scrimp import ScrimpNet

    net = ScrimpNet()
    check_state_dict(net, load_state_dict(SCRIMP, Path(path)), label=path)
    return net.eval().to(device)


class ScrimpSolver(CheckpointSolver):
    """``scrimp`` as a solver: the policy run by the rollout engine; the
    checkpoint's SHA-256 and origin are stored with every result."""

    name = "scrimp"
    version = __version__
    policy = Scrimp
