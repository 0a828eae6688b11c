"""Built-in datasets: ``movingai`` (downloaded benchmark), ``builtin`` (shipped maps) and ``lab`` (the robot lab)."""

from __future__ import annotations

import os
import re
import sys
import tomllib
from collections.abc import Callable
from dataclasses import replace
from functools import cached_property
from pathlib import Path, PurePosixPath
from typing import Any

from harness import Dataset, hookimpl
from harness.errors import HarnessError
from harness.fetch import bundled_datasets, data_dir, fetch_archives, normalise_source, recover, sha256
from harness.instances import from_scen
from harness.model import GridMap, Instance, Provenance
from harness.movingai import read_map, read_scen

__version__ = "0.1.0"

SCEN_NAME = re.compile(r"^(?P<map>.+)-(?P<type>random|even)-(?P<number>\d+)\.scen$")


def _manifest(name: str) -> dict[str, Any]:
    path = bundled_datasets() / f"{name}.toml"
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as error:
        raise HarnessError(f"{path}: {error}") from None


def _say(line: str) -> None:
    print(line, file=sys.stderr)


def _choices(names: list[str]) -> str:
    shown = ", ".join(sorted(names)[:12])
    return shown + (", ..." if len(names) > 12 else "") if names else "none"


class FileDataset(Dataset):
    """A folder of ``.map`` files and ``<map>-<type>-<k>.scen`` files."""

    root: Path
    manifest: dict[str, Any]

    def _describe(self, manifest_name: str) -> None:
        """Read the dataset's manifest (``datasets/<name>.toml``): the data its
        description and defaults come from. They are the class's (``Dataset``
        declares them per class), so they are set on the class."""
        self.manifest = _manifest(manifest_name)
        cls = type(self)
        cls.description = self.manifest["description"]
        cls.default_map = self.manifest["default_map"]
        cls.default_agents = self.manifest.get("default_agents", Dataset.default_agents)

    def _files(self) -> tuple[dict[str, Path], dict[tuple[str, str, int], Path]]:
        maps: dict[str, Path] = {}
        scens: dict[tuple[str, str, int], Path] = {}
        if self.root.is_dir():
            for path in sorted(self.root.rglob("*")):
                if path.suffix == ".map":
                    maps.setdefault(path.stem, path)
                elif path.suffix == ".scen":
                    match = SCEN_NAME.match(path.name)
                    if match:
                        key = (match["map"], match["type"], int(match["number"]))
                        scens.setdefault(key, path)
        return maps, scens

    @cached_property
    def index(self) -> tuple[dict[str, Path], dict[tuple[str, str, int], Path]]:
        self.ensure()
        return self._files()

    def ensure(self) -> None:
        """Make the files available (download them if needed)."""

    def maps(self) -> list[str]:
        return sorted(self.index[0])

    def load_map(self, name: str) -> GridMap:
        path = self.index[0].get(name)
        if path is None:
            raise HarnessError(f"unknown map {name!r} in dataset {self.name} (available: {_choices(self.maps())})")
        return read_map(path, name)

    def scenarios(self, map_name: str, scen_type: str) -> list[int]:
        return sorted(k for (m, t, k) in self.index[1] if m == map_name and t == scen_type)

    def scenario(self, map_name: str, scen_type: str, number: int, agents: int) -> Instance:
        grid = self.load_map(map_name)
        path = self.index[1].get((map_name, scen_type, number))
        if path is None:
            have = self.scenarios(map_name, scen_type)
            listed = ", ".join(map(str, have)) if have else "none: use --instances N --seed S"
            raise HarnessError(f"map {map_name} has no {scen_type} scenario {number} (available: {listed})")
        provenance = Provenance(self.name, map_name, agents, scen_type=scen_type, scen=number)
        instance = from_scen(grid, read_scen(path), agents, provenance, path)
        return replace(instance, sources=(self._source(self.index[0][map_name]), self._source(path)))

    @cached_property
    def _digests(self) -> dict[tuple[Path, int, int, int], str]:
        return {}

    def _source(self, path: Path) -> tuple[str, str]:
        """The file's name in the dataset and its sha256, stored with each run
        (hashed once per file and version: a sweep reads a file for many runs)."""
        stat = path.stat()
        key = (path, stat.st_ino, stat.st_mtime_ns, stat.st_size)  # a refetch swaps in new files
        if key not in self._digests:
            self._digests[key] = sha256(path)
        return path.relative_to(self.root).as_posix(), self._digests[key]


