"""``harness execute``: one plan (stored, from a file, or planned now) carried out
by an executor, reported as the paper's hardware tables, stored with its run."""

from __future__ import annotations

import importlib.util

import json
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest

from harness import ExecutionReport, Executor, Instance, Parameter, hookimpl, plugins
from harness.model import Path as AgentPath
from harness.results.store import ResultStore, unpack_ledger, unpack_paths
from harness.testing.fixtures import harness, run_into, user_error

LAB = Path(__file__).resolve().parent.parent / "datasets" / "lab"
KEYS = {
    "robots",
    "makespan",
    "planning_messages",
    "information_units",
    "execution_messages",
    "execution_time_s",
    "position_error_cm",
    "heading_error_deg",
    "status",
    "faults",
}
#: What a bare --live says: ROS 2 first (this machine may not have it), then the lab flag.
LIVE_REFUSED = (
    "--live moves real robots: add --i-am-in-the-lab to say you are with them"
    if importlib.util.find_spec("rclpy") is not None
    else "--live needs rclpy, which is not installed: pip install 'mapf-harness[ros]', then run harness robots setup"
)

DRY = ("--executor", "dry-run", "--sim", "kinematic")


class Stalling(Executor):
    """Stops at step 1 with robot 0 silent, as a robot that stops acknowledging does."""

    name = "stalling"
    parameters = {"faults": Parameter("", "KIND:ROBOT@STEP, comma separated")}

    def execute(self, instance: Instance, paths: Sequence[AgentPath], options: dict[str, Any]) -> ExecutionReport:
        fault = {"kind": "silent", "robot": 0, "step": 1, "poses": [list(p[0]) for p in paths]}
        details = {"faults": [fault], "status": "fault", "execution_messages": len(paths), "given": options["faults"]}
        return ExecutionReport(False, 1, len(paths), [[p[0] for p in paths]], ["robot 0 silent"], details)


class _Registers:
    @hookimpl
    def register_executors(self, register: Callable[[type[Executor]], None]) -> None:
        register(Stalling)


@pytest.fixture
def stalling() -> Iterator[None]:
    plugins.register_plugin(_Registers(), "stalling-test")
    yield
    plugins.unregister_plugin("stalling-test")


@pytest.fixture
def stored(tmp_path: Path) -> Path:
    out = tmp_path / "lab.db"
    run_into(out, ("icmapf",), "--dataset", "lab", "--scen", "1,3", "--agents", "5")
    return out


def _report(result: Any) -> dict[str, Any]:
    assert result.exit_code == 0, result.output
    report: dict[str, Any] = json.loads(result.stdout)
    return report


def _run(out: Path, run_id: int) -> tuple[list[AgentPath], Any]:
    with ResultStore(out, readonly=True) as store:
        row = store.run(run_id)
        assert row is not None
        return unpack_paths(row["solution"]) or [], unpack_ledger(row["ledger"])


def test_stored_run_is_reported_as_the_hardware_tables(stored: Path) -> None:
    report = _report(harness("execute", str(stored), "--run", "2", *DRY, "--json"))
    assert set(report) == KEYS
    paths, ledger = _run(stored, 2)
    makespan = max(len(p) for p in paths) - 1  # the stored paths end once every robot rests
    assert report["robots"] == 5 and report["makespan"] == makespan
    assert report["planning_messages"] == len(list(ledger)) and report["information_units"] == ledger.information_units
    assert report["execution_messages"] == 3 * 5 * makespan  # dry-run: a command and two acks per robot-step
    assert report["status"] == "completed" and report["faults"] == []
    assert report["execution_time_s"] is None  # dry-run has no clock


def test_the_report_is_stored_with_its_run(stored: Path) -> None:
    report = _report(harness("execute", str(stored), "--run", "1", *DRY, "--json"))
    with ResultStore(stored, readonly=True) as store:
        [execution] = store.executions()
        assert store.executions(2) == []
    assert execution["run_id"] == 1 and execution["executor"] == "dry-run"
    assert execution["report"] == report and execution["options"] == {"initial_heading": 0}


def test_tables_are_printed_without_json(stored: Path) -> None:
    done = harness("execute", str(stored), "--run", "1", *DRY)
    assert done.exit_code == 0, done.output
    for heading in ("plan. msgs", "IU", "exec. msgs", "exec. time (s)", "MS", "pos. err. (cm)", "head. err."):
        assert heading in done.stdout
    assert "Executing lab-6x6 random-1 n=5 on dry-run" in done.stderr


