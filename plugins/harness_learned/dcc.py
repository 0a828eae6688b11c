"""DCC (Ma, Luo, Pan, "Learning Selective Communication for Multi-Agent Path
Finding", 2021): each agent's Q network reads its 6x9x9 view
(``harness.observations.observe_dcc``) and its last action, keeps a GRU hidden
state across steps, and talks only to the neighbours that matter.

Selective communication, per step: agent i's network is run again once for
each agent j inside its 9x9 box with j removed from i's view (j's cell cleared
in the agent channel); when i's greedy action changes, i sends j a request
and j replies. Both are messages (kind ``message`` in the ledger, one item per
message received), so a step costs ``2 * sum(requests)``; which pairs talk
depends on the weights. The decision uses the hidden state before any message,
the network as it is without communication.

Every agent runs the network each step, arrived ones included: they stand in
others' views and answer requests (the engine keeps them on their goals, so
their own action is unused). The hidden state after both rounds is carried to
the next step. The greedy action is the arg-max Q (first on a tie), in the
method's order up, down, left, right, stay, mapped to ``harness.rollout.Action``.

``NetworkPolicy`` is shared with DHC and EPH: weights (``--param
weights=PATH``, else the copy ``harness models fetch NAME`` stored: without
either a run is refused in one line) and the device; their solvers are
``CheckpointSolver``s (the weights' SHA-256 in every result). torch is imported only when a network is
loaded, so without it the plugin is listed as unavailable, not broken.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from harness import Instance
from harness.interfaces import Policy, RolloutState
from harness.ledger import InformationLedger
from harness.models import DCC, ResolvedWeights, Weights, check_state_dict, load_state_dict, resolve_weights
from harness.observations import neighbours_in_view, observe_dcc
from harness.rollout import Action

from .checkpoint import NETWORK_PARAMETERS, CheckpointSolver, pick_device

if TYPE_CHECKING:
    import torch

    from .nets.dcc import DCCNet

__version__ = "0.1.0"

#: The methods' action order (up, down, left, right, stay) as ``harness.rollout.Action`` codes.
METHOD_ACTIONS = np.array([Action.UP, Action.DOWN, Action.LEFT, Action.RIGHT, Action.STAY], dtype=np.int64)
#: ``TO_METHOD[code]``: the methods' index of a ``harness.rollout.Action`` code.
TO_METHOD = np.argsort(METHOD_ACTIONS)
VIEW_RADIUS = 4


def disclose_messages(ledger: InformationLedger, receives: np.ndarray, positions: np.ndarray, t: int) -> int:
    """Record one ``message`` item per True ``receives[recipient, sender]``
    (the sender's cell at ``t``); the number recorded."""
    for recipient in np.flatnonzero(receives.any(axis=1)):
        senders = np.flatnonzero(receives[recipient])
        items = np.column_stack([senders, positions[senders], np.full(len(senders), t)])
        ledger.disclose(int(recipient), "message", items, at=t)
    return int(receives.sum())


class NetworkPolicy(Policy):
    """A Q-network policy with a GRU hidden state per agent: loads the
    declared ``weights`` into ``network()`` on first use and acts greedily."""

    requires = ("torch",)
    radius = VIEW_RADIUS
    weights: ClassVar[Weights]
    parameters = NETWORK_PARAMETERS

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self.resolved: ResolvedWeights = resolve_weights(self.weights, self.params["weights"])
        self._net: Any = None

    def network(self) -> torch.nn.Module:
        """A fresh network of the method (no weights)."""
        raise NotImplementedError

    def reset(self, instance: Instance, seed: int) -> None:
        """Load the network on first use; every agent's hidden state starts at
        zero. Nothing is random (greedy actions), so ``seed`` changes nothing."""
        import torch

        if self._net is None:
            self.device = pick_device(self.name, self.params["device"])
            net = self.network()
            check_state_dict(net, load_state_dict(self.weights, self.resolved.path), str(self.resolved.path))
            self._net = net.to(self.device).eval()
        self.hidden = torch.zeros((instance.agents, 256), device=self.device)

    def tensor(self, array: np.ndarray) -> torch.Tensor:
        import torch

        return torch.tensor(array, device=self.device)

    def observe(self, state: RolloutState) -> torch.Tensor:
        return self.tensor(observe_dcc(state, VIEW_RADIUS))

    def q_values(self, state: RolloutState, ledger: InformationLedger) -> torch.Tensor:
        """Every agent's Q values ``(n, 5)`` in the method's order, messages recorded."""
        raise NotImplementedError

    def act(self, state: RolloutState, ledger: InformationLedger) -> np.ndarray:
        import torch

        with torch.no_grad():
            greedy = self.q_values(state, ledger).argmax(dim=1)
        return METHOD_ACTIONS[greedy.cpu().numpy()]


class DCCPolicy(NetworkPolicy):
    """DCC's policy (see the module docstring)."""

    name = "dcc"
    weights = DCC

    @property
    def net(self) -> DCCNet:
        return self._net

    def network(self) -> torch.nn.Module:
        from .nets.dcc import DCCNet

        return DCCNet()

    def q_values(self, state: RolloutState, ledger: InformationLedger) -> torch.Tensor:
        obs = self.observe(state)
        last = self.tensor(TO_METHOD[state.previous_actions])
        hidden = self.net.remember(obs, last, self.hidden)
        requests = self.requests(obs, last, hidden, state.positions)
        where = self.tensor(state.positions)
        self.hidden = self.net.comm(hidden, where, self.tensor(requests))
        disclose_messages(ledger, requests.T, state.positions, state.t)
        disclose_messages(ledger, requests, state.positions, state.t)
        return self.net.q_values(self.hidden)

    def requests(
        self, obs: torch.Tensor, last: torch.Tensor, hidden: torch.Tensor, positions: np.ndarray
    ) -> np.ndarray:
        """``(n, n)`` bool: i requests j when removing j from i's view changes
        i's greedy action; every (i, j) pair is one row of a single batch."""
        asking, asked = np.nonzero(neighbours_in_view(positions, VIEW_RADIUS))
        requests = np.zeros((len(positions), len(positions)), dtype=bool)
        if not len(asking):
            return requests
        rows = self.tensor(asking)
        offset = self.tensor(positions[asked] - positions[asking] + VIEW_RADIUS)
        without = obs[rows].clone()
        without[self.tensor(np.arange(len(asking))), 0, offset[:, 0], offset[:, 1]] = 0.0
        alone = self.net.q_values(self.net.remember(without, last[rows], self.hidden[rows])).argmax(dim=1)
        changed = (alone != self.net.q_values(hidden).argmax(dim=1)[rows]).cpu().numpy()
        requests[asking[changed], asked[changed]] = True
        return requests


class DCCSolver(CheckpointSolver):
    """``dcc`` as a solver: the policy run by the rollout engine."""

    name = "dcc"
    version = __version__
    policy = DCCPolicy
