"""Property-based tests of the command line's numeric and list options.

``harness run`` on the shipped ``builtin`` dataset (and ``harness validate``),
driven in this process, with one option set to a generated value, almost
always a wrong one: each invocation either succeeds or ends with exit 2, one
``Error:`` line and no traceback, before anything is written (the results
file does not exist). click's own usage errors (a value that is no integer at
all) exit 2 with one ``Error:`` line too, and are accepted. ``parse_list``,
behind ``--agents`` and ``--scen``, refuses a range too long to build before
building it.
"""

from __future__ import annotations

import json
import uuid
from pathlib import Path
from typing import Any

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from harness.errors import HarnessError
from harness.selection import MAX_VALUE, MAX_VALUES, parse_list
from harness.testing.fixtures import harness

# Wrong values fail in milliseconds; the few valid ones run a solver on a 6x6 map.
FUZZ = settings(max_examples=120, deadline=None, database=None)

BASE = {
    "--solver": "pp",
    "--dataset": "builtin",
    "--agents": "2",
    "--instances": "1",
    "--time-limit": "2",
    "--memory-limit": "0",
}

huge = st.sampled_from(["10000000000", "9" * 30, "9" * 5000, str(2**63), str(2**64), "1e308", "1e309"])
junk = st.one_of(
    st.sampled_from(["", " ", "x", "nan", "NaN", "inf", "-inf", "1.5", "0x10", "1_0", "٣", "--", "-", "+"]),
    st.text(max_size=8),
)
negative = st.integers(-(10**30), -1).map(str)
LISTS = ["1:10000000000", "10:1", "0", "-5", "1:5:0", "1:5:-1", "1,,2", "1:2:3:4", ":", "1:", ":5", "1:100000", "0:0"]
list_value = st.one_of(st.sampled_from(LISTS), huge, junk, negative)
number = st.one_of(huge, junk, negative, st.sampled_from(["0", "-0", "0.0", "-0.0", "1e-320"]))
PARAMS = [
    "", "=", "=x", "x", "restarts=-1", "restarts=many", "restarts=1e999", "restarts=" + "9" * 30, "order=",
    "order=\nrandom", "colour=red", "a=b=c", " =1", "restarts= ", "restarts=nan",
]  # fmt: skip


def run(folder: Path, options: dict[str, str | None]) -> Any:
    """``harness run --json`` with ``BASE`` changed by ``options`` (None: left out), into a fresh results file."""
    args = {**BASE, **options}
    out = folder / f"{uuid.uuid4().hex}.db"
    given = [part for option, value in args.items() if value is not None for part in (option, value)]
    result = harness("run", *given, "--out", str(out), "--json")
    check(result, out)
    return result


def check(result: Any, out: Path) -> None:
    """Success, or exit 2 with exactly one ``Error:`` line as the last line, no traceback and nothing written."""
    assert "Traceback" not in result.output, result.output
    assert result.exit_code in (0, 2), (result.exit_code, result.output)
    if result.exit_code == 2:
        errors = [line for line in result.stderr.splitlines() if line.startswith("Error:")]
        assert len(errors) == 1 and result.stderr.splitlines()[-1] == errors[0], result.stderr
        assert not out.exists(), f"{out} written by a refused command: {errors[0]}"
        assert result.stdout == ""


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz-cli")


@FUZZ
@given(list_value)
@example("1:10000000000")
@example("10:1")
@example("1:5:0")
@example("-5")
@example("0")
def test_agents(scratch: Path, value: str) -> None:
    run(scratch, {"--agents": value})


@FUZZ
@given(list_value)
@example("1:10000000000")
def test_scen(scratch: Path, value: str) -> None:
    # Without --instances, --scen is the instance source (and the builtin maps have no scenario files).
    run(scratch, {"--instances": None, "--scen": value})


@FUZZ
@given(number)
@example("nan")
@example("inf")
@example("-1")
@example("0")
@example("1e308")
def test_time_limit(scratch: Path, value: str) -> None:
    run(scratch, {"--time-limit": value})


