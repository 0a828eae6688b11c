"""``harness train``: train the paper's single-agent planner (thin over ``training``).

The progress bar (episode, moving-average return, success rate over the last
100 episodes, epsilon or the entropy coefficient) shows on a terminal only;
elsewhere a plain line is printed at each checkpoint.
"""

from __future__ import annotations

import importlib.util
import shlex
import sys
from pathlib import Path
from typing import Any

import click
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from harness.errors import HarnessError

ALGORITHMS = ("ddqn", "ppo")
#: The most ``--episodes`` (ten times the paper's 30,000 episodes).
MAX_EPISODES = 300_000


@click.command("train")
@click.option("--algo", required=True, type=click.Choice(ALGORITHMS), help="Double DQN or PPO.")
@click.option("--preset", required=True, help="paper (the appendix's schedule, for a GPU) or cpu (trains here).")
@click.option("--out", required=True, help="Directory for the checkpoint, weights, JSON and curves.")
@click.option("--episodes", type=int, help="Episodes instead of the preset's (the curriculum is scaled to them).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of the mazes, exploration and weights.")
@click.option(
    "--warm-start/--no-warm-start",
    default=None,
    help="Start from A* demonstrations (not the paper's method). Default: the preset's (cpu on, paper off).",
)
@click.option(
    "--device", type=click.Choice(["auto", "cpu", "cuda"]), default="auto", show_default=True, help="Torch device."
)
def command(
    algo: str, preset: str, out: str, episodes: int | None, seed: int, warm_start: bool | None, device: str
) -> None:
    """Train the IC-MAPF single-agent policy; rerun the same command to resume after an interruption."""
    if importlib.util.find_spec("torch") is None:
        raise HarnessError("harness train needs torch: install mapf-harness[learned]")
    from harness import limits
    from harness.limits import checked

    from . import training

    chosen = training.preset_named(preset)
    checked("--seed", limits.seed, seed)
    if episodes is not None:
        checked("--episodes", limits.count, episodes, MAX_EPISODES, "episodes")
    device = _device(device)
    command_line = shlex.join(["harness", *sys.argv[1:]]) if Path(sys.argv[0]).name == "harness" else ""
    with _TrainingProgress(Console(stderr=True)) as progress:
        done = training.train(
            training.Algorithm(algo),
            chosen,
            Path(out),
            episodes=episodes,
            seed=seed,
            warm_start=warm_start,
            device=device,
            command=command_line or _reconstructed(algo, preset, out, episodes, seed, warm_start),
            report=progress.report,
        )
    click.echo(f"Trained {algo} ({preset} preset): success rate {done.success_rate:.2f} over the last episodes")
    click.echo(f"  weights  {done.weights}")
    click.echo(f"  metadata {done.metadata}")
    click.echo(f"  curves   {done.figure or done.curves}")


def _device(choice: str) -> str:
    import torch

    if choice == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if choice == "cuda" and not torch.cuda.is_available():
        raise HarnessError("--device cuda: torch sees no CUDA device")
    return choice


def _reconstructed(algo: str, preset: str, out: str, episodes: int | None, seed: int, warm: bool | None) -> str:
    """The command line from the options (when not run as ``harness``, e.g. in tests)."""
    words = ["harness", "train", "--algo", algo, "--preset", preset, "--out", out, "--seed", str(seed)]
    if episodes is not None:
        words += ["--episodes", str(episodes)]
    if warm is not None:
        words.append("--warm-start" if warm else "--no-warm-start")
    return shlex.join(words)


class _TrainingProgress:
    """A rich progress bar on a terminal; a plain line per checkpoint elsewhere."""

    def __init__(self, console: Console) -> None:
        self.console = console
        self.bar: Progress | None = None
        self.task: Any = None
        if console.is_terminal:
            self.bar = Progress(
                TextColumn("episode"),
                MofNCompleteColumn(),
                BarColumn(),
                TextColumn("{task.fields[status]}"),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                console=console,
            )

    def __enter__(self) -> _TrainingProgress:
        if self.bar:
            self.bar.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.bar:
            self.bar.stop()

    def report(self, report: Any) -> None:
        status = (
            f"return {report.reward:7.2f}  success {report.success_rate:4.0%}  "
            f"{report.exploration_name} {report.exploration:.3f}"
        )
        if self.bar is None:
            if report.checkpointed:
                print(f"Episode {report.episode}/{report.episodes}: {status} (checkpoint)", file=sys.stderr, flush=True)
            return
        if self.task is None:
            self.task = self.bar.add_task("train", total=report.episodes, completed=report.episode - 1, status="")
        self.bar.update(self.task, completed=report.episode, status=status)
