"""The coordinator's settings, built by field name from the solver's parameters."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from enum import Enum
from typing import Any

from .tiers import Tier, parse_tiers


class Policy(Enum):
    """S3: which of the conflicting agents replans."""

    FEWEST_FUTURE_COLLISIONS = "ffc"
    FARTHEST_FROM_GOAL = "farthest"
    RANDOM = "random"


class Reentry(Enum):
    """When deferred agents re-enter in the next phase."""

    AT_START = "start"  # from time 0, planned against the settled plans
    AFTER_OTHERS = "after"  # once every other agent has come to rest
    LAST_AFTER = "start-last-after"  # from time 0; in the last phase when clear; then final phases
    WHEN_CLEAR = "when-clear"  # as soon as the plan alone meets no settled agent on the move; then final phases
    GUIDED = "guided"  # one at a time on a route planned around every other plan; then final phases

    @property
    def has_final_phases(self) -> bool:
        """Whether agents the last phase could not settle get final phases (``FINAL_PHASES``)."""
        return self in (Reentry.LAST_AFTER, Reentry.WHEN_CLEAR, Reentry.GUIDED)


@dataclass(frozen=True)
class Settings:
    policy: Policy
    rewind: int
    window: int
    lookahead: int
    parking_radius: int
    max_wait: int
    wait_share: float
    static_rounds: int
    late_margin: int
    dynamic_rounds: int
    dynamic_budget: int
    joint_agents: int
    joint_window: int
    joint_margin: int
    joint_budget: int
    joint_expansions: int
    repairs_per_agent: int
    phases: int
    tiers: tuple[Tier, ...]
    try_other: bool
    reenter: Reentry
    together_share: float

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> Settings:
        """From the solver's resolved parameters (``Solver.params``), each field
        from the parameter of its name; the typed ones parsed."""
        typed: dict[str, Any] = {
            "policy": Policy(params["policy"]),
            "reenter": Reentry(params["reenter"]),
            "tiers": parse_tiers(params["tiers"]),
        }
        plain = {f.name: params[f.name] for f in fields(cls) if f.name not in typed}
        return cls(**plain, **typed)

    def for_plans_alone(self, longest: int) -> Settings:
        """These settings for a run whose longest plan made alone (S1) takes
        ``longest`` timesteps: ``max_wait`` at least ``wait_share`` of it, so
        that waits and the makespan a repair may add grow with the routes
        (on the warehouse, plans 15 times longer than 12 steps)."""
        return replace(self, max_wait=max(self.max_wait, round(self.wait_share * longest)))
