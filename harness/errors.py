"""The one error type a user sees as a single red line (exit code 2)."""

from __future__ import annotations


class HarnessError(Exception):
    """A mistake in the user's input: a file, field or value that is wrong.

    The CLI prints ``str(error)`` on one line and exits 2; anything else is a bug
    and keeps its traceback.
    """


class PluginUnavailable(HarnessError):
    """A plugin is installed but its optional dependency is missing."""
