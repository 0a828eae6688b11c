"""The shared search library: every solver plans through these functions.

Cells are ``(row, col)`` at the edges of the API; inside the loops they are flat
indices (``row * width + col``) so that the hot paths index plain lists.
"""

from __future__ import annotations

from .astar import astar
from .conflicts import Conflict, ConflictKind, detect, rest_time
from .distance import distance_map, distance_table
from .mdd import mdd, mdd_indices
from .pibt import pibt
from .prioritized import plan_in_order
from .spacetime import DeadlineExceeded, ReservationTable, space_time_astar

__all__ = [
    "Conflict",
    "ConflictKind",
    "DeadlineExceeded",
    "ReservationTable",
    "astar",
    "detect",
    "distance_map",
    "distance_table",
    "mdd",
    "mdd_indices",
    "pibt",
    "plan_in_order",
    "rest_time",
    "space_time_astar",
]
