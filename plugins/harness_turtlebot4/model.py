"""A TurtleBot4 (iRobot Create 3 base) as a unicycle with the base's limits.

The model keeps two poses in the robot's odometry frame (the pose it had at
``reset_pose``): the true one, moved by the wheels' ground speeds, and the
odometry. Like the Create 3's, the odometry takes its yaw from the gyro (the
true yaw) and its position from the wheel encoders along that yaw, so wheel
slip makes odometry's position wrong while its heading stays right. Slip:
each time the base starts moving from rest each wheel gets a ground-speed
factor ``1 + e``, ``e`` drawn with standard deviation ``slip``, held until it
stops; unequal factors also turn the robot while it drives. Published
odometry adds Gaussian measurement noise to each 20 Hz sample: ``noise``
degrees on yaw and ``noise * POSITION_NOISE_PER_DEGREE`` metres on x and y.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

POSITION_NOISE_PER_DEGREE = 0.0005  # m of position noise per degree of yaw noise


@dataclass(frozen=True)
class Limits:
    """The Create 3 base's limits (without ``safety_override``)."""

    linear: float = 0.306  # m/s
    angular: float = 1.9  # rad/s
    wheel_acceleration: float = 0.9  # m/s^2, each wheel
    wheel_base: float = 0.233  # m
    command_timeout: float = 0.5  # s without a command: the base stops
    odometry_rate: float = 20.0  # Hz


CREATE3 = Limits()


@dataclass(frozen=True)
class Pose:
    """A planar pose: metres, and yaw in radians (0: +x, counter-clockwise)."""

    x: float
    y: float
    yaw: float

    def compose(self, local: Pose) -> Pose:
        """``local`` (a pose in this pose's frame) in this pose's parent frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return Pose(self.x + c * local.x - s * local.y, self.y + s * local.x + c * local.y, wrap(self.yaw + local.yaw))


def wrap(angle: float) -> float:
    """``angle`` in [-pi, pi)."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


def _advance(pose: Pose, left: float, right: float, base: float, dt: float) -> Pose:
    """``pose`` after ``dt`` seconds with wheel ground speeds ``left`` and ``right`` (midpoint yaw)."""
    linear, angular = (left + right) / 2, (right - left) / base
    mid = pose.yaw + angular * dt / 2
    return Pose(
        pose.x + linear * dt * math.cos(mid), pose.y + linear * dt * math.sin(mid), wrap(pose.yaw + angular * dt)
    )


class RobotModel:
    """One base: takes velocity commands, moves on ``step``, publishes odometry at ``limits.odometry_rate``."""

    def __init__(self, rng: np.random.Generator, noise: float = 0.0, slip: float = 0.0, limits: Limits = CREATE3):
        self.limits, self.rng, self.noise, self.slip = limits, rng, noise, slip
        self.grip = np.ones(2)  # each wheel's ground speed per encoder speed, this motion
        self.time = 0.0
        self.truth = self.odom = Pose(0.0, 0.0, 0.0)
        self.wheels = (0.0, 0.0)  # encoder speeds, left and right (m/s)
        self.command = (0.0, 0.0)
        self.commanded_at = -math.inf
        self.received: list[tuple[float, float, float]] = []  # (time, linear, angular), every command
        self.sample = Pose(0.0, 0.0, 0.0)
        self.sampled_at = 0.0

    def reset_pose(self) -> None:
        """Odometry and the true pose's frame back to the origin, as the firmware's ``reset_pose`` does."""
        self.truth = self.odom = self.sample = Pose(0.0, 0.0, 0.0)
        self.sampled_at = self.time

    def cmd_vel(self, linear: float, angular: float) -> None:
        """A velocity command, clipped to the limits; it holds for ``command_timeout`` seconds."""
        lim = self.limits
        self.command = (max(-lim.linear, min(lim.linear, linear)), max(-lim.angular, min(lim.angular, angular)))
        self.commanded_at = self.time
        self.received.append((self.time, linear, angular))

    def wheel_targets(self) -> tuple[float, float]:
        """The wheel speeds the base is trying to reach: the command's, or zero once it timed out."""
        if self.time - self.commanded_at > self.limits.command_timeout:
            return 0.0, 0.0
        linear, angular = self.command
        half = angular * self.limits.wheel_base / 2
        cap = self.limits.linear
        return max(-cap, min(cap, linear - half)), max(-cap, min(cap, linear + half))

    @property
    def velocity(self) -> tuple[float, float]:
        """The encoders' linear and angular speed now."""
        left, right = self.wheels
        return (left + right) / 2, (right - left) / self.limits.wheel_base

    def step(self, dt: float) -> None:
        """Move for ``dt`` seconds: wheels ramp toward their targets within the acceleration limit."""
        ramp = self.limits.wheel_acceleration * dt
        targets = self.wheel_targets()
        if self.wheels == (0.0, 0.0) and targets != (0.0, 0.0) and self.slip > 0:
            self.grip = 1 + self.rng.normal(0.0, self.slip, 2)
        left, right = (w + max(-ramp, min(ramp, t - w)) for w, t in zip(self.wheels, targets))
        self.wheels = (left, right)
        before = self.truth
        self.truth = _advance(before, left * self.grip[0], right * self.grip[1], self.limits.wheel_base, dt)
        mid = before.yaw + wrap(self.truth.yaw - before.yaw) / 2
        linear = (left + right) / 2 * dt
        self.odom = Pose(self.odom.x + linear * math.cos(mid), self.odom.y + linear * math.sin(mid), self.truth.yaw)
        self.time += dt
        if self.time - self.sampled_at >= 1 / self.limits.odometry_rate - 1e-9:
            self._publish()

    def _publish(self) -> None:
        pose = self.odom
        if self.noise > 0:
            dx, dy = self.rng.normal(0.0, self.noise * POSITION_NOISE_PER_DEGREE, 2)
            pose = Pose(pose.x + dx, pose.y + dy, wrap(pose.yaw + math.radians(self.rng.normal(0.0, self.noise))))
        self.sample, self.sampled_at = pose, self.time
