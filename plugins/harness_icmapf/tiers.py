"""The S4 repair tiers, cheapest first: yield, static, dynamic, local joint.

A tier is a stateless object: everything it works with is passed to
``try_repair``, namely the ``Repair`` to make (the conflict, the agent and its
window), the ``Told`` record of what that agent has already been told about
this conflict by earlier tiers, and the coordinator's ``Workspace`` (the plans,
the agents, and the only ways to disclose and to commit). Each tier discloses
under its own ledger ``kind``, so its IU can be told apart.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, ClassVar, Protocol

from harness import Disclosure, Instance
from harness.errors import HarnessError
from harness.model import Cell, GridMap
from harness.search import ReservationTable

from .agent import Alert, Planning
from .detect import Conflict, Occupancy, at, rest_time
from .joint import joint_astar
from .planner import box_cells, reserve_subpaths

if TYPE_CHECKING:
    from .settings import Settings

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

    @property
    def forever(self) -> bool:
        """The conflict cell is another agent resting at its goal: avoid it for good."""
        return self.conflict.kind == "target" and self.conflict.resting != self.agent


@dataclass
class Told:
    """What one agent has been told about the conflict being resolved, kept
    across the tiers tried for it so that nothing is disclosed (and counted) twice."""

    conflict_cells: Disclosure | None = None  # S4.1/S4.2: the conflict cells, one IU each
    static_rounds: list[Disclosure] = field(default_factory=list)  # S4.1: conflict cells, then cells added per round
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


class Tier(ABC):
    """One way of repairing a conflict; ``kind`` is the ledger kind of what it discloses."""

    name: ClassVar[str]
    kind: ClassVar[str]
    #: Tried for an anchored agent (parked at its start, or at its goal) in place of the selected one.
    prefers_anchored: ClassVar[bool] = False

    @abstractmethod
    def try_repair(self, repair: Repair, told: Told, workspace: Workspace) -> bool:
        """Commit a repair that re-simulation finds sound and return True, or
        return False (what was disclosed on the way stays on the record)."""

    def __repr__(self) -> str:
        return f"<tier {self.name}>"


class YieldTier(Tier):
    """S4.0: step aside to a parking cell 1..radius moves away, wait, come back."""

    name = "yield"
    kind = "occupancy"
    prefers_anchored = True

    def try_repair(self, repair: Repair, told: Told, workspace: Workspace) -> bool:
        settings, agent, t0 = workspace.settings, repair.agent, repair.rewind_to
        radius = settings.parking_radius * repair.scale
        origin = at(workspace.occupancy.paths[agent], t0)
        nearby = nearby_agents(workspace.occupancy, workspace.grid, agent, origin, t0, radius)
        occupied = workspace.disclose(agent, self.kind, nearby)
        actor = workspace.agents[agent]
        for route in actor.parking_routes(t0, occupied, radius):
            for wait in range(settings.max_wait * repair.scale + 1):
                candidate = actor.yield_plan(t0, route, wait)
                if sound(workspace, agent, candidate, t0, repair.window_end):
                    workspace.commit(agent, candidate)
                    return True
        return False


class StaticTier(Tier):
    """S4.1: replan the window with the conflict cells forbidden.

    When a candidate still collides inside the window, the cells it collides
    on are forbidden too (one IU each) and it replans, up to ``static_rounds``
    times: cell-level constraints only, never a path."""

    name = "static"
    kind = "static-cells"

    def try_repair(self, repair: Repair, told: Told, workspace: Workspace) -> bool:
        first = conflict_cells(repair, told, workspace)
        if not told.static_rounds:
            told.static_rounds.append(first)
        rounds = told.static_rounds
        known = {(r, c) for d in rounds for r, c, _ in d.cells()}
        for _ in range(workspace.settings.static_rounds * repair.scale):
            points = replan_window(workspace, repair, rounds)
            if points is None:
                return True
            fresh = unknown_collision_cells(points, known)
            if not fresh:
                return False
            # Each cell to avoid until just after the collision seen there: one IU per cell.
            items = [(other, r, c, last) for (r, c), (other, last) in sorted(fresh.items())]
            rounds.append(workspace.disclose(repair.agent, self.kind, items))
            known |= set(fresh)
        return False


class DynamicTier(Tier):
    """S4.2: also give the agent short sub-paths of the agents it collides with.

    The first round shares the conflicting agent's sub-path; each further
    round shares the sub-paths of the agents the last candidate hit, a window
    further ahead. Only timesteps not shared before are disclosed (and counted)."""

    name = "dynamic"
    kind = "dynamic-subpath"

    def try_repair(self, repair: Repair, told: Told, workspace: Workspace) -> bool:
        settings = workspace.settings
        static = conflict_cells(repair, told, workspace)
        current = {a for a in repair.conflict.agents if a != repair.agent}
        reach = repair.window_end + settings.lookahead * repair.scale
        for _ in range(settings.dynamic_rounds * repair.scale):
            for other in sorted(current):  # only the agents in the way now
                self._share(repair, told, workspace, other, reach)
            points = replan_window(workspace, repair, [static], told.subpaths)
            if points is None:
                return True
            told.hits = {other for _, _, other in points}
            if not told.hits:
                return False  # no path at all under what it knows: more sharing will not help
            current = told.hits
            reach += settings.window * repair.scale
        return False

    def _share(self, repair: Repair, told: Told, workspace: Workspace, other: int, reach: int) -> None:
        """Disclose ``other``'s plan up to ``reach``, from where the last share ended."""
        first = told.shown_until.get(other, repair.rewind_to - 1) + 1
        if first <= reach:
            path = workspace.occupancy.paths[other]
            items = [(other, *at(path, t), t) for t in range(first, reach + 1)]
            told.subpaths.append(workspace.disclose(repair.agent, self.kind, items))
            told.shown_until[other] = reach


