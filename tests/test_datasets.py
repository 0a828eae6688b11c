"""MovingAI parsing and fetching, against the mirror and hand-made files."""

from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from harness import plugins
from harness.errors import HarnessError
from harness.fetch import safe_extract
from harness.instances import generate, largest_component
from harness.interfaces import Dataset
from harness.model import GridMap, Provenance
from harness.movingai import read_map, read_scen
from harness.testing.fixtures import harness, user_error

# Free cells of each mirror map, as its README states them.
FREE_CELLS = {
    "random-32-32-20": 819,
    "random-64-64-20": 3270,
    "den312d": 2445,
    "warehouse-10-20-10-2-1": 5699,
    "room-32-32-4": 682,
    "empty-16-16": 256,
}


@pytest.mark.parametrize("name", sorted(FREE_CELLS))
def test_mirror_maps_parse_with_the_published_free_cells(movingai: Dataset, name: str) -> None:
    assert movingai.load_map(name).free_cells == FREE_CELLS[name]


def test_scenario_is_first_n_rows_with_x_as_column(movingai: Dataset, mirror: Path) -> None:
    inst = movingai.scenario("random-32-32-20", "random", 1, 10)
    lines = (mirror / "scen-random" / "random-32-32-20-random-1.scen").read_text().splitlines()
    fields = lines[1].split("\t")
    x, y, gx, gy = (int(v) for v in fields[4:8])
    assert inst.starts[0] == (y, x) and inst.goals[0] == (gy, gx)
    assert inst.agents == 10 and inst.provenance.scen == 1
    assert len(read_scen(mirror / "scen-random" / "random-32-32-20-random-1.scen")) == len(lines) - 1


def test_agents_beyond_the_rows_is_an_error(movingai: Dataset) -> None:
    with pytest.raises(
        HarnessError, match=r"random-32-32-20-random-1\.scen: has \d+ rows, cannot make an instance with 100000 agents"
    ):
        movingai.scenario("random-32-32-20", "random", 1, 100000)


def test_unknown_map_and_missing_scenario(movingai: Dataset) -> None:
    with pytest.raises(HarnessError, match="unknown map 'nowhere' in dataset movingai"):
        movingai.load_map("nowhere")
    assert movingai.scenarios("den312d", "random") == []
    with pytest.raises(HarnessError, match="map den312d has no random scenario 1 .available: none"):
        movingai.scenario("den312d", "random", 1, 5)


def test_crlf_trailing_spaces_and_every_blocked_character(tmp_path: Path) -> None:
    path = tmp_path / "odd.map"
    path.write_bytes(b"type octile\r\nheight 2 \r\nwidth 7\r\nmap\r\n.G@OTSW  \r\n.......\r\n\r\n")
    g = read_map(path)
    assert g.free.tolist() == [[True, True, False, False, False, False, False], [True] * 7]
    scen = tmp_path / "odd.scen"
    scen.write_bytes(b"version 1\r\n0\todd.map\t7\t2\t0\t0\t6\t1\t6.0  \r\n")
    (row,) = read_scen(scen)
    assert (row.start_x, row.goal_x, row.goal_y, row.optimal_length) == (0, 6, 1, 6.0)


