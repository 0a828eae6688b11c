"""Every hook a harness plugin can implement, and nothing else.

A plugin is a module (or object) with functions marked ``@hookimpl`` and
exposed through the ``harness`` entry-point group. Registration hooks take a
``register`` callback: call it once per class you provide.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:
    import click

    from .interfaces import Dataset, Executor, Meter, Planner, Policy, Solver

hookspec = pluggy.HookspecMarker("harness")
hookimpl = pluggy.HookimplMarker("harness")


@hookspec
def register_solvers(register: Callable[[type[Solver]], None]) -> None:
    """Called once when solvers are first needed.

    Call ``register(SolverClass)`` for each ``harness.Solver`` subclass the
    plugin provides; ``SolverClass.name`` is what ``--solver`` selects.
    """


@hookspec
def register_meters(register: Callable[[type[Meter]], None]) -> None:
    """Called once per run's metering.

    Call ``register(MeterClass)`` for each ``harness.Meter`` subclass. A meter
    measures every run (its figures stored with it) unless it says
    ``always = False``: then only the runs it is asked for (``--meter``, an
    experiment's ``meters``, a solver's ``meters``).
    """


@hookspec
def register_executors(register: Callable[[type[Executor]], None]) -> None:
    """Called when executors are listed or one is selected.

    Call ``register(ExecutorClass)`` for each ``harness.Executor`` subclass
    (a robot fleet, or a dry-run simulator).
    """


@hookspec
def register_datasets(register: Callable[[type[Dataset]], None]) -> None:
    """Called when datasets are first needed.

    Call ``register(DatasetClass)`` for each ``harness.Dataset`` subclass;
    ``DatasetClass.name`` is what ``--dataset`` selects.
    """


@hookspec
def register_planners(register: Callable[[type[Planner]], None]) -> None:
    """Called when a solver looks up its single-agent planner.

    Call ``register(PlannerClass)`` for each ``harness.Planner`` subclass (a
    search, or a learned policy) that solvers such as ``icmapf`` can select.
    """


@hookspec
def register_policies(register: Callable[[type[Policy]], None]) -> None:
    """Called when the policies are looked up (``harness models``, learned solvers).

    Call ``register(PolicyClass)`` for each ``harness.Policy`` subclass: a
    decentralized policy the rollout engine (``harness.rollout``) runs; its
    solver is a ``harness.rollout.RolloutSolver`` registered with
    ``register_solvers``.
    """


@hookspec
def register_commands(cli: click.Group) -> None:
    """Called once while the ``harness`` command line is built.

    Add subcommands with ``@cli.command()``; keep them thin and call the core.
    """
