"""The coordinator: S2 detection, S3 control, and the pipeline that escalates
through the S4 tiers (``tiers.py``) and deferral, phase after phase.

It holds the global view (every plan, and their conflicts in a
``ConflictBook``). Agents get other-agent information only as disclosures it
makes through the ledger: the conflict cell of a wait, the cells of S4.1, short
sub-paths of conflicting agents (S4.2), local occupancy for a yield (S4.0), and
the states a local joint planner is given (S4.3), and the states a deferred
agent's guided route was planned around (``guided.py``). Every candidate repair is
re-simulated against all other agents before it is committed; S4.0, S4.1 and
S4.2 are rehearsed first on a ``StandIn``, which tells no agent anything.
"""

from __future__ import annotations

import dataclasses
import random
import time
from collections import Counter
from collections.abc import Sequence
from enum import Enum
from typing import Any

from harness import Disclosure, InformationLedger, Instance, Planner, PlanRequest
from harness.model import Cell
from harness.search import DeadlineExceeded

from .agent import Agent, AgentView, Alert, Planning, plan_all_alone
from .detect import Conflict, ConflictBook, Occupancy, Passing, at, rest_time
from .guided import GUIDED_KIND, GuidedReentry
from .repair import Item, Repair, Told, latest_arrival, manhattan
from .settings import Policy, Reentry, Settings
from .tiers import WaitTier
from .together import JOINT_STEP_KIND, move_together

#: Most final phases (``Reentry.has_final_phases``) after ``phases``.
FINAL_PHASES = 3


class Entry(Enum):
    """How deferred agents start again in one phase."""

    AT_START = "start"  # from time 0
    AFTER_OTHERS = "after"  # once every other agent rests
    WHEN_CLEAR = "when-clear"  # at the first timestep its plan alone meets no settled agent on the move
    GUIDED = "guided"  # one at a time, on a route planned around every other plan


class StandIn(Agent):
    """The coordinator's copy of one agent's planning: the same planner, the
    agent's own plan, and nothing it was told. The coordinator, which sees every
    plan anyway, rehearses a replan on it under constraints it has not sent, to
    find the few that suffice before telling the agent anything; what a
    stand-in is shown reaches no agent (and is not in the ledger).

    Its searches stop at ``latest``, the last timestep a plan the coordinator
    would accept may reach (``repair.too_long``): that bound is the
    coordinator's, and no agent is sent it. Within it the search finds what an
    unbounded one would (A* never expands a state beyond the cost it returns),
    so the agent, told the same constraints, plans the same path; a rehearsal
    that finds nothing ends sooner."""

    def __init__(self, view: AgentView, planner: Planner, latest: int | None = None) -> None:
        # not Agent's: a stand-in is no agent
        self.view = view
        self.planner = planner
        self.latest = latest

    def replan_request(self, alert: Alert) -> PlanRequest:
        return dataclasses.replace(super().replan_request(alert), max_time=self.latest)


