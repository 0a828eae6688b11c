"""The results store: SQLite, one row per run, each written in its own transaction.

A run is identified by its key (solver, version, parameters, instance, time
and memory limits): the same command run again finds it and skips it. WAL
journaling means a ``kill -9`` loses at most the runs in flight and leaves the
file readable.

A store is checked before anything runs or changes: writers (``run``,
``sweep``) need a file they can create or a harness store they can write,
readers (``table``, ``export``, ``show``, ``plot``) open it read-only and
leave no file behind. A row that cannot be decoded is reported with its id and
skipped by readers (``readable``).
"""

from __future__ import annotations

import errno
import hashlib
import io
import json
import os
import re
import socket
import sqlite3
import stat
import sys
import tempfile
import time
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import quote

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


# --- decoding stored rows ----------------------------------------------------------------------


class CorruptRow(Exception):
    """A stored value that cannot be decoded (``str()``: what, e.g. ``corrupt solution blob``)."""


def _json_object(text: str | None) -> dict[str, Any]:
    value = {} if text is None else json.loads(text)
    if not isinstance(value, dict):
        raise ValueError("not a JSON object")
    return value


def _json_list(text: str | None) -> list[Any]:
    value = [] if text is None else json.loads(text)
    if not isinstance(value, list):
        raise ValueError("not a JSON list")
    return value


def _sources(text: str | None) -> tuple[tuple[str, str], ...]:
    pairs = tuple((name, digest) for name, digest in _json_list(text))
    if not all(isinstance(part, str) for pair in pairs for part in pair):
        raise ValueError("not (name, sha256) pairs")
    return pairs


def _notes(text: str | None) -> tuple[str, ...]:
    notes = tuple(_json_list(text))
    if not all(isinstance(note, str) for note in notes):
        raise ValueError("not a list of strings")
    return notes


def _checked_paths(blob: bytes | None) -> list[list[tuple[int, int]]] | None:
    paths = unpack_paths(blob)
    for path in paths or []:
        if not path or not all(type(r) is int and type(c) is int for r, c in path):
            raise ValueError("a path without integer cells")
    return paths


#: Each decodable column: what a failure is called, and its reader.
DECODERS: dict[str, tuple[str, Callable[[Any], Any]]] = {
    "params": ("params JSON", _json_object),
    "stats": ("stats JSON", _json_object),
    "metrics": ("metrics JSON", _json_object),
    "violations": ("violations JSON", _json_list),
    "sources": ("sources JSON", _sources),
    "notes": ("notes JSON", _notes),
    "solution": ("solution blob", _checked_paths),
    "ledger": ("ledger blob", unpack_ledger),
}
_INTEGER, _NUMBER, _TEXT, _NULL = (int,), (int, float), (str,), (type(None),)
#: The type every reader relies on, per scalar core column.
SCALARS = {
    **dict.fromkeys(("solver", "solver_version", "dataset", "map", "status", "harness_version", "recorded_at"), _TEXT),
    **dict.fromkeys(("agents", "solver_seed", "central"), _INTEGER),
    **dict.fromkeys(("scen", "seed", "memory_limit_mb", "makespan", "sum_of_costs"), _INTEGER + _NULL),
    **dict.fromkeys(("time_limit", "runtime_s"), _NUMBER),
    "peak_memory_mb": _NUMBER + _NULL,
    **dict.fromkeys(("scen_type", "error", "host", "log"), _TEXT + _NULL),
}


def decode(row: sqlite3.Row, columns: Iterable[str]) -> dict[str, Any]:
    """The decoded values of ``columns`` (JSON parsed, blobs unpacked), after
    checking every scalar column's type; ``CorruptRow`` names what is not."""
    for name, types in SCALARS.items():
        if type(row[name]) not in types:
            raise CorruptRow(f"corrupt {name} value {row[name]!r}"[:120])
    values = {}
    for column in columns:
        what, reader = DECODERS[column]
        try:
            values[column] = reader(row[column])
        except Exception:  # any failure to decode a stored value means the value is corrupt
            raise CorruptRow(f"corrupt {what}") from None
    return values


