"""`harness robots setup` and ROS 2 on loopback: the generated ResetPose service and cmd_vel across processes.

The ROS tests run in a loopback-only network namespace (harness.testing.ros) and
skip with the reason where rclpy, root or the generated package is missing
(failing instead under HARNESS_REQUIRE_ROS=1).
"""

from __future__ import annotations

import os
import socket
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from harness import robots_setup
from harness.errors import HarnessError
from harness.testing import ros
from harness.testing.fixtures import harness, user_error
from harness.testing.ros import Loopback, spawn

ros_loopback = ros.ros_loopback

MANYLINUX_PYTHON = "/opt/python/cp311-cp311/include/python3.11"
MANYLINUX_NUMPY = "/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include"
MANYLINUX = f"{MANYLINUX_PYTHON};{MANYLINUX_NUMPY}"


# --- the setup step, without ROS ---


def test_patch_rewrites_the_wheels_manylinux_include_folders(tmp_path: Path) -> None:
    import sysconfig

    import numpy

    export = tmp_path / "share" / "geometry_msgs" / "cmake" / "export_geometry_msgs__rosidl_generator_pyExport.cmake"
    export.parent.mkdir(parents=True)
    export.write_text(f'  INTERFACE_INCLUDE_DIRECTORIES "{MANYLINUX}"\n')
    other = tmp_path / "share" / "std_msgs" / "cmake" / "plain.cmake"
    other.parent.mkdir(parents=True)
    other.write_text("set(X /usr/include)\n")

    assert robots_setup.patch_include_paths(tmp_path) == 1
    expected = f"{sysconfig.get_paths()['include']};{numpy.get_include()}"
    assert export.read_text() == f'  INTERFACE_INCLUDE_DIRECTORIES "{expected}"\n'
    assert other.read_text() == "set(X /usr/include)\n"
    assert robots_setup.patch_include_paths(tmp_path) == 0  # idempotent
    assert export.read_text() == f'  INTERFACE_INCLUDE_DIRECTORIES "{expected}"\n'


def test_a_missing_wheel_is_one_line_naming_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(robots_setup, "BUILD_WHEELS", ("pytest", "ros-no-such-generators"))
    user_error(
        harness("robots", "setup"),
        f"the ros-no-such-generators wheel is not installed in {sys.prefix}: pip install 'mapf-harness[ros]'",
    )


def test_a_missing_tool_is_one_line_naming_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(robots_setup, "BUILD_WHEELS", ())
    monkeypatch.setenv("PATH", "")
    user_error(
        harness("robots", "setup"),
        "cmake is not on PATH: building irobot_create_msgs needs cmake, ninja and a C/C++ compiler",
    )


def test_setup_refuses_to_install_outside_a_venv() -> None:
    with pytest.raises(HarnessError, match="installs into a virtual environment"):
        robots_setup.setup(prefix=Path(sys.base_prefix))


def test_a_failed_build_names_the_exception_not_cmakes_summary() -> None:
    output = (
        "-- Found geometry_msgs: 5.5.1\n-- Configuring incomplete, errors occurred!\n"
        'Traceback (most recent call last):\n  File "x.py", line 1\n'
        'catkin_pkg.package.InvalidPackage: Error(s) in package "/tmp/p/package.xml":\n'
        "CMake Error at ament_package_xml.cmake:95 (message):\n"
    )
    assert robots_setup._last_error(output).startswith("catkin_pkg.package.InvalidPackage: Error(s) in package")
    compiler = "[1/9] Building C object x.o\nFAILED: x.o\n/tmp/x.c:3:10: fatal error: Python.h: No such file\n"
    assert robots_setup._last_error(compiler) == "/tmp/x.c:3:10: fatal error: Python.h: No such file"


def test_setup_again_finds_the_package_installed() -> None:
    ros.require_ros("irobot_create_msgs")
    result = harness("robots", "setup")
    assert result.exit_code == 0, result.output
    assert result.stdout == f"irobot_create_msgs (ResetPose, EStop) already installed in {sys.prefix}\n"


# --- bodies run inside the namespace (module level: each is its own process) ---


def namespace_facts() -> dict[str, Any]:
    return {
        "interfaces": [name for _, name in socket.if_nameindex()],
        "domain": os.environ["ROS_DOMAIN_ID"],
        "range": os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"],
    }


def reset_pose_server() -> dict[str, float]:
    """Serves one /robot1/reset_pose call; returns the pose it was asked for."""
    import rclpy
    from irobot_create_msgs.srv import ResetPose

    rclpy.init()
    node = rclpy.create_node("create3", namespace="robot1")
    asked: dict[str, float] = {}

    def reset(request: Any, response: Any) -> Any:
        asked.update(x=request.pose.position.x, y=request.pose.position.y, w=request.pose.orientation.w)
        return response

    node.create_service(ResetPose, "reset_pose", reset)
    while not asked:
        rclpy.spin_once(node, timeout_sec=0.1)
    for _ in range(5):  # let the response go out before the node goes away
        rclpy.spin_once(node, timeout_sec=0.05)
    node.destroy_node()
    rclpy.shutdown()
    return asked


def reset_pose_client(x: float, y: float) -> str:
    """Calls /robot1/reset_pose with (x, y); returns the response's type name."""
    import rclpy
    from irobot_create_msgs.srv import ResetPose

    rclpy.init()
    node = rclpy.create_node("executor")
    client = node.create_client(ResetPose, "/robot1/reset_pose")
    if not client.wait_for_service(timeout_sec=60.0):
        raise RuntimeError("/robot1/reset_pose never appeared")
    request = ResetPose.Request()
    request.pose.position.x, request.pose.position.y = x, y
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=60.0)
    response = future.result()
    node.destroy_node()
    rclpy.shutdown()
    return type(response).__qualname__


