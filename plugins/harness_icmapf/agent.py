"""The agent side of IC-MAPF: planning alone (S1) and replanning under alerts (S4).

An agent holds an ``AgentView``: the static map, its own start, goal and plan,
and the disclosures addressed to it through the run's information ledger. It
has no reference to the coordinator or to any other agent's plan, so whatever
it learns about others it learns from a disclosure, which the ledger counts.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from harness import Disclosure, Planner, PlanRequest
from harness.model import Cell, GridMap
from harness.search.conflicts import at, rest_time

from .joint import trace_back


@dataclass
class AgentView:
    grid: GridMap
    agent: int
    start: Cell
    goal: Cell
    plan: list[Cell] = field(default_factory=list)
    inbox: list[Disclosure] = field(default_factory=list)

    def receive(self, disclosure: Disclosure) -> None:
        if disclosure.recipient != self.agent:
            raise ValueError(f"disclosure for agent {disclosure.recipient} delivered to agent {self.agent}")
        if not any(d is disclosure for d in self.inbox):
            self.inbox.append(disclosure)


@dataclass(frozen=True)
class Alert:
    """What the coordinator tells an agent about one conflict: when to rewind to,
    how far the window reaches, and the disclosures that come with it."""

    rewind_to: int  # t_{j-r}
    window_end: int  # t_{j+r}
    to_goal: bool = False  # replan to the goal instead of back to the own plan at window_end
    static: tuple[Disclosure, ...] = ()  # cells to avoid over the window (S4.1): the conflict cells, then each round's
    forever: bool = False  # the static cells are agents resting at their goals: avoid them for good
    dynamic: tuple[Disclosure, ...] = ()  # other agents' sub-paths (S4.2), one disclosure each
    #: Stay within this many cells of the own plan's window (a late arrival waits near its way
    #: in); None: anywhere. Read off the agent's own plan: no information about others.
    margin: int | None = None


class Planning(Protocol):
    """What the coordinator asks of an agent: an ``Agent`` in this process, or
    one running as its own ROS 2 node (``ros_agents.RemoteAgent``)."""

    def tell(self, disclosure: Disclosure) -> None:
        """Deliver an alert (a ledger disclosure) to the agent."""
        ...

    def adopt(self, plan: list[Cell]) -> None:
        """The coordinator committed ``plan`` as the agent's plan (its own path: no IU)."""
        ...

    def plan_alone(self, start_time: int = 0, deadline: float | None = None) -> list[Cell] | None: ...

    def replan(self, alert: Alert, deadline: float | None = None) -> list[Cell] | None: ...

    def parking_routes(self, t0: int, occupied: Disclosure, radius: int) -> list[list[Cell]]: ...

    def yield_plan(self, t0: int, route: list[Cell], wait: int) -> list[Cell]: ...


