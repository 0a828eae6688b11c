"""What every S4 repair tier works with, and the pieces several of them share.

A tier is a stateless object: everything it works with is passed to
``try_repair``, namely the ``Repair`` to make (the conflict, the agent and its
window), the ``Told`` record of what that agent has already been told about
this conflict by earlier tiers, and the coordinator's ``Workspace`` (the plans,
the agents, and the only ways to disclose and to commit). Each tier discloses
under its own ledger ``kind``, so its IU can be told apart. The tiers are in
``tiers.py`` (S4.3 in ``joint_tier.py``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np

from harness import Disclosure, Instance
from harness.model import Cell, GridMap
from harness.search.conflicts import ConflictKind

from .agent import Alert, Planning
from .detect import Conflict, Occupancy

if TYPE_CHECKING:
    from .settings import Settings

#: The ledger kind of cell-level constraints (S4.1's, and the conflict cells S4.2 sends with sub-paths).
STATIC_KIND = "static-cells"

Item = tuple[int, int, int, int]  # (about, row, col, timestep), as the ledger takes it
Collision = tuple[int, Cell, int]  # (timestep, cell, other agent), as re-simulation reports it


@dataclass(frozen=True)
class Repair:
    """One tier's task: get ``agent`` out of ``conflict`` by replanning the
    window from ``rewind_to`` (``t_{j-r}``) to ``window_end`` (``t_{j+r}``);
    ``scale`` (the phase number) multiplies every limit."""

    agent: int
    conflict: Conflict
    scale: int
    rewind_to: int
    window_end: int
    #: For a tier that ``chooses_agent``: every agent that may act, ``agent`` first.
    actors: tuple[int, ...] = ()
    #: Replans stay within this many cells of the own plan's window (None: anywhere).
    margin: int | None = None

    def by(self, agent: int) -> Repair:
        """The same repair, made by ``agent`` (one of ``actors``)."""
        return replace(self, agent=agent, actors=())

    @property
    def forever(self) -> bool:
        """The conflict cell is another agent resting at its goal: avoid it for good."""
        return self.conflict.kind == "target" and self.conflict.resting != self.agent


@dataclass
class Told:
    """What one agent has been told about the conflict being resolved, kept
    across the tiers tried for it so that nothing is disclosed (and counted) twice."""

    conflict_cells: Disclosure | None = None  # S4.1/S4.2: the conflict cells, one IU each
    shown_until: dict[int, int] = field(default_factory=dict)  # S4.2: other agent -> last timestep of it shown
    subpaths: list[Disclosure] = field(default_factory=list)  # S4.2: the sub-paths shown
    hits: set[int] = field(default_factory=set)  # S4.2: agents the last candidate ran into (S4.3 may add them)


class Workspace(Protocol):
    """What the coordinator lends a tier: the plans, the agents, and the only
    two ways a tier acts (``disclose`` to an agent, ``commit`` a plan)."""

    instance: Instance
    grid: GridMap
    settings: Settings
    occupancy: Occupancy
    agents: Sequence[Planning]
    deferred: set[int]
    deadline: float

    def disclose(self, agent: int, kind: str, items: Sequence[Item]) -> Disclosure:
        """An alert to ``agent`` about the conflict being resolved, through the ledger."""
        ...

    def commit(self, agent: int, path: list[Cell]) -> None:
        """Make ``path`` the agent's plan (a repair)."""
        ...

    def check_end(self, agent: int, candidate: list[Cell], end: int, old: list[Cell] | None = None) -> int:
        """The last timestep re-simulation checks a candidate to."""
        ...

    def standin(self, agent: int, latest: int | None = None) -> Planning:
        """The agent's planning rehearsed in the coordinator: its planner and plan,
        told nothing, searching no later than ``latest``."""
        ...


class Tier(ABC):
    """One way of repairing a conflict; ``kind`` is the ledger kind of what it discloses."""

    name: ClassVar[str]
    kind: ClassVar[str]
    #: Tried for an anchored agent (parked at its start, or at its goal) in place of the selected one.
    prefers_anchored: ClassVar[bool] = False
    #: Tried once per conflict, choosing among ``Repair.actors`` itself (instead of once per agent).
    chooses_agent: ClassVar[bool] = False

    @abstractmethod
    def try_repair(self, repair: Repair, told: Told, workspace: Workspace) -> bool:
        """Commit a repair that re-simulation finds sound and return True, or
        return False (what was disclosed on the way stays on the record)."""

    def __repr__(self) -> str:
        return f"<tier {self.name}>"


def conflict_cells(repair: Repair, told: Told, workspace: Workspace) -> Disclosure:
    """The conflict cells as one static constraint each (one IU per cell), disclosed once per conflict."""
    if told.conflict_cells is None:
        told.conflict_cells = workspace.disclose(repair.agent, STATIC_KIND, conflict_items(repair))
    return told.conflict_cells


def replan_window(
    workspace: Workspace,
    repair: Repair,
    planning: Planning,
    static: Sequence[Disclosure],
    dynamic: Sequence[Disclosure] = (),
) -> list[Collision] | None:
    """Ask ``planning`` (the agent) to replan back onto its plan at the
    window's end, then (if that fails) to the goal; commit the first candidate
    re-simulation finds sound and return None, else every collision the
    candidates ran into."""
    clean, points = try_window(workspace, repair, planning, static, dynamic)
    if clean is None:
        return points
    workspace.commit(repair.agent, clean)
    return None


