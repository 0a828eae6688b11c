"""Training the paper's single-agent planner (``harness train``): presets, the
episode loop shared by DDQN and PPO, resumable checkpoints, curves and the
shipped weights.

Presets (``PRESETS``):

- ``paper``: the appendix's schedule, for a GPU: the paper's widths, 30,000
  episodes, DDQN's batch of 128 from a 10^6 prioritised replay and PPO's
  settings as ``ppo.PPOSettings`` gives them.
- ``cpu``: what trains on a 2-core CPU: half the widths (``nets.CPU``), 2,500
  episodes, batches of 64 from a 30,000-transition replay, one DDQN update
  every 4 steps, epsilon decayed by 0.998 per episode (0.01 after about 2,300),
  and by default a warm start from A* demonstrations. Measured on the 2-core
  development machine: about 12 ms per step (acting, the environment and a
  quarter of an update), so even 2,500 episodes all at the 50-step limit take
  25 minutes; the first 300 episodes of a run averaged 33 steps (2.5 minutes
  with the 33-second warm start). The warm start is this harness's, NOT
  the paper's: before any episode, A* (``harness.search.astar``, replanned
  every step around the dynamic obstacles' current and next cells) solves
  mazes drawn from the same generator and curriculum as the training's, and
  the learner imitates it (DQfD's margin loss for DDQN, behaviour cloning for
  PPO). ``--no-warm-start`` trains from scratch like the paper.

The curriculum: PPO's is the appendix's linear ramp (``env.curriculum``);
DDQN's is the main text's stages (density 10 % with no dynamic obstacle,
10 % with one, 20 % with two, then 30 % with four), each over the same share
of the run as the paper's 500, 2,500, 3,000 and 24,000 of 30,000 episodes.

A run writes into its ``--out`` directory:

- ``checkpoint.pt`` every ``checkpoint_every`` episodes and at the end, written
  atomically (a temporary file, then a rename): the learner (networks,
  optimiser, DDQN's normaliser and counters, PPO's rollout not yet learnt
  from, and the replay where the preset keeps it), both random generators'
  states, the next episode, the curves and the seconds trained. Run the same
  command again after a kill and training goes on from it; where the preset
  keeps the replay (``cpu``), the result is the same as an uninterrupted run's.
  ``paper`` does not (10^6 transitions, about 1 GB per checkpoint): a resumed
  ``paper`` DDQN run refills its replay and is not bit-identical.
- ``policy.pt``, the final network as a plain state dict
  (``torch.load(..., weights_only=True)``), and ``policy.json`` beside it:
  algorithm, preset, widths, seed, episodes, warm start, the command line, the
  success rate over the last ``SUCCESS_WINDOW`` episodes, and DDQN's input
  normalisation (``load_trained`` reads both back).
- ``curves.csv`` (one row per episode) and ``curves.png``, the appendix's four
  panels with moving averages: episode reward, reward against total frames
  (steps), loss (the mean of the episode's updates) and episode length.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from harness.errors import HarnessError
from harness.rollout import DELTAS, Action
from harness.search import astar

from .ddqn import DDQN, DDQNSettings, ObservationNormaliser
from .env import MazeEnv, Observation, Outcome, Stage, curriculum, generate_maze
from .nets import CPU, PAPER, NetworkSize, PPOActorCritic, ResNetDQN
from .ppo import PPO, PPOSettings
from .replay import Step

CHECKPOINT, WEIGHTS, METADATA, CURVES_CSV, CURVES_FIGURE = (
    "checkpoint.pt",
    "policy.pt",
    "policy.json",
    "curves.csv",
    "curves.png",
)
#: Episodes the final success rate is over.
SUCCESS_WINDOW = 100
#: The main text's DDQN stages: (first episode of 30,000, density, dynamic obstacles).
DDQN_STAGES = ((0, 0.10, 0), (500, 0.10, 1), (3_000, 0.20, 2), (6_000, 0.30, 4))


class Algorithm(StrEnum):
    DDQN = "ddqn"
    PPO = "ppo"


@dataclass(frozen=True)
class Preset:
    """A training schedule: network widths, episodes, each algorithm's
    settings, checkpoint interval, and the warm start's size and default."""

    name: str
    size: NetworkSize
    episodes: int
    ddqn: DDQNSettings
    ppo: PPOSettings
    checkpoint_every: int
    keep_replay: bool
    warm_start: bool
    demonstrations: int
    warm_start_updates: int


