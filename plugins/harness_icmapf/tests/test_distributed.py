"""``transport = "ros"``: every agent plans in its own ROS 2 node and hears only its alerts.

The ROS tests run in a loopback-only network namespace with a random domain
(harness.testing.ros) and skip with the reason where rclpy or root is missing
(failing instead under HARNESS_REQUIRE_ROS=1). The independent fact each
checks against is the in-process run of the same instance and seed: the same
plans and the same ledger, and the counts the agent nodes made from the
messages they received equal to that ledger's, agent by agent and kind by kind.
"""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import time
from collections import Counter
from typing import Any

import numpy as np
import pytest

from harness import Disclosure, InformationLedger, Instance, SolveContext, plugins
from harness.testing import ros
from harness.testing.ros import Loopback
from harness.validate import validate
from harness_icmapf import agent_node, wire

ros_loopback = ros.ros_loopback

#: Seven agents on the builtin 8x8 maze, generated with seed 6: with every tier on, each resolves a
#: conflict (wait 1, yield 1, static 2, dynamic 1, joint 1), so every request of the wire is exercised;
#: S1 follows the traffic rules without congestion (with it, the maze's S1 plans differ and not every
#: tier fires; the defaults over ROS are checked by the test of nodes already running); deferred agents
#: re-enter as in 0.4.0 (with guided re-entry the joint tier does not fire here), and S4.2 and S4.3
#: may disclose as much as before 0.7.0 (under the budgets of 0.7.0 the joint tier does not fire).
MAZE = ("maze-8-8", 7, 6)
EVERY_TIER = {
    "tiers": "wait,yield,static,dynamic,joint",
    "planner": "st-astar:highway=3",
    "reenter": "start-last-after",
    "dynamic_budget": 1000,
    "joint_budget": 100,
}
#: Eight agents on the builtin maze, seed 11: under the defaults four are deferred and two of them
#: re-enter on guided routes (``guided-route`` alerts, 3 IU); 7 alerts, 8 IU.
GUIDED_MAZE = ("maze-8-8", 8, 11)


def _maze() -> Instance:
    return plugins.DATASETS.get("builtin")().generated(*MAZE)


def _solve(instance: Instance, **params: Any) -> tuple[Any, InformationLedger, dict[str, Any]]:
    solver = plugins.SOLVERS.get("icmapf")(**params)
    ledger, stats = InformationLedger(len(instance.starts)), {}
    context = SolveContext(ledger=ledger, seed=0, deadline=time.monotonic() + 120, stats=stats, time_limit=120)
    return solver.solve(instance, context), ledger, stats


def _record(ledger: InformationLedger) -> list[list[Any]]:
    return [[d.recipient, d.kind, d.at, d.items.tolist()] for d in ledger]


def every_tier_over_ros() -> dict[str, Any]:
    """The maze instance planned with agent nodes (a test body, in the namespace), and what each node heard."""
    return _over_ros(_maze(), EVERY_TIER)


def guided_over_ros() -> dict[str, Any]:
    """``GUIDED_MAZE`` under the defaults, planned with agent nodes (a test body, in the namespace)."""
    return _over_ros(plugins.DATASETS.get("builtin")().generated(*GUIDED_MAZE), {})


def _over_ros(instance: Instance, params: dict[str, Any]) -> dict[str, Any]:
    from harness_icmapf import ICMAPF
    from harness_icmapf.ros_agents import AgentNodes

    solver = ICMAPF(**params)
    ledger, stats = InformationLedger(len(instance.starts)), {}
    context = SolveContext(ledger=ledger, seed=0, deadline=time.monotonic() + 120, stats=stats, time_limit=120)
    nodes = AgentNodes(instance, solver.params["planner"], context.deadline, spawn=True)
    try:
        paths, _ = solver._coordinate(instance, context, nodes.agents)
        heard = [h.to_json() for h in nodes.stop()]
    finally:
        nodes.close()
    exited = [p.returncode for p in nodes.processes]
    return {
        "paths": paths,
        "ledger": _record(ledger),
        "heard": heard,
        "resolved": stats["resolved_by_tier"],
        "exited": exited,
    }


def joint_step_over_ros() -> dict[str, Any]:
    """``GUIDED_MAZE`` stepping together at its first deferral, planned with agent nodes."""
    return _over_ros(plugins.DATASETS.get("builtin")().generated(*GUIDED_MAZE), {"together_share": 0.0})


def nodes_already_running() -> dict[str, Any]:
    """Agent nodes started by hand, as on the robots, serving two planning runs (lab problems 1 and 3)
    with ``agent_nodes=running``, then stopped with SIGTERM."""
    import signal

    command = [sys.executable, "-m", "harness_icmapf.agent_node", "--namespace"]
    started = [subprocess.Popen([*command, f"robot{r + 1}"], stdout=subprocess.PIPE, text=True) for r in range(5)]
    for process in started:
        assert process.stdout is not None and process.stdout.readline().strip() == "ready"
    runs = {}
    for scen in (1, 3):
        output, ledger, stats = _solve(_lab(scen), transport="ros", agent_nodes="running")
        runs[scen] = {"status": output.status, "paths": output.paths, "ledger": _record(ledger), "stats": stats}
    alive = [process.poll() is None for process in started]
    for process in started:
        process.send_signal(signal.SIGTERM)
    return {"runs": runs, "alive": alive, "codes": [process.wait(timeout=20) for process in started]}