@FUZZ
@given(number)
@example("-1")
@example(str(2**64))
@example("9" * 30)
def test_seed(scratch: Path, value: str) -> None:
    run(scratch, {"--seed": value})


@FUZZ
@given(number)
@example("-1")
@example("9" * 30)
@example(str(2**63))
def test_memory_limit(scratch: Path, value: str) -> None:
    run(scratch, {"--memory-limit": value})


@FUZZ
@given(number)
@example("0")
@example("-1")
@example("10000000000")
def test_instances(scratch: Path, value: str) -> None:
    run(scratch, {"--instances": value})


@FUZZ
@given(st.one_of(st.sampled_from(PARAMS), st.text(max_size=12), st.tuples(junk, junk).map("=".join)))
@example("restarts=1\r2")  # a carriage return in the value must not break the line
@example("order=a\x1cb")
def test_param(scratch: Path, value: str) -> None:
    run(scratch, {"--param": value})


@pytest.mark.parametrize(
    "options, runs",
    [
        ({"--agents": "2:4:2"}, 2),
        ({"--agents": "3", "--instances": "2", "--seed": "7"}, 2),
        ({"--agents": "2", "--time-limit": "0.5", "--memory-limit": "2048", "--param": "restarts=1"}, 1),
    ],
)
def test_valid_options_run(tmp_path: Path, options: dict[str, str | None], runs: int) -> None:
    result = run(tmp_path, options)
    assert result.exit_code == 0, result.output
    assert len([json.loads(line) for line in result.stdout.splitlines()]) == runs


@pytest.fixture(scope="module")
def corridor(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 5x2 map, a one-row scenario and its solution (agent 0 walks along the top row)."""
    folder = tmp_path_factory.mktemp("validate")
    (folder / "c.map").write_text("type octile\nheight 2\nwidth 5\nmap\n.....\n@@.@@\n")
    (folder / "c.scen").write_text("version 1\n0\tc.map\t5\t2\t0\t0\t4\t0\t4\n")
    (folder / "s.txt").write_text("".join(f"{t}:({t},0),\n" for t in range(5)))
    return folder


@FUZZ
@given(st.one_of(number, st.sampled_from(["1", "2"])))
@example("0")
@example("-1")
@example("9" * 30)
def test_validate_agents(corridor: Path, value: str) -> None:
    files = {"--map": "c.map", "--scen": "c.scen", "--solution": "s.txt"}
    args = [part for option, name in files.items() for part in (option, str(corridor / name))]
    result = harness("validate", *args, "--agents", value)
    check(result, corridor / "never-written")
    assert result.exit_code in ((0,) if value == "1" else (2,)), result.output
    if value == "1":
        assert result.stdout == "valid: 1 agents, makespan 4, sum of costs 4\n"


@pytest.mark.parametrize(
    "text, values",
    [("10,20,30", [10, 20, 30]), ("10:30:10", [10, 20, 30]), ("1:3", [1, 2, 3]), (" 2 : 4 ", [2, 3, 4]), ("5:5", [5])],
)
def test_lists_expand_with_the_stop_included(text: str, values: list[int]) -> None:
    assert parse_list("--agents", text) == values


@pytest.mark.parametrize(
    "text, problem",
    [
        ("1:10000000000", f"values must be at most {MAX_VALUE}"),
        ("1:10000,20000:30000", f"more than {MAX_VALUES} values"),
        ("10:1", "expected a list like 10,20,30 or 10:100:10 (a range's stop must not be below its start)"),
        ("1:5:0", "expected a list like 10,20,30 or 10:100:10 (a range's step must be at least 1)"),
        ("-5", "values must not be negative"),
        ("-10000000000:5", "values must not be negative"),
        ("1:2:3:4", "expected a list like 10,20,30 or 10:100:10"),
        ("9" * 5000, "expected a list like 10,20,30 or 10:100:10"),
        ("1,,2", "expected a list like 10,20,30 or 10:100:10"),
    ],
)
def test_a_list_too_long_or_malformed_is_refused_before_it_is_built(text: str, problem: str) -> None:
    with pytest.raises(HarnessError) as caught:
        parse_list("--agents", text)
    assert str(caught.value) == f"--agents {text!r}: {problem}"
