"""mapf-harness: compare MAPF methods on the MovingAI benchmark, including how
much information about other agents each one uses (Information Units)."""

from __future__ import annotations

from .hookspecs import hookimpl
from .interfaces import (
    Better,
    Dataset,
    ExecutionReport,
    Executor,
    Meter,
    Parameter,
    PlanRequest,
    Planner,
    SolveContext,
    Solver,
    SolverOutput,
    Statistic,
)
from .ledger import Disclosure, InformationLedger
from .model import Cell, GridMap, Instance, Provenance

__version__ = "0.1.0"

__all__ = [
    "Better",
    "Cell",
    "Dataset",
    "Disclosure",
    "ExecutionReport",
    "Executor",
    "GridMap",
    "InformationLedger",
    "Instance",
    "Meter",
    "Parameter",
    "PlanRequest",
    "Planner",
    "Provenance",
    "SolveContext",
    "Solver",
    "SolverOutput",
    "Statistic",
    "hookimpl",
]
