"""The results file on disk: what stands at a path, whether a results file can
be made or written there, and the SQLite connections to it with their WAL
files.

These are the checks ``ResultStore`` makes before it opens a file, kept apart
from what a store holds so each reads on its own. Each refusal is one line
naming the path and the operating system's or SQLite's reason, given before
the store is made or changed; ``check_writable`` makes the writers' checks
ahead of time, so a bad ``--out`` fails before any download. A reader leaves
no WAL file behind that it made (``close_reader``).
"""

from __future__ import annotations

import errno
import os
import sqlite3
import stat
import tempfile
import time
from pathlib import Path
from urllib.parse import quote

from ..errors import HarnessError


def uri(path: Path, mode: str) -> str:
    return f"file:{quote(str(path.absolute()))}?mode={mode}"


def sidecars(path: Path) -> list[Path]:
    """The WAL files SQLite keeps beside the store: the log and its index."""
    return [path.with_name(path.name + suffix) for suffix in ("-wal", "-shm")]


def identity(path: Path) -> tuple[int, int] | None:
    """Device and inode, which tell a file from one put in its place; None when absent."""
    try:
        found = path.stat()
    except OSError:
        return None
    return found.st_dev, found.st_ino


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


def check_readable(path: Path) -> None:
    """A results file can be read at ``path``: refused in one line when it is
    missing, a folder or a device."""
    kind = path_kind(path, path)
    if kind == "folder":
        raise HarnessError(f"{path}: is a directory, not a results file")
    if kind == "missing":
        raise HarnessError(f"{path}: no such results file")
    if kind == "other":
        raise HarnessError(f"{path}: not a regular file, not a results file")


def _check_place(path: Path) -> str:
    """Refuse a results path that is a folder or a device, or has a file where a
    folder of it should be; what stands there (``path_kind``)."""
    kind = path_kind(path, path)
    if kind == "folder":
        raise HarnessError(f"--out {path}: is a directory; give a results file such as results/harness.db")
    if kind == "other":
        raise HarnessError(f"{path}: not a regular file; give a results file such as results/harness.db")
    blocking = file_in_the_way(path.parent, path)
    if blocking is not None:
        raise HarnessError(f"{path}: {blocking} is a file, not a folder")
    return kind


def check_target(path: Path) -> None:
    """A results file can be made or written at ``path``: refused in one line
    when it is a folder or a device, or when a file stands where a folder of
    its path should be; missing folders are made."""
    _check_place(path)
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
    from .store import ResultStore  # here, not at the top: the store module imports this one

    path = Path(path)
    kind = _check_place(path)
    if kind == "file":
        ResultStore(path, readonly=True).close()  # its format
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


def create(path: Path) -> bool:
    """Make the file if it is not there (whether this call made it); the
    operating system's reason, in one line, when it cannot be made."""
    try:
        os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_RDWR, 0o644))
        return True
    except FileExistsError:
        return False
    except OSError as error:
        raise HarnessError(f"{path}: cannot create the results file: {_reason(error)}") from None


def connect_writer(path: Path) -> sqlite3.Connection:
    """A connection that may write the existing file at ``path``."""
    try:
        db = sqlite3.connect(uri(path, "rw"), uri=True, timeout=30, isolation_level=None)
    except sqlite3.Error as error:
        raise unwritable(path, error) from None
    db.row_factory = sqlite3.Row
    return db


def unwritable(path: Path, error: sqlite3.Error) -> HarnessError:
    """Why SQLite could not write: the folder's own reason when it takes no new
    file (SQLite needs one beside the store for its journal), else SQLite's."""
    try:
        with tempfile.TemporaryFile(dir=path.parent):
            pass
    except OSError as probe:
        return HarnessError(f"{path}: cannot write here: {path.parent}: {_reason(probe)}")
    return HarnessError(f"{path}: cannot write the results file: {error}")


def unreadable(path: Path, error: sqlite3.DatabaseError) -> HarnessError:
    """Why SQLite could not read: a file this process may not read, else not a database."""
    if isinstance(error, sqlite3.OperationalError) and not os.access(path, os.R_OK):
        return HarnessError(f"{path}: cannot read: {os.strerror(errno.EACCES)}")
    return HarnessError(f"{path}: not a harness results database ({error})")


def tables(db: sqlite3.Connection) -> set[str]:
    return {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type='table'")}


def use_wal(db: sqlite3.Connection, patience_s: float = 30.0) -> None:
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


def connect_reader(path: Path) -> sqlite3.Connection:
    """A read-only connection. In a folder that takes no new file SQLite
    cannot make the WAL index a reader needs; when there is no WAL file no
    writer is at work, and the file is read as it is (``immutable``)."""
    db = sqlite3.connect(uri(path, "ro"), uri=True, timeout=30, isolation_level=None)
    try:
        tables(db)  # the first read opens the file and its WAL files
    except sqlite3.OperationalError as error:
        db.close()
        if "unable to open" not in str(error) or any(p.exists() for p in sidecars(path)):
            raise
        db = sqlite3.connect(uri(path, "ro") + "&immutable=1", uri=True, isolation_level=None)
    db.row_factory = sqlite3.Row
    return db


def close_reader(path: Path, db: sqlite3.Connection | None, made: list[Path]) -> None:
    """Close, and have SQLite remove the WAL files this reader made (``made``),
    or found empty (SQLite removes them when the last connection that may
    write closes; a read-only one may not). They stay while another
    connection uses them, and when they hold transactions a writer left:
    moving those into the store would change it."""
    if db is not None:
        db.close()
    wal, shm = sidecars(path)
    try:
        untouched = wal in made or wal.stat().st_size == 0
    except OSError:  # gone already: another connection closed last
        return
    if not (untouched and shm.exists()):
        return
    try:
        sweeper = sqlite3.connect(uri(path, "rw"), uri=True, timeout=1)
        try:
            sweeper.execute("SELECT 1 FROM sqlite_master LIMIT 1").fetchall()
        finally:
            sweeper.close()
    except sqlite3.Error:
        pass  # a folder or file this process may not write: the files stay, as SQLite left them
