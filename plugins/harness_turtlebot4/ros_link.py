"""The executor's end of ROS 2: one ``RobotLink`` per robot over rclpy, and the fleet's clock.

One host node (``use_sim_time`` where the robots run on a simulated
``/clock``) holds, per robot ``/robotN``: a ``cmd_vel`` publisher (the
lockstep sends a command every control tick while a robot moves, then an
explicit zero), a best-effort ``odom`` subscription and a ``reset_pose``
client; and the shared ``/sync_barrier`` (reliable, transient-local, depth
2 x robots) on which each robot's acknowledgement ``"robotN STEP"`` is
published and heard. Every time is the node's clock, never wall time; wall
time only bounds how long the host waits for an answer (``ANSWER_S``) before
calling the robot's link down. On a simulated clock the host acknowledges
each period it has acted on (``/sim_ack``; see ``ros_sim``).
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from typing import Any

from harness import Progress
from harness.errors import HarnessError
from harness.model import Path

from .controller import LinkDown
from .kinematic import Fault
from .lockstep import Lockstep, Settings
from .model import Pose
from .ros_sim import ACK_TOPIC, NODE_OPTIONS, SUMMARY_PREFIX, SYNC_TOPIC, odometry_qos, parse_sync, sync_qos

ANSWER_S = 10.0  # wall seconds for a service, discovery or the clock to answer
FLUSH_S = 1.0  # wall seconds a step's last barrier message may take to be heard before time passes again
CATCH_UP_S = 0.25  # wall seconds a simulated period waits for odometry that has not arrived yet
STALE_S = 0.5  # odometry this old (node clock): check whether the robot's node is still there


class RosFleet:
    """The host node, its links and the clock the lockstep runs on."""

    def __init__(self, names: Sequence[str], use_sim_time: bool = True, lost: Sequence[tuple[int, int]] = ()):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        self.context = Context()
        rclpy.init(context=self.context)
        params = [Parameter("use_sim_time", Parameter.Type.BOOL, use_sim_time)]
        self.node: Any = Node("turtlebot4_executor", context=self.context, parameter_overrides=params, **NODE_OPTIONS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.heard: dict[int, set[str]] = {}
        self.stopped: float | None = None  # when the clock was found stopped
        qos = sync_qos(len(names))
        self.sync = self.node.create_publisher(String, SYNC_TOPIC, qos)
        self.node.create_subscription(String, SYNC_TOPIC, self._heard, qos)
        self.ack = self.node.create_publisher(Clock, ACK_TOPIC, 10) if use_sim_time else None
        self.links = [RosLink(self, name, {step for robot, step in lost if robot == r}) for r, name in enumerate(names)]

    def _heard(self, msg: Any) -> None:
        parsed = parse_sync(msg.data)
        if parsed is not None:
            self.heard.setdefault(parsed[1], set()).add(parsed[0])

    def now(self) -> float:
        nanoseconds: int = self.node.get_clock().now().nanoseconds
        return nanoseconds / 1e9

    def spin(self, wall: float = 0.002) -> None:
        self.executor.spin_once(timeout_sec=wall)

    def wait(self, seconds: float) -> None:
        """Serve callbacks until the node's clock has advanced ``seconds``; LinkDown if it stops."""
        if self.stopped is not None:  # the clock is gone: no time can pass; commands still go out
            self.spin()
            return
        target = self.now() + seconds
        last, since = self.now(), time.monotonic()
        self._acknowledge()
        while self.now() < target:
            self.spin()
            if self.now() != last:
                last, since = self.now(), time.monotonic()
                if self.now() < target:
                    self._acknowledge()
            elif time.monotonic() - since > ANSWER_S:
                self.stopped = last
                raise LinkDown(f"the clock stopped at {last:.2f} s")
        self._catch_up()

    def flush(self, until: Callable[[], bool]) -> None:
        """Serve callbacks without acknowledging the period (on a simulated clock no time passes) until
        ``until()`` or ``FLUSH_S`` of wall time: a message's trip over DDS takes wall time, which a
        simulator at ``speedup`` would otherwise turn into that many times more simulated time."""
        began = time.monotonic()
        while not until() and time.monotonic() - began < FLUSH_S:
            self.spin(0.001)

    def _catch_up(self) -> None:
        """On a simulated clock, wait (at most ``CATCH_UP_S`` of wall time) for this period's odometry from
        every robot that has kept up so far: on a loaded host ``/clock`` can overtake odometry, and acting
        on a sample a period old makes a step slower than on the robot model. A robot that misses the
        bound is not waited for again until it catches up (a silent one)."""
        if self.ack is None:
            return
        now, began = self.now(), time.monotonic()
        behind = [link for link in self.links if link.keeping_up and link.stamp < now - 1e-6]
        while behind and time.monotonic() - began < CATCH_UP_S:
            self.spin(0.001)
            behind = [link for link in behind if link.stamp < now - 1e-6]
        for link in behind:
            link.keeping_up = False

    def _acknowledge(self) -> None:
        """Tell a simulator this period is acted on (commands sent), so it may start the next."""
        from rosgraph_msgs.msg import Clock

        from .ros_sim import stamp

        if self.ack is not None:
            self.ack.publish(Clock(clock=stamp(self.now())))

    def connect(self) -> None:
        """Wait for the clock to run, every robot's ``reset_pose`` to answer and odometry to arrive."""
        began = time.monotonic()
        while self.now() <= 0.0 or not all(link.stamp > 0 for link in self.links):
            self.spin(0.05)
            if time.monotonic() - began > ANSWER_S:
                silent = [link.name for link in self.links if link.stamp <= 0]
                who = ", ".join(silent) or "any robot"
                raise HarnessError(f"--sim ros: no clock or no odometry from {who} within {ANSWER_S:g} s")
        for link in self.links:
            if not link.reset.wait_for_service(timeout_sec=ANSWER_S):
                raise HarnessError(f"--sim ros: {link.name}/reset_pose does not answer")

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


