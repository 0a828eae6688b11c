"""Proximal Policy Optimisation for ``nets.PPOActorCritic``, the appendix's
"PPO Training Procedure" (Schulman et al., 2017), with its validity loss.

The objective per minibatch of steps is

``L = -min(r A, clip(r, 1 - 0.2, 1 + 0.2) A) + 0.5 (V - R)**2 - c_e H + lambda_valid BCE(z, m)``

with ``r`` the probability ratio of the new and the acting policy, ``A`` the
advantage, ``R`` the return, ``H`` the policy's entropy, ``z`` the raw logits
and ``m`` the validity mask (``BCE`` summed over the five actions). ``c_e``
falls linearly from 0.05 to 0.01 over the first
(``entropy_anneal_fraction`` of the episodes: the paper's 5,000 of 30,000), then stays.

- Advantages are GAE's (``gae``). The appendix writes ``A_t = R_t - V(s_t)``
  with ``R_t`` the discounted return (``gamma`` 0.95): that is GAE with
  ``lambda`` 1 on episodes that end, the ``paper`` preset's value.
- Actions are sampled among the valid ones only: the invalid actions' logits
  are set to minus infinity before the softmax, for acting, the ratio and the
  entropy alike. The BCE term sees the raw logits.
- The recurrent heads: each step stores the GRU hidden states it was given, and
  an update feeds them back with the step's observation, so steps are shuffled
  into minibatches freely (truncated backpropagation of one step).
- BatchNorm uses its running statistics (``eval()``) when acting and when
  learning, so the ratio is 1 before the first gradient step; after each update
  one gradient-free pass over the rollout in training mode refreshes them.
- The step limit (a timeout) is terminal, as for DDQN.

What the appendix leaves open and is chosen here: ``lambda_valid`` 0.1, one
update per ``episodes_per_update`` episodes, ``epochs`` passes over the rollout
in minibatches of ``minibatch_size``, Adam at the DDQN's 3e-4, gradients clipped
to norm 0.5, advantages not normalised (the paper's objective as written).

The optional warm start (``warm_start``) is behaviour cloning from A*
demonstrations: cross-entropy of the masked policy to the demonstrated action,
the value head to the demonstrations' discounted returns, and the validity
loss. The paper does not use it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from .env import ACTIONS, Observation
from .nets import NetworkSize, PPOActorCritic, RecurrentState
from .replay import Step

#: What a rollout stores per step, in this order.
FIELDS = ("grid", "features", "mask", "action", "log_prob", "value", "reward", "done", "actor", "critic")
#: The fields stored as one tensor per step; the others are numbers, kept exactly in a checkpoint in these dtypes.
TENSORS = ("grid", "features", "mask", "actor", "critic")
SCALARS = {
    "action": torch.int64,
    "log_prob": torch.float64,
    "value": torch.float64,
    "reward": torch.float64,
    "done": torch.bool,
}


@dataclass(frozen=True)
class PPOSettings:
    """The procedure's hyperparameters; the defaults are the paper's where it gives them."""

    learning_rate: float = 3e-4
    gamma: float = 0.95
    gae_lambda: float = 1.0
    clip: float = 0.2
    value_coef: float = 0.5
    entropy_start: float = 0.05
    entropy_end: float = 0.01
    entropy_anneal_fraction: float = 5_000 / 30_000
    valid_coef: float = 0.1
    episodes_per_update: int = 8
    epochs: int = 4
    minibatch_size: int = 256
    max_grad_norm: float = 0.5


def gae(
    rewards: np.ndarray, values: np.ndarray, dones: np.ndarray, next_value: float, gamma: float, lam: float
) -> tuple[np.ndarray, np.ndarray]:
    """Generalised advantage estimates and returns (``advantage + value``) of
    one stretch of steps; ``next_value`` is the value after its last step
    (unused where that step ended an episode)."""
    advantages = np.zeros(len(rewards), dtype=np.float64)
    following, running = float(next_value), 0.0
    for t in reversed(range(len(rewards))):
        alive = 0.0 if dones[t] else 1.0
        delta = rewards[t] + gamma * following * alive - values[t]
        running = delta + gamma * lam * alive * running
        advantages[t] = running
        following = float(values[t])
    return advantages.astype(np.float32), (advantages + values).astype(np.float32)


def masked_log_probs(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Log-probabilities of the policy restricted to valid actions (minus infinity elsewhere)."""
    return F.log_softmax(logits.masked_fill(~mask, float("-inf")), dim=1)


def entropy(log_probs: torch.Tensor) -> torch.Tensor:
    """Per-row entropy of log-probabilities that may hold minus infinity (probability 0)."""
    finite = torch.isfinite(log_probs)
    return -(log_probs.exp() * log_probs.masked_fill(~finite, 0.0)).sum(dim=1)


