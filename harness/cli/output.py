"""What commands write: rich tables printed whole, and output files written
whole or not at all.

Tables: on a terminal at its width, and to a pipe or a file at the table's own
width (or ``--width``), so no number or name is cut.

Files: a path that cannot be written is one line naming it (a folder where a
file is expected, a file where a folder is, a folder that takes no new file,
a name too long), found before the file is touched: an existing file is
replaced in one rename, never left half written.
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path

from rich.console import Console
from rich.table import Table

from ..errors import HarnessError
from ..results.files import file_in_the_way, path_kind


def print_table(table: Table, width: int | None = None) -> None:
    console = Console(width=width) if width else Console()
    if not width and not console.is_terminal:
        needed = Console(width=100_000).measure(table).maximum
        console = Console(width=max(needed, 20))
    console.print(table)


def _reason(error: OSError) -> str:
    return error.strerror or str(error)


def make_folder(out: str | Path, option: str = "--out") -> Path:
    """The folder ``out``, made with its parents if missing."""
    folder = Path(out)
    blocking = file_in_the_way(folder, f"{option} {out}")
    if blocking is not None:
        where = "is a file" if blocking == folder else f"{blocking} is a file"
        raise HarnessError(f"{option} {out}: {where}, not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise HarnessError(f"{option} {out}: cannot make the folder: {_reason(error)}") from None
    return folder


def check_file(out: str | Path, option: str = "--out", keep: str | Path | None = None) -> Path:
    """``out`` can be written as a file (its folder made if missing); ``keep``
    is an input that must not be overwritten by it."""
    target = Path(out)
    shown = f"{option} {out}"
    kind = path_kind(target, shown)
    if kind == "folder":
        raise HarnessError(f"{shown}: is a directory; give a file name")
    if kind == "other":
        raise HarnessError(f"{shown}: not a regular file")
    if keep is not None and kind == "file" and target.samefile(keep):
        raise HarnessError(f"{shown}: is the input {keep}; give another file")
    blocking = file_in_the_way(target.parent, shown)
    if blocking is not None:
        raise HarnessError(f"{shown}: {blocking} is a file, not a folder")
    make_folder(target.parent, option)
    if len(os.fsencode(target.name)) > _name_max(target.parent):
        raise HarnessError(f"{shown}: {os.strerror(errno.ENAMETOOLONG)}")
    return target


def _name_max(folder: Path) -> int:
    try:
        return os.pathconf(folder, "PC_NAME_MAX")
    except (OSError, ValueError):
        return 255


def write_file(out: str | Path, data: str | bytes, option: str = "--out", keep: str | Path | None = None) -> Path:
    """Write ``data`` to ``out`` whole: into a new file beside it, renamed over it."""
    target = check_file(out, option, keep)
    payload = data.encode() if isinstance(data, str) else data
    try:
        handle, temporary = tempfile.mkstemp(dir=target.parent, prefix=".harness-", suffix=".part")
    except OSError as error:
        raise HarnessError(f"{option} {out}: cannot write in {target.parent}: {_reason(error)}") from None
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(payload)
        os.chmod(temporary, 0o666 & ~_umask())
        os.replace(temporary, target)
    except OSError as error:
        Path(temporary).unlink(missing_ok=True)
        raise HarnessError(f"{option} {out}: cannot write: {_reason(error)}") from None
    return target


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
