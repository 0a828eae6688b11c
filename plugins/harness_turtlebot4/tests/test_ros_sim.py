"""``sim = "ros"``: the lockstep over real ROS 2 nodes (one simulated robot each) on a simulated clock.

Everything runs in a loopback-only network namespace with a random domain
(harness.testing.ros); the tests skip with the reason where rclpy, root or
irobot_create_msgs is missing (failing instead under HARNESS_REQUIRE_ROS=1).
The plan is the hand-made 5-robot 6x6 plan of test_turtlebot4 (makespan 6).
Tolerances for the two simulators' agreement, noise and slip off: final poses
within 2 cm and 2 degrees, each step's time within 10 %.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import pytest

from harness.testing import ros
from harness.testing.ros import Loopback

ros_loopback = ros.ros_loopback

POSITION_M, HEADING_DEG, STEP_TIME = 0.02, 2.0, 0.10
CELL = 0.45


def _execute(sim: str, **given: Any) -> dict[str, Any]:
    sys.path.insert(0, str(Path(__file__).parent))
    from test_turtlebot4 import INST, PLAN

    from harness_turtlebot4 import TurtleBot4

    options = TurtleBot4.options({"sim": sim, "noise": 0.0, "slip": 0.0, **given})
    report = TurtleBot4().execute(INST, PLAN, options)
    return {"completed": report.completed, "messages": report.messages, "trace": report.trace, **report.details}


def both_simulators() -> dict[str, Any]:
    """The same plan on the kinematic and the ROS simulator (a test body, in the namespace)."""
    return {"kinematic": _execute("kinematic"), "ros": _execute("ros")}


def faults() -> dict[str, Any]:
    """Each injectable fault, one run each, on the ROS simulator."""
    return {
        "silent": _execute("ros", faults="silent:1@1"),
        "crash": _execute("ros", faults="crash:2@1"),
        "drift": _execute("ros", faults="drift:3@2"),
        "loss": _execute("ros", faults="loss:0@2"),
    }


def execute_on_ros() -> dict[str, Any]:
    """A 20-step plan on the ROS simulator, in a process of its own (a body for ``ros.spawn``): robot
    ``i`` walks row ``i`` of an open 6x6 grid from column 0 to 5 and back, twice."""
    from harness.testing import grid, instance
    from harness_turtlebot4 import TurtleBot4

    columns = [0, 1, 2, 3, 4, 5, 4, 3, 2, 1, 0, 1, 2, 3, 4, 5, 4, 3, 2, 1, 0]
    paths = [[(row, col) for col in columns] for row in range(5)]
    inst = instance(grid(*["......"] * 6), [p[0] for p in paths], [p[-1] for p in paths])
    report = TurtleBot4().execute(inst, paths, TurtleBot4.options({"sim": "ros", "noise": 0.0, "slip": 0.0}))
    return {"completed": report.completed, "messages": report.messages, "trace": report.trace, **report.details}


def interrupted() -> dict[str, Any]:
    """Ctrl-C (SIGINT) to the process running the executor, once every robot was heard at one step
    of the 20 (the listener is up before the executor starts; a long plan leaves seconds to stop)."""
    import os
    import signal
    import time

    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String

    from harness_turtlebot4.ros_sim import SYNC_TOPIC, parse_sync, sync_qos

    context = Context()
    rclpy.init(context=context)
    node = Node("listener", context=context)
    heard: set[str] = set()
    node.create_subscription(String, SYNC_TOPIC, lambda m: heard.add(m.data), sync_qos(5))
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    child = ros.spawn(execute_on_ros)
    began = time.monotonic()

    def a_whole_step() -> bool:  # every robot heard at one step: the lockstep is running
        steps = [parse_sync(text) for text in heard]
        return any(sum(1 for p in steps if p and p[1] == k) == 5 for k in range(1, 20))

    while not a_whole_step() and time.monotonic() - began < 60:
        executor.spin_once(timeout_sec=0.01)
    os.kill(child.process.pid, signal.SIGINT)
    executor.shutdown()
    context.try_shutdown()
    steps = sorted({parsed[1] for text in heard if (parsed := parse_sync(text))})
    return {"report": child.result(60), "heard_steps": steps}


def lab_problem_on_the_cli() -> dict[str, Any]:
    """``harness execute`` planning lab problem 1 (five robots) and executing it on both simulators."""
    import json
    import os
    import tempfile

    from harness.testing.fixtures import harness

    os.environ["HARNESS_DATA_DIR"] = work = tempfile.mkdtemp()
    plan = ("--solver", "icmapf", "--dataset", "lab", "--scen", "1", "--agents", "5", "--executor", "turtlebot4")
    reports = {}
    for sim in ("kinematic", "ros"):  # stored in the temporary folder, not the checkout's results/
        done = harness("execute", *plan, "--sim", sim, "--out", os.path.join(work, "runs.db"), "--json")
        assert done.exit_code == 0, done.output
        reports[sim] = json.loads(done.stdout)
    return reports


@pytest.fixture
def loopback(ros_loopback: Loopback) -> Loopback:
    ros.require_ros("irobot_create_msgs")
    return ros_loopback


def _plan() -> list[list[tuple[int, int]]]:
    sys.path.insert(0, str(Path(__file__).parent))
    from test_turtlebot4 import PLAN

    return PLAN


def _world(truth: list[float], start: tuple[int, int]) -> tuple[float, float]:
    """A simulated robot's true pose (its reset frame: its start cell, heading 0) in the world frame."""
    return start[1] * CELL + truth[0], -start[0] * CELL + truth[1]


