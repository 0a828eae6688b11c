"""One isolated, bounded run: a solver on an instance, in a child process.

The solver gets a cooperative deadline; the harness also kills the child a
little after it (``kill_after``) and caps its address space, so a solver that
hangs, crashes or allocates without bound is recorded and the harness goes on.
Every returned solution is checked by the independent validator here, in the
parent, before anything is recorded.
"""

from __future__ import annotations

import multiprocessing
import os
import resource
import signal
import sys
import time
import traceback
from dataclasses import dataclass, field, replace
from typing import Any

from . import __version__
from .errors import HarnessError
from .interfaces import SolveContext, Solver
from .ledger import InformationLedger
from .model import Instance, costs
from .validate import validate

_context = multiprocessing.get_context("forkserver")
_context.set_forkserver_preload(["harness.runner"])


#: Packages the parent uses to build instances and read results, never needed
#: by a run: kept out of the fork server, since every object they bring in is
#: traversed by each full garbage collection of every solver's child.
PARENT_ONLY = frozenset({"networkx", "pandas", "matplotlib", "PIL"})


def preload(modules: list[str]) -> None:
    """Have the fork server import, once, ``modules`` (the solvers about to run)
    and every package this process has imported so far but ``PARENT_ONLY``.
    Each run's child re-runs the main module's imports (multiprocessing does,
    outside ``__main__`` guards); with them already in the server they cost
    nothing. Effective only before this process's first run starts the server."""
    loaded = {
        name.split(".")[0]
        for name, module in list(sys.modules.items())
        if getattr(module, "__file__", None) and not name.startswith("_")
    } - PARENT_ONLY
    _context.set_forkserver_preload(["harness.runner", *modules, *sorted(loaded - set(modules))])


#: Statuses a run can end with.
STATUSES = ("solved", "unsolved", "infeasible", "timeout", "invalid", "error", "out-of-memory")


@dataclass
class RunResult:
    status: str
    runtime_s: float
    paths: list[list[tuple[int, int]]] | None = None
    makespan: int | None = None
    sum_of_costs: int | None = None
    error: str = ""
    violations: list[dict[str, Any]] = field(default_factory=list)
    stats: dict[str, Any] = field(default_factory=dict)
    ledger: InformationLedger | None = None
    peak_memory_mb: float | None = None
    harness_version: str = __version__


@dataclass(frozen=True)
class _Returned:
    """The child's report of a solver that returned: its output and what it disclosed."""

    status: str
    paths: list[list[tuple[int, int]]] | None
    message: str
    stats: dict[str, Any]
    ledger: dict[str, Any]
    runtime_s: float
    peak_memory_mb: float = 0.0


@dataclass(frozen=True)
class _Failed:
    """The child's report of a solver that raised: ``error`` or ``out-of-memory``."""

    status: str
    error: str
    runtime_s: float
    peak_memory_mb: float = 0.0


@dataclass(frozen=True)
class _Refused:
    """The child's report of a solver that raised ``HarnessError``: the user's
    mistake (a bad parameter found late), not a run to store."""

    message: str
    runtime_s: float
    peak_memory_mb: float = 0.0


def kill_after(time_limit: float) -> float:
    """Seconds after start at which the harness kills a solver that ignores its deadline."""
    return time_limit * 1.1 + 1.0


def _child(
    conn: Any,
    solver_cls: type[Solver],
    params: dict[str, Any],
    instance: Instance,
    time_limit: float,
    memory_limit_mb: int | None,
    seed: int,
) -> None:
    if memory_limit_mb:
        limit = memory_limit_mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    report = _solve(solver_cls, params, instance, time_limit, memory_limit_mb, seed)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    try:
        conn.send(replace(report, peak_memory_mb=peak))
    except MemoryError:
        conn.send(_Failed("out-of-memory", "MemoryError while reporting", report.runtime_s, peak))
    conn.close()


def _solve(
    solver_cls: type[Solver],
    params: dict[str, Any],
    instance: Instance,
    time_limit: float,
    memory_limit_mb: int | None,
    seed: int,
) -> _Returned | _Failed | _Refused:
    """Build the solver and run it, in the child; whatever it raises becomes a report."""
    ledger = InformationLedger(instance.agents)
    started = time.perf_counter()
    try:
        solver = solver_cls(**params)
        context = SolveContext(time.monotonic() + time_limit, time_limit, seed, ledger)
        output = solver.solve(instance, context)
        runtime = time.perf_counter() - started
        return _Returned(output.status, output.paths, output.message, context.stats, ledger.to_arrays(), runtime)
    except MemoryError:
        return _Failed(
            "out-of-memory", f"MemoryError above the {memory_limit_mb} MB cap", time.perf_counter() - started
        )
    except HarnessError as error:
        return _Refused(str(error), time.perf_counter() - started)
    except BaseException as error:  # the solver's bug, reported not raised
        lines = traceback.format_exception(error)
        text = f"{type(error).__name__}: {error}\n" + "".join(lines[-6:])
        return _Failed("error", text, time.perf_counter() - started)


