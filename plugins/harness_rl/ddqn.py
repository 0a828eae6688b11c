"""Double DQN with prioritised replay, the paper's main training procedure
(IC-MAPF, "Training Procedure"; van Hasselt et al., "Deep Reinforcement
Learning with Double Q-learning", 2016), for ``nets.ResNetDQN``.

- Acting is epsilon-greedy over the VALID actions only: with probability
  epsilon a valid action uniformly, else the valid action of highest Q.
- The target is ``y = r + gamma * Q_target(s', argmax_{a' valid in s'} Q(s', a'))``
  (zero after the last step): the online network picks among the next state's
  valid actions and the target network values the pick. The appendix writes
  the mask as ``m_t``; the actions it restricts are those of ``s_{t+1}``, so it
  is the next state's mask that is used.
- The loss is the Huber loss (``delta`` 1) of the TD error, weighted by the
  replay's importance-sampling weights; it is the paper's ``w * delta**2`` (up
  to the factor 1/2) for errors under 1 and grows linearly above, so the rare
  +20 goal reward does not dominate a batch's gradient.
- The target network is the online one copied every ``target_sync_steps``
  environment steps (the paper's 300).
- Epsilon is multiplied by ``epsilon_decay`` (the paper's 0.999) after each
  episode, down to ``epsilon_min`` (0.01). The appendix writes
  ``eps_{t+1} = max(0.01, 0.999 eps_t)`` without saying what ``t`` counts; per
  step it would end exploration within about 4,600 steps, under 200 of the
  30,000 episodes and before the curriculum's first stage ends, so it is read
  per episode.
- Observations are normalised to zero mean and unit variance
  (``ObservationNormaliser``): per grid channel and per feature, with running
  statistics of every observation the agent has seen. Acting and learning use
  the statistics of the moment; the final statistics ship with the weights.
- The episode's step limit (a timeout) is terminal: its -2 penalty is part of
  the task the paper sets.

What the appendix leaves open and is chosen here: the replay's alpha 0.6 and
beta annealed 0.4 -> 1 (Schaul et al.'s), learning from the first
``learning_starts`` transitions on, one update per ``learn_every`` steps, and
BatchNorm in training mode only for the online network's forward pass that is
learnt from (next states and acting use running statistics, ``eval()``).

The optional warm start (``warm_start``) is DQfD's (Hester et al., 2018) on
A* demonstrations: TD loss plus a large-margin loss pushing the demonstrated
action's Q above every other valid one by 0.8. The paper does not use it.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from .env import AGENT, CHANNELS, DYNAMIC, FEATURES, GOAL, OBSTACLES, Observation, X, Y
from .nets import NetworkSize, ResNetDQN
from .replay import PrioritizedReplay, Step

#: The grid channels a transition stores (as uint8); X and Y are rebuilt from the grid's size.
MASKS = (OBSTACLES, AGENT, GOAL, DYNAMIC)
#: DQfD's margin between the demonstrated action and any other.
MARGIN = 0.8


@dataclass(frozen=True)
class DDQNSettings:
    """The procedure's hyperparameters; the defaults are the paper's where it gives them."""

    learning_rate: float = 3e-4
    gamma: float = 0.97
    batch_size: int = 128
    replay_capacity: int = 1_000_000
    target_sync_steps: int = 300
    epsilon_start: float = 1.0
    epsilon_min: float = 0.01
    epsilon_decay: float = 0.999
    learn_every: int = 1
    learning_starts: int = 1_000
    alpha: float = 0.6
    beta_start: float = 0.4
    margin_coef: float = 1.0


def masked_argmax(q: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """The action of highest ``q`` among those ``mask`` marks valid, per row."""
    return q.masked_fill(~mask, float("-inf")).argmax(dim=1)


def double_dqn_targets(
    online_next: torch.Tensor,
    target_next: torch.Tensor,
    next_mask: torch.Tensor,
    rewards: torch.Tensor,
    dones: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """``r + gamma * Q_target(s', argmax_{valid a'} Q_online(s', a'))``, ``r`` alone where ``done``."""
    chosen = masked_argmax(online_next, next_mask)
    values = target_next.gather(1, chosen[:, None]).squeeze(1)
    return rewards + gamma * values * (~dones).float()


def epsilon_greedy(q: np.ndarray, mask: np.ndarray, epsilon: float, rng: np.random.Generator) -> int:
    """A valid action uniformly with probability ``epsilon``, else the valid action of highest ``q``."""
    valid = np.flatnonzero(mask)
    if rng.random() < epsilon:
        return int(valid[rng.integers(len(valid))])
    return int(valid[np.argmax(q[valid])])


def margin_loss(q: torch.Tensor, actions: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """DQfD's ``max_{valid a} (Q(s, a) + l(a_E, a)) - Q(s, a_E)`` per row, ``l`` 0.8 off the demonstrated action."""
    margins = torch.full_like(q, MARGIN).scatter(1, actions[:, None], 0.0)
    best = (q + margins).masked_fill(~mask, float("-inf")).max(dim=1).values
    return best - q.gather(1, actions[:, None]).squeeze(1)


