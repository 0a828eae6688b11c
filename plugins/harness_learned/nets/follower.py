"""The Follower-lite network (Learn to Follow, Skrynnik et al., AAAI 2024) as
torch modules whose ``state_dict`` equals the published checkpoint's.

The layout is read from the published ONNX export (``follower-lite.onnx``,
opset 14): ``Conv(2->8, 3x3, pad 1)``, ``Relu``, ``Conv(8->8, 3x3, pad 1)``,
``Relu``, ``Conv(8->8, 3x3, pad 1)``, ``Add`` (with the first ``Relu``'s
output), ``Relu``, ``Reshape(-1, 392)`` (channel-major: ``8 x 7 x 7``), then two
``Gemm`` heads on that vector: the value (392 -> 1) and the action logits
(392 -> 5). The residual's skip input is the activated first convolution, not
the raw one: the original residual block applies an in-place ReLU first, so
what is added back is ``relu(x)``. There is no recurrence (the export's
``rnn_state`` input is passed straight through).
"""

from __future__ import annotations

import torch
from torch import nn

#: The network's input: 2 channels (obstacles and path; other agents) of a 7x7 view (radius 3).
CHANNELS, RADIUS = 2, 3
SIDE = 2 * RADIUS + 1
FILTERS = 8
ACTIONS = 5


class ResidualBlock(nn.Module):
    """``relu(x) + conv(relu(conv(relu(x))))``; ``res_block_core`` keeps the
    original indices (0 and 2 are the parameter-free ReLUs)."""

    def __init__(self, filters: int) -> None:
        super().__init__()
        self.res_block_core = nn.Sequential(
            nn.ReLU(),
            nn.Conv2d(filters, filters, 3, padding=1),
            nn.ReLU(),
            nn.Conv2d(filters, filters, 3, padding=1),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skip = torch.relu(x)
        return self.res_block_core(skip) + skip


class Encoder(nn.Module):
    """Convolution, one residual block, ReLU: ``(B, 2, 7, 7)`` to ``(B, 392)``."""

    def __init__(self) -> None:
        super().__init__()
        self.conv_head = nn.Sequential(
            nn.Conv2d(CHANNELS, FILTERS, 3, padding=1),
            ResidualBlock(FILTERS),
            nn.ReLU(),
        )

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.conv_head(obs).flatten(1)


class ActionParameterization(nn.Module):
    """The policy head: one linear layer to the five action logits."""

    def __init__(self, features: int) -> None:
        super().__init__()
        self.distribution_linear = nn.Linear(features, ACTIONS)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.distribution_linear(features)


class FollowerLiteNet(nn.Module):
    """Observations ``(B, 2, 7, 7)`` to action logits ``(B, 5)`` (pogema's
    order: stay, up, down, left, right) and values ``(B,)``."""

    def __init__(self) -> None:
        super().__init__()
        features = FILTERS * SIDE * SIDE
        self.encoder = Encoder()
        self.critic_linear = nn.Linear(features, 1)
        self.action_parameterization = ActionParameterization(features)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        features = self.encoder(obs)
        return self.action_parameterization(features), self.critic_linear(features).squeeze(1)
