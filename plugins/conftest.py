"""Test isolation for the in-tree plugins' tests: see ``harness.testing.fixtures``."""

from harness.testing.fixtures import *  # noqa: F403  # fixtures and the session hook, by name
