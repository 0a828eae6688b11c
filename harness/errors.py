"""The one error type a user sees as a single red line (exit code 2)."""

from __future__ import annotations


class HarnessError(Exception):
    """A mistake in the user's input: a file, field or value that is wrong.

    The CLI prints ``str(error)`` on one line and exits 2; anything else is a bug
    and keeps its traceback.
    """


class PluginUnavailable(HarnessError):
    """A plugin is installed but its optional dependency is missing."""


class ParameterError(HarnessError):
    """A plugin parameter given a value it does not accept.

    ``str()`` is the command-line form (``--param NAME=VALUE: expected ...``);
    loaders of other sources (experiment files) reword it from the fields.
    """

    def __init__(self, name: str, value: object, expected: str, shown: str | None = None) -> None:
        self.name, self.value, self.expected = name, value, expected
        plain = shown if shown is not None and shown.isprintable() else repr(value)
        super().__init__(f"--param {name}={plain}: expected {expected}")
