"""The results store: SQLite, one row per run, each written in its own transaction.

A run is identified by its key (solver, version, parameters, instance, time
limit): the same command run again finds it and skips it. WAL journaling means
a ``kill -9`` loses at most the runs in flight and leaves the file readable.
"""

from __future__ import annotations

import hashlib
import io
import json
import re
import socket
import sqlite3
import time
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import HarnessError
from ..interfaces import Statistic
from ..ledger import InformationLedger
from ..model import Provenance
from ..runner import RunResult

FORMAT_VERSION = 1

#: The columns every store has. Meters' figures get columns of their own, added
#: the first time a run carrying them is recorded (``figure_columns``), so the
#: core names no meter: a store holds whatever its meters declared.
COLUMNS = (
    "run_key TEXT UNIQUE NOT NULL",
    "solver TEXT NOT NULL",
    "solver_version TEXT NOT NULL",
    "params TEXT NOT NULL",
    "harness_version TEXT NOT NULL",
    "central INTEGER NOT NULL",
    "dataset TEXT NOT NULL",
    "map TEXT NOT NULL",
    "scen_type TEXT",
    "scen INTEGER",
    "seed INTEGER",
    "agents INTEGER NOT NULL",
    "solver_seed INTEGER NOT NULL",
    "time_limit REAL NOT NULL",
    "memory_limit_mb INTEGER",
    "status TEXT NOT NULL",
    "makespan INTEGER",
    "sum_of_costs INTEGER",
    "runtime_s REAL NOT NULL",
    "peak_memory_mb REAL",
    "error TEXT",
    "violations TEXT",
    "stats TEXT",
    "metrics TEXT",
    "solution BLOB",
    "ledger BLOB",
    "recorded_at TEXT NOT NULL",
    "host TEXT",
)
NAMES = tuple(column.split()[0] for column in COLUMNS)
_IDENTIFIER = re.compile(r"^[a-z_][a-z0-9_]*$")


def figure_columns(figures: tuple[Statistic, ...]) -> dict[str, Statistic]:
    """The store column of each declared figure (its name); a name that is not
    a plain lower-case identifier, or that is a core column, is refused."""
    columns: dict[str, Statistic] = {}
    for figure in figures:
        if not _IDENTIFIER.match(figure.name) or figure.name in NAMES:
            raise HarnessError(f"meter figure {figure.name!r}: needs a lower-case identifier that is not a core column")
        columns[figure.name] = figure
    return columns


@dataclass(frozen=True)
class RunKey:
    solver: str
    solver_version: str
    params: dict[str, Any]
    provenance: Provenance
    time_limit: float
    solver_seed: int = 0

    @property
    def digest(self) -> str:
        p = self.provenance
        identity = [
            *(self.solver, self.solver_version, sorted(self.params.items())),
            *(p.dataset, p.map, p.scen_type, p.scen, p.seed, p.agents),
            *(float(self.time_limit), self.solver_seed),
        ]
        return hashlib.sha256(json.dumps(identity, default=str).encode()).hexdigest()[:32]


def pack_paths(paths: list[list[tuple[int, int]]] | None) -> bytes | None:
    """Paths as zlib-compressed JSON ``[[[row, col], ...], ...]``."""
    if paths is None:
        return None
    return zlib.compress(json.dumps(paths, separators=(",", ":")).encode(), 6)


def unpack_paths(blob: bytes | None) -> list[list[tuple[int, int]]] | None:
    if blob is None:
        return None
    return [[(r, c) for r, c in path] for path in json.loads(zlib.decompress(blob))]


def pack_ledger(ledger: InformationLedger | None) -> bytes | None:
    if ledger is None:
        return None
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **ledger.to_arrays())  # type: ignore[arg-type]  # numpy's stub reads **kwds as allow_pickle
    return buffer.getvalue()


def unpack_ledger(blob: bytes | None) -> InformationLedger | None:
    if blob is None:
        return None
    with np.load(io.BytesIO(blob)) as arrays:
        return InformationLedger.from_arrays({k: arrays[k] for k in arrays.files})


