"""The S4 repair tiers: wait, yield, static, dynamic (this module) and local
joint (``joint_tier.py``), and the ordered table of them. What a tier works
with (``Repair``, ``Told``, the ``Workspace``) and the helpers tiers share are
in ``repair.py``.
"""

from __future__ import annotations

from dataclasses import replace

from harness import Disclosure
from harness.errors import HarnessError
from harness.model import Cell

from .agent import Planning
from .detect import Occupancy, at, rest_time
from .joint_tier import JointTier, JointWindow
from .repair import (
    STATIC_KIND,
    Item,
    Repair,
    Tier,
    Told,
    Workspace,
    conflict_cells,
    conflict_items,
    draft,
    latest_arrival,
    nearby_agents,
    replan_window,
    sound,
    try_window,
    unknown_collision_cells,
)

__all__ = [
    "DEFAULT_TIERS",
    "TIERS",
    "TIER_ORDER",
    "DynamicTier",
    "JointTier",
    "JointWindow",
    "Repair",
    "StaticTier",
    "Tier",
    "Told",
    "WaitTier",
    "YieldTier",
    "parse_tiers",
]


class WaitTier(Tier):
    """Hold position (tried before S4.0). The coordinator, which re-simulates
    against every plan anyway, looks for a wait after which an agent's own plan
    re-simulates clean past the window and meets fewer agents anywhere later
    than before (``wait_options`` says where and how long); of every such wait
    of either conflicting agent, the one leaving the fewest collisions later,
    then the shortest plan, then the shortest wait. The agent is told one other
    agent's state (one IU) and holds: the conflict cell at the conflict time,
    or, for an agent that arrives at its goal later, the last state on its
    goal that it lets go first (every earlier pass goes before it too).
    Nothing else about any other agent reaches it."""

    name = "wait"
    kind = "wait"
    chooses_agent = True

    def try_repair(self, repair: Repair, told: Told, workspace: Workspace) -> bool:
        best: tuple[tuple[int, int, int], int, int, int] | None = None
        horizon = workspace.occupancy.horizon()
        for agent in repair.actors or (repair.agent,):
            found = self._best_wait(repair.by(agent), workspace, horizon)
            if found is not None and (best is None or found[0] < best[0]):
                best = (found[0], agent, found[1], found[2])
        if best is None:
            return False
        _, agent, t_w, wait = best
        plan = workspace.occupancy.paths[agent]
        bound = told_state(repair.by(agent), workspace.occupancy, plan, rest_time(plan) + wait)
        workspace.disclose(agent, self.kind, [bound])
        workspace.commit(agent, workspace.agents[agent].yield_plan(t_w, [at(plan, t_w)], wait))
        return True

    @staticmethod
    def _best_wait(repair: Repair, workspace: Workspace, horizon: int) -> tuple[tuple[int, int, int], int, int] | None:
        """``(key, timestep, wait)`` of the acting agent's best wait, None if none will do."""
        occupancy, agent = workspace.occupancy, repair.agent
        plan = occupancy.paths[agent]
        options = wait_options(plan, repair, occupancy, workspace.settings.max_wait * repair.scale)
        first = min((t for t, _ in options), default=repair.rewind_to)
        now = len(occupancy.collisions(agent, plan, first, horizon))
        best: tuple[tuple[int, int, int], int, int] | None = None
        for t_w, waits in options:
            longest = occupancy.free_after(agent, plan[t_w], t_w, waits[-1])  # held there: nobody else may come
            for wait in waits:
                if wait > longest:
                    break
                candidate = held(plan, t_w, wait)
                end = workspace.check_end(agent, candidate, repair.window_end)
                if occupancy.collides(agent, candidate, t_w + wait, end):  # held until t_w + wait: free
                    continue
                later = len(occupancy.collisions(agent, candidate, first, horizon + wait))
                if later >= now:
                    continue  # a wait must leave fewer collisions than it found: no wait after wait for one encounter
                key = (later, len(candidate), wait)
                if best is None or key < best[0]:
                    best = (key, t_w, wait)
        return best


def arrives_late(repair: Repair) -> bool:
    """The acting agent rests at its goal in a target conflict: it may arrive later instead."""
    return repair.conflict.kind == "target" and repair.conflict.resting == repair.agent


def wait_options(plan: list[Cell], repair: Repair, occupancy: Occupancy, limit: int) -> list[tuple[int, list[int]]]:
    """Each timestep a wait may go at, with the wait lengths to try there (shortest first).

    From the rewind to just before the conflict, 1 to ``limit`` timesteps (for
    an agent arriving late instead of resting in the way, long enough to
    arrive after the conflict). An agent resting at its goal in a target
    conflict may also hold at any timestep before it arrives, until one of the
    agents passing through its goal from the conflict on has gone by (without
    arriving after the longest plan ends: the makespan stays), so that one
    alert can let every earlier pass go too."""
    options = [(t_w, list(range(1, longest_wait(plan, repair, t_w, limit) + 1))) for t_w in wait_points(plan, repair)]
    if arrives_late(repair):
        rest, horizon = rest_time(plan), occupancy.horizon()
        passes = passes_through(occupancy, repair.agent, plan[-1], repair.conflict.time, horizon)
        late = sorted({t - rest + 1 + extra for _, t in passes for extra in (0, 1) if t + extra + 2 <= horizon})
        options += [(t_w, late) for t_w in range(rest - 1, -1, -1)] if late else []
    return options


