"""What groups of agents cost when planned together, for the high-level
heuristics: a pair by a small two-agent CBS (WDG's edge weights), a larger
group by a CBS over just those agents, and independence detection on top
(Standley 2010): where the groups' joint plans meet, merge those groups and
solve again, until the plans fit together (a solution) or a group grows too
large. Each function takes the ``CBS`` it serves and uses its instance,
caches and low-level search (functions rather than a component that keeps its
search: that reference back would make every search a reference cycle, which
only the cyclic collector frees, and that is off during the search).
"""

from __future__ import annotations

import heapq
import itertools
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from harness.model import Cell
from harness.search.conflicts import detect, rest_time
from harness.search.timeline import Timeline

from .constraints import Constraints, branches
from .cover import weighted_cover
from .settings import Heuristic, Variant

if TYPE_CHECKING:
    from .search import CBS, Node

PAIR_NODES = 64  # two-agent CBS nodes per WDG edge before its open bound is used
GROUP_MAX = 16  # the largest conflict-graph component solved jointly for the ``groups`` heuristic
GROUP_NODES = 128  # constraint-tree nodes a group's CBS may expand before its open bound is used
UNSOLVABLE = 1 << 20  # a pair with no joint plan: any bound is admissible

JointPlans = tuple[list[Cell], ...]


def groups_bound(search: CBS, node: Node, pairs: list[tuple[int, int]], weights: dict[tuple[int, int], int]) -> int:
    """The ``groups`` heuristic: per group of conflicting agents, the larger
    of the WDG cover inside it and its joint extra cost; groups share no
    agent, so the sum is a lower bound. Every partition tried gives one;
    the best is kept. Plans that fit together become the incumbent."""
    groups, best = components(pairs), 0
    while True:
        total, joint = _partition_bound(search, node, groups, weights)
        best = max(best, total)
        if total >= UNSOLVABLE or joint is None or not search.top:
            return best
        clashes = _clashes(search, node, joint)
        if not clashes:
            cost = sum(rest_time(p) for p in joint)
            if search.incumbent is None or cost < search.incumbent[0]:
                search.incumbent = (cost, joint)  # returned once no open node has a lower f
            return best
        links = [(g[i], g[i + 1]) for g in groups for i in range(len(g) - 1)]
        groups = components(links + clashes)
        if max(map(len, groups)) > GROUP_MAX:
            return best


def _partition_bound(
    search: CBS, node: Node, groups: list[tuple[int, ...]], weights: dict[tuple[int, int], int]
) -> tuple[int, list[list[Cell]] | None]:
    """Sum over ``groups`` of the larger of the WDG cover inside the group and
    its joint extra cost, with every agent's plan (its group's joint plan)
    if every group was solved, else ``None``."""
    total = 0
    joint: list[list[Cell]] | None = list(node.paths)
    covers = search.caches.covers
    for group in groups:
        inside = set(group)
        cover = weighted_cover(
            {(a, b): w for (a, b), w in weights.items() if w > 0 and a in inside and b in inside}, covers
        )
        extra, plans = _group_extra(search, node, group)
        if extra >= UNSOLVABLE:
            return UNSOLVABLE, None
        total += max(cover, extra)
        if plans is None or joint is None:
            joint = None
        else:
            for agent, plan in zip(group, plans):
                joint[agent] = plan
    return total, joint


def _group_extra(search: CBS, node: Node, group: tuple[int, ...]) -> tuple[int, JointPlans | None]:
    """A group's joint extra cost and plans: a pair's, a small group's, or
    none known for a group too large to solve."""
    if len(group) == 2:
        return pair_delta(search, node, group[0], group[1], 0)
    if len(group) <= GROUP_MAX:
        return _group_delta(search, node, group)
    return 0, None


