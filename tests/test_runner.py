"""Isolated, bounded runs: misbehaving solvers are stopped and recorded."""

from __future__ import annotations

from pathlib import Path

import pytest
from misbehaving import Chaos

from harness import plugins
from harness.campaign import run_all
from harness.runner import run_isolated
from harness.store import ResultStore


@pytest.fixture(scope="module")
def lab():  # type: ignore[no-untyped-def]
    return plugins.DATASETS.get("builtin")()


def test_crash_is_an_error_with_its_message(lab) -> None:  # type: ignore[no-untyped-def]
    result = run_isolated(Chaos, {}, lab.generated("lab-6x6", 1, 0), time_limit=5)
    assert result.status == "error"
    assert result.error.startswith("RuntimeError: solver bug")


def test_hang_is_killed_as_timeout(lab) -> None:  # type: ignore[no-untyped-def]
    result = run_isolated(Chaos, {}, lab.generated("lab-6x6", 2, 0), time_limit=0.5)
    assert result.status == "timeout"
    assert result.error == "killed after 1.6 s: the solver ignored its deadline"
    assert 1.5 < result.runtime_s < 10


def test_a_hard_crash_is_an_error_naming_the_signal(lab) -> None:  # type: ignore[no-untyped-def]
    result = run_isolated(Chaos, {}, lab.generated("lab-6x6", 6, 0), time_limit=5)
    assert (result.status, result.error) == ("error", "solver process killed by SIGSEGV")
    assert result.runtime_s < 5


def test_unbounded_allocation_is_out_of_memory(lab) -> None:  # type: ignore[no-untyped-def]
    result = run_isolated(Chaos, {}, lab.generated("lab-6x6", 3, 0), time_limit=20, memory_limit_mb=400)
    assert result.status == "out-of-memory"
    assert "400 MB" in result.error


def test_invalid_solution_is_recorded_as_invalid_with_violations(lab) -> None:  # type: ignore[no-untyped-def]
    result = run_isolated(Chaos, {}, lab.generated("lab-6x6", 4, 0), time_limit=5)
    assert result.status == "invalid"
    assert result.violations and result.violations[0]["kind"] == "teleport"
    assert result.makespan is None


def test_solved_late_counts_as_timeout(lab) -> None:  # type: ignore[no-untyped-def]
    result = run_isolated(Chaos, {"nap": 0.6}, lab.generated("lab-6x6", 5, 0), time_limit=0.5)
    assert result.status == "timeout"
    assert "beyond the 0.5 s limit" in result.error


def test_the_run_goes_on_after_each_failure(lab, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    chosen = [lab.generated("lab-6x6", n, 0) for n in (1, 2, 3, 4, 5)]
    with ResultStore(tmp_path / "r.db") as store:
        rows = run_all(Chaos, {}, chosen, store, time_limit=0.5, memory_limit_mb=400)
        assert [r["status"] for r, _ in rows] == ["error", "timeout", "out-of-memory", "invalid", "solved"]
        assert len(list(store.runs())) == 5
