"""Simulated TurtleBot4s as real ROS 2 nodes, one per robot, on a simulated clock.

Each robot is a node in namespace ``/robotN`` driven by the same
``RobotModel`` as the kinematic simulator: it subscribes ``cmd_vel``
(``geometry_msgs/Twist``), publishes ``odom`` (``nav_msgs/Odometry``,
best-effort, at the model's 20 Hz of simulated time) and serves
``reset_pose`` (``irobot_create_msgs/srv/ResetPose``; like the firmware it
resets odometry to the origin whatever pose is requested). One more node
publishes ``/clock`` for ``use_sim_time`` nodes: the simulator advances every
model by one odometry period (0.05 s) at a time, at most ``speedup`` times
faster than wall time, and serves commands between periods. Once the executor
has acknowledged a period on ``/sim_ack`` (``RosFleet`` does, each period it
has acted on), the simulator does not start the next period before the
executor acknowledged the current one (waiting at most ``HOLD_S`` of wall
time): on a loaded machine the rehearsal slows down instead of the executor
acting on stale odometry, so it agrees with the kinematic simulator at any
speedup.

Faults (``KIND:ROBOT@STEP`` as in the kinematic simulator) fire
``FAULT_DELAY_S`` of simulated time after the barrier on ``/sync_barrier``
has heard every robot's message for the step before: ``silent`` stops the
robot's odometry and makes it ignore commands, ``drift`` adds ``DRIFT_RATE``
m/s to its odometry's x and y, ``crash`` destroys its node (the base, hearing
nothing, stops after its command timeout). ``loss`` is the executor's link's
to inject (the message is the host's to send).

Run as ``python -m harness_turtlebot4.ros_sim --robots N [--speedup S] ...``;
it prints a ready line, and on SIGTERM or SIGINT (or when its parent process
is gone) one JSON line (after ``SUMMARY_PREFIX``) with every robot's summary:
its faults, how many commands it received, the last one, its true pose.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from . import DEFAULT_SPEEDUP
from .kinematic import DRIFT_RATE, FAULT_DELAY_S, Fault, parse_faults
from .model import CREATE3, Limits, Pose, RobotModel

SUMMARY_PREFIX = "TURTLEBOT4-SIM "
SYNC_TOPIC = "/sync_barrier"
ACK_TOPIC = "/sim_ack"  # the executor's "done with this period" (its clock's time), simulation only
HOLD_S = 10.0  # wall seconds the simulator waits for the executor's acknowledgement of a period (a loaded host)
REPEAT_S = 0.01  # wall seconds between repeats of /clock while waiting for it
# No parameter services or rosout: every spin waits on fewer entities, which keeps the
# host's control loop within a tick of the simulated clock at high speedups.
NODE_OPTIONS: dict[str, Any] = {"start_parameter_services": False, "enable_rosout": False}


def odometry_qos() -> Any:
    """Best-effort, keep the last sample: what the executor subscribes ``odom`` with."""
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST)


def sync_qos(robots: int) -> Any:
    """The barrier's: reliable, transient-local, depth 2 x robots (a late joiner hears the step in flight)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        depth=max(2, 2 * robots), reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
    )


def parse_sync(text: str) -> tuple[str, int] | None:
    """A barrier message ``"robotN STEP"`` as (name, step), or None when it is not one."""
    name, _, step = text.partition(" ")
    return (name, int(step)) if step.isdigit() else None


def stamp(seconds: float) -> Any:
    """``seconds`` as a ``builtin_interfaces/Time``."""
    from builtin_interfaces.msg import Time

    nanoseconds = round(seconds * 1e9)
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