def _clashes(search: CBS, node: Node, joint: list[list[Cell]]) -> list[tuple[int, int]]:
    """The pairs of agents whose plans in ``joint`` conflict; only the plans
    that differ from the node's are checked against the rest."""
    replaced = {a for a, plan in enumerate(joint) if plan is not node.paths[a]}
    found = {_pair(*c.agents) for c in node.conflicts if not replaced.intersection(c.agents)}
    grid = search.instance.grid
    timeline = Timeline(joint, grid.width, grid.height)
    for a in replaced:
        found.update(_pair(*c.agents) for c in timeline.conflicts_of(a, joint[a]))
    return sorted(found)


def pair_delta(search: CBS, node: Node, a: int, b: int, at_least: int = 1) -> tuple[int, JointPlans | None]:
    """How much more the pair costs when planned jointly under the node's
    constraints than alone, and the joint plans if found: a two-agent CBS,
    cached per pair and constraint sets. Its best open bound is kept if it
    runs out of nodes (still a lower bound); at least ``at_least`` (1 when
    the pair has a cardinal conflict)."""
    key = (search.ids[a], search.ids[b], node.constraints[a], node.constraints[b])
    known = search.caches.deltas.get(key)
    if known is not None:
        return max(at_least, known[0]), known[1]
    pair = (a, b)
    alone = rest_time(node.paths[a]) + rest_time(node.paths[b])
    counter = itertools.count()
    start: tuple[int, int, tuple[Constraints, Constraints], JointPlans] = (
        alone,
        next(counter),
        (node.constraints[a], node.constraints[b]),
        (node.paths[a], node.paths[b]),
    )
    heap = [start]
    bound, plans = alone + 1, None
    ids, positive = (search.ids[a], search.ids[b]), 0 if search.disjoint else None
    for _ in range(PAIR_NODES):
        if not heap:
            bound = alone + UNSOLVABLE  # no joint plan: the node has no solution at all
            break
        cost, _, constraints, paths = heapq.heappop(heap)
        conflicts = detect(list(paths))
        if not conflicts:
            bound, plans = cost, paths
            break
        for local, constraint, kept in branches(conflicts[0], ids, positive):
            mine = constraints[local] + (constraint,)
            path = search.plan(pair[local], mine, None)
            if path is not None:
                theirs = constraints[1 - local] if kept is None else constraints[1 - local] + (kept[1],)
                both = (mine, theirs) if local == 0 else (theirs, mine)
                found = (path, paths[1]) if local == 0 else (paths[0], path)
                heapq.heappush(heap, (rest_time(found[0]) + rest_time(found[1]), next(counter), both, found))
    else:
        bound = heap[0][0] if heap else alone + UNSOLVABLE
    search.caches.deltas[key] = (bound - alone, plans)
    return max(at_least, bound - alone), plans


def _group_delta(search: CBS, node: Node, group: tuple[int, ...]) -> tuple[int, JointPlans | None]:
    """Like ``pair_delta`` for a larger group: a CBS over just those agents
    (WDG heuristic, at most ``GROUP_NODES`` nodes), cached per group and
    constraint sets; its least open f if it runs out of nodes."""
    key = tuple((search.ids[a], node.constraints[a]) for a in group)
    known = search.caches.groups.get(key)
    if known is not None:
        return known
    settings = replace(search.settings, variant=Variant.IMPROVED, heuristic=Heuristic.WDG, max_nodes=GROUP_NODES)
    stats: dict[str, Any] = {}
    group_search = search.for_group(group, settings, stats)
    plans, cost = group_search.search(tuple(node.constraints[a] for a in group), [node.paths[a] for a in group])
    search.stats["group_searches"] = search.stats.get("group_searches", 0) + 1
    search.stats["group_nodes"] = search.stats.get("group_nodes", 0) + stats["hl_expanded"]
    search.stats["ll_calls"] += stats["ll_calls"]
    alone = sum(rest_time(node.paths[a]) for a in group)
    found = (UNSOLVABLE if cost >= UNSOLVABLE else cost - alone, None if plans is None else tuple(plans))
    search.caches.groups[key] = found
    return found


def _pair(a: int, b: int) -> tuple[int, int]:
    return (a, b) if a < b else (b, a)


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
