"""IC-MAPF (``icmapf``): agents plan alone; a light coordinator detects conflicts
and sends minimal alerts, escalating through tiered repairs (yield, static,
dynamic, local joint) and deferral only as far as each conflict needs.

The method of "Towards Information-Optimized Multi-Agent Path Finding: A Hybrid
Framework with Reduced Inter-Agent Information Sharing" (Muppasani, Dey, Patel,
Srivastava, Narayanan, 2026). See ``README.md`` in this folder for the
parameters and where the defaults come from.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

from harness import Instance, Parameter, Planner, SolveContext, Solver, SolverOutput, Statistic, hookimpl, plugins
from harness.errors import HarnessError, ParameterError
from harness.instances import obvious_infeasibility
from harness.interfaces import parse_texts
from harness.metering import split_meter
from harness.model import Cell
from harness.search import DeadlineExceeded

from .agent import Planning
from .coordinator import Coordinator
from .planner import SpaceTimeAStar
from .settings import Policy, Reentry, Settings
from .tiers import DEFAULT_TIERS, TIER_ORDER, TIERS, Tier

__version__ = "0.7.0"
__all__ = ["ICMAPF", "TIER_ORDER", "TIERS", "Settings", "SpaceTimeAStar", "Tier"]


class ICMAPF(Solver):
    name = "icmapf"
    version = __version__
    parameters = {
        "policy": Parameter(
            Policy.FEWEST_FUTURE_COLLISIONS.value,
            "S3 agent selection: fewest future collisions, farthest from goal, or random",
            choices=tuple(p.value for p in Policy),
        ),
        "rewind": Parameter(2, "r: timesteps before the conflict the repair window starts", minimum=0),
        "window": Parameter(2, "timesteps after the conflict the window ends (the sub-goal t_{j+r})", minimum=0),
        "lookahead": Parameter(1, "timesteps past a repair that re-simulation checks, and sub-paths reach", minimum=0),
        "parking_radius": Parameter(
            2, "S4.0: moves to the farthest parking cell considered (paper: 1 to 3)", minimum=0
        ),
        "max_wait": Parameter(
            12,
            "wait tier and S4.0: longest wait (in place, or at a parking cell); the most any repair may"
            " lengthen the longest plan by",
            minimum=0,
        ),
        "wait_share": Parameter(
            0.16,
            "max_wait grows to this share of the longest plan made alone (S1) where that is more",
            minimum=0.0,
            maximum=1.0,
        ),
        "static_rounds": Parameter(
            10, "S4.1: rounds of adding the cells a candidate still collides on (rehearsed)", minimum=1
        ),
        "late_margin": Parameter(8, "S4.1: a late arrival waits within this many cells of its own way in", minimum=0),
        "dynamic_rounds": Parameter(
            3, "S4.2: rounds of sharing sub-paths of the agents a candidate still hits", minimum=1
        ),
        "dynamic_budget": Parameter(
            12, "S4.2: most sub-path states one repair may share; above it, skipped", minimum=0
        ),
        "joint_agents": Parameter(3, "S4.3: most agents planned jointly", minimum=2),
        "joint_window": Parameter(4, "S4.3: half-width of the joint window, in timesteps", minimum=1),
        "joint_margin": Parameter(
            2, "S4.3: cells around the members' window positions the joint planner may use", minimum=0
        ),
        "joint_budget": Parameter(
            12, "S4.3: most other-agent states a joint window may be given; above it, skipped", minimum=0
        ),
        "joint_expansions": Parameter(20000, "S4.3: joint A* expansion budget", minimum=1),
        "repairs_per_agent": Parameter(60, "repairs one agent may make per phase before it is deferred", minimum=1),
        "phases": Parameter(3, "phases: deferred agents are reintroduced in the next one, limits relaxed", minimum=1),
        "tiers": Parameter(",".join(DEFAULT_TIERS), f"tiers in the order tried, a subset of {','.join(TIER_ORDER)}"),
        "try_other": Parameter(True, "if every tier fails for the selected agent, try them for the other one"),
        "reenter": Parameter(
            Reentry.GUIDED.value,
            "deferred agents re-enter one at a time on routes planned around every other plan ('guided'),"
            " at time 0 ('start'), once the others are done ('after'), as soon as clear of them"
            " ('when-clear'), or at time 0 but when clear in the last phase ('start-last-after');"
            " guided, when-clear and start-last-after add final phases",
            choices=tuple(r.value for r in Reentry),
        ),
        "together_share": Parameter(
            0.5,
            "once more than this share of the agents is deferred, stop repairing and step every agent at once"
            " (PIBT; settled agents keep to their plans where they can); 1 never",
            minimum=0.0,
            maximum=1.0,
        ),
        "planner": Parameter(
            "st-astar:highway=10,long_highway=30,congestion=1",
            "single-agent planner used by S1 and S4: NAME or NAME:KEY=VALUE,KEY=VALUE with its parameters"
            " (see `harness plugins NAME`)",
        ),
        "transport": Parameter(
            "in-process",
            "where agents plan: in this process, or each as its own ROS 2 node reached over topics (ros extra)",
            choices=("in-process", "ros"),
        ),
        "agent_nodes": Parameter(
            "spawn",
            "transport=ros: start one agent node process per agent here, or use nodes already running on the robots",
            choices=("spawn", "running"),
        ),
    }
    statistics = (
        Statistic(
            "resolved_by_tier",
            "conflicts resolved per instance, by repair tier",
            label="resolved",
            breakdown=True,
            order=TIER_ORDER,
            figure="strategy-usage",
        ),
        Statistic(
            "attempts_by_tier",
            "repair attempts per instance (one tier tried for one agent), by repair tier",
            label="attempts",
            breakdown=True,
            order=TIER_ORDER,
        ),
        Statistic(
            "deferred",
            "agents deferred (parked at their start until the next phase)",
            figure="strategy-usage",
            axis="deferred agents",
        ),
        Statistic("moved_together", "agents handed a path by the joint step (together_share), 0 if it did not run"),
        Statistic("phases", "phases run (each reintroduces the agents deferred in the one before)"),
        Statistic("repairs", "repairs committed"),
        Statistic("iterations", "conflicts taken up (one repair or one deferral each)"),
        Statistic("initial_conflicts", "conflicts among the plans the agents made alone (S1)"),
        Statistic(
            "planner",
            "transport=in-process: the single-agent planner's own counts, one key per statistic it declares"
            " (harness plugins PLANNER)",
            breakdown=True,
        ),
        Statistic("alerts_heard", "transport=ros: alert messages the agent nodes received (the ledger's disclosures)"),
        Statistic("iu_heard", "transport=ros: IU in the alert messages the agent nodes received"),
    )

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self.settings = Settings.from_params(self.params)
        self.planner = planner_factory(self.params["planner"])
        if self.params["transport"] == "ros":
            _check_rclpy()

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        proof = obvious_infeasibility(instance)
        if proof:
            return SolverOutput("infeasible", message=proof)
        try:
            if self.params["transport"] == "ros":
                paths, deferred = self._over_ros(instance, context)
            else:
                paths, deferred = self._coordinate(instance, context)
        except DeadlineExceeded:
            return SolverOutput("timeout", message="deadline passed while resolving conflicts")
        if paths is None:
            phases = context.stats["phases"]
            return SolverOutput("unsolved", message=f"{deferred} agents still deferred after {phases} phases")
        return SolverOutput.solved(paths)

    def _coordinate(
        self, instance: Instance, context: SolveContext, agents: Sequence[Planning] | None = None
    ) -> tuple[list[list[Cell]] | None, int]:
        """The coordinator's run: the plans (None: unsolved) and how many agents stayed deferred."""
        planner = self.planner()
        coordinator = Coordinator(
            instance,
            planner,
            context.ledger,
            self.settings,
            context.seed,
            context.deadline,
            context.stats,
            agents,
        )
        try:
            return coordinator.solve(), len(coordinator.deferred)
        finally:
            if agents is None:  # over ROS each agent node plans with a planner of its own
                context.stats["planner"] = planner.counts()

    def _over_ros(self, instance: Instance, context: SolveContext) -> tuple[list[list[Cell]] | None, int]:
        """The same run with each agent its own ROS 2 node (``ros_agents``); what the nodes heard becomes stats."""
        from .ros_agents import AgentNodes

        nodes = AgentNodes(instance, self.params["planner"], context.deadline, self.params["agent_nodes"] == "spawn")
        try:
            outcome = self._coordinate(instance, context, nodes.agents)
            heard = nodes.stop()
        finally:
            nodes.close()
        context.stats["alerts_heard"] = sum(h.alerts for h in heard)
        context.stats["iu_heard"] = sum(h.information_units for h in heard)
        return outcome


