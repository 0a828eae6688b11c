"""The information ledger: every piece of other-agent information a method gives
to an agent is recorded here as a disclosure.

One *item* is one other agent's state (a cell, or a cell at a timestep) and
counts one Information Unit (IU), the paper's unit. Items are kept as compact
int32 rows ``(about, row, col, timestep)``; ``about`` is -1 when the recipient
is not told whose state it is (an anonymous forbidden cell), ``timestep`` is -1
for a cell without a time.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

#: Disclosure kinds and what each discloses; methods may add their own.
KIND_MEANINGS = {
    "static-cells": "cells to keep off, without times (IC-MAPF's static tier)",
    "dynamic-subpath": "part of another agent's path: cells at timesteps (IC-MAPF's dynamic tier)",
    "occupancy": "where nearby agents are, to step aside from (IC-MAPF's yield tier)",
    "wait": "the conflict cell a wait is ordered for: another agent's state at the conflict (IC-MAPF's wait tier)",
    "joint-window": "other agents' reservations inside a short window planned jointly (IC-MAPF's joint tier)",
    "guided-route": "other agents' states a route handed to a deferred agent was planned around (IC-MAPF's re-entry)",
    "joint-step": "other agents' states a path from IC-MAPF's joint step (PIBT, every agent at once) steps around",
    "reservation": "earlier agents' whole paths, planned around in order (prioritized planning)",
    "constraint": "the cells and timesteps of the constraints on the recipient (CBS)",
    "fov": "what an agent senses around it",
    "message": "what one agent tells another",
    "global": "what an agent reads beyond its view at test time (A* over the full map with others, central tie-breaks)",
}
#: The kinds of ``KIND_MEANINGS``.
KNOWN_KINDS = tuple(KIND_MEANINGS)

Item = tuple[int, int, int, int]


@dataclass(frozen=True)
class Disclosure:
    recipient: int
    kind: str
    items: np.ndarray  # shape (n, 4), int32: about, row, col, timestep
    at: int = -1  # the timestep the disclosure is about (a conflict's time), -1 if the method does not say

    @property
    def information_units(self) -> int:
        return int(self.items.shape[0])

    def cells(self) -> list[tuple[int, int, int]]:
        """The disclosed states as ``(row, col, timestep)``, as an agent view sees them."""
        return [(int(r), int(c), int(t)) for _, r, c, t in self.items]


class InformationLedger:
    """Collects disclosures for one run; meters read it afterwards."""

    def __init__(self, agents: int) -> None:
        self.agents = agents
        self._disclosures: list[Disclosure] = []

    def disclose(self, recipient: int, kind: str, items: Iterable[Sequence[int]], at: int = -1) -> Disclosure:
        """Record that ``recipient`` is given ``items`` (each ``(about, row, col, t)``);
        ``at`` is the timestep it concerns, for animations (a conflict's time).

        Items about the recipient itself are not other-agent information and are
        refused, so a method cannot inflate or blur its count by accident.
        """
        if not 0 <= recipient < self.agents:
            raise ValueError(f"recipient {recipient} is not an agent of this instance")
        rows = np.asarray(list(items) if not isinstance(items, np.ndarray) else items, dtype=np.int32)
        if rows.size == 0:
            rows = np.zeros((0, 4), dtype=np.int32)
        if rows.ndim != 2 or rows.shape[1] != 4:
            raise ValueError("each disclosed item is (about, row, col, timestep)")
        if np.any(rows[:, 0] == recipient):
            raise ValueError(f"agent {recipient} cannot be disclosed its own state")
        disclosure = Disclosure(recipient, kind, rows, at)
        self._disclosures.append(disclosure)
        return disclosure

    def __iter__(self) -> Iterator[Disclosure]:
        return iter(self._disclosures)

    def __len__(self) -> int:
        return len(self._disclosures)

    @property
    def information_units(self) -> int:
        return sum(d.information_units for d in self._disclosures)

    def addressed_to(self, recipient: int) -> list[Disclosure]:
        return [d for d in self._disclosures if d.recipient == recipient]

    # Storage: a ledger travels from the solver's process and into the store.
    def to_arrays(self) -> dict[str, np.ndarray]:
        kinds = sorted({d.kind for d in self._disclosures})
        code = {k: i for i, k in enumerate(kinds)}
        heads = np.array(
            [(d.recipient, code[d.kind], d.information_units, d.at) for d in self._disclosures], dtype=np.int32
        ).reshape(-1, 4)
        items = (
            np.concatenate([d.items for d in self._disclosures])
            if self._disclosures
            else np.zeros((0, 4), dtype=np.int32)
        )
        return {"agents": np.array([self.agents]), "kinds": np.array(kinds, dtype=str), "heads": heads, "items": items}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray]) -> InformationLedger:
        ledger = cls(int(arrays["agents"][0]))
        kinds = [str(k) for k in arrays["kinds"]]
        offset = 0
        for head in arrays["heads"]:
            recipient, kind, count = head[:3]
            at = int(head[3]) if len(head) > 3 else -1  # a three-column head does not say
            rows = arrays["items"][offset : offset + count]
            offset += int(count)
            ledger._disclosures.append(Disclosure(int(recipient), kinds[int(kind)], rows, at))
        return ledger