@pytest.mark.parametrize(
    "text, message",
    [
        ("type octile\nheight 2\nwidth 3\nmap\n...\n..\n", r"bad\.map:6: row has 2 cells, the header says width 3"),
        ("type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n", r"bad\.map:6: unknown map character 'x'"),
        ("type octile\nheight two\nwidth 3\nmap\n", r"bad\.map:2: height 'two' is not an integer"),
        ("type hex\n", r"bad\.map:1: expected 'type octile'"),
        ("type octile\nheight 3\nwidth 3\nmap\n...\n", r"bad\.map: has 1 map rows, the header says height 3"),
        ("type octile\nheight 1\nwidth 3\nmap\n...\n...\n", r"bad\.map:6: more map rows than the header's height 1"),
    ],
)
def test_malformed_map_names_file_and_line(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.map"
    path.write_text(text)
    with pytest.raises(HarnessError, match=message):
        read_map(path)


@pytest.mark.parametrize(
    "text, message",
    [
        ("version 2\n", r"bad\.scen:1: expected 'version 1'"),
        ("version 1\n0\tm.map\t3\t3\t0\t0\t1\n", r"bad\.scen:2: expected 9 tab-separated fields, found 7"),
        ("version 1\n0\tm.map\t3\t3\tx\t0\t1\t1\t1\n", r"bad\.scen:2: field start_x = 'x' is not a valid value"),
    ],
)
def test_malformed_scen_names_file_and_line(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.scen"
    path.write_text(text)
    with pytest.raises(HarnessError, match=message):
        read_scen(path)


def test_generated_instances_are_reproducible_distinct_and_connected(movingai: Dataset) -> None:
    g = movingai.load_map("den312d")
    region = set(largest_component(g))
    first = generate(g, 64, 3, Provenance("movingai", "den312d", 64, seed=3))
    again = generate(g, 64, 3, Provenance("movingai", "den312d", 64, seed=3))
    other = generate(g, 64, 4, Provenance("movingai", "den312d", 64, seed=4))
    assert (first.starts, first.goals) == (again.starts, again.goals)
    assert first.starts != other.starts
    assert len(set(first.starts)) == 64 and len(set(first.goals)) == 64
    assert set(first.starts) | set(first.goals) <= region
    assert all(s != g_ for s, g_ in zip(first.starts, first.goals))
    smaller = generate(g, 8, 3, Provenance("movingai", "den312d", 8, seed=3))
    assert smaller.starts == first.starts[:8]  # nested, like scenario files


def _synthetic(seed: int) -> GridMap:
    """A 12x12 map with several free regions."""
    return GridMap(f"synthetic-{seed}", np.random.default_rng(seed).random((12, 12)) > 0.42)


# Known instances (seed -> largest region's size, starts, goals of 4 agents with that seed): the same
# map, agent count and seed give the same instance, whatever computes the regions.
GENERATED = {
    0: (56, ((10, 11), (8, 3), (7, 1), (5, 11)), ((9, 1), (6, 10), (5, 7), (5, 3))),
    1: (55, ((4, 9), (6, 6), (0, 1), (2, 9)), ((4, 11), (8, 8), (1, 10), (3, 2))),
    2: (76, ((9, 6), (1, 3), (4, 2), (4, 5)), ((2, 9), (3, 1), (9, 4), (1, 1))),
    3: (61, ((7, 10), (1, 9), (2, 0), (8, 11)), ((1, 1), (2, 3), (7, 9), (5, 4))),
    4: (28, ((6, 3), (8, 0), (8, 2), (8, 3)), ((8, 2), (4, 2), (8, 3), (0, 2))),
    5: (71, ((7, 6), (5, 8), (7, 0), (11, 4)), ((9, 0), (6, 2), (3, 10), (1, 0))),
}


@pytest.mark.parametrize("seed", sorted(GENERATED))
def test_generated_instances_keep_their_known_values(seed: int) -> None:
    size, starts, goals = GENERATED[seed]
    g = _synthetic(seed)
    assert len(largest_component(g)) == size < g.free_cells
    inst = generate(g, 4, seed, Provenance("synthetic", g.name, 4, seed=seed))
    assert (inst.starts, inst.goals) == (starts, goals)


def test_generated_instances_on_known_maps(movingai: Dataset) -> None:
    maze = plugins.DATASETS.get("builtin")().generated("maze-8-8", 5, 1)
    assert maze.starts == ((3, 6), (6, 1), (0, 1), (1, 7), (7, 0))
    assert maze.goals == ((4, 1), (7, 4), (0, 6), (2, 3), (3, 0))
    den = movingai.generated("den312d", 5, 1)
    assert (den.starts[:2], den.goals[:2]) == (((40, 48), (63, 20)), ((42, 57), (75, 21)))


def test_of_equally_large_regions_the_first_is_taken() -> None:
    g = GridMap("two-rooms", np.array([[1, 1, 0, 1, 1], [0, 0, 0, 0, 0], [1, 1, 0, 1, 1]], dtype=bool))
    assert largest_component(g) == [(0, 0), (0, 1)]
    inst = generate(g, 1, 0, Provenance("x", "two-rooms", 1, seed=0))
    assert (inst.starts, inst.goals) == (((0, 1),), ((0, 0),))
    assert largest_component(GridMap("walls", np.zeros((2, 2), dtype=bool))) == []


def test_builtin_dataset_needs_no_download() -> None:
    builtin = plugins.DATASETS.get("builtin")()
    assert "lab-6x6" in builtin.maps()
    lab = builtin.load_map("lab-6x6")
    assert (lab.height, lab.width, lab.free_cells) == (6, 6, 36)
    inst = builtin.generated("lab-6x6", 5, 0)
    assert inst.agents == 5


# --- fetching -----------------------------------------------------------------


def test_fetch_from_a_directory_records_checksums(data_dir: Path, mirror: Path) -> None:
    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: None)
    summary = dataset.fetch(str(mirror))
    assert summary.startswith("movingai: 6 maps, 25 scenario files")
    record = json.loads((data_dir / "movingai" / "fetched.json").read_text())
    published = dict(line.split()[::-1] for line in (mirror / "SHA256SUMS").read_text().splitlines())
    for name, digest in record["sha256"].items():
        assert digest == published[name] == hashlib.sha256((mirror / name).read_bytes()).hexdigest()
    assert "mapf-scen-even.zip" not in record["sha256"]  # optional, and absent from the mirror


def test_fetch_from_a_file_url(data_dir: Path, mirror: Path) -> None:
    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: None)
    dataset.fetch(mirror.as_uri())
    assert dataset.load_map("empty-16-16").free_cells == 256


