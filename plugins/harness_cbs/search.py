"""Conflict-Based Search (Sharon et al. 2015) for sum of costs under stay-at-target.

The high level searches a tree of constraint sets; the low level is the core's
space-time A*. Target conflicts (an agent walking through another's goal after
that agent has arrived) branch as in Li et al. (2019): either the resting agent
comes to rest later, or the other keeps off that goal from then on; the two branches
cover every solution, so the search stays optimal. The improved variant adds
a conflict-avoidance table in the low level (among cheapest paths, the one
meeting the other agents' paths least), conflict prioritisation through MDDs
(cardinal, then semi-cardinal), bypassing, and the WDG or CG heuristic
(vertex covers of the cardinal conflict graph, weighted by each pair's extra
cost or not; ``cover.py``), and corridor reasoning (``symmetry.py``).
"""

from __future__ import annotations

import heapq
import itertools
import time
from dataclasses import dataclass, field
from typing import Any

from harness import InformationLedger, Instance
from harness.model import Cell
from harness.search import DeadlineExceeded, ReservationTable, mdd, space_time_astar
from harness.search.conflicts import Conflict, at, detect, rest_time
from harness.search.timeline import SoftObstacles, Timeline

from .cover import vertex_cover, weighted_cover
from .symmetry import corridor_split

# A constraint: (kind, about, cell, t, to): "v" keep off cell at t; "e" do not
# move cell -> to between t and t+1; "from" keep off cell from t on; "rest" do
# not come to rest at the goal (cell) at t or before; "by" come to rest there by t;
# "range" keep off cell at every timestep 0..t (corridor reasoning).
Constraint = tuple[str, int, Cell, int, Cell | None]
CLASSES = ("non-cardinal", "semi-cardinal", "cardinal")


PAIR_NODES = 64  # two-agent CBS nodes per WDG edge before its open bound is used
UNSOLVABLE = 1 << 20  # a pair with no joint plan: any bound is admissible


class NodeLimit(Exception):
    """The constraint tree outgrew its bound."""


@dataclass
class Node:
    constraints: tuple[tuple[Constraint, ...], ...]
    paths: list[list[Cell]]
    cost: int
    conflicts: list[Conflict]
    h: int = 0
    classes: list[int] = field(default_factory=list)  # CLASSES index of each conflict (improved variant)


