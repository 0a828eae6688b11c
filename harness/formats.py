"""The mapf-visualizer plain-text solution format (Kei18).

One line per timestep, ``t:(x,y),(x,y),...,`` with x = column and y = row;
lines without ``:(`` are headers and are ignored. Every line lists every agent.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Sequence

from .errors import HarnessError
from .model import Instance, Path as AgentPath, costs, position

_STEP = re.compile(r"^\s*(\d+)\s*:(.*)$")
_CELL = re.compile(r"\(\s*(-?\d+)\s*,\s*(-?\d+)\s*\)\s*(?:,\s*|$)")


def read_visualizer(path: str | Path) -> list[list[tuple[int, int]]]:
    """Paths (as ``(row, col)``) from a mapf-visualizer file."""
    path = Path(path)
    try:
        text = path.read_text(errors="replace")
    except OSError as error:
        raise HarnessError(f"{path}: cannot read: {error.strerror}") from None
    columns: list[list[tuple[int, int]]] | None = None
    expected_t = 0
    for number, line in enumerate(text.splitlines(), start=1):
        if ":(" not in line.replace(" ", ""):
            continue
        match = _STEP.match(line)
        if not match:
            raise HarnessError(f"{path}:{number}: expected 't:(x,y),(x,y),...'")
        t, rest = int(match[1]), match[2].strip()
        if t != expected_t:
            raise HarnessError(f"{path}:{number}: timestep {t}, expected {expected_t}")
        cells = []
        position_in_line = 0
        for cell in _CELL.finditer(rest):
            if cell.start() != position_in_line:
                break
            cells.append((int(cell[2]), int(cell[1])))
            position_in_line = cell.end()
        if position_in_line != len(rest) or not cells:
            raise HarnessError(f"{path}:{number}: cannot read the cell list {rest!r}")
        if columns is None:
            columns = [[] for _ in cells]
        if len(cells) != len(columns):
            raise HarnessError(f"{path}:{number}: {len(cells)} agents on this line, {len(columns)} on the first")
        for agent, cell in enumerate(cells):
            columns[agent].append(cell)
        expected_t += 1
    if columns is None:
        raise HarnessError(f"{path}: no 't:(x,y),...' lines; is this a mapf-visualizer solution file?")
    return columns


def write_visualizer(instance: Instance, paths: Sequence[AgentPath], solver: str = "", comp_time_ms: int = 0) -> str:
    """The text of a mapf-visualizer file, finished agents padded with their goal."""
    per_agent = costs(paths, instance.goals)
    horizon = max(len(p) for p in paths)
    lines = [
        f"agents={instance.agents}",
        f"map_file={instance.grid.name}.map",
        f"solver={solver}",
        "solved=1",
        f"soc={sum(per_agent)}",
        f"makespan={max(per_agent, default=0)}",
        f"comp_time={comp_time_ms}",
        "solution=",
    ]
    for t in range(horizon):
        cells = "".join(f"({c},{r})," for r, c in (position(p, t) for p in paths))
        lines.append(f"{t}:{cells}")
    return "\n".join(lines) + "\n"
