"""What groups of agents cost when planned together, for the high-level
heuristics: a pair by a small two-agent CBS (WDG's edge weights), a larger
group by a CBS over just those agents, and independence detection on top
(Standley 2010): where the groups' joint plans meet, merge those groups and
solve again, until the plans fit together (a solution) or a group grows too
large. Mixed into ``CBS``, whose state (instance, caches, ids, plan) it uses.
"""

from __future__ import annotations

import heapq
import itertools
from typing import TYPE_CHECKING, Any

from harness import Instance
from harness.model import Cell
from harness.search.conflicts import detect, rest_time
from harness.search.timeline import Timeline

from .choice import Prioritiser
from .cover import weighted_cover

if TYPE_CHECKING:
    from .search import Caches, Node

PAIR_NODES = 64  # two-agent CBS nodes per WDG edge before its open bound is used
GROUP_MAX = 16  # the largest conflict-graph component solved jointly for the ``groups`` heuristic
GROUP_NODES = 128  # constraint-tree nodes a group's CBS may expand before its open bound is used
UNSOLVABLE = 1 << 20  # a pair with no joint plan: any bound is admissible

class JointCosts:
    # Set by ``CBS``: the (sub-)instance searched, its agents' ids in the whole
    # instance, the shared caches, the known solution, and the settings a
    # group's own search inherits.
    instance: Instance
    ids: tuple[int, ...]
    caches: Caches
    incumbent: tuple[int, list[list[Cell]]] | None
    top: bool
    stats: dict[str, Any]
    ledger: Any
    deadline: float
    corridors: bool
    rectangles: bool
    disjoint: bool
    prioritiser: Prioritiser

    def _groups(self, node: Node, pairs: list[tuple[int, int]], weights: dict[tuple[int, int], int]) -> int:
        """The ``groups`` heuristic: per group of conflicting agents, the larger
        of the WDG cover inside it and its joint extra cost; groups share no
        agent, so the sum is a lower bound. Every partition tried gives one;
        the best is kept. Plans that fit together become the incumbent."""
        groups, best = components(pairs), 0
        while True:
            total, joint = self._groups_bound(node, groups, weights)
            best = max(best, total)
            if total >= UNSOLVABLE or joint is None or not self.top:
                return best
            clashes = self._clashes(node, joint)
            if not clashes:
                cost = sum(rest_time(p) for p in joint)
                if self.incumbent is None or cost < self.incumbent[0]:
                    self.incumbent = (cost, joint)  # returned once no open node has a lower f
                return best
            links = [(g[i], g[i + 1]) for g in groups for i in range(len(g) - 1)]
            groups = components(links + clashes)
            if max(map(len, groups)) > GROUP_MAX:
                return best

    def _groups_bound(self, node: Node, groups: list[tuple[int, ...]],
                      weights: dict[tuple[int, int], int]) -> tuple[int, list[list[Cell]] | None]:  # fmt: skip
        """Sum over ``groups`` of the larger of the WDG cover inside the group and
        its joint extra cost, with every agent's plan (its group's joint plan)
        if every group was solved, else ``None``."""
        total, joint = 0, list(node.paths)
        for group in groups:
            inside = set(group)
            cover = weighted_cover({(a, b): w for (a, b), w in weights.items() if w > 0 and a in inside and b in inside},
                                   self.caches.covers)  # fmt: skip
            if len(group) == 2:
                extra, plans = self._pair_delta(node, group[0], group[1], 0)
            elif len(group) <= GROUP_MAX:
                extra, plans = self._group_delta(node, group)
            else:
                extra, plans = 0, None
            if extra >= UNSOLVABLE:
                return UNSOLVABLE, None
            total += max(cover, extra)
            if plans is None or joint is None:
                joint = None
            else:
                for agent, plan in zip(group, plans):
                    joint[agent] = plan
        return total, joint

    def _clashes(self, node: Node, joint: list[list[Cell]]) -> list[tuple[int, int]]:
        """The pairs of agents whose plans in ``joint`` conflict; only the plans
        that differ from the node's are checked against the rest."""
        replaced = {a for a, plan in enumerate(joint) if plan is not node.paths[a]}
        found = {tuple(sorted(c.agents)) for c in node.conflicts if not replaced.intersection(c.agents)}
        timeline = Timeline(joint, self.instance.grid.width, self.instance.grid.height)
        for a in replaced:
            found.update(tuple(sorted(c.agents)) for c in timeline.conflicts_of(a, joint[a]))
        return sorted(found)  # type: ignore[arg-type]

    def _pair_delta(self, node: Node, a: int, b: int, at_least: int = 1) -> tuple[int, tuple[list[Cell], ...] | None]:
        """How much more the pair costs when planned jointly under the node's
        constraints than alone, and the joint plans if found: a two-agent CBS,
        cached per pair and constraint sets. Its best open bound is kept if it
        runs out of nodes (still a lower bound); at least ``at_least`` (1 when
        the pair has a cardinal conflict)."""
        key = (self.ids[a], self.ids[b], node.constraints[a], node.constraints[b])
        known = self.caches.deltas.get(key)
        if known is not None:
            return max(at_least, known[0]), known[1]
        pair = (a, b)
        alone = rest_time(node.paths[a]) + rest_time(node.paths[b])
        counter = itertools.count()
        heap = [(alone, next(counter), (node.constraints[a], node.constraints[b]), (node.paths[a], node.paths[b]))]
        bound, plans = alone + 1, None
        for _ in range(PAIR_NODES):
            if not heap:
                bound = alone + UNSOLVABLE  # no joint plan: the node has no solution at all
                break
            cost, _, constraints, paths = heapq.heappop(heap)
            conflicts = detect(list(paths))
            if not conflicts:
                bound, plans = cost, paths
                break
            for local, constraint, kept in self._branches(conflicts[0], (self.ids[a], self.ids[b]), 0 if self.disjoint else None):
                agent = pair[local]
                mine = constraints[local] + (constraint,)
                path = self._plan(agent, mine, None)
                if path is not None:
                    theirs = constraints[1 - local] if kept is None else constraints[1 - local] + (kept[1],)
                    both = (mine, theirs) if local == 0 else (theirs, mine)
                    found = (path, paths[1]) if local == 0 else (paths[0], path)
                    heapq.heappush(heap, (rest_time(found[0]) + rest_time(found[1]), next(counter), both, found))
        else:
            bound = heap[0][0] if heap else alone + UNSOLVABLE
        self.caches.deltas[key] = (bound - alone, plans)
        return max(at_least, bound - alone), plans

    def _group_delta(self, node: Node, group: tuple[int, ...]) -> tuple[int, tuple[list[Cell], ...] | None]:
        """Like ``_pair_delta`` for a larger group: a CBS over just those agents
        (WDG heuristic, at most ``GROUP_NODES`` nodes), cached per group and
        constraint sets; its least open f if it runs out of nodes."""
        key = tuple((self.ids[a], node.constraints[a]) for a in group)
        known = self.caches.groups.get(key)
        if known is not None:
            return known
        inst = self.instance
        sub = Instance(inst.grid, tuple(inst.starts[a] for a in group), tuple(inst.goals[a] for a in group))
        stats: dict[str, Any] = {}
        search = type(self)(sub, self.ledger, self.deadline, stats, True, GROUP_NODES, "wdg",  # type: ignore[call-arg]
                            self.corridors, self.rectangles, tuple(self.ids[a] for a in group), self.caches,
                            self.disjoint, adaptive=self.prioritiser.adaptive)  # fmt: skip
        plans, cost = search.search(tuple(node.constraints[a] for a in group), [node.paths[a] for a in group])
        self.stats["group_searches"] = self.stats.get("group_searches", 0) + 1
        self.stats["group_nodes"] = self.stats.get("group_nodes", 0) + stats["hl_expanded"]
        self.stats["ll_calls"] += stats["ll_calls"]
        alone = sum(rest_time(node.paths[a]) for a in group)
        found = (UNSOLVABLE if cost >= UNSOLVABLE else cost - alone, None if plans is None else tuple(plans))
        self.caches.groups[key] = found
        return found


def components(pairs: list[tuple[int, int]]) -> list[tuple[int, ...]]:
    """The connected components of the graph with these edges, each sorted."""
    parent: dict[int, int] = {}

    def root(u: int) -> int:
        while parent.setdefault(u, u) != u:
            parent[u] = parent[parent[u]]
            u = parent[u]
        return u

    for a, b in pairs:
        parent[root(a)] = root(b)
    groups: dict[int, list[int]] = {}
    for u in parent:
        groups.setdefault(root(u), []).append(u)
    return [tuple(sorted(g)) for g in groups.values()]
