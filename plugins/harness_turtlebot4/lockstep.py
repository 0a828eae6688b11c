"""The lockstep executor over N robot links.

Grid to world: cell ``(row, col)`` is at ``x = col * cell_size``,
``y = -row * cell_size`` (rows grow downward on the map, y grows to the
left of +x); heading 0 is +x, 90 degrees is -row. Each robot's odometry frame
is its start cell and heading (``reset_pose`` zeroes it there).

Every step each robot rotates and drives (``StepController``), then publishes
one synchronisation message; the step ends when the barrier has heard every
robot, so a complete run sends robots x makespan messages. Faults stop the
run with zero velocity sent to every robot: no odometry for
``odometry_timeout`` seconds (``silent``), a robot not heard within
``step_timeout`` (``loss`` when its controller finished, so its message was
lost; ``timeout`` otherwise), odometry farther than ``drift_bound`` from the
segment this step commands, one cell along the plan's heading from where the
robot's odometry began the step, or farther than half a cell from the plan's
own segment (``drift``), a link that went down (``crash``), and Ctrl-C
(``interrupt``). The first bound is per step because the paper's control is
open-loop on odometry: errors from earlier steps accumulate (they are the
reported position error) and a bound on the plan's absolute segment would
fault on that accumulation, not on a robot going wrong now; half a cell off
the plan is where the robot would be in another cell than planned.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from harness import Progress, RobotProgress
from harness.model import Cell, Path, position

from .controller import Gains, LinkDown, RobotLink, StepController
from .model import Pose, wrap

MOVES = {(-1, 0): 90.0, (1, 0): 270.0, (0, -1): 180.0, (0, 1): 0.0}
STABILISE_S = 1.0  # after reset_pose, before the first step: odometry settles
STOP_S = 1.0  # zero velocity held after a fault, so the report's poses are at rest


class Clock(Protocol):
    """The links' shared clock: simulated, or the robots' own."""

    def now(self) -> float: ...

    def wait(self, seconds: float) -> None: ...

    def flush(self, until: Callable[[], bool]) -> None:
        """Deliver messages already sent, without letting time pass, until ``until()`` holds (bounded)."""
        ...


@dataclass(frozen=True)
class Settings:
    cell_size: float = 0.45
    initial_heading: float = 0.0  # degrees, every robot at its start
    step_timeout: float = 60.0  # s for every robot to be heard in one step
    odometry_timeout: float = 1.0  # s without odometry: the robot is silent
    drift_bound: float = 0.10  # m from the segment this step commands (see the module docstring)
    tick: float = 0.05  # s: the control rate (the odometry rate)
    gains: Gains = Gains()


@dataclass
class Outcome:
    """What a lockstep run did: sim-clock times, final world poses, faults."""

    completed: bool
    steps: int
    messages: int
    step_times: list[float]
    poses: list[Pose]
    faults: list[dict[str, Any]] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    #: Every robot's world pose at the end of each completed step, and the heading it should have had then.
    step_poses: list[list[Pose]] = field(default_factory=list)
    step_headings: list[list[float]] = field(default_factory=list)


def world(cell: Cell, cell_size: float) -> tuple[float, float]:
    """A cell's centre in the world frame."""
    return cell[1] * cell_size, -cell[0] * cell_size


@contextlib.contextmanager
def _ctrl_c_as_a_flag() -> Iterator[Callable[[], bool]]:
    """SIGINT sets a flag instead of raising (in the main thread; elsewhere signals are not ours)."""
    if threading.current_thread() is not threading.main_thread():
        yield lambda: False
        return
    seen: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: seen.append(signum))
    try:
        yield lambda: bool(seen)
    finally:
        signal.signal(signal.SIGINT, previous)


class _Fault(Exception):
    def __init__(self, kind: str, robot: int | None, why: str):
        super().__init__(why)
        self.kind, self.robot, self.why = kind, robot, why


