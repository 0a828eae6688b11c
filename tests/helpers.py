"""Hand-made grids and instances shared by the tests."""

from __future__ import annotations

import numpy as np

from harness.model import GridMap, Instance, Provenance


def grid(*rows: str, name: str = "hand") -> GridMap:
    return GridMap(name, np.array([[ch == "." for ch in row] for row in rows], dtype=bool))


def instance(g: GridMap, starts: list[tuple[int, int]], goals: list[tuple[int, int]]) -> Instance:
    return Instance(g, tuple(starts), tuple(goals), Provenance("test", g.name, len(starts)))
