"""SCRIMP: the network's state dict against the published key list, its forward
shapes, the broadcast's N(N-1) receptions per step, the central tie-breaking
and what it reads, determinism, and refusing a missing or misfit checkpoint.
The real weights are not available here: every test builds its own seeded
checkpoint with the published keys and shapes."""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from harness.errors import HarnessError  # noqa: E402
from harness.interfaces import RolloutState, SolveContext  # noqa: E402
from harness.ledger import InformationLedger  # noqa: E402
from harness.rollout import Action, rollout  # noqa: E402
from harness.testing import grid, instance  # noqa: E402
from harness.validate import ViolationKind, validate  # noqa: E402
from harness_learned.nets.scrimp import ScrimpNet, initial_state  # noqa: E402
from harness_learned.scrimp import Scrimp, ScrimpSolver, break_ties, contested  # noqa: E402

#: The published checkpoint's tensors (``learned-baselines-state-dicts.txt``, scrimp), in its order.
_GATE = [("bg", (512,))] + [(f"{m}.{p}", (512, 512) if p == "weight" else (512,))
                            for m in ("Wr", "Ur", "Wz", "Uz", "Wg", "Ug") for p in ("weight", "bias")]  # fmt: skip
_LAYER = "communication_layer.encoder.layer_stack.0."
PUBLISHED = [
    ("conv1.weight", (128, 8, 2, 2)), ("conv1.bias", (128,)),
    ("conv1a.weight", (128, 128, 2, 2)), ("conv1a.bias", (128,)),
    ("conv1b.weight", (128, 128, 2, 2)), ("conv1b.bias", (128,)),
    ("conv2.weight", (256, 128, 2, 2)), ("conv2.bias", (256,)),
    ("conv2a.weight", (256, 256, 2, 2)), ("conv2a.bias", (256,)),
    ("conv2b.weight", (256, 256, 2, 2)), ("conv2b.bias", (256,)),
    ("conv3.weight", (500, 256, 3, 3)), ("conv3.bias", (500,)),
    ("fully_connected_1.weight", (12, 7)), ("fully_connected_1.bias", (12,)),
    ("fully_connected_2.weight", (512, 512)), ("fully_connected_2.bias", (512,)),
    ("fully_connected_3.weight", (512, 512)), ("fully_connected_3.bias", (512,)),
    ("lstm_memory.weight_ih", (1024, 512)), ("lstm_memory.weight_hh", (1024, 256)),
    ("lstm_memory.bias_ih", (1024,)), ("lstm_memory.bias_hh", (1024,)),
    ("fully_connected_4.weight", (512, 1280)), ("fully_connected_4.bias", (512,)),
    ("policy_layer.weight", (5, 512)), ("policy_layer.bias", (5,)),
    ("value_layer_in.weight", (1, 512)), ("value_layer_in.bias", (1,)),
    ("value_layer_ex.weight", (1, 512)), ("value_layer_ex.bias", (1,)),
    ("blocking_layer.weight", (1, 512)), ("blocking_layer.bias", (1,)),
    ("message_layer.weight", (512, 512)), ("message_layer.bias", (512,)),
    *[(f"{_LAYER}gate1.{name}", shape) for name, shape in _GATE],
    *[(f"{_LAYER}gate2.{name}", shape) for name, shape in _GATE],
    (f"{_LAYER}slf_attn.w_qs.weight", (256, 512)), (f"{_LAYER}slf_attn.w_ks.weight", (256, 512)),
    (f"{_LAYER}slf_attn.w_vs.weight", (256, 512)), (f"{_LAYER}slf_attn.fc.weight", (512, 256)),
    (f"{_LAYER}pos_ffn.w_1.weight", (1024, 512)), (f"{_LAYER}pos_ffn.w_1.bias", (1024,)),
    (f"{_LAYER}pos_ffn.w_2.weight", (512, 1024)), (f"{_LAYER}pos_ffn.w_2.bias", (512,)),
    (f"{_LAYER}norm1.weight", (512,)), (f"{_LAYER}norm1.bias", (512,)),
    (f"{_LAYER}norm2.weight", (512,)), (f"{_LAYER}norm2.bias", (512,)),
    ("communication_layer.position_enc.pos_table", (1, 1024, 512)),
]  # fmt: skip

CROSS = instance(grid(".....", ".....", ".....", ".....", "....."),
                 [(2, 0), (0, 2), (2, 4), (4, 2)], [(2, 4), (4, 2), (2, 0), (0, 2)])  # fmt: skip


