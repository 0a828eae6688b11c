"""pytest plugin (entry point ``pytest11``): parametrizes the conformance kit.

Mark a test with ``harness_solver(Cls)``, ``harness_meter(Cls)`` or
``harness_executor(Cls, options=None)`` and take a ``harness_check`` argument;
the test runs once per check, named after it.
"""

from __future__ import annotations

from typing import Any

import pytest

from . import executor_checks, meter_checks, solver_checks


def pytest_configure(config: pytest.Config) -> None:
    for marker in ("harness_solver(cls)", "harness_meter(cls)", "harness_executor(cls, options=None)"):
        config.addinivalue_line("markers", f"{marker}: run the harness conformance kit on a plugin class")


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "harness_check" not in metafunc.fixturenames:
        return
    checks: list[Any] = []
    for marker in metafunc.definition.iter_markers():
        if marker.name == "harness_solver":
            checks += solver_checks(*marker.args)
        elif marker.name == "harness_meter":
            checks += meter_checks(*marker.args)
        elif marker.name == "harness_executor":
            checks += executor_checks(*marker.args, **marker.kwargs)
    if not checks:
        raise pytest.UsageError(f"{metafunc.function.__name__}: harness_check needs a harness_solver/meter/executor mark")
    metafunc.parametrize("harness_check", checks, ids=[c.name for c in checks])
