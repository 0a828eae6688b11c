"""The SCRIMP network (Wang et al., "SCRIMP: Scalable Communication for
Reinforcement- and Imitation-Learning-Based Multi-Agent Pathfinding", IROS
2023) as a torch module whose ``state_dict`` keys and shapes equal the
published checkpoint's (75 tensors, 9,434,332 numbers).

Written from the layer list in ``learned-baselines.md`` and the key list of
``learned-baselines-state-dicts.txt`` (no code of theirs). One step for a
team of ``N`` agents (a batch of ``B`` teams):

- view encoder, on each agent's ``8 x 3 x 3`` view: three 2x2 convolutions
  with padding 1 (8 -> 128 -> 128 -> 128; 3 -> 4 -> 5 -> 6 cells a side), a
  2x2 max-pool (6 -> 3), three more (128 -> 256 -> 256 -> 256; 3 -> 6), a
  max-pool (6 -> 3), then a 3x3 convolution without padding to ``500 x 1 x 1``;
  the 7-vector through ``fully_connected_1`` (7 -> 12); both concatenated:
  ``x`` (512);
- ``h = relu(x + fully_connected_3(relu(fully_connected_2(x))))`` (the two
  FC with their residual);
- ``lstm_memory``: ``LSTMCell(512 -> 256)`` on ``h``;
- ``communication_layer``: the messages every agent broadcast at the previous
  step (``N x 512``; zeros at the first) plus the sinusoidal position table
  (``position_enc.pos_table``, a buffer, one row per agent index up to 1024),
  through one gated transformer layer over the agents (``GatedLayer``),
  unmasked: every agent attends to every agent's message;
- ``fully_connected_4`` on ``[communication (512), LSTM hidden (256), h (512)]``
  = 1280 -> 512, ReLU;
- heads on that: ``policy_layer`` (5 logits), ``value_layer_in`` and
  ``value_layer_ex`` (the intrinsic and extrinsic values), ``blocking_layer``
  (sigmoid: the chance the agent blocks another) and ``message_layer`` (the
  512-d message it broadcasts).

Readings the facts leave open, chosen here: ReLU after every convolution and
fully-connected layer except ``fully_connected_3`` (inside the residual) and
the heads; the flattened view features before the vector's in the concat; the
order of the 1280 (communication, LSTM hidden, ``h``: the only split of 1280
into the network's widths 512 + 256 + 512); the transformer reading the
previous step's messages (its width is the message's); the position table
added to the messages and holding the standard sinusoids (the checkpoint's
own table replaces it on load); the gated layer as in GTrXL (Parisotto et
al., 2019: pre-layer-norm, each sub-layer's ReLU output merged into the
stream by a GRU-style gate whose ``W`` acts on the sub-layer output and
``U`` on the stream, ``bg`` the update gate's bias, 2 at initialisation), no
dropout (inference). The key names fix where each tensor sits, not how it is
used: with the real weights unavailable here, equivalence to the original
network beyond the loaded keys and shapes is unchecked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

#: The view (8 channels of a 3x3 window, radius 1) and the 7-vector.
CHANNELS, RADIUS, VECTOR = 8, 1, 7
SIDE = 2 * RADIUS + 1
ACTIONS = 5
#: Widths: the encoder's output and message (``WIDTH``), the LSTM's hidden state (``MEMORY``).
WIDTH, MEMORY = 512, 256
HEADS, HEAD_SIZE, FEED_FORWARD = 8, 32, 1024
#: Rows of the position table: the most agents one team may have.
MAX_AGENTS = 1024

State = tuple[torch.Tensor, torch.Tensor]


def sinusoid_table(positions: int, width: int) -> torch.Tensor:
    """``(1, positions, width)``: ``sin`` on even and ``cos`` on odd columns of
    ``position / 10000^(2 i / width)`` (Vaswani et al., 2017)."""
    position = torch.arange(positions, dtype=torch.float64)[:, None]
    pair = torch.arange(width, dtype=torch.float64)[None, :] // 2
    angle = position / torch.pow(10000.0, 2 * pair / width)
    table = torch.where(torch.arange(width) % 2 == 0, torch.sin(angle), torch.cos(angle))
    return table.float()[None]


class PositionalEncoding(nn.Module):
    """Adds the row of ``pos_table`` of each agent's index to its message."""

    pos_table: torch.Tensor

    def __init__(self, width: int = WIDTH, positions: int = MAX_AGENTS) -> None:
        super().__init__()
        self.register_buffer("pos_table", sinusoid_table(positions, width))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[1] > self.pos_table.shape[1]:
            raise ValueError(f"SCRIMP's position table holds {self.pos_table.shape[1]} agents, not {x.shape[1]}")
        return x + self.pos_table[:, : x.shape[1]]