def test_ros_and_kinematic_agree_and_count_one_message_per_robot_per_step(loopback: Loopback) -> None:
    runs = loopback.run(both_simulators, timeout=90)
    plan = _plan()
    kin, ros_run = runs["kinematic"], runs["ros"]
    assert ros_run["completed"] and ros_run["status"] == "completed" and not ros_run["faults"]
    assert ros_run["execution_messages"] == ros_run["messages"] == 5 * 6  # robots x makespan
    assert ros_run["trace"][-1] == [list(p[-1]) for p in plan]
    for k, r in zip(kin["final_poses"], ros_run["final_poses"]):
        assert math.hypot(k[0] - r[0], k[1] - r[1]) <= POSITION_M
        assert abs((k[2] - r[2] + 180) % 360 - 180) <= HEADING_DEG
    assert len(kin["step_times_s"]) == len(ros_run["step_times_s"]) == 6
    for k, r in zip(kin["step_times_s"], ros_run["step_times_s"]):
        assert abs(r - k) <= STEP_TIME * k
    # the simulated robots' own ground truth, independent of the executor's odometry: on the goal cells
    for robot, path in zip(ros_run["simulated_robots"], plan):
        x, y = _world(robot["truth"], path[0])
        assert math.hypot(x - path[-1][1] * CELL, y + path[-1][0] * CELL) <= POSITION_M
        assert robot["last_command"] == [0.0, 0.0]


def test_lab_problem_executes_with_robots_times_makespan_messages(loopback: Loopback) -> None:
    reports = loopback.run(lab_problem_on_the_cli, timeout=90)
    kin, ros_run = reports["kinematic"], reports["ros"]
    assert ros_run["status"] == "completed" and ros_run["faults"] == []
    assert ros_run["robots"] == 5 and ros_run["makespan"] == kin["makespan"] > 0
    assert ros_run["execution_messages"] == 5 * ros_run["makespan"] == kin["execution_messages"]
    assert abs(ros_run["execution_time_s"] - kin["execution_time_s"]) <= STEP_TIME * kin["execution_time_s"]


def test_a_fault_ends_with_zero_velocity_received_by_every_live_robot(loopback: Loopback) -> None:
    runs = loopback.run(faults, timeout=150)
    for kind, robot, step in (("silent", 1, 1), ("crash", 2, 1), ("drift", 3, 2), ("loss", 0, 2)):
        run = runs[kind]
        assert not run["completed"] and run["status"] == "fault"
        assert [(f["robot"], f["step"]) for f in run["faults"]] == [(robot, step)]
        assert run["faults"][0]["kind"] in (kind, "silent")  # a crashed node may be seen silent first
        sims = run["simulated_robots"]
        assert sims[robot]["faults"] == ([kind] if kind != "loss" else [])  # loss is the host's message
        heard_nothing_after = {"silent", "crash"}
        stopped = [s for r, s in enumerate(sims) if not (r == robot and kind in heard_nothing_after)]
        assert len(stopped) == (4 if kind in heard_nothing_after else 5)
        assert all(s["last_command"] == [0.0, 0.0] for s in stopped)
        assert len(run["trace"]) == step  # steps 0 .. step - 1: the faulted step never completed
        assert 5 * (step - 1) <= run["execution_messages"] <= 5 * step


def test_ctrl_c_stops_every_robot_with_a_zero_command(loopback: Loopback) -> None:
    got = loopback.run(interrupted, timeout=150)
    run = got["report"]
    assert got["heard_steps"] and min(got["heard_steps"]) < 20
    assert not run["completed"] and run["status"] == "fault"
    [fault] = run["faults"]
    assert fault["kind"] == "interrupt" and fault["step"] >= 1
    assert len(run["trace"]) - 1 < 20  # stopped before the plan's end
    assert len(run["simulated_robots"]) == 5
    assert all(s["last_command"] == [0.0, 0.0] for s in run["simulated_robots"])


@pytest.mark.parametrize("missing", ["rclpy", "irobot_create_msgs"])
def test_sim_ros_without_ros_is_one_line_saying_what_to_install(missing: str, monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    from harness.testing.fixtures import harness, user_error

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == missing else find_spec(name, *a))
    user_error(
        harness("execute", "--executor", "turtlebot4", "--sim", "ros"),
        f"--sim ros needs {missing}, which is not installed: "
        "pip install 'mapf-harness[ros]', then run harness robots setup",
    )