class SimRobot:
    """One simulated robot's node: ``cmd_vel`` in, ``odom`` out, ``reset_pose`` served."""

    def __init__(self, context: Any, name: str, model: RobotModel, on_reset: Callable[[], None]):
        from geometry_msgs.msg import Twist
        from irobot_create_msgs.srv import ResetPose
        from nav_msgs.msg import Odometry
        from rclpy.node import Node

        self.name, self.model, self.on_reset = name, model, on_reset
        self.node: Any = Node("turtlebot4_sim", namespace=f"/{name}", context=context, **NODE_OPTIONS)
        self.odom = self.node.create_publisher(Odometry, "odom", odometry_qos())
        self.node.create_subscription(Twist, "cmd_vel", self._cmd_vel, 10)
        self.node.create_service(ResetPose, "reset_pose", self._reset_pose)
        self.state: set[str] = set()
        self.drift_since = 0.0
        self.published_at = -math.inf

    def _cmd_vel(self, msg: Any) -> None:
        if "silent" not in self.state:
            self.model.cmd_vel(float(msg.linear.x), float(msg.angular.z))

    def _reset_pose(self, request: Any, response: Any) -> Any:
        self.model.reset_pose()  # the requested pose is ignored, as on the firmware
        self.on_reset()
        return response

    def fire(self, kind: str, now: float) -> None:
        if kind in self.state:
            return
        self.state.add(kind)
        self.drift_since = now
        if kind == "crash":
            self.node.destroy_node()

    def publish(self, now: float) -> None:
        """The model's latest odometry sample, once, unless silent or crashed."""
        from nav_msgs.msg import Odometry

        if self.state & {"silent", "crash"} or self.model.sampled_at <= self.published_at:
            return
        self.published_at = self.model.sampled_at
        pose = self.model.sample
        if "drift" in self.state:
            off = DRIFT_RATE * (now - self.drift_since)
            pose = Pose(pose.x + off, pose.y + off, pose.yaw)
        msg = Odometry()
        msg.header.stamp = stamp(self.model.sampled_at)
        msg.header.frame_id, msg.child_frame_id = "odom", "base_link"
        msg.pose.pose.position.x, msg.pose.pose.position.y = pose.x, pose.y
        msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(pose.yaw / 2), math.cos(pose.yaw / 2)
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = self.model.velocity
        self.odom.publish(msg)

    def summary(self) -> dict[str, Any]:
        last = self.model.received[-1] if self.model.received else None
        truth = self.model.truth
        return {
            "name": self.name,
            "faults": sorted(self.state),
            "commands": len(self.model.received),
            "last_command": None if last is None else [last[1], last[2]],
            "truth": [truth.x, truth.y, math.degrees(truth.yaw)],
        }