class GRUGate(nn.Module):
    """GTrXL's gate merging a sub-layer's output ``y`` into the stream ``x``:
    ``r = s(Wr y + Ur x)``, ``z = s(Wz y + Uz x - bg)``,
    ``g = tanh(Wg y + Ug (r * x))``, out ``(1 - z) x + z g``."""

    def __init__(self, width: int = WIDTH, bias: float = 2.0) -> None:
        super().__init__()
        self.bg = nn.Parameter(torch.full((width,), bias))
        self.Wr, self.Ur = nn.Linear(width, width), nn.Linear(width, width)
        self.Wz, self.Uz = nn.Linear(width, width), nn.Linear(width, width)
        self.Wg, self.Ug = nn.Linear(width, width), nn.Linear(width, width)

    def forward(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        reset = torch.sigmoid(self.Wr(y) + self.Ur(x))
        update = torch.sigmoid(self.Wz(y) + self.Uz(x) - self.bg)
        candidate = torch.tanh(self.Wg(y) + self.Ug(reset * x))
        return (1 - update) * x + update * candidate


class MultiHeadAttention(nn.Module):
    """Scaled dot-product self-attention of ``HEADS`` heads of ``HEAD_SIZE``
    over the agents, projections without bias."""

    def __init__(self, width: int = WIDTH, heads: int = HEADS, size: int = HEAD_SIZE) -> None:
        super().__init__()
        self.heads, self.size = heads, size
        self.w_qs = nn.Linear(width, heads * size, bias=False)
        self.w_ks = nn.Linear(width, heads * size, bias=False)
        self.w_vs = nn.Linear(width, heads * size, bias=False)
        self.fc = nn.Linear(heads * size, width, bias=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        batch, agents, _ = x.shape

        def split(projected: torch.Tensor) -> torch.Tensor:
            return projected.view(batch, agents, self.heads, self.size).transpose(1, 2)

        query, key, value = split(self.w_qs(x)), split(self.w_ks(x)), split(self.w_vs(x))
        weight = torch.softmax(query @ key.transpose(2, 3) / math.sqrt(self.size), dim=-1)
        mixed = (weight @ value).transpose(1, 2).reshape(batch, agents, self.heads * self.size)
        return self.fc(mixed)


class FeedForward(nn.Module):
    """``w_2(relu(w_1(x)))``, ``WIDTH -> FEED_FORWARD -> WIDTH``."""

    def __init__(self, width: int = WIDTH, hidden: int = FEED_FORWARD) -> None:
        super().__init__()
        self.w_1, self.w_2 = nn.Linear(width, hidden), nn.Linear(hidden, width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.w_2(torch.relu(self.w_1(x)))


class GatedLayer(nn.Module):
    """One GTrXL layer: ``x = gate1(x, relu(attn(norm1(x))))``, then
    ``gate2(x, relu(ffn(norm2(x))))``."""

    def __init__(self) -> None:
        super().__init__()
        self.gate1, self.gate2 = GRUGate(), GRUGate()
        self.slf_attn = MultiHeadAttention()
        self.pos_ffn = FeedForward()
        self.norm1, self.norm2 = nn.LayerNorm(WIDTH), nn.LayerNorm(WIDTH)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.gate1(x, torch.relu(self.slf_attn(self.norm1(x))))
        return self.gate2(x, torch.relu(self.pos_ffn(self.norm2(x))))


class Encoder(nn.Module):
    """The stack of gated layers (one in SCRIMP)."""

    def __init__(self, layers: int = 1) -> None:
        super().__init__()
        self.layer_stack = nn.ModuleList(GatedLayer() for _ in range(layers))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self.layer_stack:
            x = layer(x)
        return x


class Communication(nn.Module):
    """Every agent's view of the team's messages: ``(B, N, 512)`` to ``(B, N, 512)``."""

    def __init__(self) -> None:
        super().__init__()
        self.encoder = Encoder()
        self.position_enc = PositionalEncoding()

    def forward(self, messages: torch.Tensor) -> torch.Tensor:
        return self.encoder(self.position_enc(messages))


@dataclass
class Step:
    """What one step gives each agent: action ``logits`` ``(B, N, 5)``, the
    intrinsic and extrinsic values and the blocking estimate ``(B, N)``, the
    new LSTM ``state`` and the ``message`` it broadcasts ``(B, N, 512)``."""

    logits: torch.Tensor
    value_in: torch.Tensor
    value_ex: torch.Tensor
    blocking: torch.Tensor
    state: State
    message: torch.Tensor


class ScrimpNet(nn.Module):
    """One step of a team: views ``(B, N, 8, 3, 3)``, vectors ``(B, N, 7)``,
    the LSTM state ``(h, c)`` each ``(B, N, 256)`` and the messages of the step
    before ``(B, N, 512)`` to ``Step`` (see the module docstring)."""

    def __init__(self) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(CHANNELS, 128, 2, padding=1)
        self.conv1a = nn.Conv2d(128, 128, 2, padding=1)
        self.conv1b = nn.Conv2d(128, 128, 2, padding=1)
        self.pool1 = nn.MaxPool2d(2)
        self.conv2 = nn.Conv2d(128, 256, 2, padding=1)
        self.conv2a = nn.Conv2d(256, 256, 2, padding=1)
        self.conv2b = nn.Conv2d(256, 256, 2, padding=1)
        self.pool2 = nn.MaxPool2d(2)
        self.conv3 = nn.Conv2d(256, WIDTH - 12, 3)
        self.fully_connected_1 = nn.Linear(VECTOR, 12)
        self.fully_connected_2 = nn.Linear(WIDTH, WIDTH)
        self.fully_connected_3 = nn.Linear(WIDTH, WIDTH)
        self.lstm_memory = nn.LSTMCell(WIDTH, MEMORY)
        self.fully_connected_4 = nn.Linear(WIDTH + MEMORY + WIDTH, WIDTH)
        self.policy_layer = nn.Linear(WIDTH, ACTIONS)
        self.value_layer_in = nn.Linear(WIDTH, 1)
        self.value_layer_ex = nn.Linear(WIDTH, 1)
        self.blocking_layer = nn.Linear(WIDTH, 1)
        self.message_layer = nn.Linear(WIDTH, WIDTH)
        self.communication_layer = Communication()

    def encode(self, views: torch.Tensor, vectors: torch.Tensor) -> torch.Tensor:
        """``(M, 8, 3, 3)`` views and ``(M, 7)`` vectors to ``h`` ``(M, 512)``."""
        x = views
        for conv in (self.conv1, self.conv1a, self.conv1b):
            x = torch.relu(conv(x))
        x = self.pool1(x)
        for conv in (self.conv2, self.conv2a, self.conv2b):
            x = torch.relu(conv(x))
        x = torch.relu(self.conv3(self.pool2(x))).flatten(1)
        joined = torch.cat([x, torch.relu(self.fully_connected_1(vectors))], dim=1)
        inner = self.fully_connected_3(torch.relu(self.fully_connected_2(joined)))
        return torch.relu(inner + joined)

    def forward(self, views: torch.Tensor, vectors: torch.Tensor, state: State, messages: torch.Tensor) -> Step:
        batch, agents = views.shape[:2]
        h = self.encode(views.reshape(-1, CHANNELS, SIDE, SIDE), vectors.reshape(-1, VECTOR))
        memory, cell = self.lstm_memory(h, (state[0].reshape(-1, MEMORY), state[1].reshape(-1, MEMORY)))
        heard = self.communication_layer(messages)
        shape = (batch, agents, -1)
        joined = torch.cat([heard, memory.view(shape), h.view(shape)], dim=2)
        out = torch.relu(self.fully_connected_4(joined))
        return Step(
            logits=self.policy_layer(out),
            value_in=self.value_layer_in(out).squeeze(2),
            value_ex=self.value_layer_ex(out).squeeze(2),
            blocking=torch.sigmoid(self.blocking_layer(out)).squeeze(2),
            state=(memory.view(shape), cell.view(shape)),
            message=self.message_layer(out),
        )


def initial_state(batch: int, agents: int, device: torch.device | str = "cpu") -> tuple[State, torch.Tensor]:
    """The zero LSTM state and zero messages a team starts an episode with."""
    zeros = torch.zeros(batch, agents, MEMORY, device=device)
    return (zeros, zeros.clone()), torch.zeros(batch, agents, WIDTH, device=device)
