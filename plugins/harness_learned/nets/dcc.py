"""The DCC and EPH networks (Ma et al., "Learning Selective Communication for
Multi-Agent Path Finding", 2021; Tang et al., "Ensembling Prioritized Hybrid
Policies for Multi-agent Pathfinding", 2024) as torch modules whose
``state_dict`` keys and shapes equal the published checkpoints'.

Written from the layer list in ``learned-baselines.md`` (no code of theirs):

- ``obs_encoder``: four 3x3 convolutions without padding, each followed by
  LeakyReLU(0.2), 6 -> 64 -> 128 -> 192 -> 256 channels, a 9x9 view down to
  1x1 (indices 0, 2, 4, 6 hold the parameters, as in the published keys);
- ``recurrent``: GRUCell(256 + 5 -> 256) on ``[features, last action one-hot]``;
- ``comm``: a request layer then a reply layer (``CommLayer`` for DCC,
  ``GatedCommLayer`` for EPH), attention of 4 heads x 32 over the messages an
  agent receives; a message is the sender's normalised hidden state with an
  embedding (Linear 81 -> 16) of the sender's offset in the receiver's 9x9 box;
- dueling head: ``Q = state + adv - mean(adv)``.

Readings the facts leave open, chosen here and not checkable without the
original code: the activation after the last convolution; the order of the
GRU input (features first); the layer norm applied before the query and the
message; the offset's one-hot index ``(d_row + 4) * 9 + (d_col + 4)`` (sender
minus receiver); an agent attending only to the messages it receives (not to
itself) and keeping its hidden state when it receives none; EPH's operation
order (``GatedCommLayer``). Actions are the methods' order: up, down, left,
right, stay.
"""

from __future__ import annotations

import math

import torch
from torch import nn

CHANNELS, RADIUS = 6, 4
SIDE = 2 * RADIUS + 1
ACTIONS = 5
HIDDEN = 256
HEADS, HEAD_SIZE = 4, 32
POSITION_FEATURES = 16


def edge_attention(query: torch.Tensor, key: torch.Tensor, value: torch.Tensor, receiver: torch.Tensor) -> torch.Tensor:
    """Per-receiver softmax attention over a list of messages (edges).

    ``query`` is ``(E, H, D)`` (the receiver's query, repeated per edge), ``key``
    and ``value`` ``(E, H, D)``, ``receiver`` ``(E,)`` the receiving agent of each
    edge; returns ``(R, H * D)`` for receivers ``0 .. max(receiver)``, rows of
    agents without messages zero. Edges rather than an ``(n, n)`` matrix keep
    memory linear in the number of pairs that talk.
    """
    edges, heads, size = key.shape
    agents = int(receiver.max()) + 1 if edges else 0
    score = (query * key).sum(-1) / math.sqrt(size)
    index = receiver[:, None].expand(edges, heads)
    top = score.new_full((agents, heads), -math.inf).scatter_reduce(0, index, score, "amax")
    weight = torch.exp(score - top[receiver])
    total = score.new_zeros((agents, heads)).index_add(0, receiver, weight)
    weight = weight / total[receiver]
    out = value.new_zeros((agents, heads, size)).index_add(0, receiver, weight[..., None] * value)
    return out.reshape(agents, heads * size)


def offset_index(offset: torch.Tensor) -> torch.Tensor:
    """Index in the 9x9 box (row-major, receiver at 40) of each ``(d_row, d_col)`` offset."""
    return (offset[:, 0] + RADIUS) * SIDE + (offset[:, 1] + RADIUS)


