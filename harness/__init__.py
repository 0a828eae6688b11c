"""mapf-harness: compare MAPF methods on the MovingAI benchmark, including how
much information about other agents each one uses (Information Units)."""

from __future__ import annotations

from typing import Any

from .hookspecs import hookimpl
from .interfaces import (
    Better,
    Dataset,
    ExecutionReport,
    Executor,
    Meter,
    Parameter,
    Planner,
    PlanRequest,
    Policy,
    Progress,
    RobotProgress,
    RolloutState,
    SolveContext,
    Solver,
    SolverOutput,
    Statistic,
)
from .ledger import Disclosure, InformationLedger
from .model import Cell, GridMap, Instance, Provenance

__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    # read_results pulls in pandas: loaded on first use, so that solvers' child
    # processes and ``harness --help`` do not pay for it.
    if name == "read_results":
        from .results.frame import read_results

        return read_results
    raise AttributeError(f"module 'harness' has no attribute {name!r}")


__all__ = [
    "Better",
    "Cell",
    "Dataset",
    "Disclosure",
    "ExecutionReport",
    "Progress",
    "RobotProgress",
    "Executor",
    "GridMap",
    "InformationLedger",
    "Instance",
    "Meter",
    "Parameter",
    "PlanRequest",
    "Policy",
    "RolloutState",
    "Planner",
    "Provenance",
    "SolveContext",
    "Solver",
    "SolverOutput",
    "Statistic",
    "hookimpl",
    "read_results",
]