class ObservationNormaliser:
    """Running mean and variance per grid channel and per feature (Chan et al.'s parallel update)."""

    def __init__(self) -> None:
        self.count = 0.0
        self.mean = np.zeros(CHANNELS + FEATURES)
        self.m2 = np.zeros(CHANNELS + FEATURES)

    def update(self, observation: Observation) -> None:
        grid = observation.grid.reshape(CHANNELS, -1).astype(np.float64)
        cells = grid.shape[1]
        # A feature counts as much as a channel: each observation weighs ``cells`` in both.
        values = np.concatenate([grid, np.repeat(observation.features.astype(np.float64)[:, None], cells, 1)])
        mean, m2 = values.mean(axis=1), values.var(axis=1) * cells
        total = self.count + cells
        delta = mean - self.mean
        self.mean = self.mean + delta * cells / total
        self.m2 = self.m2 + m2 + delta**2 * self.count * cells / total
        self.count = total

    @property
    def std(self) -> np.ndarray:
        """The standard deviations, 1 where one is (nearly) zero so a constant input stays finite."""
        std = np.sqrt(self.m2 / max(self.count, 1.0))
        return np.where(std < 1e-6, 1.0, std)

    def apply(self, grid: torch.Tensor, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``grid`` ``(B, CHANNELS, H, W)`` and ``features`` ``(B, FEATURES)`` normalised."""
        mean = torch.as_tensor(self.mean, dtype=grid.dtype, device=grid.device)
        std = torch.as_tensor(self.std, dtype=grid.dtype, device=grid.device)
        grid = (grid - mean[:CHANNELS, None, None]) / std[:CHANNELS, None, None]
        return grid, (features - mean[CHANNELS:]) / std[CHANNELS:]

    def statistics(self) -> dict[str, list[float]]:
        """The mean and standard deviation, channels then features (what the shipped JSON holds)."""
        return {"mean": self.mean.tolist(), "std": self.std.tolist()}

    def state(self) -> dict[str, Any]:
        return {"count": self.count, "mean": torch.from_numpy(self.mean), "m2": torch.from_numpy(self.m2)}

    def restore(self, state: dict[str, Any]) -> None:
        self.count = float(state["count"])
        self.mean, self.m2 = state["mean"].numpy().copy(), state["m2"].numpy().copy()


def pack(observation: Observation) -> np.ndarray:
    """The binary channels of an observation as uint8, for the replay."""
    return observation.grid[list(MASKS)].astype(np.uint8)


def unpack(masks: np.ndarray) -> np.ndarray:
    """Full grids ``(B, CHANNELS, H, W)`` float32 back from ``pack``'d ``(B, 4, H, W)``."""
    batch, _, height, width = masks.shape
    grid = np.empty((batch, CHANNELS, height, width), dtype=np.float32)
    grid[:, list(MASKS)] = masks
    grid[:, X] = np.linspace(0.0, 1.0, width, dtype=np.float32)[None, None, :]
    grid[:, Y] = np.linspace(0.0, 1.0, height, dtype=np.float32)[None, :, None]
    return grid


class DDQN:
    """The online and target ``ResNetDQN``, their optimiser, the replay and the schedule's counters."""

    def __init__(self, size: NetworkSize, settings: DDQNSettings, episodes: int, device: torch.device) -> None:
        self.settings, self.episodes, self.device = settings, episodes, device
        self.network = ResNetDQN(size).to(device)
        self.target = copy.deepcopy(self.network).eval()
        self.optimiser = torch.optim.Adam(self.network.parameters(), lr=settings.learning_rate)
        self.replay = PrioritizedReplay(settings.replay_capacity, settings.alpha)
        self.normaliser = ObservationNormaliser()
        self.epsilon = settings.epsilon_start
        self.steps = 0
        self.episode = 0

    # Acting ------------------------------------------------------------------------------------------------

    def q_values(self, grid: np.ndarray, features: np.ndarray) -> torch.Tensor:
        """Q-values of a batch of raw observations, ``eval()`` mode, no gradient."""
        self.network.eval()
        with torch.no_grad():
            return self.network(*self._inputs(grid, features))

    def act(self, observation: Observation, mask: np.ndarray, rng: np.random.Generator) -> int:
        self.normaliser.update(observation)
        q = self.q_values(observation.grid[None], observation.features[None])[0].cpu().numpy()
        return epsilon_greedy(q, mask, self.epsilon, rng)

    def _inputs(self, grid: np.ndarray, features: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        return self.normaliser.apply(
            torch.as_tensor(grid, device=self.device), torch.as_tensor(features, device=self.device)
        )

    # Learning ----------------------------------------------------------------------------------------------

    def begin_episode(self, episode: int) -> None:
        self.episode = episode

    def record(self, step: Step, rng: np.random.Generator) -> float | None:
        """Store one step; learn and sync the target network when due. The loss, when learnt."""
        self.replay.add(transition(step))
        self.steps += 1
        loss = None
        settings = self.settings
        if len(self.replay) >= settings.learning_starts and self.steps % settings.learn_every == 0:
            loss = self.learn(rng)
        if self.steps % settings.target_sync_steps == 0:
            self.target.load_state_dict(self.network.state_dict())
        return loss

    def end_episode(self, final: bool, rng: np.random.Generator) -> list[float]:
        self.epsilon = max(self.settings.epsilon_min, self.epsilon * self.settings.epsilon_decay)
        return []

    def exploration(self) -> tuple[str, float]:
        return "epsilon", self.epsilon

    def beta(self) -> float:
        """The IS exponent, annealed linearly from ``beta_start`` to 1 over the episodes."""
        start = self.settings.beta_start
        return start + (1.0 - start) * min(self.episode / max(self.episodes - 1, 1), 1.0)

    def learn(self, rng: np.random.Generator, margin: bool = False) -> float:
        """One gradient step on a prioritised batch (with DQfD's margin loss when ``margin``)."""
        batch, slots, weights = self.replay.sample(self.settings.batch_size, rng, self.beta())
        tensors = {name: torch.as_tensor(value, device=self.device) for name, value in batch.items()}
        next_grid, next_features = self._inputs(unpack(batch["next_masks"]), batch["next_features"])
        with torch.no_grad():
            self.network.eval()
            online_next = self.network(next_grid, next_features)
            target_next = self.target(next_grid, next_features)
        targets = double_dqn_targets(
            online_next, target_next, tensors["next_mask"], tensors["reward"], tensors["done"], self.settings.gamma
        )
        self.network.train()
        q = self.network(*self._inputs(unpack(batch["masks"]), batch["features"]))
        chosen = q.gather(1, tensors["action"][:, None]).squeeze(1)
        per_sample = F.huber_loss(chosen, targets, reduction="none", delta=1.0)
        if margin:
            per_sample = per_sample + self.settings.margin_coef * margin_loss(q, tensors["action"], tensors["mask"])
        loss = (torch.as_tensor(weights, device=self.device) * per_sample).mean()
        self.optimiser.zero_grad()
        loss.backward()
        self.optimiser.step()
        self.replay.update_priorities(slots, (targets - chosen).detach().cpu().numpy())
        return float(loss.item())

    def warm_start(
        self, demonstrations: Sequence[Sequence[Step]], updates: int, rng: np.random.Generator
    ) -> list[float]:
        """DQfD pre-training: the demonstrations into the replay, then ``updates`` steps of TD + margin loss."""
        for episode in demonstrations:
            for step in episode:
                self.normaliser.update(step.observation)
                self.replay.add(transition(step))
        losses = [self.learn(rng, margin=True) for _ in range(updates)]
        self.target.load_state_dict(self.network.state_dict())
        return losses

    # Checkpoints -------------------------------------------------------------------------------------------

    def checkpoint(self, with_replay: bool) -> dict[str, Any]:
        """The networks, optimiser, normaliser, counters and (``with_replay``) the replay."""
        state: dict[str, Any] = {
            "network": self.network.state_dict(),
            "target": self.target.state_dict(),
            "optimiser": self.optimiser.state_dict(),
            "normaliser": self.normaliser.state(),
            "epsilon": self.epsilon,
            "steps": self.steps,
        }
        if with_replay:
            replay = self.replay.state()
            replay["fields"] = {k: torch.from_numpy(v) for k, v in replay["fields"].items()}
            replay["priorities"] = torch.from_numpy(replay["priorities"])
            state["replay"] = replay
        return state

    def restore(self, state: dict[str, Any]) -> None:
        self.network.load_state_dict(state["network"])
        self.target.load_state_dict(state["target"])
        self.optimiser.load_state_dict(state["optimiser"])
        self.normaliser.restore(state["normaliser"])
        self.epsilon, self.steps = float(state["epsilon"]), int(state["steps"])
        if "replay" in state:
            replay = dict(state["replay"])
            replay["fields"] = {k: v.numpy() for k, v in replay["fields"].items()}
            replay["priorities"] = replay["priorities"].numpy()
            self.replay.restore(replay)

    def shipped(self) -> dict[str, Any]:
        """What the final JSON adds for this algorithm: the normalisation its network expects."""
        return {"normalisation": self.normaliser.statistics()}


def transition(step: Step) -> dict[str, Any]:
    """One replay entry: the binary channels packed, features, masks, action, reward, done."""
    return {
        "masks": pack(step.observation),
        "features": step.observation.features,
        "mask": step.mask.astype(bool),
        "action": np.int64(step.action),
        "reward": np.float32(step.reward),
        "next_masks": pack(step.next_observation),
        "next_features": step.next_observation.features,
        "next_mask": step.next_mask.astype(bool),
        "done": np.bool_(step.done),
    }
