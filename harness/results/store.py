"""The results store: SQLite, one row per run, each written in its own transaction.

A run is identified by its key (solver, version, parameters, instance, time
and memory limits): the same command run again finds it and skips it. WAL
journaling means a ``kill -9`` loses at most the runs in flight and leaves the
file readable.

A store is checked before anything runs or changes: writers (``run``,
``sweep``) need a file they can create or a harness store they can write,
readers (``table``, ``export``, ``show``, ``plot``) open it read-only and
leave no file behind. What stands at the store's path and the SQLite
connections to it are ``files``; how a row's values are packed and decoded is
``rows`` (a row that cannot be decoded is reported with its id and skipped by
readers, ``readable``). The helpers code uses along with a store (``readable``,
``unpack_paths``, ``check_writable`` ...) are re-exported: one import serves it.

What executing a stored run gave (``harness execute``) is kept beside it in an
``executions`` table, made the first time one is recorded (``record_execution``).
"""

from __future__ import annotations

import hashlib
import json
import re
import sqlite3
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import HarnessError
from ..interfaces import Statistic
from ..model import Provenance
from ..runner import RunResult
from . import files, rows
from .files import check_writable, file_in_the_way, path_kind
from .rows import CorruptRow, decode, pack_ledger, pack_paths, readable, unpack_ledger, unpack_paths, warn

#: The store's own names, then those re-exported for the code that imports them from here.
__all__ = [
    "COLUMNS",
    "EXECUTION_COLUMNS",
    "FORMAT_VERSION",
    "NAMES",
    "OPTIONAL",
    "ResultStore",
    "RunKey",
    "figure_columns",
]
__all__ += ["CorruptRow", "decode", "pack_ledger", "pack_paths", "readable", "unpack_ledger", "unpack_paths", "warn"]
__all__ += ["check_writable", "file_in_the_way", "path_kind"]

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
    "sources TEXT",
    "log TEXT",
    "notes TEXT",
)
NAMES = tuple(column.split()[0] for column in COLUMNS)
#: Core columns a store may lack (it was made before they existed): writers add
#: them when they open it, readers read them as NULL.
OPTIONAL = ("sources", "log", "notes")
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
    #: MB of address space per run; None or 0: no cap (the same key).
    memory_limit_mb: int | None = None

    def _identity(self) -> list[Any]:
        p = self.provenance
        return [
            *(self.solver, self.solver_version, sorted(self.params.items())),
            *(p.dataset, p.map, p.scen_type, p.scen, p.seed, p.agents),
            *(float(self.time_limit), self.solver_seed),
        ]

    @property
    def digest(self) -> str:
        identity = [*self._identity(), self.memory_limit_mb or None]
        return hashlib.sha256(json.dumps(identity, default=str).encode()).hexdigest()[:32]

    @property
    def unlimited_digest(self) -> str:
        """The digest without the memory limit, which the key of runs recorded
        in stores made before the limit was part of it is: such a run is the
        same run when its stored ``memory_limit_mb`` matches."""
        return hashlib.sha256(json.dumps(self._identity(), default=str).encode()).hexdigest()[:32]

    def values(self) -> dict[str, Any]:
        """The key's columns: its digest and what it is made of (the memory
        limit is stored as the run applied it, given to ``ResultStore.record``)."""
        p = self.provenance
        return {
            "run_key": self.digest,
            "solver": self.solver,
            "solver_version": self.solver_version,
            "params": json.dumps(self.params, sort_keys=True),
            "dataset": p.dataset,
            "map": p.map,
            "scen_type": p.scen_type,
            "scen": p.scen,
            "seed": p.seed,
            "agents": p.agents,
            "solver_seed": self.solver_seed,
            "time_limit": float(self.time_limit),
        }


