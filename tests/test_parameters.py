"""Parameters and limits are checked before any run: from the command line and
from experiment files, every refusal one line naming the parameter, its value
and what is allowed, and no results file written."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest

from harness import Parameter, plugins
from harness.errors import HarnessError, ParameterError
from harness.experiment import jobs, load
from harness.interfaces import parse_texts, resolve
from harness.testing import ConformanceError, executor_checks, meter_checks
from harness.testing.fixtures import harness, user_error

COUNT = Parameter(2, "a count", minimum=0)
BUDGET = Parameter(1.5, "a budget", minimum=0.0, maximum=10.0)
SWITCH = Parameter(True, "a switch")
MODE = Parameter("fast", "a mode", choices=("fast", "slow"))


@pytest.mark.parametrize(
    ("spec", "given", "value"),
    [
        (COUNT, "3", 3),
        (COUNT, " 3 ", 3),
        (COUNT, 0, 0),
        (BUDGET, "2.5", 2.5),
        (BUDGET, 4, 4.0),  # an integer is taken for a number
        (BUDGET, "1e1", 10.0),
        (SWITCH, "no", False),
        (SWITCH, "TRUE", True),
        (SWITCH, False, False),
        (MODE, "slow", "slow"),
    ],
)
def test_accepted_values_convert_to_the_declared_type(spec: Parameter, given: Any, value: Any) -> None:
    converted = spec.parse("p", given) if isinstance(given, str) else spec.convert("p", given)
    assert converted == value and type(converted) is spec.value_type


@pytest.mark.parametrize(
    ("spec", "given", "expected"),
    [
        (COUNT, "-1", "an integer of at least 0"),
        (COUNT, -1, "an integer of at least 0"),
        (COUNT, "two", "an integer of at least 0"),
        (COUNT, 2.0, "an integer of at least 0"),  # TOML 2.0 is a float, not a count
        (COUNT, True, "an integer of at least 0"),  # bool is an int to Python, not to us
        (COUNT, "9" * 400, None),  # a huge integer is still an integer: accepted below
        (BUDGET, "nan", "a number from 0 to 10"),
        (BUDGET, math.nan, "a number from 0 to 10"),
        (BUDGET, "inf", "a number from 0 to 10"),
        (BUDGET, 10.5, "a number from 0 to 10"),
        (BUDGET, "1e400", "a number from 0 to 10"),  # overflows to inf, above the maximum
        (SWITCH, 1, "true or false"),
        (SWITCH, "maybe", "true or false"),
        (MODE, "Fast", "one of fast, slow"),
        (MODE, 3, "one of fast, slow"),
    ],
)
def test_refused_values_name_the_parameter_the_value_and_what_is_allowed(
    spec: Parameter, given: Any, expected: str | None
) -> None:
    if expected is None:
        assert spec.parse("p", given) == int(given)
        return
    with pytest.raises(ParameterError) as caught:
        spec.parse("p", given) if isinstance(given, str) else spec.convert("p", given)
    shown = given if isinstance(given, str) else repr(given)
    assert str(caught.value) == f"--param p={shown}: expected {expected}"
    assert (caught.value.name, caught.value.value, caught.value.expected) == ("p", given, expected)


def test_resolve_defaults_the_rest_and_refuses_unknown_names() -> None:
    declared = {"count": COUNT, "mode": MODE}
    assert resolve("solver x", declared, {"count": 5}) == {"count": 5, "mode": "fast"}
    with pytest.raises(ParameterError, match=r"^--param count='5': expected an integer of at least 0$"):
        resolve("solver x", declared, {"count": "5"})  # typed values: strings are parsed by the command line
    assert parse_texts(declared, {"count": "5", "speed": "1"}) == {"count": 5, "speed": "1"}
    with pytest.raises(HarnessError, match=r"^solver x: unknown parameter 'speed' \(known: count, mode\)$"):
        resolve("solver x", declared, {"speed": 1})


def test_a_default_must_have_a_declared_type() -> None:
    with pytest.raises(TypeError, match="bool, int, float or str"):
        Parameter([1, 2], "a list")


def test_the_kit_refuses_a_default_outside_its_own_range() -> None:
    from harness_dryrun import DryRun
    from harness_ledger import LedgerMeter

    class Crooked(DryRun):
        name = "crooked"
        parameters = {"initial_heading": Parameter(45, "degrees", choices=(0, 90, 180, 270))}

    class Hungry(LedgerMeter):
        name = "hungry"
        parameters = {"window": Parameter(-1, "steps", minimum=0)}

    for checks in (executor_checks(Crooked), meter_checks(Hungry)):
        first = checks[0]
        assert first.name.endswith(":parameters_declared")
        with pytest.raises(ConformanceError, match="refuses its own value"):
            first()


def test_executor_options_are_checked_and_defaulted() -> None:
    executor = plugins.EXECUTORS.get("dry-run")
    assert executor.options({}) == {"initial_heading": 0}
    assert executor.options({"initial_heading": 90}) == {"initial_heading": 90}
    assert executor.options(parse_texts(executor.parameters, {"initial_heading": "180"})) == {"initial_heading": 180}
    with pytest.raises(HarnessError, match=r"initial_heading=45: expected one of 0, 90, 180, 270"):
        executor.options({"initial_heading": 45})
    with pytest.raises(HarnessError, match="executor dry-run: unknown parameter 'speed'"):
        executor.options({"speed": 2})


# --- the command line: refused before anything runs or is written --------------


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (["--time-limit", "nan"], "--time-limit: must be a number of seconds above 0 and at most 1000000, got nan"),
        (["--time-limit", "inf"], "--time-limit: must be a number of seconds above 0 and at most 1000000, got inf"),
        (["--time-limit", "1e300"], "--time-limit: must be a number of seconds above 0 and at most 1000000, got 1e+300"),
        (["--time-limit", "0"], "--time-limit: must be a number of seconds above 0 and at most 1000000, got 0.0"),
        (["--seed", "-1"], "--seed: must be an integer from 0 to 4294967295, got -1"),
        (["--seed", str(2**32)], "--seed: must be an integer from 0 to 4294967295, got 4294967296"),
        (["--memory-limit", "-5"], "--memory-limit: must be an integer number of MB from 0 (no cap) to 16777216, got -5"),
        (["--instances", "0"], "--instances: must be an integer number of instances from 1 to 100000, got 0"),
        (["--param", "restarts=-3"], "--param restarts=-3: expected an integer of at least 0"),
        (["--param", "order=alphabetical"], "--param order=alphabetical: expected one of index, distance"),
    ],
)  # fmt: skip
def test_bad_limits_and_parameters_are_one_line_and_nothing_is_written(
    tmp_path: Path, args: list[str], line: str
) -> None:
    out = tmp_path / "nothing.db"
    result = harness("run", "--solver", "pp", "--dataset", "builtin", "--agents", "2", "--out", str(out), *args)
    user_error(result, line)
    assert not out.exists()


@pytest.mark.parametrize(
    ("param", "line"),
    [
        ("tiers=bogus", "--param tiers=bogus: tiers are wait, yield, static, dynamic, joint"),
        ("planner=nonexistent", "--param planner=nonexistent: unknown planner 'nonexistent' (available: rl, st-astar)"),
        ("joint_agents=1", "--param joint_agents=1: expected an integer of at least 2"),
        ("try_other=perhaps", "--param try_other=perhaps: expected true or false"),
    ],
)  # fmt: skip
def test_icmapf_parameters_are_refused_before_any_run(tmp_path: Path, param: str, line: str) -> None:
    out = tmp_path / "nothing.db"
    result = harness("run", "--solver", "icmapf", "--dataset", "builtin", "--agents", "2", "--out", str(out),
                     "--param", param)  # fmt: skip
    user_error(result, line)
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (["--workers", "0"], "--workers: must be an integer number of workers from 1 to 4096, got 0"),
        (["--dask", "tcp:/nowhere"], "--dask 'tcp:/nowhere': expected 'local' or a scheduler address like tcp://host:8786"),
        (["--dask", "tcp://host:99999"], "--dask 'tcp://host:99999': expected 'local' or a scheduler address like tcp://host:8786"),
    ],
)  # fmt: skip
def test_sweep_options_are_checked_before_the_experiment_runs(tmp_path: Path, args: list[str], line: str) -> None:
    experiment = tmp_path / "e.toml"
    experiment.write_text(_experiment())
    out = tmp_path / "nothing.db"
    user_error(harness("sweep", str(experiment), "--out", str(out), *args), line)
    assert not out.exists()


# --- experiment files: the same rules, fields named by their path ---------------


def _experiment(top: str = "", solver: str = "", block: str = "") -> str:
    limit = "" if "time_limit" in solver else "time_limit = 5"
    return (
        f'dataset = "builtin"\n{top}\n'
        f'[[instances]]\nmap = "lab-6x6"\nagents = [2]\ngenerate = 1\n{block}\n'
        f'[[solvers]]\nsolver = "pp"\n{limit}\n{solver}\n'
    )


@pytest.mark.parametrize(
    ("top", "solver", "block", "problem"),
    [
        ("", "params = { restarts = -1 }", "", "solvers[0].params.restarts: -1: expected an integer of at least 0"),
        ("", 'params = { restarts = "3" }', "", "solvers[0].params.restarts: '3': expected an integer of at least 0"),
        ("", "params = { restarts = 2.0 }", "", "solvers[0].params.restarts: 2.0: expected an integer of at least 0"),
        ("", "params = { order = 1 }", "", "solvers[0].params.order: 1: expected one of index, distance"),
        ("", "time_limit = nan", "", "solvers[0].time_limit: must be a number of seconds above 0 and at most 1000000, got nan"),
        ("", "time_limit = inf", "", "solvers[0].time_limit: must be a number of seconds above 0 and at most 1000000, got inf"),
        ("", 'time_limit = "60"', "", "solvers[0].time_limit: must be a number of seconds above 0 and at most 1000000, got '60'"),
        ("memory_limit_mb = -1", "", "", "memory_limit_mb: must be an integer number of MB from 0 (no cap) to 16777216, got -1"),
        ("memory_limit_mb = 1e3", "", "", "memory_limit_mb: must be an integer number of MB from 0 (no cap) to 16777216, got 1000.0"),
        ("repetitions = 1000000000000", "", "", "repetitions: must be an integer number of repetitions from 1 to 10000, got 1000000000000"),
        ("", "", "seed = -4", "instances[0].seed: must be an integer from 0 to 4294967295, got -4"),
    ],
)  # fmt: skip
def test_experiment_fields_are_refused_naming_the_file_and_field(
    tmp_path: Path, top: str, solver: str, block: str, problem: str
) -> None:
    path = tmp_path / "e.toml"
    path.write_text(_experiment(top, solver, block))
    with pytest.raises(HarnessError) as caught:
        jobs(load(path))
    assert str(caught.value) == f"{path}: {problem}"


def test_a_valid_experiment_keeps_its_typed_values(tmp_path: Path) -> None:
    path = tmp_path / "e.toml"
    path.write_text(_experiment("memory_limit_mb = 0", "params = { restarts = 4 }\ntime_limit = 2"))
    (job,) = jobs(load(path))
    assert job.params["restarts"] == 4 and job.time_limit == 2.0 and job.memory_limit_mb is None
