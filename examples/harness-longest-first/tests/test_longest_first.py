"""The example plugin runs the harness conformance kit, like every plugin should."""

from __future__ import annotations

import pytest
from harness_longest_first import LongestFirst

from harness import plugins


@pytest.mark.harness_kit(solver=LongestFirst)
def test_conformance(harness_check) -> None:  # type: ignore[no-untyped-def]
    harness_check()


def test_found_through_its_entry_point() -> None:
    assert plugins.SOLVERS.get("longest-first") is LongestFirst