def missing_and_dead_nodes() -> dict[str, Any]:
    """Four of five agent nodes running; then five spawned, one killed before it is asked to plan."""
    from harness.errors import HarnessError
    from harness_icmapf import ros_agents

    ros_agents.ANSWER_S = 15.0  # long enough for four nodes to start on a loaded machine (3 s was not, in CI)
    command = [sys.executable, "-m", "harness_icmapf.agent_node", "--namespace"]
    four = [subprocess.Popen([*command, f"robot{r + 1}"], stdout=subprocess.DEVNULL) for r in range(4)]
    said = {}
    try:
        _solve(_lab(1), transport="ros", agent_nodes="running")
    except HarnessError as error:
        said["missing"] = str(error)
    finally:
        for process in four:
            process.terminate()
            process.wait()
    ros_agents.ANSWER_S = 60.0  # five nodes starting on a loaded machine take a few seconds
    nodes = ros_agents.AgentNodes(_lab(1), "st-astar", time.monotonic() + 60, spawn=True)
    try:
        nodes.processes[2].kill()
        nodes.processes[2].wait()
        nodes.agents[2].plan_alone(0)
    except HarnessError as error:
        said["dead"] = str(error)
    finally:
        nodes.close()
    return said


def lab_on_the_cli() -> dict[str, Any]:
    """``harness run --param transport=ros`` on the five lab problems, and ``harness execute --distributed``."""
    import os
    import tempfile

    from harness.testing.fixtures import harness

    os.environ["HARNESS_DATA_DIR"] = tempfile.mkdtemp()
    out = os.path.join(tempfile.mkdtemp(), "lab.db")
    ran = harness("run", "--solver", "icmapf", "--dataset", "lab", "--scen", "1:5", "--param", "transport=ros",
                  "--out", out, "--json")  # fmt: skip
    assert ran.exit_code == 0, ran.output
    runs = [json.loads(line) for line in ran.stdout.splitlines()]
    with sqlite3.connect(out) as db:
        stats = dict(db.execute("SELECT id, stats FROM runs"))
    for run in runs:
        run["stats"] = json.loads(stats[run["id"]])
    done = harness("execute", "--solver", "icmapf", "--scen", "1", "--distributed", "--sim", "ros",
                   "--out", out, "--json")  # fmt: skip
    assert done.exit_code == 0, done.output
    return {"runs": runs, "execute": json.loads(done.stdout), "said": done.stderr}


def _lab(scen: int) -> Instance:
    from harness.selection import Selection, instances

    dataset = plugins.DATASETS.get("lab")()
    selection = Selection(maps=[dataset.default_map], agents=[5], scen_type="random", scens=[scen], seed=0)
    return instances(dataset, selection, lambda line: None)[0]


def _by_kind(disclosures: list[Disclosure]) -> dict[str, int]:
    counts: Counter[str] = Counter()
    for d in disclosures:
        counts[d.kind] += d.information_units
    return dict(counts)


def test_every_tier_over_ros_plans_as_in_process_and_each_node_heard_its_ledger_share(ros_loopback: Loopback) -> None:
    got = ros_loopback.run(every_tier_over_ros, timeout=150)
    output, ledger, stats = _solve(_maze(), **EVERY_TIER)
    assert output.status == "solved"
    assert all(n > 0 for n in got["resolved"].values()) and set(got["resolved"]) == {
        "wait",
        "yield",
        "static",
        "dynamic",
        "joint",
    }
    assert got["paths"] == [[list(c) for c in p] for p in output.paths]
    assert got["ledger"] == _record(ledger)  # the same disclosures, in the same order, to the same agents
    heard = got["heard"]
    assert len(heard) == 7
    for agent, counted in enumerate(heard):
        addressed = ledger.addressed_to(agent)
        assert counted["alerts"] == len(addressed)
        assert counted["information_units"] == sum(d.information_units for d in addressed)
        assert counted["by_kind"] == _by_kind(addressed)
    assert sum(h["information_units"] for h in heard) == ledger.information_units == 114
    assert sum(h["alerts"] for h in heard) == len(ledger) == 9
    assert got["exited"] == [0] * 7


