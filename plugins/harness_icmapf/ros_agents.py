"""The coordinator's side of ``transport = "ros"``: one node on the host and one
``RemoteAgent`` per agent, reaching that agent's own node (``agent_node``) in
its robot's namespace over the messages of ``wire``.

The coordinator runs unchanged: it calls a ``RemoteAgent`` as it would an
in-process ``Agent``, and each call becomes a message. Every disclosure the
coordinator makes is sent as one ``alert``, at the moment it is made; requests
name alerts by number. When planning ends each agent node says what it heard
(``Heard``), counted from the messages it received, which is what the run's
``alerts_heard`` and ``iu_heard`` statistics are.

Agent nodes are started here, one process each (``spawn``: a rehearsal), or
are already running on the robots (``running``: started there with
``python -m harness_icmapf.agent_node --namespace robotN``).
"""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from typing import IO, Any

from harness import Disclosure, Instance
from harness.errors import HarnessError
from harness.model import Cell
from harness.search import DeadlineExceeded

from .agent import Alert
from .wire import DEADLINE, TO_AGENT, TO_COORDINATOR, Heard, Op, alert_fields, cells, decode, encode, grid_rows, qos

ANSWER_S = 30.0  # wall seconds for an agent node to answer its setup, or its stop
RESEND_S = 1.0  # wall seconds between repeats of a setup not yet answered
GRACE_S = 5.0  # wall seconds past the deadline an agent node has to say it ran out of time


class AgentNodes:
    """The coordinator's node, the agent nodes' processes (when spawned) and one ``RemoteAgent`` each."""

    def __init__(self, instance: Instance, planner: str, deadline: float, spawn: bool, prefix: str = "robot"):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        self.deadline = deadline
        self.run = uuid.uuid4().hex  # nodes that serve run after run start afresh; answers to other runs are ignored
        self.context = Context()
        rclpy.init(context=self.context)
        self.node: Any = Node(
            "icmapf_coordinator", context=self.context, start_parameter_services=False, enable_rosout=False
        )
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.numbers = itertools.count(1)
        names = [f"{prefix}{a + 1}" for a in range(len(instance.starts))]
        self.logs = [tempfile.TemporaryFile() for _ in names] if spawn else []
        self.processes = [_spawn(name, log) for name, log in zip(names, self.logs)]
        self.agents = [RemoteAgent(self, a, name) for a, name in enumerate(names)]
        try:
            self._setup(instance, planner)
        except BaseException:
            self.close()
            raise

    def _setup(self, instance: Instance, planner: str) -> None:
        rows, run = grid_rows(instance.grid), self.run
        began = time.monotonic()
        for agent, start, goal in zip(self.agents, instance.starts, instance.goals):
            fields = {"agent": agent.index, "map_name": instance.grid.name, "map": rows, "planner": planner, "run": run}
            number = next(self.numbers)
            while number not in agent.replies:
                agent.send(Op.SETUP, request=number, start=start, goal=goal, **fields)
                self._serve(agent, number, time.monotonic() + RESEND_S)
                if time.monotonic() - began > ANSWER_S:
                    raise HarnessError(
                        f"transport=ros: the agent node of {agent.name} did not answer in {ANSWER_S:g} s"
                    )
            self._answer(agent, agent.replies.pop(number))

    def ask(self, agent: RemoteAgent, op: Op, **fields: Any) -> dict[str, Any]:
        """Send a request and wait for its answer; DeadlineExceeded when planning ran out of time."""
        number = next(self.numbers)
        agent.send(op, request=number, seconds=max(0.0, self.deadline - time.monotonic()), **fields)
        self._serve(agent, number, self.deadline + GRACE_S)
        if number not in agent.replies:
            raise DeadlineExceeded
        return self._answer(agent, agent.replies.pop(number))

    def _serve(self, agent: RemoteAgent, number: int, until: float) -> None:
        """Spin until ``agent`` answered request ``number`` or ``until`` (wall) passed."""
        process = self.processes[agent.index] if self.processes else None
        while number not in agent.replies and time.monotonic() < until:
            self.executor.spin_once(timeout_sec=0.01)
            if process is not None and process.poll() is not None:
                said = _last_line(self.logs[agent.index])
                raise HarnessError(
                    f"transport=ros: the agent node of {agent.name} exited ({process.returncode})"
                    + (f": {said}" if said else "")
                )

    @staticmethod
    def _answer(agent: RemoteAgent, reply: dict[str, Any]) -> dict[str, Any]:
        error = reply.get("error")
        if error == DEADLINE:
            raise DeadlineExceeded
        if error is not None:
            raise HarnessError(f"transport=ros: the agent node of {agent.name} failed: {error}")
        return reply

    def stop(self) -> list[Heard]:
        """Stop every agent node; what each heard."""
        self.deadline = time.monotonic() + ANSWER_S
        return [Heard(**self.ask(agent, Op.STOP)["summary"]) for agent in self.agents]

    def close(self) -> None:
        for process in self.processes:
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        for process in self.processes:
            try:
                process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        for log in self.logs:
            log.close()
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


