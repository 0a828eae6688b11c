"""Training: the Double DQN target on hand-made Q tensors (the online argmax
over valid actions only), epsilon-greedy and PPO sampling never choosing an
invalid action, GAE against a hand computation, the validity loss against
its formula, the schedules' endpoints, a short ``cpu`` training whose loss
falls, a shipped policy reloading to the trained network's outputs, a run
interrupted and resumed ending with the uninterrupted run's weights, A*'s
demonstrations reaching their goals, and ``harness train``'s one-line errors."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import click
import numpy as np
import pytest
from click.testing import CliRunner

torch = pytest.importorskip("torch")

import harness_rl  # noqa: E402
from harness.cli import HarnessGroup  # noqa: E402
from harness.model import GridMap  # noqa: E402
from harness.testing.fixtures import user_error  # noqa: E402
from harness_rl import cli as train_cli  # noqa: E402
from harness_rl.ddqn import double_dqn_targets, epsilon_greedy, masked_argmax  # noqa: E402
from harness_rl.env import Maze, MazeEnv, Outcome, generate_maze, observe  # noqa: E402
from harness_rl.nets import ResNetDQN  # noqa: E402
from harness_rl.ppo import PPO, PPOSettings, gae, masked_log_probs, validity_loss  # noqa: E402
from harness_rl.training import (  # noqa: E402
    CPU_PRESET,
    Algorithm,
    ddqn_curriculum,
    demonstrations,
    expert_action,
    load_trained,
    train,
)

#: The cpu preset made quick: small batches, learning from the 32nd step, a checkpoint every 2 episodes.
QUICK = replace(
    CPU_PRESET,
    checkpoint_every=2,
    ddqn=replace(CPU_PRESET.ddqn, batch_size=16, learning_starts=32, learn_every=1),
    ppo=replace(CPU_PRESET.ppo, episodes_per_update=2, minibatch_size=32, epochs=2),
)


class Interrupted(Exception):
    pass


# Double DQN -------------------------------------------------------------------------------------------------


def test_the_target_takes_the_online_argmax_over_valid_actions_only() -> None:
    online_next = torch.tensor([[5.0, 1.0, 9.0, 2.0, 0.0], [0.0, 3.0, 1.0, 7.0, 2.0]])
    target_next = torch.tensor([[10.0, 20.0, 30.0, 40.0, 50.0], [1.0, 2.0, 3.0, 4.0, 5.0]])
    next_mask = torch.tensor([[True, True, False, True, False], [True, True, True, False, True]])
    rewards = torch.tensor([1.0, -0.5])
    dones = torch.tensor([False, False])
    targets = double_dqn_targets(online_next, target_next, next_mask, rewards, dones, gamma=0.9)
    # Row 0: the online net's best valid action is 0 (5; its 9 is invalid), valued 10 by the target net.
    # Row 1: its best valid action is 1 (3; its 7 is invalid), valued 2 by the target net.
    assert targets.tolist() == pytest.approx([1.0 + 0.9 * 10.0, -0.5 + 0.9 * 2.0])
    ended = double_dqn_targets(online_next, target_next, next_mask, rewards, torch.tensor([True, False]), 0.9)
    assert ended[0].item() == pytest.approx(1.0)  # the last step of an episode: its reward alone


def test_epsilon_greedy_chooses_only_valid_actions() -> None:
    q = np.array([9.0, 1.0, 5.0, 2.0, 0.0])
    mask = np.array([False, True, True, False, True])
    rng = np.random.default_rng(0)
    assert epsilon_greedy(q, mask, 0.0, rng) == 2  # the best valid one, not the invalid 9
    counts = np.bincount([epsilon_greedy(q, mask, 1.0, rng) for _ in range(3_000)], minlength=5)
    assert counts[0] == counts[3] == 0
    assert all(900 < counts[action] < 1_100 for action in (1, 2, 4))  # uniform over the three valid ones
    assert masked_argmax(torch.tensor([[9.0, 1.0, 5.0, 2.0, 0.0]]), torch.from_numpy(mask[None])).item() == 2


# PPO --------------------------------------------------------------------------------------------------------


def test_gae_matches_a_hand_computation() -> None:
    rewards = np.array([1.0, 0.0, 2.0, 4.0])
    values = np.array([0.5, 0.4, 0.3, 1.0])
    dones = np.array([False, False, True, False])  # an episode ends at step 2; step 3 starts another
    advantages, returns = gae(rewards, values, dones, next_value=2.0, gamma=0.9, lam=0.8)
    a3 = 4.0 + 0.9 * 2.0 - 1.0  # bootstrapped from next_value
    a2 = 2.0 - 0.3  # terminal: nothing after it
    a1 = (0.0 + 0.9 * 0.3 - 0.4) + 0.9 * 0.8 * a2
    a0 = (1.0 + 0.9 * 0.4 - 0.5) + 0.9 * 0.8 * a1
    assert advantages.tolist() == pytest.approx([a0, a1, a2, a3])
    assert returns.tolist() == pytest.approx([a0 + 0.5, a1 + 0.4, a2 + 0.3, a3 + 1.0])


def test_gae_with_lambda_one_is_the_papers_return_minus_value() -> None:
    rewards, values = np.array([-0.02, -0.12, 20.0]), np.array([1.0, 2.0, 3.0])
    advantages, _ = gae(rewards, values, np.array([False, False, True]), 0.0, gamma=0.95, lam=1.0)
    discounted = [rewards[t:] @ 0.95 ** np.arange(3 - t) for t in range(3)]
    assert advantages.tolist() == pytest.approx([discounted[t] - values[t] for t in range(3)])


def test_the_validity_loss_is_the_appendixs_binary_cross_entropy() -> None:
    logits = torch.tensor([[2.0, -1.0, 0.0, 3.0, -2.0]])
    mask = torch.tensor([[True, False, True, True, False]])
    sigma = 1 / (1 + np.exp(-logits.numpy()[0]))
    m = mask.numpy()[0]
    expected = -(m * np.log(sigma) + (1 - m) * np.log(1 - sigma)).sum()
    assert validity_loss(logits, mask).item() == pytest.approx(expected, rel=1e-5)


def test_ppo_samples_only_valid_actions_and_anneals_the_entropy_coefficient() -> None:
    torch.manual_seed(0)
    learner = PPO(CPU_PRESET.size, PPOSettings(), episodes=30_000, device=torch.device("cpu"))
    grid = GridMap("corridor", np.array([[True, True, True], [False, True, False]]))
    observation = observe(grid, (0, 0), (0, 2))
    mask = np.array([True, False, False, False, True])  # WAIT and RIGHT only
    rng = np.random.default_rng(1)
    learner.begin_episode(0)
    assert {learner.act(observation, mask, rng) for _ in range(200)} <= {0, 4}
    probabilities = masked_log_probs(torch.randn(1, 5), torch.from_numpy(mask[None])).exp()[0]
    assert probabilities[1:4].sum().item() == 0.0 and probabilities.sum().item() == pytest.approx(1.0)
    coefficients = []
    for episode in (0, 2_500, 5_000, 20_000):
        learner.begin_episode(episode)
        coefficients.append(learner.entropy_coef())
    assert coefficients == pytest.approx([0.05, 0.03, 0.01, 0.01])  # 0.05 -> 0.01 over the first 5,000


# Schedules and demonstrations -------------------------------------------------------------------------------


def test_the_ddqn_curriculum_is_the_main_texts_stages() -> None:
    def stage(episode: int, episodes: int = 30_000) -> tuple[float, int]:
        reached = ddqn_curriculum(episode, episodes)
        return reached.density, reached.dynamic

    assert [stage(e) for e in (0, 499, 500, 2_999, 3_000, 5_999, 6_000, 29_999)] == [
        (0.10, 0), (0.10, 0), (0.10, 1), (0.10, 1), (0.20, 2), (0.20, 2), (0.30, 4), (0.30, 4),
    ]  # fmt: skip
    assert stage(49, 3_000) == (0.10, 0) and stage(50, 3_000) == (0.10, 1)  # scaled to 3,000 episodes


def test_a_star_demonstrations_reach_goals_without_static_collisions() -> None:
    rng = np.random.default_rng(4)
    played = demonstrations(6, 6, ddqn_curriculum, rng)
    for episode in played:
        assert all(step.mask[step.action] for step in episode)  # only valid moves
    # Without dynamic obstacles A* is optimal: the episode is as long as the shortest path.
    env = MazeEnv(generate_maze(np.random.default_rng(2), ddqn_curriculum(0, 10)))
    steps = 0
    while env.outcome == Outcome.RUNNING:
        env.step(expert_action(env))
        steps += 1
    assert env.outcome == Outcome.GOAL
    grid = env.maze.grid
    assert steps == _bfs_length(grid, env.maze)


def _bfs_length(grid: GridMap, maze: Maze) -> int:
    frontier, seen, depth = [maze.start], {maze.start}, 0
    while maze.goal not in frontier:
        depth += 1
        frontier = [
            (r + dr, c + dc)
            for r, c in frontier
            for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))
            if grid.is_free((r + dr, c + dc)) and (r + dr, c + dc) not in seen and not seen.add((r + dr, c + dc))
        ]
    return depth


# Training runs ----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Six DDQN episodes of the quick cpu preset, seed 0, no warm start."""
    out = tmp_path_factory.mktemp("ddqn")
    train(Algorithm.DDQN, QUICK, out, episodes=6, seed=0, warm_start=False, command="test")
    return out


