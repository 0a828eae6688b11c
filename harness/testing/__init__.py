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
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ..errors import HarnessError
from ..interfaces import Executor, Meter, PlanRequest, Plugin, SolveContext, Solver, SolverOutput
from ..ledger import InformationLedger
from ..model import Cell, GridMap, Instance, Provenance
from ..runner import RunResult, kill_after, run_isolated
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


def grid(*rows: str, name: str = "hand") -> GridMap:
    """A map from rows of ``.`` (free) and ``@`` (blocked)."""
    return GridMap(name, np.array([[ch == "." for ch in row] for row in rows], dtype=bool))


def instance(g: GridMap, starts: list[tuple[int, int]], goals: list[tuple[int, int]]) -> Instance:
    """Agent ``i`` goes from ``starts[i]`` to ``goals[i]`` on ``g``."""
    return Instance(g, tuple(starts), tuple(goals), Provenance("test", g.name, len(starts)))


class Solved(NamedTuple):
    """What ``solve`` hands back: the output, the ledger and the statistics."""

    output: SolverOutput
    ledger: InformationLedger
    stats: dict[str, Any]


def undisclosed(requests: list[tuple[int, PlanRequest]], ledger: InformationLedger) -> list[str]:
    """The information boundary of a method whose agents plan single-agent requests: for each
    ``(agent, request)`` a planner was handed, every forbidden cell must have been disclosed to that
    agent (as a cell of any kind but the joint planner's own), every moving sub-path state as a
    ``dynamic-subpath`` state; what was not, one line each."""
    problems = []
    for agent, request in requests:
        addressed = ledger.addressed_to(agent)
        told = {(int(r), int(c)) for d in addressed if d.kind != "joint-window" for _, r, c, _ in d.items}
        timed = {((int(r), int(c)), int(t)) for d in addressed if d.kind == "dynamic-subpath" for _, r, c, t in d.items}
        problems += [
            f"agent {agent}: forbidden {cell} never disclosed" for cell, _, _ in request.forbidden if cell not in told
        ]
        moving = [step for sub in request.moving for step in sub]
        problems += [f"agent {agent}: moving state {step} never disclosed" for step in moving if step not in timed]
    return problems


def solve(solver_cls: type[Solver], inst: Instance, limit: float = 30, seed: int = 0, **params: Any) -> Solved:
    """Run a solver in this process (no isolation: for unit tests that read its
    ledger and statistics) and check a solved output with the validator."""
    ledger = InformationLedger(inst.agents)
    context = SolveContext(time.monotonic() + limit, limit, seed, ledger)
    output = solver_cls(**params).solve(inst, context)
    if output.status == "solved":
        assert output.paths is not None
        problems = validate(inst, output.paths)
        if problems:
            raise ConformanceError(f"{solver_cls.name}: solved with an invalid solution: {problems[:2]}")
    return Solved(output, ledger, context.stats)


OPEN = grid(".....", ".....", ".....", ".....", ".....", name="kit-open-5x5")
BAY = grid("@@@@@.@", ".......", name="kit-bay")
MAZE = grid("......", ".@@.@.", ".@....", "...@@.", ".@....", "...@..", name="kit-maze")
WALLED = grid("..@..", "..@..", "..@..", name="kit-walled")
DENSE = grid(*["." * 8] * 8, name="kit-dense")

SMALL = {
    "cross": instance(OPEN, [(2, 0), (0, 2), (2, 4), (4, 2)], [(2, 4), (4, 2), (2, 0), (0, 2)]),
    "bay-swap": instance(BAY, [(1, 0), (1, 6)], [(1, 6), (1, 0)]),
    "maze": instance(MAZE, [(0, 0), (5, 5), (0, 5)], [(5, 5), (0, 0), (5, 0)]),
}


def _run(
    solver_cls: type[Solver], inst: Instance, params: dict[str, Any], limit: float = 10.0, seed: int = 0
) -> RunResult:
    return run_isolated(solver_cls, params, inst, limit, memory_limit_mb=None, seed=seed)


def _expect_solved(solver_cls: type[Solver], params: dict[str, Any], label: str, inst: Instance) -> list[list[Cell]]:
    result = _run(solver_cls, inst, params)
    if result.status != "solved":
        detail = result.error or ", ".join(str(v) for v in result.violations[:2])
        raise ConformanceError(f"{solver_cls.name} on {label}: {result.status} ({detail})")
    assert result.paths is not None
    if validate(inst, result.paths):
        raise ConformanceError(f"{solver_cls.name} on {label}: invalid solution recorded as solved")
    return result.paths


def params_label(params: dict[str, Any] | None) -> str:
    """``key=value,...`` of a parameter set, for check names (empty: defaults)."""
    return ",".join(f"{key}={value}" for key, value in sorted((params or {}).items()))


def _check_parameters(cls: type[Plugin]) -> None:
    """Every declared parameter has help text, and its default and choices are
    values it accepts (of its type, in its range)."""
    for key, spec in cls.parameters.items():
        if not spec.help:
            raise ConformanceError(f"{cls.name}: parameter {key} has no help text")
        for value in (spec.default, *(spec.choices or ())):
            try:
                spec.convert(key, value)
            except HarnessError as error:
                raise ConformanceError(
                    f"{cls.name}: parameter {key} refuses its own value {value!r} ({error})"
                ) from None


