"""The S4 repair tiers: wait, yield, static, dynamic, local joint.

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

import numpy as np

from harness import Disclosure, Instance
from harness.errors import HarnessError
from harness.model import Cell, GridMap
from harness.search import ReservationTable
from harness.search.conflicts import ConflictKind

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
    #: For a tier that ``chooses_agent``: every agent that may act, ``agent`` first.
    actors: tuple[int, ...] = ()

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

    def standin(self, agent: int) -> Planning:
        """The agent's planning rehearsed in the coordinator: its planner and plan, told nothing."""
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


class WaitTier(Tier):
    """S4.0a: hold position. The coordinator, which re-simulates against every
    plan anyway, looks for a wait (1 to ``max_wait`` timesteps, at a timestep
    from the rewind to just before the conflict, or just before arriving for an
    agent already at its goal) after which an agent's own plan re-simulates
    clean past the window and meets fewer agents anywhere later than before;
    of every such wait of either conflicting agent, the one leaving the fewest
    collisions later, then the shortest plan, then the shortest wait. The agent
    is told only the conflict cell, as the other agent's state at the conflict
    time (one IU), and holds there: nothing else about any other agent reaches it."""

    name = "wait"
    kind = "wait"
    chooses_agent = True

    def try_repair(self, repair: Repair, told: Told, workspace: Workspace) -> bool:
        best: tuple[tuple[int, int, int], int, int, int] | None = None
        for agent in repair.actors or (repair.agent,):
            found = self._best_wait(repair, agent, workspace)
            if found is not None and (best is None or found[0] < best[0]):
                best = (found[0], agent, found[1], found[2])
        if best is None:
            return False
        _, agent, t_w, wait = best
        acting = Repair(agent, repair.conflict, repair.scale, repair.rewind_to, repair.window_end)
        plan = workspace.occupancy.paths[agent]
        workspace.disclose(agent, self.kind, conflict_items(acting, repair.conflict.time))
        workspace.commit(agent, workspace.agents[agent].yield_plan(t_w, [at(plan, t_w)], wait))
        return True

    @staticmethod
    def _best_wait(repair: Repair, agent: int, workspace: Workspace) -> tuple[tuple[int, int, int], int, int] | None:
        """``(key, timestep, wait)`` of ``agent``'s best wait, None if none will do."""
        occupancy = workspace.occupancy
        plan = occupancy.paths[agent]
        horizon = max(len(p) for p in occupancy.paths)
        first = repair.rewind_to
        now = len(occupancy.collisions(agent, plan, first, horizon))
        best: tuple[tuple[int, int, int], int, int] | None = None
        limit = workspace.settings.max_wait * repair.scale
        for t_w in wait_points(plan, repair):
            for wait in range(1, longest_wait(plan, repair, t_w, limit) + 1):
                candidate = held(plan, t_w, wait)
                if not sound(workspace, agent, candidate, t_w, repair.window_end):
                    continue
                later = len(occupancy.collisions(agent, candidate, first, horizon + wait))
                if later >= now:
                    continue  # a wait must leave fewer collisions than it found: no wait after wait for one encounter
                key = (later, len(candidate), wait)
                if best is None or key < best[0]:
                    best = (key, t_w, wait)
        return best


def wait_points(plan: list[Cell], repair: Repair) -> list[int]:
    """Where a wait may go: the timesteps from the rewind to just before the
    conflict at which the agent still moves on afterwards, latest first; for an
    agent already resting at its goal, just before it arrives."""
    rest = rest_time(plan)
    points = [t for t in range(repair.conflict.time - 1, repair.rewind_to - 1, -1) if t < rest]
    if not points and rest > 0:
        reach = repair.conflict.time - repair.rewind_to  # as far back before arriving as the window reaches
        points = list(range(rest - 1, max(-1, rest - 1 - reach), -1))
    return points


def longest_wait(plan: list[Cell], repair: Repair, t_w: int, limit: int) -> int:
    """``limit``, or for an agent arriving late instead of resting in the way, long
    enough to arrive after the conflict: makespan spent rather than information."""
    if t_w >= repair.conflict.time:
        return limit
    if rest_time(plan) <= repair.rewind_to:
        return max(limit, repair.conflict.time - t_w + 1)
    return limit


