"""The ``turtlebot4`` executor: the paper's lockstep protocol on TurtleBot4
robots, rehearsed on in-process simulated ones (``sim = "kinematic"``) or on
simulated robots that are real ROS 2 nodes on a simulated clock
(``sim = "ros"``: ``ros_sim`` in its own process, the executor over
``ros_link``; needs the ros extra and ``harness robots setup``), or on the
real robots (``sim = "live"``: ``live``, a preflight, then the same links).

Each step every robot rotates in place to its heading and drives one cell on
odometry, publishes one synchronisation message, and the run advances when
all are heard; any fault stops every robot. See README.md for the model, the
faults and how the defaults were calibrated against the paper's hardware
tables.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from harness import ExecutionReport, Executor, Instance, Parameter, hookimpl
from harness.errors import HarnessError
from harness.model import Path, position
from harness.validate import validate

from .controller import Gains
from .kinematic import Fault, KinematicWorld, parse_faults
from .lockstep import Lockstep, Outcome, Settings
from .model import CREATE3, Pose

DEFAULT_SPEEDUP = 50.0  # sim ros: at most this many simulated seconds per wall second

__version__ = "0.1.1"

LIMITS = CREATE3


class TurtleBot4(Executor):
    name = "turtlebot4"
    parameters = {
        "sim": Parameter(
            "kinematic",
            "where the robots are: in-process simulated robots, simulated ROS 2 nodes, or real ones (live)",
            choices=("kinematic", "ros", "live"),
        ),
        "speedup": Parameter(DEFAULT_SPEEDUP, "sim ros: simulated seconds per wall second", minimum=1.0, maximum=200.0),
        "cell_size": Parameter(0.45, "metres per grid cell", minimum=0.1, maximum=2.0),
        "linear_speed": Parameter(0.06, "cruise speed while driving (m/s)", minimum=0.01, maximum=LIMITS.linear),
        "angular_speed": Parameter(0.8, "top speed while rotating (rad/s)", minimum=0.05, maximum=LIMITS.angular),
        "noise": Parameter(
            0.5, "odometry noise: yaw standard deviation per sample (degrees)", minimum=0.0, maximum=10.0
        ),
        "slip": Parameter(
            0.0175, "wheel slip: standard deviation of each wheel's speed error", minimum=0.0, maximum=0.2
        ),
        "seed": Parameter(0, "seed for noise and slip", minimum=0),
        "faults": Parameter("", "faults to inject, a comma list of KIND:ROBOT@STEP (silent, drift, loss, crash)"),
        "step_timeout_s": Parameter(60.0, "seconds for every robot to be heard in one step", minimum=1.0),
        "drift_bound_m": Parameter(
            0.1,
            "odometry this far off the segment a step commands is a fault (m; half a cell off the plan is too)",
            minimum=0.01,
        ),
        "initial_heading": Parameter(
            0, "degrees every robot faces at the start (0: +col, 90: -row)", choices=(0, 90, 180, 270)
        ),
    }

    @classmethod
    def options(cls, given: dict[str, Any]) -> dict[str, Any]:
        resolved = super().options(given)
        parse_faults(resolved["faults"])  # one HarnessError for a malformed fault, before anything moves
        return resolved

    def execute(self, instance: Instance, paths: Sequence[Path], options: dict[str, Any]) -> ExecutionReport:
        starts = [position(p, 0) for p in paths] if paths else list(instance.starts)
        problems = [str(v) for v in validate(instance, paths)]
        if problems:
            return ExecutionReport(False, 0, 0, [starts], problems, {"status": "refused", "faults": []})
        faults = _faults(options["faults"], len(paths), max(len(p) for p in paths) - 1)
        gains = Gains(linear_speed=options["linear_speed"], angular_speed=options["angular_speed"])
        settings = Settings(
            cell_size=options["cell_size"],
            initial_heading=float(options["initial_heading"]),
            step_timeout=options["step_timeout_s"],
            drift_bound=options["drift_bound_m"],
            tick=1 / LIMITS.odometry_rate,
            gains=gains,
        )
        if options["sim"] == "live":  # the robots' own namespaces, after a preflight (see live.py)
            from .live import execute_live

            return execute_live(instance, paths, options, settings, self.watch)
        if options["sim"] == "ros":
            from .ros_link import execute_on_ros

            return execute_on_ros(paths, options, faults, settings, self.watch)
        world = KinematicWorld(len(paths), options["seed"], options["noise"], options["slip"], faults, LIMITS)
        lockstep = Lockstep(world.links, world, paths, settings, self.watch)
        return report(lockstep, lockstep.run(), paths)


def _faults(text: str, robots: int, steps: int) -> list[Fault]:
    faults = parse_faults(text)
    for fault in faults:
        if fault.robot >= robots:
            raise HarnessError(f"fault {fault}: no robot {fault.robot} (the plan has robots 0 to {robots - 1})")
        if fault.step > steps:
            raise HarnessError(f"fault {fault}: no step {fault.step} (the plan has steps 1 to {steps})")
    return faults


def report(lockstep: Lockstep, outcome: Outcome, paths: Sequence[Path], **extra: Any) -> ExecutionReport:
    """The ExecutionReport of a lockstep run; ``extra`` goes into its details."""
    trace = [[position(p, t) for p in paths] for t in range(outcome.steps + 1)]
    position_cm, heading_deg = lockstep.errors(outcome)
    details = {
        "execution_time_s": round(sum(outcome.step_times), 3),
        "step_times_s": [round(t, 3) for t in outcome.step_times],
        "position_error_cm": round(position_cm, 3),
        "heading_error_deg": round(heading_deg, 3),
        "faults": outcome.faults,
        "execution_messages": outcome.messages,
        "status": "completed" if outcome.completed else "fault",
        "final_poses": [_pose(p) for p in outcome.poses],
        **extra,
    }
    return ExecutionReport(outcome.completed, outcome.steps, outcome.messages, trace, outcome.problems, details)


def _pose(pose: Pose) -> list[float]:
    """A world pose as [x m, y m, yaw degrees]."""
    return [round(float(pose.x), 4), round(float(pose.y), 4), round(math.degrees(pose.yaw), 3)]


@hookimpl
def register_executors(register: Callable[[type[Executor]], None]) -> None:
    register(TurtleBot4)
