"""Readers and writers for the MovingAI ``.map`` and ``.scen`` formats.

Files are read exactly as the benchmark distributes them: CRLF line ends,
trailing spaces and every blocked character are accepted; anything else is a
``HarnessError`` naming the file and the line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import HarnessError
from .model import GridMap

FREE_CHARS = frozenset(".G")
BLOCKED_CHARS = frozenset("@OTSW")


def _lines(path: Path) -> list[str]:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise HarnessError(f"{path}: no such file") from None
    except OSError as error:
        raise HarnessError(f"{path}: cannot read: {error.strerror}") from None
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError as error:
        line = data[: error.start].count(b"\n") + 1
        raise HarnessError(f"{path}:{line}: not an ASCII text file") from None
    return [line.rstrip() for line in text.replace("\r\n", "\n").replace("\r", "\n").split("\n")]


def _header_int(path: Path, lines: list[str], number: int, key: str) -> int:
    if number >= len(lines):
        raise HarnessError(f"{path}:{number + 1}: missing '{key} N' line")
    words = lines[number].split()
    if len(words) != 2 or words[0] != key:
        raise HarnessError(f"{path}:{number + 1}: expected '{key} N', found {lines[number]!r}")
    try:
        value = int(words[1])
    except ValueError:
        raise HarnessError(f"{path}:{number + 1}: {key} {words[1]!r} is not an integer") from None
    if value <= 0:
        raise HarnessError(f"{path}:{number + 1}: {key} must be positive, got {value}")
    return value


def read_map(path: str | Path, name: str | None = None) -> GridMap:
    """Parse a ``.map`` file; ``.`` and ``G`` are free, ``@ O T S W`` blocked."""
    path = Path(path)
    lines = _lines(path)
    while lines and not lines[-1]:
        lines.pop()
    if not lines or lines[0].split() != ["type", "octile"]:
        found = lines[0] if lines else ""
        raise HarnessError(f"{path}:1: expected 'type octile', found {found!r}")
    height = _header_int(path, lines, 1, "height")
    width = _header_int(path, lines, 2, "width")
    if len(lines) < 4 or lines[3].strip() != "map":
        raise HarnessError(f"{path}:4: expected 'map'")
    rows = lines[4 : 4 + height]
    if len(rows) < height:
        raise HarnessError(f"{path}: has {len(rows)} map rows, the header says height {height}")
    free = np.zeros((height, width), dtype=bool)
    for r, row in enumerate(rows):
        number = r + 5
        if len(row) != width:
            raise HarnessError(f"{path}:{number}: row has {len(row)} cells, the header says width {width}")
        for c, char in enumerate(row):
            if char in FREE_CHARS:
                free[r, c] = True
            elif char not in BLOCKED_CHARS:
                raise HarnessError(f"{path}:{number}: unknown map character {char!r} in column {c}")
    for extra, line in enumerate(lines[4 + height :], start=5 + height):
        if line:
            raise HarnessError(f"{path}:{extra}: more map rows than the header's height {height}")
    return GridMap(name or path.stem, free)


def write_map(grid: GridMap, path: str | Path) -> None:
    rows = ["".join("." if f else "@" for f in line) for line in grid.free]
    text = f"type octile\nheight {grid.height}\nwidth {grid.width}\nmap\n" + "\n".join(rows) + "\n"
    Path(path).write_text(text)


@dataclass(frozen=True)
class ScenRow:
    """One scenario row; ``x`` is the column and ``y`` the row, as in the file."""

    bucket: int
    map: str
    width: int
    height: int
    start_x: int
    start_y: int
    goal_x: int
    goal_y: int
    optimal_length: float
    line: int


SCEN_FIELDS = ("bucket", "map", "width", "height", "start_x", "start_y", "goal_x", "goal_y", "optimal_length")


def read_scen(path: str | Path) -> list[ScenRow]:
    """Parse a ``.scen`` file (``version 1``, then tab-separated rows)."""
    path = Path(path)
    lines = _lines(path)
    words = lines[0].split() if lines else []
    if len(words) != 2 or words[0] != "version" or words[1] not in ("1", "1.0"):
        found = lines[0] if lines else ""
        raise HarnessError(f"{path}:1: expected 'version 1', found {found!r}")
    rows: list[ScenRow] = []
    for number, line in enumerate(lines[1:], start=2):
        if line.strip():
            rows.append(_scen_row(path, number, line))
    return rows


def _scen_row(path: Path, number: int, line: str) -> ScenRow:
    """One row: tab-separated fields (or, failing that, whitespace-separated)."""
    fields = line.split("\t")
    if len(fields) != len(SCEN_FIELDS):
        fields = line.split()
    if len(fields) != len(SCEN_FIELDS):
        raise HarnessError(f"{path}:{number}: expected 9 tab-separated fields, found {len(fields)}")
    raw = dict(zip(SCEN_FIELDS, (field.strip() for field in fields)))

    def count(name: str) -> int:
        try:
            value = int(raw[name])
        except ValueError:
            value = -1
        if value < 0:
            raise HarnessError(f"{path}:{number}: field {name} = {raw[name]!r} is not a valid value")
        return value

    bucket, width, height = count("bucket"), count("width"), count("height")
    start_x, start_y, goal_x, goal_y = count("start_x"), count("start_y"), count("goal_x"), count("goal_y")
    try:
        optimal_length = float(raw["optimal_length"])
    except ValueError:
        raise HarnessError(
            f"{path}:{number}: field optimal_length = {raw['optimal_length']!r} is not a valid value"
        ) from None
    return ScenRow(bucket, raw["map"], width, height, start_x, start_y, goal_x, goal_y, optimal_length, number)


def check_row(path: str | Path, row: ScenRow, grid: GridMap) -> None:
    """A row must fit its map: dimensions and free, in-bounds start and goal."""
    if (row.width, row.height) != (grid.width, grid.height):
        raise HarnessError(
            f"{path}:{row.line}: scenario says {row.width}x{row.height}, map {grid.name} is {grid.width}x{grid.height}"
        )
    for label, x, y in (("start", row.start_x, row.start_y), ("goal", row.goal_x, row.goal_y)):
        if not grid.in_bounds((y, x)):
            raise HarnessError(f"{path}:{row.line}: {label} ({x},{y}) is outside map {grid.name}")
        if not grid.is_free((y, x)):
            raise HarnessError(f"{path}:{row.line}: {label} ({x},{y}) is a blocked cell of map {grid.name}")