class RosSim:
    """The robots, the ``/clock`` publisher and the barrier's listener (for faults), in one ROS context."""

    def __init__(
        self,
        robots: int,
        speedup: float = DEFAULT_SPEEDUP,
        seed: int = 0,
        noise: float = 0.0,
        slip: float = 0.0,
        faults: Sequence[Fault] = (),
        limits: Limits = CREATE3,
    ):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        self.context = Context()
        rclpy.init(context=self.context)
        self.speedup, self.tick, self.time = speedup, 1 / limits.odometry_rate, 0.0
        self.robots = [
            SimRobot(
                self.context,
                f"robot{r + 1}",
                RobotModel(np.random.default_rng([seed, r]), noise, slip, limits),
                self._reset,
            )
            for r in range(robots)
        ]
        self.faults = list(faults)
        self.heard: dict[int, set[str]] = {}
        self.step, self.step_began = 1, math.inf  # step 1 begins at the (latest) pose reset
        self.node: Any = Node("turtlebot4_sim_clock", context=self.context, **NODE_OPTIONS)
        self.clock = self.node.create_publisher(Clock, "/clock", 10)
        self.node.create_subscription(String, SYNC_TOPIC, self._sync, sync_qos(robots))
        self.node.create_subscription(Clock, ACK_TOPIC, self._ack, 10)
        self.acked: float | None = None  # the latest period the executor finished (None: none yet)
        self.executor = SingleThreadedExecutor(context=self.context)
        for node in [self.node, *(robot.node for robot in self.robots)]:
            self.executor.add_node(node)
        self.running = True

    def _sync(self, msg: Any) -> None:
        parsed = parse_sync(msg.data)
        if parsed is not None:
            self.heard.setdefault(parsed[1], set()).add(parsed[0])
        names = {robot.name for robot in self.robots}
        while self.heard.get(self.step, set()) >= names:
            self.step, self.step_began = self.step + 1, self.time

    def _reset(self) -> None:
        self.step_began = self.time

    def _ack(self, msg: Any) -> None:
        acked = msg.clock.sec + msg.clock.nanosec / 1e9
        self.acked = acked if self.acked is None else max(self.acked, acked)

    def held(self) -> bool:
        """Whether the executor has not yet finished the current period (it acknowledged one before)."""
        return self.acked is not None and self.acked < self.time - 1e-6

    def advance(self) -> None:
        """One odometry period of simulated time: faults, every model, odometry, ``/clock``."""
        from rosgraph_msgs.msg import Clock

        for fault in self.faults:
            due = fault.step == self.step and self.time >= self.step_began + FAULT_DELAY_S
            if due and fault.kind != "loss":
                self.robots[fault.robot].fire(fault.kind, self.time)
        for robot in self.robots:
            robot.model.step(self.tick)  # a crashed robot's base still coasts to its command timeout
        self.time += self.tick
        for robot in self.robots:
            robot.publish(self.time)
        self.clock.publish(Clock(clock=stamp(self.time)))

    def run(self) -> None:
        """Advance in wall time at ``speedup``, serving callbacks between periods, until stopped."""
        period = self.tick / self.speedup
        deadline = time.monotonic()
        parent = os.getppid()
        while self.running and os.getppid() == parent:  # an orphaned simulator stops
            self.advance()
            deadline += period
            while self.running:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self.executor.spin_once(timeout_sec=left)
            self._hold()
            deadline = max(deadline, time.monotonic() - period)  # behind: do not race to catch up

    def _hold(self) -> None:
        """Serve callbacks until the executor acknowledged this period (at most ``HOLD_S`` of wall time)."""
        from rosgraph_msgs.msg import Clock

        began = time.monotonic()
        until, again = began + HOLD_S, began + REPEAT_S
        while self.running and self.held() and time.monotonic() < until:
            self.executor.spin_once(timeout_sec=0.001)
            if time.monotonic() > again:  # /clock is best-effort for its subscribers: say it again
                self.clock.publish(Clock(clock=stamp(self.time)))
                again = time.monotonic() + REPEAT_S
        self.executor.spin_once(timeout_sec=0)  # commands sent with the acknowledgement

    def summary(self) -> list[dict[str, Any]]:
        return [robot.summary() for robot in self.robots]

    def close(self) -> None:
        self.executor.shutdown()
        self.context.try_shutdown()


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m harness_turtlebot4.ros_sim", description=__doc__.split("\n")[0])
    parser.add_argument("--robots", type=int, required=True)
    parser.add_argument("--speedup", type=float, default=DEFAULT_SPEEDUP)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--noise", type=float, default=0.0)
    parser.add_argument("--slip", type=float, default=0.0)
    parser.add_argument("--faults", default="", help="comma list of KIND:ROBOT@STEP")
    args = parser.parse_args(argv)
    sim = RosSim(args.robots, args.speedup, args.seed, args.noise, args.slip, parse_faults(args.faults))

    def stop(signum: int, frame: Any) -> None:
        sim.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    print(SUMMARY_PREFIX + json.dumps({"ready": True}), flush=True)
    try:
        sim.run()
    finally:
        print(SUMMARY_PREFIX + json.dumps(sim.summary()), flush=True)
        sim.close()


if __name__ == "__main__":
    main(sys.argv[1:])
