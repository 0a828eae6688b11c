"""One isolated, bounded run: a solver on an instance, in a child process.

``run_isolated`` starts the run's child from the fork server (also from a
daemonic process, a Dask worker), waits for its report until ``kill_after``
the time limit and judges it. The child is contained before the solver starts
(``containment``: a session of its own, the subreaper of every process the
solver starts, its address space capped, its output the run's ``log``), checks
what the solver returned against the interface (``reported``), kills every
process the solver started and reports. The parent kills the whole tree of a
child that does not report in time, and judges every returned solution with
the independent validator: a solver that hangs, crashes, allocates without
bound, starts processes or returns junk is recorded and the harness goes on.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import multiprocessing.reduction
import os
import resource
import signal
import sys
import threading
import time
import traceback
import types
from dataclasses import dataclass, field, replace
from typing import Any

from . import __version__, containment
from .containment import LOG_BYTES as LOG_BYTES  # re-exported: how much of a run's output its log keeps
from .containment import memory_cap
from .errors import HarnessError
from .interfaces import SolveContext, Solver
from .ledger import InformationLedger
from .model import Instance, costs
from .reported import Malformed, checked_output
from .validate import validate

_context = multiprocessing.get_context("forkserver")
_context.set_forkserver_preload(["harness.runner"])


#: Packages the parent uses to build instances and read results, never needed
#: by a run: kept out of the fork server, since every object they bring in is
#: traversed by each full garbage collection of every solver's child.
PARENT_ONLY = frozenset({"networkx", "pandas", "matplotlib", "PIL"})


def preload(modules: list[str]) -> None:
    """Have the fork server import, once, ``modules`` (the solvers about to run)
    and what this process has imported so far: every package but
    ``PARENT_ONLY``, and by full name every module of the harness and of the
    solvers' packages that does not bring one in (``_clean``). Each run's child
    re-runs the main module's imports (multiprocessing does, outside
    ``__main__`` guards: the ``harness`` script imports ``harness.cli``); with
    them already in the server they cost nothing (the harness submodules a
    sweep's driver imports cost each run about 10 ms when they were not).
    Effective only before this process's first run starts the server."""
    own = {"harness", *(name.split(".")[0] for name in modules)}
    loaded = {name: module for name, module in list(sys.modules.items()) if getattr(module, "__file__", None)}
    packages = {name.split(".")[0] for name in loaded if not name.startswith("_")} - PARENT_ONLY
    submodules = _clean({name: module for name, module in loaded.items() if name.split(".")[0] in own})
    _context.set_forkserver_preload(["harness.runner", *modules, *sorted((packages | submodules) - set(modules))])


def _clean(candidates: dict[str, Any]) -> set[str]:
    """The ``candidates`` whose import brings in no ``PARENT_ONLY`` package: none
    of the modules they hold at their top (``import pandas``, ``from .frame
    import read_results``) is one, or is a candidate that does."""
    held = {name: _held(module) for name, module in candidates.items()}
    dirty = {name for name, refs in held.items() if any(ref.split(".")[0] in PARENT_ONLY for ref in refs)}
    while grown := {name for name, refs in held.items() if name not in dirty and refs & dirty}:
        dirty |= grown
    return {name for name in candidates if name not in dirty and not name.split(".")[-1].startswith("_")}


def _held(module: Any) -> set[str]:
    """The modules ``module`` holds at its top: modules it imported, and those of
    the classes and functions it imported from others."""
    refs = set()
    for value in vars(module).values():
        name = value.__name__ if isinstance(value, types.ModuleType) else getattr(value, "__module__", None)
        if isinstance(name, str) and name != module.__name__:
            refs.add(name)
    return refs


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
    #: What the solver wrote to stdout and stderr (the tail), kept with the run.
    log: str = ""
    #: Facts about how the run was bounded, for its record (a memory cap
    #: lowered to a hard limit already in force).
    notes: tuple[str, ...] = ()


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


_Report = _Returned | _Failed | _Refused


class RunStopped(Exception):
    """A run killed before its end because its caller stopped it (an interrupted sweep)."""


def kill_after(time_limit: float) -> float:
    """Seconds after start at which the harness kills a solver that ignores its deadline."""
    return time_limit * 1.1 + 1.0


# --- the child -----------------------------------------------------------------------------------


def _child(
    conn: Any,
    log: Any,
    solver_cls: type[Solver],
    params: dict[str, Any],
    instance: Instance,
    time_limit: float,
    memory_cap_bytes: int | None,
    seed: int,
    environment: dict[str, str],
) -> None:
    """The run: contained, solved, cleaned up, reported; then the child ends its
    process group with itself in it (whatever is left in it dies). The child
    takes the parent's environment as it is now (the fork server's is the one
    from when it started: a data directory set since would not be seen)."""
    os.environ.clear()
    os.environ.update(environment)
    containment.contain()
    containment.capture_output(log)
    me = os.getpid()
    if memory_cap_bytes:
        containment.cap_memory(memory_cap_bytes)
    report = _solve(solver_cls, params, instance, time_limit, memory_cap_bytes, seed)
    if os.getpid() != me:  # a copy the solver forked returned from ``solve``: only the run reports
        os._exit(0)
    containment.end_descendants()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    _send(conn, replace(report, peak_memory_mb=peak))
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()
    if os.getpgid(0) == me:
        os.killpg(me, signal.SIGKILL)
    os._exit(0)


def _send(conn: Any, report: _Report) -> None:
    """Send ``report``, or, if it cannot be pickled, a failure that says why."""
    try:
        data = multiprocessing.reduction.ForkingPickler.dumps(report)
    except MemoryError:
        data = multiprocessing.reduction.ForkingPickler.dumps(
            _Failed("out-of-memory", "MemoryError while reporting", report.runtime_s, report.peak_memory_mb)
        )
    except Exception as error:  # the solver's output (its stats) holds something that cannot be sent
        text = f"the solver's report cannot be sent: {type(error).__name__}: {error}"[:500]
        failure = _Failed("error", text, report.runtime_s, report.peak_memory_mb)
        data = multiprocessing.reduction.ForkingPickler.dumps(failure)
    conn.send_bytes(data)
    conn.close()


def _solve(
    solver_cls: type[Solver],
    params: dict[str, Any],
    instance: Instance,
    time_limit: float,
    memory_cap_bytes: int | None,
    seed: int,
) -> _Report:
    """Build the solver and run it, in the child; whatever it raises becomes a report."""
    ledger = InformationLedger(instance.agents)
    started = time.perf_counter()
    try:
        solver = solver_cls(**params)
        context = SolveContext(time.monotonic() + time_limit, time_limit, seed, ledger)
        output = solver.solve(instance, context)
        runtime = time.perf_counter() - started
        return _returned(output, context, runtime)
    except MemoryError:
        cap = f"{(memory_cap_bytes or 0) / containment.MB:g}"
        return _Failed("out-of-memory", f"MemoryError above the {cap} MB cap", time.perf_counter() - started)
    except HarnessError as error:
        return _Refused(str(error), time.perf_counter() - started)
    except BaseException as error:  # the solver's bug, reported not raised
        lines = traceback.format_exception(error)
        text = f"{type(error).__name__}: {error}\n" + "".join(lines[-6:])
        return _Failed("error", text, time.perf_counter() - started)


def _returned(output: object, context: SolveContext, runtime: float) -> _Returned | _Failed:
    """The report of a solver that returned: its output in plain types, or an
    ``error`` saying how it breaks the interface (``reported.checked_output``)."""
    try:
        status, paths, message = checked_output(output, context.stats)
    except Malformed as problem:
        return _Failed("error", f"solver output rejected: {problem}", runtime)
    return _Returned(status, paths, message, context.stats, context.ledger.to_arrays(), runtime)


# --- the parent ----------------------------------------------------------------------------------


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
    stop: threading.Event | None = None,
) -> RunResult:
    """Run ``solver_cls`` on ``instance`` in a child process and judge the outcome.
    Setting ``stop`` (from another thread) kills the run and raises ``RunStopped``."""
    check_importable(solver_cls)
    cap, notes = memory_cap(memory_limit_mb)
    receiver, sender = _context.Pipe(duplex=False)
    log_reader, log_writer = _context.Pipe(duplex=False)
    process = _context.Process(
        target=_child,
        args=(sender, log_writer, solver_cls, params, instance, time_limit, cap, seed, dict(os.environ)),
        daemon=True,
    )
    log = containment.Tail()
    wall_start = time.perf_counter()
    try:
        _start(process)
    finally:
        sender.close()
        log_writer.close()
    report: _Report | None = None
    budget = kill_after(time_limit)
    timed_out = False
    try:
        report, timed_out = _await(process, receiver, log_reader, log, budget, stop)
    finally:
        _finish(process, report is not None)
        log.drain(log_reader)
        receiver.close()
        log_reader.close()
    wall = time.perf_counter() - wall_start
    if isinstance(report, _Refused):
        raise HarnessError(f"solver {solver_cls.name}: {report.message}")
    result = _outcome(instance, report, time_limit, process.exitcode, timed_out, budget, wall)
    result.log, result.notes = log.text(), notes
    return result


