"""The ``harness`` command line: a root group, one module per subcommand."""

from __future__ import annotations

import os
import sys
from typing import Any

import click

from .. import __version__, plugins
from ..errors import HarnessError


class HarnessGroup(click.Group):
    """Turns a ``HarnessError`` into one red line on stderr and exit code 2.

    Anything else is a bug and keeps its traceback; ``HARNESS_DEBUG=1`` shows
    the traceback of user errors too.
    """

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except HarnessError as error:
            if os.environ.get("HARNESS_DEBUG") not in (None, "", "0"):
                raise
            click.secho(f"Error: {error}", fg="red", err=True)
            sys.exit(2)
        except KeyboardInterrupt:
            click.secho("Interrupted: runs already recorded are kept; rerun the command to continue", err=True)
            sys.exit(130)


@click.group(cls=HarnessGroup)
@click.version_option(__version__, prog_name="harness")
def cli() -> None:
    """Compare MAPF methods on the MovingAI benchmark, including how much
    information about other agents each uses (Information Units)."""


def _build() -> click.Group:
    """Attach the built-in commands, then every plugin's (once)."""
    if cli.commands:
        return cli
    from . import datasets, execute, export, models, plot, plugins_command, robots, run, show, sweep, table, validate

    for module in (run, sweep, table, plot, export, show, plugins_command, datasets, models, validate, execute, robots):
        cli.add_command(module.command)
    try:
        plugins.add_commands(cli)
    except HarnessError as error:
        click.secho(f"Error: {error}", fg="red", err=True)
        sys.exit(2)
    return cli


def build() -> click.Group:
    return _build()


def main() -> None:
    _build()()
