"""ROS 2 test bodies on loopback only: a fresh network namespace, a random domain, separate processes.

DDS binds every interface and may join multicast groups, so a ROS test run on a
shared machine could talk to, or command, whatever else is on the network. The
``ros_loopback`` fixture runs a test body (a module-level function) in a child
process inside a new network namespace (``unshare -n`` as root) where only
``lo`` is up, with a random ``ROS_DOMAIN_ID`` and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``. Inside the body, ``spawn`` starts
further module-level functions as their own processes in the same namespace
(a service server and its client, a publisher and its subscriber), and
``Child.result`` returns what each returned (JSON).

Where rclpy, root or ``unshare``/``ip`` is missing the test is skipped with the
reason; with ``HARNESS_REQUIRE_ROS=1`` (CI) it fails instead, so ROS tests
cannot skip silently there.
"""

from __future__ import annotations

import importlib.util
import json
import os
import random
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

REQUIRE = "HARNESS_REQUIRE_ROS"
_RESULT = "HARNESS-ROS-RESULT "
_children: list[Child] = []


def unavailable(*modules: str) -> str | None:
    """Why ROS tests needing ``modules`` (besides rclpy) cannot run here, or None when they can."""
    if importlib.util.find_spec("rclpy") is None:
        return "rclpy is not installed: pip install 'mapf-harness[ros]'"
    for module in modules:
        if importlib.util.find_spec(module) is None:
            return f"{module} is not installed: run harness robots setup"
    if os.geteuid() != 0:
        return "a loopback-only network namespace needs root (unshare -n)"
    for tool in ("unshare", "ip"):
        if shutil.which(tool) is None:
            return f"{tool} is not on PATH: it makes the loopback-only network namespace"
    return None


def require_ros(*modules: str) -> None:
    """Skips the calling test with the reason ROS cannot run here; fails instead under HARNESS_REQUIRE_ROS=1."""
    reason = unavailable(*modules)
    if reason is None:
        return
    if os.environ.get(REQUIRE) == "1":
        pytest.fail(f"{REQUIRE}=1 but {reason}", pytrace=False)
    pytest.skip(reason)


@dataclass(frozen=True)
class Loopback:
    """One ROS domain, reached only on ``lo`` of a namespace made per ``run``."""

    domain_id: int

    def environment(self) -> dict[str, str]:
        return {
            **os.environ,
            "ROS_DOMAIN_ID": str(self.domain_id),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp",
        }

    def run(self, body: Callable[..., Any], *args: Any, timeout: float = 120.0) -> Any:
        """``body(*args)`` in a new network namespace with only ``lo`` up; returns its JSON result.

        ``timeout`` only stops a hung body (the whole process group is killed); it asserts nothing.
        """
        command = ["unshare", "-n", "--", "sh", "-c", 'ip link set lo up && exec "$0" "$@"', *_call(body, args)]
        process = subprocess.Popen(
            command,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=self.environment(),
            start_new_session=True,
        )
        return Child(process, body.__qualname__, group=True).result(timeout)


@pytest.fixture
def ros_loopback() -> Loopback:
    """A ``Loopback`` with a random domain id (1..101); skips (or fails) where ROS cannot run."""
    require_ros()
    return Loopback(random.randint(1, 101))


@dataclass
class Child:
    """A body running as its own process; ``result`` waits for it and returns what it returned.

    ``group``: the child leads a process group holding everything it spawned (the namespace's first process).
    """

    process: subprocess.Popen[str]
    name: str
    group: bool = False

    def result(self, timeout: float = 60.0) -> Any:
        try:
            out, err = self.process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            out, err = self.process.communicate()
            raise AssertionError(f"{self.name} still running after {timeout} s; its stderr:\n{err[-4000:]}") from None
        if self.process.returncode != 0:
            raise AssertionError(f"{self.name} exited {self.process.returncode}; its stderr:\n{err[-4000:]}")
        lines = [line for line in out.splitlines() if line.startswith(_RESULT)]
        if not lines:
            raise AssertionError(f"{self.name} returned no result; its stdout:\n{out[-4000:]}")
        return json.loads(lines[-1][len(_RESULT) :])

    def stop(self) -> None:
        """Kills the child, and with ``group`` its whole process group: also once the child has
        exited, as a process it left behind may still hold its output open."""
        try:
            if self.group:
                os.killpg(self.process.pid, signal.SIGKILL)
            elif self.process.poll() is None:
                self.process.kill()
        except ProcessLookupError:
            pass


def spawn(body: Callable[..., Any], *args: Any) -> Child:
    """Starts ``body(*args)`` as its own process in the current namespace and environment.

    Children a body leaves running are killed when the body returns; they stay in the body's process
    group, so a body killed for its timeout takes them with it.
    """
    process = subprocess.Popen(_call(body, args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    child = Child(process, body.__qualname__)
    _children.append(child)
    return child


def _call(body: Callable[..., Any], args: tuple[Any, ...]) -> list[str]:
    source = Path(sys.modules[body.__module__].__file__ or "")
    return [sys.executable, "-m", "harness.testing.ros", str(source), body.__qualname__, json.dumps(list(args))]


def _load(source: str, name: str) -> Callable[..., Any]:
    spec = importlib.util.spec_from_file_location("_harness_ros_body", source)
    if spec is None or spec.loader is None:
        raise SystemExit(f"cannot load {source}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    body: Callable[..., Any] = getattr(module, name)
    return body


def _main(argv: list[str]) -> None:
    source, name, args = argv
    try:
        value = _load(source, name)(*json.loads(args))
    finally:
        for child in _stopping():
            child.stop()
    print(_RESULT + json.dumps(value), flush=True)


def _stopping() -> Iterator[Child]:
    """What the body spawned: run as ``__main__``, this module's list is the imported copy's."""
    from harness.testing import ros

    while ros._children:
        yield ros._children.pop()


if __name__ == "__main__":
    _main(sys.argv[1:])
