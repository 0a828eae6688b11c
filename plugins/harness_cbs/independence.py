"""Independence detection (Standley 2010) with CBS for each group: agents
are planned in groups, and groups are merged only where their plans meet and
neither can be replanned around the other at the same cost. Each group's plan
is optimal for the group alone, so when no two groups' plans meet, their sum
is a lower bound that is met: the plans are optimal together.

Where the instance falls apart into groups that barely interact, each CBS is
small and the constraint tree never multiplies one group's choices by
another's. Where one large group forms early, the smaller searches before it
are time spent for nothing.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from harness import Instance
from harness.model import Cell
from harness.search.conflicts import Conflict, detect, rest_time
from harness.search.timeline import Row, flat_row

from .constraints import Constraint, ConstraintKind, Constraints
from .search import CBS, Shared, search_stats, sub_instance
from .settings import Settings

REPLAN_NODES = 2000  # constraint-tree nodes a group may spend on finding a plan around another group

Group = tuple[int, ...]


class Independence:
    """Independence detection over ``instance``: one CBS per group, each with
    ``settings`` and sharing ``shared`` (one ledger, deadline and cache), its
    ids those of the whole instance; their statistics add up in ``stats``."""

    def __init__(self, instance: Instance, settings: Settings, shared: Shared, stats: dict[str, Any]) -> None:
        self.instance, self.settings, self.shared, self.stats = instance, settings, shared, stats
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

    def _search(self, group: Group, max_nodes: int | None = None, top: bool = True) -> CBS:
        """A fresh CBS over ``group``, with its own bound on nodes if ``max_nodes``."""
        settings = self.settings if max_nodes is None else replace(self.settings, max_nodes=max_nodes)
        search = CBS(sub_instance(self.instance, group), settings, self.shared, {}, ids=group, top=top)
        search.external = self._rows_outside(group)
        return search

    def _merged(self, meetings: list[Conflict], merging: Group) -> Group:
        """``merging`` and, going through the current ``meetings`` in time order,
        every group whose plans meet one already taken in (all at once: taking
        in one group at a time solves a group grown by one agent afresh each
        time)."""
        merged = set(merging)
        for conflict in meetings:
            a, b = conflict.agents
            if (a in merged) != (b in merged):
                merged.update(self.group_of[b if a in merged else a])
        return tuple(sorted(merged))

    def _solve(self, group: Group) -> bool:
        """Plan ``group`` alone, optimally, breaking ties by meeting the other
        groups' plans least; ``False`` if it has no plan at all."""
        search = self._search(group)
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
        search = self._search(group, REPLAN_NODES, top=False)
        search.cap = cost
        clear = self._clear_of(other)  # the same for every agent of the group
        constraints = tuple(clear + self._rest_after_passing(agent, other) for agent in group)
        try:
            # Every agent is planned (and told its constraints) before any failure counts.
            paths = [search.plan(local, constraint, None) for local, constraint in enumerate(constraints)]
            planned = [path for path in paths if path is not None]
            if len(planned) < len(paths):
                return False
            found, _ = search.search(constraints, planned)
        finally:
            self._count(search.stats)
        if found is None or sum(rest_time(p) for p in found) != cost:
            return False
        for agent, path in zip(group, found):
            self.plans[agent] = path
        return True

    def _clear_of(self, other: Group) -> Constraints:
        """Constraints keeping an agent off every cell and swap of ``other``'s plans."""
        found: list[Constraint] = []
        for x in other:
            path = self.plans[x]
            rest = rest_time(path)
            for t in range(rest):
                found.append(Constraint(ConstraintKind.VERTEX, x, path[t], t))
                if path[t + 1] != path[t]:
                    found.append(Constraint(ConstraintKind.EDGE, x, path[t + 1], t, path[t]))
            found.append(Constraint(ConstraintKind.VERTEX_FROM, x, path[rest], rest))
        return tuple(found)

    def _rest_after_passing(self, agent: int, other: Group) -> Constraints:
        """A constraint keeping ``agent`` from resting at its goal before
        ``other``'s plans have all passed it, if one passes it."""
        goal = self.instance.goals[agent]
        passes: tuple[int, int] | None = None  # (last time another plan is on our goal, whose)
        for x in other:
            for t, cell in enumerate(self.plans[x]):
                if cell == goal and (passes is None or t > passes[0]):
                    passes = (t, x)
        if passes is None:
            return ()
        return (Constraint(ConstraintKind.REST_AFTER, passes[1], goal, passes[0]),)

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