def warn(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def readable(
    rows: Iterable[sqlite3.Row], columns: Iterable[str], source: str, on_skip: Callable[[str], None] = warn
) -> Iterator[tuple[sqlite3.Row, dict[str, Any]]]:
    """Each row with its decoded ``columns``; a corrupt one is reported (one
    line naming ``source`` and the run's id) and skipped."""
    wanted = tuple(columns)
    for row in rows:
        try:
            yield row, decode(row, wanted)
        except CorruptRow as problem:
            on_skip(f"{source}: run {row['id']}: {problem}; skipped")


# --- opening a store ---------------------------------------------------------------------------


def _uri(path: Path, mode: str) -> str:
    return f"file:{quote(str(path.absolute()))}?mode={mode}"


def _sidecars(path: Path) -> list[Path]:
    return [path.with_name(path.name + suffix) for suffix in ("-wal", "-shm")]


def _identity(path: Path) -> tuple[int, int] | None:
    try:
        found = path.stat()
    except OSError:
        return None
    return found.st_dev, found.st_ino


def _use_wal(db: sqlite3.Connection, patience_s: float = 30.0) -> None:
    """Switch to WAL journaling. The switch needs the file to itself and SQLite
    does not wait for that (another process may be checking the same new
    store), so it is retried for a while."""
    deadline = time.monotonic() + patience_s
    while db.execute("PRAGMA journal_mode").fetchone()[0] != "wal":
        try:
            db.execute("PRAGMA journal_mode=WAL")
        except sqlite3.OperationalError as error:
            if "locked" not in str(error) or time.monotonic() > deadline:
                raise
            time.sleep(0.02)


def _tables(db: sqlite3.Connection) -> set[str]:
    return {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}


def _reason(error: OSError) -> str:
    return error.strerror or str(error)


def path_kind(path: Path, shown: str | Path) -> str:
    """``file``, ``folder``, ``other`` or ``missing``; a path the system cannot
    look up (a name too long, a folder that may not be entered) is one line
    naming ``shown``."""
    try:
        mode = path.stat().st_mode
    except (FileNotFoundError, NotADirectoryError):
        return "missing"
    except OSError as error:
        raise HarnessError(f"{shown}: {_reason(error)}") from None
    return "folder" if stat.S_ISDIR(mode) else "file" if stat.S_ISREG(mode) else "other"


def file_in_the_way(folder: Path, shown: str | Path) -> Path | None:
    """The first existing path of ``folder`` and its parents when it is not a
    folder (a file stands where a folder of the path should be)."""
    for above in (folder, *folder.parents):
        kind = path_kind(above, shown)
        if kind != "missing":
            return None if kind == "folder" else above
    return None


def _check_target(path: Path) -> None:
    """A results file can be made or written at ``path``: refused in one line
    when it is a folder or a device, or when a file stands where a folder of
    its path should be; missing folders are made."""
    kind = path_kind(path, path)
    if kind == "folder":
        raise HarnessError(f"--out {path}: is a directory; give a results file such as results/harness.db")
    if kind == "other":
        raise HarnessError(f"{path}: not a regular file; give a results file such as results/harness.db")
    blocking = file_in_the_way(path.parent, path)
    if blocking is not None:
        raise HarnessError(f"{path}: {blocking} is a file, not a folder")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        shown = error.filename or path.parent
        raise HarnessError(f"{path}: cannot make the folder {shown}: {_reason(error)}") from None


def check_writable(path: str | Path) -> None:
    """Refuse, in one line and without making or changing anything, a results
    file that opening it for writing would refuse (a folder or device, a file
    where a folder of its path should be, a name too long, a folder that takes
    no new file, a file that is not a harness store). Commands call it before
    they download data or select instances, so a bad ``--out`` fails first."""
    path = Path(path)
    kind = path_kind(path, path)
    if kind == "folder":
        raise HarnessError(f"--out {path}: is a directory; give a results file such as results/harness.db")
    if kind == "other":
        raise HarnessError(f"{path}: not a regular file; give a results file such as results/harness.db")
    if kind == "file":
        ResultStore(path, readonly=True).close()  # its format
    blocking = file_in_the_way(path.parent, path)
    if blocking is not None:
        raise HarnessError(f"{path}: {blocking} is a file, not a folder")
    existing = next(p for p in (path.parent, *path.parent.parents) if path_kind(p, path) == "folder")
    longest = os.pathconf(existing, "PC_NAME_MAX")
    for part in path.relative_to(existing).parts if kind == "missing" else ():
        if len(os.fsencode(part)) > longest:
            raise HarnessError(f"{path}: cannot create the results file: {os.strerror(errno.ENAMETOOLONG)}")
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as error:
        raise HarnessError(f"{path}: cannot write here: {existing}: {_reason(error)}") from None


def _create(path: Path) -> bool:
    """Make the file if it is not there (whether this call made it); the
    operating system's reason, in one line, when it cannot be made."""
    try:
        os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_RDWR, 0o644))
        return True
    except FileExistsError:
        return False
    except OSError as error:
        raise HarnessError(f"{path}: cannot create the results file: {_reason(error)}") from None