class ResultStore:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        if self.path.exists() and self.path.is_dir():
            raise HarnessError(f"--out {self.path}: is a directory; give a results file such as results/harness.db")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self.db = sqlite3.connect(self.path, timeout=30, isolation_level=None)
            self.db.row_factory = sqlite3.Row
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=FULL")
            self._prepare()
        except sqlite3.DatabaseError as error:
            raise HarnessError(f"{self.path}: not a harness results database ({error})") from None

    def _prepare(self) -> None:
        tables = {row[0] for row in self.db.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if "meta" in tables:
            row = self.db.execute("SELECT value FROM meta WHERE key='format_version'").fetchone()
            found = int(row[0]) if row else None
            if found != FORMAT_VERSION:
                raise HarnessError(
                    f"{self.path}: results format version {found}, this harness reads version {FORMAT_VERSION}"
                )
            return
        if tables:
            raise HarnessError(f"{self.path}: an SQLite file that is not a harness results store")
        with self.db:
            self.db.execute("BEGIN")
            self.db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            self.db.execute("INSERT INTO meta VALUES ('format_version', ?)", (str(FORMAT_VERSION),))
            self.db.execute(f"CREATE TABLE runs (id INTEGER PRIMARY KEY, {', '.join(COLUMNS)})")

    def close(self) -> None:
        self.db.close()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def get(self, key: RunKey) -> sqlite3.Row | None:
        return self.db.execute("SELECT * FROM runs WHERE run_key = ?", (key.digest,)).fetchone()

    def columns(self) -> list[str]:
        """The columns of the runs table: the core ones and every figure recorded so far."""
        return [row[1] for row in self.db.execute("PRAGMA table_info(runs)")]

    def record(
        self,
        key: RunKey,
        central: bool,
        memory_limit_mb: int | None,
        result: RunResult,
        metrics: dict[str, Any],
        figures: tuple[Statistic, ...] = (),
    ) -> sqlite3.Row:
        """Write one run in its own transaction (replacing an earlier one with the
        same key). ``metrics`` are the meters' figures, kept whole as JSON; each
        declared in ``figures`` also gets a column (a breakdown as JSON text)."""
        values = self._core_values(key, central, memory_limit_mb, result, metrics)
        declared = figure_columns(figures)
        for name, figure in declared.items():
            value = metrics.get(name)
            values[name] = json.dumps(value, sort_keys=True) if figure.breakdown and value is not None else value
        with self.db:
            self.db.execute("BEGIN IMMEDIATE")
            present = set(self.columns())
            for name in declared:
                if name not in present:
                    self.db.execute(f'ALTER TABLE runs ADD COLUMN "{name}"')
            names = list(values)
            marks = ", ".join("?" for _ in names)
            quoted = ", ".join(f'"{n}"' for n in names)
            self.db.execute("DELETE FROM runs WHERE run_key = ?", (key.digest,))
            self.db.execute(f"INSERT INTO runs ({quoted}) VALUES ({marks})", [values[n] for n in names])
        row = self.get(key)
        assert row is not None
        return row

    @staticmethod
    def _core_values(
        key: RunKey, central: bool, memory_limit_mb: int | None, result: RunResult, metrics: dict[str, Any]
    ) -> dict[str, Any]:
        p = key.provenance
        return {
            "run_key": key.digest,
            "solver": key.solver,
            "solver_version": key.solver_version,
            "params": json.dumps(key.params, sort_keys=True),
            "harness_version": result.harness_version,
            "central": int(central),
            "dataset": p.dataset,
            "map": p.map,
            "scen_type": p.scen_type,
            "scen": p.scen,
            "seed": p.seed,
            "agents": p.agents,
            "solver_seed": key.solver_seed,
            "time_limit": float(key.time_limit),
            "memory_limit_mb": memory_limit_mb,
            "status": result.status,
            "makespan": result.makespan,
            "sum_of_costs": result.sum_of_costs,
            "runtime_s": result.runtime_s,
            "peak_memory_mb": result.peak_memory_mb,
            "error": result.error or None,
            "violations": json.dumps(result.violations) if result.violations else None,
            "stats": json.dumps(result.stats, sort_keys=True, default=str),
            "metrics": json.dumps(metrics, sort_keys=True, default=str),
            "solution": pack_paths(result.paths),
            "ledger": pack_ledger(result.ledger),
            "recorded_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "host": socket.gethostname(),
        }

    def runs(self) -> Iterator[sqlite3.Row]:
        yield from self.db.execute("SELECT * FROM runs ORDER BY id")
