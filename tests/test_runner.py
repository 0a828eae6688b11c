"""Isolated, bounded runs: misbehaving solvers are stopped and recorded."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from misbehaving import Chaos

from harness import plugins
from harness.campaign import run_all
from harness.interfaces import Dataset
from harness.results.store import ResultStore
from harness.runner import run_isolated


@pytest.fixture(scope="module")
def lab() -> Dataset:
    return plugins.DATASETS.get("builtin")()


def test_crash_is_an_error_with_its_message(lab: Dataset) -> None:
    result = run_isolated(Chaos, {}, lab.generated("lab-6x6", 1, 0), time_limit=5)
    assert result.status == "error"
    assert result.error.startswith("RuntimeError: solver bug")


def test_hang_is_killed_as_timeout(lab: Dataset) -> None:
    result = run_isolated(Chaos, {}, lab.generated("lab-6x6", 2, 0), time_limit=0.5)
    assert result.status == "timeout"
    assert result.error == "killed after 1.6 s: the solver ignored its deadline"
    assert 1.5 < result.runtime_s < 10


def test_a_hard_crash_is_an_error_naming_the_signal(lab: Dataset) -> None:
    result = run_isolated(Chaos, {}, lab.generated("lab-6x6", 6, 0), time_limit=5)
    assert (result.status, result.error) == ("error", "solver process killed by SIGSEGV")
    assert result.runtime_s < 5


def test_unbounded_allocation_is_out_of_memory(lab: Dataset) -> None:
    result = run_isolated(Chaos, {}, lab.generated("lab-6x6", 3, 0), time_limit=20, memory_limit_mb=400)
    assert result.status == "out-of-memory"
    assert "400 MB" in result.error


def test_invalid_solution_is_recorded_as_invalid_with_violations(lab: Dataset) -> None:
    result = run_isolated(Chaos, {}, lab.generated("lab-6x6", 4, 0), time_limit=5)
    assert result.status == "invalid"
    assert result.violations and result.violations[0]["kind"] == "teleport"
    assert result.makespan is None


def test_solved_late_counts_as_timeout(lab: Dataset) -> None:
    result = run_isolated(Chaos, {"nap": 0.6}, lab.generated("lab-6x6", 5, 0), time_limit=0.5)
    assert result.status == "timeout"
    assert "beyond the 0.5 s limit" in result.error


def test_the_run_goes_on_after_each_failure(lab: Dataset, tmp_path: Path) -> None:
    chosen = [lab.generated("lab-6x6", n, 0) for n in (1, 2, 3, 4, 5)]
    with ResultStore(tmp_path / "r.db") as store:
        rows = run_all(Chaos, {}, chosen, store, time_limit=0.5, memory_limit_mb=400)
        assert [r["status"] for r, _ in rows] == ["error", "timeout", "out-of-memory", "invalid", "solved"]
        assert len(list(store.runs())) == 5


STDIN_SCRIPT = textwrap.dedent(
    """
    from harness import plugins
    from harness.interfaces import Solver, SolverOutput
    from harness.runner import run_isolated


    class Still(Solver):
        name = "still"

        def solve(self, instance, context):
            return SolverOutput("unsolved")


    lab = plugins.DATASETS.get("builtin")()
    run_isolated(Still, {}, lab.generated("lab-6x6", 1, 0), time_limit=5)
    """
)


def _python(*arguments: str, script: str = "") -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, *arguments], input=script, capture_output=True, text=True, timeout=60)


def test_a_main_module_read_from_stdin_is_refused_in_one_line() -> None:
    done = _python("-", script=STDIN_SCRIPT)
    assert done.returncode == 1
    assert done.stderr.splitlines()[-1] == (
        "harness.errors.HarnessError: the main module was read from <stdin>, which a solver's child process "
        "cannot read again: save the script to a file and run it as `python script.py`"
    )
    assert "multiprocessing" not in done.stderr


def test_a_solver_defined_under_python_c_is_refused_in_one_line() -> None:
    done = _python("-c", STDIN_SCRIPT)
    assert done.returncode == 1
    assert done.stderr.splitlines()[-1] == (
        "harness.errors.HarnessError: solver Still is defined in a main module given with -c or typed "
        "interactively, which its child process cannot import: define it in a file and run or import that"
    )
    assert "multiprocessing" not in done.stderr


def test_a_script_file_runs_its_solver(tmp_path: Path) -> None:
    script = tmp_path / "still.py"
    guarded = STDIN_SCRIPT.replace("lab = ", "if __name__ == '__main__':\n    lab = ")
    script.write_text(guarded.replace("\nrun_isolated(", "\n    print(run_isolated(").rstrip() + ".status)\n")
    done = _python(str(script))
    assert (done.returncode, done.stdout) == (0, "unsolved\n"), done.stderr


def test_parent_only_packages_stay_out_of_solver_processes(lab: Dataset) -> None:
    import networkx  # noqa: F401  # the parent has them, as after building generated instances
    import pandas  # noqa: F401
    from misbehaving import Snoop

    from harness.runner import preload

    preload([Snoop.__module__])
    result = run_isolated(Snoop, {}, lab.generated("lab-6x6", 2, 0), 10.0, None)
    assert (result.status, result.error) == ("unsolved", "loaded: ")


def test_preload_names_the_harness_modules_the_parent_imported_but_none_holding_parent_only_packages() -> None:
    import multiprocessing.forkserver

    import harness.campaign  # noqa: F401  # the `harness` script's children re-import what its main module did
    import harness.results.frame  # noqa: F401  # holds pandas: importing it in the fork server would load pandas
    import harness.results.summary  # noqa: F401  # imports tables (pandas) only inside a function: preloaded
    from harness.runner import preload

    import sys
    import types

    from harness.results.tables import aggregate

    holder = types.ModuleType("harness.holder")  # holds a function of tables, which holds pandas
    holder.__file__, holder.aggregate = "holder.py", aggregate  # type: ignore[attr-defined]
    server = multiprocessing.forkserver._forkserver  # type: ignore[attr-defined]
    before = list(server._preload_modules)
    sys.modules["harness.holder"] = holder
    try:
        preload(["harness_pp"])
        listed = server._preload_modules
    finally:
        server._preload_modules = before
        del sys.modules["harness.holder"]
    assert listed[:2] == ["harness.runner", "harness_pp"]
    assert {"harness.campaign", "harness.results.store", "harness.plugins"} <= set(listed)
    assert "harness.results.summary" in listed
    assert not {"harness.results.frame", "harness.results.tables", "harness.holder", "pandas"} & set(listed)


def test_a_run_sees_the_environment_as_it_is_when_the_run_starts(lab: Dataset, monkeypatch: pytest.MonkeyPatch) -> None:
    from misbehaving import Echo

    inst = lab.generated("lab-6x6", 2, 0)
    run_isolated(Echo, {}, inst, 10.0, None)  # the fork server is running from here on
    monkeypatch.setenv("HARNESS_TEST_ECHO", "set after the fork server started")
    assert run_isolated(Echo, {}, inst, 10.0, None).error == "set after the fork server started"
