"""The independent solution validator.

It shares no code with any solver or with the search library, so a bug there
cannot hide a bug here. Every solution is checked by this module before the
harness records it.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from enum import StrEnum
from itertools import islice

from .model import Cell, Instance, Path


class ViolationKind(StrEnum):
    """What is wrong with a solution, in the order the validator looks for it.
    A ``str`` enum: each member equals its value (``ViolationKind.TELEPORT == "teleport"``)."""

    WRONG_AGENT_COUNT = "wrong_agent_count"
    EMPTY_PATH = "empty_path"
    WRONG_START = "wrong_start"
    WRONG_GOAL = "wrong_goal"
    OUT_OF_BOUNDS = "out_of_bounds"
    OBSTACLE = "obstacle"
    TELEPORT = "teleport"
    VERTEX_CONFLICT = "vertex_conflict"
    TARGET_CONFLICT = "target_conflict"
    EDGE_CONFLICT = "edge_conflict"


#: Violation kinds, in the order they are looked for.
KINDS = tuple(ViolationKind)

_DETAIL = {
    ViolationKind.WRONG_AGENT_COUNT: "has the wrong number of paths",
    ViolationKind.EMPTY_PATH: "has an empty path",
    ViolationKind.WRONG_START: "does not start at its start",
    ViolationKind.WRONG_GOAL: "does not end at its goal",
    ViolationKind.OUT_OF_BOUNDS: "leaves the map",
    ViolationKind.OBSTACLE: "stands on a blocked cell",
    ViolationKind.TELEPORT: "moves further than one cell",
    ViolationKind.VERTEX_CONFLICT: "occupy the same cell",
    ViolationKind.TARGET_CONFLICT: "collide at a goal where an agent has already arrived (stay-at-target)",
    ViolationKind.EDGE_CONFLICT: "swap cells",
}


@dataclass(frozen=True)
class Violation:
    """One thing wrong with a solution: which agent (and ``other``), when, where.
    ``kind`` may be given as its string; it is stored as a ``ViolationKind``."""

    kind: ViolationKind
    agent: int | None
    timestep: int | None
    cells: tuple[Cell, ...] = ()
    other: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", ViolationKind(self.kind))

    def __str__(self) -> str:
        where = " ".join(f"({r},{c})" for r, c in self.cells)
        who = f"agent {self.agent}" if self.agent is not None else "solution"
        if self.other is not None:
            who += f" and agent {self.other}"
        when = f" at t={self.timestep}" if self.timestep is not None else ""
        return f"{self.kind}: {who} {_DETAIL[self.kind]}{when} {where}".rstrip()

    def as_dict(self) -> dict[str, object]:
        return {
            "kind": str(self.kind),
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
    return list(islice(_violations(instance, paths), limit))


def _violations(instance: Instance, paths: Sequence[Path]) -> Iterator[Violation]:
    """Every violation, in the order of ``ViolationKind`` per agent, then the
    collisions timestep by timestep."""
    if len(paths) != instance.agents:
        yield Violation(ViolationKind.WRONG_AGENT_COUNT, None, None)
        return
    clean = [tuple((int(c[0]), int(c[1])) for c in raw) for raw in paths]
    for agent, path in enumerate(clean):
        yield from _path_violations(instance, agent, path)
    if all(clean):
        yield from _collisions(clean)


def _path_violations(instance: Instance, agent: int, path: tuple[Cell, ...]) -> Iterator[Violation]:
    """What is wrong with one path on its own: its ends, its cells, its moves."""
    if not path:
        yield Violation(ViolationKind.EMPTY_PATH, agent, None)
        return
    start = (int(instance.starts[agent][0]), int(instance.starts[agent][1]))
    goal = (int(instance.goals[agent][0]), int(instance.goals[agent][1]))
    if path[0] != start:
        yield Violation(ViolationKind.WRONG_START, agent, 0, (path[0], start))
    if path[-1] != goal:
        yield Violation(ViolationKind.WRONG_GOAL, agent, len(path) - 1, (path[-1], goal))
    grid = instance.grid
    for t, (row, col) in enumerate(path):
        if not (0 <= row < grid.height and 0 <= col < grid.width):
            yield Violation(ViolationKind.OUT_OF_BOUNDS, agent, t, ((row, col),))
        elif not grid.free[row, col]:
            yield Violation(ViolationKind.OBSTACLE, agent, t, ((row, col),))
        if t and abs(row - path[t - 1][0]) + abs(col - path[t - 1][1]) > 1:
            yield Violation(ViolationKind.TELEPORT, agent, t, (path[t - 1], (row, col)))


def _collisions(clean: list[tuple[Cell, ...]]) -> Iterator[Violation]:
    """Vertex and target conflicts at each timestep, then the swaps that follow it."""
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
            kind = ViolationKind.TARGET_CONFLICT if resting else ViolationKind.VERTEX_CONFLICT
            yield Violation(kind, other, t, (here,), agent)
        if t + 1 < horizon:
            yield from _swaps(clean, t)


def _swaps(clean: list[tuple[Cell, ...]], t: int) -> Iterator[Violation]:
    """Pairs of agents that swap cells between ``t`` and ``t + 1``."""
    moves: dict[tuple[Cell, Cell], int] = {}
    for agent, path in enumerate(clean):
        if t + 1 >= len(path):
            continue
        a, b = path[t], path[t + 1]
        if a == b:
            continue
        other = moves.get((b, a))
        if other is not None:
            yield Violation(ViolationKind.EDGE_CONFLICT, other, t + 1, (b, a), agent)
        moves[(a, b)] = agent
