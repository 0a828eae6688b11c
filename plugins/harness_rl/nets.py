"""The paper's networks (IC-MAPF appendix, "Neural Network Architecture"):
``ResNetDQN`` for DDQN and ``PPOActorCritic`` for PPO, in torch, both built
from a ``NetworkSize``.

Both take the observation of ``harness_rl.env`` batched: ``grid``
``(B, CHANNELS, H, W)`` (obstacles, agent, goal, dynamic / alert, x, y) and
``features`` ``(B, FEATURES)`` (unit vector to the goal, distance), for any
``H, W`` (the pooling is adaptive), so a network trained on 11x11 mazes runs on
MovingAI maps. The shared encoder, with the paper's widths in brackets:

1. stem: 3x3 conv (6 -> ``stem`` [32]) + BatchNorm + ReLU, then residual
   blocks of dilation 1 and 2;
2. early fusion: the features through Linear (3 -> ``fusion`` [16]), tiled
   over ``H x W`` and concatenated after the conv features, then 3x3 conv
   (``stem + fusion`` -> ``stem``) + BatchNorm + ReLU;
3. stage 1: 3x3 conv, stride 2 (-> ``stage1`` [64]) + BatchNorm + ReLU,
   residual blocks of dilation 2 and 4;
4. stage 2: 3x3 conv, stride 2 (-> ``stage2`` [128]) + BatchNorm + ReLU,
   residual blocks of dilation 4 and 1;
5. AdaptiveAvgPool2d to a ``stage2`` vector ``u``;
6. late fusion: Linear (3 -> ``hidden`` [256]) + ReLU of the features and
   Linear (``stage2`` -> ``hidden``) + ReLU of ``u``, concatenated, then
   Linear (``2 hidden`` -> ``hidden``) + ReLU: the embedding.

``ResNetDQN`` adds Linear (``hidden`` -> 5), the Q-values in
``harness.rollout.Action`` order. ``PPOActorCritic`` adds an actor GRUCell
(``hidden`` -> ``hidden``) then Linear (-> 5 logits) and a critic GRUCell
then Linear (-> 1 value), each cell fed the embedding and its own hidden
state.

Readings where the appendix is silent or inconsistent:

- A residual block is He et al.'s basic block: conv + BatchNorm + ReLU, conv
  + BatchNorm, the input added, ReLU; both convs 3x3 with the block's dilation
  and padding equal to it, so ``H x W`` is kept.
- Convolutions keep their bias (``nn.Conv2d``'s default) although BatchNorm
  follows: the appendix zeroes "all biases", so it has some.
- The early-fusion projection is linear ("project"); the two late-fusion maps
  end in a ReLU like the layer after them.
- The PPO encoder: the appendix says "Steps 1-4 from ResNetDQN" yet gives it a
  256-dim embedding and lists pooling among what is shared; the encoder here is
  everything before ResNetDQN's output layer (steps 1-6 above), which is the
  only reading that yields that embedding.
- The recurrent state is the caller's: zeros at an episode's start
  (``initial_state``), then what the last call returned.
- Xavier-uniform (gain 1) for every conv, linear and GRU weight matrix (a
  GRUCell's stacked ``(3 hidden, in)`` matrices each as one), zero biases;
  BatchNorm starts at weight 1, bias 0 (torch's own).
- BatchNorm's mode is the caller's: ``eval()`` for acting and for a batch of
  one.
"""

from __future__ import annotations

from dataclasses import astuple, dataclass
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from .env import ACTIONS, CHANNELS, FEATURES

#: Dilations of the two residual blocks of the stem, stage 1 and stage 2.
DILATIONS = ((1, 2), (2, 4), (4, 1))


@dataclass(frozen=True)
class NetworkSize:
    """Layer widths of the encoder (see the module docstring for where each is used)."""

    stem: int
    fusion: int
    stage1: int
    stage2: int
    hidden: int

    def __post_init__(self) -> None:
        if min(astuple(self)) < 1:
            raise ValueError(f"every width of {self} must be at least 1")


#: The appendix's widths.
PAPER = NetworkSize(stem=32, fusion=16, stage1=64, stage2=128, hidden=256)
#: Half of every width (about a quarter of the arithmetic and of the parameters): the ``cpu`` preset's.
CPU = NetworkSize(stem=16, fusion=8, stage1=32, stage2=64, hidden=128)


def conv3x3(inputs: int, outputs: int, stride: int = 1, dilation: int = 1) -> nn.Conv2d:
    return nn.Conv2d(inputs, outputs, 3, stride=stride, padding=dilation, dilation=dilation)


