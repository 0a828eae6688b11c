"""IC-MAPF (``icmapf``): agents plan alone; a light coordinator detects conflicts
and sends minimal alerts, escalating through tiered repairs (yield, static,
dynamic, local joint) and deferral only as far as each conflict needs.

See ``README.md`` in this folder for the parameters and where the defaults come from.
"""

from __future__ import annotations

from typing import Callable

from harness import Instance, Parameter, Planner, SolveContext, Solver, SolverOutput, hookimpl, plugins
from harness.errors import HarnessError
from harness.instances import obvious_infeasibility
from harness.search import DeadlineExceeded

from .coordinator import TIERS, Coordinator, Settings
from .planner import SpaceTimeAStar

__version__ = "0.1.0"


class ICMAPF(Solver):
    name = "icmapf"
    version = __version__
    parameters = {
        "policy": Parameter("ffc", "S3 agent selection: fewest future collisions, farthest from goal, or random",
                            choices=("ffc", "farthest", "random")),
        "rewind": Parameter(2, "r: timesteps before the conflict the repair window starts"),
        "window": Parameter(2, "timesteps after the conflict the window ends (the sub-goal t_{j+r})"),
        "lookahead": Parameter(1, "timesteps past a repair that re-simulation checks, and sub-paths reach"),
        "parking_radius": Parameter(2, "S4.0: moves to the farthest parking cell considered (paper: 1 to 3)"),
        "max_wait": Parameter(8, "S4.0: longest wait at a parking cell"),
        "static_rounds": Parameter(3, "S4.1: rounds of adding the cells a candidate still collides on"),
        "dynamic_rounds": Parameter(3, "S4.2: rounds of sharing sub-paths of the agents a candidate still hits"),
        "joint_agents": Parameter(3, "S4.3: most agents planned jointly"),
        "joint_window": Parameter(4, "S4.3: half-width of the joint window, in timesteps"),
        "joint_margin": Parameter(2, "S4.3: cells around the members' window positions the joint planner may use"),
        "joint_budget": Parameter(100, "S4.3: most other-agent states a joint window may be given; above it, skipped"),
        "joint_expansions": Parameter(20000, "S4.3: joint A* expansion budget"),
        "repairs_per_agent": Parameter(60, "repairs one agent may make per phase before it is deferred"),
        "phases": Parameter(3, "phases: deferred agents are reintroduced in the next one, limits relaxed"),
        "tiers": Parameter("yield,static,dynamic,joint", "tiers in the order tried (a subset may be given)"),
        "try_other": Parameter(True, "if every tier fails for the selected agent, try them for the other one"),
        "reenter": Parameter("start", "deferred agents re-enter at time 0 ('start') or once the others are done ('after')",
                             choices=("start", "after")),
        "planner": Parameter("st-astar", "single-agent planner used by S1 and S4 (see `harness plugins`)"),
    }

    def settings(self) -> Settings:
        p = self.params
        tiers = tuple(t.strip() for t in p["tiers"].split(",") if t.strip())
        unknown = [t for t in tiers if t not in TIERS]
        if unknown or not tiers:
            raise HarnessError(f"--param tiers={p['tiers']}: tiers are {', '.join(TIERS)}")
        return Settings(p["policy"], p["rewind"], p["window"], p["parking_radius"], p["max_wait"],
                        p["static_rounds"], p["dynamic_rounds"], p["joint_agents"], p["joint_window"], p["joint_expansions"],
                        p["repairs_per_agent"], p["phases"], tiers, p["try_other"], p["reenter"], p["lookahead"],
                        p["joint_margin"], p["joint_budget"])  # fmt: skip

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        proof = obvious_infeasibility(instance)
        if proof:
            return SolverOutput("infeasible", message=proof)
        planner: Planner = plugins.PLANNERS.get(self.params["planner"])()
        coordinator = Coordinator(instance, planner, context.ledger, self.settings(), context.seed,
                                  context.deadline, context.stats)  # fmt: skip
        try:
            paths = coordinator.solve()
        except DeadlineExceeded:
            return SolverOutput("timeout", message="deadline passed while resolving conflicts")
        if paths is None:
            return SolverOutput("unsolved", message=f"{len(coordinator.deferred)} agents still deferred after "
                                                    f"{context.stats['phases']} phases")  # fmt: skip
        return SolverOutput.solved(paths)


@hookimpl
def register_solvers(register: Callable[[type[Solver]], None]) -> None:
    register(ICMAPF)


@hookimpl
def register_planners(register: Callable[[type[Planner]], None]) -> None:
    register(SpaceTimeAStar)