class CBS:
    def __init__(self, instance: Instance, ledger: InformationLedger, deadline: float, stats: dict[str, Any],
                 improved: bool, max_nodes: int, heuristic: str = "wdg", corridors: bool = True) -> None:  # fmt: skip
        self.instance, self.ledger, self.deadline, self.stats = instance, ledger, deadline, stats
        self.improved, self.max_nodes, self.heuristic, self.corridors = improved, max_nodes, heuristic, corridors
        self._deltas: dict[tuple[int, int, tuple[Constraint, ...], tuple[Constraint, ...]], int] = {}
        self._outside: dict[frozenset[Cell], set[int]] = {}  # free cells outside a corridor, for _arrival
        self.counters: dict[str, int] = {"expansions": 0}
        self._mdds: dict[tuple[int, tuple[Constraint, ...], int], list[set[Cell]] | None] = {}
        stats.update(hl_expanded=0, hl_generated=0, ll_calls=0, bypasses=0,
                     conflicts=dict.fromkeys(CLASSES[::-1], 0))  # fmt: skip

    def solve(self) -> list[list[Cell]] | None:
        n = self.instance.agents
        empty: tuple[tuple[Constraint, ...], ...] = tuple(() for _ in range(n))
        grid = self.instance.grid
        paths: list[list[Cell]] = []
        for agent in range(n):
            avoid = Timeline(paths, grid.width, grid.height).avoiding() if paths and self.improved else None
            path = self._plan(agent, (), avoid)
            if path is None:
                return None
            paths.append(path)
        root = self._node(empty, paths, detect(paths))
        counter = itertools.count()
        heap = [(root.cost + root.h, len(root.conflicts), next(counter), root)]
        while heap:
            *_, node = heapq.heappop(heap)
            if time.monotonic() > self.deadline:
                raise DeadlineExceeded
            if not node.conflicts:
                self.stats["ll_expansions"] = self.counters["expansions"]
                return node.paths
            self.stats["hl_expanded"] += 1
            conflict = self._choose(node)
            children = []
            bypassed = False
            # One index of the node's plans serves both branches: each replans one
            # agent against it and checks only that agent's new plan.
            grid = self.instance.grid
            timeline = Timeline(node.paths, grid.width, grid.height)
            for agent, constraint, kept in self._split(node, conflict):
                constraints = list(node.constraints)
                constraints[agent] = constraints[agent] + (constraint,)
                if kept is not None:  # a constraint the other agent's current path already meets
                    constraints[kept[0]] = constraints[kept[0]] + (kept[1],)
                path = self._plan(agent, constraints[agent], timeline.avoiding(agent) if self.improved else None)
                if path is None:
                    continue
                paths = list(node.paths)
                paths[agent] = path
                others = [c for c in node.conflicts if agent not in c.agents]
                found = sorted(others + timeline.conflicts_of(agent, path), key=lambda c: (c.time, c.agents))
                child = self._node(tuple(constraints), paths, found)
                if (self.improved and child.cost == node.cost and len(child.conflicts) < len(node.conflicts)):
                    # Bypass: the same cost with fewer conflicts; keep it instead of branching.
                    node.paths, node.conflicts = child.paths, child.conflicts
                    self.stats["bypasses"] += 1
                    bypassed = True
                    break
                children.append(child)
            if bypassed:
                node.h = self._heuristic(node) if self.improved else 0
                heapq.heappush(heap, (node.cost + node.h, len(node.conflicts), next(counter), node))
                continue
            for child in children:
                self.stats["hl_generated"] += 1
                if self.stats["hl_generated"] > self.max_nodes:
                    raise NodeLimit
                heapq.heappush(heap, (child.cost + child.h, len(child.conflicts), next(counter), child))
        self.stats["ll_expansions"] = self.counters["expansions"]
        return None

    # --- nodes and branching -----------------------------------------------------------------

    def _node(self, constraints: tuple[tuple[Constraint, ...], ...], paths: list[list[Cell]],
              conflicts: list[Conflict]) -> Node:  # fmt: skip
        node = Node(constraints, paths, sum(rest_time(p) for p in paths), conflicts)
        if self.improved and node.conflicts:
            node.h = self._heuristic(node)
        return node

    def _split(self, node: Node, conflict: Conflict) -> list[tuple[int, Constraint, tuple[int, Constraint] | None]]:
        """Corridor reasoning where it applies (improved variant), else ``_branches``."""
        if self.improved and self.corridors:
            inst = self.instance
            split = corridor_split(inst.grid, conflict, node.paths, inst.starts, inst.goals,
                                   lambda agent, cell, avoid: self._arrival(node, agent, cell, avoid))  # fmt: skip
            if split is not None:
                self.stats["corridor_splits"] = self.stats.get("corridor_splits", 0) + 1
                (a, exit_a, last_a), (b, exit_b, last_b) = split
                return [(a, ("range", b, exit_a, last_a, None), None), (b, ("range", a, exit_b, last_b, None), None)]
        return self._branches(conflict)

    def _arrival(self, node: Node, agent: int, cell: Cell, avoid: frozenset[Cell] | None) -> int | None:
        """The earliest time ``agent`` can be at ``cell`` under its constraints, outside ``avoid``."""
        grid = self.instance.grid
        allowed = None
        if avoid:
            allowed = self._outside.get(avoid)
            if allowed is None:  # the same corridor comes back often: its complement is kept
                blocked = {r * grid.width + c for r, c in avoid}
                allowed = {i for i in range(grid.width * grid.height) if grid.neighbors[i] and i not in blocked}
                self._outside[avoid] = allowed
        path = space_time_astar(grid, self.instance.starts[agent], cell, self._table(node.constraints[agent]),
                                park=False, deadline=self.deadline, allowed=allowed, counters=self.counters)  # fmt: skip
        return None if path is None else len(path) - 1

    @staticmethod
    def _branches(conflict: Conflict) -> list[tuple[int, Constraint, tuple[int, Constraint] | None]]:
        """Per child: the agent to replan, its new constraint, and optionally a
        constraint for the other agent that its current path already meets."""
        a, b = conflict.agents
        t = conflict.time
        if conflict.kind == "vertex":
            cell = conflict.cells[0]
            return [(a, ("v", b, cell, t, None), None), (b, ("v", a, cell, t, None), None)]
        if conflict.kind == "edge":
            cell, following = conflict.cells  # b moves cell -> following, a the other way
            return [(a, ("e", b, following, t, cell), None), (b, ("e", a, cell, t, following), None)]
        goal = conflict.cells[0]  # a rests at goal; b is there at t
        # Either a comes to rest later than t (it may still pass its goal before),
        # or a rests by t and b keeps off a's goal from t on: every solution keeps
        # exactly one of the two, so the children share no solution.
        return [(a, ("rest", b, goal, t, None), None), (b, ("from", a, goal, t, None), (a, ("by", b, goal, t, None)))]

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
            else:
                table.block_from(cell, t)
        return table

    def _plan(self, agent: int, constraints: tuple[Constraint, ...], avoid: SoftObstacles | None) -> list[Cell] | None:
        """The agent's cheapest path under its constraints; among those, the one
        meeting the others' current paths (``avoid``) least."""
        if constraints:
            items = []
            for kind, about, cell, t, to in constraints:
                items.append((about, cell[0], cell[1], t))
                if to is not None:
                    items.append((about, to[0], to[1], t + 1))
            self.ledger.disclose(agent, "constraint", items)
        self.stats["ll_calls"] += 1
        return space_time_astar(self.instance.grid, self.instance.starts[agent], self.instance.goals[agent],
                                self._table(constraints), deadline=self.deadline, counters=self.counters,
                                avoid=avoid)  # fmt: skip

    # --- MDDs: conflict classes and the CG heuristic -------------------------------------------

    def _mdd(self, node: Node, agent: int) -> list[set[Cell]] | None:
        cost = rest_time(node.paths[agent])
        key = (agent, node.constraints[agent], cost)
        if key not in self._mdds:
            inst = self.instance
            self._mdds[key] = mdd(inst.grid, inst.starts[agent], inst.goals[agent], cost,
                                  self._table(node.constraints[agent]))  # fmt: skip
        return self._mdds[key]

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
        """The earliest cardinal conflict, else the earliest semi-cardinal, else the earliest."""
        if not self.improved:
            return node.conflicts[0]
        rank = max(node.classes)  # classified when the node's heuristic was computed
        self.stats["conflicts"][CLASSES[rank]] += 1
        return node.conflicts[node.classes.index(rank)]

    def _heuristic(self, node: Node) -> int:
        """A vertex cover of the conflict graph: CG covers the pairs joined by
        cardinal conflicts with unit weights; WDG covers every conflicting pair
        weighted by its exact extra cost (at least 1 where the conflict is cardinal)."""
        node.classes = [CLASSES.index(self._classify(node, c)) for c in node.conflicts]
        edges = sorted({tuple(sorted(c.agents)) for c, rank in zip(node.conflicts, node.classes) if rank == 2})
        if self.heuristic == "cg":
            return vertex_cover(edges)  # type: ignore[arg-type]
        if self.heuristic == "wdg":
            pairs = sorted({tuple(sorted(c.agents)) for c in node.conflicts})
            weights = {(a, b): self._pair_delta(node, a, b, 1 if (a, b) in edges else 0) for a, b in pairs}
            if max(weights.values(), default=0) >= UNSOLVABLE:
                return UNSOLVABLE  # a pair with no joint plan: nothing below this node solves
            return weighted_cover({pair: w for pair, w in weights.items() if w > 0})
        return 0

    def _pair_delta(self, node: Node, a: int, b: int, at_least: int = 1) -> int:
        """How much more the pair costs when planned jointly under the node's
        constraints than alone: a two-agent CBS, cached per pair and constraint
        sets. Its best open bound is kept if it runs out of nodes (still a lower
        bound); at least ``at_least`` (1 when the pair has a cardinal conflict)."""
        key = (a, b, node.constraints[a], node.constraints[b])
        known = self._deltas.get(key)
        if known is not None:
            return max(at_least, known)
        pair = (a, b)
        alone = rest_time(node.paths[a]) + rest_time(node.paths[b])
        counter = itertools.count()
        heap = [(alone, next(counter), (node.constraints[a], node.constraints[b]), (node.paths[a], node.paths[b]))]
        bound = alone + 1
        for _ in range(PAIR_NODES):
            if not heap:
                bound = alone + UNSOLVABLE  # no joint plan: the node has no solution at all
                break
            cost, _, constraints, paths = heapq.heappop(heap)
            conflicts = detect(list(paths))
            if not conflicts:
                bound = cost
                break
            for local, (kind, about, cell, t, to), kept in self._branches(conflicts[0]):
                agent = pair[local]
                mine = constraints[local] + ((kind, pair[about], cell, t, to),)
                path = self._plan(agent, mine, None)
                if path is not None:
                    theirs = constraints[1 - local]
                    if kept is not None:
                        k_kind, k_about, k_cell, k_t, k_to = kept[1]
                        theirs = theirs + ((k_kind, pair[k_about], k_cell, k_t, k_to),)
                    both = (mine, theirs) if local == 0 else (theirs, mine)
                    plans = (path, paths[1]) if local == 0 else (paths[0], path)
                    heapq.heappush(heap, (rest_time(plans[0]) + rest_time(plans[1]), next(counter), both, plans))
        else:
            bound = heap[0][0] if heap else alone + UNSOLVABLE
        self._deltas[key] = bound - alone
        return max(at_least, bound - alone)