def validity_loss(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """The appendix's ``BCE(z, m)`` summed over actions, per row."""
    return F.binary_cross_entropy_with_logits(logits, mask.float(), reduction="none").sum(dim=1)


class PPO:
    """The actor-critic, its optimiser, the current rollout and the episode's recurrent state."""

    def __init__(self, size: NetworkSize, settings: PPOSettings, episodes: int, device: torch.device) -> None:
        self.settings, self.episodes, self.device = settings, episodes, device
        self.network = PPOActorCritic(size).to(device).eval()
        self.optimiser = torch.optim.Adam(self.network.parameters(), lr=settings.learning_rate)
        self.rollout: dict[str, list[Any]] = {name: [] for name in FIELDS}
        self.pending = 0  # episodes in the rollout
        self.episode = 0
        self.hidden = self.network.initial_state(1)
        self.last: dict[str, Any] = {}

    def entropy_coef(self) -> float:
        settings = self.settings
        progress = min(self.episode / max(settings.entropy_anneal_fraction * self.episodes, 1.0), 1.0)
        return settings.entropy_start + (settings.entropy_end - settings.entropy_start) * progress

    def exploration(self) -> tuple[str, float]:
        return "entropy", self.entropy_coef()

    # Acting ------------------------------------------------------------------------------------------------

    def begin_episode(self, episode: int) -> None:
        self.episode = episode
        self.hidden = self.network.initial_state(1)

    def act(self, observation: Observation, mask: np.ndarray, rng: np.random.Generator) -> int:
        grid = torch.as_tensor(observation.grid[None], device=self.device)
        features = torch.as_tensor(observation.features[None], device=self.device)
        valid = torch.as_tensor(mask[None], device=self.device)
        with torch.no_grad():
            out = self.network(grid, features, self.hidden)
            log_probs = masked_log_probs(out.logits, valid)[0].double().cpu().numpy()
        probabilities = np.exp(log_probs)
        action = int(rng.choice(ACTIONS, p=probabilities / probabilities.sum()))
        self.last = {
            "log_prob": float(log_probs[action]),
            "value": float(out.value[0]),
            "actor": self.hidden.actor[0].cpu(),
            "critic": self.hidden.critic[0].cpu(),
        }
        self.hidden = out.state
        return action

    # Learning ----------------------------------------------------------------------------------------------

    def record(self, step: Step, rng: np.random.Generator) -> float | None:
        """Add the step just taken (with what ``act`` kept of it) to the rollout."""
        values = {
            "grid": torch.as_tensor(step.observation.grid),
            "features": torch.as_tensor(step.observation.features),
            "mask": torch.as_tensor(step.mask.astype(bool)),
            "action": step.action,
            "reward": step.reward,
            "done": step.done,
            **self.last,
        }
        for name in FIELDS:
            self.rollout[name].append(values[name])
        return None

    def end_episode(self, final: bool, rng: np.random.Generator) -> list[float]:
        """Update once the rollout holds ``episodes_per_update`` episodes, or at the last one."""
        self.pending += 1
        if self.pending < self.settings.episodes_per_update and not final:
            return []
        losses = self.update(self._batch(), rng)
        self.rollout = {name: [] for name in FIELDS}
        self.pending = 0
        return losses

    def _batch(self) -> dict[str, torch.Tensor]:
        """The rollout as tensors, with advantages and returns (every episode in it has ended)."""
        rollout = self.rollout
        rewards = np.array(rollout["reward"], dtype=np.float64)
        values = np.array(rollout["value"], dtype=np.float64)
        settings = self.settings
        advantages, returns = gae(rewards, values, np.array(rollout["done"]), 0.0, settings.gamma, settings.gae_lambda)
        batch = {name: torch.stack(rollout[name]) for name in ("grid", "features", "mask", "actor", "critic")}
        batch["action"] = torch.tensor(rollout["action"], dtype=torch.int64)
        batch["log_prob"] = torch.tensor(rollout["log_prob"], dtype=torch.float32)
        batch["advantage"], batch["return"] = torch.from_numpy(advantages), torch.from_numpy(returns)
        return {name: value.to(self.device) for name, value in batch.items()}

    def _forward(self, batch: dict[str, torch.Tensor], rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Raw logits and values of ``rows`` of ``batch``, fed their stored hidden states."""
        state = RecurrentState(batch["actor"][rows], batch["critic"][rows])
        out = self.network(batch["grid"][rows], batch["features"][rows], state)
        return out.logits, out.value

    def _minibatches(self, steps: int, rng: np.random.Generator) -> list[torch.Tensor]:
        size = self.settings.minibatch_size
        order = torch.from_numpy(rng.permutation(steps)).to(self.device)
        return [order[start : start + size] for start in range(0, steps, size)]

    def _step(self, loss: torch.Tensor) -> float:
        self.optimiser.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.network.parameters(), self.settings.max_grad_norm)
        self.optimiser.step()
        return float(loss.item())

    def loss(self, batch: dict[str, torch.Tensor], rows: torch.Tensor) -> torch.Tensor:
        """The PPO objective plus the validity loss on ``rows``."""
        settings = self.settings
        logits, value = self._forward(batch, rows)
        log_probs = masked_log_probs(logits, batch["mask"][rows])
        chosen = log_probs.gather(1, batch["action"][rows, None]).squeeze(1)
        ratio = (chosen - batch["log_prob"][rows]).exp()
        advantage = batch["advantage"][rows]
        clipped = ratio.clamp(1 - settings.clip, 1 + settings.clip)
        policy = -torch.min(ratio * advantage, clipped * advantage).mean()
        value_loss = (value - batch["return"][rows]).pow(2).mean()
        valid = validity_loss(logits, batch["mask"][rows]).mean()
        return (
            policy
            + settings.value_coef * value_loss
            - self.entropy_coef() * entropy(log_probs).mean()
            + settings.valid_coef * valid
        )

    def update(self, batch: dict[str, torch.Tensor], rng: np.random.Generator) -> list[float]:
        """``epochs`` passes of minibatch steps, then the BatchNorm statistics refreshed."""
        steps = len(batch["action"])
        losses = [
            self._step(self.loss(batch, rows))
            for _ in range(self.settings.epochs)
            for rows in self._minibatches(steps, rng)
        ]
        self._refresh_batch_norm(batch, rng)
        return losses

    def _refresh_batch_norm(self, batch: dict[str, torch.Tensor], rng: np.random.Generator) -> None:
        self.network.train()
        with torch.no_grad():
            for rows in self._minibatches(len(batch["action"]), rng):
                self._forward(batch, rows)
        self.network.eval()

    def warm_start(
        self, demonstrations: Sequence[Sequence[Step]], updates: int, rng: np.random.Generator
    ) -> list[float]:
        """Behaviour cloning: ``updates`` minibatch steps on the demonstrations (see the module docstring)."""
        batch = self._demonstration_batch(demonstrations)
        settings, losses = self.settings, []
        for _ in range(updates):
            rows = self._minibatches(len(batch["action"]), rng)[0]
            logits, value = self._forward(batch, rows)
            log_probs = masked_log_probs(logits, batch["mask"][rows])
            imitation = -log_probs.gather(1, batch["action"][rows, None]).mean()
            value_loss = (value - batch["return"][rows]).pow(2).mean()
            valid = validity_loss(logits, batch["mask"][rows]).mean()
            losses.append(self._step(imitation + settings.value_coef * value_loss + settings.valid_coef * valid))
        self._refresh_batch_norm(batch, rng)
        return losses

    def _demonstration_batch(self, demonstrations: Sequence[Sequence[Step]]) -> dict[str, torch.Tensor]:
        """The demonstrations as a batch, with the hidden states of running the GRUs along each episode
        and each step's discounted return."""
        columns: dict[str, list[torch.Tensor]] = {name: [] for name in ("grid", "features", "mask", "actor", "critic")}
        actions: list[int] = []
        returns: list[float] = []
        for episode in demonstrations:
            hidden = self.network.initial_state(1)
            for step in episode:
                grid = torch.as_tensor(step.observation.grid[None], device=self.device)
                features = torch.as_tensor(step.observation.features[None], device=self.device)
                columns["grid"].append(grid[0])
                columns["features"].append(features[0])
                columns["mask"].append(torch.as_tensor(step.mask.astype(bool), device=self.device))
                columns["actor"].append(hidden.actor[0])
                columns["critic"].append(hidden.critic[0])
                with torch.no_grad():
                    hidden = self.network(grid, features, hidden).state
                actions.append(step.action)
            rewards = np.array([step.reward for step in episode])
            dones = np.array([step.done for step in episode])
            returns.extend(gae(rewards, np.zeros(len(episode)), dones, 0.0, self.settings.gamma, 1.0)[1])
        batch = {name: torch.stack(values) for name, values in columns.items()}
        batch["action"] = torch.tensor(actions, dtype=torch.int64, device=self.device)
        batch["return"] = torch.tensor(np.array(returns), dtype=torch.float32, device=self.device)
        return batch

    # Checkpoints -------------------------------------------------------------------------------------------

    def checkpoint(self, with_replay: bool) -> dict[str, Any]:
        """The network, optimiser and the rollout not yet learnt from (PPO has no replay)."""
        rollout = {
            name: torch.stack(values) if name in TENSORS else torch.tensor(values, dtype=SCALARS[name])
            for name, values in self.rollout.items()
            if name in TENSORS and values or name not in TENSORS
        }
        return {
            "network": self.network.state_dict(),
            "optimiser": self.optimiser.state_dict(),
            "rollout": rollout,
            "pending": self.pending,
        }

    def restore(self, state: dict[str, Any]) -> None:
        self.network.load_state_dict(state["network"])
        self.optimiser.load_state_dict(state["optimiser"])
        self.pending = int(state["pending"])
        rollout = state["rollout"]
        self.rollout = {
            name: (list(rollout[name]) if name in rollout else []) if name in TENSORS else rollout[name].tolist()
            for name in FIELDS
        }

    def shipped(self) -> dict[str, Any]:
        return {}
