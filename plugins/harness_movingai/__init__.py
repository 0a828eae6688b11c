"""Built-in datasets: ``movingai`` (downloaded benchmark) and ``builtin`` (shipped maps)."""

from __future__ import annotations

import os
import re
import sys
import tomllib
from collections.abc import Callable
from functools import cached_property
from pathlib import Path
from typing import Any

from harness import Dataset, hookimpl
from harness.errors import HarnessError
from harness.fetch import bundled_datasets, data_dir, fetch_archives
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
        return from_scen(grid, read_scen(path), agents, provenance, path)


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
            self.fetch()

    def fetch(self, source: str | None = None) -> str:
        archives = [(a["file"], bool(a.get("required", True))) for a in self.manifest["archives"]]
        try:
            record = fetch_archives(source or self.source(), archives, self.root, self.notify)
        except HarnessError as error:
            if "download failed" not in str(error):
                raise
            hint = "offline? point HARNESS_MOVINGAI_URL or --from at a copy of the archives, or use --dataset builtin"
            raise HarnessError(f"{error} ({hint})") from None
        self.__dict__.pop("index", None)
        maps, scens = self._files()
        return f"movingai: {len(maps)} maps, {len(scens)} scenario files from {record['source']} into {self.root}"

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


@hookimpl
def register_datasets(register: Callable[[type[Dataset]], None]) -> None:
    register(MovingAI)
    register(Builtin)
