"""Property-based tests of the file readers: the ``.map`` and ``.scen`` readers,
the solution readers (mapf-visualizer files, MAPF tracker motion strings) and
the experiment TOML loader.

Whatever the input, a reader returns a value or raises one ``HarnessError``
whose message is a single line starting with the file it read (and, where it
names a line, a line the file has); any other exception fails the test. Inputs
are random bytes, random text and, most usefully, valid files with mutations a
careless user or a broken tool makes. Valid files written by the writers read
back equal.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from harness.errors import HarnessError
from harness.experiment import Experiment, load
from harness.instances import from_scen
from harness.model import GridMap, Instance, Provenance, position
from harness.movingai import ScenRow, read_map, read_scen, write_map, write_scen
from harness.results.formats import MAX_PLAN_STEPS, read_tracker_plan, read_visualizer, tracker_plan, write_visualizer

# No example database: every run draws new cases (a failure prints the input to reproduce it).
FUZZ = settings(max_examples=250, deadline=None, database=None)
FEW = settings(max_examples=100, deadline=None, database=None)

LINE_ENDS = re.compile(rb"\r\n|\r|\n")
MAP_CHARS = ".G@OTSW"
# Characters that are no map cell and no plain field: blanks, controls, non-ASCII, separators.
ODD = "x \t\x00\x0b\x0c\x1f\x7f\r\né٣\u2028\ufeff,:;()-+#"


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One folder for the whole module: each example overwrites its file."""
    return tmp_path_factory.mktemp("fuzz")


def outcome(read: Callable[[Path], Any], path: Path, content: bytes) -> Any:
    """``read(path)`` of ``content``: the value, or the ``HarnessError`` after checking its message."""
    path.write_bytes(content)
    try:
        return read(path)
    except HarnessError as error:
        message = str(error)
        assert message.splitlines() == [message], message  # no line end of any kind (\r, \x1c, \u2028...)
        assert message.startswith(f"{path}:") or message.startswith(f"{path} "), message
        line = re.match(rf"{re.escape(str(path))}:(\d+): ", message)
        if line:  # a line that exists (or the one just past the end, for a missing line)
            assert 1 <= int(line[1]) <= len(LINE_ENDS.split(content)) + 1, message
        return error


def encoded(lines: list[str], end: str, bom: bool) -> bytes:
    text = end.join(lines)
    return (b"\xef\xbb\xbf" if bom else b"") + text.encode("utf-8", "surrogatepass")


junk_line = st.text(alphabet=ODD + MAP_CHARS + "0123456789abc", max_size=12)
line_end = st.sampled_from(["\n", "\r\n", "\r", "\n\n", "\n \n"])


@st.composite
def mutated(draw: st.DrawFn, lines: list[str], field: st.SearchStrategy[str]) -> bytes:
    """``lines`` with a few edits: lines dropped, doubled, inserted, a character
    replaced, junk appended, a field replaced; then joined with some line end."""
    lines = list(lines)
    for _ in range(draw(st.integers(0, 3))):
        i = draw(st.integers(0, max(len(lines) - 1, 0)))
        edit = draw(st.sampled_from(["drop", "double", "insert", "char", "append", "field"]))
        if not lines:
            lines.append(draw(junk_line))
        elif edit == "drop":
            del lines[i]
        elif edit == "double":
            lines.insert(i, lines[i])
        elif edit == "insert":
            lines.insert(i, draw(junk_line))
        elif edit == "char" and lines[i]:
            c = draw(st.integers(0, len(lines[i]) - 1))
            lines[i] = lines[i][:c] + draw(st.sampled_from(ODD)) + lines[i][c + 1 :]
        elif edit == "append":
            lines[i] += draw(st.sampled_from([" ", "\t", "  \t", "x", "\x00", " junk", "é"]))
        elif edit == "field":
            words = lines[i].split("\t") if "\t" in lines[i] else lines[i].split(" ")
            w = draw(st.integers(0, len(words) - 1))
            words[w] = draw(field)
            lines[i] = ("\t" if "\t" in lines[i] else " ").join(words)
    return encoded(lines, draw(line_end), draw(st.booleans()) and draw(st.booleans()))