def _source_with(tmp_path: Path, mirror: Path, scen_zip: bytes) -> Path:
    source = tmp_path / "source"
    source.mkdir()
    shutil.copy(mirror / "mapf-map.zip", source / "mapf-map.zip")
    (source / "mapf-scen-random.zip").write_bytes(scen_zip)
    return source


def _zip(members: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as bundle:
        for name, data in members.items():
            bundle.writestr(name, data)
    return buffer.getvalue()


def test_path_escaping_archive_is_refused_and_nothing_escapes(tmp_path: Path, data_dir: Path, mirror: Path) -> None:
    source = _source_with(tmp_path, mirror, _zip({"scen-random/ok.scen": b"version 1\n", "../../evil.txt": b"x"}))
    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: None)
    with pytest.raises(HarnessError, match=r"mapf-scen-random\.zip.*: member '\.\./\.\./evil\.txt' would escape"):
        dataset.fetch(str(source))
    assert not list(tmp_path.rglob("evil.txt"))


def test_absolute_member_is_refused(tmp_path: Path) -> None:
    archive = tmp_path / "a.zip"
    archive.write_bytes(_zip({"/etc/evil": b"x"}))
    with pytest.raises(HarnessError, match="would escape"):
        safe_extract(archive, tmp_path / "out")


def test_corrupted_archive_is_refused_and_keeps_the_old_data(tmp_path: Path, data_dir: Path, mirror: Path) -> None:
    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: None)
    dataset.fetch(str(mirror))
    good = np.array(dataset.load_map("den312d").free)
    source = _source_with(tmp_path, mirror, (mirror / "mapf-scen-random.zip").read_bytes()[:5000])
    with pytest.raises(HarnessError, match=r"mapf-scen-random\.zip.*: corrupted archive"):
        dataset.fetch(str(source))
    again = plugins.DATASETS.get("movingai")(notify=lambda line: None)
    assert np.array_equal(again.load_map("den312d").free, good)
    assert again.scenarios("random-32-32-20", "random") == [1, 2, 3, 4, 5]


def test_checksum_mismatch_is_refused(tmp_path: Path, data_dir: Path, mirror: Path) -> None:
    source = _source_with(tmp_path, mirror, (mirror / "mapf-scen-random.zip").read_bytes())
    (source / "SHA256SUMS").write_text("0" * 64 + "  mapf-scen-random.zip\n")
    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: None)
    with pytest.raises(HarnessError, match="checksum mismatch"):
        dataset.fetch(str(source))


def test_missing_required_archive(tmp_path: Path, data_dir: Path) -> None:
    (tmp_path / "empty").mkdir()
    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: None)
    with pytest.raises(HarnessError, match=r"mapf-map\.zip: not found at the source"):
        dataset.fetch(str(tmp_path / "empty"))


# --- installs are whole or not at all -------------------------------------------


def _members(archive: Path) -> dict[str, bytes]:
    with zipfile.ZipFile(archive) as bundle:
        return {m.filename: bundle.read(m) for m in bundle.infolist() if not m.is_dir()}


def _one_map(mirror: Path) -> bytes:
    """A map archive unlike the mirror's: only ``empty-16-16``."""
    return _zip({"empty-16-16.map": _members(mirror / "mapf-map.zip")["empty-16-16.map"]})


def _second_corrupt(source: Path, mirror: Path) -> str:
    (source / "mapf-map.zip").write_bytes(_one_map(mirror))
    (source / "mapf-scen-random.zip").write_bytes((mirror / "mapf-scen-random.zip").read_bytes()[:5000])
    return f"{(source / 'mapf-scen-random.zip').as_uri()}: corrupted archive (File is not a zip file)"


def _second_missing(source: Path, mirror: Path) -> str:
    (source / "mapf-map.zip").write_bytes(_one_map(mirror))
    return f"{(source / 'mapf-scen-random.zip').as_uri()}: not found at the source"


def _second_checksum_wrong(source: Path, mirror: Path) -> str:
    (source / "mapf-map.zip").write_bytes(_one_map(mirror))
    shutil.copy(mirror / "mapf-scen-random.zip", source)
    (source / "SHA256SUMS").write_text("0" * 64 + "  mapf-scen-random.zip\n")
    got = hashlib.sha256((mirror / "mapf-scen-random.zip").read_bytes()).hexdigest()
    return f"{(source / 'mapf-scen-random.zip').as_uri()}: checksum mismatch (expected {'0' * 64}, got {got})"


