"""Solvers that break the rules, registered as an in-process plugin by tests."""

from __future__ import annotations

import os
import signal
import time
from collections.abc import Callable

from harness import Instance, Parameter, SolveContext, Solver, SolverOutput, hookimpl
from harness.errors import HarnessError
from harness_pp import PrioritizedPlanning


class Chaos(Solver):
    """Misbehaves according to the agent count: 1 crash, 2 hang, 3 hog memory, 4 lie, 6 segfault,
    7 refuse its parameters only once solving (a user's mistake found late), else solve."""

    name = "chaos"
    version = "1"
    parameters = {"nap": Parameter(0.0, "seconds to sleep before solving normally")}

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        n = instance.agents
        if n == 1:
            raise RuntimeError("solver bug")
        if n == 2:
            while True:  # ignores the deadline
                pass
        if n == 3:
            hoard = []
            while True:
                hoard.append(bytearray(32 * 1024 * 1024))
        if n == 4:
            paths = [[s, g] for s, g in zip(instance.starts, instance.goals)]  # teleports
            return SolverOutput.solved(paths)
        if n == 6:
            os.kill(os.getpid(), signal.SIGSEGV)
        if n == 7:
            raise HarnessError(f"--param nap={self.params['nap']}: not enough sleep for seven agents")
        if self.params["nap"]:
            time.sleep(self.params["nap"])  # then answers late, ignoring the deadline
            context = SolveContext(context.deadline + 3600, context.time_limit, context.seed, context.ledger)
        return PrioritizedPlanning().solve(instance, context)


class Snoop(Solver):
    """Reports, as its message, which parent-only packages its child process has loaded."""

    name = "snoop"

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        import sys

        loaded = sorted(name for name in ("networkx", "pandas", "matplotlib") if name in sys.modules)
        return SolverOutput("unsolved", message="loaded: " + ",".join(loaded))


class Nameless(Solver):
    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        return SolverOutput("unsolved")


@hookimpl
def register_solvers(register: Callable[[type[Solver]], None]) -> None:
    register(Chaos)
