"""Proportional prioritised experience replay (Schaul et al., "Prioritized
Experience Replay", 2016), the buffer of the paper's DDQN procedure, in numpy.

Transition ``i`` is drawn with probability ``P(i) = p_i**alpha / sum_k p_k**alpha``
where ``p_i = |delta_i| + epsilon`` is its last TD error (``epsilon`` keeps a
zero error drawable); a new transition gets the largest priority seen so far,
so each is drawn at least once soon. A batch of ``k`` is drawn stratified: the
total mass is cut into ``k`` equal segments and one point is drawn uniformly in
each, then found in a ``SumTree``.

The importance-sampling weights correct the bias this brings:
``w_i = (N * P(i)) ** -beta / max_j w_j`` over the ``N`` stored transitions, so
the largest weight any stored transition could get is 1 (Schaul et al.'s
normalisation; ``max_j w_j`` belongs to the least probable one).

The appendix gives neither ``alpha`` nor ``beta``: the defaults are Schaul et
al.'s proportional variant's (``alpha`` 0.6, ``beta`` annealed from 0.4 to 1 by
the trainer).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .env import Observation


@dataclass(frozen=True)
class Step:
    """One transition as a learner is given it: the observation and validity
    mask, the action taken, its reward, the next observation and mask, and
    whether the episode ended there."""

    observation: Observation
    mask: np.ndarray
    action: int
    reward: float
    next_observation: Observation
    next_mask: np.ndarray
    done: bool


class SumTree:
    """Priorities of ``capacity`` slots in a binary tree whose every node holds
    the sum of its children: an update and a search cost ``O(log capacity)``."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity {capacity} is below 1")
        self.capacity = capacity
        self.leaves = 1 << max(capacity - 1, 0).bit_length()
        self.nodes = np.zeros(2 * self.leaves, dtype=np.float64)  # node 1 is the root; leaves from self.leaves

    @property
    def total(self) -> float:
        return float(self.nodes[1])

    def priorities(self, count: int | None = None) -> np.ndarray:
        """The leaves' priorities, of the first ``count`` slots (all by default)."""
        return self.nodes[self.leaves : self.leaves + (self.capacity if count is None else count)]

    def update(self, slots: np.ndarray, priorities: np.ndarray) -> None:
        """Set the priorities of ``slots`` (the last one wins for a repeated slot)."""
        slots = np.asarray(slots, dtype=np.int64)
        priorities = np.asarray(priorities, dtype=np.float64)
        if slots.size and (slots.min() < 0 or slots.max() >= self.capacity):
            raise IndexError(f"a slot is outside 0..{self.capacity - 1}")
        if priorities.size and not (np.isfinite(priorities).all() and priorities.min() >= 0):
            raise ValueError("priorities must be finite and non-negative")
        self.nodes[self.leaves + slots] = priorities
        parents = np.unique((self.leaves + slots) // 2)
        parents = parents[parents >= 1]
        while parents.size:
            self.nodes[parents] = self.nodes[2 * parents] + self.nodes[2 * parents + 1]
            parents = np.unique(parents[parents > 1] // 2)

    def find(self, masses: np.ndarray) -> np.ndarray:
        """The slot where each cumulative mass in ``[0, total)`` falls."""
        nodes = np.ones(len(masses), dtype=np.int64)
        masses = np.asarray(masses, dtype=np.float64).copy()
        while nodes[0] < self.leaves:
            left = 2 * nodes
            go_right = masses >= self.nodes[left]
            masses -= np.where(go_right, self.nodes[left], 0.0)
            nodes = left + go_right
        # Rounding can step past the last non-empty leaf: fall back to the last one with mass.
        slots = nodes - self.leaves
        empty = self.nodes[nodes] <= 0
        if empty.any():
            slots[empty] = int(np.flatnonzero(self.priorities() > 0)[-1])
        return slots


class PrioritizedReplay:
    """A ring buffer of ``capacity`` transitions, each a mapping of named numpy
    fields (the arrays are made from the first transition's shapes and dtypes)."""

    def __init__(self, capacity: int, alpha: float = 0.6, epsilon: float = 1e-6) -> None:
        if alpha < 0:
            raise ValueError(f"alpha {alpha} is negative")
        self.capacity, self.alpha, self.epsilon = capacity, alpha, epsilon
        self.tree = SumTree(capacity)
        self.fields: dict[str, np.ndarray] = {}
        self.size = 0
        self.next_slot = 0
        self.max_priority = 1.0

    def __len__(self) -> int:
        return self.size

    def add(self, transition: Mapping[str, np.ndarray | float | int | bool]) -> None:
        """Store ``transition`` over the oldest one when full, at the largest priority so far."""
        if not self.fields:
            for name, value in transition.items():
                value = np.asarray(value)
                self.fields[name] = np.zeros((self.capacity, *value.shape), dtype=value.dtype)
        for name, store in self.fields.items():
            store[self.next_slot] = transition[name]
        self.tree.update(np.array([self.next_slot]), np.array([self.max_priority**self.alpha]))
        self.next_slot = (self.next_slot + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def probabilities(self) -> np.ndarray:
        """``P(i)`` of every stored transition."""
        priorities = self.tree.priorities(self.size)
        return priorities / priorities.sum()

    def sample(
        self, batch: int, rng: np.random.Generator, beta: float
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
        """``batch`` transitions drawn stratified by priority: their fields, slots and IS weights."""
        if self.size == 0:
            raise ValueError("the replay buffer is empty")
        bounds = np.linspace(0.0, self.tree.total, batch + 1)
        slots = self.tree.find(rng.uniform(bounds[:-1], bounds[1:]))
        return {name: store[slots] for name, store in self.fields.items()}, slots, self.weights(slots, beta)

    def weights(self, slots: np.ndarray, beta: float) -> np.ndarray:
        """The importance-sampling weights of ``slots`` (see the module docstring), float32."""
        priorities = self.tree.priorities(self.size)
        total = priorities.sum()
        probability = self.tree.priorities()[slots] / total
        least = priorities[priorities > 0].min() / total
        return ((probability / least) ** -beta).astype(np.float32)

    def update_priorities(self, slots: np.ndarray, td_errors: np.ndarray) -> None:
        """Priorities ``(|delta| + epsilon) ** alpha`` for the transitions just learnt from."""
        priorities = np.abs(np.asarray(td_errors, dtype=np.float64)) + self.epsilon
        self.max_priority = max(self.max_priority, float(priorities.max()))
        self.tree.update(slots, priorities**self.alpha)

    def state(self) -> dict[str, Any]:
        """Everything a checkpoint needs to restore this buffer exactly."""
        return {
            "fields": {name: store[: self.size].copy() for name, store in self.fields.items()},
            "priorities": self.tree.priorities(self.size).copy(),
            "size": self.size,
            "next_slot": self.next_slot,
            "max_priority": self.max_priority,
        }

    def restore(self, state: Mapping[str, Any]) -> None:
        fields, size = state["fields"], int(state["size"])
        self.fields = {}
        for name, stored in fields.items():
            stored = np.asarray(stored)
            self.fields[name] = np.zeros((self.capacity, *stored.shape[1:]), dtype=stored.dtype)
            self.fields[name][:size] = stored
        self.size, self.next_slot = size, int(state["next_slot"])
        self.max_priority = float(state["max_priority"])
        self.tree = SumTree(self.capacity)
        self.tree.update(np.arange(size), np.asarray(state["priorities"]))
