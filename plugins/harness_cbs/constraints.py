"""The constraints a CBS node puts on its agents, and the branches a conflict splits into.

Each kind reads the fields ``(about, cell, time, to)`` its own way (after
CBSH2-RTC's ``constraint_type``); ``about`` is the id, in the whole instance,
of the agent the constraint was made for.
"""

from __future__ import annotations

from collections.abc import Iterable
from enum import StrEnum
from typing import Any, Final, NamedTuple, assert_never

from harness.model import Cell, GridMap
from harness.search import ReservationTable
from harness.search.conflicts import Conflict

from .symmetry import barrier_cells


class ConstraintKind(StrEnum):
    """What a constraint forbids or requires of its agent. A ``StrEnum``, so
    that a member hashes as its string, in C (a plain ``Enum`` member's
    ``__hash__`` runs in Python at every cache look-up of a constraint set)."""

    VERTEX = "v"  # keep off ``cell`` at ``time``
    EDGE = "e"  # do not move ``cell`` -> ``to`` between ``time`` and ``time + 1``
    VERTEX_FROM = "from"  # keep off ``cell`` from ``time`` on (target conflicts)
    REST_AFTER = "rest"  # do not come to rest at the goal (``cell``) at ``time`` or before
    REST_BY = "by"  # come to rest at the goal (``cell``) by ``time``
    RANGE = "range"  # keep off ``cell`` at every timestep ``0..time`` (corridor reasoning)
    BARRIER = "bar"  # keep off each cell of the segment ``cell..to`` at ``time``, ``time + 1``, ... (rectangles)
    POSITIVE_VERTEX = "pv"  # be at ``cell`` at ``time`` (disjoint splitting)
    POSITIVE_EDGE = "pe"  # move ``cell`` -> ``to`` between ``time`` and ``time + 1`` (disjoint splitting)


# The kinds whose ``to`` is a cell; every other kind has ``to=None``.
WITH_TO = frozenset((ConstraintKind.EDGE, ConstraintKind.BARRIER, ConstraintKind.POSITIVE_EDGE))


class _Fields(NamedTuple):
    kind: ConstraintKind
    about: int
    cell: Cell
    time: int
    to: Cell | None = None


class Constraint(_Fields):
    """One constraint on one agent. A tuple (not a frozen dataclass): constraint
    sets key the low-level caches, and a tuple hashes and compares in C, where
    a dataclass's ``__hash__`` and ``__eq__`` run in Python at every look-up.
    Built only with a ``ConstraintKind`` and a ``to`` that matches it."""

    __slots__ = ()

    def __new__(cls, kind: ConstraintKind, about: int, cell: Cell, time: int, to: Cell | None = None) -> Constraint:
        if type(kind) is not ConstraintKind:
            raise TypeError(f"constraint kind {kind!r} is not a ConstraintKind")
        if (to is not None) != (kind in WITH_TO):
            raise ValueError(f"a {kind.name} constraint {'needs' if kind in WITH_TO else 'takes no'} 'to' cell")
        return tuple.__new__(cls, (kind, about, cell, time, to))

    @classmethod
    def _make(cls, iterable: Iterable[Any]) -> Constraint:  # type: ignore[override]  # same call, typed for this class
        return cls(*iterable)  # ``_replace`` comes through here: checked too


Constraints = tuple[Constraint, ...]


class Branch(NamedTuple):
    """One child of a split: the agent to replan with its new constraint, and
    optionally ``kept``, a constraint (with its agent) that the other agent's
    current path already meets."""

    agent: int
    constraint: Constraint
    kept: tuple[int, Constraint] | None = None


# The kinds as ``Final`` names: the hot loops below test ``kind is _VERTEX``, a
# global load each, where a ``match`` on ``ConstraintKind.VERTEX`` costs an
# attribute look-up on the enum class per case tried; mypy still checks that
# every kind is handled (``assert_never``).
_VERTEX: Final = ConstraintKind.VERTEX
_EDGE: Final = ConstraintKind.EDGE
_VERTEX_FROM: Final = ConstraintKind.VERTEX_FROM
_REST_AFTER: Final = ConstraintKind.REST_AFTER
_REST_BY: Final = ConstraintKind.REST_BY
_RANGE: Final = ConstraintKind.RANGE
_BARRIER: Final = ConstraintKind.BARRIER
_POSITIVE_VERTEX: Final = ConstraintKind.POSITIVE_VERTEX
_POSITIVE_EDGE: Final = ConstraintKind.POSITIVE_EDGE


