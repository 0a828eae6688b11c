"""Conflict-Based Search (Sharon et al. 2015) for sum of costs under stay-at-target.

The high level searches a tree of constraint sets; the low level is the core's
space-time A*. Target conflicts (an agent walking through another's goal after
that agent has arrived) branch as in Li et al. (2019): either the resting agent
comes to rest later, or the other keeps off that goal from then on; the two branches
cover every solution, so the search stays optimal. The improved variant adds
a conflict-avoidance table in the low level (among cheapest paths, the one
meeting the other agents' paths least), conflict prioritisation through MDDs
(``choice.py``), bypassing, path-max, the WDG or CG heuristic
(vertex covers of the cardinal conflict graph, weighted by each pair's extra
cost or not; ``cover.py``) or WDG raised to small conflict groups' joint extra
costs (``groups``: a CBS over each group, which also yields a solution when the
groups' plans fit together; ``joint.py``), and corridor and rectangle reasoning
(``symmetry.py``).
"""

from __future__ import annotations

import heapq
import itertools
import time
from dataclasses import dataclass, field
from typing import Any, assert_never

from harness import InformationLedger, Instance
from harness.model import Cell
from harness.search import DeadlineExceeded, ReservationTable, mdd, mdd_indices, space_time_astar
from harness.search.conflicts import Conflict, at, detect, rest_time
from harness.search.timeline import Row, SoftCounts, SoftObstacles, Timeline, flat_row

from .choice import BY_CARDINAL_AGENTS, ConflictClass, Prioritiser
from .constraints import Branch, Constraint, ConstraintKind, Constraints, branches, disclosed_cells, reservation_table
from .cover import vertex_cover, weighted_cover
from .joint import UNSOLVABLE, groups_bound, pair_delta
from .settings import Choice, Heuristic, Settings
from .symmetry import corridor_split, rectangle_split

Pair = tuple[int, int]
Plans = list[list[Cell]]
# The cheapest plans found (None if none) and their cost, or a lower bound on it.
SearchResult = tuple[Plans | None, int]
# A node and the agents whose constraints its child changed.
Parent = tuple["Node", tuple[int, ...]]


def search_stats() -> dict[str, Any]:
    """The counters every search starts from (independence detection adds its groups' into one set)."""
    conflicts = {rank.label: 0 for rank in reversed(ConflictClass)}
    return dict(hl_expanded=0, hl_generated=0, ll_calls=0, bypasses=0, conflicts=conflicts)


class NodeLimit(Exception):
    """The constraint tree outgrew its bound."""


@dataclass
class Caches:
    """What a CBS and the smaller CBSs it runs for groups of its agents share,
    keyed by agent ids of the whole instance."""

    deltas: dict[tuple[Any, ...], tuple[int, tuple[list[Cell], ...] | None]] = field(default_factory=dict)
    groups: dict[tuple[Any, ...], tuple[int, tuple[list[Cell], ...] | None]] = field(default_factory=dict)
    mdds: dict[tuple[int, Constraints, int], list[set[Cell]] | None] = field(default_factory=dict)
    outside: dict[frozenset[Cell], set[int]] = field(default_factory=dict)  # free cells outside a corridor
    # Per agent, constraint sets under which it has no path at all: so has any superset.
    dead_ends: dict[int, list[frozenset[Constraint]]] = field(default_factory=dict)
    # An agent's cheapest cost under a constraint set, once searched, and then
    # the flat MDD of that cost, which confines its later searches.
    costs: dict[tuple[int, Constraints], int] = field(default_factory=dict)
    layers: dict[tuple[int, Constraints], list[set[int]] | None] = field(default_factory=dict)
    # Vertex covers of conflict-graph components: siblings share all but one agent's pairs.
    covers: dict[frozenset[tuple[int, int, int]], int] = field(default_factory=dict)
    counters: dict[str, int] = field(default_factory=lambda: {"expansions": 0})


@dataclass(frozen=True)
class Shared:
    """What every search of one run shares: the ledger its constraints are
    metered in, the deadline, and the caches."""

    ledger: InformationLedger
    deadline: float
    caches: Caches = field(default_factory=Caches)


@dataclass
class Node:
    constraints: tuple[Constraints, ...]
    paths: Plans
    rows: list[Row]  # each path as a timeline row (``flat_row``)
    cost: int
    conflicts: list[Conflict]
    h: int = 0
    classes: list[ConflictClass] = field(default_factory=list)  # of each conflict (improved variant)
    weights: dict[Pair, int] = field(default_factory=dict)  # WDG weight of each conflicting pair