def test_guided_routes_over_ros_plan_as_in_process_and_each_node_heard_its_share(ros_loopback: Loopback) -> None:
    got = ros_loopback.run(guided_over_ros, timeout=150)
    output, ledger, _ = _solve(plugins.DATASETS.get("builtin")().generated(*GUIDED_MAZE))
    assert output.status == "solved"
    assert got["paths"] == [[list(c) for c in p] for p in output.paths]
    assert got["ledger"] == _record(ledger)
    guided = [d for d in ledger if d.kind == "guided-route"]
    assert len(guided) == 2 and sum(d.information_units for d in guided) == 3
    for agent, counted in enumerate(got["heard"]):
        assert counted["by_kind"] == _by_kind(ledger.addressed_to(agent))
    assert got["exited"] == [0] * 8


def test_the_joint_step_over_ros_plans_as_in_process_and_each_node_heard_its_share(ros_loopback: Loopback) -> None:
    got = ros_loopback.run(joint_step_over_ros, timeout=150)
    instance = plugins.DATASETS.get("builtin")().generated(*GUIDED_MAZE)
    output, ledger, stats = _solve(instance, together_share=0.0)
    assert output.status == "solved" and stats["moved_together"] > 0 and not validate(instance, output.paths)
    assert got["paths"] == [[list(c) for c in p] for p in output.paths]
    assert got["ledger"] == _record(ledger)
    assert any(d.kind == "joint-step" for d in ledger)
    for agent, counted in enumerate(got["heard"]):
        assert counted["by_kind"] == _by_kind(ledger.addressed_to(agent))
        assert counted["information_units"] == sum(d.information_units for d in ledger.addressed_to(agent))
    assert got["exited"] == [0] * 8


def test_agent_nodes_started_on_the_robots_serve_run_after_run(ros_loopback: Loopback) -> None:
    got = ros_loopback.run(nodes_already_running, timeout=120)
    for scen in (1, 3):
        run = got["runs"][str(scen)]
        output, ledger, _ = _solve(_lab(scen))
        assert run["status"] == output.status == "solved" and len(ledger) > 0
        assert run["paths"] == [[list(c) for c in p] for p in output.paths]  # the second run starts afresh
        assert run["ledger"] == _record(ledger)
        assert run["stats"]["alerts_heard"] == len(ledger) and run["stats"]["iu_heard"] == ledger.information_units
    assert got["alive"] == [True] * 5  # a stop ends the run, not the node
    assert got["codes"] == [0] * 5


def test_a_missing_or_dead_agent_node_is_one_clear_error(ros_loopback: Loopback) -> None:
    said = ros_loopback.run(missing_and_dead_nodes, timeout=120)
    assert said["missing"] == "transport=ros: the agent node of robot5 did not answer in 15 s"
    assert said["dead"] == "transport=ros: the agent node of robot3 exited (-9)"


def test_lab_problems_over_ros_on_the_cli_count_what_the_ledger_counts(ros_loopback: Loopback) -> None:
    ros.require_ros("irobot_create_msgs")
    got = ros_loopback.run(lab_on_the_cli, timeout=240)
    assert [r["status"] for r in got["runs"]] == ["solved"] * 5
    for run in got["runs"]:
        _, ledger, _ = _solve(_lab(run["scen"]))
        assert run["stats"]["alerts_heard"] == len(ledger)
        assert run["stats"]["iu_heard"] == run["information_units"] == ledger.information_units
    assert sum(r["stats"]["iu_heard"] for r in got["runs"]) > 0  # some problem needed alerts
    report = got["execute"]
    first = got["runs"][0]
    assert report["planning_heard"] == {
        "planning_messages": first["stats"]["alerts_heard"],
        "information_units": first["information_units"],
    }
    assert report["status"] == "completed" and report["execution_messages"] == 5 * report["makespan"]
    assert "the agent nodes heard" in got["said"]


def test_wire_carries_a_disclosure_and_a_map_unchanged() -> None:
    items = np.array([[2, 3, 4, 5], [1, 0, 0, -1]], dtype=np.int32)
    disclosure = Disclosure(0, "dynamic-subpath", items, 7)
    message = wire.decode(wire.encode(wire.Op.ALERT, **wire.alert_fields(disclosure, 3)))
    assert message["op"] == "alert" and message["id"] == 3
    back = wire.disclosure_of(message, 0)
    assert back.kind == disclosure.kind and back.at == 7 and np.array_equal(back.items, items)
    grid = _maze().grid
    assert np.array_equal(wire.grid_of(grid.name, wire.grid_rows(grid)).free, grid.free)


def test_an_agent_node_holds_nothing_of_the_coordinator() -> None:
    """The node's module reaches neither the coordinator nor other agents' plans (the information boundary)."""
    assert not {"Coordinator", "Occupancy", "detect", "ros_agents"} & set(vars(agent_node))


def test_transport_ros_without_rclpy_is_refused_before_any_run(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    from harness.testing.fixtures import harness, user_error

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "rclpy" else find_spec(name, *a))
    done = harness("run", "--solver", "icmapf", "--dataset", "lab", "--scen", "1", "--param", "transport=ros")
    user_error(done, "--param transport=ros needs rclpy, which is not installed: pip install 'mapf-harness[ros]'")
