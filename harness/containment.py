"""How a run's process tree is contained: found, capped, heard and killed whole.

A run's child (``runner``) calls ``contain`` first: it becomes the leader of a
session of its own and the subreaper of every process its solver starts, so
the whole tree stays findable under it in ``/proc`` even when a process in it
double-forks or leaves the session. The parent kills that tree at the deadline
(``kill_tree``) and the child kills its own descendants before it reports
(``end_descendants``); each descendant is stopped before its children are
looked for, so none escapes by forking meanwhile. The child's address space is
capped (``memory_cap``, never above a hard limit already in force, which a
child cannot raise), and what the tree writes to fds 1 and 2 goes to a pipe
whose tail (``Tail``, the last ``LOG_BYTES``) becomes the run's log, never the
harness's own output.
"""

from __future__ import annotations

import ctypes
import multiprocessing.forkserver
import os
import resource
import signal
import sys
import time
from typing import Any

#: How much of a run's output its log keeps: the last 64 KiB.
LOG_BYTES = 64 * 1024
#: Bytes in a megabyte, the unit of memory limits.
MB = 1024 * 1024

_PR_SET_PDEATHSIG = 1
_PR_SET_CHILD_SUBREAPER = 36
_libc = ctypes.CDLL(None, use_errno=True) if sys.platform == "linux" else None


# --- the child, before and after its solver ------------------------------------------------------


def contain() -> None:
    """Make this child a session leader (its process group is killed whole), the
    subreaper of its descendants (an orphan of a process the solver started stays
    findable under it) and mortal with its parent, the fork server. The fork
    server lives while any process holds the fd it hands each child (so that
    children may start processes of their own through it); closed here, it ends
    with the harness process, and this child with it."""
    os.setsid()
    server = multiprocessing.forkserver._forkserver
    alive = getattr(server, "_forkserver_alive_fd", None)
    if alive is not None:
        os.close(alive)
        server._forkserver_alive_fd = None  # type: ignore[attr-defined]
    if _libc is not None:
        _libc.prctl(_PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0)
        _libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)


def capture_output(log: Any) -> None:
    """Point fds 1 and 2 (inherited by every process the solver starts) at the
    run's log pipe, and line-buffer Python's streams so a killed run's lines are there."""
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()
    os.dup2(log.fileno(), 1)
    os.dup2(log.fileno(), 2)
    log.close()
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            reconfigure(line_buffering=True)


def memory_cap(memory_limit_mb: int | None) -> tuple[int | None, tuple[str, ...]]:
    """The address-space cap, in bytes, a run gets for ``memory_limit_mb`` and the
    note that records it when a lower hard limit already in force (``ulimit -v``,
    a cluster's) lowers it: a child cannot raise its hard limit, only meet it."""
    if not memory_limit_mb:
        return None, ()
    requested = memory_limit_mb * MB
    hard = resource.getrlimit(resource.RLIMIT_AS)[1]
    if hard == resource.RLIM_INFINITY or hard >= requested:
        return requested, ()
    return hard, (f"memory cap {memory_limit_mb} MB lowered to the hard limit {hard / MB:g} MB already in force",)


def cap_memory(cap: int) -> None:
    """Cap the address space at ``cap`` bytes, never above the hard limit in force here."""
    hard = resource.getrlimit(resource.RLIMIT_AS)[1]
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))


def end_descendants(timeout: float = 2.0) -> None:
    """In the child, after the solver: kill every process it started and reap them
    (as their subreaper the child inherits each orphan, so every one is a descendant)."""
    if not _has_children():
        return
    for pid in _stop_descendants(os.getpid()):
        _signal(pid, signal.SIGKILL)
    give_up = time.monotonic() + timeout
    while _has_children() and time.monotonic() < give_up:
        time.sleep(0.001)


def _has_children() -> bool:
    """Whether this process has a child (reaping any that already exited)."""
    while True:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return False
        if pid == 0:
            return True


# --- the parent, ending a run --------------------------------------------------------------------


