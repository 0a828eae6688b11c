"""What a stored run's row holds, and how it is packed on the way in and
decoded on the way out.

A run's outcome fills most columns (``outcome_values``), its key the rest
(``RunKey.values``). Solutions are zlib-compressed JSON and ledgers compressed
NumPy archives, so a row stays small; parameters, statistics, figures,
violations, sources and notes are JSON text. A reader decodes the columns it
needs after every scalar column's type is checked: a row that cannot be
decoded raises ``CorruptRow``, which readers report with the run's id and skip
(``readable``) rather than stop on or show wrong.
"""

from __future__ import annotations

import io
import json
import socket
import sqlite3
import sys
import time
import zlib
from collections.abc import Callable, Iterable, Iterator
from typing import Any

import numpy as np

from ..interfaces import Statistic
from ..ledger import InformationLedger
from ..runner import RunResult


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


def outcome_values(result: RunResult, metrics: dict[str, Any], sources: tuple[tuple[str, str], ...]) -> dict[str, Any]:
    """The columns a run's outcome fills, packed for storing, with when and
    where it was recorded; ``sources`` are the dataset files' checksums."""
    return {
        "harness_version": result.harness_version,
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


def figure_values(metrics: dict[str, Any], declared: dict[str, Statistic]) -> dict[str, Any]:
    """The column value of each declared figure: as measured, a breakdown as
    JSON text."""
    values = {}
    for name, figure in declared.items():
        value = metrics.get(name)
        values[name] = json.dumps(value, sort_keys=True) if figure.breakdown and value is not None else value
    return values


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
