"""The conformance kit: checks any solver, meter or executor plugin runs in its
own test suite (built-in plugins run the same kit).

With the pytest plugin this package ships (entry point ``pytest11``)::

    @pytest.mark.harness_kit(solver=MySolver)
    def test_conformance(harness_check):
        harness_check()

or without it: ``for check in solver_checks(MySolver): check()``.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..interfaces import Executor, Meter, Solver
from ..ledger import InformationLedger
from ..model import GridMap, Instance, Provenance
from ..runner import kill_after, run_isolated
from ..validate import validate


@dataclass(frozen=True)
class Check:
    name: str
    run: Callable[[], None]

    def __call__(self) -> None:
        self.run()

    def __repr__(self) -> str:
        return self.name


class ConformanceError(AssertionError):
    """A plugin broke the harness's contract."""


def grid(name: str, *rows: str) -> GridMap:
    """A map from rows of ``.`` (free) and ``@`` (blocked)."""
    return GridMap(name, np.array([[ch == "." for ch in row] for row in rows], dtype=bool))


def instance(g: GridMap, starts: list[tuple[int, int]], goals: list[tuple[int, int]]) -> Instance:
    return Instance(g, tuple(starts), tuple(goals), Provenance("kit", g.name, len(starts)))


OPEN = grid("kit-open-5x5", ".....", ".....", ".....", ".....", ".....")
BAY = grid("kit-bay", "@@@@@.@", ".......")
MAZE = grid("kit-maze", "......", ".@@.@.", ".@....", "...@@.", ".@....", "...@..")
WALLED = grid("kit-walled", "..@..", "..@..", "..@..")
DENSE = grid("kit-dense", *["." * 8] * 8)

SMALL = {
    "cross": instance(OPEN, [(2, 0), (0, 2), (2, 4), (4, 2)], [(2, 4), (4, 2), (2, 0), (0, 2)]),
    "bay-swap": instance(BAY, [(1, 0), (1, 6)], [(1, 6), (1, 0)]),
    "maze": instance(MAZE, [(0, 0), (5, 5), (0, 5)], [(5, 5), (0, 0), (5, 0)]),
}


def _run(solver_cls: type[Solver], inst: Instance, limit: float = 10.0, seed: int = 0, **params: Any):  # type: ignore[no-untyped-def]
    return run_isolated(solver_cls, params, inst, limit, memory_limit_mb=None, seed=seed)


def _expect_solved(solver_cls: type[Solver], label: str, inst: Instance) -> list[list[tuple[int, int]]]:
    result = _run(solver_cls, inst)
    if result.status != "solved":
        detail = result.error or ", ".join(str(v) for v in result.violations[:2])
        raise ConformanceError(f"{solver_cls.name} on {label}: {result.status} ({detail})")
    assert result.paths is not None
    if validate(inst, result.paths):
        raise ConformanceError(f"{solver_cls.name} on {label}: invalid solution recorded as solved")
    return result.paths


def solver_checks(solver_cls: type[Solver]) -> list[Check]:
    """Every check a solver plugin must pass."""

    def class_contract() -> None:
        if not isinstance(getattr(solver_cls, "name", None), str) or not solver_cls.name:
            raise ConformanceError(f"{solver_cls.__qualname__} needs a non-empty name")
        for key, spec in solver_cls.parameters.items():
            if not spec.help:
                raise ConformanceError(f"{solver_cls.name}: parameter {key} has no help text")
        solver_cls()  # defaults alone must construct it

    def valid_on_small_instances() -> None:
        for label, inst in SMALL.items():
            _expect_solved(solver_cls, label, inst)

    def one_agent() -> None:
        _expect_solved(solver_cls, "one agent", instance(MAZE, [(0, 0)], [(5, 5)]))

    def start_equals_goal() -> None:
        _expect_solved(solver_cls, "start equal to goal", instance(OPEN, [(2, 2), (0, 0)], [(2, 2), (4, 4)]))
        _expect_solved(solver_cls, "everyone at its goal", instance(OPEN, [(1, 1), (3, 3)], [(1, 1), (3, 3)]))

    def honest_on_infeasible() -> None:
        inst = instance(WALLED, [(0, 0), (2, 4)], [(0, 4), (2, 3)])  # a wall splits the map
        result = _run(solver_cls, inst, limit=5.0)
        if result.status in ("solved", "invalid"):
            raise ConformanceError(f"{solver_cls.name}: claimed {result.status} on an unreachable goal")
        if result.error.startswith("killed after"):
            raise ConformanceError(f"{solver_cls.name}: hung on an unreachable goal and had to be killed")
        if result.status in ("error", "out-of-memory"):
            raise ConformanceError(f"{solver_cls.name}: {result.status} on an unreachable goal: {result.error}")

    def time_limit_respected() -> None:
        cells = [(r, c) for r in range(8) for c in range(8)]
        inst = instance(DENSE, cells[:40], cells[-1:-41:-1])
        limit = 0.5
        result = _run(solver_cls, inst, limit=limit)
        if result.error.startswith("killed after"):
            raise ConformanceError(f"{solver_cls.name}: ignored a {limit} s deadline (killed at {kill_after(limit):.1f} s)")
        if result.status in ("error", "out-of-memory"):
            raise ConformanceError(f"{solver_cls.name}: {result.status} under a short limit: {result.error}")

    def deterministic_under_seed() -> None:
        inst = SMALL["maze"]
        first = _run(solver_cls, inst, seed=7)
        second = _run(solver_cls, inst, seed=7)
        if (first.status, first.paths) != (second.status, second.paths):
            raise ConformanceError(f"{solver_cls.name}: two runs with seed 7 gave different results")

    return [Check(f"{solver_cls.name}:{f.__name__}", f) for f in (
        class_contract, valid_on_small_instances, one_agent, start_equals_goal,
        honest_on_infeasible, time_limit_respected, deterministic_under_seed)]  # fmt: skip


