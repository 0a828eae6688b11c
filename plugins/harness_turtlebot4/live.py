"""``--live``: the lockstep over ROS 2 on real TurtleBot4s, after a preflight; nothing is simulated here.

The robots are ``/robot1`` .. ``/robotN`` as in ``ros_link``. Before any
command is published the preflight checks, each failure one HarnessError
line: the plan is valid (``harness.validate``), the map fits the arena (its
width and height times the cell size), the drive and turn speeds are within
the Create 3 limits, every namespace answers (its ``reset_pose`` service is
there within ``ANSWER_S``) and every robot's odometry is fresh (a sample
within ``FRESH_S`` of the host's clock). The host runs on the robots' clock:
wall time, or the simulated ``/clock`` where something publishes one (a
simulator standing in for the robots).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

from harness import Progress
from harness.errors import HarnessError
from harness.model import Instance, Path
from harness.validate import validate

from .lockstep import Lockstep, Settings
from .model import CREATE3
from .ros_link import RosFleet

ARENA_M = 6 * 0.45  # the lab's floor: a 6 x 6 grid of 0.45 m cells
ANSWER_S = 5.0  # wall seconds for each robot's reset_pose to be found, and for fresh odometry
FRESH_S = 1.0  # an odometry sample at most this old (robots' clock) is fresh


def robot_names(robots: int) -> list[str]:
    return [f"robot{r + 1}" for r in range(robots)]


def check_plan(instance: Instance, paths: Sequence[Path], options: dict[str, Any], arena_m: float = ARENA_M) -> None:
    """The preflight checks that need no robot: plan valid, fits the arena, speeds within limits."""
    violations = validate(instance, paths)
    if violations:
        raise HarnessError(f"--live preflight: not a valid plan ({violations[0]}); nothing was sent")
    cell, grid = options["cell_size"], instance.grid
    width, height = grid.width * cell, grid.height * cell
    if width > arena_m + 1e-9 or height > arena_m + 1e-9:
        raise HarnessError(
            f"--live preflight: map {grid.name} is {width:.2f} x {height:.2f} m at {cell:g} m cells, "
            f"larger than the {arena_m:.2f} x {arena_m:.2f} m arena; nothing was sent"
        )
    for key, limit in (("linear_speed", CREATE3.linear), ("angular_speed", CREATE3.angular)):
        if options[key] > limit:
            raise HarnessError(f"--live preflight: {key} {options[key]:g} exceeds the Create 3's {limit:g}")


def check_namespaces(fleet: RosFleet) -> None:
    """Every namespace answers: its ``reset_pose`` service is found within ``ANSWER_S``."""
    for link in fleet.links:
        if not link.reset.wait_for_service(timeout_sec=ANSWER_S):
            raise HarnessError(
                f"--live preflight: /{link.name}/reset_pose does not answer within {ANSWER_S:g} s; nothing was sent"
            )


def check_odometry(fleet: RosFleet) -> None:
    """Every robot's odometry is fresh: a sample at most ``FRESH_S`` old on the host's clock."""
    began = time.monotonic()
    while not all(0 < link.stamp and fleet.now() - link.stamp <= FRESH_S for link in fleet.links):
        fleet.spin(0.05)
        if time.monotonic() - began > ANSWER_S:
            stale = [link.name for link in fleet.links if fleet.now() - link.stamp > FRESH_S or link.stamp <= 0]
            raise HarnessError(
                f"--live preflight: no odometry within {FRESH_S:g} s from {', '.join(stale)}; nothing was sent"
            )


def open_fleet(robots: int) -> RosFleet:
    """The host's fleet with every namespace answering, on wall time, or on ``/clock`` where one is
    published once the robots are discovered (a simulator standing in for them)."""
    fleet = RosFleet(robot_names(robots), use_sim_time=False)
    try:
        check_namespaces(fleet)
        if fleet.node.count_publishers("/clock") == 0:
            return fleet
    except BaseException:
        fleet.close()
        raise
    fleet.close()
    fleet = RosFleet(robot_names(robots), use_sim_time=True)
    try:
        check_namespaces(fleet)
        began = time.monotonic()
        while fleet.now() <= 0.0 and time.monotonic() - began < ANSWER_S:
            fleet.spin(0.05)
    except BaseException:
        fleet.close()
        raise
    return fleet


def execute_live(
    instance: Instance,
    paths: Sequence[Path],
    options: dict[str, Any],
    settings: Settings,
    watch: Callable[[Progress], None] | None = None,
) -> Any:
    """Preflight, then the lockstep on the robots; the ExecutionReport (``live`` in its details)."""
    from . import report

    check_plan(instance, paths, options)
    fleet = open_fleet(len(paths))
    try:
        check_odometry(fleet)
        lockstep = Lockstep(fleet.links, fleet, paths, settings, watch)
        outcome = lockstep.run()
    finally:
        fleet.close()
    return report(lockstep, outcome, paths, live=True)
