"""The mapf-visualizer plain-text solution format (Kei18).

One line per timestep, ``t:(x,y),(x,y),...,`` with x = column and y = row;
lines without ``:(`` (blanks allowed between) are headers and are ignored. Every line lists every agent.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

from ..errors import HarnessError
from ..model import Instance, costs, position
from ..model import Path as AgentPath

# ASCII digits only, at most 18 of them: no timestep or coordinate is longer (and int() refuses beyond 4300).
_STEP = re.compile(r"^\s*(\d{1,18})\s*:(.*)$", re.ASCII)
_LINE_END = re.compile(r"\r\n|\r|\n")
_HAS_CELLS = re.compile(r":\s*\(")
_CELL = re.compile(r"\(\s*(-?\d{1,18})\s*,\s*(-?\d{1,18})\s*\)\s*(?:,\s*|$)", re.ASCII)


def read_visualizer(path: str | Path) -> list[list[tuple[int, int]]]:
    """Paths (as ``(row, col)``) from a mapf-visualizer file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise HarnessError(f"{path}: no such file") from None
    except OSError as error:
        raise HarnessError(f"{path}: cannot read: {error.strerror}") from None
    columns: list[list[tuple[int, int]]] | None = None
    expected_t = 0
    # Lines end at \n, \r\n or \r only (not at form feeds and the like, as str.splitlines() has it), so
    # the line numbers in messages are an editor's.
    for number, line in enumerate(_LINE_END.split(text), start=1):
        if not _HAS_CELLS.search(line):
            continue
        match = _STEP.match(line)
        if not match:
            raise HarnessError(f"{path}:{number}: expected 't:(x,y),(x,y),...'")
        t, rest = int(match[1]), match[2].strip()
        if t != expected_t:
            raise HarnessError(f"{path}:{number}: timestep {t}, expected {expected_t}")
        cells = []
        position_in_line = 0
        for found in _CELL.finditer(rest):
            if found.start() != position_in_line:
                break
            cells.append((int(found[2]), int(found[1])))
            position_in_line = found.end()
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


# --- MAPF tracker (mapf.info) plans ------------------------------------------------------------

#: Motion letters: up is y - 1 (one row up), down y + 1, left x - 1, right x + 1.
MOVES = {(-1, 0): "u", (1, 0): "d", (0, -1): "l", (0, 1): "r", (0, 0): "w"}
TRACKER_FIELDS = ("map_name", "scen_type", "type_id", "agents", "solution_cost", "solution_plan")
_RUN = re.compile(r"(\d{0,18})([udlrw])", re.ASCII)
#: The most timesteps one motion string may describe; a longer one is refused before it is expanded.
MAX_PLAN_STEPS = 1_000_000


def tracker_plan(path: AgentPath, rle: bool = False) -> str:
    """One agent's motion string, up to the moment it comes to rest at its goal."""
    end = len(path) - 1
    while end > 0 and path[end - 1] == path[-1]:
        end -= 1
    letters = []
    for (r0, c0), (r1, c1) in zip(path[:end], path[1 : end + 1]):
        move = MOVES.get((r1 - r0, c1 - c0))
        if move is None:
            raise ValueError(f"not a unit move: {(r0, c0)} -> {(r1, c1)}")
        letters.append(move)
    text = "".join(letters)
    if not rle:
        return text
    encoded, i = [], 0
    while i < len(text):
        j = i
        while j < len(text) and text[j] == text[i]:
            j += 1
        encoded.append(f"{j - i if j - i > 1 else ''}{text[i]}")
        i = j
    return "".join(encoded)


def read_tracker_plan(text: str, start: tuple[int, int]) -> list[tuple[int, int]]:
    """The cells a motion string (plain or run-length encoded) visits from ``start``."""
    compact = text.strip()
    position_in_text, cells = 0, [start]
    step = {letter: delta for delta, letter in MOVES.items()}
    for match in _RUN.finditer(compact):
        if match.start() != position_in_text:
            break
        position_in_text = match.end()
        repeat = int(match[1] or 1)
        if len(cells) - 1 + repeat > MAX_PLAN_STEPS:
            raise HarnessError(f"motion string {text[:20]!r}...: more than {MAX_PLAN_STEPS} moves")
        for _ in range(repeat):
            dr, dc = step[match[2]]
            r, c = cells[-1]
            cells.append((r + dr, c + dc))
    if position_in_text != len(compact):
        raise HarnessError(f"motion string {text!r}: unexpected {compact[position_in_text:][:10]!r}")
    return cells


def tracker_row(instance: Instance, paths: Sequence[AgentPath], rle: bool = False) -> dict[str, str]:
    """One submission row: the instance named as the tracker names it, and a plan per agent."""
    p = instance.provenance
    if p.scen is None or p.scen_type is None:
        raise HarnessError(f"{p.label}: the MAPF tracker takes MovingAI scenario instances, not generated ones")
    return {
        "map_name": p.map,
        "scen_type": p.scen_type,
        "type_id": str(p.scen),
        "agents": str(instance.agents),
        "solution_cost": str(sum(costs(paths, instance.goals))),
        "solution_plan": "\n".join(tracker_plan(path, rle) for path in paths),
    }
