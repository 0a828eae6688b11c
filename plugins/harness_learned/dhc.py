"""DHC (Ma, Luo, Ma, "Distributed Heuristic Multi-Agent Path Finding with
Communication", ICRA 2021): each agent's Q network reads its 6x9x9 view
(``harness.observations.observe_dcc``), keeps a GRU hidden state across steps,
and hears its nearest neighbours.

Communication, per step: agent i hears at most 2 others, the Euclidean-nearest
agents among those inside its 9x9 box (equal distances: the lower agent index
first); each round every agent attends over itself and those it hears, and
there are two rounds (same weights). Each hidden state heard is one message
(kind ``message`` in the ledger), so a step costs ``2 * sum_i(|mask_i| - 1)``
where ``mask_i`` is i and those it hears: independent of the weights. Every
agent runs the network each step, arrived ones included; the hidden state
after both rounds is carried to the next step; the action is the arg-max Q in
the method's order up, down, left, right, stay.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from harness.interfaces import RolloutState
from harness.ledger import InformationLedger
from harness.models import DHC
from harness.observations import neighbours_in_view

from .checkpoint import CheckpointSolver
from .dcc import VIEW_RADIUS, NetworkPolicy, disclose_messages

if TYPE_CHECKING:
    import torch

    from .nets.dhc import DHCNet

__version__ = "0.1.0"

#: How many agents each agent hears, and the rounds per step.
HEARD, ROUNDS = 2, 2


def heard(positions: np.ndarray, radius: int = VIEW_RADIUS, count: int = HEARD) -> np.ndarray:
    """``(n, n)`` bool: ``[i, j]`` when i hears j (j != i): j is among the
    ``count`` Euclidean-nearest agents inside i's ``(2r+1)`` box, ties to the
    lower index."""
    positions = np.asarray(positions).reshape(-1, 2)
    sees = neighbours_in_view(positions, radius)
    gap = positions[:, None, :] - positions[None, :, :]
    distance = np.where(sees, (gap**2).sum(axis=2), np.inf)
    nearest = np.argsort(distance, axis=1, kind="stable")[:, :count]
    rows = np.arange(len(positions))[:, None]
    hears = np.zeros_like(sees)
    hears[rows, nearest] = np.isfinite(distance[rows, nearest])
    return hears


class DHCPolicy(NetworkPolicy):
    """DHC's policy (see the module docstring)."""

    name = "dhc"
    weights = DHC

    @property
    def net(self) -> DHCNet:
        return self._net

    def network(self) -> torch.nn.Module:
        from .nets.dhc import DHCNet

        return DHCNet()

    def q_values(self, state: RolloutState, ledger: InformationLedger) -> torch.Tensor:
        hears = heard(state.positions)
        mask = hears | np.eye(len(hears), dtype=bool)
        hidden = self.net.remember(self.observe(state), self.hidden)
        self.hidden = self.net.comm(hidden, self.tensor(mask))
        for _ in range(ROUNDS):
            disclose_messages(ledger, hears, state.positions, state.t)
        return self.net.q_values(self.hidden)


class DHCSolver(CheckpointSolver):
    """``dhc`` as a solver: the policy run by the rollout engine."""

    name = "dhc"
    version = __version__
    policy = DHCPolicy
