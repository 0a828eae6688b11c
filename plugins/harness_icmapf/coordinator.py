"""The coordinator: S2 detection, S3 control, and the S4 tiers it escalates through.

It holds the global view (every plan). Agents get other-agent information only
as disclosures it makes through the ledger: the conflict cells (S4.1), short
sub-paths of conflicting agents (S4.2), local occupancy for a yield (S4.0), and
the states a local joint planner is given (S4.3). Every candidate repair is
re-simulated against all other agents before it is committed.
"""

from __future__ import annotations

import random
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from harness import Disclosure, InformationLedger, Instance, Planner
from harness.model import Cell
from harness.search import DeadlineExceeded, ReservationTable

from .agent import Agent, AgentView, Alert
from .detect import Conflict, Occupancy, at, detect, rest_time
from .joint import joint_astar
from .planner import region_cells, reserve_subpaths

TIERS = ("yield", "static", "dynamic", "joint")
KIND_OF_TIER = {"yield": "occupancy", "static": "static-cells", "dynamic": "dynamic-subpath", "joint": "joint-window"}


@dataclass(frozen=True)
class Settings:
    policy: str
    rewind: int
    window: int
    parking_radius: int
    max_wait: int
    static_rounds: int
    dynamic_rounds: int
    joint_agents: int
    joint_window: int
    joint_expansions: int
    repairs_per_agent: int
    phases: int
    tiers: tuple[str, ...]
    try_other: bool
    reenter: str
    lookahead: int
    joint_margin: int
    joint_budget: int