def published_state_dict(seed: int) -> dict[str, torch.Tensor]:
    """Seeded random tensors under exactly the published keys and shapes."""
    generator = torch.Generator().manual_seed(seed)
    return {key: torch.randn(shape, generator=generator) * 0.05 for key, shape in PUBLISHED}


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A checkpoint laid out as SCRIMP saves its own: ``{"model": state_dict}``."""
    path = tmp_path_factory.mktemp("scrimp") / "net_checkpoint.pkl"
    torch.save({"model": published_state_dict(7)}, path)
    return path


def test_the_network_has_exactly_the_published_tensors() -> None:
    net = ScrimpNet()
    assert [(key, tuple(value.shape)) for key, value in net.state_dict().items()] == PUBLISHED
    assert len(PUBLISHED) == 75
    assert sum(int(np.prod(shape)) for _, shape in PUBLISHED) == 9_434_332
    published = published_state_dict(1)
    net.load_state_dict(published, strict=True)
    assert torch.equal(net.conv3.weight, published["conv3.weight"])
    assert torch.equal(net.communication_layer.position_enc.pos_table, published[PUBLISHED[-1][0]])


def _seeded_net(seed: int) -> ScrimpNet:
    net = ScrimpNet().eval()
    net.load_state_dict(published_state_dict(seed), strict=True)
    return net


def test_forward_shapes_for_a_batch_of_teams() -> None:
    net, draw = _seeded_net(3), torch.Generator().manual_seed(3)
    teams, agents = 2, 5
    state, messages = initial_state(teams, agents)
    views, vectors = torch.rand(teams, agents, 8, 3, 3, generator=draw), torch.rand(teams, agents, 7, generator=draw)
    with torch.no_grad():
        out = net(views, vectors, state, messages)
    assert out.logits.shape == (teams, agents, 5)
    assert out.value_in.shape == out.value_ex.shape == out.blocking.shape == (teams, agents)
    assert out.state[0].shape == out.state[1].shape == (teams, agents, 256)
    assert out.message.shape == (teams, agents, 512)
    assert bool(((out.blocking > 0) & (out.blocking < 1)).all())


def test_each_agent_reads_every_message_of_its_team() -> None:
    """The communication is global and unmasked: changing one agent's message
    changes what every agent of its team computes, and nothing in another team."""
    net, draw = _seeded_net(4), torch.Generator().manual_seed(4)
    state, messages = initial_state(2, 4)
    views, vectors = torch.rand(2, 4, 8, 3, 3, generator=draw), torch.rand(2, 4, 7, generator=draw)
    changed = messages.clone()
    changed[0, 3] = 1.0
    with torch.no_grad():
        before = net(views, vectors, state, messages).logits
        after = net(views, vectors, state, changed).logits
    assert bool((before[0] != after[0]).any(dim=1).all())
    assert torch.equal(before[1], after[1])


def _context(agents: int, seed: int = 0) -> SolveContext:
    return SolveContext(time.monotonic() + 60, 60, seed, InformationLedger(agents))


def test_a_rollout_broadcasts_n_times_n_minus_1_messages_per_step(checkpoint: Path) -> None:
    context = _context(CROSS.agents)
    result = rollout(CROSS, Scrimp(weights=str(checkpoint), device="cpu"), 6, context)
    n = CROSS.agents
    messages = [d for d in context.ledger if d.kind == "message"]
    assert result.steps > 0 and sum(d.information_units for d in messages) == result.steps * n * (n - 1)
    for d in messages:  # every other agent's message, from where it stood at that step
        senders = [s for s in range(n) if s != d.recipient]
        assert d.items.tolist() == [[s, *result.paths[s][d.at], d.at] for s in senders]
    assert {(d.recipient, d.at) for d in messages} == {(r, t) for r in range(n) for t in range(result.steps)}
    wrong = [v for v in validate(CROSS, result.paths) if v.kind is not ViolationKind.WRONG_GOAL]
    assert wrong == []


def test_rollouts_repeat_under_a_seed(checkpoint: Path) -> None:
    for sample in (False, True):
        runs = []
        for _ in range(2):
            context = _context(CROSS.agents, seed=3)
            result = rollout(CROSS, Scrimp(weights=str(checkpoint), device="cpu", sample=sample), 5, context)
            runs.append((result.paths, [(d.recipient, d.kind, d.items.tolist()) for d in context.ledger]))
        assert runs[0] == runs[1]


def _actions(*codes: Action) -> np.ndarray:
    return np.array([int(code) for code in codes], dtype=np.int64)


def test_contested_cells_are_those_two_movers_want_and_nobody_keeps() -> None:
    free = grid("...", "..@").free
    positions = np.array([(0, 0), (0, 2), (1, 1), (1, 0)])
    right, left, up, stay = Action.RIGHT, Action.LEFT, Action.UP, Action.STAY
    not_frozen = np.zeros(4, dtype=bool)
    three = contested(free, positions, _actions(right, left, up, stay), not_frozen)
    assert [g.tolist() for g in three] == [[0, 1, 2]]
    kept = contested(free, positions, _actions(right, left, stay, stay), not_frozen)  # agent 2 stays below
    assert [g.tolist() for g in kept] == [[0, 1]]
    positions[2] = (0, 1)  # agent 2 now stays on the cell 0 and 1 want
    assert contested(free, positions, _actions(right, left, stay, stay), not_frozen) == []
    frozen = np.array([False, False, True, False])  # on its goal: it stays whatever it picks
    assert contested(free, positions, _actions(right, left, Action.DOWN, stay), frozen) == []
    blocked = np.array([(1, 1), (0, 1), (0, 0), (1, 0)])  # agent 0's right is the obstacle
    assert contested(free, blocked, _actions(right, stay, stay, stay), not_frozen) == []


def test_the_try_with_the_highest_team_value_moves_and_the_others_stay() -> None:
    free = grid("...", "...").free
    positions = np.array([(0, 0), (0, 2), (1, 1), (1, 0)])
    actions = _actions(Action.RIGHT, Action.LEFT, Action.UP, Action.RIGHT)
    seen: list[np.ndarray] = []

    def team_value(tries: np.ndarray) -> np.ndarray:
        seen.append(tries.copy())
        return np.array([1.0, 5.0, 2.0])

    settled, groups = break_ties(free, positions, actions, np.zeros(4, dtype=bool), team_value)
    assert [g.tolist() for g in groups] == [[0, 1, 2]]
    assert settled.tolist() == _actions(Action.STAY, Action.LEFT, Action.STAY, Action.RIGHT).tolist()
    stay, right, left, up = Action.STAY, Action.RIGHT, Action.LEFT, Action.UP
    expected = [[right, stay, stay, right], [stay, left, stay, right], [stay, stay, up, right]]
    assert seen[0].tolist() == [[int(a) for a in row] for row in expected]


class Scripted(Scrimp):
    """SCRIMP whose network's choice is replaced by fixed action indices
    (``script``: 0 stay, 1 right, 2 down, 3 left, 4 up), to stage a conflict."""

    script = np.array([1, 3, 0])

    def _choose(self, logits: torch.Tensor) -> np.ndarray:
        return self.script


@pytest.mark.parametrize("tie_break", [True, False])
def test_tie_breaking_lets_one_agent_in_and_is_metered_as_global(checkpoint: Path, tie_break: bool) -> None:
    corridor = instance(grid("...", "..."), [(0, 0), (0, 2), (1, 0)], [(0, 2), (0, 0), (1, 0)])
    policy = Scripted(weights=str(checkpoint), device="cpu", tie_break=tie_break)
    policy.reset(corridor, 0)
    positions, goals = np.array(corridor.starts), np.array(corridor.goals)
    arrived = (positions == goals).all(axis=1)
    state = RolloutState(corridor.grid, positions, goals, 0, arrived, np.zeros(3, dtype=np.int64))
    ledger = InformationLedger(3)
    actions = policy.act(state, ledger).tolist()
    reads = [(d.recipient, d.items.tolist()) for d in ledger if d.kind == "global"]
    if not tie_break:
        assert actions == [Action.RIGHT, Action.LEFT, Action.STAY] and reads == []
        return
    assert actions[2] == Action.STAY
    assert actions[:2] in ([Action.RIGHT, Action.STAY], [Action.STAY, Action.LEFT])
    assert reads == [(0, [[1, 0, 2, 0], [2, 1, 0, 0]]), (1, [[0, 0, 0, 0], [2, 1, 0, 0]])]


def test_a_run_without_weights_is_refused_in_one_line(data_dir: Path) -> None:
    with pytest.raises(HarnessError) as refused:
        ScrimpSolver()
    line = str(refused.value)
    assert "\n" not in line
    assert line.startswith("model scrimp: weights not fetched; its weights are behind an external file-sharing link")
    assert line.endswith("or pass --param weights=PATH")
    with pytest.raises(HarnessError, match=r"^--param weights=/no/such/net_checkpoint.pkl: no such file$"):
        ScrimpSolver(weights="/no/such/net_checkpoint.pkl")


def test_a_checkpoint_that_does_not_fit_is_refused_in_one_line(tmp_path: Path) -> None:
    misfit = published_state_dict(2)
    misfit["fully_connected_4.weight"] = torch.zeros(512, 1024)
    path = tmp_path / "net_checkpoint.pkl"
    torch.save({"model": misfit}, path)
    expected = (
        f"{path}: does not fit the ScrimpNet network: key 'fully_connected_4.weight' has shape (512, 1024), "
        "the network expects (512, 1280)"
    )
    with pytest.raises(HarnessError) as refused:
        ScrimpSolver(weights=str(path))
    assert str(refused.value) == expected
    torch.save(published_state_dict(2), path)  # the bare state dict, not SCRIMP's {"model": ...}
    with pytest.raises(HarnessError, match=r"no state dict under key 'model'"):
        ScrimpSolver(weights=str(path))


def test_the_solver_records_which_weights_it_ran(checkpoint: Path) -> None:
    from harness.testing import solve

    one = instance(grid("...."), [(0, 0)], [(0, 3)])
    done = solve(ScrimpSolver, one, weights=str(checkpoint), max_steps=3)
    assert done.output.status in ("solved", "unsolved")
    assert done.stats["weights_origin"] == "param"
    assert done.stats["weights_sha256"] == hashlib.sha256(checkpoint.read_bytes()).hexdigest()
    assert done.stats["steps"] <= 3
    assert [d for d in done.ledger if d.kind == "message"] == []  # one agent: nobody to tell
