"""``harness execute --live`` and ``--print-discovery-config``.

The live runs go to the simulated robots of ``ros_sim`` started on their own
as stand-ins for the real ones (the executor starts no simulator with
``--live``), inside a loopback-only network namespace with a random domain
(harness.testing.ros); they skip with the reason where rclpy, root or
irobot_create_msgs is missing. The plan is lab problem 1 with five robots.
"""

from __future__ import annotations

import json
from typing import Any

import pytest

from harness.testing import ros
from harness.testing.fixtures import harness, user_error
from harness.testing.ros import Loopback

ros_loopback = ros.ros_loopback

NAMES = "robot1 robot2 robot3 robot4 robot5"
PLAN = ("--solver", "icmapf", "--dataset", "lab", "--scen", "1", "--agents", "5", "--executor", "turtlebot4")
LIVE = ("--live", "--i-am-in-the-lab")


def _live_against(stand_ins: int, *args: str) -> dict[str, Any]:
    """``harness execute PLAN ARGS`` with ``stand_ins`` simulated robots running; its result and theirs."""
    import os
    import tempfile

    from harness_turtlebot4 import TurtleBot4
    from harness_turtlebot4.ros_link import SimProcess

    os.environ["HARNESS_DATA_DIR"] = tempfile.mkdtemp()
    out = os.path.join(tempfile.mkdtemp(), "runs.db")
    options = TurtleBot4.options({"noise": 0.0, "slip": 0.0})
    robots = SimProcess(stand_ins, options, [])
    try:
        done = harness("execute", *PLAN, "--out", out, *args, "--json")
    finally:
        summary = robots.stop()
    return {"exit_code": done.exit_code, "stdout": done.stdout, "stderr": done.stderr, "robots": summary}


def confirmed_run() -> dict[str, Any]:
    return _live_against(5, *LIVE, "--confirm", NAMES)


def missing_robot() -> dict[str, Any]:
    return _live_against(4, *LIVE, "--confirm", NAMES)


@pytest.fixture
def loopback(ros_loopback: Loopback) -> Loopback:
    ros.require_ros("irobot_create_msgs")
    return ros_loopback


def test_a_confirmed_live_run_completes_with_robots_times_makespan_messages(loopback: Loopback) -> None:
    run = loopback.run(confirmed_run, timeout=120)
    assert run["exit_code"] == 0, run["stderr"]
    report = json.loads(run["stdout"])
    assert report["status"] == "completed" and report["faults"] == []
    assert report["robots"] == 5 and report["makespan"] > 0
    assert report["execution_messages"] == 5 * report["makespan"]
    assert [r["last_command"] for r in run["robots"]] == [[0.0, 0.0]] * 5  # each stopped explicitly
    assert all(r["commands"] > 0 for r in run["robots"])


def test_a_missing_robot_fails_preflight_and_nothing_is_sent(loopback: Loopback) -> None:
    run = loopback.run(missing_robot, timeout=120)
    assert run["exit_code"] == 2 and run["stdout"] == ""
    last = run["stderr"].splitlines()[-1]
    assert last == "Error: --live preflight: /robot5/reset_pose does not answer within 5 s; nothing was sent"
    assert "Traceback" not in run["stderr"]
    assert [r["name"] for r in run["robots"]] == ["robot1", "robot2", "robot3", "robot4"]
    assert [r["commands"] for r in run["robots"]] == [0, 0, 0, 0]


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (("--live",), "--live moves real robots: add --i-am-in-the-lab to say you are with them"),
        ((*LIVE, "--fault", "silent:1@1"), "--fault is for the simulators; --live injects none"),
        (
            (*LIVE, "--confirm", "robot1 robot2 robot3 robot4"),
            f"--live: confirmation 'robot1 robot2 robot3 robot4' does not name the robots '{NAMES}'; nothing moved",
        ),
        (LIVE, f'--live: stdin is not a terminal; give --confirm "{NAMES}" to move the robots'),
    ],
)
def test_live_refuses_without_the_flag_and_the_confirmation(
    data_dir: Any, tmp_path: Any, args: tuple[str, ...], line: str
) -> None:
    ros.require_ros("irobot_create_msgs")  # --live checks that ROS 2 is there before anything else
    user_error(harness("execute", *PLAN, "--out", str(tmp_path / "runs.db"), *args), line)


def test_live_refuses_an_executor_without_robots() -> None:
    user_error(
        harness("execute", "--executor", "dry-run", *LIVE, "--confirm", NAMES),
        "--live: executor dry-run drives no real robots",
    )


def test_discovery_config_for_two_robots_with_a_server_each() -> None:
    done = harness(
        "execute", "--print-discovery-config", "--robots", "2", "--server-ip", "10.0.0.1", "--server-ip", "10.0.0.2"
    )
    assert done.exit_code == 0
    assert done.stdout == (
        "# ROS 2 Discovery Server settings for 2 robots, 2 server(s)\n"
        "# host (runs the executor):\n"
        "export RMW_IMPLEMENTATION=rmw_fastrtps_cpp\n"
        'export ROS_DISCOVERY_SERVER="10.0.0.1:11811;10.0.0.2:11811"\n'
        "# robot1:\n"
        "ROBOT_NAMESPACE=/robot1\n"
        "RMW_IMPLEMENTATION=rmw_fastrtps_cpp\n"
        'ROS_DISCOVERY_SERVER="10.0.0.1:11811"\n'
        "# robot1 runs: fastdds discovery -i 0 -p 11811\n"
        "# robot2:\n"
        "ROBOT_NAMESPACE=/robot2\n"
        "RMW_IMPLEMENTATION=rmw_fastrtps_cpp\n"
        'ROS_DISCOVERY_SERVER=";10.0.0.2:11811"\n'
        "# robot2 runs: fastdds discovery -i 1 -p 11811\n"
    )