class ResultStore:
    """One results file. ``readonly`` opens an existing store for reading and
    creates or changes nothing; otherwise the file is made if missing, and a
    file that is not a harness store is refused before anything in it changes."""

    def __init__(self, path: str | Path, readonly: bool = False) -> None:
        self.path = Path(path)
        self.readonly = readonly
        self._inode: tuple[int, int] | None = None
        self._journal: dict[Path, tuple[int, int]] = {}
        self._absent: list[str] = []
        self._made: list[Path] = []
        self.db = self._open_reader() if readonly else self._open_writer()

    # Readers ---------------------------------------------------------------

    def _open_reader(self, empty_ok: bool = False) -> sqlite3.Connection:
        """A read-only connection to a store whose format was checked
        (``empty_ok``: or to a file without tables, which a writer makes a store)."""
        files.check_readable(self.path)
        self._made = [p for p in files.sidecars(self.path) if not p.exists()]
        db = None
        try:
            db = files.connect_reader(self.path)
            if not (empty_ok and not files.tables(db)):
                self._check_format(db)
            return db
        except BaseException as error:
            self._close_reader(db)
            if isinstance(error, sqlite3.DatabaseError):
                raise files.unreadable(self.path, error) from None
            raise

    def _close_reader(self, db: sqlite3.Connection | None) -> None:
        files.close_reader(self.path, db, self._made)

    # Writers ---------------------------------------------------------------

    def _open_writer(self) -> sqlite3.Connection:
        files.check_target(self.path)
        if not files.create(self.path):
            self._close_reader(self._open_reader(empty_ok=True))  # its format, read before anything is written
        db = files.connect_writer(self.path)
        try:
            with db:
                db.execute("BEGIN IMMEDIATE")
                self._prepare(db)
            files.use_wal(db)
            db.execute("PRAGMA synchronous=FULL")
        except HarnessError:
            db.close()
            raise
        except sqlite3.DatabaseError as error:
            db.close()
            raise files.unwritable(self.path, error) from None
        self._inode = files.identity(self.path)
        self._note_journal()
        return db

    def _prepare(self, db: sqlite3.Connection) -> None:
        """Inside the write lock: make the tables of a new store, or check an
        existing one and add the core columns it lacks. Two processes making the
        same new store both find it whole: the second sees the first's tables."""
        if not files.tables(db):
            db.execute("CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
            db.execute("INSERT INTO meta VALUES ('format_version', ?)", (str(FORMAT_VERSION),))
            db.execute(f"CREATE TABLE runs (id INTEGER PRIMARY KEY, {', '.join(COLUMNS)})")
            return
        self._check_format(db)
        for column in COLUMNS:
            if column.split()[0] in self._absent:
                db.execute(f"ALTER TABLE runs ADD COLUMN {column}")
        self._absent = []

    def _check_format(self, db: sqlite3.Connection) -> None:
        """A harness store of this format: its version, its runs table and the
        core columns (``OPTIONAL`` ones may be absent: noted in ``_absent``)."""
        tables = files.tables(db)
        if "meta" not in tables:
            raise HarnessError(f"{self.path}: an SQLite file that is not a harness results store")
        try:
            row = db.execute("SELECT value FROM meta WHERE key='format_version'").fetchone()
        except sqlite3.OperationalError:
            raise HarnessError(f"{self.path}: an SQLite file that is not a harness results store") from None
        if row is None:
            raise HarnessError(f"{self.path}: a results store without a format version")
        if str(row[0]) != str(FORMAT_VERSION):
            shown = str(row[0])[:40]
            raise HarnessError(
                f"{self.path}: results format version {shown}, this harness reads version {FORMAT_VERSION}"
            )
        if "runs" not in tables:
            raise HarnessError(f"{self.path}: a results store without its runs table")
        present = {row[1] for row in db.execute("PRAGMA table_info(runs)")}
        missing = [name for name in ("id", *NAMES) if name not in present and name not in OPTIONAL]
        if missing:
            raise HarnessError(f"{self.path}: the runs table lacks the columns {', '.join(missing)}")
        self._absent = [name for name in OPTIONAL if name not in present]

    # Both ------------------------------------------------------------------

    def close(self) -> None:
        if self.readonly:
            self._close_reader(self.db)
            return
        self.db.close()
        if files.identity(self.path) == self._inode:
            return
        for sidecar, identity in self._journal.items():  # the store was removed or replaced while open:
            if files.identity(sidecar) == identity:  # SQLite leaves its WAL files, which name no store of ours now
                sidecar.unlink()

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def get(self, key: RunKey) -> sqlite3.Row | None:
        return self.db.execute(
            "SELECT * FROM runs WHERE run_key = ? OR (run_key = ? AND COALESCE(memory_limit_mb, 0) = ?) "
            "ORDER BY run_key = ? DESC LIMIT 1",
            (key.digest, key.unlimited_digest, key.memory_limit_mb or 0, key.digest),
        ).fetchone()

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
        sources: tuple[tuple[str, str], ...] = (),
    ) -> sqlite3.Row:
        """Write one run in its own transaction (replacing an earlier one with the
        same key). ``metrics`` are the meters' figures, kept whole as JSON; each
        declared in ``figures`` also gets a column (a breakdown as JSON text).
        ``sources`` are the dataset files' checksums. A write that fails is one
        line naming the file (the run is not recorded)."""
        applied = {"central": int(central), "memory_limit_mb": memory_limit_mb}
        values = {**key.values(), **applied, **rows.outcome_values(result, metrics, sources)}
        declared = figure_columns(figures)
        values.update(rows.figure_values(metrics, declared))
        what = f"{key.solver} on {key.provenance.label}"
        self._check_still_there(what)
        try:
            self._write(key, values, declared)
            self._note_journal()
            row = self.get(key)
        except sqlite3.Error as error:
            raise HarnessError(f"{self.path}: cannot record the run of {what}: {error}") from None
        assert row is not None
        return row

    def _note_journal(self) -> None:
        """The WAL files this connection uses (removed on close when the store was removed or replaced)."""
        self._journal = {p: identity for p in files.sidecars(self.path) if (identity := files.identity(p)) is not None}

    def _check_still_there(self, what: str) -> None:
        """Writes go to the file opened, even after it was removed or replaced:
        a run is refused rather than written where no one will find it."""
        if files.identity(self.path) != self._inode:
            raise HarnessError(
                f"{self.path}: removed or replaced since it was opened; the run of {what} is not recorded"
            )

    def _write(self, key: RunKey, values: dict[str, Any], declared: dict[str, Statistic]) -> None:
        with self.db:
            self.db.execute("BEGIN IMMEDIATE")
            self._add_columns(declared)
            names = list(values)
            marks = ", ".join("?" for _ in names)
            quoted = ", ".join(f'"{n}"' for n in names)
            self.db.execute(
                "DELETE FROM runs WHERE run_key = ? OR (run_key = ? AND COALESCE(memory_limit_mb, 0) = ?)",
                (key.digest, key.unlimited_digest, key.memory_limit_mb or 0),
            )
            self.db.execute(f"INSERT INTO runs ({quoted}) VALUES ({marks})", [values[n] for n in names])

    def _add_columns(self, names: Iterable[str]) -> None:
        """Inside a write transaction: a column for each declared figure the table lacks."""
        present = set(self.columns())
        for name in names:
            if name not in present:
                self.db.execute(f'ALTER TABLE runs ADD COLUMN "{name}"')

    def update_metrics(self, run_id: int, metrics: dict[str, Any], declared: tuple[Statistic, ...]) -> sqlite3.Row:
        """Write a recorded run's new metrics and figure columns in one
        transaction (a meter measured it again); the updated row."""
        columns = figure_columns(declared)
        values = {"metrics": json.dumps(metrics, sort_keys=True, default=str), **rows.figure_values(metrics, columns)}
        try:
            with self.db:
                self.db.execute("BEGIN IMMEDIATE")
                self._add_columns(columns)
                assignments = ", ".join(f'"{name}" = ?' for name in values)
                self.db.execute(f"UPDATE runs SET {assignments} WHERE id = ?", [*values.values(), run_id])
            updated = self.run(run_id)
        except sqlite3.Error as error:
            raise HarnessError(f"{self.path}: cannot store the new figures of run {run_id}: {error}") from None
        assert updated is not None
        return updated

    def runs(self) -> Iterator[sqlite3.Row]:
        """Every row, by id; core columns the store lacks read as NULL."""
        absent = "".join(f', NULL AS "{name}"' for name in self._absent)
        yield from self.db.execute(f"SELECT *{absent} FROM runs ORDER BY id")

    def run(self, run_id: int) -> sqlite3.Row | None:
        """The row with ``run_id``; None when there is none (ids are SQLite's 64-bit integers)."""
        if not -(2**63) <= run_id < 2**63:
            return None
        absent = "".join(f', NULL AS "{name}"' for name in self._absent)
        return self.db.execute(f"SELECT *{absent} FROM runs WHERE id = ?", (run_id,)).fetchone()

    # Executions ------------------------------------------------------------

    def record_execution(self, run_id: int, executor: str, options: dict[str, Any], report: dict[str, Any]) -> int:
        """Store what executing run ``run_id`` gave (``harness execute``'s report)
        in the ``executions`` table, made when the store has none yet (a store of
        any harness version reads as before: the runs table is untouched). The
        new execution's id; a write that fails is one line naming the file."""
        self._check_still_there(f"the execution of run {run_id}")
        try:
            with self.db:
                self.db.execute("BEGIN IMMEDIATE")
                self.db.execute(f"CREATE TABLE IF NOT EXISTS executions ({', '.join(EXECUTION_COLUMNS)})")
                cursor = self.db.execute(
                    "INSERT INTO executions (run_id, executor, options, report, recorded_at) VALUES (?, ?, ?, ?, ?)",
                    (run_id, executor, json.dumps(options, sort_keys=True, default=str), json.dumps(report), _now()),
                )
            self._note_journal()
        except sqlite3.Error as error:
            raise HarnessError(f"{self.path}: cannot record the execution of run {run_id}: {error}") from None
        return int(cursor.lastrowid or 0)

    def executions(self, run_id: int | None = None) -> list[dict[str, Any]]:
        """The stored executions (of ``run_id``, or all), oldest first, their
        options and reports decoded; none when the store has no such table."""
        if "executions" not in files.tables(self.db):
            return []
        where, args = ("WHERE run_id = ?", (run_id,)) if run_id is not None else ("", ())
        found = self.db.execute(f"SELECT * FROM executions {where} ORDER BY id", args).fetchall()
        return [
            {**dict(row), "options": json.loads(row["options"]), "report": json.loads(row["report"])} for row in found
        ]


#: The ``executions`` table: one row per ``harness execute`` of a stored run.
EXECUTION_COLUMNS = (
    "id INTEGER PRIMARY KEY",
    "run_id INTEGER NOT NULL",
    "executor TEXT NOT NULL",
    "options TEXT NOT NULL",
    "report TEXT NOT NULL",
    "recorded_at TEXT NOT NULL",
)


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())  # as runs record theirs
