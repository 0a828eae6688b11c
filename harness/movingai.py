"""Readers and writers for the MovingAI ``.map`` and ``.scen`` formats.

Files are read exactly as the benchmark distributes them: CRLF line ends,
trailing spaces and every blocked character are accepted; anything else is a
``HarnessError`` naming the file and the line.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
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
    """Parse a ``.map`` file; ``.`` and ``G`` are free, ``@ O T S W`` blocked.

    Every row is checked against the header before the grid is allocated, so a
    header declaring more cells than the file holds is refused, not allocated.
    """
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
    for number, row in enumerate(rows, start=5):
        _check_row(path, number, row, width)
    for extra, line in enumerate(lines[4 + height :], start=5 + height):
        if line:
            raise HarnessError(f"{path}:{extra}: more map rows than the header's height {height}")
    codes = np.frombuffer("".join(rows).encode("ascii"), dtype=np.uint8).reshape(height, width)
    return GridMap(name or path.stem, np.isin(codes, _FREE_CODES))


_MAP_CHARS = FREE_CHARS | BLOCKED_CHARS
_FREE_CODES = np.array([ord(char) for char in sorted(FREE_CHARS)], dtype=np.uint8)


def _check_row(path: Path, number: int, row: str, width: int) -> None:
    """A map row has exactly ``width`` cells, each a known map character."""
    if len(row) != width:
        raise HarnessError(f"{path}:{number}: row has {len(row)} cells, the header says width {width}")
    unknown = set(row) - _MAP_CHARS
    if unknown:
        column, char = next((c, char) for c, char in enumerate(row) if char in unknown)
        raise HarnessError(f"{path}:{number}: unknown map character {char!r} in column {column}")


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


def write_scen(rows: Sequence[ScenRow], path: str | Path) -> None:
    """Write ``rows`` as a ``version 1`` scenario file that ``read_scen`` reads back equal
    (but for each row's ``line``, which is where the row lands in this file)."""
    lines = ["version 1"]
    for row in rows:
        if not _one_field(row.map):
            raise ValueError(f"map name {row.map!r} cannot be written as one scenario field")
        numbers = (row.width, row.height, row.start_x, row.start_y, row.goal_x, row.goal_y)
        fields = (row.bucket, row.map, *numbers, repr(float(row.optimal_length)))
        lines.append("\t".join(str(field) for field in fields))
    Path(path).write_text("\n".join(lines) + "\n")


def _one_field(text: str) -> bool:
    """Whether ``text`` reads back as the same one scenario field: ASCII, not empty, no tab,
    line end or surrounding blank."""
    return text.isascii() and bool(text) and text == text.strip() and not set(text) & set("\t\r\n")


def _scen_row(path: Path, number: int, line: str) -> ScenRow:
    """One row: tab-separated fields (or, failing that, whitespace-separated)."""
    fields = line.split("\t")
    if len(fields) != len(SCEN_FIELDS):
        fields = line.split()
    if len(fields) != len(SCEN_FIELDS):
        raise HarnessError(f"{path}:{number}: expected 9 tab-separated fields, found {len(fields)}")
    raw = dict(zip(SCEN_FIELDS, (field.strip() for field in fields)))

    def count(name: str) -> int:
        value = raw[name]
        if not value.isdigit() or len(value) > _MAX_DIGITS:
            raise HarnessError(f"{path}:{number}: field {name} = {value!r} is not a valid value")
        return int(value)

    bucket, width, height = count("bucket"), count("width"), count("height")
    start_x, start_y, goal_x, goal_y = count("start_x"), count("start_y"), count("goal_x"), count("goal_y")
    if not raw["map"]:
        raise HarnessError(f"{path}:{number}: field map is empty")
    return ScenRow(
        bucket, raw["map"], width, height, start_x, start_y, goal_x, goal_y, _length(path, number, raw), number
    )


#: Longer digit strings than this are no grid coordinate (and ``int()`` refuses beyond 4300 digits).
_MAX_DIGITS = 18


def _length(path: Path, number: int, raw: dict[str, str]) -> float:
    """The optimal length: a finite, non-negative number."""
    text = raw["optimal_length"]
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not math.isfinite(value) or value < 0:
        raise HarnessError(f"{path}:{number}: field optimal_length = {text!r} is not a valid value")
    return value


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
