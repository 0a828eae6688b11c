"""``harness robots``: preparing this machine for the ROS 2 robots (``harness robots setup``)."""

from __future__ import annotations

import click

from .. import robots_setup


@click.group("robots")
def command() -> None:
    """Prepare this machine for the TurtleBot4 executor's ROS 2 modes."""


@command.command("setup")
@click.option("--force", is_flag=True, help="Rebuild even when the package is already installed.")
def setup(force: bool) -> None:
    """Build irobot_create_msgs into this venv.

    Generates the ResetPose and EStop services with the pip-installed rosidl tools. Needs the ros extra
    (pip install 'mapf-harness[ros]'), cmake, ninja and a C/C++ compiler; does nothing when already installed."""
    result = robots_setup.setup(force=force)
    services = ", ".join(result.services)
    if result.built:
        click.echo(f"{robots_setup.PACKAGE} ({services}) built and installed into {result.prefix}")
    else:
        click.echo(f"{robots_setup.PACKAGE} ({services}) already installed in {result.prefix}")
