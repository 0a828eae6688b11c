"""One IC-MAPF agent as its own ROS 2 node: ``python -m harness_icmapf.agent_node --namespace robot1``.

It runs on the robot (or, in a rehearsal, as its own process on the host) and
holds an ``Agent`` built from what the coordinator's ``setup`` gives it: the
static map and the agent's own start and goal. Everything it learns about
other agents arrives as ``alert`` messages on its own topic (``wire``); it
plans alone (S1) and replans (S4) itself and sends back only its own plans.
On ``stop`` it answers with what it heard, counted from the messages.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from typing import Any

from harness.search import DeadlineExceeded

from . import planner_factory
from .agent import Agent, AgentView, Alert
from .wire import (
    DEADLINE,
    NODE_NAME,
    TO_AGENT,
    TO_COORDINATOR,
    Heard,
    Op,
    cells,
    decode,
    disclosure_of,
    encode_reply,
    grid_of,
    qos,
)

Handler = Callable[[dict[str, Any]], dict[str, Any] | None]


class AgentNode:
    """The node: its two topics and the agent behind them."""

    def __init__(self, context: Any, namespace: str, once: bool = False) -> None:
        from rclpy.node import Node
        from std_msgs.msg import String

        self.node: Any = Node(
            NODE_NAME, namespace=f"/{namespace}", context=context, start_parameter_services=False, enable_rosout=False
        )
        self.out = self.node.create_publisher(String, TO_COORDINATOR, qos())
        self.node.create_subscription(String, TO_AGENT, self._heard, qos())
        self.agent: Agent | None = None
        self.run: str | None = None  # the planning run the agent belongs to (a fresh setup starts another)
        self.alerts: dict[int, Any] = {}
        self.by_kind: Counter[str] = Counter()
        self.messages = 0
        self.once = once  # stop after the first run (a node a rehearsal started), else serve run after run
        self.running = True
        self.handlers: dict[str, Handler] = {
            Op.SETUP.value: self._setup,
            Op.ALERT.value: self._alert,
            Op.PLAN.value: self._plan,
            Op.PLAN_ALONE.value: self._plan_alone,
            Op.REPLAN.value: self._replan,
            Op.PARKING_ROUTES.value: self._parking_routes,
            Op.YIELD_PLAN.value: self._yield_plan,
            Op.STOP.value: self._stop,
        }

    def _heard(self, msg: Any) -> None:
        from std_msgs.msg import String

        message = decode(msg.data)
        try:
            answer = self.handlers[message["op"]](message)
        except DeadlineExceeded:
            answer = {"error": DEADLINE}
        except Exception as error:  # the coordinator reports it; the node stays up for the next request
            answer = {"error": f"{type(error).__name__}: {error}"}
        self.messages += 1
        if answer is not None and "request" in message:
            self.out.publish(String(data=encode_reply(message["request"], self.run, **answer)))

    # --- what the coordinator sends ----------------------------------------------------

    def _setup(self, message: dict[str, Any]) -> dict[str, Any]:
        """A new run's agent, from nothing but this message; a repeated setup of the same run changes nothing."""
        if message["run"] != self.run:
            grid = grid_of(message["map_name"], message["map"])
            (start,), (goal,) = cells([message["start"]]), cells([message["goal"]])
            view = AgentView(grid, int(message["agent"]), start, goal)
            self.agent = Agent(view, planner_factory(message["planner"])())
            self.run, self.alerts, self.by_kind, self.messages = message["run"], {}, Counter(), 0
        return {"ready": True}

    def _alert(self, message: dict[str, Any]) -> None:
        disclosure = disclosure_of(message, self._agent().view.agent)
        self.alerts[int(message["id"])] = disclosure
        self.by_kind[disclosure.kind] += disclosure.information_units
        self._agent().tell(disclosure)

    def _plan(self, message: dict[str, Any]) -> None:
        self._agent().adopt(cells(message["plan"]))

    def _plan_alone(self, message: dict[str, Any]) -> dict[str, Any]:
        plan = self._agent().plan_alone(int(message["start_time"]), _deadline(message))
        return {"plan": plan}

    def _replan(self, message: dict[str, Any]) -> dict[str, Any]:
        alert = Alert(
            rewind_to=int(message["rewind_to"]),
            window_end=int(message["window_end"]),
            to_goal=bool(message["to_goal"]),
            static=tuple(self.alerts[int(i)] for i in message["static"]),
            forever=bool(message["forever"]),
            dynamic=tuple(self.alerts[int(i)] for i in message["dynamic"]),
            margin=None if message.get("margin") is None else int(message["margin"]),
        )
        return {"plan": self._agent().replan(alert, _deadline(message))}

    def _parking_routes(self, message: dict[str, Any]) -> dict[str, Any]:
        occupied = self.alerts[int(message["occupied"])]
        return {"routes": self._agent().parking_routes(int(message["t0"]), occupied, int(message["radius"]))}

    def _yield_plan(self, message: dict[str, Any]) -> dict[str, Any]:
        plan = self._agent().yield_plan(int(message["t0"]), cells(message["route"]), int(message["wait"]))
        return {"plan": plan}

    def _stop(self, message: dict[str, Any]) -> dict[str, Any]:
        self.running = not self.once
        return {"summary": self.heard().to_json()}

    def heard(self) -> Heard:
        return Heard(len(self.alerts), sum(self.by_kind.values()), dict(self.by_kind), self.messages)

    def _agent(self) -> Agent:
        if self.agent is None:
            raise RuntimeError("no setup received yet")
        return self.agent


def _deadline(message: dict[str, Any]) -> float:
    """The coordinator's deadline as this node's own clock (the request says how many seconds are left)."""
    return time.monotonic() + float(message["seconds"])


def main(argv: Sequence[str] | None = None) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor

    parser = argparse.ArgumentParser(prog="python -m harness_icmapf.agent_node", description=__doc__.split("\n")[0])
    parser.add_argument("--namespace", required=True, help="the robot's namespace, e.g. robot1")
    parser.add_argument("--parent", type=int, help="exit when this process is gone (a rehearsal's host)")
    parser.add_argument("--once", action="store_true", help="exit after one planning run (default: serve runs)")
    args = parser.parse_args(argv)
    context = Context()
    rclpy.init(context=context)
    node = AgentNode(context, args.namespace, args.once)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node.node)

    def stop(signum: int, frame: Any) -> None:
        node.running = False

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    print("ready", flush=True)
    try:
        while node.running and (args.parent is None or os.getppid() == args.parent):
            executor.spin_once(timeout_sec=0.1)
        node.out.wait_for_all_acked(Duration(seconds=1))  # the last answer reaches the coordinator first
    finally:
        executor.shutdown(timeout_sec=1.0)
        # The process ends here without destroying its node: after a SIGTERM, rclpy's destroy_node once
        # spun for good in CI waiting for the node's handle (holding the GIL), and the node dies with
        # the process anyway.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)


if __name__ == "__main__":
    main(sys.argv[1:])
