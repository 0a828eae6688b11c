"""The turtlebot4 executor on the kinematic simulator: the conformance kit, the
paper's message count, errors, timing, the Create 3 limits and every fault."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from harness.errors import HarnessError
from harness.testing import grid, instance
from harness_turtlebot4 import LIMITS, TurtleBot4
from harness_turtlebot4.controller import Gains
from harness_turtlebot4.kinematic import Fault, KinematicWorld, parse_faults
from harness_turtlebot4.lockstep import Lockstep, Settings
from harness_turtlebot4.model import Limits, Pose, RobotModel

OPEN = grid(*["......"] * 6, name="open-6x6")
# Five robots on 6x6, written by hand: rows 1 and 3 cross left to right while
# three robots go down columns 0, 2 and 4 a step later (no two share a cell).
PLAN = [
    [(1, 1), (1, 2), (1, 3), (1, 4), (1, 5)],
    [(3, 1), (3, 2), (3, 3), (3, 4), (3, 5)],
    [(0, 0), (1, 0), (2, 0), (3, 0), (4, 0), (5, 0)],
    [(0, 2), (0, 2), (0, 2), (1, 2), (2, 2), (3, 2), (4, 2)],
    [(5, 5), (5, 4), (4, 4), (4, 3), (5, 3), (5, 2)],
]
INST = instance(OPEN, [p[0] for p in PLAN], [p[-1] for p in PLAN])
MAKESPAN = 6


def run(**given: Any) -> Any:
    return TurtleBot4().execute(INST, PLAN, TurtleBot4.options(given))


@pytest.mark.harness_kit(executor=TurtleBot4)
def test_conformance(harness_check) -> None:  # type: ignore[no-untyped-def]
    harness_check()


def test_five_robots_one_message_per_robot_per_step() -> None:
    report = run()
    assert report.completed and not report.problems
    assert report.details["status"] == "completed"
    assert report.details["execution_messages"] == report.messages == 5 * MAKESPAN
    assert report.steps == MAKESPAN and len(report.details["step_times_s"]) == MAKESPAN
    assert report.trace[-1] == [p[-1] for p in PLAN]
    assert math.isclose(report.details["execution_time_s"], sum(report.details["step_times_s"]), abs_tol=0.01)


def test_errors_small_without_noise_and_grow_with_it() -> None:
    clean = run(noise=0.0, slip=0.0).details
    assert clean["position_error_cm"] < 1.0 and clean["heading_error_deg"] < 0.5
    errors = [run(noise=n, slip=s, seed=3).details["position_error_cm"] for n, s in ((0, 0), (0.5, 0.013), (2, 0.04))]
    assert errors == sorted(errors) and errors[2] > 3 * errors[0]
    assert run(seed=5).details == run(seed=5).details  # seeded


def test_the_watcher_sees_every_step_every_robot_and_the_barrier_filling() -> None:
    seen: list[Any] = []
    executor = TurtleBot4()
    executor.watch = seen.append
    assert executor.execute(INST, PLAN, TurtleBot4.options({})).completed
    assert sorted({p.step for p in seen}) == list(range(1, MAKESPAN + 1))
    for step in range(1, MAKESPAN + 1):
        moments = [p for p in seen if p.step == step]
        assert moments[0].steps == MAKESPAN and [r.name for r in moments[0].robots] == [
            f"robot{r}" for r in range(1, 6)
        ]
        assert [r.target for r in moments[0].robots] == [p[min(step, len(p) - 1)] for p in PLAN]
        assert moments[-1].waiting_for == () and all(r.phase == "done" for r in moments[-1].robots)
        waiting = [len(p.waiting_for) for p in moments]
        assert waiting == sorted(waiting, reverse=True)  # the barrier only fills
    moving = [p for p in seen if p.step == 1 and any(r.phase == "drive" for r in p.robots)]
    assert moving and all(p.waiting_for for p in moving)
    assert [p.elapsed_s for p in seen] == sorted(p.elapsed_s for p in seen)


class Offset:
    """A kinematic link read through a pose shifted 3 cm to the side and 2 degrees off, at every step's end."""

    def __init__(self, link: Any) -> None:
        self.link = link

    def __getattr__(self, name: str) -> Any:
        return getattr(self.link, name)

    def pose(self) -> Pose:
        truth = self.link.pose()
        return Pose(
            truth.x + 0.03 * math.sin(truth.yaw), truth.y - 0.03 * math.cos(truth.yaw), truth.yaw + math.radians(2)
        )


def test_errors_are_the_mean_stepwise_deviation_from_the_planned_poses() -> None:
    world = KinematicWorld(5, 0, 0.0, 0.0, [], LIMITS)
    lockstep = Lockstep([Offset(link) for link in world.links], world, PLAN, Settings())
    outcome = lockstep.run()
    assert outcome.completed and len(outcome.step_poses) == MAKESPAN
    position_cm, heading_deg = lockstep.errors(outcome)
    assert abs(position_cm - 3.0) < 1.0 and abs(heading_deg - 2.0) < 0.5  # the offset, plus the controller's tolerance