def sub_instance(instance: Instance, group: tuple[int, ...]) -> Instance:
    """Just ``group``'s agents of ``instance``."""
    return Instance(instance.grid, tuple(instance.starts[a] for a in group), tuple(instance.goals[a] for a in group))


def agent_pair(conflict: Conflict) -> Pair:
    a, b = conflict.agents
    return (a, b) if a < b else (b, a)


class CBS:
    """One constraint-tree search. ``ids`` names, in the whole instance, the
    agents of ``instance`` (a group's CBS searches a sub-instance); constraints,
    the ledger and the caches always use those ids. Only the ``top`` search
    of a run raises ``NodeLimit``; the others return their open bound."""

    def __init__(
        self,
        instance: Instance,
        settings: Settings,
        shared: Shared,
        stats: dict[str, Any] | None = None,
        *,
        ids: tuple[int, ...] | None = None,
        top: bool = True,
    ) -> None:
        self.instance = instance
        self.settings = settings
        self.shared = shared
        self.ledger: InformationLedger = shared.ledger
        self.deadline: float = shared.deadline
        self.caches: Caches = shared.caches
        self.counters = shared.caches.counters
        self.stats: dict[str, Any] = {} if stats is None else stats
        self.ids = ids if ids is not None else tuple(range(instance.agents))
        self.top = top
        # The settings a node reads, as plain attributes.
        self.improved = settings.improved
        self.max_nodes = settings.max_nodes
        self.heuristic = settings.heuristic
        self.corridors = self.improved and settings.corridor
        self.rectangles = self.improved and settings.rectangle
        self.disjoint = self.improved and settings.disjoint
        self.soft = SoftCounts()  # the avoidance table, carried from node to node
        self.external: list[Row] = []  # rows of agents outside this search, avoided softly
        self.cap: int | None = None  # stop once no solution can cost this or less
        self.prioritiser = Prioritiser(settings.choice is Choice.ADAPTIVE)
        self.incumbent: tuple[int, Plans] | None = None  # a solution the groups heuristic found, and its cost
        self.stats.update(search_stats())

    def for_group(self, group: tuple[int, ...], settings: Settings, stats: dict[str, Any]) -> CBS:
        """A search over ``group`` (indices into this search's agents), sharing this one's caches."""
        return type(self)(
            sub_instance(self.instance, group),
            settings,
            self.shared,
            stats,
            ids=tuple(self.ids[a] for a in group),
            top=False,
        )

    def solve(self) -> Plans | None:
        paths = self._root_paths()
        if paths is None:
            return None
        found, _ = self.search(tuple(() for _ in paths), paths)
        return found

    def _root_paths(self) -> Plans | None:
        """Each agent planned alone, breaking ties (improved variant) by meeting
        the agents outside and those planned before it least."""
        grid = self.instance.grid
        paths: Plans = []
        rows = list(self.external)
        for agent in range(self.instance.agents):
            avoid = None
            if rows and self.improved:
                counts = SoftCounts()
                counts.load(rows)
                avoid = counts.view(None)
            path = self.plan(agent, (), avoid)
            if path is None:
                return None
            paths.append(path)
            rows.append(flat_row(path, grid.width, grid.height))
        return paths

    def search(self, constraints: tuple[Constraints, ...], paths: Plans) -> SearchResult:
        """The cheapest plans under ``constraints`` from a root whose ``paths`` are
        each agent's cheapest under them, and their cost. Past ``max_nodes``
        the top search raises ``NodeLimit``; another returns ``None`` and the
        least f still open, a lower bound on that cost."""
        grid = self.instance.grid
        root = self._node(constraints, paths, [flat_row(p, grid.width, grid.height) for p in paths], detect(paths))
        counter = itertools.count()
        heap = [(root.cost + root.h, len(root.conflicts), next(counter), root)]
        while heap:
            f, _, _, node = heapq.heappop(heap)
            ended = self._ended(f, node)
            if ended is not None:
                return ended
            self.stats["hl_expanded"] += 1
            children, bypassed = self._expand(node, f)
            if bypassed is not None:
                node.h = max(self._heuristic(node, bypassed), f - node.cost)
                heapq.heappush(heap, (node.cost + node.h, len(node.conflicts), next(counter), node))
                continue
            if self.improved:
                self.prioritiser.learn(f, [child.cost + child.h for child in children])
            for child in children:
                self.stats["hl_generated"] += 1
                heapq.heappush(heap, (child.cost + child.h, len(child.conflicts), next(counter), child))
        if self.incumbent is not None:
            return self._done(self.incumbent[1])
        return None, UNSOLVABLE

    def _ended(self, f: int, node: Node) -> SearchResult | None:
        """The search's result if it ends at ``node`` (popped with ``f``), else ``None``."""
        if time.monotonic() > self.deadline:
            raise DeadlineExceeded
        if self.cap is not None and f > self.cap:
            return None, f
        incumbent = self.incumbent
        if incumbent is not None and incumbent[0] <= f:
            return self._done(incumbent[1])
        if not node.conflicts:
            return self._done(node.paths)
        if self.stats["hl_generated"] > self.max_nodes:
            if self.top:
                raise NodeLimit
            return None, f
        return None

    def _done(self, paths: Plans) -> tuple[Plans, int]:
        self.stats["ll_expansions"] = self.counters["expansions"]
        return paths, sum(rest_time(p) for p in paths)

    # --- nodes and branching -----------------------------------------------------------------

    def _expand(self, node: Node, f: int) -> tuple[list[Node], Parent | None]:
        """The children of ``node`` (popped with ``f``), or, where a child
        bypasses it, no children and the node as it was before (the node now
        holding the child's plans)."""
        grid = self.instance.grid
        conflict = self._choose(node)
        children = []
        # One index of the node's plans serves both branches: each replans one
        # agent against it and checks only that agent's new plan.
        timeline = Timeline(node.paths, grid.width, grid.height, node.rows)
        if self.improved:
            self.soft.load(node.rows + self.external if self.external else node.rows)
        for agent, constraint, kept in self._split(node, conflict):
            constraints = list(node.constraints)
            constraints[agent] = constraints[agent] + (constraint,)
            if kept is not None:  # a constraint the other agent's current path already meets
                constraints[kept[0]] = constraints[kept[0]] + (kept[1],)
            path = self.plan(agent, constraints[agent], self.soft.view(agent) if self.improved else None)
            if path is None:
                continue
            paths, rows = list(node.paths), list(node.rows)
            paths[agent], rows[agent] = path, flat_row(path, grid.width, grid.height)
            others = [c for c in node.conflicts if agent not in c.agents]
            found = sorted(others + timeline.conflicts_of(agent, path), key=lambda c: (c.time, c.agents))
            cost = node.cost - node.rows[agent].rest + rows[agent].rest
            if self.improved and cost == node.cost and len(found) < len(node.conflicts):
                return [], self._bypass(node, agent, paths, rows, found)
            changed = (agent,) if kept is None else (agent, kept[0])
            children.append(self._node(tuple(constraints), paths, rows, found, f, (node, changed)))
        return children, None

    def _bypass(self, node: Node, agent: int, paths: Plans, rows: list[Row], found: list[Conflict]) -> Parent:
        """Keep a child of the same cost with fewer conflicts instead of
        branching: ``node`` takes its plans (not its constraints). Returns the
        node as it was, whose classes and weights the node keeps."""
        before = Node(
            node.constraints,
            node.paths,
            node.rows,
            node.cost,
            node.conflicts,
            classes=node.classes,
            weights=node.weights,
        )
        node.paths, node.rows, node.conflicts = paths, rows, found
        self.stats["bypasses"] += 1
        return before, (agent,)

    def _node(
        self,
        constraints: tuple[Constraints, ...],
        paths: Plans,
        rows: list[Row],
        conflicts: list[Conflict],
        parent_f: int = 0,
        parent: Parent | None = None,
    ) -> Node:
        """A node; its f is at least its parent's (path-max: its solutions are
        some of the parent's, so the parent's bound holds for them too).
        ``parent`` (the node and the agents whose constraints the child
        changed) lets conflicts between unchanged agents keep their class."""
        node = Node(constraints, paths, rows, sum(row.rest for row in rows), conflicts)
        if self.improved and node.conflicts:
            node.h = max(self._heuristic(node, parent), parent_f - node.cost)
        return node

    def _split(self, node: Node, conflict: Conflict) -> list[Branch]:
        """Rectangle or corridor reasoning where it applies (improved variant), else ``branches``."""
        ids = self.ids
        if self.rectangles:
            barriers = rectangle_split(conflict, node.paths)
            if barriers is not None:
                self.stats["rectangle_splits"] = self.stats.get("rectangle_splits", 0) + 1
                (a, (first_a, last_a, t_a)), (b, (first_b, last_b, t_b)) = barriers
                return [
                    Branch(a, Constraint(ConstraintKind.BARRIER, ids[b], first_a, t_a, last_a)),
                    Branch(b, Constraint(ConstraintKind.BARRIER, ids[a], first_b, t_b, last_b)),
                ]
        if self.corridors:
            inst = self.instance
            split = corridor_split(
                inst.grid,
                conflict,
                node.paths,
                inst.starts,
                inst.goals,
                lambda agent, cell, avoid: self._arrival(node, agent, cell, avoid),
            )
            if split is not None:
                self.stats["corridor_splits"] = self.stats.get("corridor_splits", 0) + 1
                (a, exit_a, until_a), (b, exit_b, until_b) = split
                return [
                    Branch(a, Constraint(ConstraintKind.RANGE, ids[b], exit_a, until_a)),
                    Branch(b, Constraint(ConstraintKind.RANGE, ids[a], exit_b, until_b)),
                ]
        positive = self._positive(node, conflict) if self.disjoint else None
        return branches(conflict, ids, positive)

    def _positive(self, node: Node, conflict: Conflict) -> int | None:
        """Which of the conflict's agents (0 or 1) disjoint splitting pins: the
        one for which the conflict is not cardinal, if just one is. Its other
        child then costs nothing, and the pinned child, where the cardinal
        agent gives way, keeps it from taking its alternatives."""
        if conflict.kind == "target":
            return None
        a, b = conflict.agents
        return 1 if self._cardinal_for(node, a, conflict) and not self._cardinal_for(node, b, conflict) else 0

    def _arrival(self, node: Node, agent: int, cell: Cell, avoid: frozenset[Cell] | None) -> int | None:
        """The earliest time ``agent`` can be at ``cell`` under its constraints, outside ``avoid``."""
        grid = self.instance.grid
        allowed = None
        if avoid:
            allowed = self.caches.outside.get(avoid)
            if allowed is None:  # the same corridor comes back often: its complement is kept
                blocked = {r * grid.width + c for r, c in avoid}
                allowed = {i for i in range(grid.width * grid.height) if grid.neighbors[i] and i not in blocked}
                self.caches.outside[avoid] = allowed
        path = space_time_astar(
            grid,
            self.instance.starts[agent],
            cell,
            self._table(node.constraints[agent]),
            park=False,
            deadline=self.deadline,
            allowed=allowed,
            counters=self.counters,
        )
        return None if path is None else len(path) - 1

    def _table(self, constraints: Constraints) -> ReservationTable:
        return reservation_table(self.instance.grid, constraints)

    def plan(self, agent: int, constraints: Constraints, avoid: SoftObstacles | None) -> list[Cell] | None:
        """The agent's cheapest path under its constraints; among those, the one
        meeting the others' current paths (``avoid``) least. A search that
        failed before under some of these constraints is not run again: failed
        searches cover the whole space-time graph up to the constraints' horizon.
        Asked again under the same constraints (in a constraint tree the same
        split recurs across branches), the search keeps to the MDD of the cost
        it found, which holds every cheapest path."""
        dead_ends = self.caches.dead_ends.setdefault(self.ids[agent], [])
        if dead_ends:
            given = frozenset(constraints)
            if any(known <= given for known in dead_ends):
                return None
        if constraints:
            self.ledger.disclose(self.ids[agent], "constraint", disclosed_cells(constraints))
        self.stats["ll_calls"] += 1
        inst, key = self.instance, (self.ids[agent], constraints)
        table = self._table(constraints)
        layers = None
        cost = self.caches.costs.get(key)
        if cost is not None:  # the same constraints again (the same split in another branch)
            if key not in self.caches.layers:
                self.caches.layers[key] = mdd_indices(inst.grid, inst.starts[agent], inst.goals[agent], cost, table)
            layers = self.caches.layers[key]
        path = space_time_astar(
            inst.grid,
            inst.starts[agent],
            inst.goals[agent],
            table,
            deadline=self.deadline,
            counters=self.counters,
            avoid=avoid,
            layers=layers,
        )
        if path is None:
            dead_ends.append(frozenset(constraints))
        else:
            self.caches.costs[key] = rest_time(path)
        return path

    # --- MDDs: conflict classes and the heuristics ---------------------------------------------

    def _mdd(self, node: Node, agent: int) -> list[set[Cell]] | None:
        """The agent's MDD at its current cost under its constraints in ``node``."""
        cost = node.rows[agent].rest
        key = (self.ids[agent], node.constraints[agent], cost)
        mdds = self.caches.mdds
        if key not in mdds:
            inst = self.instance
            mdds[key] = mdd(
                inst.grid, inst.starts[agent], inst.goals[agent], cost, self._table(node.constraints[agent])
            )
        return mdds[key]

    def _cardinal_for(self, node: Node, agent: int, conflict: Conflict) -> bool:
        """Whether every cheapest path of ``agent`` is caught by the conflict."""
        layers = self._mdd(node, agent)
        if layers is None:
            return False
        t = conflict.time
        cost = len(layers) - 1
        if conflict.kind == "edge":
            here = at(node.paths[agent], t)
            there = at(node.paths[agent], t + 1)
            return t + 1 <= cost and layers[t] == {here} and layers[t + 1] == {there}
        if conflict.kind not in ("vertex", "target"):
            raise ValueError(f"unknown conflict kind {conflict.kind!r}")
        if t >= cost:
            return True  # resting at its goal: keeping it off there costs it at least one step
        return layers[t] == {conflict.cells[0]}

    def _classify(self, node: Node, conflict: Conflict) -> ConflictClass:
        return BY_CARDINAL_AGENTS[sum(self._cardinal_for(node, agent, conflict) for agent in conflict.agents)]

    def _choose(self, node: Node) -> Conflict:
        """The first conflict (basic variant), or the prioritiser's choice
        (``choice.py``) from the classes and weights the node's heuristic found."""
        if not self.improved:
            return node.conflicts[0]
        i = self.prioritiser.choose(node.conflicts, node.classes, node.weights)
        self.stats["conflicts"][node.classes[i].label] += 1
        return node.conflicts[i]

    def _heuristic(self, node: Node, parent: Parent | None = None) -> int:
        """A vertex cover of the conflict graph: CG covers the pairs joined by
        cardinal conflicts with unit weights; WDG covers every conflicting pair
        weighted by its exact extra cost (at least 1 where the conflict is
        cardinal); ``groups`` takes, for each component of the conflict graph
        small enough, the larger of that cover and the component's own extra
        cost when planned jointly (components share no agent, so the sum is
        still a lower bound). Sets the node's classes (and weights)."""
        known, weighed = self._inherited(parent)
        node.classes = [known[id(c)] if id(c) in known else self._classify(node, c) for c in node.conflicts]
        cardinal = ConflictClass.CARDINAL
        edges = sorted({agent_pair(c) for c, rank in zip(node.conflicts, node.classes) if rank == cardinal})
        match self.heuristic:
            case Heuristic.CG:
                return vertex_cover(edges, self.caches.covers)
            case Heuristic.NONE:
                return 0
            case Heuristic.WDG | Heuristic.GROUPS:
                pass
            case _:
                assert_never(self.heuristic)
        pairs = sorted({agent_pair(c) for c in node.conflicts})
        weights = {
            (a, b): weighed[a, b] if (a, b) in weighed else pair_delta(self, node, a, b, int((a, b) in edges))[0]
            for a, b in pairs
        }
        node.weights = weights
        if max(weights.values(), default=0) >= UNSOLVABLE:
            return UNSOLVABLE  # a pair with no joint plan: nothing below this node solves
        if self.heuristic is Heuristic.WDG:
            return weighted_cover({pair: w for pair, w in weights.items() if w > 0}, self.caches.covers)
        return groups_bound(self, node, pairs, weights)

    @staticmethod
    def _inherited(parent: Parent | None) -> tuple[dict[int, ConflictClass], dict[Pair, int]]:
        """The classes (by conflict) and WDG weights (by pair) a child takes over
        from its parent: those of the pairs whose agents it did not replan."""
        if parent is None or not parent[0].classes:
            return {}, {}
        before, changed = parent
        known = {
            id(c): rank
            for c, rank in zip(before.conflicts, before.classes)
            if c.agents[0] not in changed and c.agents[1] not in changed
        }
        weighed = {pair: w for pair, w in before.weights.items() if pair[0] not in changed and pair[1] not in changed}
        return known, weighed
