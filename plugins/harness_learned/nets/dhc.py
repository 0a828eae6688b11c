"""The DHC network (Ma, Luo, Ma, "Distributed Heuristic Multi-Agent Path
Finding with Communication", ICRA 2021) as torch modules whose ``state_dict``
keys and shapes equal the published checkpoint's.

Written from the layer list in ``learned-baselines.md`` (no code of theirs):

- ``obs_encoder``: a 3x3 convolution 6 -> 128 without padding (9x9 -> 7x7),
  ReLU, three residual blocks of two 3x3 convolutions (padding 1, so 7x7
  stays), a 1x1 convolution to 16 channels, ReLU, flattened: 16 x 7 x 7 = 784,
  the published ``recurrent`` input size (the published indices 0, 2-4 and 5
  hold the parameters; 1 and 6 are the ReLUs);
- ``recurrent``: GRUCell(784 -> 256);
- ``comm``: multi-head dot-product attention of each agent over itself and
  the (at most 2) agents it hears (W_Q, W_K, W_V 256 -> 128; W_O 128 -> 64
  without bias), into ``update_cell`` GRUCell(64 -> 256); run twice per step
  with the same weights;
- dueling head: ``Q = state + adv - mean(adv)``.

Readings the facts leave open, not checkable without the original code: the
number of heads (4 x 32 here, as DCC's), the residual block's form
(``relu(x + conv(relu(conv(x))))``) and the ReLU after the 1x1 convolution.
Actions are the method's order: up, down, left, right, stay.
"""

from __future__ import annotations

import torch
from torch import nn

from .dcc import ACTIONS, CHANNELS, HIDDEN, edge_attention

FILTERS, BLOCKS = 128, 3
SQUEEZED = 16
VIEW_AFTER_CONV = 7
HEADS, HEAD_SIZE = 4, 32
MESSAGE = 64
ROUNDS = 2


class ResidualBlock(nn.Module):
    """``relu(x + block2(relu(block1(x))))``, 3x3 convolutions with padding 1."""

    def __init__(self, filters: int) -> None:
        super().__init__()
        self.block1 = nn.Conv2d(filters, filters, 3, padding=1)
        self.block2 = nn.Conv2d(filters, filters, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.relu(x + self.block2(torch.relu(self.block1(x))))


class SelfAttention(nn.Module):
    """Each agent's attention over itself and the agents it hears."""

    def __init__(self) -> None:
        super().__init__()
        self.W_Q = nn.Linear(HIDDEN, HEADS * HEAD_SIZE)
        self.W_K = nn.Linear(HIDDEN, HEADS * HEAD_SIZE)
        self.W_V = nn.Linear(HIDDEN, HEADS * HEAD_SIZE)
        self.W_O = nn.Linear(HEADS * HEAD_SIZE, MESSAGE, bias=False)

    def forward(self, hidden: torch.Tensor, hears: torch.Tensor) -> torch.Tensor:
        """``(n, 64)``; ``hears[i, j]``: i attends to j (the diagonal set)."""
        receiver, sender = hears.nonzero(as_tuple=True)
        shape = (-1, HEADS, HEAD_SIZE)
        query = self.W_Q(hidden).view(shape)[receiver]
        key = self.W_K(hidden).view(shape)[sender]
        value = self.W_V(hidden).view(shape)[sender]
        return self.W_O(edge_attention(query, key, value, receiver))


class Communication(nn.Module):
    """``ROUNDS`` rounds of attention, each gated into the hidden state."""

    def __init__(self) -> None:
        super().__init__()
        self.self_attn = SelfAttention()
        self.update_cell = nn.GRUCell(MESSAGE, HIDDEN)

    def forward(self, hidden: torch.Tensor, hears: torch.Tensor) -> torch.Tensor:
        for _ in range(ROUNDS):
            hidden = self.update_cell(self.self_attn(hidden, hears), hidden)
        return hidden


class DHCNet(nn.Module):
    """Observations ``(B, 6, 9, 9)`` and hidden states ``(B, 256)`` to Q values
    ``(B, 5)`` (up, down, left, right, stay) and the new hidden states."""

    def __init__(self) -> None:
        super().__init__()
        blocks = [ResidualBlock(FILTERS) for _ in range(BLOCKS)]
        self.obs_encoder = nn.Sequential(
            nn.Conv2d(CHANNELS, FILTERS, 3),
            nn.ReLU(),
            *blocks,
            nn.Conv2d(FILTERS, SQUEEZED, 1),
            nn.ReLU(),
            nn.Flatten(),
        )
        self.recurrent = nn.GRUCell(SQUEEZED * VIEW_AFTER_CONV * VIEW_AFTER_CONV, HIDDEN)
        self.comm = Communication()
        self.adv = nn.Linear(HIDDEN, ACTIONS)
        self.state = nn.Linear(HIDDEN, 1)

    def remember(self, obs: torch.Tensor, hidden: torch.Tensor) -> torch.Tensor:
        """The hidden state after this step's observation, before any message."""
        return self.recurrent(self.obs_encoder(obs), hidden)

    def q_values(self, hidden: torch.Tensor) -> torch.Tensor:
        advantage = self.adv(hidden)
        return self.state(hidden) + advantage - advantage.mean(dim=1, keepdim=True)

    def forward(
        self, obs: torch.Tensor, hidden: torch.Tensor, hears: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Q values after both rounds, and the new hidden states; ``hears``
        ``(B, B)`` bool with a set diagonal."""
        hidden = self.comm(self.remember(obs, hidden), hears)
        return self.q_values(hidden), hidden