def test_the_defaults_on_the_lab_problems_fall_in_the_paper_s_hardware_ranges() -> None:
    """The calibration of README.md (lab problems planned with pp, seeds 0-4): 10.0-13.7 s per step,
    2.1-2.6 cm and 2.0-2.5 degrees, as the paper's hardware tables give."""
    import statistics
    import time

    from harness import InformationLedger, SolveContext, plugins
    from harness.selection import Selection, instances

    lab = plugins.DATASETS.get("lab")()
    selection = Selection(maps=[lab.default_map], agents=[5], scen_type="random", scens=[1, 2, 3, 4, 5], seed=0)
    per_step, position, heading = [], [], []
    for inst in instances(lab, selection, lambda line: None):
        context = SolveContext(
            ledger=InformationLedger(5), seed=0, deadline=time.monotonic() + 30, stats={}, time_limit=30
        )
        plan = plugins.SOLVERS.get("pp")().solve(inst, context).paths
        for seed in range(5):
            report = TurtleBot4().execute(inst, plan, TurtleBot4.options({"seed": seed}))
            assert report.completed
            per_step.append(report.details["execution_time_s"] / report.steps)
            position.append(report.details["position_error_cm"])
            heading.append(report.details["heading_error_deg"])
    assert 10.0 <= statistics.mean(per_step) <= 13.7
    assert 2.1 <= statistics.mean(position) <= 2.6
    assert 2.0 <= statistics.mean(heading) <= 2.5


def test_default_step_time_in_the_papers_band() -> None:
    # The paper: 10.0 to 13.7 s per lockstep step on its robots; a drive of 0.45 m
    # at 0.06 m/s alone is 7.5 s, so a step is in that band only with the rotation and settles.
    times = run().details["step_times_s"]
    assert 9.0 < sum(times) / len(times) < 15.0
    assert all(8.0 < t < 20.0 for t in times)


def last_commands(world: KinematicWorld) -> list[tuple[float, float]]:
    return [link.model.received[-1][1:] for link in world.links]


def faulted(kind: str, robot: int, step: int) -> tuple[Any, KinematicWorld]:
    world = KinematicWorld(5, seed=1, noise=0.5, slip=0.013, faults=[Fault(kind, robot, step)])
    lockstep = Lockstep(world.links, world, PLAN, Settings(step_timeout=30.0))
    return lockstep.run(), world


@pytest.mark.parametrize("kind", ["silent", "drift", "loss", "crash"])
def test_each_fault_stops_every_robot(kind: str) -> None:
    outcome, world = faulted(kind, 2, 3)
    assert not outcome.completed and outcome.steps == 2
    [entry] = outcome.faults
    assert (entry["kind"], entry["robot"], entry["step"], entry["name"]) == (kind, 2, 3, "robot3")
    assert [p["robot"] for p in entry["poses"]] == [0, 1, 2, 3, 4]
    assert entry["poses"][0]["planned"] == [1, 4]
    for r, link in enumerate(world.links):
        assert link.model.velocity == (0.0, 0.0)  # at rest
        if (kind, r) not in {("silent", 2), ("crash", 2)}:  # those two heard nothing after the fault
            assert last_commands(world)[r] == (0.0, 0.0)
    assert "robot 2 (robot3)" in outcome.problems[0]


def test_through_the_executor_a_fault_is_reported() -> None:
    report = run(faults="crash:4@2")
    assert not report.completed and report.details["status"] == "fault"
    assert report.details["faults"][0]["kind"] == "crash" and report.steps == 1
    # step 1's five messages, then robot 3's for step 2 (it waits that step, so it is done at once)
    assert report.details["execution_messages"] == 6


class Interrupting:
    """A link whose ``send`` raises KeyboardInterrupt once, after ``after`` commands."""

    def __init__(self, link: Any, after: int):
        self.link, self.after, self.name = link, after, link.name

    def send(self, linear: float, angular: float) -> None:
        self.after -= 1
        if self.after == 0:
            raise KeyboardInterrupt
        self.link.send(linear, angular)

    def __getattr__(self, attr: str) -> Any:
        return getattr(self.link, attr)


def test_ctrl_c_from_a_link_stops_every_robot() -> None:
    world = KinematicWorld(5, seed=1)
    links: list[Any] = list(world.links)
    links[1] = Interrupting(links[1], 300)
    outcome = Lockstep(links, world, PLAN, Settings()).run()
    assert not outcome.completed
    assert (outcome.faults[0]["kind"], outcome.faults[0]["robot"]) == ("interrupt", 1)
    assert last_commands(world) == [(0.0, 0.0)] * 5
    assert all(link.model.velocity == (0.0, 0.0) for link in world.links)


