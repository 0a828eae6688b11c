"""Printing rich tables whole: on a terminal at its width, and to a pipe or a
file at the table's own width (or ``--width``), so no number or name is cut."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table


def print_table(table: Table, width: int | None = None) -> None:
    console = Console(width=width) if width else Console()
    if not width and not console.is_terminal:
        needed = Console(width=100_000).measure(table).maximum
        console = Console(width=max(needed, 20))
    console.print(table)