def _check_rclpy() -> None:
    """``transport=ros`` is refused before any run where rclpy is missing (not stored as the solver's error)."""
    import importlib.util

    if importlib.util.find_spec("rclpy") is None:
        raise HarnessError("--param transport=ros needs rclpy, which is not installed: pip install 'mapf-harness[ros]'")


def planner_factory(text: str) -> Callable[[], Planner]:
    """The planner the ``planner`` parameter names, ``NAME`` or
    ``NAME:KEY=VALUE,KEY=VALUE`` with the planner's parameters (read as their
    types, like ``--meter``'s); one is built here so that a bad name or value
    is refused before any run, and each run builds its own."""
    try:
        name, texts = split_meter(text)
    except ValueError as error:
        raise HarnessError(f"--param planner={text}: {error}") from None
    try:
        planner_class = plugins.PLANNERS.get(name)
        factory = partial(planner_class, **parse_texts(planner_class.parameters, texts))
        factory()
    except ParameterError as error:
        raise HarnessError(f"--param planner={name}:{error.name}={error.value}: expected {error.expected}") from None
    except HarnessError as error:
        raise HarnessError(f"--param planner={text}: {error}") from None
    return factory


@hookimpl
def register_solvers(register: Callable[[type[Solver]], None]) -> None:
    register(ICMAPF)


@hookimpl
def register_planners(register: Callable[[type[Planner]], None]) -> None:
    register(SpaceTimeAStar)