class RemoteAgent:
    """An agent whose planning happens in its own node; a ``Planning`` to the coordinator."""

    def __init__(self, nodes: AgentNodes, index: int, name: str) -> None:
        from std_msgs.msg import String

        self.nodes, self.index, self.name = nodes, index, name
        self.out = nodes.node.create_publisher(String, f"/{name}/{TO_AGENT}", qos())
        nodes.node.create_subscription(String, f"/{name}/{TO_COORDINATOR}", self._heard, qos())
        self.replies: dict[int, dict[str, Any]] = {}
        self.told: list[Disclosure] = []  # the alerts sent, by number (kept, so identities stay unique)
        self.numbers: dict[int, int] = {}  # id(disclosure) -> its alert number

    def send(self, op: Op, **fields: Any) -> None:
        from std_msgs.msg import String

        self.out.publish(String(data=encode(op, **fields)))

    def _heard(self, msg: Any) -> None:
        reply = decode(msg.data)
        if reply.get("run") == self.nodes.run:  # a node's earlier runs stay on its (transient-local) topic
            self.replies[int(reply["reply"])] = reply

    def tell(self, disclosure: Disclosure) -> None:
        number = len(self.told)
        self.told.append(disclosure)
        self.numbers[id(disclosure)] = number
        self.send(Op.ALERT, **alert_fields(disclosure, number))

    def adopt(self, plan: list[Cell]) -> None:
        self.send(Op.PLAN, plan=plan)

    def plan_alone(self, start_time: int = 0, deadline: float | None = None) -> list[Cell] | None:
        return _plan(self.nodes.ask(self, Op.PLAN_ALONE, start_time=start_time))

    def replan(self, alert: Alert, deadline: float | None = None) -> list[Cell] | None:
        reply = self.nodes.ask(
            self,
            Op.REPLAN,
            rewind_to=alert.rewind_to,
            window_end=alert.window_end,
            to_goal=alert.to_goal,
            forever=alert.forever,
            margin=alert.margin,
            static=[self._number(d) for d in alert.static],
            dynamic=[self._number(d) for d in alert.dynamic],
        )
        return _plan(reply)

    def parking_routes(self, t0: int, occupied: Disclosure, radius: int) -> list[list[Cell]]:
        reply = self.nodes.ask(self, Op.PARKING_ROUTES, t0=t0, occupied=self._number(occupied), radius=radius)
        return [cells(route) for route in reply["routes"]]

    def yield_plan(self, t0: int, route: list[Cell], wait: int) -> list[Cell]:
        plan = _plan(self.nodes.ask(self, Op.YIELD_PLAN, t0=t0, route=route, wait=wait))
        assert plan is not None
        return plan

    def _number(self, disclosure: Disclosure) -> int:
        """The alert number of a disclosure already sent; only sent alerts may be named."""
        number = self.numbers.get(id(disclosure))
        if number is None or self.told[number] is not disclosure:
            raise RuntimeError(f"a request to {self.name} names a disclosure that was never sent to it")
        return number


def _plan(reply: dict[str, Any]) -> list[Cell] | None:
    plan = reply.get("plan")
    return None if plan is None else cells(plan)


def _spawn(name: str, log: IO[bytes]) -> subprocess.Popen[bytes]:
    """An agent node as its own process, which ends when this one does; its stderr goes to ``log``."""
    command = [sys.executable, "-m", "harness_icmapf.agent_node", "--namespace", name, "--once"]
    command += ["--parent", str(os.getpid())]
    return subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=log)


def _last_line(log: IO[bytes]) -> str:
    log.seek(0)
    lines = [line.strip() for line in log.read().decode(errors="replace").splitlines() if line.strip()]
    return lines[-1] if lines else ""