def conv_bn_relu(inputs: int, outputs: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(conv3x3(inputs, outputs, stride), nn.BatchNorm2d(outputs), nn.ReLU())


class ResidualBlock(nn.Module):
    """A basic residual block keeping ``channels`` and the spatial size."""

    def __init__(self, channels: int, dilation: int) -> None:
        super().__init__()
        self.conv1 = conv3x3(channels, channels, dilation=dilation)
        self.bn1 = nn.BatchNorm2d(channels)
        self.conv2 = conv3x3(channels, channels, dilation=dilation)
        self.bn2 = nn.BatchNorm2d(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        return F.relu(x + self.bn2(self.conv2(y)))


def stage(inputs: int, outputs: int, stride: int, dilations: tuple[int, int]) -> nn.Sequential:
    """A conv + BatchNorm + ReLU to ``outputs`` channels, then a residual block per dilation."""
    return nn.Sequential(conv_bn_relu(inputs, outputs, stride), *(ResidualBlock(outputs, d) for d in dilations))


class Encoder(nn.Module):
    """The shared ResNet encoder: observation to a ``size.hidden`` embedding."""

    def __init__(self, size: NetworkSize) -> None:
        super().__init__()
        stem, stage1, stage2 = DILATIONS
        self.stem = stage(CHANNELS, size.stem, 1, stem)
        self.project = nn.Linear(FEATURES, size.fusion)
        self.fuse = conv_bn_relu(size.stem + size.fusion, size.stem)
        self.stage1 = stage(size.stem, size.stage1, 2, stage1)
        self.stage2 = stage(size.stage1, size.stage2, 2, stage2)
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.late_features = nn.Linear(FEATURES, size.hidden)
        self.late_pooled = nn.Linear(size.stage2, size.hidden)
        self.late = nn.Linear(2 * size.hidden, size.hidden)

    def forward(self, grid: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        x = self.stem(grid)
        tiled = self.project(features)[:, :, None, None].expand(-1, -1, x.shape[2], x.shape[3])
        x = self.fuse(torch.cat([x, tiled], dim=1))
        pooled = self.pool(self.stage2(self.stage1(x))).flatten(1)
        late = torch.cat([F.relu(self.late_features(features)), F.relu(self.late_pooled(pooled))], dim=1)
        return F.relu(self.late(late))


def xavier_init(module: nn.Module) -> None:
    """Xavier-uniform weights and zero biases for every conv, linear and GRU cell in ``module``."""
    for layer in module.modules():
        if isinstance(layer, nn.Conv2d | nn.Linear):
            nn.init.xavier_uniform_(layer.weight)
            if layer.bias is not None:
                nn.init.zeros_(layer.bias)
        elif isinstance(layer, nn.GRUCell):
            nn.init.xavier_uniform_(layer.weight_ih)
            nn.init.xavier_uniform_(layer.weight_hh)
            nn.init.zeros_(layer.bias_ih)
            nn.init.zeros_(layer.bias_hh)


class ResNetDQN(nn.Module):
    """Q-values ``(B, ACTIONS)`` of an observation batch."""

    def __init__(self, size: NetworkSize = PAPER) -> None:
        super().__init__()
        self.size = size
        self.encoder = Encoder(size)
        self.q = nn.Linear(size.hidden, ACTIONS)
        xavier_init(self)

    def forward(self, grid: torch.Tensor, features: torch.Tensor) -> torch.Tensor:
        return self.q(self.encoder(grid, features))


class RecurrentState(NamedTuple):
    """The actor's and the critic's GRU hidden states, each ``(B, size.hidden)``."""

    actor: torch.Tensor
    critic: torch.Tensor


class ActorCriticOutput(NamedTuple):
    """Action ``logits`` ``(B, ACTIONS)``, ``value`` ``(B,)`` and the next recurrent ``state``."""

    logits: torch.Tensor
    value: torch.Tensor
    state: RecurrentState


class PPOActorCritic(nn.Module):
    """The shared encoder with a GRU actor head and a GRU critic head."""

    def __init__(self, size: NetworkSize = PAPER) -> None:
        super().__init__()
        self.size = size
        self.encoder = Encoder(size)
        self.actor = nn.GRUCell(size.hidden, size.hidden)
        self.policy = nn.Linear(size.hidden, ACTIONS)
        self.critic = nn.GRUCell(size.hidden, size.hidden)
        self.value = nn.Linear(size.hidden, 1)
        xavier_init(self)

    def initial_state(self, batch: int) -> RecurrentState:
        """Zero hidden states for ``batch`` episodes starting, on this network's device."""
        zeros = self.value.weight.new_zeros((batch, self.size.hidden))
        return RecurrentState(zeros, zeros.clone())

    def forward(
        self, grid: torch.Tensor, features: torch.Tensor, state: RecurrentState | None = None
    ) -> ActorCriticOutput:
        """One step; ``state`` ``None`` is ``initial_state``."""
        if state is None:
            state = self.initial_state(grid.shape[0])
        embedding = self.encoder(grid, features)
        actor = self.actor(embedding, state.actor)
        critic = self.critic(embedding, state.critic)
        return ActorCriticOutput(self.policy(actor), self.value(critic).squeeze(1), RecurrentState(actor, critic))
