"""``harness validate``: check a mapf-visualizer solution file with the independent validator."""

from __future__ import annotations

import click

from ..errors import HarnessError
from ..instances import from_scen
from ..model import Provenance, costs
from ..movingai import read_map, read_scen
from ..results.formats import read_visualizer
from ..validate import validate


@click.command("validate")
@click.option("--map", "map_file", required=True, type=click.Path(dir_okay=False), help="The .map file.")
@click.option("--scen", "scen_file", required=True, type=click.Path(dir_okay=False), help="The .scen file.")
@click.option("--agents", required=True, type=int, help="Use the first N rows of the scenario.")
@click.option("--solution", required=True, type=click.Path(dir_okay=False), help="mapf-visualizer solution file.")
def command(map_file: str, scen_file: str, agents: int, solution: str) -> None:
    """Exit 0 when the solution is valid, 1 with the violations listed when not."""
    if agents < 1:
        raise HarnessError(f"--agents {agents}: must be at least 1")
    grid = read_map(map_file)
    provenance = Provenance("file", grid.name, agents)
    instance = from_scen(grid, read_scen(scen_file), agents, provenance, scen_file)
    paths = read_visualizer(solution)
    if len(paths) != agents:
        raise HarnessError(f"{solution}: has {len(paths)} agents, --agents says {agents}")
    violations = validate(instance, paths)
    if violations:
        for violation in violations:
            click.echo(str(violation))
        click.echo(
            f"invalid: {len(violations)} violation(s)" + (" (first 100 shown)" if len(violations) >= 100 else "")
        )
        raise SystemExit(1)
    per_agent = costs(paths, instance.goals)
    click.echo(f"valid: {agents} agents, makespan {max(per_agent)}, sum of costs {sum(per_agent)}")