class RosLink:
    """One robot over ROS 2 (a ``RobotLink``)."""

    def __init__(self, fleet: RosFleet, name: str, lost: set[int]):
        from geometry_msgs.msg import Twist
        from irobot_create_msgs.srv import ResetPose
        from nav_msgs.msg import Odometry

        self.fleet, self.name, self.lost = fleet, name, lost
        node = fleet.node
        self.odom_topic = f"/{name}/odom"
        self.cmd = node.create_publisher(Twist, f"/{name}/cmd_vel", 10)
        node.create_subscription(Odometry, self.odom_topic, self._odom, odometry_qos())
        self.reset = node.create_client(ResetPose, f"/{name}/reset_pose")
        self.sample, self.stamp = Pose(0.0, 0.0, 0.0), 0.0
        self.keeping_up = True  # its odometry arrives with the clock (see RosFleet._catch_up)
        self.sent: list[tuple[float, float]] = []

    def _odom(self, msg: Any) -> None:
        taken = msg.header.stamp.sec + msg.header.stamp.nanosec / 1e9
        if taken <= self.stamp:  # older than the sample held (one from before reset_pose, in flight)
            return
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        self.sample, self.stamp = Pose(float(p.x), float(p.y), yaw), taken
        self.keeping_up = self.keeping_up or taken >= self.fleet.now() - 1e-6

    def send(self, linear: float, angular: float) -> None:
        from geometry_msgs.msg import Twist

        msg = Twist()
        msg.linear.x, msg.angular.z = float(linear), float(angular)
        self.cmd.publish(msg)
        self.sent.append((linear, angular))

    def odometry(self) -> Pose:
        return self.sample

    def odometry_stamp(self) -> float:
        if self.fleet.now() - self.stamp > STALE_S and self.fleet.node.count_publishers(self.odom_topic) == 0:
            raise LinkDown(f"{self.name}'s node is gone (nothing publishes {self.odom_topic})")
        return self.stamp

    def now(self) -> float:
        return self.fleet.now()

    def reset_pose(self) -> None:
        """Call ``reset_pose`` and wait for its answer; the link's sample is the origin from then on."""
        from irobot_create_msgs.srv import ResetPose

        future = self.reset.call_async(ResetPose.Request())
        began = time.monotonic()
        while not future.done():
            self.fleet.spin()
            if time.monotonic() - began > ANSWER_S:
                raise LinkDown(f"{self.name}/reset_pose did not answer within {ANSWER_S:g} s")
        self.sample, self.stamp = Pose(0.0, 0.0, 0.0), self.fleet.now()

    def publish_sync(self, step: int) -> None:
        from std_msgs.msg import String

        if step not in self.lost:
            self.fleet.sync.publish(String(data=f"{self.name} {step}"))

    def synced(self, step: int) -> bool:
        return self.name in self.fleet.heard.get(step, set())

    def pose(self) -> Pose:
        """Odometry: a real robot's best-known pose (the simulator's ground truth stays in the simulator)."""
        return self.sample


