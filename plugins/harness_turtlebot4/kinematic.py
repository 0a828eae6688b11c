"""In-process simulated robots: one ``RobotModel`` per robot on one simulated
clock (no sleeping: a 5-robot, 20-step run takes well under a second), with
fault injection.

A fault ``KIND:ROBOT@STEP`` (``ROBOT`` the agent index, from 0) fires
``FAULT_DELAY_S`` seconds of simulated time into lockstep step ``STEP`` (the
barrier having heard every robot's message for the step before; step 1
begins at the pose reset), so it hits a moving robot: ``silent`` stops its odometry, commands and messages;
``drift`` adds ``DRIFT_RATE`` m/s to its odometry's x and y; ``loss`` drops
its synchronisation message for that step; ``crash`` takes its link down
(every call raises ``LinkDown``; the base, hearing nothing, stops after its
command timeout).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from harness.errors import HarnessError

from .controller import LinkDown
from .model import CREATE3, Limits, Pose, RobotModel

KINDS = ("silent", "drift", "loss", "crash")
FAULT_DELAY_S = 2.0
DRIFT_RATE = 0.05  # m/s
SYNC_LATENCY_S = 0.01
_FAULT = re.compile(r"^([a-z]+):(\d+)@(\d+)$")


@dataclass(frozen=True)
class Fault:
    kind: str
    robot: int
    step: int

    @classmethod
    def parse(cls, text: str) -> Fault:
        """``KIND:ROBOT@STEP``, or one ``HarnessError`` saying what is wrong."""
        match = _FAULT.match(text.strip())
        if not match:
            raise HarnessError(f"fault {text.strip()!r}: expected KIND:ROBOT@STEP, e.g. silent:2@3")
        kind, robot, step = match[1], int(match[2]), int(match[3])
        if kind not in KINDS:
            raise HarnessError(f"fault {text.strip()!r}: unknown kind {kind!r} (known: {', '.join(KINDS)})")
        if step < 1:
            raise HarnessError(f"fault {text.strip()!r}: steps count from 1")
        return cls(kind, robot, step)

    def __str__(self) -> str:
        return f"{self.kind}:{self.robot}@{self.step}"


def parse_faults(text: str) -> list[Fault]:
    """A comma list of faults ("" for none)."""
    return [Fault.parse(part) for part in text.split(",") if part.strip()]


class KinematicWorld:
    """The robots and their clock; ``wait`` advances every model in ``tick`` steps."""

    def __init__(
        self,
        robots: int,
        seed: int = 0,
        noise: float = 0.0,
        slip: float = 0.0,
        faults: Sequence[Fault] = (),
        limits: Limits = CREATE3,
    ):
        self.time = 0.0
        self.step, self.step_began = 1, 0.0  # the fleet's lockstep step, as the barrier shows it
        self.tick = 1 / limits.odometry_rate
        self.links = [
            KinematicLink(self, f"robot{r + 1}", RobotModel(np.random.default_rng([seed, r]), noise, slip, limits))
            for r in range(robots)
        ]
        for fault in faults:
            self.links[fault.robot].faults.append(fault)

    def now(self) -> float:
        return self.time

    def flush(self, until: Callable[[], bool]) -> None:
        """Nothing is in flight here: a message is heard when it is sent."""

    def wait(self, seconds: float) -> None:
        for _ in range(max(1, round(seconds / self.tick))):
            for link in self.links:
                link.advance(self.tick)
            self.time += self.tick
            while all(link.synced(self.step) for link in self.links):
                self.step, self.step_began = self.step + 1, self.time


class KinematicLink:
    """One simulated robot's link: commands in, odometry and synchronisation messages out."""

    def __init__(self, world: KinematicWorld, name: str, model: RobotModel):
        self.world, self.name, self.model = world, name, model
        self.faults: list[Fault] = []
        self.state: set[str] = set()  # fired fault kinds
        self.heard: dict[int, float] = {}  # step -> when the barrier hears it
        self.sample, self.stamp = Pose(0.0, 0.0, 0.0), 0.0
        self.drift_since = 0.0

    def advance(self, dt: float) -> None:
        for fault in self.faults:
            w = self.world
            fired = fault.step == w.step and w.time >= w.step_began + FAULT_DELAY_S
            if fired and fault.kind not in self.state and fault.kind != "loss":
                self.state.add(fault.kind)
                self.drift_since = self.world.time
        self.model.step(dt)
        if "silent" in self.state or "crash" in self.state:
            return
        if self.model.sampled_at > self.stamp:
            self.sample, self.stamp = self.model.sample, self.model.sampled_at
            if "drift" in self.state:
                off = DRIFT_RATE * (self.world.time - self.drift_since)
                self.sample = Pose(self.sample.x + off, self.sample.y + off, self.sample.yaw)

    def _alive(self) -> None:
        if "crash" in self.state:
            raise LinkDown(f"{self.name} does not answer")

    def send(self, linear: float, angular: float) -> None:
        self._alive()
        if "silent" not in self.state:
            self.model.cmd_vel(linear, angular)

    def odometry(self) -> Pose:
        self._alive()
        return self.sample

    def odometry_stamp(self) -> float:
        self._alive()
        return self.stamp

    def now(self) -> float:
        return self.world.time

    def reset_pose(self) -> None:
        self._alive()
        self.model.reset_pose()
        self.sample, self.stamp = self.model.sample, self.world.time
        self.world.step_began = self.world.time

    def publish_sync(self, step: int) -> None:
        self._alive()
        lost = any(f.kind == "loss" and f.step == step for f in self.faults)
        if "silent" not in self.state and not lost:
            self.heard[step] = self.world.time + SYNC_LATENCY_S

    def synced(self, step: int) -> bool:
        return step in self.heard and self.heard[step] <= self.world.time

    def pose(self) -> Pose:
        """The simulator's ground truth (readable even after a crash: it is the simulator's, not the robot's)."""
        return self.model.truth