def told_state(repair: Repair, occupancy: Occupancy, plan: list[Cell], arrival: int) -> Item:
    """The one state a wait tells the agent: the conflict, or for an agent
    arriving at its goal at ``arrival`` instead, the last pass through its goal
    before then (which that arrival lets go first, as every earlier one)."""
    if arrives_late(repair):
        passes = passes_through(occupancy, repair.agent, plan[-1], repair.conflict.time, arrival - 1)
        if passes:
            other, t = passes[-1]
            return (other, *plan[-1], t)
    return conflict_items(repair, repair.conflict.time)[0]


def wait_points(plan: list[Cell], repair: Repair) -> list[int]:
    """Where a wait may go: the timesteps from the rewind to just before the
    conflict at which the agent still moves on afterwards, latest first; for an
    agent already resting at its goal, the timesteps before it arrives, as far
    back as the window reaches."""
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


def passes_through(occupancy: Occupancy, agent: int, cell: Cell, first: int, last: int) -> list[tuple[int, int]]:
    """``(other, t)`` for every other agent on ``cell`` at a timestep in ``first..last``, in time order."""
    return [(o, t) for t in range(first, last + 1) for o in occupancy.cells.get((cell, t), ()) if o != agent]


def held(plan: list[Cell], t: int, wait: int) -> list[Cell]:
    """``plan`` with the agent holding its cell at ``t`` for ``wait`` more timesteps."""
    return plan[: t + 1] + [plan[t]] * wait + plan[t + 1 :]


class YieldTier(Tier):
    """S4.0: step aside to a parking cell 1..radius moves away, wait, come back.

    The agent is told the occupancy around it (every other agent's state in
    reach at the rewind) and picks the nearest parking route and shortest wait
    that re-simulate clean. The coordinator rehearses that choice first on a
    stand-in of the agent told the same occupancy (as S4.1 and S4.2 are): when
    no route and wait will do, the agent is told nothing."""

    name = "yield"
    kind = "occupancy"
    prefers_anchored = True

    def try_repair(self, repair: Repair, told: Told, workspace: Workspace) -> bool:
        agent, t0 = repair.agent, repair.rewind_to
        radius = workspace.settings.parking_radius * repair.scale
        origin = at(workspace.occupancy.paths[agent], t0)
        nearby = nearby_agents(workspace.occupancy, workspace.grid, agent, origin, t0, radius)
        # The wait and parking cell are chosen from everyone's plans: the alert names at least the
        # conflict cells (each the other agent's state at the conflict time), as a wait's does.
        shown = {(r, c) for _, r, c, _ in nearby}
        items = nearby + [item for item in conflict_items(repair, repair.conflict.time) if item[1:3] not in shown]
        if self._first_sound(workspace.standin(agent), draft(agent, self.kind, items), repair, workspace) is None:
            return False  # rehearsed: no parking route and wait will do, and nothing was disclosed
        occupied = workspace.disclose(agent, self.kind, items)
        candidate = self._first_sound(workspace.agents[agent], occupied, repair, workspace)
        if candidate is None:
            return False
        workspace.commit(agent, candidate)
        return True

    @staticmethod
    def _first_sound(actor: Planning, occupied: Disclosure, repair: Repair, workspace: Workspace) -> list[Cell] | None:
        """The first of ``actor``'s yield plans under ``occupied`` (nearest parking
        cell, then shortest wait) that re-simulates clean; None if none does."""
        t0, scale = repair.rewind_to, repair.scale
        for route in actor.parking_routes(t0, occupied, workspace.settings.parking_radius * scale):
            for wait in range(workspace.settings.max_wait * scale + 1):
                candidate = actor.yield_plan(t0, route, wait)
                if sound(workspace, repair.agent, candidate, t0, repair.window_end):
                    return candidate
        return None