class Agent:
    """An agent planning in this process, from its view only."""

    def __init__(self, view: AgentView, planner: Planner) -> None:
        self.view = view
        self.planner = planner

    def tell(self, disclosure: Disclosure) -> None:
        self.view.receive(disclosure)

    def adopt(self, plan: list[Cell]) -> None:
        self.view.plan = list(plan)

    def alone_request(self, start_time: int = 0) -> PlanRequest:
        """S1's request: the static map and the agent's own start and goal only."""
        return PlanRequest(self.view.start, start_time, self.view.goal, park=True)

    def from_start(self, segment: list[Cell] | None, start_time: int) -> list[Cell] | None:
        """S1's plan: waiting at the start until ``start_time``, then ``segment``."""
        return None if segment is None else [self.view.start] * start_time + segment

    def plan_alone(self, start_time: int = 0, deadline: float | None = None) -> list[Cell] | None:
        """S1: a plan from the static map and the agent's own start and goal only."""
        segment = self.planner.plan(self.view.grid, self.alone_request(start_time), deadline)
        return self.from_start(segment, start_time)

    def replan(self, alert: Alert, deadline: float | None = None) -> list[Cell] | None:
        """S4.1/S4.2: replace the window of the own plan, obeying the alert."""
        v = self.view
        for disclosure in (*alert.static, *alert.dynamic):
            v.receive(disclosure)
        request = self.replan_request(alert)
        segment = self.planner.plan(v.grid, request, deadline)
        if segment is None:
            return None
        prefix = [at(v.plan, t) for t in range(alert.rewind_to)]
        suffix = [] if request.park else v.plan[alert.window_end + 1 :]
        return prefix + segment + suffix

    def replan_request(self, alert: Alert) -> PlanRequest:
        """The window's planning task: from the own plan at the rewind, back onto
        it at the window's end (or to the goal), under the alert's constraints."""
        v = self.view
        t0 = alert.rewind_to
        to_goal = alert.to_goal or alert.window_end >= rest_time(v.plan)
        target = v.goal if to_goal else v.plan[alert.window_end]
        # A cell's own time, when it has one, says until when to avoid it.
        forbidden = tuple(
            ((r, c), t0, None if alert.forever else (t if t >= 0 else alert.window_end))
            for static in alert.static
            for r, c, t in static.cells()
        )
        moving = tuple(tuple(((r, c), t) for r, c, t in d.cells()) for d in alert.dynamic)
        region = None if alert.margin is None else around(v.plan[t0 : alert.window_end + 1], alert.margin)
        return PlanRequest(at(v.plan, t0), t0, target, park=to_goal, forbidden=forbidden, moving=moving, region=region)

    def parking_routes(self, t0: int, occupied: Disclosure, radius: int) -> list[list[Cell]]:
        """S4.0: routes from the own position at ``t0`` to nearby parking cells,
        at most ``radius`` moves away, through cells the occupancy disclosure
        leaves free; nearest first, starting with waiting where it stands."""
        v = self.view
        v.receive(occupied)
        blocked = {(r, c) for r, c, _ in occupied.cells()}
        origin = at(v.plan, t0)
        parent: dict[Cell, Cell | None] = {origin: None}
        frontier = deque([(origin, 0)])
        routes = []
        while frontier:
            here, hops = frontier.popleft()
            if here == origin:
                routes.append([origin])  # hold position: let the others pass first
            else:
                routes.append(trace_back(parent, here))
            if hops == radius:
                continue
            for there in v.grid.neighbors[v.grid.index(here)]:
                cell = v.grid.cell(there)
                if cell not in parent and cell not in blocked:
                    parent[cell] = here
                    frontier.append((cell, hops + 1))
        return routes

    def yield_plan(self, t0: int, route: list[Cell], wait: int) -> list[Cell]:
        """Step aside along ``route``, wait, come back, and carry on with the own plan."""
        v = self.view
        prefix = [at(v.plan, t) for t in range(t0)]
        detour = route + [route[-1]] * wait + route[-2::-1]
        return prefix + detour + v.plan[t0 + 1 :]


def around(cells: Sequence[Cell], margin: int) -> tuple[int, int, int, int]:
    """The box (row0, col0, row1, col1) holding ``cells``, ``margin`` cells wider on every side."""
    rows, cols = [r for r, _ in cells], [c for _, c in cells]
    return (min(rows) - margin, min(cols) - margin, max(rows) + margin, max(cols) + margin)


def plan_all_alone(agents: Sequence[Planning], start_time: int, deadline: float | None) -> list[list[Cell] | None]:
    """S1 for every agent: the agents in this process that share one planner
    hand it their own requests as one batch (``Planner.plan_batch``: one
    network forward pass per step for a learned planner); the others plan one
    by one. Each request holds only its agent's view, as with ``plan_alone``."""
    plans: list[list[Cell] | None] = [None] * len(agents)
    batches: dict[tuple[int, int], list[tuple[int, Agent]]] = {}
    for index, agent in enumerate(agents):
        if isinstance(agent, Agent):
            batches.setdefault((id(agent.planner), id(agent.view.grid)), []).append((index, agent))
        else:
            plans[index] = agent.plan_alone(start_time, deadline)
    for batch in batches.values():
        first = batch[0][1]
        requests = [agent.alone_request(start_time) for _, agent in batch]
        segments = first.planner.plan_batch(first.view.grid, requests, deadline)
        for (index, agent), segment in zip(batch, segments, strict=True):
            plans[index] = agent.from_start(segment, start_time)
    return plans