def test_solution_file_is_executed_without_a_ledger(tmp_path: Path) -> None:
    solution = tmp_path / "plan.txt"  # two robots of lab problem 3 walk their rows; the rest stay
    solution.write_text("0:(0,2),(5,2),(0,3)\n1:(1,2),(4,2),(0,3)\n")
    scen = tmp_path / "three.scen"
    rows = ["version 1", "0\tlab-6x6.map\t6\t6\t0\t2\t1\t2\t1", "0\tlab-6x6.map\t6\t6\t5\t2\t4\t2\t1"]
    scen.write_text("\n".join([*rows, "0\tlab-6x6.map\t6\t6\t0\t3\t0\t3\t0"]) + "\n")
    args = ("--map", str(LAB / "lab-6x6.map"), "--scen", str(scen), "--agents", "3")
    report = _report(harness("execute", "--solution", str(solution), *args, *DRY, "--json"))
    assert report["robots"] == 3 and report["makespan"] == 1
    assert report["planning_messages"] is None and report["information_units"] is None
    assert report["execution_messages"] == 9


def test_invalid_solution_file_moves_nothing(tmp_path: Path) -> None:
    solution = tmp_path / "plan.txt"
    solution.write_text("0:(0,2),(1,2)\n1:(1,2),(0,2)\n")  # the two robots swap: a collision
    scen = tmp_path / "two.scen"
    scen.write_text("version 1\n0\tlab-6x6.map\t6\t6\t0\t2\t1\t2\t1\n0\tlab-6x6.map\t6\t6\t1\t2\t0\t2\t1\n")
    args = ("--map", str(LAB / "lab-6x6.map"), "--scen", str(scen), "--agents", "2")
    done = harness("execute", "--solution", str(solution), *args, *DRY)
    user_error(done, f"{solution}: not a valid plan (", prefix=True)


def test_fresh_plan_is_stored_then_executed(tmp_path: Path) -> None:
    out = tmp_path / "fresh.db"
    planning = ("--solver", "icmapf", "--dataset", "lab", "--scen", "4", "--out", str(out))
    report = _report(harness("execute", *planning, *DRY, "--json"))
    with ResultStore(out, readonly=True) as store:
        [row] = list(store.runs())
        [execution] = store.executions(int(row["id"]))
    assert (row["scen"], row["agents"], row["status"]) == (4, 5, "solved")
    assert execution["report"] == report and report["makespan"] == row["makespan"]


def test_fault_ends_with_exit_1_after_the_report(stored: Path, stalling: None) -> None:
    done = harness("execute", str(stored), "--run", "1", "--executor", "stalling", "--sim", "kinematic")
    assert done.exit_code == 1, done.output
    assert '"kind": "silent"' in done.stdout and "fault" in done.stdout and "Traceback" not in done.stderr
    args = ("--executor", "stalling", "--sim", "kinematic", "--fault", "silent:0@1", "--fault", "loss:2@3", "--json")
    done = harness("execute", str(stored), "--run", "1", *args)
    assert done.exit_code == 1 and json.loads(done.stdout)["status"] == "fault"
    with ResultStore(stored, readonly=True) as store:
        options = [e["options"] for e in store.executions(1)]
    assert options == [{"faults": ""}, {"faults": "silent:0@1,loss:2@3"}]


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (DRY, "give one plan to execute: RESULTS --run ID, --solution FILE or --solver NAME (got none)"),
        (
            ("--solution", "x.txt", "--solver", "icmapf", *DRY),
            "give one plan to execute: RESULTS --run ID, --solution FILE or --solver NAME "
            "(got --solution and --solver)",
        ),
        (("--executor", "dry-run"), "give exactly one of --sim kinematic, --sim ros or --live"),
        (
            ("--executor", "dry-run", "--sim", "kinematic", "--live"),
            "give exactly one of --sim kinematic, --sim ros or --live",
        ),
        (("--live",), LIVE_REFUSED),
        (("--fault", "silent-2", *DRY), "--fault 'silent-2': expected KIND:ROBOT@STEP, such as silent:2@5"),
        (("--fault", "silent:2@5", *DRY), "--fault: executor dry-run takes no faults"),
        (("--executor-param", "speed=3", *DRY), "executor dry-run: unknown parameter 'speed' (known: initial_heading)"),
        (("--solution", "x.txt", *DRY), "--solution needs --map FILE, --scen FILE and --agents N"),
        (("--run", "1", *DRY), "give RESULTS and --run ID together to execute a stored run"),
        (
            ("--solution", "x.txt", "--distributed", *DRY),
            "--distributed plans now: give --solver icmapf (a stored run or solution is planned already)",
        ),
        (
            ("--solver", "pp", "--distributed", *DRY),
            "--distributed: pp has no ROS 2 transport for its agents (icmapf has)",
        ),
        (
            ("--solver", "icmapf", "--distributed", "--param", "transport=in-process", *DRY),
            "--distributed plans with transport=ros, not --param transport=in-process",
        ),
    ],
)
def test_one_line_errors(args: tuple[str, ...], line: str) -> None:
    user_error(harness("execute", *args), line)


