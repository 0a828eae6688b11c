"""The paper's learned single-agent planner: its networks (``nets``, torch) and
its training environment (``env``, numpy only)."""

from __future__ import annotations

from collections.abc import Callable

import click

from harness import Planner, hookimpl

from .planner import RLPlanner


@hookimpl
def register_planners(register: Callable[[type[Planner]], None]) -> None:
    register(RLPlanner)


@hookimpl
def register_commands(cli: click.Group) -> None:
    """``harness train`` (its module imports torch only when the command runs)."""
    from .cli import command

    cli.add_command(command)