class Coordinator:
    def __init__(self, instance: Instance, planner: Planner, ledger: InformationLedger, settings: Settings,
                 seed: int, deadline: float, stats: dict[str, Any]) -> None:  # fmt: skip
        self.instance, self.grid, self.ledger, self.settings = instance, instance.grid, ledger, settings
        self.rng = random.Random(seed)
        self.deadline = deadline
        self.stats = stats
        self.agents = [Agent(AgentView(instance.grid, a, s, g), planner)
                       for a, (s, g) in enumerate(zip(instance.starts, instance.goals))]  # fmt: skip
        self.deferred: set[int] = set()
        self.scale = 1
        self.repairs: Counter[int] = Counter()
        self.resolved: Counter[str] = Counter()
        self.attempts: Counter[str] = Counter()
        self._alert_time = -1  # the conflict being resolved: what each alert is stamped with
        stats.update(resolved_by_tier=self.resolved, attempts_by_tier=self.attempts, deferred=0, phases=0, repairs=0, iterations=0)

    # --- the pipeline ----------------------------------------------------------------

    def solve(self) -> list[list[Cell]] | None:
        paths = []
        for agent in self.agents:  # S1: every agent alone
            path = agent.plan_alone(0, self.deadline)
            if path is None:
                return None
            agent.view.plan = path
            paths.append(path)
        self.occupancy = Occupancy(paths)
        self.stats["initial_conflicts"] = len(detect(paths))
        for phase in range(1, self.settings.phases + 1):
            self.stats["phases"] = phase
            self.scale = phase
            self.repairs.clear()
            if phase > 1:
                if not self.deferred:
                    break
                self._reintroduce()
            self._resolve_all()
            if not self.deferred:
                break
        if self.deferred or detect(self.occupancy.paths):
            return None
        return [list(p) for p in self.occupancy.paths]

    def _resolve_all(self) -> None:
        while True:
            if time.monotonic() > self.deadline:
                raise DeadlineExceeded
            conflicts = detect(self.occupancy.paths)
            if not conflicts:
                return
            self.stats["iterations"] += 1
            conflict = conflicts[0]
            self._alert_time = conflict.time
            chosen = self._resolve(conflict, conflicts)
            if chosen is not None:
                self._defer(chosen)

    def _reintroduce(self) -> None:
        """Phase 2+: deferred agents plan alone again, from time 0 or once the others are done (``reenter``)."""
        others = [p for a, p in enumerate(self.occupancy.paths) if a not in self.deferred]
        begin = 0 if self.settings.reenter == "start" else max((rest_time(p) for p in others), default=0)
        for agent in sorted(self.deferred):
            path = self.agents[agent].plan_alone(begin, self.deadline)
            if path is not None:
                self._commit(agent, path, count=False)
        self.deferred.clear()

    def _disclose(self, agent: int, kind: str, items: Any) -> Disclosure:
        """An alert to ``agent``, stamped with the time of the conflict being resolved."""
        return self.ledger.disclose(agent, kind, items, at=self._alert_time)

    # --- S3: control ---------------------------------------------------------------------

    def _resolve(self, conflict: Conflict, conflicts: list[Conflict]) -> int | None:
        """Try the tiers; ``None`` when resolved, else the agent to defer."""
        movable = [a for a in conflict.agents if a not in self.deferred]
        if not movable:
            return conflict.agents[0]
        chosen = self._select(movable, conflicts, conflict)
        order = [chosen] + ([a for a in movable if a != chosen] if self.settings.try_other else [])
        order = [a for a in order if self.repairs[a] < self.settings.repairs_per_agent * self.scale]
        memos: dict[int, dict[str, Any]] = {a: {} for a in order}
        anchored = [a for a in movable if self._anchored(a, conflict.time)]
        for tier in self.settings.tiers:  # a tier for both agents before the next, costlier tier
            tried: set[int] = set()
            for agent in order:
                actor = anchored[0] if tier == "yield" and anchored and agent == chosen else agent
                if actor in tried:
                    continue
                tried.add(actor)
                self.attempts[tier] += 1
                if getattr(self, f"_try_{tier}")(actor, conflict, memos.setdefault(actor, {})):
                    self.resolved[tier] += 1
                    return None
        return chosen

    def _select(self, movable: list[int], conflicts: list[Conflict], conflict: Conflict) -> int:
        if len(movable) == 1:
            return movable[0]
        policy = self.settings.policy
        if policy == "random":
            return self.rng.choice(movable)
        if policy == "farthest":
            t0 = self._rewind(conflict.time)
            return max(movable, key=lambda a: (self._manhattan(at(self.occupancy.paths[a], t0), self.instance.goals[a]), -a))
        involvement = Counter(a for c in conflicts for a in c.agents)
        return min(movable, key=lambda a: (involvement[a], a))  # fewest future collisions

    def _anchored(self, agent: int, t: int) -> bool:
        """Parked at its start so far, or arrived and waiting at its goal."""
        path = self.occupancy.paths[agent]
        start = self.instance.starts[agent]
        return t >= rest_time(path) or all(at(path, u) == start for u in range(t + 1))

    # --- S4 tiers ------------------------------------------------------------------------

    def _try_yield(self, agent: int, conflict: Conflict, memo: dict[str, Any]) -> bool:
        """S4.0: step aside to a parking cell 1..radius moves away, wait, come back."""
        t0, end = self._rewind(conflict.time), self._window_end(conflict.time)
        radius = self.settings.parking_radius * self.scale
        wait_max = self.settings.max_wait * self.scale
        origin = at(self.occupancy.paths[agent], t0)
        # Immediate local occupancy: which nearby cells other agents stand on at t0.
        seen: set[tuple[int, Cell]] = set()
        for cell in self._diamond(origin, radius):
            for other in self.occupancy.cells.get((cell, t0), ()):
                if other != agent:
                    seen.add((other, cell))
            parked = self.occupancy.resting.get(cell)
            if parked is not None and parked[0] != agent and t0 >= parked[1]:
                seen.add((parked[0], cell))
        occupied = self._disclose(agent, "occupancy", [(o, r, c, -1) for o, (r, c) in sorted(seen)])
        actor = self.agents[agent]
        for route in actor.parking_routes(t0, occupied, radius):
            for wait in range(wait_max + 1):
                candidate = actor.yield_plan(t0, route, wait)
                if self._sound(agent, candidate, t0, end):
                    self._commit(agent, candidate)
                    return True
        return False

    def _try_static(self, agent: int, conflict: Conflict, memo: dict[str, Any]) -> bool:
        """S4.1: replan the window with the conflict cells forbidden.

        When a candidate still collides inside the window, the cells it collides
        on are forbidden too (one IU each) and it replans, up to
        ``static_rounds`` times: cell-level constraints only, never a path."""
        disclosure, forever = self._static_disclosure(agent, conflict, memo)
        t0, end = self._rewind(conflict.time), self._window_end(conflict.time)
        cells = memo.setdefault("static_cells", [disclosure])
        known = {(r, c) for d in cells for r, c, _ in d.cells()}
        for _ in range(self.settings.static_rounds * self.scale):
            points = self._replan_window(agent, conflict, t0, end, forever, _merged(cells))
            if points is None:
                return True
            fresh: dict[Cell, tuple[int, int]] = {}
            for t, cell, other in sorted(points):
                if cell not in known:
                    fresh[cell] = (other, max(t + 1, fresh.get(cell, (0, 0))[1]))
            if not fresh:
                return False
            # Each cell to avoid until just after the collision seen there: one IU per cell.
            items = [(o, r, c, last) for (r, c), (o, last) in sorted(fresh.items())]
            cells.append(self._disclose(agent, "static-cells", items))
            known |= set(fresh)
        return False

    def _try_dynamic(self, agent: int, conflict: Conflict, memo: dict[str, Any]) -> bool:
        """S4.2: also give the agent short sub-paths of the agents it collides with.

        The first round shares the conflicting agent's sub-path; each further
        round shares the sub-paths of the agents the last candidate hit, a
        window further ahead. Only timesteps not shared before are disclosed
        (and counted)."""
        static, forever = self._static_disclosure(agent, conflict, memo)
        t0, end = self._rewind(conflict.time), self._window_end(conflict.time)
        shown: dict[int, int] = memo.setdefault("shown_until", {})
        sent: list[Any] = memo.setdefault("subpaths", [])
        current = {a for a in conflict.agents if a != agent}
        reach = end + self.settings.lookahead * self.scale
        for _ in range(self.settings.dynamic_rounds * self.scale):
            for other in sorted(current):  # only the agents in the way now
                first = shown.get(other, t0 - 1) + 1
                if first <= reach:
                    path = self.occupancy.paths[other]
                    items = [(other, *at(path, t), t) for t in range(first, reach + 1)]
                    sent.append(self._disclose(agent, "dynamic-subpath", items))
                    shown[other] = reach
            points = self._replan_window(agent, conflict, t0, end, forever, static, sent)
            if points is None:
                return True
            hits = {other for _, _, other in points}
            memo["hits"] = hits
            if not hits:
                return False  # no path at all under what it knows: more sharing will not help
            current = hits
            reach += self.settings.window * self.scale
        return False

    def _try_joint(self, agent: int, conflict: Conflict, memo: dict[str, Any]) -> bool:
        """S4.3: joint A* for a few coupled agents over a short window."""
        half = self.settings.joint_window * self.scale
        t0, end = max(0, conflict.time - half), conflict.time + half
        paths = self.occupancy.paths
        members = [agent] + [a for a in conflict.agents if a != agent]
        near = conflict.cells[0]
        for extra in sorted(memo.get("hits", ())):  # agents the last repairs ran into, if close by
            if extra not in members and len(members) < self.settings.joint_agents + self.scale - 1:
                if self._manhattan(at(paths[extra], conflict.time), near) <= half:
                    members.append(extra)
        members = [m for m in members if m not in self.deferred]
        starts = [at(paths[m], t0) for m in members]
        rejoin: list[int | None] = []  # where each member picks its own plan up again (None: at its goal)
        targets: list[Cell] = []
        for m in members:
            t = end  # back onto its plan at the window's end, or later if another member is there then
            while t < rest_time(paths[m]) and paths[m][t] in targets:
                t += 1
            rejoin.append(None if t >= rest_time(paths[m]) else t)
            targets.append(self.instance.goals[m] if rejoin[-1] is None else paths[m][t])
        if len(set(targets)) < len(targets):
            return False
        spots = [at(paths[m], t) for m in members for t in range(t0, end + 1)]
        margin = self.settings.joint_margin
        box = (min(r for r, _ in spots) - margin, min(c for _, c in spots) - margin,
               max(r for r, _ in spots) + margin, max(c for _, c in spots) + margin)  # fmt: skip
        allowed = region_cells(self.grid, box)
        limit = end + half
        items: list[tuple[int, int, int, int]] = []
        subpaths: list[tuple[tuple[Cell, int], ...]] = []
        for other, path in enumerate(paths):
            if other in members:
                continue
            inside = tuple((cell, t) for t in range(t0, limit + 1) if self.grid.index(cell := at(path, t)) in allowed)
            items += [(other, r, c, t) for (r, c), t in inside]
            subpaths.append(inside)
        for m, s, g in zip(members[1:], starts[1:], targets[1:]):
            items += [(m, s[0], s[1], t0), (m, g[0], g[1], end)]
        if len(items) > self.settings.joint_budget * self.scale:
            return False  # too crowded for a small local problem: nothing is disclosed
        self._disclose(agent, "joint-window", items)
        table = ReservationTable(self.grid)
        reserve_subpaths(table, subpaths)
        segments = joint_astar(self.grid, starts, targets, t0, table, allowed, limit,
                               self.settings.joint_expansions * self.scale, self.deadline)  # fmt: skip
        if segments is None:
            return False
        old = {m: paths[m] for m in members}
        proposals = {}
        for m, segment, back in zip(members, segments, rejoin):
            prefix = [at(old[m], t) for t in range(t0)]
            proposals[m] = prefix + segment + ([] if back is None else old[m][back + 1 :])
        for m, proposal in proposals.items():
            self.occupancy.replace(m, proposal)
        if all(not self.occupancy.clashes(m, p, t0, self._check_end(m, p, end, old[m])) for m, p in proposals.items()):
            for m, proposal in proposals.items():
                self._commit(m, proposal)
            return True
        for m, path in old.items():
            self.occupancy.replace(m, path)
        return False

    # --- helpers ---------------------------------------------------------------------------

    def _static_disclosure(self, agent: int, conflict: Conflict, memo: dict[str, Any]) -> tuple[Any, bool]:
        """The conflict cells as one static constraint each (one IU per cell), disclosed once per conflict."""
        forever = conflict.kind == "target" and conflict.resting != agent
        if "static" not in memo:
            other = next(a for a in conflict.agents if a != agent)
            items = [(other, r, c, -1) for r, c in conflict.cells]  # both cells of a swap
            memo["static"] = self._disclose(agent, "static-cells", items)
        return memo["static"], forever

    def _replan_window(self, agent: int, conflict: Conflict, t0: int, end: int, forever: bool, static: Any,
                       dynamic: list[Any] | tuple[Any, ...] = ()) -> list[tuple[int, Cell, int]] | None:  # fmt: skip
        """Replan back onto the own plan at the window's end, then (if that fails)
        to the goal; commit the first candidate re-simulation finds sound and
        return None, else return every collision the candidates ran into."""
        points: list[tuple[int, Cell, int]] = []
        for to_goal in ((True,) if forever else (False, True)):
            alert = Alert(conflict.time, t0, end, to_goal, static, forever, tuple(dynamic))
            candidate = self.agents[agent].replan(alert, self.deadline)
            if candidate is None:
                continue
            found = self.occupancy.collisions(agent, candidate, t0, self._check_end(agent, candidate, end))
            if not found:
                self._commit(agent, candidate)
                return None
            points += found
        return points

    def _check_end(self, agent: int, candidate: list[Cell], end: int, old: list[Cell] | None = None) -> int:
        """Re-simulation reaches past the window by the delay the repair adds, plus the rewind."""
        before = old if old is not None else self.occupancy.paths[agent]
        return end + max(0, len(candidate) - len(before)) + self.settings.lookahead * self.scale

    def _sound(self, agent: int, candidate: list[Cell], t0: int, end: int) -> bool:
        return not self.occupancy.clashes(agent, candidate, t0, self._check_end(agent, candidate, end))

    def _commit(self, agent: int, path: list[Cell], count: bool = True) -> None:
        self.occupancy.replace(agent, path)
        self.agents[agent].view.plan = list(path)
        if count:
            self.repairs[agent] += 1
            self.stats["repairs"] += 1

    def _defer(self, agent: int) -> None:
        self.deferred.add(agent)
        self.stats["deferred"] += 1
        self._commit(agent, [self.instance.starts[agent]], count=False)

    def _rewind(self, t: int) -> int:
        return max(0, t - self.settings.rewind * self.scale)

    def _window_end(self, t: int) -> int:
        return t + self.settings.window * self.scale

    def _diamond(self, origin: Cell, radius: int) -> list[Cell]:
        r0, c0 = origin
        return [(r0 + dr, c0 + dc) for dr in range(-radius, radius + 1) for dc in range(-radius + abs(dr), radius - abs(dr) + 1)
                if self.grid.is_free((r0 + dr, c0 + dc))]  # fmt: skip

    @staticmethod
    def _manhattan(a: Cell, b: Cell) -> int:
        return abs(a[0] - b[0]) + abs(a[1] - b[1])


def _merged(disclosures: list[Any]) -> Any:
    """One view of several static disclosures: the agent avoids all their cells."""
    if len(disclosures) == 1:
        return disclosures[0]
    first = disclosures[0]
    return Disclosure(first.recipient, first.kind, np.concatenate([d.items for d in disclosures]))