# Header sizes and scenario fields a user or a tool gets wrong.
BAD_NUMBERS = [
    "0", "-1", "-5", "100000000", "1000000000000", "9" * 30, "9" * 5000, "two", "1.5", "1e3", "nan", "inf",
    "-inf", "", "0x10", "+3", "1_0", "٣", "NaN", "-0.0", "1e400", "1e-400", "3 3", "00",
]  # fmt: skip
bad_number = st.one_of(st.sampled_from(BAD_NUMBERS), st.integers(-(10**20), 10**20).map(str))


@pytest.mark.parametrize("read", [read_map, read_scen, read_visualizer, load])
@pytest.mark.parametrize("kind", ["missing", "folder"])
def test_a_path_that_is_no_readable_file(tmp_path: Path, read: Callable[[Path], Any], kind: str) -> None:
    path = tmp_path / "input"
    if kind == "folder":
        path.mkdir()
    with pytest.raises(HarnessError) as caught:
        read(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: ") and message.splitlines() == [message]
    assert ("no such" in message) if kind == "missing" else ("directory" in message), message


# --- .map ---------------------------------------------------------------------------------------


@st.composite
def map_lines(draw: st.DrawFn) -> list[str]:
    height, width = draw(st.integers(1, 8)), draw(st.integers(1, 8))
    rows = draw(st.lists(st.text(MAP_CHARS, min_size=width, max_size=width), min_size=height, max_size=height))
    return ["type octile", f"height {height}", f"width {width}", "map", *rows]


def check_map(result: GridMap | HarnessError, content: bytes) -> None:
    """A map read is the file's cells: as many as the header's height times width, the free ones ``.`` and ``G``."""
    if isinstance(result, HarnessError):
        return
    header, body = content.split(b"map", 1)
    height = int(re.search(rb"height\s+(\S+)", header)[1])
    width = int(re.search(rb"width\s+(\S+)", header)[1])
    assert (result.height, result.width) == (height, width)
    assert sum(body.count(c.encode()) for c in MAP_CHARS) == height * width
    assert result.free_cells == body.count(b".") + body.count(b"G")


@FUZZ
@given(st.binary(max_size=300))
def test_any_bytes_as_a_map(scratch: Path, content: bytes) -> None:
    check_map(outcome(read_map, scratch / "any.map", content), content)


@FUZZ
@given(st.text(alphabet=MAP_CHARS + ODD + "typeoctilhgwdma 0123456789", max_size=200))
def test_any_text_as_a_map(scratch: Path, text: str) -> None:
    content = text.encode("utf-8", "surrogatepass")
    check_map(outcome(read_map, scratch / "text.map", content), content)


@FUZZ
@given(map_lines().flatmap(lambda lines: mutated(lines, bad_number)))
def test_a_mutated_map(scratch: Path, content: bytes) -> None:
    check_map(outcome(read_map, scratch / "mutated.map", content), content)


@FUZZ
@given(map_lines(), st.sampled_from([1, 2]), bad_number, line_end)
def test_a_map_header_with_a_bad_size(scratch: Path, lines: list[str], at: int, size: str, end: str) -> None:
    lines[at] = f"{lines[at].split()[0]} {size}"
    content = encoded(lines, end, False)
    check_map(outcome(read_map, scratch / "size.map", content), content)


@pytest.mark.parametrize(
    "header, message",
    [
        ("height 100000000\nwidth 3", ": has 2 map rows, the header says height 100000000"),
        ("height 2\nwidth 1000000000000", ":5: row has 3 cells, the header says width 1000000000000"),
        ("height 1000000000000\nwidth 1000000000000", ": has 2 map rows, the header says height 1000000000000"),
        ("height -3\nwidth 3", ":2: height must be positive, got -3"),
        ("height 2\nwidth 0", ":3: width must be positive, got 0"),
        ("height 2\nwidth 3.0", ":3: width '3.0' is not an integer"),
    ],
)
def test_a_header_declaring_more_cells_than_the_file_has_is_refused(tmp_path: Path, header: str, message: str) -> None:
    path = tmp_path / "big.map"
    path.write_text(f"type octile\n{header}\nmap\n...\n.@.\n")
    with pytest.raises(HarnessError) as caught:
        read_map(path)
    assert str(caught.value) == f"{path}{message}"


@FEW
@given(st.integers(1, 12), st.integers(1, 12), st.data())
def test_a_written_map_reads_back_equal(scratch: Path, height: int, width: int, data: st.DataObject) -> None:
    cells = data.draw(st.lists(st.booleans(), min_size=height * width, max_size=height * width))
    grid = GridMap("written", np.array(cells, dtype=bool).reshape(height, width))
    write_map(grid, scratch / "written.map")
    back = read_map(scratch / "written.map")
    assert back.name == "written" and back.free.tolist() == grid.free.tolist()


# --- .scen --------------------------------------------------------------------------------------

map_name = st.text(alphabet="abcdefghijklmnopqrstuvwxyz0123456789-_.", min_size=1, max_size=12).map(
    lambda s: s + ".map"
)


@st.composite
def scen_rows(draw: st.DrawFn) -> list[ScenRow]:
    rows = []
    for number in range(draw(st.integers(0, 5))):
        width, height = draw(st.integers(1, 10_000)), draw(st.integers(1, 10_000))
        x, gx = draw(st.integers(0, width - 1)), draw(st.integers(0, width - 1))
        y, gy = draw(st.integers(0, height - 1)), draw(st.integers(0, height - 1))
        length = draw(st.floats(0, 1e6, allow_nan=False))
        rows.append(ScenRow(draw(st.integers(0, 500)), draw(map_name), width, height, x, y, gx, gy, length, number + 2))
    return rows


def scen_lines(rows: list[ScenRow]) -> list[str]:
    fields = (
        (r.bucket, r.map, r.width, r.height, r.start_x, r.start_y, r.goal_x, r.goal_y, r.optimal_length) for r in rows
    )
    return ["version 1", *("\t".join(map(str, f)) for f in fields)]


# Map fields with paths, blanks and odd names: read as they are, or refused.
MAP_FIELDS = [
    "../../etc/passwd",
    "/abs/m.map",
    "a b.map",
    "C:\\maps\\m.map",
    "maps/dao/arena.map",
    "",
    " ",
    "m.map\x00",
]
scen_field = st.one_of(bad_number, st.sampled_from(MAP_FIELDS), st.text(alphabet=ODD + "0123456789.", max_size=6))
HEADERS = ["version 2", "version", "", "VERSION 1", "version 1.0", "version 1 extra", "version\t1", "version 01"]


def check_scen(result: list[ScenRow] | HarnessError, content: bytes) -> None:
    """Scenario rows read are the file's non-blank rows, each row from the line it names, with sane numbers."""
    if isinstance(result, HarnessError):
        return
    lines = [line.decode("ascii") for line in LINE_ENDS.split(content)]
    assert len(result) == sum(1 for line in lines[1:] if line.strip())
    for row in result:
        words = lines[row.line - 1].split()
        assert int(words[0]) == row.bucket and row.map in lines[row.line - 1]
        assert min(row.width, row.height, row.start_x, row.start_y, row.goal_x, row.goal_y) >= 0
        assert math.isfinite(row.optimal_length) and row.optimal_length >= 0


@FUZZ
@given(st.binary(max_size=300))
def test_any_bytes_as_a_scenario(scratch: Path, content: bytes) -> None:
    check_scen(outcome(read_scen, scratch / "any.scen", content), content)


@FUZZ
@given(st.text(alphabet=ODD + "version 1\t0123456789.amp-", max_size=200))
def test_any_text_as_a_scenario(scratch: Path, text: str) -> None:
    content = text.encode("utf-8", "surrogatepass")
    check_scen(outcome(read_scen, scratch / "text.scen", content), content)


@FUZZ
@given(scen_rows().flatmap(lambda rows: mutated(scen_lines(rows), scen_field)))
def test_a_mutated_scenario(scratch: Path, content: bytes) -> None:
    check_scen(outcome(read_scen, scratch / "mutated.scen", content), content)


@FUZZ
@given(scen_rows().filter(bool), st.integers(0, 8), scen_field, st.sampled_from(["version 1", *HEADERS]))
def test_a_scenario_with_a_bad_field(scratch: Path, rows: list[ScenRow], at: int, value: str, header: str) -> None:
    lines = scen_lines(rows)
    fields = lines[1].split("\t")
    fields[at] = value
    lines[0], lines[1] = header, "\t".join(fields)
    content = encoded(lines, "\n", False)
    check_scen(outcome(read_scen, scratch / "field.scen", content), content)


@pytest.mark.parametrize("length", ["nan", "NaN", "inf", "-inf", "1e400", "-1", "-0.5", "x", "1,5"])
def test_an_optimal_length_that_is_no_length_is_refused(tmp_path: Path, length: str) -> None:
    path = tmp_path / "m.scen"
    path.write_text(f"version 1\n0\tm.map\t3\t3\t0\t0\t1\t1\t{length}\n")
    with pytest.raises(HarnessError) as caught:
        read_scen(path)
    assert str(caught.value) == f"{path}:2: field optimal_length = {length!r} is not a valid value"


@pytest.mark.parametrize("value", ["9" * 19, "9" * 5000, "-1", "+1", "1_0", "1.0"])
def test_a_coordinate_that_is_no_count_is_refused(tmp_path: Path, value: str) -> None:
    path = tmp_path / "m.scen"
    path.write_text(f"version 1\n0\tm.map\t3\t3\t{value}\t0\t1\t1\t1\n")
    with pytest.raises(HarnessError) as caught:
        read_scen(path)
    assert str(caught.value) == f"{path}:2: field start_x = {value!r} is not a valid value"


@FEW
@given(scen_rows())
def test_a_written_scenario_reads_back_equal(scratch: Path, rows: list[ScenRow]) -> None:
    write_scen(rows, scratch / "written.scen")
    assert read_scen(scratch / "written.scen") == rows


coordinate = st.one_of(st.integers(0, 7), st.integers(0, 10**18))


@st.composite
def rows_for(draw: st.DrawFn, grid: GridMap) -> list[ScenRow]:
    """Rows that mostly fit ``grid``: its size or another, in-bounds or far out, free or blocked cells."""
    size = st.sampled_from([(grid.width, grid.height)]) | st.tuples(st.integers(0, 9), st.integers(0, 9))
    rows = []
    for number in range(draw(st.integers(0, 6))):
        width, height = draw(size)
        x, y, gx, gy = (draw(coordinate) for _ in range(4))
        rows.append(ScenRow(0, "m.map", width, height, x, y, gx, gy, 1.0, number + 2))
    return rows


@FUZZ
@given(st.integers(1, 7), st.integers(1, 7), st.data())
def test_scenario_rows_on_a_map(height: int, width: int, data: st.DataObject) -> None:
    cells = data.draw(st.lists(st.booleans(), min_size=height * width, max_size=height * width))
    grid = GridMap("m", np.array(cells, dtype=bool).reshape(height, width))
    rows = data.draw(rows_for(grid))
    agents = data.draw(st.integers(-2, len(rows) + 2))
    try:
        instance = from_scen(grid, rows, agents, Provenance("fuzz", "m", agents), "m.scen")
    except HarnessError as error:
        assert str(error).splitlines() == [str(error)] and str(error).startswith("m.scen:"), str(error)
        return
    assert instance.agents == agents
    assert instance.starts == tuple((r.start_y, r.start_x) for r in rows[:agents])
    assert instance.goals == tuple((r.goal_y, r.goal_x) for r in rows[:agents])
    assert all(grid.is_free(c) for c in instance.starts + instance.goals)


# --- solutions: mapf-visualizer files and tracker motion strings -------------------------------

cell = st.tuples(st.integers(0, 40), st.integers(0, 40))
agent_paths = st.lists(st.lists(cell, min_size=1, max_size=6), min_size=1, max_size=4)


def visualizer_text(paths: list[list[tuple[int, int]]]) -> str:
    grid = GridMap("g", np.ones((41, 41), dtype=bool))
    instance = Instance(grid, tuple(p[0] for p in paths), tuple(p[-1] for p in paths))
    return write_visualizer(instance, paths, "fuzz", 7)


def check_solution(result: list[list[tuple[int, int]]] | HarnessError, content: bytes) -> None:
    """Paths read have one cell per timestep line, the same number for every agent."""
    if isinstance(result, HarnessError):
        return
    steps = sum(1 for line in LINE_ENDS.split(content) if re.search(rb":\s*\(", line))
    assert result and all(len(p) == steps for p in result)
    assert all(isinstance(v, int) for p in result for c in p for v in c)


SOLUTION_FIELDS = [
    "(1,2),", "(-1,2),", f"({'9' * 19},1),", f"({'9' * 5000},1),", "(1.5,2),", "(1,2", "1,2),", "(٣,1),", "()", "(,),",
    "(1,2)(3,4)", "(1 , 2) ,", "0:", "99999999999999999999:", "-1:", "x:(1,2),",
]  # fmt: skip
solution_field = st.one_of(st.sampled_from(SOLUTION_FIELDS), bad_number)


@FUZZ
@given(st.binary(max_size=300))
def test_any_bytes_as_a_solution(scratch: Path, content: bytes) -> None:
    check_solution(outcome(read_visualizer, scratch / "any.txt", content), content)


@FUZZ
@given(st.text(alphabet=ODD + "0123456789(),:= ", max_size=200))
def test_any_text_as_a_solution(scratch: Path, text: str) -> None:
    content = text.encode("utf-8", "surrogatepass")
    check_solution(outcome(read_visualizer, scratch / "text.txt", content), content)


@FUZZ
@given(agent_paths.flatmap(lambda paths: mutated(visualizer_text(paths).splitlines(), solution_field)))
def test_a_mutated_solution(scratch: Path, content: bytes) -> None:
    check_solution(outcome(read_visualizer, scratch / "mutated.txt", content), content)


@pytest.mark.parametrize(
    "line, message",
    [
        (f"0:({'9' * 19},1),", f"cannot read the cell list '({'9' * 19},1),'"),
        (f"0:({'9' * 5000},1),", "cannot read the cell list"),
        (f"{'9' * 30}:(1,1),", "expected 't:(x,y),(x,y),...'"),
        ("٠:(1,1),", "expected 't:(x,y),(x,y),...'"),
        ("0:\t(1,1),\n2:(1,1),", ":4: timestep 2, expected 1"),
    ],
)
def test_numbers_no_solution_has_are_refused(tmp_path: Path, line: str, message: str) -> None:
    path = tmp_path / "s.txt"
    path.write_text(f"agents=1\nsolution=\n{line}\n")
    with pytest.raises(HarnessError) as caught:
        read_visualizer(path)
    assert str(caught.value).startswith(f"{path}:") and message in str(caught.value)


@FEW
@given(agent_paths)
def test_a_written_solution_reads_back_padded_with_the_goals(scratch: Path, paths: list[list[tuple[int, int]]]) -> None:
    (scratch / "written.txt").write_text(visualizer_text(paths))
    horizon = max(len(p) for p in paths)
    assert read_visualizer(scratch / "written.txt") == [[position(p, t) for t in range(horizon)] for p in paths]


motion = st.one_of(
    st.text(alphabet="udlrw0123456789 \nx", max_size=40),
    st.lists(
        st.tuples(st.sampled_from(["", "0", "1", "7", "12", str(10**12), "9" * 30]), st.sampled_from("udlrw"))
    ).map(lambda runs: "".join(n + m for n, m in runs)),
)


@FUZZ
@given(motion)
def test_any_motion_string(text: str) -> None:
    try:
        cells = read_tracker_plan(text, (5, 5))
    except HarnessError as error:
        assert str(error).splitlines() == [str(error)] and str(error).startswith("motion string "), str(error)
        return
    steps = sum(int(n or 1) for n, _ in re.findall(r"(\d*)([udlrw])", text))
    assert len(cells) == steps + 1 and cells[0] == (5, 5)
    assert all(abs(a[0] - b[0]) + abs(a[1] - b[1]) <= 1 for a, b in zip(cells, cells[1:]))


def test_a_motion_string_of_more_moves_than_a_plan_has_is_refused() -> None:
    with pytest.raises(HarnessError, match=rf"^motion string '99999999999u'...: more than {MAX_PLAN_STEPS} moves$"):
        read_tracker_plan("99999999999u", (0, 0))


@FEW
@given(st.lists(st.sampled_from([(0, 1), (1, 0), (0, -1), (-1, 0), (0, 0)]), max_size=30), st.booleans())
def test_a_written_motion_string_reads_back(moves: list[tuple[int, int]], rle: bool) -> None:
    path = [(50, 50)]
    for dr, dc in moves:
        path.append((path[-1][0] + dr, path[-1][1] + dc))
    back = read_tracker_plan(tracker_plan(path, rle), path[0])
    assert back == path[: len(back)] and all(cell == path[-1] for cell in path[len(back) - 1 :])


# --- experiment TOML files ----------------------------------------------------------------------


def toml(value: Any) -> str:
    """A TOML value: strings, numbers (nan and inf included), booleans, arrays and inline tables."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)
    if isinstance(value, list):
        return "[" + ", ".join(toml(v) for v in value) + "]"
    return "{" + ", ".join(f"{json.dumps(k, ensure_ascii=False)} = {toml(v)}" for k, v in value.items()) + "}"


def document(top: dict[str, Any], tables: dict[str, list[dict[str, Any]]]) -> str:
    lines = [f"{json.dumps(k, ensure_ascii=False)} = {toml(v)}" for k, v in top.items()]
    for name, entries in tables.items():
        for entry in entries:
            lines.append(f"[[{name}]]")
            lines.extend(f"{json.dumps(k, ensure_ascii=False)} = {toml(v)}" for k, v in entry.items())
    return "\n".join(lines) + "\n"


scalar = st.one_of(
    st.integers(-(2**63), 2**63 - 1),
    st.floats(),
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from(["10:1", "1:10000000000", "1:5:0", "-5", "0", "1,,2", "1:3", "a: b", "x\ny"]),
)
toml_value = st.recursive(
    scalar,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=4), inner, max_size=3),
    max_leaves=6,
)
EXPERIMENT_TOP = {"name": "fuzz", "dataset": "builtin", "repetitions": 1, "memory_limit_mb": 512}
BLOCK = {"map": "lab-6x6", "agents": [2, 3], "scenarios": "1:2", "seed": 1}
SOLVER = {"solver": "pp", "label": "pp", "time_limit": 1.0, "params": {}, "max_agents": 5}
FIELDS = sorted({*EXPERIMENT_TOP, *BLOCK, *SOLVER, "generate", "scen_type", "description", "whoops"})


@st.composite
def experiment_text(draw: st.DrawFn) -> str:
    """The valid experiment above with a few fields set to random TOML values (or dropped)."""
    parts: dict[str, dict[str, Any]] = {"top": dict(EXPERIMENT_TOP), "block": dict(BLOCK), "solver": dict(SOLVER)}
    for _ in range(draw(st.integers(1, 3))):
        part = parts[draw(st.sampled_from(sorted(parts)))]
        key = draw(st.sampled_from(FIELDS) | st.text(max_size=4))
        if draw(st.booleans()) and key in part:
            del part[key]
        else:
            part[key] = draw(toml_value)
    tables = {"instances": [parts["block"]] * draw(st.integers(0, 2)), "solvers": [parts["solver"]]}
    return document(parts["top"], tables)


def check_experiment(result: Experiment | HarnessError) -> None:
    """An experiment loaded has what a sweep needs: instances, solvers with positive limits, distinct labels."""
    if isinstance(result, HarnessError):
        return
    assert result.blocks and result.solvers and result.repetitions >= 1
    assert all(b.agents and min(b.agents) >= 1 for b in result.blocks)
    assert all(s.time_limit > 0 and math.isfinite(s.time_limit) for s in result.solvers)
    assert len({s.label for s in result.solvers}) == len(result.solvers)


@FUZZ
@given(st.binary(max_size=200))
def test_any_bytes_as_an_experiment(scratch: Path, content: bytes) -> None:
    check_experiment(outcome(load, scratch / "any.toml", content))


VALID_EXPERIMENT = document(EXPERIMENT_TOP, {"instances": [BLOCK], "solvers": [SOLVER]})


@FUZZ
@given(experiment_text())
@example(VALID_EXPERIMENT.replace("[[solvers]]", '"a\\nb" = 1\n[[solvers]]'))  # a key with a line end
@example(VALID_EXPERIMENT.replace('"time_limit" = 1.0', '"time_limit" = 1' + "0" * 400))  # beyond any float
@example(VALID_EXPERIMENT.replace('"memory_limit_mb" = 512', '"memory_limit_mb" = 1' + "0" * 400))
def test_a_mutated_experiment(scratch: Path, text: str) -> None:
    check_experiment(outcome(load, scratch / "mutated.toml", text.encode("utf-8", "surrogatepass")))


@pytest.mark.parametrize("agents", ["a: b", "10: x", "x"])
def test_an_experiment_list_that_is_no_list_is_named_once(tmp_path: Path, agents: str) -> None:
    path = tmp_path / "e.toml"
    path.write_text(VALID_EXPERIMENT.replace('"agents" = [2, 3]', f'"agents" = {json.dumps(agents)}'))
    with pytest.raises(HarnessError) as caught:
        load(path)
    assert str(caught.value) == f"{path}: instances[0].agents: expected a list like 10,20,30 or 10:100:10"
