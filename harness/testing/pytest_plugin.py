"""pytest plugin (entry point ``pytest11``): parametrizes the conformance kit.

Mark a test with ``harness_kit(solver=Cls)`` (``params={...}`` or a list of
such dicts runs the kit once per parameter set), ``harness_kit(meter=Cls)`` or
``harness_kit(executor=Cls, options={...})`` and take a ``harness_check``
argument; the test runs once per check, named after it. An unknown keyword is
a usage error. (Keywords, because a
mark called with a lone class would decorate that class instead.)
"""

from __future__ import annotations

from typing import Any

import pytest

from . import Check, executor_checks, meter_checks, solver_checks

KEYWORDS = frozenset({"solver", "params", "meter", "executor", "options"})


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        "harness_kit(solver=None, params=None, meter=None, executor=None, options=None): "
        "run the harness conformance kit (params: one dict or a list of dicts, one kit run each)",
    )


def _parameter_sets(value: Any) -> list[dict[str, Any]]:
    if value is None:
        return [{}]
    if isinstance(value, dict):
        return [value]
    if isinstance(value, (list, tuple)) and all(isinstance(v, dict) for v in value) and value:
        return list(value)
    raise pytest.UsageError(f"harness_kit params={value!r}: expected a dict or a non-empty list of dicts")


def checks_for(kwargs: dict[str, Any]) -> list[Check]:
    """The checks a ``harness_kit(**kwargs)`` mark asks for; a usage error for anything else."""
    unknown = sorted(set(kwargs) - KEYWORDS)
    if unknown:
        raise pytest.UsageError(f"harness_kit: unknown keyword {unknown[0]!r} (known: {', '.join(sorted(KEYWORDS))})")
    if "params" in kwargs and "solver" not in kwargs:
        raise pytest.UsageError("harness_kit: params= goes with solver=")
    if "options" in kwargs and "executor" not in kwargs:
        raise pytest.UsageError("harness_kit: options= goes with executor=")
    checks: list[Check] = []
    if "solver" in kwargs:
        for params in _parameter_sets(kwargs.get("params")):
            checks += solver_checks(kwargs["solver"], params)
    if "meter" in kwargs:
        checks += meter_checks(kwargs["meter"])
    if "executor" in kwargs:
        checks += executor_checks(kwargs["executor"], kwargs.get("options"))
    return checks


def pytest_generate_tests(metafunc: pytest.Metafunc) -> None:
    if "harness_check" not in metafunc.fixturenames:
        return
    checks: list[Check] = []
    for marker in metafunc.definition.iter_markers("harness_kit"):
        if marker.args:
            raise pytest.UsageError("harness_kit takes keywords: harness_kit(solver=MySolver)")
        checks += checks_for(dict(marker.kwargs))
    if not checks:
        raise pytest.UsageError(f"{metafunc.function.__name__}: harness_check needs a harness_kit(...) mark")
    metafunc.parametrize("harness_check", checks, ids=[c.name for c in checks])