@dataclass(frozen=True)
class JointWindow:
    """S4.3's local problem: ``members`` leave their plans at ``first`` and get
    back onto them (``rejoin``: the timestep, None: at the goal) at ``targets``
    by ``last``, inside the cells ``allowed``."""

    members: tuple[int, ...]
    first: int
    last: int
    starts: tuple[Cell, ...]
    targets: tuple[Cell, ...]
    rejoin: tuple[int | None, ...]
    allowed: set[int]


class JointTier(Tier):
    """S4.3: joint A* for a few coupled agents over a short window, everyone
    else a fixed reservation inside the window's region."""

    name = "joint"
    kind = "joint-window"

    def try_repair(self, repair: Repair, told: Told, workspace: Workspace) -> bool:
        settings = workspace.settings
        half = settings.joint_window * repair.scale
        first, end = max(0, repair.conflict.time - half), repair.conflict.time + half
        members = self._members(repair, told, workspace, half)
        window = self._window(workspace, members, first, end)
        if window is None:
            return False
        items, subpaths = self._reservations(workspace, window, end + half)
        if len(items) > settings.joint_budget * repair.scale:
            return False  # too crowded for a small local problem: nothing is disclosed
        workspace.disclose(repair.agent, self.kind, items)
        table = ReservationTable(workspace.grid)
        reserve_subpaths(table, subpaths)
        budget = settings.joint_expansions * repair.scale
        segments = joint_astar(
            workspace.grid,
            window.starts,
            window.targets,
            first,
            table,
            window.allowed,
            end + half,
            budget,
            workspace.deadline,
        )
        if segments is None:
            return False
        return self._commit_if_sound(workspace, window, segments)

    @staticmethod
    def _members(repair: Repair, told: Told, workspace: Workspace, half: int) -> list[int]:
        """The conflicting agents, plus agents the last repairs ran into if close by."""
        conflict, paths = repair.conflict, workspace.occupancy.paths
        members = [repair.agent] + [a for a in conflict.agents if a != repair.agent]
        most = workspace.settings.joint_agents + repair.scale - 1
        for extra in sorted(told.hits):
            if extra not in members and len(members) < most:
                if manhattan(at(paths[extra], conflict.time), conflict.cells[0]) <= half:
                    members.append(extra)
        return [m for m in members if m not in workspace.deferred]

    @staticmethod
    def _window(workspace: Workspace, members: list[int], first: int, end: int) -> JointWindow | None:
        """Where each member starts and rejoins its plan: at the window's end, or
        later if another member is there then; None when two need one target."""
        paths = workspace.occupancy.paths
        rejoin: list[int | None] = []
        targets: list[Cell] = []
        for m in members:
            t = end
            while t < rest_time(paths[m]) and paths[m][t] in targets:
                t += 1
            rejoin.append(None if t >= rest_time(paths[m]) else t)
            targets.append(workspace.instance.goals[m] if rejoin[-1] is None else paths[m][t])
        if len(set(targets)) < len(targets):
            return None
        spots = [at(paths[m], t) for m in members for t in range(first, end + 1)]
        margin = workspace.settings.joint_margin
        rows, cols = [r for r, _ in spots], [c for _, c in spots]
        box = (min(rows) - margin, min(cols) - margin, max(rows) + margin, max(cols) + margin)
        starts = tuple(at(paths[m], first) for m in members)
        allowed = box_cells(workspace.grid, box)
        return JointWindow(tuple(members), first, end, starts, tuple(targets), tuple(rejoin), allowed)

    @staticmethod
    def _reservations(
        workspace: Workspace, window: JointWindow, limit: int
    ) -> tuple[list[Item], list[tuple[tuple[Cell, int], ...]]]:
        """What the joint planner is given, as ledger items, and the other agents'
        states inside the region up to ``limit`` as sub-paths to reserve."""
        grid = workspace.grid
        items: list[Item] = []
        subpaths: list[tuple[tuple[Cell, int], ...]] = []
        for other, path in enumerate(workspace.occupancy.paths):
            if other in window.members:
                continue
            inside = tuple(
                (cell, t) for t in range(window.first, limit + 1) if grid.index(cell := at(path, t)) in window.allowed
            )
            items += [(other, r, c, t) for (r, c), t in inside]
            subpaths.append(inside)
        for m, s, g in zip(window.members[1:], window.starts[1:], window.targets[1:]):
            items += [(m, s[0], s[1], window.first), (m, g[0], g[1], window.last)]
        return items, subpaths

    @staticmethod
    def _commit_if_sound(workspace: Workspace, window: JointWindow, segments: list[list[Cell]]) -> bool:
        """Splice each member's segment into its plan; commit them all if every
        one re-simulates clean against everyone (the others' new plans included)."""
        occupancy, first = workspace.occupancy, window.first
        old = {m: occupancy.paths[m] for m in window.members}
        proposals = {}
        for m, segment, back in zip(window.members, segments, window.rejoin):
            prefix = [at(old[m], t) for t in range(first)]
            proposals[m] = prefix + segment + ([] if back is None else old[m][back + 1 :])
        for m, proposal in proposals.items():
            occupancy.replace(m, proposal)
        if all(
            not occupancy.clashes(m, p, first, workspace.check_end(m, p, window.last, old[m]))
            for m, p in proposals.items()
        ):
            for m, proposal in proposals.items():
                workspace.commit(m, proposal)
            return True
        for m, path in old.items():
            occupancy.replace(m, path)
        return False