def solver_checks(solver_cls: type[Solver], params: dict[str, Any] | None = None) -> list[Check]:
    """Every check a solver plugin must pass, with ``params`` (default: the
    declared defaults). Unknown or malformed parameters fail at once."""
    params = dict(params or {})
    resolved = solver_cls(**params).params

    def class_contract() -> None:
        if not isinstance(getattr(solver_cls, "name", None), str) or not solver_cls.name:
            raise ConformanceError(f"{solver_cls.__qualname__} needs a non-empty name")
        _check_parameters(solver_cls)
        for statistic in solver_cls.statistics:
            if not statistic.help:
                raise ConformanceError(f"{solver_cls.name}: statistic {statistic.name} has no help text")
        solver_cls()  # defaults alone must construct it

    def valid_on_small_instances() -> None:
        for label, inst in SMALL.items():
            _expect_solved(solver_cls, resolved, label, inst)

    def one_agent() -> None:
        _expect_solved(solver_cls, resolved, "one agent", instance(MAZE, [(0, 0)], [(5, 5)]))

    def start_equals_goal() -> None:
        _expect_solved(solver_cls, resolved, "start equal to goal", instance(OPEN, [(2, 2), (0, 0)], [(2, 2), (4, 4)]))
        _expect_solved(solver_cls, resolved, "everyone at its goal", instance(OPEN, [(1, 1), (3, 3)], [(1, 1), (3, 3)]))

    def honest_on_infeasible() -> None:
        inst = instance(WALLED, [(0, 0), (2, 4)], [(0, 4), (2, 3)])  # a wall splits the map
        result = _run(solver_cls, inst, resolved, limit=5.0)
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
        result = _run(solver_cls, inst, resolved, limit=limit)
        if result.error.startswith("killed after"):
            raise ConformanceError(
                f"{solver_cls.name}: ignored a {limit} s deadline (killed at {kill_after(limit):.1f} s)"
            )
        if result.status in ("error", "out-of-memory"):
            raise ConformanceError(f"{solver_cls.name}: {result.status} under a short limit: {result.error}")

    def deterministic_under_seed() -> None:
        inst = SMALL["maze"]
        first = _run(solver_cls, inst, resolved, seed=7)
        second = _run(solver_cls, inst, resolved, seed=7)
        if (first.status, first.paths) != (second.status, second.paths):
            raise ConformanceError(f"{solver_cls.name}: two runs with seed 7 gave different results")

    checks = (
        class_contract,
        valid_on_small_instances,
        one_agent,
        start_equals_goal,
        honest_on_infeasible,
        time_limit_respected,
        deterministic_under_seed,
    )
    label = params_label(params)
    prefix = f"{solver_cls.name}[{label}]" if label else solver_cls.name
    return [Check(f"{prefix}:{f.__name__}", f) for f in checks]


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

    def declares_its_figures() -> None:
        declared = {figure.name for figure in meter_cls.figures}
        undeclared = sorted(set(meter_cls().measure(inst, paths, sample_ledger())) - declared)
        if undeclared:
            raise ConformanceError(f"{meter_cls.name}: measure() returns undeclared figures {undeclared}")

    def parameters_declared() -> None:
        _check_parameters(meter_cls)
        meter_cls()  # defaults alone must construct it

    checks = (
        parameters_declared,
        figures_are_plain_data,
        empty_ledger,
        leaves_inputs_alone,
        deterministic,
        declares_its_figures,
    )
    return [Check(f"{meter_cls.name}:{f.__name__}", f) for f in checks]


def executor_checks(executor_cls: type[Executor], options: dict[str, Any] | None = None) -> list[Check]:
    """Every check an executor plugin must pass (run it against a simulator or dry run)."""
    inst = SMALL["bay-swap"]
    plan = [
        [(1, 0), (1, 1), (1, 2), (1, 3), (1, 4), (1, 5), (1, 6)],
        [(1, 6), (1, 5), (0, 5), (0, 5), (0, 5), (0, 5), (1, 5), (1, 4), (1, 3), (1, 2), (1, 1), (1, 0)],
    ]

    def executes_a_valid_plan() -> None:
        assert not validate(inst, plan), "kit plan must be valid"
        frozen = copy.deepcopy(plan)
        report = executor_cls().execute(inst, plan, executor_cls.options(dict(options or {})))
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
        report = executor_cls().execute(
            instance(BAY, [(1, 2), (1, 3)], [(1, 3), (1, 2)]), swap, executor_cls.options(dict(options or {}))
        )
        if report.completed and not report.problems:
            raise ConformanceError(f"{executor_cls.name}: executed a swap of two robots without complaint")

    def parameters_declared() -> None:
        _check_parameters(executor_cls)

    checks = (parameters_declared, executes_a_valid_plan, refuses_a_collision)
    return [Check(f"{executor_cls.name}:{f.__name__}", f) for f in checks]
