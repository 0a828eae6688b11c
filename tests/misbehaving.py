"""Solvers that break the rules, registered as an in-process plugin by tests."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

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


class Echo(Solver):
    """Reports, as its message, ``HARNESS_TEST_ECHO`` as its child process sees it."""

    name = "echo"

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        import os

        return SolverOutput("unsolved", message=os.environ.get("HARNESS_TEST_ECHO", "unset"))


class Nameless(Solver):
    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        return SolverOutput("unsolved")


class Spawner(Solver):
    """Starts a process that would outlive its run, records its pid in ``pidfile``,
    then ends as ``end`` says: return, hang (ignoring the deadline), raise, or exit
    (``os._exit``: the run's process dies without a report)."""

    name = "spawner"
    parameters = {
        "spawn": Parameter(
            "popen",
            "popen: an external sleep; session: the same in a session of its own; fork: a forked copy "
            "that sleeps; daemon: a double-forked sleep in a session of its own; fork-returns: a forked "
            "copy that returns from solve too",
            choices=("popen", "session", "fork", "daemon", "fork-returns"),
        ),
        "end": Parameter("return", "how solve ends", choices=("return", "hang", "raise", "exit")),
        "pidfile": Parameter("", "file the started process's pid is appended to"),
    }

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        spawn, end = self.params["spawn"], self.params["end"]
        if spawn == "fork-returns":
            pid = os.fork()
            if pid == 0:
                return SolverOutput("unsolved", message="the forked copy")
        else:
            pid = _spawn(spawn)
        with open(self.params["pidfile"], "a") as pidfile:
            pidfile.write(f"{pid}\n")
        if end == "hang":
            while True:
                time.sleep(0.01)
        if end == "raise":
            raise RuntimeError("solver bug after starting a process")
        if end == "exit":
            os._exit(3)
        return SolverOutput("unsolved", message="the run")


def _spawn(how: str) -> int:
    """Start a process ``how`` says; its pid."""
    if how in ("popen", "session"):
        return subprocess.Popen(["sleep", "1000"], start_new_session=how == "session").pid
    if how == "fork":
        pid = os.fork()
        if pid == 0:
            time.sleep(1000)
            os._exit(0)
        return pid
    read, write = os.pipe()
    middle = os.fork()
    if middle == 0:  # the classic daemon: a new session, then a grandchild orphaned at once
        os.setsid()
        if os.fork() == 0:
            os.write(write, f"{os.getpid()}\n".encode())
            os.execvp("sleep", ["sleep", "1000"])
        os._exit(0)
    os.waitpid(middle, 0)
    with os.fdopen(read) as pipe:
        return int(pipe.readline())


def spawned(pidfile: Path) -> list[int]:
    """The pids a ``Spawner`` recorded."""
    return [int(line) for line in pidfile.read_text().split()]


def wait_for_pid(pidfile: Path) -> int:
    """The first pid a ``Spawner`` records, once it has (up to 60 s)."""
    give_up = time.monotonic() + 60
    while not (pidfile.exists() and pidfile.read_text().endswith("\n")) and time.monotonic() < give_up:
        time.sleep(0.05)
    return spawned(pidfile)[0]


def running(pid: int) -> bool:
    """Whether ``pid`` is a live process (a zombie is dead: it only waits to be reaped)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_bytes()
    except OSError:
        return False
    return stat[stat.rfind(b")") + 2 :][:1] not in (b"Z", b"X")


def still_running(pids: list[int]) -> list[int]:
    """The ``pids`` still running once killed processes have had time to die (up to 5 s)."""
    give_up = time.monotonic() + 5
    while (alive := [pid for pid in pids if running(pid)]) and time.monotonic() < give_up:
        time.sleep(0.05)
    return alive


class Chatty(Solver):
    """Writes to stdout and stderr every way a solver can (print, os.write, a
    subprocess), after ``flood`` bytes of filler, then ends as ``end`` says."""

    name = "chatty"
    parameters = {
        "end": Parameter("return", "how solve ends", choices=("return", "hang", "segfault")),
        "flood": Parameter(0, "characters of filler printed first", minimum=0),
    }

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        if self.params["flood"]:
            print("x" * self.params["flood"])
        print("print to stdout")
        print("print to stderr", file=sys.stderr)
        os.write(1, b"os.write to fd 1\n")
        os.write(2, b"os.write to fd 2\n")
        subprocess.run(["echo", "echo from a subprocess"], check=True)
        if self.params["end"] == "hang":
            while True:
                time.sleep(0.01)
        if self.params["end"] == "segfault":
            os.kill(os.getpid(), signal.SIGSEGV)
        return SolverOutput("unsolved", message="said it all")


#: What ``Garbage`` returns for each ``kind``: a function of a valid solution's output and the context.
GARBAGE: dict[str, Callable[[SolverOutput, SolveContext], object]] = {
    "unknown-status": lambda out, ctx: SolverOutput("done", out.paths),  # type: ignore[arg-type]
    "status-none": lambda out, ctx: SolverOutput(None, out.paths),  # type: ignore[arg-type]
    "not-an-output": lambda out, ctx: None,
    "paths-a-string": lambda out, ctx: SolverOutput("solved", "abc"),  # type: ignore[arg-type]
    "path-a-number": lambda out, ctx: SolverOutput("solved", [7, *out.paths[1:]]),  # type: ignore[index]
    "float-cell": lambda out, ctx: _replace_cell(out, (1.5, 2)),
    "whole-float-cell": lambda out, ctx: _replace_cell(out, (1.0, 2.0)),
    "string-cell": lambda out, ctx: _replace_cell(out, ("1", "2")),
    "bool-cell": lambda out, ctx: _replace_cell(out, (True, False)),
    "none-cell": lambda out, ctx: _replace_cell(out, None),
    "triple-cell": lambda out, ctx: _replace_cell(out, (1, 2, 3)),
    "nested-cell": lambda out, ctx: _replace_cell(out, ((1, 2), (3, 4))),
    "numpy-integers": lambda out, ctx: SolverOutput(
        "solved", [[(np.int64(r), np.int32(c)) for r, c in path] for path in out.paths or []]
    ),
    "numpy-arrays": lambda out, ctx: SolverOutput("solved", [np.array(path) for path in out.paths or []]),
    "out-of-bounds": lambda out, ctx: _replace_cell(out, (-1, 10**30)),
    "stats-a-list": lambda out, ctx: _set_stats(ctx, [1, 2], out),
    "stats-a-list-and-float-cell": lambda out, ctx: _set_stats(ctx, [1, 2], _replace_cell(out, (1.5, 2))),
    "stats-unpicklable": lambda out, ctx: _set_stats(ctx, {"gen": (i for i in range(3))}, out),
}


def _replace_cell(output: SolverOutput, cell: object) -> SolverOutput:
    """``output`` with agent 0's second cell replaced by ``cell``."""
    assert output.paths is not None
    first = list(output.paths[0])
    first[1 if len(first) > 1 else 0] = cell  # type: ignore[call-overload]
    return SolverOutput("solved", [first, *output.paths[1:]])


def _set_stats(context: SolveContext, stats: object, output: SolverOutput) -> SolverOutput:
    context.stats = stats  # type: ignore[assignment]
    return output


class Garbage(Solver):
    """Solves (prioritized planning), then returns the junk ``kind`` names instead."""

    name = "garbage"
    parameters = {"kind": Parameter("float-cell", "what to return", choices=tuple(GARBAGE))}

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        output = PrioritizedPlanning().solve(instance, context)
        return GARBAGE[self.params["kind"]](output, context)  # type: ignore[return-value]


@hookimpl
def register_solvers(register: Callable[[type[Solver]], None]) -> None:
    register(Chaos)