def test_model_obeys_the_create3_limits_and_command_timeout() -> None:
    limits = Limits()
    model = RobotModel(np.random.default_rng(0))
    model.cmd_vel(1.0, 0.0)  # above the limit
    speeds = []
    for _ in range(20):  # 1 s, command not repeated
        model.step(0.05)
        speeds.append(model.velocity[0])
    assert max(speeds) <= limits.linear + 1e-12
    steps = np.diff([0.0, *speeds])
    assert np.all(np.abs(steps) <= limits.wheel_acceleration * 0.05 + 1e-12)
    assert speeds[-1] == 0.0  # stopped: no command for more than 0.5 s
    assert speeds[9] > 0.0  # still moving within the timeout
    model.cmd_vel(0.0, 5.0)
    for _ in range(8):
        model.step(0.05)
    assert abs(model.velocity[1]) <= limits.angular + 1e-12


def test_controller_reaches_heading_and_distance_on_a_clean_robot() -> None:
    world = KinematicWorld(1)
    plan = [[(0, 0), (0, 1), (1, 1)]]  # east, then south: a -90 degree turn
    outcome = Lockstep(world.links, world, plan, Settings(gains=Gains())).run()
    assert outcome.completed
    pose = outcome.poses[0]
    assert abs(pose.x - 0.45) < 0.005 and abs(pose.y + 0.45) < 0.005
    assert abs(math.degrees(pose.yaw) + 90) < 0.5
    assert Pose(1, 0, math.pi / 2).compose(Pose(1, 0, 0)).y == pytest.approx(1.0)


def test_faults_parse_and_bad_ones_are_one_error() -> None:
    assert parse_faults("silent:2@3, loss:0@1") == [Fault("silent", 2, 3), Fault("loss", 0, 1)]
    with pytest.raises(HarnessError, match="unknown kind 'fire'"):
        TurtleBot4.options({"faults": "fire:1@2"})
    with pytest.raises(HarnessError, match="expected KIND:ROBOT@STEP"):
        TurtleBot4.options({"faults": "silent-1"})
    with pytest.raises(HarnessError, match="no robot 7"):
        run(faults="drift:7@1")
    with pytest.raises(HarnessError, match="no step 9"):
        run(faults="drift:0@9")


class Signalling(Interrupting):
    """A link that sends this process a real SIGINT (Ctrl-C) once, after ``after`` commands."""

    def send(self, linear: float, angular: float) -> None:
        import os
        import signal

        self.after -= 1
        if self.after == 0:
            os.kill(os.getpid(), signal.SIGINT)
        self.link.send(linear, angular)


def test_a_real_ctrl_c_is_acted_on_at_the_next_tick_and_stops_every_robot() -> None:
    """SIGINT only sets a flag while the lockstep runs (so it cannot surface inside rclpy's C++ as
    another error); the next tick stops every robot, and the handler is given back afterwards."""
    import signal

    before = signal.getsignal(signal.SIGINT)
    world = KinematicWorld(5, seed=1)
    links: list[Any] = list(world.links)
    links[2] = Signalling(links[2], 300)
    outcome = Lockstep(links, world, PLAN, Settings()).run()
    assert not outcome.completed and outcome.faults[0]["kind"] == "interrupt"
    assert last_commands(world) == [(0.0, 0.0)] * 5
    assert signal.getsignal(signal.SIGINT) is before


def veering(right_grip: float, steps: int = 14) -> tuple[Any, KinematicWorld]:
    """One robot driving ``steps`` cells in a straight line on a base whose right wheel grips
    ``right_grip`` times the left: every drive curves the same way, as open-loop odometry control allows."""
    world = KinematicWorld(1, seed=0, noise=0.0, slip=0.0)
    world.links[0].model.grip = np.array([1.0, right_grip])
    plan = [[(0, c) for c in range(steps + 1)]]
    return Lockstep(world.links, world, plan, Settings()).run(), world


def test_drift_is_bounded_per_step_so_open_loop_accumulation_alone_is_no_fault() -> None:
    outcome, world = veering(1.02)
    lateral = abs(world.links[0].odometry().y)  # the plan runs along +x from the start: y is off the plan
    assert outcome.completed and outcome.steps == 14
    assert lateral > Settings().drift_bound  # summed over steps, more than one step may drift
    assert lateral < Settings().cell_size / 2  # and yet inside half a cell


def test_drift_past_half_a_cell_from_the_plan_is_a_fault_however_slowly_it_came() -> None:
    outcome, world = veering(1.05)
    [entry] = outcome.faults
    assert not outcome.completed and entry["kind"] == "drift" and "half a cell" in entry["why"]
    assert 5 < entry["step"] < 14  # each step drifted less than drift_bound; the sum passed 0.225 m
