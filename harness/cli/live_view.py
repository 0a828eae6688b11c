"""``harness execute``'s live view of a lockstep execution: the step, each
robot's phase, target cell and pose, and whom the barrier is waiting for.

On a terminal (stderr) it is a table redrawn in place (rich ``Live``);
elsewhere it writes one line per completed step, so a log stays readable.
The executor calls the view with each ``Progress`` (``Executor.watch``).
"""

from __future__ import annotations

from types import TracebackType

from rich.console import Console
from rich.live import Live
from rich.table import Table

from ..interfaces import Progress


class LockstepView:
    """A watcher for ``Executor.watch``; use it as a context manager around the execution."""

    def __init__(self, console: Console | None = None) -> None:
        self.console = console or Console(stderr=True)
        self.live = (
            Live(console=self.console, refresh_per_second=4, transient=False) if self.console.is_terminal else None
        )
        self.logged = 0  # the last step a line was written for

    def __enter__(self) -> LockstepView:
        if self.live is not None:
            self.live.start()
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, traceback: TracebackType | None
    ) -> None:
        if self.live is not None:
            self.live.stop()

    def __call__(self, progress: Progress) -> None:
        if self.live is not None:
            self.live.update(table(progress))
        elif not progress.waiting_for and progress.step > self.logged:
            self.logged = progress.step
            self.console.print(
                f"step {progress.step}/{progress.steps} done at {progress.elapsed_s:.1f} s", highlight=False
            )


def table(progress: Progress) -> Table:
    """The view of one moment: a row per robot under a title naming the step and whom the barrier waits for."""
    waiting = ", ".join(progress.waiting_for) or "nobody"
    title = f"step {progress.step}/{progress.steps} · {progress.elapsed_s:.1f} s · waiting for {waiting}"
    view = Table(title=title, title_justify="left")
    for column in ("robot", "to cell", "phase", "heard", "x m", "y m", "yaw °"):
        view.add_column(column, justify="right" if column.endswith(("m", "°")) else "left")
    for robot in progress.robots:
        view.add_row(
            robot.name,
            f"{robot.target[0]},{robot.target[1]}",
            robot.phase,
            "yes" if robot.heard else "-",
            f"{robot.x:.3f}",
            f"{robot.y:.3f}",
            f"{robot.yaw_deg:.1f}",
        )
    return view