def _missing_map(path: Path, expected: str, maps: set[str]) -> str | None:
    """What is wrong with scenario file ``path`` (named after map ``expected``)
    given the maps at hand: its map absent, or a row naming another map."""
    if expected not in maps:
        return f"its map {expected!r} is not in the archives"
    for number, line in enumerate(path.read_text(errors="replace").splitlines()[1:], start=2):
        fields = line.split("\t")
        if len(fields) > 1 and PurePosixPath(fields[1]).name.removesuffix(".map") != expected:
            return f"line {number} names map {fields[1]!r}, not {expected}.map"
    return None


class MovingAI(FileDataset):
    """The MovingAI benchmark, downloaded on first use into the data cache."""

    name = "movingai"

    def __init__(self, notify: Callable[[str], None] = _say) -> None:
        super().__init__(notify)
        self._describe("movingai")
        self.root = data_dir() / "movingai"

    def source(self) -> str:
        return os.environ.get("HARNESS_MOVINGAI_URL") or self.manifest["source"]

    @property
    def fetched(self) -> bool:
        return (self.root / "fetched.json").is_file()

    def ensure(self) -> None:
        if not self.fetched:
            recover(self.root)
        if not self.fetched:
            self.fetch()

    def fetch(self, source: str | None = None) -> str:
        """Download the archives and install them in place of the cached ones,
        whole or not at all (``fetch_archives``), once ``_verify`` accepts them."""
        base = normalise_source(source or self.source())
        archives = [(a["file"], bool(a.get("required", True))) for a in self.manifest["archives"]]
        try:
            record = fetch_archives(base, archives, self.root, self.notify, lambda staged: self._verify(staged, base))
        except HarnessError as error:
            if "download failed" not in str(error):
                raise
            hint = "offline? point HARNESS_MOVINGAI_URL or --from at a copy of the archives, or use --dataset builtin"
            raise HarnessError(f"{error} ({hint})") from None
        self.__dict__.pop("index", None)
        maps, scens = self._files()
        return f"movingai: {len(maps)} maps, {len(scens)} scenario files from {record['source']} into {self.root}"

    def _verify(self, staged: Path, base: str) -> None:
        """Refuse fetched archives that hold no map, or a scenario file whose
        map they lack: installed, they would replace working data with data
        that cannot be run."""
        maps = {path.stem for path in staged.rglob("*.map")}
        if not maps:
            names = ", ".join(a["file"] for a in self.manifest["archives"])
            raise HarnessError(f"{base}: the archives ({names}) hold no .map file; {self.root} is unchanged")
        archives = {PurePosixPath(a["file"]).stem: a["file"] for a in self.manifest["archives"]}
        for path in sorted(staged.rglob("*.scen")):
            match = SCEN_NAME.match(path.name)
            problem = _missing_map(path, match["map"], maps) if match else None
            if problem:
                stem, *member = path.relative_to(staged).parts
                where = f"{base}{archives.get(stem, stem)}: {'/'.join(member)}"
                raise HarnessError(f"{where}: {problem}; {self.root} is unchanged")

    def info(self) -> dict[str, Any]:
        details: dict[str, Any] = {
            "name": self.name,
            "description": self.description,
            "source": self.source(),
            "cache": str(self.root),
            "fetched": self.fetched,
            "paper_maps": self.manifest["paper_maps"],
        }
        if self.fetched:
            maps, scens = self._files()
            details["maps"] = sorted(maps)
            details["scenario_files"] = len(scens)
        return details


class Builtin(FileDataset):
    """Small maps shipped in the project's ``datasets/builtin`` folder."""

    name = "builtin"

    def __init__(self, notify: Callable[[str], None] = _say) -> None:
        super().__init__(notify)
        self._describe("builtin")
        self.root = bundled_datasets() / "builtin"

    def info(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "description": self.description,
            "maps": {name: spec.get("description", "") for name, spec in self.manifest["maps"].items()},
        }


class Lab(Builtin):
    """The paper's robot lab, shipped in ``datasets/lab``: the 6x6 grid and five
    5-robot problems written as scenario files (``datasets/lab.toml`` lists them)."""

    name = "lab"

    def __init__(self, notify: Callable[[str], None] = _say) -> None:
        FileDataset.__init__(self, notify)
        self._describe("lab")
        self.root = bundled_datasets() / "lab"


@hookimpl
def register_datasets(register: Callable[[type[Dataset]], None]) -> None:
    register(MovingAI)
    register(Builtin)
    register(Lab)