class Lockstep:
    """Runs ``plan`` on ``links`` (one per path, in order) on ``clock``."""

    def __init__(
        self,
        links: Sequence[RobotLink],
        clock: Clock,
        plan: Sequence[Path],
        settings: Settings,
        watch: Callable[[Progress], None] | None = None,
    ):
        self.links, self.clock, self.plan, self.s, self.watch = list(links), clock, plan, settings, watch
        self.horizon = max(len(p) for p in plan) - 1  # the plan's last step
        self.began: float | None = None  # clock time the first step began
        self.shown: tuple[Any, ...] = ()  # what the watcher was last shown
        yaw = math.radians(settings.initial_heading)
        self.starts = [Pose(*world(position(p, 0), settings.cell_size), yaw) for p in plan]
        self.headings = [yaw] * len(plan)  # world heading each robot should have now
        self.known = list(self.starts)  # last world pose read from each robot
        self.step_from: list[tuple[float, float]] = [(p.x, p.y) for p in self.starts]  # odometry, step start
        self.controllers = [StepController(link, settings.gains) for link in self.links]
        self.current: int | None = None  # the robot whose link is being called
        self.step = 0
        self.messages = 0
        self.step_poses: list[list[Pose]] = []
        self.step_headings: list[list[float]] = []
        self.interrupted: Callable[[], bool] = lambda: False

    def run(self) -> Outcome:
        """The plan, step by step; a fault or Ctrl-C stops every robot (see the module docstring).

        While it runs, Ctrl-C only sets a flag that each control tick checks: a KeyboardInterrupt
        raised inside rclpy's C++ (taking a message) surfaces as a RuntimeError, not as itself."""
        with _ctrl_c_as_a_flag() as interrupted:
            self.interrupted = interrupted
            return self._run()

    def _run(self) -> Outcome:
        times: list[float] = []
        try:
            for r, link in enumerate(self.links):
                self.current = r
                link.reset_pose()
            self.current = None
            self.clock.wait(STABILISE_S)
            self._checkpoint()
            for step in range(1, self.horizon + 1):
                began = self.clock.now()
                self._step(step)
                times.append(self.clock.now() - began)
                self.step_poses.append(self._poses())
                self.step_headings.append(list(self.headings))
        except _Fault as fault:
            return self._stop(fault, times)
        except LinkDown as down:
            return self._stop(_Fault("crash", self.current, f"link down: {down}"), times)
        except KeyboardInterrupt:
            return self._stop(_Fault("interrupt", self.current, "interrupted (Ctrl-C)"), times)
        return self._outcome(Outcome(True, len(times), self.messages, times, self._poses()))

    def _step(self, step: int) -> None:
        self.step = step
        for r, (path, ctrl) in enumerate(zip(self.plan, self.controllers)):
            self.current = r
            began_at = self.starts[r].compose(self.links[r].odometry())
            self.step_from[r] = (began_at.x, began_at.y)
            before, after = position(path, step - 1), position(path, step)
            move = (after[0] - before[0], after[1] - before[1])
            if move == (0, 0):
                ctrl.begin(None, 0.0)
                continue
            self.headings[r] = math.radians(MOVES[move])
            ctrl.begin(wrap(self.headings[r] - self.starts[r].yaw), self.s.cell_size)
        published = [False] * len(self.links)
        flushed = False
        began = self.clock.now()
        self.began = began if self.began is None else self.began
        while True:
            for r, (link, ctrl) in enumerate(zip(self.links, self.controllers)):
                self.current = r
                if not ctrl.done:
                    ctrl.tick()
                if ctrl.done and not published[r]:
                    link.publish_sync(step)
                    published[r] = True
                    self.messages += 1
                self._check(r, step)
            self.current = None
            heard = [link.synced(step) for link in self.links]
            if all(published) and not all(heard) and not flushed:  # the last message is on its way
                flushed = True
                self.clock.flush(lambda: all(link.synced(step) for link in self.links))
                heard = [link.synced(step) for link in self.links]
            self._show(step, heard)
            if all(heard):
                return
            if self.clock.now() - began > self.s.step_timeout:
                late = [r for r, link in enumerate(self.links) if not link.synced(step)]
                kind = "loss" if published[late[0]] else "timeout"
                raise _Fault(kind, late[0], f"not heard within {self.s.step_timeout:g} s")
            self.clock.wait(self.s.tick)
            self._checkpoint()

    def _checkpoint(self) -> None:
        """Where a Ctrl-C received since the last tick is acted on."""
        if self.interrupted():
            raise KeyboardInterrupt

    def _show(self, step: int, heard: list[bool]) -> None:
        """Tell the watcher, when there is one and a robot's phase or barrier state changed."""
        if self.watch is None:
            return
        state = (step, tuple(c.phase for c in self.controllers), tuple(heard))
        if state == self.shown:
            return
        self.shown = state
        robots = []
        for r, (link, ctrl) in enumerate(zip(self.links, self.controllers)):
            pose = self.starts[r].compose(link.odometry())
            target = position(self.plan[r], step)
            robots.append(
                RobotProgress(link.name, target, ctrl.phase, heard[r], pose.x, pose.y, math.degrees(pose.yaw))
            )
        self.watch(Progress(step, self.horizon, self.clock.now() - (self.began or 0.0), tuple(robots)))

    def _check(self, r: int, step: int) -> None:
        """Raise a fault if robot ``r``'s odometry is stale or off the step's segment."""
        link = self.links[r]
        age = link.now() - link.odometry_stamp()
        if age > self.s.odometry_timeout:
            raise _Fault("silent", r, f"no odometry for {age:.1f} s")
        pose = self.starts[r].compose(link.odometry())
        size = self.s.cell_size
        planned_from, planned_to = (
            world(position(self.plan[r], step - 1), size),
            world(position(self.plan[r], step), size),
        )
        (fx, fy), (dx, dy) = self.step_from[r], (planned_to[0] - planned_from[0], planned_to[1] - planned_from[1])
        off = _distance_to_segment((pose.x, pose.y), (fx, fy), (fx + dx, fy + dy))
        if off > self.s.drift_bound:
            raise _Fault("drift", r, f"odometry {off:.2f} m off the segment this step commands")
        off = _distance_to_segment((pose.x, pose.y), planned_from, planned_to)
        if off > size / 2:
            raise _Fault("drift", r, f"odometry {off:.2f} m off the planned segment (more than half a cell)")

    def _stop(self, fault: _Fault, times: list[float]) -> Outcome:
        """Zero velocity to every robot, held for ``STOP_S``; the report of who was where."""
        ticks = max(1, round(STOP_S / self.s.tick))
        for _ in range(ticks):
            for link in self.links:
                try:
                    link.send(0.0, 0.0)
                except (LinkDown, KeyboardInterrupt):
                    pass
            try:
                self.clock.wait(self.s.tick)
            except KeyboardInterrupt:
                break
        poses = self._poses()
        robot = fault.robot
        who = f"robot {robot} ({self.links[robot].name})" if robot is not None else "the executor"
        entry = {
            "kind": fault.kind,
            "robot": robot,
            "name": self.links[robot].name if robot is not None else None,
            "step": self.step,
            "why": fault.why,
            "poses": [self._pose_entry(r, p) for r, p in enumerate(poses)],
        }
        problem = f"step {self.step}: {who} {fault.kind}: {fault.why}; every robot sent zero velocity"
        return self._outcome(Outcome(False, len(times), self.messages, times, poses, [entry], [problem]))

    def _outcome(self, outcome: Outcome) -> Outcome:
        outcome.step_poses, outcome.step_headings = self.step_poses, self.step_headings
        return outcome

    def _poses(self) -> list[Pose]:
        """Every robot's world pose now (the last one known for a robot that cannot be read)."""
        for r, link in enumerate(self.links):
            try:
                self.known[r] = self.starts[r].compose(link.pose())
            except (LinkDown, KeyboardInterrupt):
                pass
        return list(self.known)

    def _pose_entry(self, r: int, pose: Pose) -> dict[str, Any]:
        size = self.s.cell_size
        return {
            "robot": r,
            "name": self.links[r].name,
            "x": round(pose.x, 4),
            "y": round(pose.y, 4),
            "yaw_deg": round(math.degrees(pose.yaw), 2),
            "cell": [round(-pose.y / size), round(pose.x / size)],
            "planned": list(position(self.plan[r], self.step)),
        }

    def errors(self, outcome: Outcome) -> tuple[float, float]:
        """Mean position error (cm) and heading error (degrees) over every robot and
        completed step: the pose at the step's end against its planned cell and
        heading (the paper's "stepwise deviations from planned poses"). A run that
        completed no step is measured at its final poses."""
        if not outcome.step_poses:
            steps = [(len(self.plan[0]) - 1, outcome.poses, self.headings)] if self.plan else []
        else:
            steps = [(t + 1, p, h) for t, (p, h) in enumerate(zip(outcome.step_poses, outcome.step_headings))]
        pos, head, count = 0.0, 0.0, 0
        for step, poses, headings in steps:
            for r, pose in enumerate(poses):
                gx, gy = world(position(self.plan[r], step), self.s.cell_size)
                pos += math.hypot(pose.x - gx, pose.y - gy) * 100
                head += abs(math.degrees(wrap(pose.yaw - headings[r])))
                count += 1
        return (pos / count, head / count) if count else (0.0, 0.0)


def _distance_to_segment(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    (px, py), (ax, ay), (bx, by) = p, a, b
    dx, dy = bx - ax, by - ay
    length = dx * dx + dy * dy
    t = 0.0 if length == 0 else max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / length))
    return math.hypot(px - ax - t * dx, py - ay - t * dy)