def test_discovery_config_for_five_robots_on_one_server() -> None:
    done = harness("execute", "--print-discovery-config", "--robots", "5", "--server-ip", "192.168.1.10")
    assert done.exit_code == 0
    robot = (
        "# robot{n}:\nROBOT_NAMESPACE=/robot{n}\nRMW_IMPLEMENTATION=rmw_fastrtps_cpp\n"
        'ROS_DISCOVERY_SERVER="192.168.1.10:11811"\n'
    )
    assert done.stdout == (
        "# ROS 2 Discovery Server settings for 5 robots, 1 server(s)\n"
        "# host (runs the executor):\n"
        "export RMW_IMPLEMENTATION=rmw_fastrtps_cpp\n"
        'export ROS_DISCOVERY_SERVER="192.168.1.10:11811"\n' + "".join(robot.format(n=n) for n in range(1, 6))
    )


def test_discovery_config_needs_one_server_or_one_per_robot() -> None:
    user_error(
        harness("execute", "--print-discovery-config", "--robots", "5", "--server-ip", "a", "--server-ip", "b"),
        "--server-ip given 2 times: give one (a shared server) or one per robot (5)",
    )
    user_error(harness("execute", "--print-discovery-config"), "--print-discovery-config needs --robots N (1 or more)")


# --- the preflight checks, one by one (no robot needed) ----------------------------------------


def _lab_plan() -> tuple[Any, list[list[tuple[int, int]]]]:
    from harness.testing import grid, instance

    lab = grid(*["......"] * 6, name="lab-6x6")
    paths = [[(r, 0), (r, 1), (r, 2)] for r in range(5)]
    return instance(lab, [p[0] for p in paths], [p[-1] for p in paths]), paths


def test_preflight_refuses_an_invalid_plan_a_map_larger_than_the_arena_and_speeds_over_the_limits() -> None:
    from harness.errors import HarnessError
    from harness.testing import grid, instance
    from harness_turtlebot4 import TurtleBot4
    from harness_turtlebot4.live import check_plan

    inst, paths = _lab_plan()
    options = TurtleBot4.options({})
    check_plan(inst, paths, options)  # the lab plan passes
    clash = [list(paths[0]), list(paths[0])]
    with pytest.raises(HarnessError, match=r"^--live preflight: not a valid plan \(.*\); nothing was sent$"):
        check_plan(instance(inst.grid, [(0, 0), (1, 0)], [(0, 2), (1, 2)]), clash, options)
    wide = grid(*["......."] * 6, name="wide")
    with pytest.raises(HarnessError, match="map wide is 3.15 x 2.70 m at 0.45 m cells, larger than the 2.70 x 2.70 m"):
        check_plan(instance(wide, [p[0] for p in paths], [p[-1] for p in paths]), paths, options)
    with pytest.raises(HarnessError, match="map lab-6x6 is 3.00 x 3.00 m at 0.5 m cells, larger than the 2.70"):
        check_plan(inst, paths, {**options, "cell_size": 0.5})
    with pytest.raises(HarnessError, match="^--live preflight: linear_speed 0.4 exceeds the Create 3's 0.306$"):
        check_plan(inst, paths, {**options, "linear_speed": 0.4})


class _Link:
    def __init__(self, name: str, stamp: float) -> None:
        self.name, self.stamp = name, stamp


class _Fleet:
    """What check_odometry reads: each link's last odometry stamp and the host's clock."""

    def __init__(self, stamps: list[float], now: float) -> None:
        self.links = [_Link(f"robot{r + 1}", s) for r, s in enumerate(stamps)]
        self.clock = now

    def now(self) -> float:
        return self.clock

    def spin(self, wall: float) -> None:
        pass


def test_preflight_refuses_stale_or_missing_odometry(monkeypatch: pytest.MonkeyPatch) -> None:
    from harness.errors import HarnessError
    from harness_turtlebot4 import live

    monkeypatch.setattr(live, "ANSWER_S", 0.05)
    live.check_odometry(_Fleet([9.5, 9.9, 10.0], now=10.0))  # every sample at most 1 s old
    with pytest.raises(HarnessError, match=r"^--live preflight: no odometry within 1 s from robot2, robot3; nothing"):
        live.check_odometry(_Fleet([9.5, 8.0, 0.0], now=10.0))


def test_the_prompt_must_name_the_robots(data_dir: Any, tmp_path: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """At a terminal, without --confirm, the names are asked for; a wrong answer moves nothing."""
    ros.require_ros("irobot_create_msgs")
    from click.testing import CliRunner

    from harness.cli import build, execute

    monkeypatch.setattr(execute, "_interactive", lambda: True)
    args = [*PLAN, "--out", str(tmp_path / "runs.db"), *LIVE]
    done = CliRunner().invoke(build(), ["execute", *args], input="robot1 robot2\n", catch_exceptions=False)
    assert "Type the robots' names to move them (robot1 robot2 robot3 robot4 robot5)" in done.output
    assert done.exit_code == 2 and "Traceback" not in done.output
    wrong = f"Error: --live: confirmation 'robot1 robot2' does not name the robots '{NAMES}'; nothing moved"
    assert done.stderr.splitlines()[-1] == wrong
