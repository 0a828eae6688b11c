"""Replay action sequences in pogema; run by ``tests/test_rollout.py`` under a
pogema interpreter (pogema pins numpy and pydantic versions this project
cannot install beside its own, so it lives in a separate environment and this
script imports nothing of the harness).

Reads from stdin a JSON list of cases, each ``{"map": rows of 0 (free) and 1
(blocked), "starts": [[row, col], ...], "goals": [[row, col], ...],
"actions": one list of action codes per step, "collision_system": pogema's
name, "obs_radius": int}``, and writes a JSON list with, per case,
``{"positions": [[[row, col], ...] per step, from the start], "success": bool}``
(under ``"results"``, beside pogema's ``"version"``).

The rules are pogema's with ``on_target="nothing"`` (an agent on its goal is
an ordinary agent, the episode ends when all are on their goals at once);
an agent standing on its goal is made to wait (its action replaced by 0,
pogema's stay), which is how an agent stays at its goal in the harness. The
replay stops when every agent is on its goal, before the next action, as the
harness's rollout does. pogema pads the map with ``obs_radius`` cells and a
wall, and keeps positions in the padded frame: positions are read back with
``ignore_borders=True``, in the map's own frame.
"""

from __future__ import annotations

import json
import sys
from typing import Any

import pogema
from pogema import GridConfig, pogema_v0


def replay(case: dict[str, Any]) -> dict[str, Any]:
    """One case's positions per step and success."""
    config = GridConfig(
        map=case["map"],
        agents_xy=case["starts"],
        targets_xy=case["goals"],
        on_target="nothing",
        collision_system=case["collision_system"],
        obs_radius=case["obs_radius"],
        max_episode_steps=len(case["actions"]) + 1,
        seed=0,
    )
    env = pogema_v0(config)
    env.reset()
    goals = [list(goal) for goal in case["goals"]]
    positions = [_positions(env)]
    for actions in case["actions"]:
        here = positions[-1]
        if here == goals:
            break
        waits = [0 if cell == goal else int(action) for cell, goal, action in zip(here, goals, actions)]
        env.step(waits)
        positions.append(_positions(env))
    return {"positions": positions, "success": positions[-1] == goals}


def _positions(env: Any) -> list[list[int]]:
    return [[int(row), int(col)] for row, col in env.unwrapped.grid.get_agents_xy(ignore_borders=True)]


if __name__ == "__main__":
    results = [replay(case) for case in json.load(sys.stdin)]
    json.dump({"version": pogema.__version__, "results": results}, sys.stdout)
