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
groups' plans fit together), and corridor and rectangle reasoning
(``symmetry.py``).
"""

from __future__ import annotations

import heapq
import itertools
import time
from dataclasses import dataclass, field
from typing import Any

from harness import InformationLedger, Instance
from harness.model import Cell
from harness.search import DeadlineExceeded, ReservationTable, mdd, mdd_indices, space_time_astar
from harness.search.conflicts import Conflict, at, detect, rest_time
from harness.search.timeline import Row, SoftCounts, SoftObstacles, Timeline, flat_row

from .choice import Prioritiser
from .cover import vertex_cover, weighted_cover
from .joint import UNSOLVABLE, JointCosts
from .symmetry import barrier_cells, corridor_split, rectangle_split

# A constraint: (kind, about, cell, t, to): "v" keep off cell at t; "e" do not
# move cell -> to between t and t+1; "from" keep off cell from t on; "rest" do
# not come to rest at the goal (cell) at t or before; "by" come to rest there by t;
# "range" keep off cell at every timestep 0..t (corridor reasoning); "bar" keep
# off each cell of the segment cell..to at t, t+1, ... (rectangle reasoning);
# "pv" be at cell at t, "pe" move cell -> to between t and t+1 (disjoint splitting).
Constraint = tuple[str, int, Cell, int, Cell | None]
CLASSES = ("non-cardinal", "semi-cardinal", "cardinal")




def search_stats() -> dict[str, Any]:
    """The counters every search starts from (independence detection adds its groups' into one set)."""
    return dict(hl_expanded=0, hl_generated=0, ll_calls=0, bypasses=0, conflicts=dict.fromkeys(CLASSES[::-1], 0))


class NodeLimit(Exception):
    """The constraint tree outgrew its bound."""


@dataclass
class Caches:
    """What a CBS and the smaller CBSs it runs for groups of its agents share,
    keyed by agent ids of the whole instance."""

    deltas: dict[tuple, tuple[int, tuple[list[Cell], ...] | None]] = field(default_factory=dict)
    groups: dict[tuple, tuple[int, tuple[list[Cell], ...] | None]] = field(default_factory=dict)
    mdds: dict[tuple, list[set[Cell]] | None] = field(default_factory=dict)
    outside: dict[frozenset[Cell], set[int]] = field(default_factory=dict)  # free cells outside a corridor
    # Per agent, constraint sets under which it has no path at all: so has any superset.
    dead_ends: dict[int, list[frozenset[Constraint]]] = field(default_factory=dict)
    # An agent's cheapest cost under a constraint set, once searched, and then
    # the flat MDD of that cost, which confines its later searches.
    costs: dict[tuple[int, tuple[Constraint, ...]], int] = field(default_factory=dict)
    layers: dict[tuple[int, tuple[Constraint, ...]], list[set[int]] | None] = field(default_factory=dict)
    # Vertex covers of conflict-graph components: siblings share all but one agent's pairs.
    covers: dict[frozenset[tuple[int, int, int]], int] = field(default_factory=dict)
    counters: dict[str, int] = field(default_factory=lambda: {"expansions": 0})


@dataclass
class Node:
    constraints: tuple[tuple[Constraint, ...], ...]
    paths: list[list[Cell]]
    rows: list[Row]  # each path as a timeline row (``flat_row``)
    cost: int
    conflicts: list[Conflict]
    h: int = 0
    classes: list[int] = field(default_factory=list)  # CLASSES index of each conflict (improved variant)
    weights: dict[tuple[int, int], int] = field(default_factory=dict)  # WDG weight of each conflicting pair


class CBS(JointCosts):
    """One constraint-tree search. ``ids`` names, in the whole instance, the
    agents of ``instance`` (a group's CBS searches a sub-instance); constraints,
    the ledger and the caches always use those ids."""

    def __init__(self, instance: Instance, ledger: InformationLedger, deadline: float, stats: dict[str, Any],
                 improved: bool, max_nodes: int, heuristic: str = "wdg", corridors: bool = True,
                 rectangles: bool = True, ids: tuple[int, ...] | None = None, caches: Caches | None = None,
                 disjoint: bool = True, top: bool | None = None, adaptive: bool = True) -> None:  # fmt: skip
        self.instance, self.ledger, self.deadline, self.stats = instance, ledger, deadline, stats
        self.improved, self.max_nodes, self.heuristic, self.corridors = improved, max_nodes, heuristic, corridors
        self.rectangles, self.disjoint = rectangles, disjoint and improved
        self.ids = ids if ids is not None else tuple(range(instance.agents))
        self.top = caches is None if top is None else top  # a group's search shares its caller's caches
        self.caches = caches or Caches()
        self.counters = self.caches.counters
        self.incumbent: tuple[int, list[list[Cell]]] | None = None  # a known solution (groups heuristic)
        self.soft = SoftCounts()  # the avoidance table, carried from node to node
        self.external: list[Row] = []  # rows of agents outside this search, avoided softly
        self.cap: int | None = None  # stop once no solution can cost this or less
        self.prioritiser = Prioritiser(adaptive)
        stats.update(search_stats())

    def solve(self) -> list[list[Cell]] | None:
        grid = self.instance.grid
        paths: list[list[Cell]] = []
        rows = list(self.external)  # the agents outside, then those planned so far
        for agent in range(self.instance.agents):
            avoid = None
            if rows and self.improved:
                counts = SoftCounts()
                counts.load(rows)
                avoid = counts.view(None)
            path = self._plan(agent, (), avoid)
            if path is None:
                return None
            paths.append(path)
            rows.append(flat_row(path, grid.width, grid.height))
        found, _ = self.search(tuple(() for _ in paths), paths)
        return found

    def search(self, constraints: tuple[tuple[Constraint, ...], ...],
               paths: list[list[Cell]]) -> tuple[list[list[Cell]] | None, int]:  # fmt: skip
        """The cheapest plans under ``constraints`` from a root whose ``paths`` are
        each agent's cheapest under them, and their cost. Past ``max_nodes``
        the top search raises ``NodeLimit``; a group's search returns ``None``
        and the least f still open, a lower bound on that cost."""
        grid = self.instance.grid
        root = self._node(constraints, paths, [flat_row(p, grid.width, grid.height) for p in paths], detect(paths))
        counter = itertools.count()
        heap = [(root.cost + root.h, len(root.conflicts), next(counter), root)]
        while heap:
            f, _, _, node = heapq.heappop(heap)
            if time.monotonic() > self.deadline:
                raise DeadlineExceeded
            if self.cap is not None and f > self.cap:
                return None, f
            if self.incumbent is not None and self.incumbent[0] <= f:
                return self._done(self.incumbent[1])
            if not node.conflicts:
                return self._done(node.paths)
            if self.stats["hl_generated"] > self.max_nodes:
                if self.top:
                    raise NodeLimit
                return None, f
            self.stats["hl_expanded"] += 1
            conflict = self._choose(node)
            children = []
            bypassed: tuple[Node, tuple[int, ...]] | None = None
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
                path = self._plan(agent, constraints[agent], self.soft.view(agent) if self.improved else None)
                if path is None:
                    continue
                paths, rows = list(node.paths), list(node.rows)
                paths[agent], rows[agent] = path, flat_row(path, grid.width, grid.height)
                others = [c for c in node.conflicts if agent not in c.agents]
                found = sorted(others + timeline.conflicts_of(agent, path), key=lambda c: (c.time, c.agents))
                cost = node.cost - node.rows[agent].rest + rows[agent].rest
                if self.improved and cost == node.cost and len(found) < len(node.conflicts):
                    # Bypass: the same cost with fewer conflicts; keep it instead of branching.
                    before = Node(node.constraints, node.paths, node.rows, node.cost, node.conflicts,
                                  classes=node.classes, weights=node.weights)  # fmt: skip
                    node.paths, node.rows, node.conflicts = paths, rows, found
                    self.stats["bypasses"] += 1
                    bypassed = (before, (agent,))  # the classes and weights the node keeps
                    break
                changed = (agent,) if kept is None else (agent, kept[0])
                children.append(self._node(tuple(constraints), paths, rows, found, f, (node, changed)))
            if bypassed:
                node.h = max(self._heuristic(node, bypassed), f - node.cost) if self.improved else 0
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

    def _done(self, paths: list[list[Cell]]) -> tuple[list[list[Cell]], int]:
        self.stats["ll_expansions"] = self.counters["expansions"]
        return paths, sum(rest_time(p) for p in paths)

    # --- nodes and branching -----------------------------------------------------------------

    def _node(self, constraints: tuple[tuple[Constraint, ...], ...], paths: list[list[Cell]],
              rows: list[Row], conflicts: list[Conflict], parent_f: int = 0,
              parent: tuple[Node, tuple[int, ...]] | None = None) -> Node:  # fmt: skip
        """A node; its f is at least its parent's (path-max: its solutions are
        some of the parent's, so the parent's bound holds for them too).
        ``parent`` (the node and the agents whose constraints the child
        changed) lets conflicts between unchanged agents keep their class."""
        node = Node(constraints, paths, rows, sum(row.rest for row in rows), conflicts)
        if self.improved and node.conflicts:
            node.h = max(self._heuristic(node, parent), parent_f - node.cost)
        return node

    def _split(self, node: Node, conflict: Conflict) -> list[tuple[int, Constraint, tuple[int, Constraint] | None]]:
        """Corridor or rectangle reasoning where it applies (improved variant), else ``_branches``."""
        ids = self.ids
        if self.improved and self.rectangles:
            barriers = rectangle_split(conflict, node.paths)
            if barriers is not None:
                self.stats["rectangle_splits"] = self.stats.get("rectangle_splits", 0) + 1
                (a, (first_a, last_a, t_a)), (b, (first_b, last_b, t_b)) = barriers
                return [(a, ("bar", ids[b], first_a, t_a, last_a), None), (b, ("bar", ids[a], first_b, t_b, last_b), None)]
        if self.improved and self.corridors:
            inst = self.instance
            split = corridor_split(inst.grid, conflict, node.paths, inst.starts, inst.goals,
                                   lambda agent, cell, avoid: self._arrival(node, agent, cell, avoid))  # fmt: skip
            if split is not None:
                self.stats["corridor_splits"] = self.stats.get("corridor_splits", 0) + 1
                (a, exit_a, last_a), (b, exit_b, last_b) = split
                return [(a, ("range", ids[b], exit_a, last_a, None), None),
                        (b, ("range", ids[a], exit_b, last_b, None), None)]  # fmt: skip
        positive = self._positive(node, conflict) if self.disjoint else None
        return self._branches(conflict, ids, positive)

    def _positive(self, node: Node, conflict: Conflict) -> int | None:
        """Which of the conflict's agents (0 or 1) disjoint splitting pins: the
        one for which the conflict is not cardinal, if just one is. Its other
        child then costs nothing, and the pinned child, where the cardinal
        agent gives way, keeps it from taking its alternatives (on
        random-32-32-20 with 50 agents, scenario 5, 20 % fewer nodes to the
        same bound than pinning the cardinal one)."""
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
        path = space_time_astar(grid, self.instance.starts[agent], cell, self._table(node.constraints[agent]),
                                park=False, deadline=self.deadline, allowed=allowed, counters=self.counters)  # fmt: skip
        return None if path is None else len(path) - 1

    @staticmethod
    def _branches(conflict: Conflict, ids: tuple[int, ...],
                  positive: int | None = None) -> list[tuple[int, Constraint, tuple[int, Constraint] | None]]:  # fmt: skip
        """Per child: the agent to replan, its new constraint (naming the other
        agent by its id in ``ids``), and optionally a constraint for the other
        agent that its current path already meets.

        With ``positive`` (0 or 1) a vertex or edge conflict splits disjointly
        (Li et al. 2019): that agent keeps off the conflict in one child and
        is pinned to it in the other, where the other agent keeps off. No
        solution is in both children. Other agents are kept off the pinned
        move lazily: a later conflict with it has one child only, as the other
        child's agent has no path."""
        a, b = conflict.agents
        ia, ib = ids[a], ids[b]
        t = conflict.time
        if conflict.kind == "vertex":
            cell = conflict.cells[0]
            pins = (("pv", ib, cell, t, None), ("pv", ia, cell, t, None))
            children = [(a, ("v", ib, cell, t, None), None), (b, ("v", ia, cell, t, None), None)]
        elif conflict.kind == "edge":
            cell, following = conflict.cells  # b moves cell -> following, a the other way
            pins = (("pe", ib, following, t, cell), ("pe", ia, cell, t, following))
            children = [(a, ("e", ib, following, t, cell), None), (b, ("e", ia, cell, t, following), None)]
        else:
            return CBS._target_branches(conflict, ia, ib)
        if positive is not None:
            pinned, other = conflict.agents[positive], 1 - positive
            children[other] = (children[other][0], children[other][1], (pinned, pins[positive]))
        return children  # type: ignore[return-value]

    @staticmethod
    def _target_branches(conflict: Conflict, ia: int, ib: int) -> list[tuple[int, Constraint, tuple[int, Constraint] | None]]:
        a, b = conflict.agents
        t = conflict.time
        goal = conflict.cells[0]  # a rests at goal; b is there at t
        # Either a comes to rest later than t (it may still pass its goal before),
        # or a rests by t and b keeps off a's goal from t on: every solution keeps
        # exactly one of the two, so the children share no solution.
        return [(a, ("rest", ib, goal, t, None), None), (b, ("from", ia, goal, t, None), (a, ("by", ib, goal, t, None)))]

    def _table(self, constraints: tuple[Constraint, ...]) -> ReservationTable:
        table = ReservationTable(self.instance.grid)
        for kind, _, cell, t, to in constraints:
            if kind == "v":
                table.block_vertex(cell, t)
            elif kind == "e":
                table.block_edge(cell, to, t)  # type: ignore[arg-type]
            elif kind == "rest":
                table.forbid_rest_until(t)
            elif kind == "by":
                table.require_rest_by(t)
            elif kind == "range":
                table.block_window(cell, 0, t)
            elif kind == "bar":
                for here, when in barrier_cells((cell, to, t)):  # type: ignore[arg-type]
                    table.block_vertex(here, when)
            elif kind == "pv":
                table.require_vertex(cell, t)
            elif kind == "pe":
                table.require_vertex(cell, t)
                table.require_vertex(to, t + 1)  # type: ignore[arg-type]
            else:
                table.block_from(cell, t)
        return table

    def _plan(self, agent: int, constraints: tuple[Constraint, ...], avoid: SoftObstacles | None) -> list[Cell] | None:
        """The agent's cheapest path under its constraints; among those, the one
        meeting the others' current paths (``avoid``) least. A search that
        failed before under some of these constraints is not run again: failed
        searches cover the whole space-time graph up to the constraints' horizon.
        Asked again under the same constraints, the search keeps to the MDD of
        the cost it found (in a constraint tree the same split recurs across
        branches: on random-32-32-20 with 50 agents, about 50 times per set)."""
        dead_ends = self.caches.dead_ends.setdefault(self.ids[agent], [])
        if dead_ends:
            given = frozenset(constraints)
            if any(known <= given for known in dead_ends):
                return None
        if constraints:
            items = []
            for kind, about, cell, t, to in constraints:
                if kind == "bar":
                    items.extend((about, r, c, when) for (r, c), when in barrier_cells((cell, to, t)))  # type: ignore[arg-type]
                    continue
                items.append((about, cell[0], cell[1], t))
                if to is not None:
                    items.append((about, to[0], to[1], t + 1))
            self.ledger.disclose(self.ids[agent], "constraint", items)
        self.stats["ll_calls"] += 1
        inst, key = self.instance, (self.ids[agent], constraints)
        table = self._table(constraints)
        layers = None
        cost = self.caches.costs.get(key)
        if cost is not None:  # the same constraints again (the same split in another branch)
            if key not in self.caches.layers:
                self.caches.layers[key] = mdd_indices(inst.grid, inst.starts[agent], inst.goals[agent], cost, table)
            layers = self.caches.layers[key]
        path = space_time_astar(inst.grid, inst.starts[agent], inst.goals[agent], table, deadline=self.deadline,
                                counters=self.counters, avoid=avoid, layers=layers)  # fmt: skip
        if path is None:
            dead_ends.append(frozenset(constraints))
        else:
            self.caches.costs[key] = rest_time(path)
        return path

    # --- MDDs: conflict classes and the CG heuristic -------------------------------------------

    def _mdd(self, node: Node, agent: int) -> list[set[Cell]] | None:
        cost = node.rows[agent].rest
        key = (self.ids[agent], node.constraints[agent], cost)
        mdds = self.caches.mdds
        if key not in mdds:
            inst = self.instance
            mdds[key] = mdd(inst.grid, inst.starts[agent], inst.goals[agent], cost, self._table(node.constraints[agent]))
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
        if t >= cost:
            return True  # resting at its goal: keeping it off there costs it at least one step
        return layers[t] == {conflict.cells[0]}

    def _classify(self, node: Node, conflict: Conflict) -> str:
        return CLASSES[sum(self._cardinal_for(node, agent, conflict) for agent in conflict.agents)]

    def _choose(self, node: Node) -> Conflict:
        """The first conflict (basic variant), or the prioritiser's choice
        (``choice.py``) from the classes and weights the node's heuristic found."""
        if not self.improved:
            return node.conflicts[0]
        i = self.prioritiser.choose(node.conflicts, node.classes, node.weights)
        self.stats["conflicts"][CLASSES[node.classes[i]]] += 1
        return node.conflicts[i]

    def _heuristic(self, node: Node, parent: tuple[Node, tuple[int, ...]] | None = None) -> int:
        """A vertex cover of the conflict graph: CG covers the pairs joined by
        cardinal conflicts with unit weights; WDG covers every conflicting pair
        weighted by its exact extra cost (at least 1 where the conflict is
        cardinal); ``groups`` takes, for each component of the conflict graph
        small enough, the larger of that cover and the component's own extra
        cost when planned jointly (components share no agent, so the sum is
        still a lower bound)."""
        known: dict[int, int] = {}
        weighed: dict[tuple[int, int], int] = {}
        if parent is not None and parent[0].classes:
            before, changed = parent
            known = {id(c): rank for c, rank in zip(before.conflicts, before.classes)
                     if c.agents[0] not in changed and c.agents[1] not in changed}  # fmt: skip
            weighed = {pair: w for pair, w in before.weights.items() if pair[0] not in changed and pair[1] not in changed}
        node.classes = [known[id(c)] if id(c) in known else CLASSES.index(self._classify(node, c))
                        for c in node.conflicts]  # fmt: skip
        edges = sorted({tuple(sorted(c.agents)) for c, rank in zip(node.conflicts, node.classes) if rank == 2})
        if self.heuristic == "cg":
            return vertex_cover(edges, self.caches.covers)  # type: ignore[arg-type]
        if self.heuristic == "none":
            return 0
        pairs = sorted({tuple(sorted(c.agents)) for c in node.conflicts})
        weights = {(a, b): weighed[a, b] if (a, b) in weighed else self._pair_delta(node, a, b, 1 if (a, b) in edges else 0)[0]
                   for a, b in pairs}  # fmt: skip
        node.weights = weights
        if max(weights.values(), default=0) >= UNSOLVABLE:
            return UNSOLVABLE  # a pair with no joint plan: nothing below this node solves
        if self.heuristic == "wdg":
            return weighted_cover({pair: w for pair, w in weights.items() if w > 0}, self.caches.covers)
        return self._groups(node, pairs, weights)
