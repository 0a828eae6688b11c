"""The messages between the IC-MAPF coordinator node and the agent nodes
(``transport = "ros"``), as JSON text in ``std_msgs/String``.

Each agent node lives in its robot's namespace (``/robotN``) and is reached on
two topics of its own, ``/robotN/icmapf/to_agent`` and
``/robotN/icmapf/to_coordinator``; no agent subscribes to another's. What the
coordinator sends an agent:

- ``setup``: the static map, the agent's own start and goal, its planner and
  the run it belongs to (no IU; a node serving run after run starts afresh);
- ``alert``: one ledger disclosure, numbered, with its items ``(about, row,
  col, timestep)``: the only other-agent information on the wire, one planning
  message each, its items the IU;
- ``plan``: the plan the coordinator committed for the agent (its own path);
- ``plan_alone``, ``replan``, ``parking_routes``, ``yield_plan``: a request
  (numbered) that the agent answers on its own topic; a replan names the alerts
  it obeys by number, so nothing is sent twice;
- ``stop``: answered with what the node heard in this run (``Heard``).

What an agent sends back: ``{"reply": REQUEST, "run": RUN, ...}`` with
``plan``, ``routes``, ``summary`` or ``error``; answers of another run are
ignored (a node serving run after run keeps its earlier answers on its topic).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from harness import Disclosure
from harness.model import Cell, GridMap

TO_AGENT = "icmapf/to_agent"
TO_COORDINATOR = "icmapf/to_coordinator"
NODE_NAME = "icmapf_agent"
DEADLINE = "deadline"  # the ``error`` of a reply whose planning ran out of time


class Op(StrEnum):
    SETUP = "setup"
    ALERT = "alert"
    PLAN = "plan"
    PLAN_ALONE = "plan_alone"
    REPLAN = "replan"
    PARKING_ROUTES = "parking_routes"
    YIELD_PLAN = "yield_plan"
    STOP = "stop"


@dataclass(frozen=True)
class Heard:
    """What one agent node heard from the coordinator, counted from the messages themselves."""

    alerts: int  # planning messages: alert messages received
    information_units: int  # items in them
    by_kind: dict[str, int]  # IU by ledger kind
    messages: int  # every message received, alerts and requests included

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def encode(op: Op, **fields: Any) -> str:
    return json.dumps({"op": op.value, **fields}, separators=(",", ":"))


def encode_reply(request: int, run: str | None, **fields: Any) -> str:
    return json.dumps({"reply": request, "run": run, **fields}, separators=(",", ":"))


def decode(text: str) -> dict[str, Any]:
    message = json.loads(text)
    if not isinstance(message, dict):
        raise ValueError(f"not a message object: {text[:80]!r}")
    return message


def alert_fields(disclosure: Disclosure, number: int) -> dict[str, Any]:
    return {"id": number, "kind": disclosure.kind, "at": disclosure.at, "items": disclosure.items.tolist()}


def disclosure_of(message: dict[str, Any], recipient: int) -> Disclosure:
    """An ``alert`` message back as the disclosure it carries."""
    items = np.asarray(message["items"], dtype=np.int32).reshape(-1, 4)
    return Disclosure(recipient, str(message["kind"]), items, int(message["at"]))


def cells(values: Any) -> list[Cell]:
    return [(int(r), int(c)) for r, c in values]


def grid_rows(grid: GridMap) -> list[str]:
    return ["".join("." if free else "@" for free in row) for row in grid.free]


def grid_of(name: str, rows: list[str]) -> GridMap:
    return GridMap(name, np.array([[ch == "." for ch in row] for row in rows], dtype=bool))


def qos() -> Any:
    """Reliable and transient-local, deep enough for a whole planning run: a node
    that matches late still hears what was sent before."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        depth=10000,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