class StaticTier(Tier):
    """S4.1: replan the window with the conflict cells forbidden.

    When a candidate still collides inside the window, the cells it collides
    on are forbidden too (one IU each) and it replans, up to ``static_rounds``
    times: cell-level constraints only, never a path. The coordinator
    rehearses those rounds first on a stand-in of the agent (its planner and
    its plan, told nothing) and tells the agent only a set of cells its replan
    re-simulates clean under, all at once; when the rounds do not get there,
    the agent is told nothing. An agent resting at its goal in a target
    conflict may instead arrive later (``late_arrivals``), by the end of the
    longest plan; any other replan may lengthen it as much as a wait may
    (``too_long``)."""

    name = "static"
    kind = STATIC_KIND
    chooses_agent = True

    def try_repair(self, repair: Repair, told: Told, workspace: Workspace) -> bool:
        """Rehearsed for each agent that may act; the one told fewest cells acts
        (then the one whose plan grows least: makespan spent where it costs least)."""
        best: tuple[tuple[bool, int, int], Repair, list[Item], list[Item], bool] | None = None
        makespan = workspace.occupancy.horizon()
        for agent in repair.actors or (repair.agent,):
            acting = repair.by(agent)
            options = [(acting, conflict_items(acting), latest_arrival(workspace, acting.scale), False)]
            options += [(late, first, makespan - 1, True) for late, first in late_arrivals(acting, workspace)]
            for option, first, latest, late in options:  # a late arrival: by the end of the longest plan
                found = self._rehearse(option, first, workspace, latest)
                if found is None:
                    continue
                added, length = found
                key = (length > makespan, len(added) + len(first), length)
                if best is None or key < best[0]:
                    best = (key, option, first, added, late)
        if best is None:
            return False
        _, acting, first, added, late = best
        if late:  # the pass it lets go first
            static = [workspace.disclose(acting.agent, self.kind, first)]
        else:  # the conflict cells, disclosed once per conflict
            static = [conflict_cells(acting, told if acting.agent == repair.agent else Told(), workspace)]
        if added:
            static.append(workspace.disclose(acting.agent, self.kind, added))
        return replan_window(workspace, acting, workspace.agents[acting.agent], static) is None

    def _rehearse(
        self, repair: Repair, first: list[Item], workspace: Workspace, latest: int
    ) -> tuple[list[Item], int] | None:
        """The cells to forbid besides ``first`` (none: those suffice) and the
        length of the plan they give, arriving by ``latest``, or None when
        ``static_rounds`` rounds find no such replan that re-simulates clean."""
        standin = workspace.standin(repair.agent, latest)
        rounds = [draft(repair.agent, self.kind, first)]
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


def late_arrivals(repair: Repair, workspace: Workspace) -> list[tuple[Repair, list[Item]]]:
    """For an agent resting at its goal in a target conflict: a replan that
    arrives after the last pass through its goal (by the end of the longest
    plan), rewound to before it arrives as far as the window reaches, with the
    one state that says so (that pass), its goal forbidden until then.
    Every earlier pass goes first too: one IU for all of them. The replan
    stays within ``late_margin`` cells of the plan's way in: a search over
    the whole map and every timestep up to the pass is what made late
    arrivals slow (warehouse, 256 agents: 38 s of 56; within 8 cells the same
    plans in 13 s)."""
    if not arrives_late(repair):
        return []
    occupancy = workspace.occupancy
    plan = occupancy.paths[repair.agent]
    horizon = occupancy.horizon()
    passes = passes_through(occupancy, repair.agent, plan[-1], repair.conflict.time, horizon)
    if not passes or passes[-1][1] + 2 > horizon:
        return []
    other, last = passes[-1]
    reach = repair.conflict.time - repair.rewind_to  # rewound as far before arriving as the window reaches
    margin = workspace.settings.late_margin * repair.scale  # waiting near its way in: a small search
    late = replace(repair, rewind_to=max(0, rest_time(plan) - 1 - reach), window_end=last, margin=margin)
    return [(late, [(other, *plan[-1], last)])]


class DynamicTier(Tier):
    """S4.2: also give the agent short sub-paths of the agents it collides with.

    The first round shares the conflicting agent's sub-path; each further
    round shares the sub-paths of the agents the last candidate hit, a window
    further ahead. The rounds are rehearsed on a stand-in of the agent first
    (as in S4.1): the agent is told the conflict cells and the sub-paths of the
    round its replan re-simulates clean in, or nothing when none does, or when
    they hold more than ``dynamic_budget`` states (times the phase number):
    deferring the agent costs less than that. Only timesteps not shared before
    are disclosed (and counted)."""

    name = "dynamic"
    kind = "dynamic-subpath"

    def try_repair(self, repair: Repair, told: Told, workspace: Workspace) -> bool:
        shares = self._rehearse(repair, told, workspace)
        if shares is None or sum(map(len, shares)) > workspace.settings.dynamic_budget * repair.scale:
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
        standin = workspace.standin(repair.agent, latest_arrival(workspace, repair.scale))
        static = draft(repair.agent, STATIC_KIND, conflict_items(repair))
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
            clean, points = try_window(workspace, repair, standin, [static], subpaths)
            if clean is not None:
                return shares
            told.hits = {other for _, _, other in points}
            if not told.hits:
                return None  # no path at all under what it knows: more sharing will not help
            current = told.hits
            reach += settings.window * repair.scale
        return None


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
