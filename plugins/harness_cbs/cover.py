"""Vertex covers of conflict graphs: the admissible high-level heuristics.

CG: the agents joined by cardinal conflicts need, between each joined pair, at
least one more step, so a minimum vertex cover bounds the extra cost. WDG
(Li et al. 2019) weights each edge with the pair's exact extra cost ``w`` and
asks for the least total ``x`` with ``x_u + x_v >= w`` on every edge.
"""

from __future__ import annotations

from collections import defaultdict

BUDGET = 300  # branch-and-bound steps per component before settling for a matching bound
MEMO_SIZE = 100_000  # components remembered before the memo starts afresh


def vertex_cover(edges: list[tuple[int, int]], memo: dict[frozenset[tuple[int, int, int]], int] | None = None) -> int:
    """Size of a minimum vertex cover (unit weights)."""
    return weighted_cover({edge: 1 for edge in edges}, memo)


def weighted_cover(
    weights: dict[tuple[int, int], int], memo: dict[frozenset[tuple[int, int, int]], int] | None = None
) -> int:
    """Least ``sum x`` with ``x_u + x_v >= w`` on every edge, summed over the
    graph's components; a component too big to search exactly gets a greedy
    matching's weight instead: its edges share no end, so it is still a lower bound.
    ``memo`` keeps each component's value by its weighted edges: a node's
    children share every component but the replanned agent's."""
    neighbours: dict[int, dict[int, int]] = defaultdict(dict)
    for (u, v), w in weights.items():
        neighbours[u][v] = max(w, neighbours[u].get(v, 0))
        neighbours[v][u] = neighbours[u][v]
    total, seen = 0, set()
    for root in neighbours:
        if root in seen:
            continue
        component, stack = [], [root]
        seen.add(root)
        while stack:
            u = stack.pop()
            component.append(u)
            for v in neighbours[u]:
                if v not in seen:
                    seen.add(v)
                    stack.append(v)
        if memo is None or len(component) == 2:
            total += _component_cover(component, neighbours)
            continue
        key = frozenset((u, v, w) for u in component for v, w in neighbours[u].items() if u < v)
        known = memo.get(key)
        if known is None:
            if len(memo) >= MEMO_SIZE:
                memo.clear()
            known = memo[key] = _component_cover(component, neighbours)
        total += known
    return total


def _component_cover(vertices: list[int], neighbours: dict[int, dict[int, int]]) -> int:
    """Branch and bound over each vertex's value, highest degree first, pruned
    by ``spent + sum of forced minimums + a matching of what is left``."""
    if len(vertices) == 2:
        return neighbours[vertices[0]][vertices[1]]
    order = sorted(vertices, key=lambda u: -len(neighbours[u]))
    best = [_greedy_cover(order, neighbours)]
    steps = [0]
    value: dict[int, int] = {}

    def search(i: int, spent: int) -> None:
        steps[0] += 1
        if steps[0] > BUDGET:
            return
        if i == len(order):
            best[0] = min(best[0], spent)
            return
        needs = {u: max([0] + [w - value[v] for v, w in neighbours[u].items() if v in value]) for u in order[i:]}
        if spent + sum(needs.values()) + _residual_matching(order[i:], neighbours, needs) >= best[0]:
            return
        u = order[i]
        top = max((w for v, w in neighbours[u].items() if v not in value), default=0)
        for x in range(needs[u], max(needs[u], top) + 1):
            if steps[0] > BUDGET:
                break
            value[u] = x
            search(i + 1, spent + x)
        del value[u]

    search(0, 0)
    if steps[0] <= BUDGET:
        return best[0]
    return needs_free_bound(vertices, neighbours)


def _greedy_cover(order: list[int], neighbours: dict[int, dict[int, int]]) -> int:
    """A feasible cover (an upper bound to start from): each vertex takes what
    its edges to earlier vertices still need."""
    value: dict[int, int] = {}
    for u in order:
        value[u] = max([0] + [w - value[v] for v, w in neighbours[u].items() if v in value])
    return sum(value.values())


def _residual_matching(free: list[int], neighbours: dict[int, dict[int, int]], needs: dict[int, int]) -> int:
    """Greedy matching on the unassigned vertices, each edge weighted by what
    the forced minimums of its ends leave uncovered."""
    used: set[int] = set()
    total = 0
    for u in free:
        if u in used:
            continue
        options = [
            (w - needs[u] - needs[v], v)
            for v, w in neighbours[u].items()
            if v in needs and v not in used and v != u and w > needs[u] + needs[v]
        ]
        if options:
            gain, v = max(options)
            used.update((u, v))
            total += gain
    return total


def needs_free_bound(vertices: list[int], neighbours: dict[int, dict[int, int]]) -> int:
    return _residual_matching(vertices, neighbours, dict.fromkeys(vertices, 0))