PAPER_PRESET = Preset(
    name="paper",
    size=PAPER,
    episodes=30_000,
    ddqn=DDQNSettings(),
    ppo=PPOSettings(),
    checkpoint_every=500,
    keep_replay=False,
    warm_start=False,
    demonstrations=1_000,
    warm_start_updates=2_000,
)
CPU_PRESET = Preset(
    name="cpu",
    size=CPU,
    episodes=2_500,
    ddqn=DDQNSettings(batch_size=64, replay_capacity=30_000, learn_every=4, learning_starts=500, epsilon_decay=0.998),
    ppo=PPOSettings(gae_lambda=0.95, minibatch_size=128),
    checkpoint_every=100,
    keep_replay=True,
    warm_start=True,
    demonstrations=200,
    warm_start_updates=400,
)
PRESETS = {preset.name: preset for preset in (PAPER_PRESET, CPU_PRESET)}


def preset_named(name: str) -> Preset:
    if name not in PRESETS:
        raise HarnessError(f"--preset {name!r}: unknown preset (known: {', '.join(PRESETS)})")
    return PRESETS[name]


def ddqn_curriculum(episode: int, episodes: int) -> Stage:
    """The main text's DDQN stage of ``episode`` (0-based), its boundaries scaled from 30,000 to ``episodes``."""
    if episodes < 1 or not 0 <= episode < episodes:
        raise ValueError(f"episode {episode} is outside 0..{episodes - 1}")
    reached = [stage for stage in DDQN_STAGES if episode * 30_000 >= stage[0] * episodes][-1]
    return Stage(reached[1], reached[2])


SCHEDULES: dict[Algorithm, Callable[[int, int], Stage]] = {
    Algorithm.DDQN: ddqn_curriculum,
    Algorithm.PPO: curriculum,
}


class Learner(Protocol):
    """What the loop drives: ``ddqn.DDQN`` and ``ppo.PPO``."""

    @property
    def network(self) -> torch.nn.Module: ...

    def begin_episode(self, episode: int) -> None: ...
    def act(self, observation: Observation, mask: np.ndarray, rng: np.random.Generator) -> int: ...
    def record(self, step: Step, rng: np.random.Generator) -> float | None: ...
    def end_episode(self, final: bool, rng: np.random.Generator) -> list[float]: ...
    def exploration(self) -> tuple[str, float]: ...
    def warm_start(
        self, demonstrations: Sequence[Sequence[Step]], updates: int, rng: np.random.Generator
    ) -> list[float]: ...
    def checkpoint(self, with_replay: bool) -> dict[str, Any]: ...
    def restore(self, state: dict[str, Any]) -> None: ...
    def shipped(self) -> dict[str, Any]: ...


def make_learner(algo: Algorithm, preset: Preset, episodes: int, device: torch.device) -> Learner:
    if algo == Algorithm.DDQN:
        return DDQN(preset.size, preset.ddqn, episodes, device)
    return PPO(preset.size, preset.ppo, episodes, device)


# Episodes ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class EpisodeResult:
    reward: float
    length: int
    success: bool
    loss: float  # the mean of the episode's updates, NaN without any


def run_episode(learner: Learner, env: MazeEnv, rng: np.random.Generator, final: bool) -> EpisodeResult:
    """One episode of ``learner`` (told ``begin_episode`` already) in ``env``, learning as it goes."""
    observation, mask = env.observation(), env.valid_actions()
    reward, losses = 0.0, []
    while env.outcome == Outcome.RUNNING:
        action = learner.act(observation, mask, rng)
        moved = env.step(action)
        next_mask = env.valid_actions()
        loss = learner.record(
            Step(observation, mask, action, moved.reward, moved.observation, next_mask, moved.done), rng
        )
        if loss is not None:
            losses.append(loss)
        reward += moved.reward
        observation, mask = moved.observation, next_mask
    losses += learner.end_episode(final, rng)
    return EpisodeResult(reward, env.t, env.outcome == Outcome.GOAL, float(np.mean(losses)) if losses else math.nan)