def losses(out: Path) -> list[float]:
    with open(out / "curves.csv") as handle:
        return [float(row["loss"]) for row in csv.DictReader(handle)]


def test_the_loss_falls_over_a_short_cpu_training(trained: Path) -> None:
    per_episode = [loss for loss in losses(trained) if not math.isnan(loss)]
    assert len(per_episode) >= 5
    first, last = np.mean(per_episode[:2]), np.mean(per_episode[-2:])
    assert last < 0.5 * first, per_episode


def test_the_shipped_policy_reloads_to_the_trained_networks_outputs(trained: Path) -> None:
    metadata = json.loads((trained / "policy.json").read_text())
    assert metadata["algo"] == "ddqn" and metadata["preset"] == "cpu" and metadata["seed"] == 0
    assert metadata["episodes"] == 6 and metadata["command"] == "test" and metadata["size"]["stem"] == 16
    assert 0.0 <= metadata["final_success_rate"] <= 1.0 and len(metadata["normalisation"]["mean"]) == 9
    assert (trained / "curves.png").stat().st_size > 10_000
    policy = load_trained(trained / "policy.pt")
    # The last checkpoint holds the trained network too: rebuilt by hand, it gives the same Q-values.
    checkpoint = torch.load(trained / "checkpoint.pt", weights_only=True)
    by_hand = ResNetDQN(CPU_PRESET.size)
    by_hand.load_state_dict(checkpoint["learner"]["network"])
    by_hand.eval()
    env = MazeEnv(generate_maze(np.random.default_rng(9), ddqn_curriculum(5_999, 30_000)))
    observation = env.observation()
    grid, features = torch.from_numpy(observation.grid[None]), torch.from_numpy(observation.features[None])
    with torch.no_grad():
        shipped = policy.network(*policy.inputs(grid, features))
        rebuilt = by_hand(*policy.inputs(grid, features))
        fresh = ResNetDQN(CPU_PRESET.size).eval()(*policy.inputs(grid, features))
    assert torch.equal(shipped, rebuilt)
    assert not torch.allclose(shipped, fresh)  # a network that was not trained answers otherwise


