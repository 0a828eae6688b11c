"""Conflict-Based Search (``cbs``): the optimal, fully centralized reference.

``variant=improved`` (default) adds MDD-based conflict prioritisation (learnt
per instance, ``choice.py``), bypassing, a conflict-avoidance table, the WDG
(or CG, or groups) heuristic, disjoint splitting, corridor and rectangle
reasoning, and independence detection (one CBS per group of agents whose
plans meet); ``variant=basic`` is plain CBS as Sharon et al. (2015) describe
it. Both handle target conflicts so that the result stays optimal under
stay-at-target.
"""

from __future__ import annotations

import gc
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from harness import Instance, Parameter, SolveContext, Solver, SolverOutput, Statistic, hookimpl
from harness.instances import obvious_infeasibility
from harness.search import DeadlineExceeded

from .choice import ConflictClass
from .independence import Independence
from .search import CBS, NodeLimit, Shared
from .settings import Choice, Heuristic, Settings, Variant

__version__ = "0.8.1"


class ConflictBasedSearch(Solver):
    name = "cbs"
    version = __version__
    central = True
    parameters = {
        "variant": Parameter(
            Variant.IMPROVED.value,
            "'improved' (prioritised conflicts, bypass, heuristic) or 'basic'",
            choices=tuple(v.value for v in Variant),
        ),
        "heuristic": Parameter(
            Heuristic.WDG.value,
            "high-level heuristic of the improved variant: 'wdg' (weighted pairwise dependencies), 'groups' (WDG "
            "raised to each small conflict group's joint extra cost: fewer nodes, more time per node), 'cg' "
            "(cardinal conflict graph) or 'none'",
            choices=tuple(h.value for h in Heuristic),
        ),
        "corridor": Parameter(
            True, "corridor reasoning (improved variant): one split for a head-on meeting in a corridor"
        ),
        "rectangle": Parameter(
            True, "rectangle reasoning (improved variant): one split for two agents crossing on time"
        ),
        "disjoint": Parameter(
            True,
            "disjoint splitting (improved variant): a vertex or edge conflict's second child pins one agent to the "
            "move instead of only keeping the other off it",
        ),
        "choice": Parameter(
            Choice.ADAPTIVE.value,
            "which conflict a node splits on (improved variant): 'adaptive' (the kind whose splits lately raised "
            "their children's f most: cardinal, or semi-cardinal between agents that cost nothing more together, "
            "...) or 'cardinal' (cardinal first, then semi-cardinal)",
            choices=tuple(c.value for c in Choice),
        ),
        "independence": Parameter(
            True,
            "independence detection (improved variant; Standley 2010): plan agents in groups, merged only where "
            "their plans meet and cannot be replanned around each other at the same cost, one CBS per group",
        ),
        "max_nodes": Parameter(
            300_000,
            "constraint-tree nodes generated before giving up (bounds memory; per group with independence)",
            minimum=1,
        ),
    }
    statistics = (
        Statistic("hl_expanded", "constraint-tree nodes expanded (split on)", label="expanded"),
        Statistic("hl_generated", "constraint-tree nodes generated (children pushed)", label="generated"),
        Statistic("ll_calls", "low-level (space-time A*) searches run", label="ll calls"),
        Statistic("ll_expansions", "low-level search states expanded, over every search", label="ll expansions"),
        Statistic("bypasses", "children of equal cost with fewer conflicts taken instead of branching"),
        Statistic(
            "conflicts",
            "conflicts split on, by class (cardinal, semi-cardinal, non-cardinal; improved variant)",
            breakdown=True,
            order=tuple(rank.label for rank in reversed(ConflictClass)),
        ),
        Statistic("corridor_splits", "conflicts split once by corridor reasoning"),
        Statistic("rectangle_splits", "conflicts split once by rectangle reasoning"),
        Statistic("group_searches", "CBS runs over a conflict group for the groups heuristic"),
        Statistic("group_nodes", "constraint-tree nodes those group searches expanded"),
        Statistic("id_merges", "independence detection: groups merged because their plans met"),
        Statistic("id_replans", "independence detection: meetings settled by replanning one group around the other"),
        Statistic("id_largest_group", "independence detection: agents in the largest group solved"),
    )

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self.settings = Settings.from_params(self.params)

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        proof = obvious_infeasibility(instance)
        if proof:
            return SolverOutput("infeasible", message=proof)
        with cyclic_gc_paused():  # resumed once the search's objects are freed
            return self._search(instance, context)

    def _search(self, instance: Instance, context: SolveContext) -> SolverOutput:
        shared = Shared(context.ledger, context.deadline)
        search: CBS | Independence
        if self.settings.improved and self.settings.independence:
            search = Independence(instance, self.settings, shared, context.stats)
        else:
            search = CBS(instance, self.settings, shared, context.stats)
        try:
            paths = search.solve()
        except DeadlineExceeded:
            return SolverOutput("timeout", message=f"deadline passed after {context.stats['hl_expanded']} nodes")
        except NodeLimit:
            return SolverOutput("timeout", message=f"constraint tree reached {self.settings.max_nodes} nodes")
        finally:
            context.stats["ll_expansions"] = shared.caches.counters["expansions"]
        if paths is None:
            return SolverOutput("infeasible", message="the constraint tree was exhausted")
        return SolverOutput.solved(paths)


@contextmanager
def cyclic_gc_paused() -> Iterator[None]:
    """Python's cyclic garbage collector off for the search: the constraint tree
    is millions of small objects without cycles, which its full passes rescan
    and free next to nothing of; reference counting frees all the rest."""
    collecting = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if collecting:
            gc.enable()


@hookimpl
def register_solvers(register: Callable[[type[Solver]], None]) -> None:
    register(ConflictBasedSearch)