#: Every tier, in the order the paper escalates through them.
TIERS: tuple[Tier, ...] = (YieldTier(), StaticTier(), DynamicTier(), JointTier())
#: The tier names in that order (``resolved_by_tier`` keys; figures show them so).
TIER_ORDER: tuple[str, ...] = tuple(tier.name for tier in TIERS)
_BY_NAME = {tier.name: tier for tier in TIERS}


def parse_tiers(value: str) -> tuple[Tier, ...]:
    """The ``tiers`` parameter (comma-separated names, in the order tried) as tier objects."""
    names = [name.strip() for name in value.split(",") if name.strip()]
    if not names or any(name not in _BY_NAME for name in names):
        raise HarnessError(f"--param tiers={value}: tiers are {', '.join(TIER_ORDER)}")
    return tuple(_BY_NAME[name] for name in names)


# --- what several tiers share ------------------------------------------------------------


def conflict_cells(repair: Repair, told: Told, workspace: Workspace) -> Disclosure:
    """The conflict cells as one static constraint each (one IU per cell), disclosed once per conflict."""
    if told.conflict_cells is None:
        other = next(a for a in repair.conflict.agents if a != repair.agent)
        items = [(other, r, c, -1) for r, c in repair.conflict.cells]  # both cells of a swap
        told.conflict_cells = workspace.disclose(repair.agent, StaticTier.kind, items)
    return told.conflict_cells


def replan_window(
    workspace: Workspace, repair: Repair, static: Sequence[Disclosure], dynamic: Sequence[Disclosure] = ()
) -> list[Collision] | None:
    """Replan back onto the own plan at the window's end, then (if that fails)
    to the goal; commit the first candidate re-simulation finds sound and
    return None, else return every collision the candidates ran into."""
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
        )
        candidate = workspace.agents[agent].replan(alert, workspace.deadline)
        if candidate is None:
            continue
        found = workspace.occupancy.collisions(agent, candidate, t0, workspace.check_end(agent, candidate, end))
        if not found:
            workspace.commit(agent, candidate)
            return None
        points += found
    return points


def unknown_collision_cells(points: list[Collision], known: set[Cell]) -> dict[Cell, tuple[int, int]]:
    """Cells collided on that are not forbidden yet: the other agent seen there,
    and the timestep just after the last collision there."""
    fresh: dict[Cell, tuple[int, int]] = {}
    for t, cell, other in sorted(points):
        if cell not in known:
            fresh[cell] = (other, max(t + 1, fresh.get(cell, (0, 0))[1]))
    return fresh


def sound(workspace: Workspace, agent: int, candidate: list[Cell], t0: int, end: int) -> bool:
    """Re-simulation finds no collision from ``t0`` to past the window."""
    return not workspace.occupancy.clashes(agent, candidate, t0, workspace.check_end(agent, candidate, end))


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
