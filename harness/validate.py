"""The independent solution validator.

It shares no code with any solver or with the search library, so a bug there
cannot hide a bug here. Every solution is checked by this module before the
harness records it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from .model import Cell, Instance, Path

#: Violation kinds, in the order they are looked for.
KINDS = (
    "wrong_agent_count",
    "empty_path",
    "wrong_start",
    "wrong_goal",
    "out_of_bounds",
    "obstacle",
    "teleport",
    "vertex_conflict",
    "target_conflict",
    "edge_conflict",
)


@dataclass(frozen=True)
class Violation:
    kind: str
    agent: int | None
    timestep: int | None
    cells: tuple[Cell, ...] = ()
    other: int | None = None

    def __str__(self) -> str:
        where = " ".join(f"({r},{c})" for r, c in self.cells)
        who = f"agent {self.agent}" if self.agent is not None else "solution"
        if self.other is not None:
            who += f" and agent {self.other}"
        when = f" at t={self.timestep}" if self.timestep is not None else ""
        detail = {
            "wrong_agent_count": "has the wrong number of paths",
            "empty_path": "has an empty path",
            "wrong_start": "does not start at its start",
            "wrong_goal": "does not end at its goal",
            "out_of_bounds": "leaves the map",
            "obstacle": "stands on a blocked cell",
            "teleport": "moves further than one cell",
            "vertex_conflict": "occupy the same cell",
            "target_conflict": "collide at a goal where an agent has already arrived (stay-at-target)",
            "edge_conflict": "swap cells",
        }[self.kind]
        return f"{self.kind}: {who} {detail}{when} {where}".rstrip()

    def as_dict(self) -> dict[str, object]:
        return {
            "kind": self.kind,
            "agent": self.agent,
            "other": self.other,
            "timestep": self.timestep,
            "cells": [list(c) for c in self.cells],
        }


def _final_rest(path: Sequence[Cell]) -> int:
    """First timestep from which the agent never moves again."""
    t = len(path) - 1
    while t > 0 and path[t - 1] == path[-1]:
        t -= 1
    return t


def validate(instance: Instance, paths: Sequence[Path], limit: int = 100) -> list[Violation]:
    """All violations of ``paths`` for ``instance``, at most ``limit`` of them.

    An empty list means the solution is valid under stay-at-target.
    """
    found: list[Violation] = []

    def add(v: Violation) -> bool:
        found.append(v)
        return len(found) >= limit

    if len(paths) != instance.agents:
        add(Violation("wrong_agent_count", None, None))
        return found
    grid = instance.grid
    clean: list[tuple[Cell, ...]] = []
    for agent, raw in enumerate(paths):
        path = tuple((int(c[0]), int(c[1])) for c in raw)
        clean.append(path)
        if not path:
            if add(Violation("empty_path", agent, None)):
                return found
            continue
        if path[0] != tuple(instance.starts[agent]):
            if add(Violation("wrong_start", agent, 0, (path[0], tuple(instance.starts[agent])))):
                return found
        if path[-1] != tuple(instance.goals[agent]):
            last = len(path) - 1
            if add(Violation("wrong_goal", agent, last, (path[-1], tuple(instance.goals[agent])))):
                return found
        for t, (row, col) in enumerate(path):
            if not (0 <= row < grid.height and 0 <= col < grid.width):
                if add(Violation("out_of_bounds", agent, t, ((row, col),))):
                    return found
            elif not grid.free[row, col]:
                if add(Violation("obstacle", agent, t, ((row, col),))):
                    return found
            if t and abs(row - path[t - 1][0]) + abs(col - path[t - 1][1]) > 1:
                if add(Violation("teleport", agent, t, (path[t - 1], (row, col)))):
                    return found
    if any(not p for p in clean):
        return found

    horizon = max(len(p) for p in clean)
    rest = [_final_rest(p) for p in clean]
    for t in range(horizon):
        seen: dict[Cell, int] = {}
        for agent, path in enumerate(clean):
            here = path[t] if t < len(path) else path[-1]
            other = seen.get(here)
            if other is None:
                seen[here] = agent
                continue
            resting = t >= rest[other] and here == clean[other][-1] or t >= rest[agent] and here == path[-1]
            kind = "target_conflict" if resting else "vertex_conflict"
            if add(Violation(kind, other, t, (here,), agent)):
                return found
        if t + 1 >= horizon:
            break
        moves: dict[tuple[Cell, Cell], int] = {}
        for agent, path in enumerate(clean):
            if t + 1 >= len(path):
                continue
            a, b = path[t], path[t + 1]
            if a == b:
                continue
            other = moves.get((b, a))
            if other is not None:
                if add(Violation("edge_conflict", other, t + 1, (b, a), agent)):
                    return found
            moves[(a, b)] = agent
    return found