@pytest.mark.parametrize("algo", [Algorithm.DDQN, Algorithm.PPO])
def test_a_resumed_run_ends_with_the_uninterrupted_runs_weights(algo: Algorithm, tmp_path: Path) -> None:
    def interrupt(episode: int) -> None:
        if episode == 3:  # after the checkpoint of episodes 0-1 and with episode 2 played but not saved
            raise Interrupted

    whole, broken = tmp_path / "whole", tmp_path / "broken"
    train(algo, QUICK, whole, episodes=5, seed=3, warm_start=False)
    with pytest.raises(Interrupted):
        train(algo, QUICK, broken, episodes=5, seed=3, warm_start=False, before_episode=interrupt)
    assert torch.load(broken / "checkpoint.pt", weights_only=True)["next_episode"] == 2
    resumed = train(algo, QUICK, broken, episodes=5, seed=3, warm_start=False)
    assert resumed.resumed_from == 2
    expected = torch.load(whole / "policy.pt", weights_only=True)
    got = torch.load(broken / "policy.pt", weights_only=True)
    assert expected.keys() == got.keys()
    assert all(torch.equal(expected[name], got[name]) for name in expected)
    assert (whole / "curves.csv").read_text() == (broken / "curves.csv").read_text()


def test_a_warm_started_run_ships_and_says_so(tmp_path: Path) -> None:
    preset = replace(QUICK, demonstrations=4, warm_start_updates=3)
    done = train(Algorithm.PPO, preset, tmp_path, episodes=2, seed=1, warm_start=True)
    metadata = json.loads(done.metadata.read_text())
    assert metadata["warm_start"] is True and metadata["algo"] == "ppo" and "normalisation" not in metadata
    assert load_trained(done.weights).algo == Algorithm.PPO


