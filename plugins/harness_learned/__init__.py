"""Learned decentralized MAPF methods run by the rollout engine
(``harness.rollout``): each a ``Policy`` and the ``RolloutSolver`` that runs it.
torch is needed to run them (``pip install 'mapf-harness[learned]'``); without
it they are listed as unavailable. Networks are in ``nets``.
"""

from __future__ import annotations

from collections.abc import Callable

from harness import hookimpl
from harness.interfaces import Policy, Solver

from .dcc import DCCPolicy, DCCSolver
from .dhc import DHCPolicy, DHCSolver
from .eph import EPHPolicy, EPHSolver
from .follower import FollowerLite, FollowerLiteSolver
from .scrimp import Scrimp, ScrimpSolver

__version__ = "0.1.0"

#: Every method of this plugin: its policy and its solver.
METHODS: tuple[tuple[type[Policy], type[Solver]], ...] = (
    (DCCPolicy, DCCSolver),
    (DHCPolicy, DHCSolver),
    (EPHPolicy, EPHSolver),
    (FollowerLite, FollowerLiteSolver),
    (Scrimp, ScrimpSolver),
)


@hookimpl
def register_policies(register: Callable[[type[Policy]], None]) -> None:
    for policy, _ in METHODS:
        register(policy)


@hookimpl
def register_solvers(register: Callable[[type[Solver]], None]) -> None:
    for _, solver in METHODS:
        register(solver)
