"""One robot's part of a lockstep step: rotate in place to a heading, then
drive one cell, each phase closed on odometry and ended with an explicit
zero velocity and a short settle (the odometry stabilising) before it counts
as acknowledged.

Headings are in the robot's odometry frame; the drive tracks the distance
odometry reports from where the phase began (the paper's open-loop odometry
control, so errors accumulate with the number of steps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from .model import Pose, wrap


class LinkDown(Exception):
    """The robot's end of a link is gone (its node died)."""


class RobotLink(Protocol):
    """What the executor needs of one robot, on any transport."""

    name: str

    def send(self, linear: float, angular: float) -> None:
        """A velocity command (m/s, rad/s); the base holds it until its command timeout."""

    def odometry(self) -> Pose:
        """The latest odometry sample (odometry frame)."""

    def odometry_stamp(self) -> float:
        """When the latest odometry sample was taken, on this link's clock."""

    def now(self) -> float:
        """This link's clock (simulated or the robot's), never wall time."""

    def reset_pose(self) -> None:
        """Odometry back to the origin."""

    def publish_sync(self, step: int) -> None:
        """This robot's synchronisation message for ``step`` on the shared barrier."""

    def synced(self, step: int) -> bool:
        """Whether the barrier has heard this robot's message for ``step``."""

    def pose(self) -> Pose:
        """The best-known pose in the odometry frame: ground truth in a simulator, odometry on a robot."""


@dataclass(frozen=True)
class Gains:
    """The step controller's speeds, gains and tolerances."""

    linear_speed: float = 0.06  # m/s cruise
    angular_speed: float = 0.8  # rad/s at most while rotating
    angular_gain: float = 1.5  # rad/s per rad of heading error
    linear_gain: float = 1.0  # m/s per m still to go
    min_linear: float = 0.01  # m/s: the P ramp's floor, so the drive ends
    min_angular: float = 0.03  # rad/s: the same for rotation
    heading_tolerance: float = math.radians(0.25)
    distance_tolerance: float = 0.001  # m
    settle_s: float = 0.5  # zero velocity held before acknowledging


ROTATE, DRIVE, SETTLE, DONE = "rotate", "drive", "settle", "done"


class StepController:
    """Runs one step on one link, one ``tick`` at a time (the executor calls it at the odometry rate)."""

    def __init__(self, link: RobotLink, gains: Gains):
        self.link, self.gains = link, gains
        self.phase = DONE
        self.heading = 0.0
        self.distance = 0.0
        self.origin = Pose(0.0, 0.0, 0.0)
        self.settle_until = 0.0
        self.after_settle = DONE

    def begin(self, heading: float | None, distance: float) -> None:
        """Start a step: rotate to ``heading`` (odometry frame; None: stay) and drive ``distance`` metres."""
        self.heading, self.distance = (heading if heading is not None else 0.0), distance
        self.phase = ROTATE if heading is not None else DONE

    @property
    def done(self) -> bool:
        return self.phase == DONE

    def tick(self) -> None:
        """Read odometry, send this tick's command, move between phases."""
        g, odom = self.gains, self.link.odometry()
        if self.phase == ROTATE:
            error = wrap(self.heading - odom.yaw)
            if abs(error) <= g.heading_tolerance:
                self._settle(DRIVE if self.distance > 0 else DONE)
                return
            speed = max(g.min_angular, min(g.angular_speed, g.angular_gain * abs(error)))
            self.link.send(0.0, math.copysign(speed, error))
        elif self.phase == DRIVE:
            left = self.distance - math.hypot(odom.x - self.origin.x, odom.y - self.origin.y)
            if left <= g.distance_tolerance:
                self._settle(DONE)
                return
            self.link.send(max(g.min_linear, min(g.linear_speed, g.linear_gain * left)), 0.0)
        elif self.phase == SETTLE:
            self.link.send(0.0, 0.0)
            if self.link.now() >= self.settle_until:
                self.phase = self.after_settle
                if self.phase == DRIVE:
                    self.origin = self.link.odometry()

    def _settle(self, then: str) -> None:
        self.link.send(0.0, 0.0)
        self.phase, self.after_settle = SETTLE, then
        self.settle_until = self.link.now() + self.gains.settle_s