# The command line -------------------------------------------------------------------------------------------


def run_train(*args: str) -> Any:
    """``harness train ARGS`` through the harness's group and error handling, the command added by the
    plugin's own ``register_commands`` hook."""
    group = HarnessGroup()
    harness_rl.register_commands(group)
    return CliRunner().invoke(group, ["train", *args], catch_exceptions=False)


def test_train_registers_through_the_hook() -> None:
    group = click.Group()
    harness_rl.register_commands(group)
    assert group.commands["train"] is train_cli.command


def test_train_writes_the_policy_and_its_json(tmp_path: Path) -> None:
    out = tmp_path / "run"
    result = run_train("--algo", "ddqn", "--preset", "cpu", "--out", str(out), "--episodes", "2", "--no-warm-start")
    assert result.exit_code == 0, result.output
    assert f"weights  {out / 'policy.pt'}" in result.stdout
    metadata = json.loads((out / "policy.json").read_text())
    assert metadata["command"] == (
        f"harness train --algo ddqn --preset cpu --out {out} --seed 0 --episodes 2 --no-warm-start"
    )
    assert "Episode 2/2:" in result.stderr  # the plain progress line of the final checkpoint
    again = run_train("--algo", "ddqn", "--preset", "cpu", "--out", str(out), "--episodes", "2", "--no-warm-start")
    assert again.exit_code == 0 and "Episode" not in again.stderr  # nothing left to train: it ships again


def test_an_unknown_preset_is_one_line(tmp_path: Path) -> None:
    result = run_train("--algo", "ddqn", "--preset", "gpu", "--out", str(tmp_path))
    user_error(result, "--preset 'gpu': unknown preset (known: paper, cpu)")


def test_an_out_path_that_is_a_file_is_one_line(tmp_path: Path) -> None:
    target = tmp_path / "taken"
    target.write_text("not a directory")
    result = run_train("--algo", "ppo", "--preset", "cpu", "--out", str(target))
    user_error(result, f"--out {target}: exists and is not a directory")
    assert target.read_text() == "not a directory"


def test_an_out_path_under_a_file_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("")
    result = run_train("--algo", "ppo", "--preset", "cpu", "--out", str(tmp_path / "file" / "run"))
    user_error(result, f"--out {tmp_path / 'file' / 'run'}: cannot create the directory", prefix=True)


def test_bad_episodes_and_seed_are_one_line(tmp_path: Path) -> None:
    user_error(
        run_train("--algo", "ddqn", "--preset", "cpu", "--out", str(tmp_path), "--episodes", "0"),
        "--episodes: must be an integer number of episodes from 1 to 300000, got 0",
    )
    user_error(
        run_train("--algo", "ddqn", "--preset", "cpu", "--out", str(tmp_path), "--seed", "-1"),
        "--seed: must be an integer from 0 to",
        prefix=True,
    )


def test_a_checkpoint_of_another_run_is_one_line_and_kept(tmp_path: Path) -> None:
    first = run_train("--algo", "ddqn", "--preset", "cpu", "--out", str(tmp_path), "--episodes", "1", "--no-warm-start")
    assert first.exit_code == 0, first.output
    before = (tmp_path / "checkpoint.pt").read_bytes()
    result = run_train("--algo", "ddqn", "--preset", "cpu", "--out", str(tmp_path), "--episodes", "1", "--seed", "4")
    user_error(
        result,
        f"{tmp_path / 'checkpoint.pt'} is from a run with --algo ddqn --preset cpu --episodes 1 --seed 0 "
        "--no-warm-start; give those options to resume it, or another --out",
    )
    assert (tmp_path / "checkpoint.pt").read_bytes() == before


def test_torch_missing_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = train_cli.importlib.util.find_spec
    monkeypatch.setattr(train_cli.importlib.util, "find_spec", lambda name: None if name == "torch" else real(name))
    result = run_train("--algo", "ddqn", "--preset", "cpu", "--out", str(tmp_path / "run"))
    user_error(result, "harness train needs torch: install mapf-harness[learned]")
    assert not (tmp_path / "run").exists()


def test_harness_train_is_on_the_harness_command_line(tmp_path: Path) -> None:
    from harness.testing.fixtures import harness

    user_error(harness("train", "--algo", "ppo", "--preset", "gpu", "--out", str(tmp_path)),
               "--preset 'gpu': unknown preset (known: paper, cpu)")  # fmt: skip
