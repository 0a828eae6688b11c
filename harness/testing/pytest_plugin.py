"""pytest plugin (entry point ``pytest11``): parametrizes the conformance kit.

Mark a test with ``harness_kit(solver=Cls)``, ``harness_kit(meter=Cls)`` or
``harness_kit(executor=Cls, options={...})`` and take a ``harness_check``
argument; the test runs once per check, named after it. (Keywords, because a
mark called with a lone class would decorate that class instead.)
"""

from __future__ import annotations

from typing import Any

import pytest

from . import executor_checks, meter_checks, solver_checks


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "harness_kit(solver=None, meter=None, executor=None, options=None): run the harness conformance kit"
    )


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "harness_check" not in metafunc.fixturenames:
        return
    checks: list[Any] = []
    for marker in metafunc.definition.iter_markers("harness_kit"):
        if marker.args:
            raise pytest.UsageError("harness_kit takes keywords: harness_kit(solver=MySolver)")
        kwargs = dict(marker.kwargs)
        if "solver" in kwargs:
            checks += solver_checks(kwargs["solver"])
        if "meter" in kwargs:
            checks += meter_checks(kwargs["meter"])
        if "executor" in kwargs:
            checks += executor_checks(kwargs["executor"], kwargs.get("options"))
    if not checks:
        raise pytest.UsageError(f"{metafunc.function.__name__}: harness_check needs a harness_kit(...) mark")
    metafunc.parametrize("harness_check", checks, ids=[c.name for c in checks])