def kill_tree(pid: int) -> list[int]:
    """Stop the run's child, then each of its descendants, then kill them all and
    the child's process group; the descendants killed."""
    _signal(pid, signal.SIGSTOP)
    descendants = _stop_descendants(pid)
    for each in (pid, *descendants):
        _signal(each, signal.SIGKILL)
    kill_group(pid)
    return descendants


def kill_group(pgid: int) -> None:
    """Kill every process left in the process group ``pgid``."""
    try:
        os.killpg(pgid, signal.SIGKILL)
    except OSError:
        pass  # no process left in it


def wait_gone(pids: list[int], timeout: float = 2.0) -> None:
    """Wait (a bounded time) until the killed ``pids`` are dead, zombies included."""
    give_up = time.monotonic() + timeout
    while pids and time.monotonic() < give_up:
        pids = [pid for pid in pids if _alive(pid)]
        if pids:
            time.sleep(0.002)


# --- the process table ---------------------------------------------------------------------------


def _proc_stat(pid: int | str) -> list[bytes] | None:
    """The fields of ``/proc/PID/stat`` after the command name (state, ppid, pgrp, ...)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as stat:
            text = stat.read()
    except OSError:
        return None
    return text[text.rfind(b")") + 2 :].split()


def _parents() -> dict[int, int]:
    """Every process's parent, read from ``/proc``."""
    table = {}
    for name in os.listdir("/proc") if os.path.isdir("/proc") else ():
        fields = _proc_stat(name) if name.isdigit() else None
        if fields is not None:
            table[int(name)] = int(fields[1])
    return table


def _stop_descendants(root: int) -> list[int]:
    """Stop (SIGSTOP) every descendant of ``root`` and list them. Each is stopped
    before its children are looked for, and the table is read again until a pass
    finds none new, so none escapes by forking meanwhile."""
    found: list[int] = []
    while True:
        children: dict[int, list[int]] = {}
        for pid, parent in _parents().items():
            children.setdefault(parent, []).append(pid)
        known, queue, new = {root, *found}, [root, *found], []
        while queue:
            for pid in children.get(queue.pop(), ()):
                if pid not in known:
                    _signal(pid, signal.SIGSTOP)
                    known.add(pid)
                    queue.append(pid)
                    new.append(pid)
        if not new:
            return found
        found.extend(new)


def _signal(pid: int, signum: int) -> None:
    try:
        os.kill(pid, signum)
    except OSError:
        pass  # gone already (or not ours to signal)


def _alive(pid: int) -> bool:
    fields = _proc_stat(pid)
    return fields is not None and fields[0] not in (b"Z", b"X")


# --- the run's log -------------------------------------------------------------------------------


class Tail:
    """The last ``LOG_BYTES`` a run wrote, and how many came before them."""

    def __init__(self) -> None:
        self.kept = bytearray()
        self.dropped = 0

    def read(self, conn: Any) -> bool:
        """Read what is there; False at the end (or on an error)."""
        try:
            data = os.read(conn.fileno(), 1 << 16)
        except BlockingIOError:
            return True
        except OSError:
            return False
        self._keep(data)
        return bool(data)

    def drain(self, conn: Any) -> None:
        """Read what is left without waiting (a process that escaped may hold the pipe open)."""
        try:
            os.set_blocking(conn.fileno(), False)
        except OSError:
            return
        while True:
            try:
                data = os.read(conn.fileno(), 1 << 16)
            except OSError:
                return
            if not data:
                return
            self._keep(data)

    def text(self) -> str:
        """The log: the tail, headed by how many earlier bytes were not kept."""
        excess = max(0, len(self.kept) - LOG_BYTES)
        dropped = self.dropped + excess
        tail = bytes(self.kept[excess:]).decode("utf-8", errors="replace")
        return f"[{dropped} earlier bytes not kept]\n{tail}" if dropped else tail

    def _keep(self, data: bytes) -> None:
        """Append ``data``, trimming to the last ``LOG_BYTES`` once twice that is held."""
        self.kept += data
        if len(self.kept) > 2 * LOG_BYTES:
            excess = len(self.kept) - LOG_BYTES
            del self.kept[:excess]
            self.dropped += excess