ACTION_OF_DELTA = {(int(row), int(col)): Action(index) for index, (row, col) in enumerate(DELTAS)}


def expert_action(env: MazeEnv) -> int:
    """A*'s next move: a shortest path around the dynamic obstacles' current and
    next cells, else the static one; WAIT when its first move is not valid."""
    maze, agent = env.maze, env.agent
    blocked = (set(env.dynamic()) | set(maze.dynamic_at(env.t + 1))) - {agent}
    path = astar(maze.grid, agent, maze.goal, blocked) or astar(maze.grid, agent, maze.goal)
    if path is None or len(path) < 2:
        return int(Action.STAY)
    action = int(ACTION_OF_DELTA[(path[1][0] - agent[0], path[1][1] - agent[1])])
    return action if env.valid_actions()[action] else int(Action.STAY)


def demonstrations(
    count: int, episodes: int, schedule: Callable[[int, int], Stage], rng: np.random.Generator
) -> list[list[Step]]:
    """``count`` A* episodes on mazes spread evenly over the curriculum of ``episodes``."""
    played = []
    for index in range(count):
        env = MazeEnv(generate_maze(rng, schedule(index * episodes // count, episodes)))
        steps = []
        while env.outcome == Outcome.RUNNING:
            observation, mask = env.observation(), env.valid_actions()
            action = expert_action(env)
            moved = env.step(action)
            steps.append(
                Step(observation, mask, action, moved.reward, moved.observation, env.valid_actions(), moved.done)
            )
        played.append(steps)
    return played


# Curves --------------------------------------------------------------------------------------------------


@dataclass
class Curves:
    """One entry per episode: reward, length, success, mean loss, exploration (epsilon or entropy coefficient)."""

    reward: list[float] = field(default_factory=list)
    length: list[int] = field(default_factory=list)
    success: list[bool] = field(default_factory=list)
    loss: list[float] = field(default_factory=list)
    exploration: list[float] = field(default_factory=list)

    def add(self, result: EpisodeResult, exploration: float) -> None:
        self.reward.append(result.reward)
        self.length.append(result.length)
        self.success.append(result.success)
        self.loss.append(result.loss)
        self.exploration.append(exploration)

    def success_rate(self, window: int = SUCCESS_WINDOW) -> float:
        recent = self.success[-window:]
        return sum(recent) / len(recent) if recent else 0.0

    def frames(self) -> np.ndarray:
        """Total environment steps at the end of each episode."""
        return np.cumsum(self.length)


@dataclass(frozen=True)
class Report:
    """What the progress display shows after an episode."""

    episode: int  # 1-based: episodes done
    episodes: int
    reward: float  # the moving average
    success_rate: float
    exploration_name: str
    exploration: float
    checkpointed: bool


def moving_average(values: Sequence[float], window: int) -> np.ndarray:
    """The mean of each value and the ``window - 1`` before it (fewer at the start), NaNs skipped."""
    array = np.asarray(values, dtype=np.float64)
    out = np.full(len(array), math.nan)
    for index in range(len(array)):
        chunk = array[max(0, index - window + 1) : index + 1]
        chunk = chunk[~np.isnan(chunk)]
        if chunk.size:
            out[index] = chunk.mean()
    return out


def write_curves_csv(curves: Curves, path: Path) -> None:
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["episode", "reward", "length", "success", "loss", "exploration", "frames"])
        rows = zip(curves.reward, curves.length, curves.success, curves.loss, curves.exploration, curves.frames())
        for episode, (reward, length, success, loss, exploration, frames) in enumerate(rows, 1):
            writer.writerow([episode, reward, length, int(success), loss, exploration, frames])


def draw_curves(curves: Curves, path: Path, title: str) -> bool:
    """The appendix's four panels into ``path``; False when matplotlib is not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    episodes = np.arange(1, len(curves.reward) + 1)
    window = max(1, min(100, len(episodes) // 10))
    panels: tuple[tuple[str, Any, Sequence[float], str, str], ...] = (
        ("Episode reward", episodes, curves.reward, "tab:red", "episode"),
        ("Reward per total frames", curves.frames(), curves.reward, "tab:purple", "total frames"),
        ("Loss", episodes, curves.loss, "tab:blue", "episode"),
        ("Episode length", episodes, curves.length, "tab:orange", "episode"),
    )
    figure, axes = plt.subplots(1, 4, figsize=(18, 3.6))
    for axis, (name, x, values, colour, xlabel) in zip(axes, panels):
        axis.plot(x, values, color=colour, alpha=0.25, linewidth=0.8)
        axis.plot(x, moving_average(values, window), color=colour, linewidth=1.8, label=f"moving average ({window})")
        axis.set_title(name)
        axis.set_xlabel(xlabel)
        axis.legend(loc="best", fontsize=8)
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return True


# Checkpoints ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Run:
    """What identifies a training run: a checkpoint resumes only the same run."""

    algo: Algorithm
    preset: str
    episodes: int
    seed: int
    warm_start: bool

    def options(self) -> str:
        warm = "--warm-start" if self.warm_start else "--no-warm-start"
        return f"--algo {self.algo} --preset {self.preset} --episodes {self.episodes} --seed {self.seed} {warm}"


def save_atomically(payload: dict[str, Any], path: Path) -> None:
    """``torch.save`` to a temporary file beside ``path``, synced, then renamed over it."""
    partial = path.with_name(path.name + ".tmp")
    with open(partial, "wb") as handle:
        torch.save(payload, handle)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(partial, path)


def load_checkpoint(path: Path, run: Run) -> dict[str, Any] | None:
    """The checkpoint at ``path`` if there is one; one of another run is the user's mistake."""
    if not path.is_file():
        return None
    try:
        checkpoint: dict[str, Any] = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as error:
        raise HarnessError(f"{path}: not a readable training checkpoint ({type(error).__name__})") from None
    stored = Run(
        Algorithm(checkpoint["algo"]),
        checkpoint["preset"],
        checkpoint["episodes"],
        checkpoint["seed"],
        checkpoint["warm_start"],
    )
    if stored != run:
        raise HarnessError(
            f"{path} is from a run with {stored.options()}; give those options to resume it, or another --out"
        )
    return checkpoint


def prepare_out(out: Path) -> Path:
    """``out`` as a directory, made if missing; one line if it cannot be."""
    if out.exists() and not out.is_dir():
        raise HarnessError(f"--out {out}: exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise HarnessError(f"--out {out}: cannot create the directory ({error.strerror})") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise HarnessError(f"--out {out}: the directory is not writable")
    return out


# The loop ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Outcomes:
    """Where a finished ``train`` wrote, and its final success rate."""

    weights: Path
    metadata: Path
    curves: Path
    figure: Path | None
    success_rate: float
    resumed_from: int


def train(
    algo: Algorithm,
    preset: Preset,
    out: Path,
    *,
    episodes: int | None = None,
    seed: int = 0,
    warm_start: bool | None = None,
    device: str = "cpu",
    command: str = "",
    report: Callable[[Report], None] = lambda report: None,
    before_episode: Callable[[int], None] = lambda episode: None,
) -> Outcomes:
    """Train ``algo`` on ``preset`` into ``out``, resuming its checkpoint there if any (see the module docstring).

    ``before_episode`` is called with each episode's 0-based index before it is played (an interruption
    raised there leaves the last checkpoint as it was)."""
    total = preset.episodes if episodes is None else episodes
    if total < 1:
        raise HarnessError(f"--episodes {total}: must be at least 1")
    run = Run(algo, preset.name, total, seed, preset.warm_start if warm_start is None else warm_start)
    out = prepare_out(out)
    checkpoint = load_checkpoint(out / CHECKPOINT, run)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    learner = make_learner(algo, preset, total, torch.device(device))
    curves, start, trained_s = Curves(), 0, 0.0
    if checkpoint is not None:
        learner.restore(checkpoint["learner"])
        rng.bit_generator.state = json.loads(checkpoint["numpy_rng"])
        torch.set_rng_state(checkpoint["torch_rng"])
        curves = Curves(**checkpoint["curves"])
        start, trained_s = int(checkpoint["next_episode"]), float(checkpoint["trained_s"])
    elif run.warm_start:
        played = demonstrations(preset.demonstrations, total, SCHEDULES[algo], rng)
        learner.warm_start(played, preset.warm_start_updates, rng)
    began = time.perf_counter()
    schedule = SCHEDULES[algo]
    for episode in range(start, total):
        before_episode(episode)
        learner.begin_episode(episode)
        exploration_name, exploration = learner.exploration()
        env = MazeEnv(generate_maze(rng, schedule(episode, total)))
        curves.add(run_episode(learner, env, rng, final=episode == total - 1), exploration)
        done = episode + 1
        due = done % preset.checkpoint_every == 0 or done == total
        if due:
            elapsed = trained_s + time.perf_counter() - began
            _save(out / CHECKPOINT, run, learner, preset, rng, curves, done, elapsed)
        recent = curves.reward[-SUCCESS_WINDOW:]
        report(Report(done, total, float(np.mean(recent)), curves.success_rate(), exploration_name, exploration, due))
    if start < total:
        trained_s += time.perf_counter() - began
    return _ship(out, run, learner, preset, curves, command, trained_s, start)


def _save(
    path: Path,
    run: Run,
    learner: Learner,
    preset: Preset,
    rng: np.random.Generator,
    curves: Curves,
    done: int,
    trained_s: float,
) -> None:
    save_atomically(
        {
            **{key: (str(value) if key == "algo" else value) for key, value in asdict(run).items()},
            "learner": learner.checkpoint(preset.keep_replay),
            "numpy_rng": json.dumps(rng.bit_generator.state),
            "torch_rng": torch.get_rng_state(),
            "curves": asdict(curves),
            "next_episode": done,
            "trained_s": trained_s,
        },
        path,
    )


def _ship(
    out: Path, run: Run, learner: Learner, preset: Preset, curves: Curves, command: str, trained_s: float, start: int
) -> Outcomes:
    """The final weights, their JSON, and the curves."""
    weights = out / WEIGHTS
    save_atomically(learner.network.state_dict(), weights)
    metadata = {
        "algo": str(run.algo),
        "preset": run.preset,
        "size": asdict(preset.size),
        "seed": run.seed,
        "episodes": run.episodes,
        "warm_start": run.warm_start,
        "command": command,
        "final_success_rate": curves.success_rate(),
        "success_window": min(SUCCESS_WINDOW, len(curves.success)),
        "training_seconds": round(trained_s, 1),
        "torch": torch.__version__,
        **learner.shipped(),
    }
    (out / METADATA).write_text(json.dumps(metadata, indent=2) + "\n")
    write_curves_csv(curves, out / CURVES_CSV)
    title = f"{run.algo.upper()} ({run.preset} preset, seed {run.seed}, {run.episodes} episodes)"
    drawn = draw_curves(curves, out / CURVES_FIGURE, title)
    return Outcomes(
        weights, out / METADATA, out / CURVES_CSV, out / CURVES_FIGURE if drawn else None, curves.success_rate(), start
    )


# Loading what a run shipped ------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrainedPolicy:
    """A shipped network in ``eval()`` mode with its metadata and the input normalisation it was trained with."""

    algo: Algorithm
    network: ResNetDQN | PPOActorCritic
    metadata: dict[str, Any]
    normaliser: ObservationNormaliser | None

    def inputs(self, grid: torch.Tensor, features: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """A batch of raw observations as the network expects them."""
        return (grid, features) if self.normaliser is None else self.normaliser.apply(grid, features)


def load_trained(weights: Path, device: str = "cpu") -> TrainedPolicy:
    """``policy.pt`` and the ``policy.json`` beside it, loaded strictly with ``weights_only=True``."""
    metadata = json.loads(weights.with_suffix(".json").read_text())
    algo = Algorithm(metadata["algo"])
    size = NetworkSize(**metadata["size"])
    network: ResNetDQN | PPOActorCritic = ResNetDQN(size) if algo == Algorithm.DDQN else PPOActorCritic(size)
    network.load_state_dict(torch.load(weights, weights_only=True, map_location=device))
    normaliser = None
    if "normalisation" in metadata:
        normaliser = ObservationNormaliser()
        normaliser.mean = np.array(metadata["normalisation"]["mean"])
        std = np.array(metadata["normalisation"]["std"])
        normaliser.count, normaliser.m2 = 1.0, std**2
    return TrainedPolicy(algo, network.to(device).eval(), metadata, normaliser)