def held(plan: list[Cell], t: int, wait: int) -> list[Cell]:
    """``plan`` with the agent holding its cell at ``t`` for ``wait`` more timesteps."""
    return plan[: t + 1] + [plan[t]] * wait + plan[t + 1 :]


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
        # The wait and parking cell are chosen from everyone's plans: the alert names at least the
        # conflict cells (each the other agent's state at the conflict time), as a wait's does.
        shown = {(r, c) for _, r, c, _ in nearby}
        named = [item for item in conflict_items(repair, repair.conflict.time) if item[1:3] not in shown]
        occupied = workspace.disclose(agent, self.kind, nearby + named)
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
    times: cell-level constraints only, never a path. The coordinator
    rehearses those rounds first on a stand-in of the agent (its planner and
    its plan, told nothing) and tells the agent only a set of cells its replan
    re-simulates clean under, all at once; when the rounds do not get there,
    the agent is told nothing."""

    name = "static"
    kind = "static-cells"
    chooses_agent = True

    def try_repair(self, repair: Repair, told: Told, workspace: Workspace) -> bool:
        """Rehearsed for each agent that may act; the one told fewest cells acts
        (then the one whose plan grows least: makespan spent where it costs least)."""
        best: tuple[tuple[bool, int, int], Repair, list[Item]] | None = None
        makespan = max(len(p) for p in workspace.occupancy.paths)
        for agent in repair.actors or (repair.agent,):
            acting = Repair(agent, repair.conflict, repair.scale, repair.rewind_to, repair.window_end)
            found = self._rehearse(acting, workspace)
            if found is not None:
                added, length = found
                key = (length > makespan, len(added) + len(conflict_items(acting)), length)
                if best is None or key < best[0]:
                    best = (key, acting, added)
        if best is None:
            return False
        _, acting, added = best
        told = told if acting.agent == repair.agent else Told()
        static = [conflict_cells(acting, told, workspace)]
        if added:
            static.append(workspace.disclose(acting.agent, self.kind, added))
        return replan_window(workspace, acting, workspace.agents[acting.agent], static) is None

    def _rehearse(self, repair: Repair, workspace: Workspace) -> tuple[list[Item], int] | None:
        """The cells to forbid besides the conflict cells (none: those suffice) and
        the length of the plan they give, or None when ``static_rounds`` rounds
        find no replan that re-simulates clean."""
        standin = workspace.standin(repair.agent)
        rounds = [draft(repair.agent, self.kind, conflict_items(repair))]
        known = {(r, c) for r, c, _ in rounds[0].cells()}
        added: list[Item] = []
        for _ in range(workspace.settings.static_rounds * repair.scale):
            clean, points = try_window(workspace, repair, standin, rounds)
            if clean is not None:
                return added, len(clean)
            fresh = unknown_collision_cells(points, known)
            if not fresh:
                return None
            # Each cell to avoid until just after the collision seen there: one IU per cell.
            items = [(other, r, c, last) for (r, c), (other, last) in sorted(fresh.items())]
            rounds.append(draft(repair.agent, self.kind, items))
            added += items
            known |= set(fresh)
        return None


class DynamicTier(Tier):
    """S4.2: also give the agent short sub-paths of the agents it collides with.

    The first round shares the conflicting agent's sub-path; each further
    round shares the sub-paths of the agents the last candidate hit, a window
    further ahead. The rounds are rehearsed on a stand-in of the agent first
    (as in S4.1): the agent is told the conflict cells and the sub-paths of the
    round its replan re-simulates clean in, or nothing when none does. Only
    timesteps not shared before are disclosed (and counted)."""

    name = "dynamic"
    kind = "dynamic-subpath"

    def try_repair(self, repair: Repair, told: Told, workspace: Workspace) -> bool:
        shares = self._rehearse(repair, told, workspace)
        if shares is None:
            return False
        static = conflict_cells(repair, told, workspace)
        for items in shares:
            told.subpaths.append(workspace.disclose(repair.agent, self.kind, items))
            other, last = items[0][0], items[-1][3]
            told.shown_until[other] = max(last, told.shown_until.get(other, last))
        return replan_window(workspace, repair, workspace.agents[repair.agent], [static], told.subpaths) is None

    def _rehearse(self, repair: Repair, told: Told, workspace: Workspace) -> list[list[Item]] | None:
        """The sub-paths to share (each ``(other, row, col, t)`` items of one
        agent), or None when ``dynamic_rounds`` rounds find no clean replan."""
        settings, paths = workspace.settings, workspace.occupancy.paths
        standin = workspace.standin(repair.agent)
        static = draft(repair.agent, StaticTier.kind, conflict_items(repair))
        current = {a for a in repair.conflict.agents if a != repair.agent}
        reach = repair.window_end + settings.lookahead * repair.scale
        shown = dict(told.shown_until)
        shares: list[list[Item]] = []
        for _ in range(settings.dynamic_rounds * repair.scale):
            for other in sorted(current):  # only the agents in the way now
                first = shown.get(other, repair.rewind_to - 1) + 1
                if first <= reach:
                    shares.append([(other, *at(paths[other], t), t) for t in range(first, reach + 1)])
                    shown[other] = reach
            subpaths = [*told.subpaths, *(draft(repair.agent, self.kind, items) for items in shares)]
            points = replan_window(workspace, repair, standin, [static], subpaths, commit=False)
            if points is None:
                return shares
            told.hits = {other for _, _, other in points}
            if not told.hits:
                return None  # no path at all under what it knows: more sharing will not help
            current = told.hits
            reach += settings.window * repair.scale
        return None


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
            return False  # the search ran in the coordinator and found nothing: nothing was given to anyone
        proposals = self._sound_proposals(workspace, window, segments)
        if proposals is None:
            return False
        workspace.disclose(repair.agent, self.kind, items)
        for m, proposal in proposals.items():
            workspace.commit(m, proposal)
        return True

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
        grid, occupancy = workspace.grid, workspace.occupancy
        items: list[Item] = []
        subpaths: list[tuple[tuple[Cell, int], ...]] = []
        for other in JointTier._in_region(occupancy, grid, window, limit):
            path = occupancy.paths[other]
            inside = tuple(
                (cell, t) for t in range(window.first, limit + 1) if grid.index(cell := at(path, t)) in window.allowed
            )
            items += [(other, r, c, t) for (r, c), t in inside]
            subpaths.append(inside)
        for m, s, g in zip(window.members[1:], window.starts[1:], window.targets[1:]):
            items += [(m, s[0], s[1], window.first), (m, g[0], g[1], window.last)]
        return items, subpaths

    @staticmethod
    def _in_region(occupancy: Occupancy, grid: GridMap, window: JointWindow, limit: int) -> list[int]:
        """The non-members inside the window's region at some timestep up to ``limit``, in index
        order: found through the occupancy index rather than by walking every plan."""
        found: set[int] = set()
        cells = [grid.cell(index) for index in window.allowed]
        for cell in cells:
            found.update(a for a, rest in occupancy.resting_at(cell).items() if rest <= limit)
            for t in range(window.first, limit + 1):
                found.update(occupancy.cells.get((cell, t), ()))
        return sorted(found - set(window.members))

    @staticmethod
    def _sound_proposals(
        workspace: Workspace, window: JointWindow, segments: list[list[Cell]]
    ) -> dict[int, list[Cell]] | None:
        """Each member's segment spliced into its plan, if every one re-simulates
        clean against everyone (the others' new plans included); else None."""
        occupancy, first = workspace.occupancy, window.first
        old = {m: occupancy.paths[m] for m in window.members}
        proposals = {}
        for m, segment, back in zip(window.members, segments, window.rejoin):
            prefix = [at(old[m], t) for t in range(first)]
            proposals[m] = prefix + segment + ([] if back is None else old[m][back + 1 :])
        for m, proposal in proposals.items():
            occupancy.replace(m, proposal)
        clean = all(
            not occupancy.collides(m, p, first, workspace.check_end(m, p, window.last, old[m]))
            for m, p in proposals.items()
        )
        for m, path in old.items():
            occupancy.replace(m, path)
        return proposals if clean else None


#: Every tier, in the order the paper escalates through them.
TIERS: tuple[Tier, ...] = (WaitTier(), YieldTier(), StaticTier(), DynamicTier(), JointTier())
#: The tier names in that order (``resolved_by_tier`` keys; figures show them so).
TIER_ORDER: tuple[str, ...] = tuple(tier.name for tier in TIERS)
#: The order tried by default: cheapest disclosure first. A wait or a few forbidden
#: cells (one IU each) before an occupancy scan, then sub-paths (a window of states
#: per agent shown), and a joint window (every state in its region) last.
#: Chosen on the tuning set in BENCHMARKS.md.
DEFAULT_TIERS: tuple[str, ...] = ("wait", "static", "yield", "dynamic", "joint")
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
        told.conflict_cells = workspace.disclose(repair.agent, StaticTier.kind, conflict_items(repair))
    return told.conflict_cells


def replan_window(
    workspace: Workspace,
    repair: Repair,
    planning: Planning,
    static: Sequence[Disclosure],
    dynamic: Sequence[Disclosure] = (),
    commit: bool = True,
) -> list[Collision] | None:
    """Ask ``planning`` (the agent, or its stand-in) to replan back onto its
    plan at the window's end, then (if that fails) to the goal; return None at
    the first candidate re-simulation finds sound (committing it, unless
    ``commit`` is false), else every collision the candidates ran into."""
    clean, points = try_window(workspace, repair, planning, static, dynamic)
    if clean is None:
        return points
    if commit:
        workspace.commit(repair.agent, clean)
    return None


def try_window(
    workspace: Workspace,
    repair: Repair,
    planning: Planning,
    static: Sequence[Disclosure],
    dynamic: Sequence[Disclosure] = (),
) -> tuple[list[Cell] | None, list[Collision]]:
    """``replan_window``'s candidates: the first sound one (or None) and the collisions of those before it."""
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
        candidate = planning.replan(alert, workspace.deadline)
        if candidate is None:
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