def meter_checks(meter_cls: type[Meter]) -> list[Check]:
    """Every check a meter plugin must pass."""
    inst = SMALL["cross"]
    paths = [[(2, 0)], [(0, 2)], [(2, 4)], [(4, 2)]]

    def sample_ledger() -> InformationLedger:
        ledger = InformationLedger(inst.agents)
        ledger.disclose(0, "static-cells", [(1, 2, 2, 3), (-1, 2, 3, -1)])
        ledger.disclose(3, "dynamic-subpath", [(1, 1, 2, 4)])
        return ledger

    def figures_are_plain_data() -> None:
        import json

        figures = meter_cls().measure(inst, None, sample_ledger())
        if not isinstance(figures, dict) or not all(isinstance(k, str) for k in figures):
            raise ConformanceError(f"{meter_cls.name}: measure() must return a dict keyed by metric names")
        json.dumps(figures)

    def empty_ledger() -> None:
        meter_cls().measure(inst, None, InformationLedger(inst.agents))

    def leaves_inputs_alone() -> None:
        ledger = sample_ledger()
        before = copy.deepcopy(ledger.to_arrays())
        meter_cls().measure(inst, paths, ledger)
        after = ledger.to_arrays()
        if any(not np.array_equal(before[k], after[k]) for k in before):
            raise ConformanceError(f"{meter_cls.name}: measure() changed the ledger")

    def deterministic() -> None:
        if meter_cls().measure(inst, paths, sample_ledger()) != meter_cls().measure(inst, paths, sample_ledger()):
            raise ConformanceError(f"{meter_cls.name}: two measurements of one run differ")

    return [Check(f"{meter_cls.name}:{f.__name__}", f)
            for f in (figures_are_plain_data, empty_ledger, leaves_inputs_alone, deterministic)]  # fmt: skip


def executor_checks(executor_cls: type[Executor], options: dict[str, Any] | None = None) -> list[Check]:
    """Every check an executor plugin must pass (run it against a simulator or dry run)."""
    inst = SMALL["bay-swap"]
    plan = [[(1, 0), (1, 1), (1, 2), (1, 3), (1, 4), (1, 5), (1, 6)],
            [(1, 6), (1, 5), (0, 5), (0, 5), (0, 5), (0, 5), (1, 5), (1, 4), (1, 3), (1, 2), (1, 1), (1, 0)]]  # fmt: skip

    def executes_a_valid_plan() -> None:
        assert not validate(inst, plan), "kit plan must be valid"
        frozen = copy.deepcopy(plan)
        report = executor_cls().execute(inst, plan, dict(options or {}))
        if plan != frozen:
            raise ConformanceError(f"{executor_cls.name}: execute() modified the plan")
        if not report.completed or report.problems:
            raise ConformanceError(f"{executor_cls.name}: a valid plan did not complete: {report.problems}")
        if report.trace[0] != list(inst.starts) or report.trace[-1] != list(inst.goals):
            raise ConformanceError(f"{executor_cls.name}: trace does not run from the starts to the goals")
        if report.steps != max(len(p) for p in plan) - 1:
            raise ConformanceError(f"{executor_cls.name}: executed {report.steps} steps, the plan has 11")

    def refuses_a_collision() -> None:
        swap = [[(1, 2), (1, 3)], [(1, 3), (1, 2)]]
        report = executor_cls().execute(instance(BAY, [(1, 2), (1, 3)], [(1, 3), (1, 2)]), swap, dict(options or {}))
        if report.completed and not report.problems:
            raise ConformanceError(f"{executor_cls.name}: executed a swap of two robots without complaint")

    return [Check(f"{executor_cls.name}:{f.__name__}", f) for f in (executes_a_valid_plan, refuses_a_collision)]