def try_window(
    workspace: Workspace,
    repair: Repair,
    planning: Planning,
    static: Sequence[Disclosure],
    dynamic: Sequence[Disclosure] = (),
) -> tuple[list[Cell] | None, list[Collision]]:
    """``replan_window``'s candidates, asked of ``planning`` (the agent, or a
    stand-in in a rehearsal) and committed nowhere: the first sound one (or
    None) and the collisions of those before it."""
    agent, t0, end = repair.agent, repair.rewind_to, repair.window_end
    points: list[Collision] = []
    for to_goal in (True,) if repair.forever else (False, True):
        alert = Alert(
            rewind_to=t0,
            window_end=end,
            to_goal=to_goal,
            static=tuple(static),
            forever=repair.forever,
            dynamic=tuple(dynamic),
            margin=repair.margin,
        )
        candidate = planning.replan(alert, workspace.deadline)
        if candidate is None or too_long(workspace, repair, candidate):
            continue
        found = workspace.occupancy.collisions(agent, candidate, t0, workspace.check_end(agent, candidate, end))
        if not found:
            return candidate, points
        points += found
    return None, points


def conflict_items(repair: Repair, t: int = -1) -> list[Item]:
    """The conflict cell as a constraint about the other agent (stamped ``t``):
    for a swap, the cell the agent was about to move into, where the other
    agent is at the conflict time (a replan that then waits into the other's
    way is caught by re-simulation, and its cell added)."""
    conflict, agent = repair.conflict, repair.agent
    other = next(a for a in conflict.agents if a != agent)
    if conflict.kind is ConflictKind.EDGE:
        into = conflict.cells[1] if agent == conflict.agents[1] else conflict.cells[0]
        return [(other, *into, t)]
    return [(other, r, c, t) for r, c in conflict.cells]


def draft(agent: int, kind: str, items: Sequence[Item]) -> Disclosure:
    """A disclosure the coordinator only rehearses with (a stand-in is told it): not in the ledger."""
    return Disclosure(agent, kind, np.asarray(items, dtype=np.int32).reshape(-1, 4))


def unknown_collision_cells(points: list[Collision], known: set[Cell]) -> dict[Cell, tuple[int, int]]:
    """Cells collided on that are not forbidden yet: the other agent seen there,
    and the timestep just after the last collision there."""
    fresh: dict[Cell, tuple[int, int]] = {}
    for t, cell, other in sorted(points):
        if cell not in known:
            fresh[cell] = (other, max(t + 1, fresh.get(cell, (0, 0))[1]))
    return fresh


def too_long(workspace: Workspace, repair: Repair, candidate: list[Cell]) -> bool:
    """Whether ``candidate`` would lengthen the longest plan by more than a wait
    may last (``max_wait`` times the phase's scale): no repair then, so the next
    tier or deferral takes the conflict, and the next phase allows twice as much
    (on the tuning set in BENCHMARKS.md, random-32-32-20's mean makespan at
    100 agents was 80.0 with unbounded detours, 61.6 with this bound)."""
    return len(candidate) - 1 > latest_arrival(workspace, repair.scale)


def latest_arrival(workspace: Workspace, scale: int) -> int:
    """The last timestep a plan handed out in a phase of ``scale`` may reach
    (``too_long``): where a rehearsal's search stops, and by when a guided route rests."""
    return workspace.occupancy.horizon() - 1 + workspace.settings.max_wait * scale


def sound(workspace: Workspace, agent: int, candidate: list[Cell], t0: int, end: int) -> bool:
    """Re-simulation finds no collision from ``t0`` to past the window."""
    return not workspace.occupancy.collides(agent, candidate, t0, workspace.check_end(agent, candidate, end))


def nearby_agents(occupancy: Occupancy, grid: GridMap, agent: int, origin: Cell, t: int, radius: int) -> list[Item]:
    """S4.0's immediate local occupancy: other agents on cells within ``radius``
    moves of ``origin`` at ``t`` (moving there, or resting there by then)."""
    seen: set[tuple[int, Cell]] = set()
    for cell in diamond(grid, origin, radius):
        for other in occupancy.cells.get((cell, t), ()):
            if other != agent:
                seen.add((other, cell))
        parked = occupancy.resting.get(cell)
        if parked is not None and parked[0] != agent and t >= parked[1]:
            seen.add((parked[0], cell))
    return [(other, r, c, -1) for other, (r, c) in sorted(seen)]


def diamond(grid: GridMap, origin: Cell, radius: int) -> list[Cell]:
    """Free cells within Manhattan distance ``radius`` of ``origin``."""
    r0, c0 = origin
    return [
        (r0 + dr, c0 + dc)
        for dr in range(-radius, radius + 1)
        for dc in range(-radius + abs(dr), radius - abs(dr) + 1)
        if grid.is_free((r0 + dr, c0 + dc))
    ]


def manhattan(a: Cell, b: Cell) -> int:
    return abs(a[0] - b[0]) + abs(a[1] - b[1])
