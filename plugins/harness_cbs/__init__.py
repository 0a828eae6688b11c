"""Conflict-Based Search (``cbs``): the optimal, fully centralized reference.

``variant=improved`` (default) adds MDD-based conflict prioritisation (learnt
per instance, ``choice.py``),
bypassing, a conflict-avoidance table, the WDG (or CG, or groups) heuristic,
disjoint splitting, corridor and rectangle reasoning, and independence
detection (one CBS per group of agents whose plans meet); ``variant=basic`` is
plain CBS as the paper describes it. Both handle target conflicts so that the result stays optimal
under stay-at-target.
"""

from __future__ import annotations

import gc
from typing import Callable

from harness import Instance, Parameter, SolveContext, Solver, SolverOutput, hookimpl
from harness.instances import obvious_infeasibility
from harness.search import DeadlineExceeded

from .independence import Independence
from .search import CBS, Caches, NodeLimit

__version__ = "0.8.1"


class ConflictBasedSearch(Solver):
    name = "cbs"
    version = __version__
    central = True
    parameters = {
        "variant": Parameter("improved", "'improved' (prioritised conflicts, bypass, heuristic) or 'basic'",
                             choices=("improved", "basic")),
        "heuristic": Parameter("wdg", "high-level heuristic of the improved variant: 'wdg' (weighted pairwise "
                               "dependencies), 'groups' (WDG raised to each small conflict group's joint extra cost: "
                               "fewer nodes, more time per node), 'cg' (cardinal conflict graph) or 'none'",
                               choices=("wdg", "groups", "cg", "none")),
        "corridor": Parameter(True, "corridor reasoning (improved variant): one split for a head-on meeting in a corridor"),
        "rectangle": Parameter(True, "rectangle reasoning (improved variant): one split for two agents crossing on time"),
        "disjoint": Parameter(True, "disjoint splitting (improved variant): a vertex or edge conflict's second child "
                              "pins one agent to the move instead of only keeping the other off it"),
        "choice": Parameter("adaptive", "which conflict a node splits on (improved variant): 'adaptive' (the kind whose "
                            "splits lately raised their children's f most: cardinal, or semi-cardinal between agents "
                            "that cost nothing more together, ...) or 'cardinal' (cardinal first, then semi-cardinal)",
                            choices=("adaptive", "cardinal")),
        "independence": Parameter(True, "independence detection (improved variant; Standley 2010): plan agents in groups, "
                                  "merged only where their plans meet and cannot be replanned around each other at the "
                                  "same cost, one CBS per group"),
        "max_nodes": Parameter(300_000, "constraint-tree nodes generated before giving up (bounds memory; per group "
                               "with independence)"),
    }

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        proof = obvious_infeasibility(instance)
        if proof:
            return SolverOutput("infeasible", message=proof)
        improved, caches = self.params["variant"] == "improved", Caches()

        def make(group: tuple[int, ...] | None, max_nodes: int | None, top: bool) -> CBS:
            sub = instance if group is None else Instance(
                instance.grid, tuple(instance.starts[a] for a in group), tuple(instance.goals[a] for a in group))
            return CBS(sub, context.ledger, context.deadline, {} if group is not None else context.stats, improved,
                       max_nodes or self.params["max_nodes"], self.params["heuristic"], self.params["corridor"],
                       self.params["rectangle"], group, caches, self.params["disjoint"], top,
                       self.params["choice"] == "adaptive")  # fmt: skip

        search: CBS | Independence = make(None, None, True)
        if improved and self.params["independence"]:
            search = Independence(instance, make, context.stats)
        # The constraint tree is millions of small objects without cycles; the
        # cyclic collector's full passes rescan them all and free next to
        # nothing (50 agents, 60 s: 17 passes freed 816 objects), for 8-16 % of
        # the time. Reference counting frees all the rest.
        collecting = gc.isenabled()
        gc.disable()
        try:
            paths = search.solve()
        except DeadlineExceeded:
            return SolverOutput("timeout", message=f"deadline passed after {context.stats['hl_expanded']} nodes")
        except NodeLimit:
            return SolverOutput("timeout", message=f"constraint tree reached {self.params['max_nodes']} nodes")
        finally:
            if collecting:
                gc.enable()
            context.stats["ll_expansions"] = caches.counters["expansions"]
        if paths is None:
            return SolverOutput("infeasible", message="the constraint tree was exhausted")
        return SolverOutput.solved(paths)


@hookimpl
def register_solvers(register: Callable[[type[Solver]], None]) -> None:
    register(ConflictBasedSearch)