_start_lock = threading.Lock()


def _start(process: multiprocessing.process.BaseProcess) -> None:
    """Start the run's child, also from a daemonic process (a Dask worker).

    multiprocessing refuses children to a daemonic process because it may be
    terminated without cleaning up after them; a run's child needs none of
    that: it is killed with its whole process group at the deadline and at the
    end of its run, and dies with its parent, the fork server, which ends with
    this process. So the flag the refusal reads is cleared while the child
    starts (under a lock: threads of one worker start runs concurrently).
    """
    config = multiprocessing.current_process()._config  # type: ignore[attr-defined]
    if not config.get("daemon"):
        process.start()
        return
    with _start_lock:
        config["daemon"] = False
        try:
            process.start()
        finally:
            config["daemon"] = True


def _await(
    process: Any, receiver: Any, log_reader: Any, log: containment.Tail, budget: float, stop: threading.Event | None
) -> tuple[_Report | None, bool]:
    """The child's report (None if it ended without one) and whether the budget ran
    out first; what it writes meanwhile goes to ``log``. ``stop`` is looked at every 0.1 s."""
    deadline = time.monotonic() + budget
    waiting = [receiver, log_reader, process.sentinel]
    while (left := deadline - time.monotonic()) > 0:
        ready = multiprocessing.connection.wait(waiting, left if stop is None else min(left, 0.1))
        if log_reader in ready and not log.read(log_reader):
            waiting.remove(log_reader)  # every writer closed it
        if receiver in ready or (process.sentinel in ready and receiver.poll(0)):
            return _receive(receiver, deadline - budget), False
        if process.sentinel in ready:
            return None, False
        if stop is not None and stop.is_set():
            raise RunStopped("the run was stopped before it ended")
    return None, True


