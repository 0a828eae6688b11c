"""Independence detection (Standley 2010) with CBS for each group: agents
are planned in groups, and groups are merged only where their plans meet and
neither can be replanned around the other at the same cost. Each group's plan
is optimal for the group alone, so when no two groups' plans meet, their sum
is a lower bound that is met: the plans are optimal together.

Where the instance falls apart into groups that barely interact, each CBS is
small and the constraint tree never multiplies one group's choices by
another's (random-32-32-20, 50 agents, scenario 1: 32 s against 103 s for one
CBS over all 50, largest group 26). Where one large group forms early, the
smaller searches before it are time spent for nothing (scenario 3: 17.6 s
against 1.1 s).
"""

from __future__ import annotations

from typing import Any, Callable

from harness import Instance
from harness.model import Cell
from harness.search.conflicts import Conflict, detect, rest_time
from harness.search.timeline import Row, flat_row

from .search import CBS, Constraint, search_stats

REPLAN_NODES = 2000  # constraint-tree nodes a group may spend on finding a plan around another group

Group = tuple[int, ...]


class Independence:
    """``make(group, max_nodes, top)`` gives a CBS over ``group``'s agents,
    sharing one cache, its ids those of the whole instance."""

    def __init__(self, instance: Instance, make: Callable[[Group, int | None, bool], CBS], stats: dict[str, Any]) -> None:
        self.instance, self.make, self.stats = instance, make, stats
        self.plans: dict[int, list[Cell]] = {}
        self.group_of: dict[int, Group] = {}
        stats.update(search_stats(), id_merges=0, id_replans=0, id_largest_group=1)

    def solve(self) -> list[list[Cell]] | None:
        agents = range(self.instance.agents)
        for agent in agents:
            if not self._solve((agent,)):
                return None
        tried: set[frozenset[Group]] = set()
        while True:
            paths = [self.plans[a] for a in agents]
            meetings = [c for c in detect(paths) if self.group_of[c.agents[0]] != self.group_of[c.agents[1]]]
            if not meetings:
                return paths
            first, second = sorted((self.group_of[a] for a in meetings[0].agents), key=len)
            pair = frozenset((first, second))
            if pair not in tried:
                tried.add(pair)
                if self._replan_around(first, second) or self._replan_around(second, first):
                    self.stats["id_replans"] += 1
                    continue
            self.stats["id_merges"] += 1
            if not self._solve(self._merged(meetings, first + second)):
                return None

    def _merged(self, meetings: list[Conflict], merging: Group) -> Group:
        """``merging`` and, going through the current ``meetings`` in time order,
        every group whose plans meet one already taken in. Taking in one
        group at a time solved a group grown by one agent afresh each time
        (random-32-32-20, 50 agents, scenario 5: groups of 20, 21 and 22 agents
        one after the other, 30-40 s each, and a timeout; all at once: solved,
        largest group 28, in about 65 s)."""
        merged = set(merging)
        for conflict in meetings:
            a, b = conflict.agents
            if (a in merged) != (b in merged):
                merged.update(self.group_of[b if a in merged else a])
        return tuple(sorted(merged))

    def _solve(self, group: Group) -> bool:
        """Plan ``group`` alone, optimally, breaking ties by meeting the other
        groups' plans least; ``False`` if it has no plan at all."""
        search = self.make(group, None, True)
        search.external = self._rows_outside(group)
        try:
            found = search.solve()
        finally:  # a search cut off by the deadline still counts
            self._count(search.stats)
        if found is None:
            return False
        for agent, path in zip(group, found):
            self.plans[agent], self.group_of[agent] = path, group
        self.stats["id_largest_group"] = max(self.stats["id_largest_group"], len(group))
        return True

    def _replan_around(self, group: Group, other: Group) -> bool:
        """Another plan for ``group`` at the same cost that keeps clear of
        ``other``'s plans (within ``REPLAN_NODES``), taken if found."""
        cost = sum(rest_time(self.plans[a]) for a in group)
        search = self.make(group, REPLAN_NODES, False)
        search.external = self._rows_outside(group)
        search.cap = cost
        constraints = tuple(self._clear_of(agent, other) for agent in group)
        try:
            paths = [search._plan(local, constraint, None) for local, constraint in enumerate(constraints)]
            if any(path is None for path in paths):
                return False
            found, _ = search.search(constraints, paths)  # type: ignore[arg-type]
        finally:
            self._count(search.stats)
        if found is None or sum(rest_time(p) for p in found) != cost:
            return False
        for agent, path in zip(group, found):
            self.plans[agent] = path
        return True

    def _clear_of(self, agent: int, other: Group) -> tuple[Constraint, ...]:
        """Constraints keeping ``agent`` off every cell and swap of ``other``'s
        plans, and from resting at its goal before they have all passed it."""
        goal = self.instance.goals[agent]
        found: list[Constraint] = []
        passes: tuple[int, int] | None = None  # (last time another plan is on our goal, whose)
        for x in other:
            path = self.plans[x]
            rest = rest_time(path)
            for t in range(rest):
                found.append(("v", x, path[t], t, None))
                if path[t + 1] != path[t]:
                    found.append(("e", x, path[t + 1], t, path[t]))
            found.append(("from", x, path[rest], rest, None))
            for t, cell in enumerate(path):
                if cell == goal and (passes is None or t > passes[0]):
                    passes = (t, x)
        if passes is not None:
            found.append(("rest", passes[1], goal, passes[0], None))
        return tuple(found)

    def _rows_outside(self, group: Group) -> list[Row]:
        grid, inside = self.instance.grid, set(group)
        return [flat_row(path, grid.width, grid.height) for agent, path in self.plans.items() if agent not in inside]

    def _count(self, stats: dict[str, Any]) -> None:
        for key, value in stats.items():
            if key == "conflicts":
                for rank, n in value.items():
                    self.stats["conflicts"][rank] += n
            elif isinstance(value, int) and not key.startswith("id_") and key != "ll_expansions":
                self.stats[key] = self.stats.get(key, 0) + value
