"""The conformance kit on the built-in meter and executor, and the kit catching broken plugins."""

from __future__ import annotations

import pytest

from harness import InformationLedger, Instance, SolveContext, Solver, SolverOutput
from harness.testing import ConformanceError, executor_checks, grid, instance, solver_checks
from harness_dryrun import DryRun
from harness_ledger import LedgerMeter


@pytest.mark.harness_kit(meter=LedgerMeter)
def test_ledger_meter_conformance(harness_check) -> None:  # type: ignore[no-untyped-def]
    harness_check()


@pytest.mark.harness_kit(executor=DryRun)
def test_dry_run_conformance(harness_check) -> None:  # type: ignore[no-untyped-def]
    harness_check()


def test_ledger_meter_counts_by_kind_and_agent() -> None:
    inst = instance(grid("....."), [(0, 0), (0, 1), (0, 2)], [(0, 4), (0, 3), (0, 2)])
    ledger = InformationLedger(3)
    ledger.disclose(0, "static-cells", [(1, 0, 1, -1), (2, 0, 2, -1)])
    ledger.disclose(0, "dynamic-subpath", [(1, 0, 2, 3), (1, 0, 3, 4), (1, 0, 4, 5)])
    ledger.disclose(2, "occupancy", [(-1, 0, 1, -1)])  # anonymous: counted, but about nobody
    figures = LedgerMeter().measure(inst, None, ledger)
    assert figures == {
        "information_units": 6,
        "iu_by_kind": {"dynamic-subpath": 3, "occupancy": 1, "static-cells": 2},
        "iu_per_agent_mean": 2.0,
        "iu_per_agent_max": 5,
        "iu_exposed_max": 4,
        "disclosures": 3,
    }


def test_an_agent_cannot_be_disclosed_its_own_state() -> None:
    ledger = InformationLedger(2)
    with pytest.raises(ValueError, match="agent 1 cannot be disclosed its own state"):
        ledger.disclose(1, "occupancy", [(1, 0, 0, 0)])


def test_ledger_round_trips_through_arrays() -> None:
    ledger = InformationLedger(3)
    ledger.disclose(2, "message", [(0, 1, 1, 1)])
    ledger.disclose(1, "fov", [])
    copy = InformationLedger.from_arrays(ledger.to_arrays())
    assert [(d.recipient, d.kind, d.cells()) for d in copy] == [(2, "message", [(1, 1, 1)]), (1, "fov", [])]


def test_dry_run_counts_lockstep_messages() -> None:
    inst = instance(grid("..."), [(0, 0), (0, 2)], [(0, 1), (0, 2)])
    report = DryRun().execute(inst, [[(0, 0), (0, 1)], [(0, 2)]], DryRun.options({}))
    # One step: each of the 2 robots gets a command and sends 2 acknowledgements.
    assert (report.completed, report.steps, report.messages) == (True, 1, 6)


class Teleporter(Solver):
    name = "teleporter"

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        return SolverOutput.solved([[s, g] if s != g else [s] for s, g in zip(instance.starts, instance.goals)])


class Overclaimer(Solver):
    name = "overclaimer"

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        if instance.grid.name == "kit-walled":
            return SolverOutput.solved([[s] for s in instance.starts])
        from harness_pp import PrioritizedPlanning

        return PrioritizedPlanning().solve(instance, context)


def _failures(solver_cls: type[Solver]) -> dict[str, str]:
    failures = {}
    for check in solver_checks(solver_cls):
        try:
            check()
        except ConformanceError as error:
            failures[check.name.split(":")[1]] = str(error)
    return failures


def test_the_kit_catches_invalid_solutions() -> None:
    failures = _failures(Teleporter)
    assert failures["valid_on_small_instances"].startswith(
        "teleporter on cross: invalid (teleport: agent 0 moves further than one cell at t=1 (2,0) (2,4); "
    )
    assert "one_agent" in failures and "deterministic_under_seed" not in failures


class Stubborn(Overclaimer):
    """Sound, except that it ignores its deadline on the kit's dense instance."""

    name = "stubborn"

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        if instance.grid.name == "kit-dense":
            while True:
                pass
        if instance.grid.name == "kit-walled":
            return SolverOutput("infeasible", message="walled off")
        return super().solve(instance, context)


def test_the_kit_catches_a_false_claim() -> None:
    assert _failures(Overclaimer) == {"honest_on_infeasible": "overclaimer: claimed invalid on an unreachable goal"}


def test_the_kit_catches_an_ignored_deadline() -> None:
    assert _failures(Stubborn) == {"time_limit_respected": "stubborn: ignored a 0.5 s deadline (killed at 1.6 s)"}


class Crasher(Overclaimer):
    name = "crasher"

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        if instance.agents == 1:
            raise KeyError("agent")
        return super().solve(instance, context)


def test_the_kit_catches_a_crash() -> None:
    failures = _failures(Crasher)
    assert failures["one_agent"].startswith("crasher on one agent: error (KeyError: 'agent'")
    assert set(failures) == {"one_agent", "honest_on_infeasible"}


def test_the_kit_catches_an_executor_that_misses_collisions() -> None:
    class Blind(DryRun):
        name = "blind"

        def execute(self, instance, paths, options):  # type: ignore[no-untyped-def]
            report = super().execute(instance, paths, options)
            report.problems.clear()
            report.completed = True
            return report

    checks = {c.name: c for c in executor_checks(Blind)}
    checks["blind:executes_a_valid_plan"]()
    with pytest.raises(ConformanceError, match="executed a swap of two robots without complaint"):
        checks["blind:refuses_a_collision"]()


def test_the_kit_runs_with_each_parameter_set_and_rejects_unknown_keywords() -> None:
    import made_up

    from harness.errors import HarnessError
    from harness.testing.pytest_plugin import checks_for

    names = [c.name for c in checks_for({"solver": made_up.Careless, "params": [{}, {"careless": True}]})]
    assert "careless:valid_on_small_instances" in names and "careless[careless=True]:valid_on_small_instances" in names
    careful, careless = (solver_checks(made_up.Careless, params) for params in ({}, {"careless": True}))
    for check in careful:
        check()
    with pytest.raises(ConformanceError, match="careless on cross"):
        next(c for c in careless if c.name.endswith("valid_on_small_instances"))()
    with pytest.raises(pytest.UsageError, match="unknown keyword 'parms'"):
        checks_for({"solver": made_up.Careless, "parms": {"careless": True}})
    with pytest.raises(pytest.UsageError, match="params= goes with solver="):
        checks_for({"meter": made_up.Hops, "params": {}})
    with pytest.raises(HarnessError, match="unknown parameter 'carefree'"):
        checks_for({"solver": made_up.Careless, "params": {"carefree": 1}})