def _receive(receiver: Any, started: float) -> _Report | None:
    """The report in ``receiver``; ``started`` (monotonic) times one that cannot be read."""
    try:
        report: _Report = receiver.recv()
    except (EOFError, OSError):
        return None  # the child died without a word: its exit code says how
    except Exception as error:  # sent, but it cannot be read back here
        text = f"the solver's report cannot be read: {type(error).__name__}: {error}"[:500]
        return _Failed("error", text, time.monotonic() - started)
    return report


def _finish(process: Any, reported: bool) -> None:
    """Leave nothing of the run running. A child that reported has killed what
    its solver started and then its own group; one that did not is stopped and
    killed with its descendants and group, or, if it ended on its own, its
    group is killed (what left its session with it gone cannot be found)."""
    killed = False
    if not reported and process.is_alive():
        containment.wait_gone(containment.kill_tree(process.pid))
        killed = True
    process.join(5)
    if process.is_alive():  # reported, then stuck
        containment.wait_gone(containment.kill_tree(process.pid))
        process.join()
    elif not reported and not killed:
        containment.kill_group(process.pid)


def _outcome(
    instance: Instance,
    report: _Returned | _Failed | None,
    time_limit: float,
    code: int | None,
    timed_out: bool,
    budget: float,
    wall: float,
) -> RunResult:
    """The run's result from what the child reported (or did not)."""
    if report is None:
        return _silent_end(code, timed_out, budget, wall)
    if isinstance(report, _Failed):
        return RunResult(report.status, report.runtime_s, error=report.error, peak_memory_mb=report.peak_memory_mb)
    try:
        return _judge(instance, report, time_limit)
    except Exception as error:  # a bug on this side must not end the sweep: the run says what happened
        text = f"the harness could not judge the solver's output: {type(error).__name__}: {error}"
        return RunResult("error", report.runtime_s, error=text[:500], peak_memory_mb=report.peak_memory_mb)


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
