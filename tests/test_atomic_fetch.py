"""Dataset installs are whole or not at all: ``harness datasets fetch`` killed
at random points, interrupted installs, and caches from before versioned installs."""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from harness import plugins
from harness.errors import HarnessError
from harness.interfaces import Dataset

MAPS = 24  # maps per version; with 5 scenario files of 1000 rows each, about 4 MB to unpack
SIDE = 64
ROWS = 1000
KILLS = 6


def _map_text(version: str, number: int) -> str:
    """A SIDE x SIDE map, its first row free; the blocked cells differ between versions and maps."""
    step = 7 if version == "old" else 5
    rows = ["." * SIDE] + [
        "".join("@" if (x * step + y * (number + 3)) % 13 == 0 else "." for x in range(SIDE)) for y in range(1, SIDE)
    ]
    return f"type octile\nheight {SIDE}\nwidth {SIDE}\nmap\n" + "\n".join(rows) + "\n"


def _scen_text(name: str, k: int) -> str:
    """ROWS rows whose starts and goals lie on the map's free first row; only the first SIDE // 2 rows are
    ever made into instances, the rest are there to make the archive big enough for kills to land inside."""
    lines = ["version 1"]
    for row in range(ROWS):
        start, goal = (row + k) % (SIDE // 2), SIDE // 2 + (row + k) % (SIDE // 2)
        lines.append(f"0\t{name}.map\t{SIDE}\t{SIDE}\t{start}\t0\t{goal}\t0\t{goal - start}")
    return "\n".join(lines) + "\n"


def _version(folder: Path, version: str, maps: int) -> dict[str, bytes]:
    """Write ``mapf-map.zip`` and ``mapf-scen-random.zip`` of one dataset version into ``folder``;
    every file the installed version holds (its archives too), by path under the dataset's root."""
    folder.mkdir()
    names = [f"{version}-{n}" if n % 2 else f"shared-{n}" for n in range(maps)]
    files = {f"mapf-map/{name}.map": _map_text(version, n).encode() for n, name in enumerate(names)}
    for name in names:
        for k in range(1, 6):
            files[f"mapf-scen-random/scen-random/{name}-random-{k}.scen"] = _scen_text(name, k).encode()
    for archive in ("mapf-map", "mapf-scen-random"):
        with zipfile.ZipFile(folder / f"{archive}.zip", "w", zipfile.ZIP_DEFLATED, compresslevel=1) as bundle:
            for path, data in files.items():
                if path.startswith(archive + "/"):
                    bundle.writestr(path.removeprefix(archive + "/"), data)
        files[f"archives/{archive}.zip"] = (folder / f"{archive}.zip").read_bytes()
    sums = [
        f"{hashlib.sha256(files[f'archives/{a}.zip']).hexdigest()}  {a}.zip" for a in ("mapf-map", "mapf-scen-random")
    ]
    (folder / "SHA256SUMS").write_text("\n".join(sums) + "\n")
    return files


def _installed(root: Path) -> dict[str, bytes]:
    """Every file under the dataset's root but its record."""
    return {
        path.relative_to(root).as_posix(): path.read_bytes()
        for path in root.rglob("*")
        if path.is_file() and path.name != "fetched.json"
    }


def _fetch_command(source: Path) -> list[str]:
    return [sys.executable, "-m", "harness", "datasets", "fetch", "movingai", "--from", str(source)]


def _fetch_killed_after(source: Path, delay: float | None) -> tuple[int, float]:
    """Start a fetch from ``source`` and SIGKILL it ``delay`` seconds after it starts fetching (its
    first ``Fetching`` line; ``None``: let it finish); its exit status (negative: killed) and the
    seconds from that line to its end."""
    process = subprocess.Popen(_fetch_command(source), stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
    assert process.stderr is not None
    started = time.monotonic()
    for line in process.stderr:
        if line.startswith("Fetching"):
            started = time.monotonic()
            if delay is not None:
                time.sleep(delay)
                process.send_signal(signal.SIGKILL)
            break
    process.stderr.read()  # what is left, so that a fetch let to finish can write it
    process.stderr.close()
    return process.wait(), time.monotonic() - started


def _whole(data_dir: Path, versions: dict[Path, dict[str, bytes]]) -> Path:
    """The source of the dataset installed in ``data_dir``, after checking that it is that version's, whole."""
    root = data_dir / "movingai"
    record = json.loads((root / "fetched.json").read_text())
    source = Path(record["source"].removeprefix("file://"))
    assert source in versions, record
    assert _installed(root) == versions[source]
    assert record["sha256"] == {
        name.removeprefix("archives/"): hashlib.sha256(data).hexdigest()
        for name, data in versions[source].items()
        if name.startswith("archives/")
    }
    return source


def _loads(expected: dict[str, bytes]) -> None:
    """The installed dataset is usable: it lists the version's maps and reads a scenario of one."""
    dataset: Dataset = plugins.DATASETS.get("movingai")(notify=lambda line: None)
    maps = sorted(Path(name).stem for name in expected if name.startswith("mapf-map/"))
    assert dataset.maps() == maps
    instance = dataset.scenario(maps[-1], "random", 3, 4)
    assert instance.starts == ((0, 3), (0, 4), (0, 5), (0, 6))


def test_a_fetch_killed_at_any_point_leaves_the_old_or_the_new_dataset_whole(
    tmp_path: Path, data_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    versions = {tmp_path / "old": _version(tmp_path / "old", "old", MAPS)}
    versions[tmp_path / "new"] = _version(tmp_path / "new", "new", MAPS - 4)
    monkeypatch.setenv("HARNESS_MOVINGAI_URL", (tmp_path / "nowhere").as_uri())  # nothing fetches behind our back
    status, took = _fetch_killed_after(tmp_path / "new", None)  # how long a fetch takes: kills are spread over it
    assert status == 0 and _whole(data_dir, versions) == tmp_path / "new"
    subprocess.run(_fetch_command(tmp_path / "old"), check=True, capture_output=True)
    draw = random.Random()
    for _ in range(KILLS):
        before = _whole(data_dir, versions)
        other = next(v for v in versions if v != before)
        delay = draw.uniform(0.0, took * 1.1)
        status, _ = _fetch_killed_after(other, delay)
        assert status in (0, -signal.SIGKILL)
        after = _whole(data_dir, versions)
        _loads(versions[after])
        assert status == -signal.SIGKILL or after == other
    final = next(v for v in versions if v != _whole(data_dir, versions))
    subprocess.run(_fetch_command(final), check=True, capture_output=True)
    assert _whole(data_dir, versions) == final
    _loads(versions[final])
    (version,) = (p.name for p in data_dir.iterdir() if p.name.startswith(".movingai-"))
    assert sorted(p.name for p in data_dir.iterdir()) == sorted([".movingai.lock", version, "movingai"])
    assert os.readlink(data_dir / "movingai") == version


def _fetch(source: Path) -> str:
    return plugins.DATASETS.get("movingai")(notify=lambda line: None).fetch(str(source))  # type: ignore[no-any-return]


def test_a_fetch_after_an_interrupted_one_cleans_up_and_installs(tmp_path: Path, data_dir: Path) -> None:
    old = _version(tmp_path / "old", "old", 2)
    new = _version(tmp_path / "new", "new", 3)
    _fetch(tmp_path / "old")
    installed = os.readlink(data_dir / "movingai")
    # What a kill leaves: a version being built, one built with its record but not linked, a link being made.
    shutil.copytree(data_dir / installed, data_dir / ".movingai-built")
    (data_dir / ".movingai-half" / "mapf-map").mkdir(parents=True)
    os.symlink(".movingai-half", data_dir / ".movingai.link")
    assert _installed(data_dir / "movingai") == old
    _fetch(tmp_path / "new")
    assert _installed(data_dir / "movingai") == new
    leftovers = {p.name for p in data_dir.iterdir()} - {"movingai", ".movingai.lock"}
    assert leftovers == {os.readlink(data_dir / "movingai")} and installed not in leftovers


def test_a_cache_from_before_versioned_installs_is_replaced_whole(tmp_path: Path, data_dir: Path) -> None:
    old = _version(tmp_path / "old", "old", 2)
    _version(tmp_path / "new", "new", 3)
    _fetch(tmp_path / "old")
    version = data_dir / os.readlink(data_dir / "movingai")
    (data_dir / "movingai").unlink()
    version.rename(data_dir / "movingai")  # a plain folder, as fetches used to leave it
    (tmp_path / "new" / "mapf-scen-random.zip").write_bytes(b"PK\x03\x04 cut short")
    with pytest.raises(HarnessError, match="checksum mismatch"):
        _fetch(tmp_path / "new")
    assert not (data_dir / "movingai").is_symlink() and _installed(data_dir / "movingai") == old
    newer = _version(tmp_path / "newer", "new", 3)
    _fetch(tmp_path / "newer")
    assert (data_dir / "movingai").is_symlink() and _installed(data_dir / "movingai") == newer
    assert {p.name for p in data_dir.iterdir()} == {"movingai", ".movingai.lock", os.readlink(data_dir / "movingai")}


def test_a_folder_moved_aside_by_a_killed_install_is_put_back_before_use(
    tmp_path: Path, data_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    old = _version(tmp_path / "old", "old", 2)
    _fetch(tmp_path / "old")
    version = data_dir / os.readlink(data_dir / "movingai")
    (data_dir / "movingai").unlink()
    version.rename(data_dir / ".movingai.previous")  # killed between moving the old folder aside and linking
    monkeypatch.setenv("HARNESS_MOVINGAI_URL", (tmp_path / "nowhere").as_uri())  # a fetch would fail
    _loads(old)
    assert not (data_dir / "movingai").is_symlink() and _installed(data_dir / "movingai") == old


def test_a_fetch_waits_for_the_one_in_progress(tmp_path: Path, data_dir: Path) -> None:
    old = _version(tmp_path / "old", "old", 2)
    data_dir.mkdir()
    with open(data_dir / ".movingai.lock", "w") as held:
        fcntl.flock(held, fcntl.LOCK_EX)  # as a fetch in progress holds it
        process = subprocess.Popen(_fetch_command(tmp_path / "old"), stderr=subprocess.PIPE, text=True)
        assert process.stderr is not None
        assert process.stderr.readline() == f"Waiting for another fetch into {data_dir / 'movingai'} to finish\n"
        assert not (data_dir / "movingai").exists()
    process.stderr.read()
    process.stderr.close()
    assert process.wait() == 0
    assert _installed(data_dir / "movingai") == old


@pytest.mark.parametrize(
    "raised, expected, message",
    [
        (KeyboardInterrupt, KeyboardInterrupt, None),
        (RuntimeError("a bug"), RuntimeError, "a bug"),
        (
            OSError(28, "No space left on device"),
            HarnessError,
            "movingai: cannot install the dataset: No space left on",
        ),
    ],
)
def test_a_fetch_interrupted_by_an_exception_leaves_the_old_dataset(
    tmp_path: Path,
    data_dir: Path,
    monkeypatch: pytest.MonkeyPatch,
    raised: BaseException | type[BaseException],
    expected: type[BaseException],
    message: str | None,
) -> None:
    from harness import fetch

    old = _version(tmp_path / "old", "old", 2)
    _version(tmp_path / "new", "new", 3)
    _fetch(tmp_path / "old")
    unpack = fetch.safe_extract

    def second_fails(archive: Path, destination: Path, label: str | None = None) -> list[str]:
        if archive.name == "mapf-scen-random.zip":
            raise raised
        return unpack(archive, destination, label)

    monkeypatch.setattr(fetch, "safe_extract", second_fails)
    with pytest.raises(expected, match=message):
        _fetch(tmp_path / "new")
    assert _installed(data_dir / "movingai") == old
    assert {p.name for p in data_dir.iterdir()} == {"movingai", ".movingai.lock", os.readlink(data_dir / "movingai")}
