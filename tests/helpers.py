"""Hand-made grids and instances shared by the tests."""

from __future__ import annotations

import numpy as np

from harness.model import GridMap, Instance, Provenance


def grid(*rows: str, name: str = "hand") -> GridMap:
    return GridMap(name, np.array([[ch == "." for ch in row] for row in rows], dtype=bool))


def instance(g: GridMap, starts: list[tuple[int, int]], goals: list[tuple[int, int]]) -> Instance:
    return Instance(g, tuple(starts), tuple(goals), Provenance("test", g.name, len(starts)))


def kill_after_finished(command: list[str], count: int) -> None:
    """Start ``command``, SIGKILL it once it has printed ``count`` Finished lines."""
    import os
    import signal
    import subprocess

    process = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    assert process.stderr is not None
    finished = 0
    for line in process.stderr:
        finished += line.startswith("Finished")
        if finished == count:
            os.kill(process.pid, signal.SIGKILL)
            break
    process.wait()
    assert process.returncode == -signal.SIGKILL


def run_into(out: object, solvers: tuple[str, ...], *args: str) -> None:
    """``harness run`` of each solver with ``args`` into the results file ``out``."""
    from click.testing import CliRunner

    from harness.cli import build

    for solver in solvers:
        done = CliRunner().invoke(build(), ["run", "--solver", solver, *args, "--out", str(out)], catch_exceptions=False)
        assert done.exit_code == 0, done.output