def check_importable(solver_cls: type[Solver]) -> None:
    """Refuse, in one line, a run the child process could not start: the child
    imports the main module again (by its file) and the solver class (by its
    module), which a script read from standard input, ``python -c`` or an
    interactive session does not allow."""
    main = sys.modules.get("__main__")
    if main is None or getattr(main, "__spec__", None) is not None:
        return  # ``python -m``: re-imported by name
    main_file = getattr(main, "__file__", None)
    started_in = getattr(multiprocessing.process, "ORIGINAL_DIR", None) or ""  # where a relative path starts
    if main_file is not None and not os.path.isfile(os.path.join(started_in, main_file)):
        raise HarnessError(
            f"the main module was read from {main_file}, which a solver's child process cannot read again: "
            "save the script to a file and run it as `python script.py`"
        )
    if main_file is None and solver_cls.__module__ == "__main__":
        raise HarnessError(
            f"solver {solver_cls.__name__} is defined in a main module given with -c or typed interactively, "
            "which its child process cannot import: define it in a file and run or import that"
        )


def run_isolated(
    solver_cls: type[Solver],
    params: dict[str, Any],
    instance: Instance,
    time_limit: float,
    memory_limit_mb: int | None = 4096,
    seed: int = 0,
) -> RunResult:
    """Run ``solver_cls`` on ``instance`` in a child process and judge the outcome."""
    check_importable(solver_cls)
    receiver, sender = _context.Pipe(duplex=False)
    process = _context.Process(
        target=_child, args=(sender, solver_cls, params, instance, time_limit, memory_limit_mb, seed), daemon=True
    )
    wall_start = time.perf_counter()
    process.start()
    sender.close()
    report: _Returned | _Failed | _Refused | None = None
    budget = kill_after(time_limit)
    try:
        timed_out = not receiver.poll(budget)
        if not timed_out:
            try:
                report = receiver.recv()
            except (EOFError, OSError):
                report = None  # the child died without a word: its exit code says how
    finally:
        if report is None and process.is_alive():
            process.kill()
        process.join(5)
        if process.is_alive():
            process.kill()
            process.join()
        receiver.close()
    wall = time.perf_counter() - wall_start
    if report is None:
        return _silent_end(process.exitcode, timed_out, budget, wall)
    if isinstance(report, _Refused):
        raise HarnessError(f"solver {solver_cls.name}: {report.message}")
    if isinstance(report, _Failed):
        return RunResult(report.status, report.runtime_s, error=report.error, peak_memory_mb=report.peak_memory_mb)
    return _judge(instance, report, time_limit)


def _silent_end(code: int | None, timed_out: bool, budget: float, wall: float) -> RunResult:
    """The result of a child that sent nothing: killed at the budget, by a signal, or exited."""
    if timed_out:
        return RunResult("timeout", wall, error=f"killed after {budget:.1f} s: the solver ignored its deadline")
    if code is not None and code < 0:
        name = signal.Signals(-code).name
        status = "out-of-memory" if -code == signal.SIGKILL else "error"
        return RunResult(status, wall, error=f"solver process killed by {name}")
    return RunResult("error", wall, error=f"solver process exited with code {code} without a result")


def _judge(instance: Instance, report: _Returned, time_limit: float) -> RunResult:
    """A returned solution, validated here in the parent; costs only for a valid one."""
    ledger = InformationLedger.from_arrays(report.ledger)
    result = RunResult(
        report.status,
        report.runtime_s,
        error=report.message,
        stats=report.stats,
        ledger=ledger,
        peak_memory_mb=report.peak_memory_mb,
    )
    if report.status != "solved":
        return result
    paths = report.paths
    if paths is None:
        result.status, result.error = "invalid", "solver reported solved but returned no paths"
        return result
    violations = validate(instance, paths, limit=10)
    result.paths = paths
    if violations:
        result.status = "invalid"
        result.violations = [v.as_dict() for v in violations]
        result.error = "; ".join(str(v) for v in violations[:3])
        return result
    per_agent = costs(paths, instance.goals)
    result.makespan, result.sum_of_costs = max(per_agent, default=0), sum(per_agent)
    if report.runtime_s > time_limit:
        result.status = "timeout"
        result.error = f"solved in {report.runtime_s:.2f} s, beyond the {time_limit:g} s limit"
    return result


def limit_threads() -> None:
    """Numerical libraries in children use one thread: runs are the unit of parallelism."""
    for variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(variable, "1")