def execute_on_ros(
    paths: Sequence[Path],
    options: dict[str, Any],
    faults: Sequence[Fault],
    settings: Settings,
    watch: Callable[[Progress], None] | None = None,
) -> Any:
    """The lockstep over ROS 2 against ``ros_sim`` started in its own process; its robots' summary goes in
    the report's details as ``simulated_robots`` (what each robot received last, its true pose)."""
    from . import report

    robots = len(paths)
    sim = SimProcess(robots, options, [f for f in faults if f.kind != "loss"])
    try:
        lost = [(f.robot, f.step) for f in faults if f.kind == "loss"]
        fleet = RosFleet([f"robot{r + 1}" for r in range(robots)], lost=lost)
        try:
            fleet.connect()
            lockstep = Lockstep(fleet.links, fleet, paths, settings, watch)
            outcome = lockstep.run()
        finally:
            fleet.close()
    finally:
        summary = sim.stop()
    return report(lockstep, outcome, paths, simulated_robots=summary, speedup=options["speedup"])


class SimProcess:
    """``python -m harness_turtlebot4.ros_sim`` as a child process, ready once it said so."""

    def __init__(self, robots: int, options: dict[str, Any], faults: Sequence[Fault]):
        self.log = tempfile.TemporaryFile(mode="w+")
        command = [sys.executable, "-m", "harness_turtlebot4.ros_sim", "--robots", str(robots)]
        command += ["--speedup", str(options["speedup"]), "--seed", str(options["seed"])]
        command += ["--noise", str(options["noise"]), "--slip", str(options["slip"])]
        command += ["--faults", ",".join(str(f) for f in faults)]
        # its own session: Ctrl-C reaches the executor, which stops every robot before stopping the simulator
        self.process = subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=self.log, text=True, start_new_session=True
        )
        assert self.process.stdout is not None
        if not self.process.stdout.readline().startswith(SUMMARY_PREFIX):
            self.process.wait()
            raise HarnessError(f"--sim ros: the simulated robots did not start: {self._last_error()}")

    def _last_error(self) -> str:
        self.log.seek(0)
        lines = [line.strip() for line in self.log if line.strip()]
        return lines[-1] if lines else f"exit status {self.process.returncode}"

    def stop(self) -> list[dict[str, Any]]:
        """Stop the simulator; every robot's summary (empty when it died without one)."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        try:
            out, _ = self.process.communicate(timeout=ANSWER_S)
        except subprocess.TimeoutExpired:
            self.process.kill()
            out, _ = self.process.communicate()
        self.log.close()
        lines = [line for line in out.splitlines() if line.startswith(SUMMARY_PREFIX)]
        summary: list[dict[str, Any]] = json.loads(lines[-1][len(SUMMARY_PREFIX) :]) if lines else []
        return summary