def reset_pose_round_trip(x: float, y: float) -> dict[str, Any]:
    server = spawn(reset_pose_server)
    client = spawn(reset_pose_client, x, y)
    return {"client": client.result(), "server": server.result(), **namespace_facts()}


def cmd_vel_subscriber() -> dict[str, Any]:
    """Waits for one Twist on /robot1/cmd_vel; returns it and the topic it came on."""
    import rclpy
    from geometry_msgs.msg import Twist

    rclpy.init()
    node = rclpy.create_node("create3", namespace="robot1")
    got: list[Any] = []
    subscription = node.create_subscription(Twist, "cmd_vel", got.append, 10)
    while not got:
        rclpy.spin_once(node, timeout_sec=0.1)
    topic = subscription.topic_name
    node.destroy_node()
    rclpy.shutdown()
    return {"topic": topic, "linear_x": got[0].linear.x, "angular_z": got[0].angular.z}


def cmd_vel_publisher(linear: float, angular: float) -> None:
    """Publishes the Twist at 20 Hz until stopped (at most 60 s)."""
    import rclpy
    from geometry_msgs.msg import Twist

    rclpy.init()
    node = rclpy.create_node("executor")
    publisher = node.create_publisher(Twist, "/robot1/cmd_vel", 10)
    twist = Twist()
    twist.linear.x, twist.angular.z = linear, angular
    for _ in range(1200):
        publisher.publish(twist)
        time.sleep(0.05)


def cmd_vel_round_trip(linear: float, angular: float) -> dict[str, Any]:
    subscriber = spawn(cmd_vel_subscriber)
    spawn(cmd_vel_publisher, linear, angular)
    return subscriber.result()


# --- the ROS tests ---


def test_the_namespace_has_only_loopback_and_the_random_domain(ros_loopback: Loopback) -> None:
    facts = ros_loopback.run(namespace_facts)
    assert facts == {"interfaces": ["lo"], "domain": str(ros_loopback.domain_id), "range": "LOCALHOST"}
    assert 1 <= ros_loopback.domain_id <= 101


def test_reset_pose_is_served_across_processes(ros_loopback: Loopback) -> None:
    ros.require_ros("irobot_create_msgs")
    outcome = ros_loopback.run(reset_pose_round_trip, 1.35, -0.9)
    assert outcome["server"] == {"x": 1.35, "y": -0.9, "w": 1.0}
    assert outcome["client"] == "ResetPose_Response"
    assert outcome["interfaces"] == ["lo"]


def test_twist_on_robot1_cmd_vel_reaches_another_process(ros_loopback: Loopback) -> None:
    outcome = ros_loopback.run(cmd_vel_round_trip, 0.306, -1.9)
    assert outcome == {"topic": "/robot1/cmd_vel", "linear_x": 0.306, "angular_z": -1.9}


def test_without_rclpy_ros_tests_skip_with_the_reason(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(ros.importlib.util, "find_spec", lambda name: None)
    monkeypatch.delenv(ros.REQUIRE, raising=False)
    with pytest.raises(pytest.skip.Exception, match=r"rclpy is not installed: pip install 'mapf-harness\[ros\]'"):
        ros.require_ros()


def test_without_rclpy_ros_tests_fail_where_ros_is_required(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(ros.importlib.util, "find_spec", lambda name: None)
    monkeypatch.setenv(ros.REQUIRE, "1")
    with pytest.raises(pytest.fail.Exception, match="HARNESS_REQUIRE_ROS=1 but rclpy is not installed"):
        ros.require_ros()


def test_without_the_generated_package_the_reason_names_the_setup_step(monkeypatch: pytest.MonkeyPatch) -> None:
    real = ros.importlib.util.find_spec
    monkeypatch.setattr(
        ros.importlib.util, "find_spec", lambda name: None if name == "irobot_create_msgs" else real(name)
    )
    monkeypatch.delenv(ros.REQUIRE, raising=False)
    if real("rclpy") is None:
        pytest.skip("rclpy is not installed: the reason is about rclpy first")
    with pytest.raises(pytest.skip.Exception, match="irobot_create_msgs is not installed: run harness robots setup"):
        ros.require_ros("irobot_create_msgs")


def sleep_forever() -> None:
    time.sleep(600)


def hang(pid_file: str) -> None:
    """Spawns a sleeper, records its pid, then never returns."""
    Path(pid_file).write_text(str(spawn(sleep_forever).process.pid))
    time.sleep(600)


def test_a_hung_body_is_reported_and_killed_with_what_it_spawned(ros_loopback: Loopback, tmp_path: Path) -> None:
    pid_file = tmp_path / "sleeper.pid"
    with pytest.raises(AssertionError, match="hang still running after 15 s"):
        ros_loopback.run(hang, str(pid_file), timeout=15)  # room for a loaded machine to start the sleeper
    stat = Path(f"/proc/{pid_file.read_text()}/stat")
    give_up = time.monotonic() + 5  # killed already; the kernel may take a moment to end it
    while stat.exists() and stat.read_text().rsplit(")", 1)[1].split()[0] != "Z" and time.monotonic() < give_up:
        time.sleep(0.05)
    assert not stat.exists() or stat.read_text().rsplit(")", 1)[1].split()[0] == "Z"