def test_distributed_without_rclpy_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "rclpy" else find_spec(name, *a))
    user_error(
        harness("execute", "--solver", "icmapf", "--distributed", *DRY),
        "--distributed needs rclpy, which is not installed: "
        "pip install 'mapf-harness[ros]', then run harness robots setup",
    )


def test_unknown_executor_and_bad_option_value(stored: Path) -> None:
    done = harness("execute", str(stored), "--run", "1", "--executor", "nope", "--sim", "kinematic")
    user_error(done, "unknown executor 'nope'", prefix=True)
    done = harness("execute", str(stored), "--run", "1", *DRY, "--executor-param", "initial_heading=45")
    user_error(done, "--executor-param initial_heading=45: expected one of 0, 90, 180, 270")
    done = harness("execute", str(stored), "--run", "1", *DRY, "--executor-param", "initial_heading")
    user_error(done, "--executor-param 'initial_heading': expected KEY=VALUE")


def test_stored_run_without_a_solution(tmp_path: Path) -> None:
    out = tmp_path / "unsolved.db"
    limit = ("--time-limit", "0.000001", "--json")  # --json: the summary table of only failed runs fails (NA)
    done = harness("run", "--solver", "icmapf", "--dataset", "lab", "--scen", "1", "--out", str(out), *limit)
    assert done.exit_code == 0, done.output
    with ResultStore(out, readonly=True) as store:
        [row] = list(store.runs())
    assert row["solution"] is None, row["status"]
    done = harness("execute", str(out), "--run", str(row["id"]), *DRY)
    user_error(done, f"{out}: run {row['id']} has no solution to execute (status {row['status']})")
    done = harness("execute", str(out), "--run", "7", *DRY)
    user_error(done, f"--run 7: no run with this id in {out}")
    with ResultStore(out, readonly=True) as store:
        assert store.executions() == []


@pytest.mark.skipif("turtlebot4" not in plugins.EXECUTORS.all(), reason="the turtlebot4 executor is not installed")
def test_live_view_shows_every_robot_and_whom_the_barrier_waits_for() -> None:
    from rich.console import Console

    from harness import Progress, RobotProgress
    from harness.cli.live_view import table

    robots = (
        RobotProgress("robot1", (1, 2), "done", True, 0.9, -0.45, 0.0),
        RobotProgress("robot2", (3, 4), "drive", False, 1.5, -1.35, 90.0),
    )
    console = Console(record=True, width=120)
    console.print(table(Progress(2, 6, 21.5, robots)))
    text = console.export_text()
    assert "step 2/6 · 21.5 s · waiting for robot2" in text
    assert all(name in text for name in ("robot1", "robot2", "drive", "3,4", "-1.350", "90.0"))
    assert Progress(2, 6, 21.5, robots).waiting_for == ("robot2",)


def test_turtlebot4_rehearsal_and_fault(stored: Path) -> None:
    ran = harness("execute", str(stored), "--run", "1", "--sim", "kinematic", "--json")
    report = _report(ran)
    steps = [line for line in ran.stderr.splitlines() if line.startswith("step ")]  # not a terminal: a line per step
    assert [line.split()[1] for line in steps] == [
        f"{k}/{report['makespan']}" for k in range(1, report["makespan"] + 1)
    ]
    assert report["status"] == "completed" and report["execution_messages"] == 5 * report["makespan"]
    assert report["execution_time_s"] > 0 and report["position_error_cm"] >= 0
    done = harness("execute", str(stored), "--run", "1", "--sim", "kinematic", "--fault", "silent:1@2", "--json")
    assert done.exit_code == 1, done.output
    faulted = json.loads(done.stdout)
    assert faulted["status"] == "fault" and [f["robot"] for f in faulted["faults"]] == [1]