class Coordinator:
    """One run's coordinator; it is the ``Workspace`` the tiers are lent."""

    occupancy: Occupancy

    def __init__(
        self,
        instance: Instance,
        planner: Planner,
        ledger: InformationLedger,
        settings: Settings,
        seed: int,
        deadline: float,
        stats: dict[str, Any],
        agents: Sequence[Planning] | None = None,
    ) -> None:
        self.instance, self.grid, self.ledger, self.settings = instance, instance.grid, ledger, settings
        self.planner = planner
        self.rng = random.Random(seed)
        self.deadline = deadline
        self.stats = stats
        self.agents: Sequence[Planning] = agents or [
            Agent(AgentView(instance.grid, a, s, g), planner)
            for a, (s, g) in enumerate(zip(instance.starts, instance.goals))
        ]
        self.deferred: set[int] = set()
        self.scale = 1
        self.repairs: Counter[int] = Counter()
        self.resolved: Counter[str] = Counter()
        self.attempts: Counter[str] = Counter()
        self._alert_time = -1  # the conflict being resolved: what each alert is stamped with
        stats.update(
            resolved_by_tier=self.resolved,
            attempts_by_tier=self.attempts,
            deferred=0,
            phases=0,
            repairs=0,
            iterations=0,
            moved_together=0,
        )
        self._together_tried = False

    # --- the pipeline ----------------------------------------------------------------

    def solve(self) -> list[list[Cell]] | None:
        paths = []
        for agent, path in zip(self.agents, plan_all_alone(self.agents, 0, self.deadline)):  # S1: every agent alone
            if path is None:
                return None
            agent.adopt(path)
            paths.append(path)
        self.occupancy = Occupancy(paths)
        self.settings = self.settings.for_plans_alone(max(len(p) - 1 for p in paths))
        self.book = ConflictBook(self.occupancy)
        self.stats["initial_conflicts"] = len(self.book.conflicts())
        # Up to FINAL_PHASES final phases for agents the last one could not settle (``has_final_phases``).
        finals = FINAL_PHASES if self.settings.reenter.has_final_phases else 0
        for phase in range(1, self.settings.phases + 1 + finals):
            self.stats["phases"] = phase
            self.scale = min(phase, self.settings.phases)
            self.repairs.clear()
            if phase > 1:
                if not self.deferred:
                    break
                self._reintroduce(self._entry(phase))
            self._resolve_all()
            if self._too_many_deferred():
                if self._move_together():
                    break
                self._resolve_all()  # PIBT did not bring everyone home: the repairs go on
            if not self.deferred:
                break
        if self.deferred or self.book.earliest() is not None:
            return None
        return [list(p) for p in self.occupancy.paths]

    def _resolve_all(self) -> None:
        while True:
            if time.monotonic() > self.deadline:
                raise DeadlineExceeded
            conflict = self.book.earliest()
            if conflict is None:
                return
            self.stats["iterations"] += 1
            self._alert_time = conflict.time
            chosen = self._resolve(conflict)
            if chosen is not None:
                self._defer(chosen)
                if self._too_many_deferred():
                    return  # the joint step takes over (``together.py``)

    def _entry(self, phase: int) -> Entry:
        """How deferred agents re-enter in ``phase`` (``reenter``). A final phase
        re-enters them once the others rest; the one after it from time 0 again
        (for an agent that must pass somewhere before another comes to rest)."""
        reenter, phases = self.settings.reenter, self.settings.phases
        if phase > phases:
            return Entry.AFTER_OTHERS if (phase - phases) % 2 == 1 else Entry.AT_START
        if reenter is Reentry.AFTER_OTHERS:
            return Entry.AFTER_OTHERS
        if reenter is Reentry.GUIDED:
            return Entry.GUIDED
        if reenter is Reentry.WHEN_CLEAR or (reenter is Reentry.LAST_AFTER and phase == phases):
            return Entry.WHEN_CLEAR
        return Entry.AT_START

    def _reintroduce(self, entry: Entry) -> None:
        """Phase 2+: deferred agents re-enter on guided routes, or plan alone
        again and start from time 0, once the others are done, or as soon as
        their plans alone are clear of the settled agents."""
        deferred = sorted(self.deferred)
        if entry is Entry.GUIDED:
            self._reenter_guided(deferred)
            return
        if entry is Entry.WHEN_CLEAR:
            self._reenter_when_clear(deferred)
        else:
            others = [p for a, p in enumerate(self.occupancy.paths) if a not in self.deferred]
            after = entry is Entry.AFTER_OTHERS
            begin = max((rest_time(p) for p in others), default=0) if after else 0
            for agent, path in zip(deferred, plan_all_alone([self.agents[a] for a in deferred], begin, self.deadline)):
                if path is not None:
                    self._commit(agent, path, count=False)
        self.deferred.clear()

    def _reenter_when_clear(self, deferred: list[int]) -> None:
        """Each deferred agent, in turn, starts its plan alone at the first timestep
        from which it meets none of the settled agents on the move (those never
        deferred, and the ones re-entered before it; ``Passing.first_clear``):
        makespan spent instead of information. The agent is told the state that
        held it back last, one IU, as a wait is."""
        passing = Passing(self.occupancy)
        horizon = self.occupancy.horizon()
        for agent in deferred:
            alone = self.agents[agent].plan_alone(0, self.deadline)
            if alone is None:
                continue
            clear = passing.first_clear(alone, horizon)
            begin = horizon if clear is None else clear
            shown = begin if clear is None else begin - 1  # the start that was not clear, if any
            held = self._first_met(agent, [alone[0]] * shown + alone, horizon) if shown >= 0 else None
            if held is not None:
                t, (r, c), other = held
                self._alert_time = t
                self.disclose(agent, WaitTier.kind, [(other, r, c, t)])
            path = self.agents[agent].plan_alone(begin, self.deadline)
            if path is not None:
                self._commit(agent, path, count=False)
                passing.add(path)
                horizon = max(horizon, len(path))

    def _reenter_guided(self, deferred: list[int]) -> None:
        """Each deferred agent, in turn, is given a route around every other
        plan (``GuidedReentry``) that rests by the latest arrival a repair may
        make, and told the states it was planned around; one with no such
        route stays deferred, parked at its start, for the next phase."""
        guide = GuidedReentry(self.grid, self.occupancy, len(deferred))
        for agent in deferred:
            ends = (self.instance.starts[agent], self.instance.goals[agent])
            found = guide.route(agent, ends, latest_arrival(self, self.scale), self.deadline)
            if found is not None:
                self._hand_out(agent, GUIDED_KIND, *found)
                self.deferred.discard(agent)

    def _too_many_deferred(self) -> bool:
        return not self._together_tried and len(self.deferred) > self.settings.together_share * len(self.agents)

    def _move_together(self) -> bool:
        """Every agent at once (``move_together``), once: each whose path changes
        is handed it and told what it steps around. False, and nothing
        changed, if PIBT does not bring every agent home: the phases go on."""
        self._together_tried = True
        ends = list(zip(self.instance.starts, self.instance.goals))
        seed = self.rng.randrange(2**32)
        moved = move_together(self.grid, self.occupancy, ends, self.deferred, self.deadline, seed)
        if moved is None:
            return False
        for agent, (path, items) in sorted(moved.items()):
            self._hand_out(agent, JOINT_STEP_KIND, path, items)
        self.stats["moved_together"] = len(moved)
        self.deferred.clear()
        return True

    def _hand_out(self, agent: int, kind: str, path: list[Cell], items: list[Item]) -> None:
        """``agent`` adopts ``path``, computed from other agents' plans, told
        before it sets out the states ``items`` names (as ``kind``)."""
        if items:
            self._alert_time = 0
            self.disclose(agent, kind, items)
        self._commit(agent, path, count=False)

    def _first_met(self, agent: int, path: list[Cell], horizon: int) -> tuple[int, Cell, int] | None:
        """The first collision of ``path`` with an agent on the move (one resting
        for good on the way is no reason to wait: the repairs handle it)."""
        found = self.occupancy.iter_collisions(agent, path, 0, len(path) + horizon)
        return next((h for h in found if h[0] < rest_time(self.occupancy.paths[h[2]])), None)

    # --- S3: control ---------------------------------------------------------------------

    def _resolve(self, conflict: Conflict) -> int | None:
        """Try the tiers; ``None`` when resolved, else the agent to defer."""
        movable = [a for a in conflict.agents if a not in self.deferred]
        if not movable:
            return conflict.agents[0]
        chosen = self._select(movable, conflict)
        order = [chosen] + ([a for a in movable if a != chosen] if self.settings.try_other else [])
        order = [a for a in order if self.repairs[a] < self.settings.repairs_per_agent * self.scale]
        told: dict[int, Told] = {}
        anchored = [a for a in movable if self._anchored(a, conflict.time)]
        rewind_to, window_end = self._rewind(conflict.time), self._window_end(conflict.time)
        for tier in self.settings.tiers:  # a tier for both agents before the next, costlier tier
            tried: set[int] = set()
            if tier.chooses_agent and order:  # one call weighs every agent that may act
                self.attempts[tier.name] += 1
                repair = Repair(order[0], conflict, self.scale, rewind_to, window_end, tuple(order))
                if tier.try_repair(repair, told.setdefault(order[0], Told()), self):
                    self.resolved[tier.name] += 1
                    return None
                continue
            for agent in order:
                actor = anchored[0] if tier.prefers_anchored and anchored and agent == chosen else agent
                if actor in tried:
                    continue
                tried.add(actor)
                self.attempts[tier.name] += 1
                repair = Repair(actor, conflict, self.scale, rewind_to, window_end)
                if tier.try_repair(repair, told.setdefault(actor, Told()), self):
                    self.resolved[tier.name] += 1
                    return None
        return chosen

    def _select(self, movable: list[int], conflict: Conflict) -> int:
        if len(movable) == 1:
            return movable[0]
        policy = self.settings.policy
        if policy is Policy.RANDOM:
            return self.rng.choice(movable)
        if policy is Policy.FARTHEST_FROM_GOAL:
            t0 = self._rewind(conflict.time)
            goals = self.instance.goals
            return max(movable, key=lambda a: (manhattan(at(self.occupancy.paths[a], t0), goals[a]), -a))
        return min(movable, key=lambda a: (self.book.involvement(a), a))  # fewest future collisions

    def _anchored(self, agent: int, t: int) -> bool:
        """Parked at its start so far, or arrived and waiting at its goal."""
        path = self.occupancy.paths[agent]
        start = self.instance.starts[agent]
        return t >= rest_time(path) or all(at(path, u) == start for u in range(t + 1))

    # --- what the tiers are lent (the Workspace) ---------------------------------------------

    def disclose(self, agent: int, kind: str, items: Sequence[Item]) -> Disclosure:
        """An alert to ``agent``, stamped with the time of the conflict being resolved."""
        disclosure = self.ledger.disclose(agent, kind, items, at=self._alert_time)
        self.agents[agent].tell(disclosure)
        return disclosure

    def commit(self, agent: int, path: list[Cell]) -> None:
        self._commit(agent, path)

    def check_end(self, agent: int, candidate: list[Cell], end: int, old: list[Cell] | None = None) -> int:
        """Re-simulation reaches past the window by the delay the repair adds, plus the lookahead."""
        before = old if old is not None else self.occupancy.paths[agent]
        return end + max(0, len(candidate) - len(before)) + self.settings.lookahead * self.scale

    def standin(self, agent: int, latest: int | None = None) -> Planning:
        """A stand-in for ``agent`` to rehearse a replan with (``StandIn``), searching up to ``latest``."""
        start, goal = self.instance.starts[agent], self.instance.goals[agent]
        view = AgentView(self.grid, agent, start, goal, list(self.occupancy.paths[agent]))
        return StandIn(view, self.planner, latest)

    # --- helpers ---------------------------------------------------------------------------

    def _commit(self, agent: int, path: list[Cell], count: bool = True) -> None:
        self.occupancy.replace(agent, path)
        self.book.changed(agent)
        self.agents[agent].adopt(path)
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