def _maps_empty(source: Path, mirror: Path) -> str:
    (source / "mapf-map.zip").write_bytes(_zip({}))
    shutil.copy(mirror / "mapf-scen-random.zip", source)
    names = "mapf-map.zip, mapf-scen-random.zip, mapf-scen-even.zip"
    root = source.parent / "data" / "movingai"
    return f"{source.as_uri()}/: the archives ({names}) hold no .map file; {root} is unchanged"


def _scen_map_absent(source: Path, mirror: Path) -> str:
    maps = _members(mirror / "mapf-map.zip")
    del maps["room-32-32-4.map"]
    (source / "mapf-map.zip").write_bytes(_zip(maps))
    shutil.copy(mirror / "mapf-scen-random.zip", source)
    return (
        f"{source.as_uri()}/mapf-scen-random.zip: scen-random/room-32-32-4-random-1.scen: its map 'room-32-32-4' "
        f"is not in the archives; {source.parent / 'data' / 'movingai'} is unchanged"
    )


def _scen_row_names_another_map(source: Path, mirror: Path) -> str:
    shutil.copy(mirror / "mapf-map.zip", source)
    scens = _members(mirror / "mapf-scen-random.zip")
    scens["scen-random/empty-16-16-random-1.scen"] = b"version 1\n0\tempty-16-16.map\t16\t16\t0\t0\t1\t1\t2\n" + (
        b"0\tden312d.map\t16\t16\t1\t0\t2\t1\t2\n"
    )
    (source / "mapf-scen-random.zip").write_bytes(_zip(scens))
    return (
        f"{source.as_uri()}/mapf-scen-random.zip: scen-random/empty-16-16-random-1.scen: line 3 names map "
        f"'den312d.map', not empty-16-16.map; {source.parent / 'data' / 'movingai'} is unchanged"
    )


def _files_under(root: Path) -> dict[str, bytes]:
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in root.rglob("*") if p.is_file()}


@pytest.mark.parametrize(
    "make_source",
    [
        _second_corrupt,
        _second_missing,
        _second_checksum_wrong,
        _maps_empty,
        _scen_map_absent,
        _scen_row_names_another_map,
    ],
)
def test_a_refused_fetch_leaves_the_installed_dataset_and_its_record(
    tmp_path: Path, data_dir: Path, mirror: Path, make_source: Callable[[Path, Path], str]
) -> None:
    assert data_dir == tmp_path / "data"
    assert harness("datasets", "fetch", "movingai", "--from", str(mirror)).exit_code == 0
    before = _files_under(data_dir / "movingai")
    source = tmp_path / "source"
    source.mkdir()
    line = make_source(source, mirror)
    user_error(harness("datasets", "fetch", "movingai", "--from", str(source)), line)
    assert _files_under(data_dir / "movingai") == before
    assert {p.name for p in data_dir.iterdir()} == {"movingai", ".movingai.lock", os.readlink(data_dir / "movingai")}
    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: None)
    assert dataset.maps() == sorted(FREE_CELLS)
    assert dataset.scenario("room-32-32-4", "random", 1, 3).agents == 3


@pytest.mark.parametrize("command", ["datasets fetch movingai", "run --solver pp --dataset movingai --out r.db"])
def test_a_data_dir_that_is_a_file_is_named_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, command: str
) -> None:
    path = tmp_path / "cache"
    path.write_text("not a folder\n")
    monkeypatch.setenv("HARNESS_DATA_DIR", str(path))
    monkeypatch.chdir(tmp_path)
    user_error(harness(*command.split()), f"HARNESS_DATA_DIR {path}: is a file, not a directory")
    assert path.read_text() == "not a folder\n" and sorted(p.name for p in tmp_path.iterdir()) == ["cache"]


def test_a_data_dir_under_a_file_is_named_in_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "cache").write_text("")
    monkeypatch.setenv("HARNESS_DATA_DIR", str(tmp_path / "cache" / "sub"))
    user_error(harness("datasets", "fetch", "movingai"),
               f"HARNESS_DATA_DIR {tmp_path / 'cache' / 'sub'}: cannot write into it (Not a directory)")  # fmt: skip


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_an_unwritable_data_dir_is_named_in_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "cache").mkdir(mode=0o555)
    monkeypatch.setenv("HARNESS_DATA_DIR", str(tmp_path / "cache"))
    user_error(harness("datasets", "fetch", "movingai"),
               f"HARNESS_DATA_DIR {tmp_path / 'cache'}: cannot write into it (Permission denied)")  # fmt: skip
