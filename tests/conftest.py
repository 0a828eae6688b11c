"""Test isolation for the core's tests: see ``harness.testing.fixtures``."""

from harness.testing.fixtures import *  # noqa: F403  # fixtures and the session hook, by name