def _unwritable(path: Path, error: sqlite3.Error) -> HarnessError:
    """Why SQLite could not write: the folder's own reason when it takes no new
    file (SQLite needs one beside the store for its journal), else SQLite's."""
    try:
        with tempfile.TemporaryFile(dir=path.parent):
            pass
    except OSError as probe:
        return HarnessError(f"{path}: cannot write here: {path.parent}: {_reason(probe)}")
    return HarnessError(f"{path}: cannot write the results file: {error}")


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
        kind = path_kind(self.path, self.path)
        if kind == "folder":
            raise HarnessError(f"{self.path}: is a directory, not a results file")
        if kind == "missing":
            raise HarnessError(f"{self.path}: no such results file")
        if kind == "other":
            raise HarnessError(f"{self.path}: not a regular file, not a results file")
        self._made = [p for p in _sidecars(self.path) if not p.exists()]
        db = None
        try:
            db = self._connect_reader()
            if not (empty_ok and not _tables(db)):
                self._check_format(db)
            return db
        except BaseException as error:
            self._close_reader(db)
            if isinstance(error, sqlite3.DatabaseError):
                raise self._unreadable(error) from None
            raise

    def _connect_reader(self) -> sqlite3.Connection:
        """A read-only connection. In a folder that takes no new file SQLite
        cannot make the WAL index a reader needs; when there is no WAL file no
        writer is at work, and the file is read as it is (``immutable``)."""
        db = sqlite3.connect(_uri(self.path, "ro"), uri=True, timeout=30, isolation_level=None)
        try:
            _tables(db)  # the first read opens the file and its WAL files
        except sqlite3.OperationalError as error:
            db.close()
            if "unable to open" not in str(error) or any(p.exists() for p in _sidecars(self.path)):
                raise
            db = sqlite3.connect(_uri(self.path, "ro") + "&immutable=1", uri=True, isolation_level=None)
        db.row_factory = sqlite3.Row
        return db

    def _unreadable(self, error: sqlite3.DatabaseError) -> HarnessError:
        if isinstance(error, sqlite3.OperationalError) and not os.access(self.path, os.R_OK):
            return HarnessError(f"{self.path}: cannot read: {os.strerror(errno.EACCES)}")
        return HarnessError(f"{self.path}: not a harness results database ({error})")

    def _close_reader(self, db: sqlite3.Connection | None) -> None:
        """Close, and have SQLite remove the WAL files this reader made, or
        found empty (SQLite removes them when the last connection that may
        write closes; a read-only one may not). They stay while another
        connection uses them, and when they hold transactions a writer left:
        moving those into the store would change it."""
        if db is not None:
            db.close()
        wal, shm = _sidecars(self.path)
        try:
            untouched = wal in self._made or wal.stat().st_size == 0
        except OSError:  # gone already: another connection closed last
            return
        if not (untouched and shm.exists()):
            return
        try:
            sweeper = sqlite3.connect(_uri(self.path, "rw"), uri=True, timeout=1)
            try:
                sweeper.execute("SELECT 1 FROM sqlite_master LIMIT 1").fetchall()
            finally:
                sweeper.close()
        except sqlite3.Error:
            pass  # a folder or file this process may not write: the files stay, as SQLite left them

    # Writers ---------------------------------------------------------------

    def _open_writer(self) -> sqlite3.Connection:
        _check_target(self.path)
        if not _create(self.path):
            self._close_reader(self._open_reader(empty_ok=True))  # its format, read before anything is written
        try:
            db = sqlite3.connect(_uri(self.path, "rw"), uri=True, timeout=30, isolation_level=None)
        except sqlite3.Error as error:
            raise _unwritable(self.path, error) from None
        db.row_factory = sqlite3.Row
        try:
            with db:
                db.execute("BEGIN IMMEDIATE")
                self._prepare(db)
            _use_wal(db)
            db.execute("PRAGMA synchronous=FULL")
        except HarnessError:
            db.close()
            raise
        except sqlite3.DatabaseError as error:
            db.close()
            raise _unwritable(self.path, error) from None
        self._inode = _identity(self.path)
        self._note_journal()
        return db

    def _prepare(self, db: sqlite3.Connection) -> None:
        """Inside the write lock: make the tables of a new store, or check an
        existing one and add the core columns it lacks. Two processes making the
        same new store both find it whole: the second sees the first's tables."""
        if not _tables(db):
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
        tables = _tables(db)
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
        if _identity(self.path) == self._inode:
            return
        for sidecar, identity in self._journal.items():  # the store was removed or replaced while open:
            if _identity(sidecar) == identity:  # SQLite leaves its WAL files, which name no store of ours now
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
        values = self._core_values(key, central, memory_limit_mb, result, metrics, sources)
        declared = figure_columns(figures)
        for name, figure in declared.items():
            value = metrics.get(name)
            values[name] = json.dumps(value, sort_keys=True) if figure.breakdown and value is not None else value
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
        self._journal = {p: identity for p in _sidecars(self.path) if (identity := _identity(p)) is not None}

    def _check_still_there(self, what: str) -> None:
        """Writes go to the file opened, even after it was removed or replaced:
        a run is refused rather than written where no one will find it."""
        if _identity(self.path) != self._inode:
            raise HarnessError(
                f"{self.path}: removed or replaced since it was opened; the run of {what} is not recorded"
            )

    def _write(self, key: RunKey, values: dict[str, Any], declared: dict[str, Statistic]) -> None:
        with self.db:
            self.db.execute("BEGIN IMMEDIATE")
            present = set(self.columns())
            for name in declared:
                if name not in present:
                    self.db.execute(f'ALTER TABLE runs ADD COLUMN "{name}"')
            names = list(values)
            marks = ", ".join("?" for _ in names)
            quoted = ", ".join(f'"{n}"' for n in names)
            self.db.execute(
                "DELETE FROM runs WHERE run_key = ? OR (run_key = ? AND COALESCE(memory_limit_mb, 0) = ?)",
                (key.digest, key.unlimited_digest, key.memory_limit_mb or 0),
            )
            self.db.execute(f"INSERT INTO runs ({quoted}) VALUES ({marks})", [values[n] for n in names])

    @staticmethod
    def _core_values(
        key: RunKey,
        central: bool,
        memory_limit_mb: int | None,
        result: RunResult,
        metrics: dict[str, Any],
        sources: tuple[tuple[str, str], ...],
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
            "sources": json.dumps([list(pair) for pair in sources]) if sources else None,
            "log": result.log or None,
            "notes": json.dumps(list(result.notes)) if result.notes else None,
        }

    def runs(self) -> Iterator[sqlite3.Row]:
        """Every row, by id; core columns the store lacks read as NULL."""
        absent = "".join(f', NULL AS "{name}"' for name in self._absent)
        yield from self.db.execute(f"SELECT *{absent} FROM runs ORDER BY id")

    def run(self, run_id: int) -> sqlite3.Row | None:
        absent = "".join(f', NULL AS "{name}"' for name in self._absent)
        return self.db.execute(f"SELECT *{absent} FROM runs WHERE id = ?", (run_id,)).fetchone()