def reservation_table(grid: GridMap, constraints: Constraints) -> ReservationTable:
    """The low level's view of an agent's constraints."""
    table = ReservationTable(grid)
    for kind, _, cell, t, to in constraints:
        if kind is _VERTEX:
            table.block_vertex(cell, t)
        elif kind is _EDGE:
            assert to is not None
            table.block_edge(cell, to, t)
        elif kind is _VERTEX_FROM:
            table.block_from(cell, t)
        elif kind is _REST_AFTER:
            table.forbid_rest_until(t)
        elif kind is _REST_BY:
            table.require_rest_by(t)
        elif kind is _RANGE:
            table.block_window(cell, 0, t)
        elif kind is _BARRIER:
            assert to is not None
            for here, when in barrier_cells((cell, to, t)):
                table.block_vertex(here, when)
        elif kind is _POSITIVE_VERTEX:
            table.require_vertex(cell, t)
        elif kind is _POSITIVE_EDGE:
            assert to is not None
            table.require_vertex(cell, t)
            table.require_vertex(to, t + 1)
        else:
            assert_never(kind)
    return table


def disclosed_cells(constraints: Constraints) -> list[tuple[int, int, int, int]]:
    """What a constraint set tells its agent, one ``(about, row, col, time)`` per
    constrained cell: the ledger's ``constraint`` disclosure."""
    items: list[tuple[int, int, int, int]] = []
    for kind, about, cell, t, to in constraints:
        if kind is _VERTEX:
            items.append((about, cell[0], cell[1], t))
        elif kind is _EDGE or kind is _POSITIVE_EDGE:
            assert to is not None
            items.append((about, cell[0], cell[1], t))
            items.append((about, to[0], to[1], t + 1))
        elif kind is _BARRIER:
            assert to is not None
            items.extend((about, r, c, when) for (r, c), when in barrier_cells((cell, to, t)))
        elif (
            kind is _VERTEX_FROM
            or kind is _REST_AFTER
            or kind is _REST_BY
            or kind is _RANGE
            or kind is _POSITIVE_VERTEX
        ):
            items.append((about, cell[0], cell[1], t))
        else:
            assert_never(kind)
    return items


def branches(conflict: Conflict, ids: tuple[int, ...], positive: int | None = None) -> list[Branch]:
    """The children of a plain split of ``conflict``, each naming the other
    agent by its id in ``ids``.

    With ``positive`` (0 or 1) a vertex or edge conflict splits disjointly
    (Li et al. 2019): that agent keeps off the conflict in one child and is
    pinned to it in the other, where the other agent keeps off. No solution is
    in both children. Other agents are kept off the pinned move lazily: a
    later conflict with it has one child only, as the other child's agent has
    no path."""
    a, b = conflict.agents
    ia, ib = ids[a], ids[b]
    t = conflict.time
    if conflict.kind == "vertex":
        cell = conflict.cells[0]
        pins = (
            Constraint(ConstraintKind.POSITIVE_VERTEX, ib, cell, t),
            Constraint(ConstraintKind.POSITIVE_VERTEX, ia, cell, t),
        )
        children = [
            Branch(a, Constraint(ConstraintKind.VERTEX, ib, cell, t)),
            Branch(b, Constraint(ConstraintKind.VERTEX, ia, cell, t)),
        ]
    elif conflict.kind == "edge":
        cell, following = conflict.cells  # b moves cell -> following, a the other way
        pins = (
            Constraint(ConstraintKind.POSITIVE_EDGE, ib, following, t, cell),
            Constraint(ConstraintKind.POSITIVE_EDGE, ia, cell, t, following),
        )
        children = [
            Branch(a, Constraint(ConstraintKind.EDGE, ib, following, t, cell)),
            Branch(b, Constraint(ConstraintKind.EDGE, ia, cell, t, following)),
        ]
    elif conflict.kind == "target":
        return target_branches(conflict, ia, ib)
    else:
        raise ValueError(f"unknown conflict kind {conflict.kind!r}")
    if positive is not None:
        pinned, other = conflict.agents[positive], 1 - positive
        children[other] = children[other]._replace(kept=(pinned, pins[positive]))
    return children


def target_branches(conflict: Conflict, ia: int, ib: int) -> list[Branch]:
    """Li et al. (2019): agent ``a`` rests at its goal, where ``b`` is at the
    conflict's time ``t``. Either ``a`` comes to rest later than ``t`` (it may
    still pass its goal before), or ``a`` rests by ``t`` and ``b`` keeps off
    ``a``'s goal from ``t`` on: every solution keeps exactly one of the two,
    so the children share no solution."""
    a, b = conflict.agents
    t = conflict.time
    goal = conflict.cells[0]
    return [
        Branch(a, Constraint(ConstraintKind.REST_AFTER, ib, goal, t)),
        Branch(
            b,
            Constraint(ConstraintKind.VERTEX_FROM, ia, goal, t),
            (a, Constraint(ConstraintKind.REST_BY, ib, goal, t)),
        ),
    ]