class Round(nn.Module):
    """One communication round: each receiver attends over the messages it is
    sent; an agent that receives none keeps its hidden state. Subclasses
    register the layers in the published order and say how the attention
    output enters the hidden state (``mix``)."""

    def add_attention(self) -> None:
        """The message and attention layers both methods share."""
        self.position_embeddings = nn.Linear(SIDE * SIDE, POSITION_FEATURES)
        self.message_key = nn.Linear(HIDDEN + POSITION_FEATURES, HEADS * HEAD_SIZE)
        self.message_value = nn.Linear(HIDDEN + POSITION_FEATURES, HEADS * HEAD_SIZE)
        self.hidden_query = nn.Linear(HIDDEN, HEADS * HEAD_SIZE)
        self.head_agg = nn.Linear(HEADS * HEAD_SIZE, HEADS * HEAD_SIZE)

    def normed(self, hidden: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def mix(self, attended: torch.Tensor, hidden: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def attend(
        self, normed: torch.Tensor, offsets: torch.Tensor, receiver: torch.Tensor, sender: torch.Tensor
    ) -> torch.Tensor:
        """``head_agg`` of the attention each receiver pays its messages, ``(n, 128)``."""
        edges = len(receiver)
        where = nn.functional.one_hot(offset_index(offsets), SIDE * SIDE).to(normed.dtype)
        message = torch.cat([normed[sender], self.position_embeddings(where)], dim=1)
        key = self.message_key(message).view(edges, HEADS, HEAD_SIZE)
        value = self.message_value(message).view(edges, HEADS, HEAD_SIZE)
        query = self.hidden_query(normed).view(-1, HEADS, HEAD_SIZE)[receiver]
        gathered = edge_attention(query, key, value, receiver)
        padded = normed.new_zeros((len(normed), HEADS * HEAD_SIZE))
        padded[: len(gathered)] = gathered
        return self.head_agg(padded)

    def forward(self, hidden: torch.Tensor, positions: torch.Tensor, receives: torch.Tensor) -> torch.Tensor:
        """``hidden`` ``(n, 256)`` after the round; ``receives[r, s]``: r gets s's message."""
        receiver, sender = receives.nonzero(as_tuple=True)
        if not len(receiver):
            return hidden
        attended = self.attend(self.normed(hidden), positions[sender] - positions[receiver], receiver, sender)
        return torch.where(receives.any(1, keepdim=True), self.mix(attended, hidden), hidden)


class CommLayer(Round):
    """DCC's round: ``LayerNorm`` before the attention, a GRUCell update."""

    def __init__(self) -> None:
        super().__init__()
        self.norm = nn.LayerNorm(HIDDEN)
        self.add_attention()
        self.update = nn.GRUCell(HEADS * HEAD_SIZE, HIDDEN)

    def normed(self, hidden: torch.Tensor) -> torch.Tensor:
        return self.norm(hidden)

    def mix(self, attended: torch.Tensor, hidden: torch.Tensor) -> torch.Tensor:
        return self.update(attended, hidden)


class GatedCommLayer(Round):
    """EPH's round, read as a gated transformer block: attention on
    ``norm1(hidden)``, gated into the hidden state by ``gru1``; then the
    feed-forward block on ``norm2`` of that, gated in by ``gru2``. The facts
    list these layers, not their order: this order (pre-norm; each sublayer's
    output the GRU input, the running state its hidden) is a reading."""

    def __init__(self) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(HIDDEN)
        self.norm2 = nn.LayerNorm(HIDDEN)
        self.feed_forward = nn.Sequential(nn.Linear(HIDDEN, 128), nn.ReLU(), nn.Linear(128, HIDDEN))
        self.add_attention()
        self.gru1 = nn.GRUCell(HEADS * HEAD_SIZE, HIDDEN)
        self.gru2 = nn.GRUCell(HIDDEN, HIDDEN)

    def normed(self, hidden: torch.Tensor) -> torch.Tensor:
        return self.norm1(hidden)

    def mix(self, attended: torch.Tensor, hidden: torch.Tensor) -> torch.Tensor:
        gated = self.gru1(attended, hidden)
        return self.gru2(self.feed_forward(self.norm2(gated)), gated)


class RequestReply(nn.Module):
    """The two rounds: requests (i to each j it selected), then replies (j back to i)."""

    def __init__(self, layer: type[Round]) -> None:
        super().__init__()
        self.request_comm = layer()
        self.reply_comm = layer()

    def forward(self, hidden: torch.Tensor, positions: torch.Tensor, requests: torch.Tensor) -> torch.Tensor:
        """``requests[i, j]``: i asks j. j receives the request, i the reply."""
        hidden = self.request_comm(hidden, positions, requests.T)
        return self.reply_comm(hidden, positions, requests)


class DCCNet(nn.Module):
    """Observations ``(B, 6, 9, 9)``, last actions ``(B,)`` (method order) and
    hidden states ``(B, 256)`` to Q values ``(B, 5)`` (up, down, left, right,
    stay), before and after communication."""

    layer: type[Round] = CommLayer

    def __init__(self) -> None:
        super().__init__()
        widths = (CHANNELS, 64, 128, 192, HIDDEN)
        layers: list[nn.Module] = []
        for inner, outer in zip(widths, widths[1:]):
            layers += [nn.Conv2d(inner, outer, 3), nn.LeakyReLU(0.2)]
        self.obs_encoder = nn.Sequential(*layers, nn.Flatten())
        self.recurrent = nn.GRUCell(HIDDEN + ACTIONS, HIDDEN)
        self.comm = RequestReply(self.layer)
        self.adv = nn.Linear(HIDDEN, ACTIONS)
        self.state = nn.Linear(HIDDEN, 1)

    def remember(self, obs: torch.Tensor, last_action: torch.Tensor, hidden: torch.Tensor) -> torch.Tensor:
        """The hidden state after this step's observation, before any message."""
        features = self.obs_encoder(obs)
        action = nn.functional.one_hot(last_action, ACTIONS).to(features.dtype)
        return self.recurrent(torch.cat([features, action], dim=1), hidden)

    def q_values(self, hidden: torch.Tensor) -> torch.Tensor:
        """The dueling head: ``state + adv - mean(adv)``."""
        advantage = self.adv(hidden)
        return self.state(hidden) + advantage - advantage.mean(dim=1, keepdim=True)

    def forward(
        self,
        obs: torch.Tensor,
        last_action: torch.Tensor,
        hidden: torch.Tensor,
        positions: torch.Tensor,
        requests: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Q values after the request and reply rounds, and the new hidden states."""
        hidden = self.comm(self.remember(obs, last_action, hidden), positions, requests)
        return self.q_values(hidden), hidden


class EPHNet(DCCNet):
    """DCC's network with EPH's gated communication layers."""

    layer = GatedCommLayer
