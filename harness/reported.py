"""What a solver returned, checked against the interface in the run's child.

A plugin's ``solve`` may return anything: another type, an undeclared status,
paths of floats, strings, numpy arrays or the wrong shape, stats that are not a
dict. ``checked_output`` turns output that keeps to the interface into plain
types (numpy integers become ints) and says, in one line, how other output
breaks it. It runs in the child, before the report is sent, so the parent's
validator only ever sees lists of ``(row, col)`` int pairs and never crashes on
a solver's output.
"""

from __future__ import annotations

import operator
from collections.abc import Sequence
from typing import Any, cast, get_args

import numpy as np

from .interfaces import SolverOutput, Status

#: Statuses a solver may return (``interfaces.Status``); the others are the harness's verdicts.
DECLARED = get_args(Status)

Paths = list[list[tuple[int, int]]]


class Malformed(Exception):
    """A solver's output that breaks the interface: the run's status and why."""

    def __init__(self, status: str, problem: str) -> None:
        super().__init__(problem)
        self.status = status


def checked_output(output: object, stats: object) -> tuple[str, Paths | None, str]:
    """``output``'s status, its paths (for ``solved``) in plain types and its
    message. Malformed paths of a ``solved`` claim make it ``invalid``, with a
    message saying how; any other break of the interface (not a
    ``SolverOutput``, an undeclared status, ``stats`` not a dict with string
    keys) raises ``Malformed`` with status ``error``."""
    if not isinstance(stats, dict) or not all(isinstance(key, str) for key in stats):
        raise Malformed("error", f"context.stats must be a dict with string keys, got {_show(stats)}")
    try:
        status, paths = _status_and_paths(output)
    except Malformed as problem:
        if problem.status == "error":
            raise
        return problem.status, None, f"solver returned malformed paths: {problem}"
    assert isinstance(output, SolverOutput)
    return status, paths, str(output.message)


def _status_and_paths(output: object) -> tuple[str, Paths | None]:
    """``output``'s status and, for ``solved``, its paths as lists of int pairs."""
    if not isinstance(output, SolverOutput):
        raise Malformed("error", f"solve returned {_show(output)}, not a SolverOutput")
    status = output.status
    if not isinstance(status, str) or status not in DECLARED:
        raise Malformed("error", f"unknown status {_show(status)} (declared: {', '.join(DECLARED)})")
    if status != "solved" or output.paths is None:
        return status, None
    return status, _cells(output.paths)


def _cells(paths: object) -> Paths:
    """``paths`` as lists of ``(row, col)`` int pairs (numpy integers converted);
    anything else (floats, strings, bools, None, other shapes) is malformed."""
    if not _is_sequence(paths):
        raise Malformed("invalid", f"paths must be a list of paths, got {_show(paths)}")
    clean = []
    for agent, path in enumerate(cast(Sequence[Any], paths)):
        if not _is_sequence(path):
            raise Malformed("invalid", f"agent {agent}'s path must be a list of cells, got {_show(path)}")
        cells = []
        for t, cell in enumerate(cast(Sequence[Any], path)):
            pair = _pair(cell)
            if pair is None:
                raise Malformed(
                    "invalid", f"agent {agent} at t={t}: {_show(cell)} is not a (row, col) pair of integers"
                )
            cells.append(pair)
        clean.append(cells)
    return clean


def _is_sequence(value: object) -> bool:
    if isinstance(value, np.ndarray):
        return value.ndim >= 1
    return isinstance(value, Sequence) and not isinstance(value, (str, bytes, bytearray))


def _pair(cell: Any) -> tuple[int, int] | None:
    if not _is_sequence(cell) or len(cell) != 2:
        return None
    row, col = _integer(cell[0]), _integer(cell[1])
    return None if row is None or col is None else (row, col)


def _integer(value: Any) -> int | None:
    if isinstance(value, bool):
        return None
    try:
        return operator.index(value)  # anything with __index__: int, numpy integers
    except Exception:
        return None


def _show(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
