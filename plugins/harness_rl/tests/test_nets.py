"""The paper's networks: parameter counts against the appendix's layer list
counted by hand, output and recurrent-state shapes on 11x11, 32x32 and 64x64
maps, Xavier initialisation, and the networks fed ``harness_rl.env``'s
observations."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from harness.model import GridMap  # noqa: E402
from harness_rl.env import observe  # noqa: E402
from harness_rl.nets import CPU, PAPER, NetworkSize, PPOActorCritic, ResNetDQN  # noqa: E402

# The appendix's interface: 6 input channels, 3 low-dimensional features, 5 actions.
CHANNELS, FEATURES, ACTIONS = 6, 3, 5


def conv3x3(inputs: int, outputs: int) -> int:
    return inputs * outputs * 9 + outputs  # weights and a bias per output channel


def batch_norm(channels: int) -> int:
    return 2 * channels  # weight and bias (running statistics are buffers, not parameters)


def linear(inputs: int, outputs: int) -> int:
    return inputs * outputs + outputs


def gru_cell(inputs: int, hidden: int) -> int:
    return 3 * hidden * inputs + 3 * hidden * hidden + 2 * 3 * hidden  # three gates, two bias vectors


def residual_block(channels: int) -> int:
    return 2 * (conv3x3(channels, channels) + batch_norm(channels))


def encoder_parameters(size: NetworkSize) -> int:
    stem = conv3x3(CHANNELS, size.stem) + batch_norm(size.stem) + 2 * residual_block(size.stem)
    fusion = linear(FEATURES, size.fusion) + conv3x3(size.stem + size.fusion, size.stem) + batch_norm(size.stem)
    stage1 = conv3x3(size.stem, size.stage1) + batch_norm(size.stage1) + 2 * residual_block(size.stage1)
    stage2 = conv3x3(size.stage1, size.stage2) + batch_norm(size.stage2) + 2 * residual_block(size.stage2)
    late = linear(FEATURES, size.hidden) + linear(size.stage2, size.hidden) + linear(2 * size.hidden, size.hidden)
    return stem + fusion + stage1 + stage2 + late


def parameters(net: torch.nn.Module) -> int:
    return sum(p.numel() for p in net.parameters())


def test_paper_size_is_the_appendix_widths() -> None:
    assert (PAPER.stem, PAPER.fusion, PAPER.stage1, PAPER.stage2, PAPER.hidden) == (32, 16, 64, 128, 256)
    assert all(getattr(CPU, name) < getattr(PAPER, name) for name in ("stem", "fusion", "stage1", "stage2", "hidden"))


@pytest.mark.parametrize("size", [PAPER, CPU], ids=["paper", "cpu"])
def test_dqn_parameter_count(size: NetworkSize) -> None:
    assert parameters(ResNetDQN(size)) == encoder_parameters(size) + linear(size.hidden, ACTIONS)


@pytest.mark.parametrize("size", [PAPER, CPU], ids=["paper", "cpu"])
def test_actor_critic_parameter_count(size: NetworkSize) -> None:
    heads = 2 * gru_cell(size.hidden, size.hidden) + linear(size.hidden, ACTIONS) + linear(size.hidden, 1)
    assert parameters(PPOActorCritic(size)) == encoder_parameters(size) + heads


def test_paper_totals() -> None:
    # The sums above for the paper's widths, worked out once: 1,050,752 in the encoder.
    assert encoder_parameters(PAPER) == 1_050_752
    assert parameters(ResNetDQN(PAPER)) == 1_050_752 + 1_285
    assert parameters(PPOActorCritic(PAPER)) == 1_050_752 + 2 * 394_752 + 1_285 + 257


def inputs(batch: int, height: int, width: int) -> tuple[torch.Tensor, torch.Tensor]:
    generator = torch.Generator().manual_seed(height * width)
    grid = torch.rand(batch, CHANNELS, height, width, generator=generator)
    return grid, torch.rand(batch, FEATURES, generator=generator)


@pytest.mark.parametrize("side", [11, 32, 64])
def test_shapes_on_any_map_size(side: int) -> None:
    grid, features = inputs(2, side, side)
    assert ResNetDQN(CPU)(grid, features).shape == (2, ACTIONS)
    net = PPOActorCritic(CPU)
    logits, value, state = net(grid, features)
    assert logits.shape == (2, ACTIONS)
    assert value.shape == (2,)
    assert state.actor.shape == state.critic.shape == (2, CPU.hidden)


def test_paper_network_on_a_non_square_map() -> None:
    grid, features = inputs(3, 20, 37)
    assert ResNetDQN(PAPER)(grid, features).shape == (3, ACTIONS)
    assert PPOActorCritic(PAPER)(grid, features).state.actor.shape == (3, PAPER.hidden)


def check_xavier_uniform(weight: torch.Tensor) -> None:
    receptive = math.prod(weight.shape[2:])
    bound = math.sqrt(6.0 / (weight.shape[1] * receptive + weight.shape[0] * receptive))
    assert weight.abs().max() <= bound
    # U(-a, a) has std a / sqrt(3); the sample std of n draws is within 5 standard errors (about 0.45 / sqrt(n)).
    assert abs(weight.std().item() / (bound / math.sqrt(3)) - 1) < 5 * 0.45 / math.sqrt(weight.numel())


@pytest.mark.parametrize("net_class", [ResNetDQN, PPOActorCritic])
def test_xavier_uniform_weights_and_zero_biases(net_class: type[torch.nn.Module]) -> None:
    torch.manual_seed(0)
    weights: list[torch.Tensor] = []
    for module in net_class(PAPER).modules():
        if isinstance(module, torch.nn.Conv2d | torch.nn.Linear):
            weights.append(module.weight)
            assert torch.count_nonzero(module.bias) == 0
        elif isinstance(module, torch.nn.GRUCell):
            weights += [module.weight_ih, module.weight_hh]
            assert torch.count_nonzero(module.bias_ih) == torch.count_nonzero(module.bias_hh) == 0
        elif isinstance(module, torch.nn.BatchNorm2d):
            assert torch.equal(module.weight, torch.ones_like(module.weight))
            assert torch.count_nonzero(module.bias) == 0
    for weight in weights:
        check_xavier_uniform(weight)
    convs, encoder_linears = 1 + 4 + 1 + 5 + 5, 4  # stem, its blocks, fusion, two stages; projection and late fusion
    heads = 1 if net_class is ResNetDQN else 2 + 2 * 2  # Q; or policy, value and two GRU cells' two matrices
    assert len(weights) == convs + encoder_linears + heads


def test_recurrent_state_carries_over() -> None:
    torch.manual_seed(1)
    net = PPOActorCritic(CPU).eval()
    grid, features = inputs(4, 11, 11)
    start = net.initial_state(4)
    assert start.actor.shape == start.critic.shape == (4, CPU.hidden)
    assert torch.count_nonzero(start.actor) == torch.count_nonzero(start.critic) == 0
    with torch.no_grad():
        first = net(grid, features)
        again = net(grid, features, start)
        second = net(grid, features, first.state)
    assert torch.equal(first.logits, again.logits)  # no state is the zero state
    assert not torch.allclose(first.state.actor, second.state.actor)
    assert not torch.allclose(first.logits, second.logits)  # the same observation, a different memory
    assert not torch.allclose(first.value, second.value)


def test_low_dimensional_features_reach_the_output() -> None:
    torch.manual_seed(2)
    net = ResNetDQN(CPU).eval()
    grid, features = inputs(1, 11, 11)
    with torch.no_grad():
        assert not torch.allclose(net(grid, features), net(grid, features + 1.0))


def test_networks_take_env_observations_batched() -> None:
    free = np.ones((9, 14), dtype=bool)
    free[4, 2:12] = False
    grid = GridMap("wall", free)
    observations = [observe(grid, (0, 0), (8, 13), [(1, 1)]), observe(grid, (8, 0), (0, 13))]
    batch = torch.from_numpy(np.stack([o.grid for o in observations]))
    features = torch.from_numpy(np.stack([o.features for o in observations]))
    net = ResNetDQN(CPU).eval()
    with torch.no_grad():
        together = net(batch, features)
        alone = net(batch[1:], features[1:])
    assert together.shape == (2, ACTIONS)
    assert torch.allclose(together[1:], alone, atol=1e-6)  # in eval mode a row does not depend on the others


def test_env_does_not_import_torch() -> None:
    code = "import sys, harness_rl.env; sys.exit('torch' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
