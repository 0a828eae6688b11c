"""DCC, EPH and DHC: each network's state dict against the published key list,
forward shapes, batched against per-agent computation, the messages each
method's communication rule sends (DHC against its closed form, DCC and EPH
on hand-made cases with hand-set weights), EPH's inference additions and what
they read, determinism, and refusing missing or misfit weights. The real
weights are not available here: every checkpoint is built in the test."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from harness.errors import HarnessError  # noqa: E402
from harness.interfaces import RolloutState, SolveContext  # noqa: E402
from harness.ledger import InformationLedger  # noqa: E402
from harness.rollout import Action, rollout  # noqa: E402
from harness.testing import grid, instance, solve  # noqa: E402
from harness.validate import ViolationKind, validate  # noqa: E402
from harness_learned import dhc as dhc_module  # noqa: E402
from harness_learned.dcc import METHOD_ACTIONS, TO_METHOD, DCCPolicy, DCCSolver  # noqa: E402
from harness_learned.dhc import DHCPolicy, DHCSolver, heard  # noqa: E402
from harness_learned.eph import EPHPolicy, EPHSolver, conflicts, targets  # noqa: E402
from harness_learned.nets import dhc as dhc_net  # noqa: E402
from harness_learned.nets.dcc import DCCNet, EPHNet, edge_attention  # noqa: E402
from harness_learned.nets.dhc import DHCNet  # noqa: E402

Spec = list[tuple[str, tuple[int, ...]]]


def linear(name: str, out: int, inp: int, bias: bool = True) -> Spec:
    return [(f"{name}.weight", (out, inp)), *([(f"{name}.bias", (out,))] if bias else [])]


def gru(name: str, inp: int, hidden: int = 256) -> Spec:
    return [(f"{name}.weight_ih", (3 * hidden, inp)), (f"{name}.weight_hh", (3 * hidden, hidden)),
            (f"{name}.bias_ih", (3 * hidden,)), (f"{name}.bias_hh", (3 * hidden,))]  # fmt: skip


def conv(name: str, out: int, inp: int, k: int) -> Spec:
    return [(f"{name}.weight", (out, inp, k, k)), (f"{name}.bias", (out,))]


def norm(name: str) -> Spec:
    return [(f"{name}.weight", (256,)), (f"{name}.bias", (256,))]


def attention(p: str) -> Spec:
    return [*linear(f"{p}position_embeddings", 16, 81), *linear(f"{p}message_key", 128, 272),
            *linear(f"{p}message_value", 128, 272), *linear(f"{p}hidden_query", 128, 256),
            *linear(f"{p}head_agg", 128, 128)]  # fmt: skip


ENCODER = [*conv("obs_encoder.0", 64, 6, 3), *conv("obs_encoder.2", 128, 64, 3),
           *conv("obs_encoder.4", 192, 128, 3), *conv("obs_encoder.6", 256, 192, 3),
           *gru("recurrent", 261)]  # fmt: skip
HEAD = [*linear("adv", 5, 256), *linear("state", 1, 256)]
#: The published checkpoints' tensors (``learned-baselines-state-dicts.txt``), in their order.
PUBLISHED: dict[str, Spec] = {
    "dcc": [*ENCODER,
            *[e for r in ("request", "reply")
              for e in (*norm(f"comm.{r}_comm.norm"), *attention(f"comm.{r}_comm."),
                        *gru(f"comm.{r}_comm.update", 128))],
            *HEAD],
    "eph": [*ENCODER,
            *[e for r in ("request", "reply")
              for e in (*norm(f"comm.{r}_comm.norm1"), *norm(f"comm.{r}_comm.norm2"),
                        *linear(f"comm.{r}_comm.feed_forward.0", 128, 256),
                        *linear(f"comm.{r}_comm.feed_forward.2", 256, 128), *attention(f"comm.{r}_comm."),
                        *gru(f"comm.{r}_comm.gru1", 128), *gru(f"comm.{r}_comm.gru2", 256))],
            *HEAD],
    "dhc": [*conv("obs_encoder.0", 128, 6, 3),
            *[e for b in (2, 3, 4) for e in (*conv(f"obs_encoder.{b}.block1", 128, 128, 3),
                                             *conv(f"obs_encoder.{b}.block2", 128, 128, 3))],
            *conv("obs_encoder.5", 16, 128, 1), *gru("recurrent", 784),
            *linear("comm.self_attn.W_Q", 128, 256), *linear("comm.self_attn.W_K", 128, 256),
            *linear("comm.self_attn.W_V", 128, 256), *linear("comm.self_attn.W_O", 64, 128, bias=False),
            *gru("comm.update_cell", 64), *HEAD],
}  # fmt: skip
#: Tensor and element counts the reference gives for each checkpoint.
TOTALS = {"dcc": (48, 1976646), "eph": (68, 2899014), "dhc": (35, 2050582)}
NETS: dict[str, type[torch.nn.Module]] = {"dcc": DCCNet, "eph": EPHNet, "dhc": DHCNet}
SOLVERS: dict[str, Any] = {"dcc": DCCSolver, "eph": EPHSolver, "dhc": DHCSolver}

OPEN = grid(*["." * 12] * 12, name="open-12")
CROSS = instance(grid(".....", ".....", ".....", ".....", "....."),
                 [(2, 0), (0, 2), (2, 4), (4, 2)], [(2, 4), (4, 2), (2, 0), (0, 2)])  # fmt: skip
#: Two agents that never come within each other's 9x9 view.
APART = instance(OPEN, [(0, 0), (11, 0)], [(0, 11), (11, 11)])


def published_state_dict(method: str, seed: int) -> dict[str, torch.Tensor]:
    """Seeded random tensors under exactly the published keys and shapes."""
    generator = torch.Generator().manual_seed(seed)
    return {key: torch.randn(shape, generator=generator) * 0.1 for key, shape in PUBLISHED[method]}


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("weights")
    paths = {}
    for method in PUBLISHED:
        paths[method] = folder / f"{method}.pth"
        torch.save(published_state_dict(method, 3), paths[method])
    return paths


def state(positions: list[tuple[int, int]], goals: list[tuple[int, int]] | None = None, t: int = 0) -> RolloutState:
    where = np.array(positions, dtype=np.int64)
    aims = np.array(goals, dtype=np.int64) if goals is not None else np.full_like(where, 11)
    arrived = (where == aims).all(axis=1)
    return RolloutState(OPEN, where, aims, t, arrived, np.zeros(len(where), dtype=np.int64))


def message_items(ledger: InformationLedger, kind: str = "message") -> dict[int, list[int]]:
    """Who received what about whom, sorted."""
    got: dict[int, list[int]] = {}
    for disclosure in ledger:
        if disclosure.kind == kind:
            got.setdefault(disclosure.recipient, []).extend(disclosure.items[:, 0].tolist())
    return {recipient: sorted(about) for recipient, about in sorted(got.items())}


# --- the networks ---------------------------------------------------------------------------------


@pytest.mark.parametrize("method", sorted(PUBLISHED))
def test_the_network_has_exactly_the_published_tensors(method: str) -> None:
    spec = PUBLISHED[method]
    assert (len(spec), sum(math.prod(shape) for _, shape in spec)) == TOTALS[method]
    net = NETS[method]()
    assert [(key, tuple(value.shape)) for key, value in net.state_dict().items()] == spec
    net.load_state_dict(published_state_dict(method, 0), strict=True)
    assert torch.equal(net.state_dict()["adv.bias"], published_state_dict(method, 0)["adv.bias"])


def test_dhc_encoder_flattens_to_the_published_784() -> None:
    features = DHCNet().obs_encoder(torch.zeros(3, 6, 9, 9))
    assert features.shape == (3, 16 * 7 * 7) == (3, 784)
    assert DCCNet().obs_encoder(torch.zeros(3, 6, 9, 9)).shape == (3, 256)


@pytest.mark.parametrize("method", ["dcc", "eph"])
def test_dcc_and_eph_forward_shapes(method: str) -> None:
    net = NETS[method]().eval()
    n = 5
    requests = torch.zeros(n, n, dtype=torch.bool)
    requests[0, 1] = requests[3, 4] = True
    positions = torch.tensor([[0, 0], [1, 2], [5, 5], [7, 7], [9, 6]])
    with torch.no_grad():
        q, hidden = net(torch.rand(n, 6, 9, 9), torch.arange(n) % 5, torch.zeros(n, 256), positions, requests)
    assert q.shape == (n, 5) and hidden.shape == (n, 256)
    quiet = net.remember(torch.rand(n, 6, 9, 9), torch.zeros(n, dtype=torch.long), torch.zeros(n, 256))
    assert torch.equal(net.comm(quiet, positions, torch.zeros(n, n, dtype=torch.bool)), quiet)  # no message: kept


def test_dhc_forward_shapes() -> None:
    n = 4
    with torch.no_grad():
        q, hidden = DHCNet().eval()(torch.rand(n, 6, 9, 9), torch.zeros(n, 256), torch.eye(n, dtype=torch.bool))
    assert q.shape == (n, 5) and hidden.shape == (n, 256)


def test_dueling_head_is_state_plus_centred_advantage() -> None:
    net = DCCNet()
    hidden = torch.rand(3, 256)
    advantage, value = net.adv(hidden), net.state(hidden)
    expected = value + advantage - advantage.mean(dim=1, keepdim=True)
    assert torch.allclose(net.q_values(hidden), expected)
    assert torch.allclose(net.q_values(hidden).mean(dim=1), value.squeeze(1), atol=1e-6)


@pytest.mark.parametrize("method", sorted(PUBLISHED))
def test_batched_forward_equals_one_agent_at_a_time(method: str) -> None:
    torch.manual_seed(1)
    net = NETS[method]().eval()
    n = 6
    obs, hidden = torch.rand(n, 6, 9, 9), torch.rand(n, 256)
    last = torch.tensor([0, 1, 2, 3, 4, 0])
    with torch.no_grad():
        if method == "dhc":
            batched = net.q_values(net.remember(obs, hidden))
            single = [net.q_values(net.remember(obs[i : i + 1], hidden[i : i + 1])) for i in range(n)]
        else:
            batched = net.q_values(net.remember(obs, last, hidden))
            single = [net.q_values(net.remember(obs[i : i + 1], last[i : i + 1], hidden[i : i + 1])) for i in range(n)]
    assert torch.allclose(batched, torch.cat(single), atol=1e-5)


def test_edge_attention_equals_a_per_receiver_softmax() -> None:
    torch.manual_seed(2)
    receiver = torch.tensor([0, 0, 0, 2, 2, 3])
    query, key, value = torch.rand(6, 4, 32), torch.rand(6, 4, 32), torch.rand(6, 4, 32)
    out = edge_attention(query, key, value, receiver)
    assert out.shape == (4, 128)
    assert torch.equal(out[1], torch.zeros(128))  # receives nothing
    for agent in (0, 2, 3):
        rows = (receiver == agent).nonzero().squeeze(1)
        for head in range(4):
            scores = torch.stack([query[r, head] @ key[r, head] / math.sqrt(32) for r in rows])
            mixed = (torch.softmax(scores, 0)[:, None] * value[rows, head]).sum(0)
            assert torch.allclose(out[agent, head * 32 : (head + 1) * 32], mixed, atol=1e-6)


def test_method_action_order_maps_onto_the_engine_actions() -> None:
    # The methods' order is up, down, left, right, stay; the engine's is pogema's.
    assert [Action(a).name for a in METHOD_ACTIONS] == ["UP", "DOWN", "LEFT", "RIGHT", "STAY"]
    assert [int(TO_METHOD[a]) for a in (Action.STAY, Action.UP, Action.DOWN, Action.LEFT, Action.RIGHT)] == [
        4,
        0,
        1,
        2,
        3,
    ]


# --- DHC's communication: at most two nearest neighbours in view, two rounds -----------------------


def test_heard_is_the_two_nearest_in_the_box_ties_to_the_lower_index() -> None:
    rng = np.random.default_rng(5)
    cells = rng.choice(400, size=30, replace=False)
    positions = np.column_stack([cells // 20, cells % 20])
    hears = heard(positions)
    for i, (r, c) in enumerate(positions.tolist()):
        box = [j for j, (s, d) in enumerate(positions.tolist()) if j != i and max(abs(s - r), abs(d - c)) <= 4]
        nearest = sorted(box, key=lambda j: ((positions[j] - positions[i]) ** 2).sum() * 1000 + j)[:2]
        assert sorted(np.flatnonzero(hears[i]).tolist()) == sorted(nearest)
    # An agent just outside the box is not heard, however near the box it is.
    assert not heard(np.array([[0, 0], [0, 5]])).any()
    # Three equidistant neighbours: the two lowest indices.
    assert np.flatnonzero(heard(np.array([[5, 5], [5, 6], [4, 5], [6, 5]]))[0]).tolist() == [1, 2]


def test_dhc_messages_per_step_are_the_closed_form(checkpoints: dict[str, Path]) -> None:
    rng = np.random.default_rng(8)
    policy = DHCPolicy(weights=str(checkpoints["dhc"]))
    policy.reset(instance(OPEN, [(0, 0)] * 1, [(0, 0)]), 0)
    for t in range(4):
        cells = rng.choice(144, size=int(rng.integers(2, 12)), replace=False)
        positions = [(int(c) // 12, int(c) % 12) for c in cells]
        policy.hidden = torch.zeros(len(positions), 256)
        ledger = InformationLedger(len(positions))
        policy.act(state(positions, t=t), ledger)
        mask = heard(np.array(positions)) | np.eye(len(positions), dtype=bool)
        assert ledger.information_units == 2 * sum(int(row.sum()) - 1 for row in mask)
        assert all(d.kind == "message" and (d.items[:, 3] == t).all() for d in ledger)
    assert dhc_module.ROUNDS == dhc_net.ROUNDS == 2


# --- DCC's and EPH's selective request/reply, with weights set by hand ---------------------------


def seeing_network(method: str) -> dict[str, torch.Tensor]:
    """Weights under which an agent's greedy action (before messages) is UP
    when another agent is in its view and STAY when none is: all zero except
    an all-ones kernel from the agent channel through the four convolutions
    (a positive weight on every cell of the 9x9 view), hidden unit 0 =
    tanh(that sum) with the update gate shut, and adv = (h0, 0, 0, 0, 0.5)."""
    sd = {key: torch.zeros(shape) for key, shape in PUBLISHED[method]}
    for index in (0, 2, 4, 6):
        sd[f"obs_encoder.{index}.weight"][0, 0] = 1.0
    sd["recurrent.bias_ih"][256:512] = -30.0  # z (the update gate) ~ 0: h = n
    sd["recurrent.weight_ih"][512, 0] = 1.0  # n_0 = tanh(feature 0)
    sd["adv.weight"][0, 0] = 1.0
    sd["adv.bias"][4] = 0.5
    return sd


@pytest.fixture(scope="module")
def seeing(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("seeing")
    paths = {}
    for method in ("dcc", "eph"):
        paths[method] = folder / f"{method}.pth"
        torch.save(seeing_network(method), paths[method])
    return paths


QUIET = {"conflict_resolution": False, "guidance": False, "escape": False}


@pytest.mark.parametrize("method", ["dcc", "eph"])
@pytest.mark.parametrize(
    ("positions", "expected"),
    [
        # Two agents in each other's view and nobody else: each is the other's only neighbour.
        ([(1, 1), (3, 4)], {0: [1, 1], 1: [0, 0]}),
        # Three in mutual view: removing one still leaves one, no action changes, nobody talks.
        ([(1, 1), (3, 4), (2, 2)], {}),
        # A chain: 0 sees only 1, 2 sees only 1, 1 sees both. 0 and 2 request 1 (1 gets two
        # requests) and 1 replies to each.
        ([(0, 0), (0, 4), (0, 8)], {0: [1], 1: [0, 2], 2: [1]}),
        # Nobody in view: nothing.
        ([(0, 0), (0, 6), (11, 11)], {}),
    ],
)
def test_selective_requests_on_hand_made_cases(
    seeing: dict[str, Path], method: str, positions: list[tuple[int, int]], expected: dict[int, list[int]]
) -> None:
    params = QUIET if method == "eph" else {}
    policy = (EPHPolicy if method == "eph" else DCCPolicy)(weights=str(seeing[method]), **params)
    policy.reset(instance(OPEN, positions, [(11, 0), (11, 1), (11, 2)][: len(positions)]), 0)
    ledger = InformationLedger(len(positions))
    alone = [not any(max(abs(a - c), abs(b - d)) <= 4 for k, (c, d) in enumerate(positions) if k != i)
             for i, (a, b) in enumerate(positions)]  # fmt: skip
    actions = policy.act(state(positions), ledger)
    # Without messages the greedy action is UP when someone is in view: hidden unit 0 is then > 0.5.
    pre = policy.net.q_values(policy.net.remember(policy.observe(state(positions)),
                                                  torch.zeros(len(positions), dtype=torch.long),
                                                  torch.zeros(len(positions), 256)))  # fmt: skip
    assert [int(a) == 4 for a in pre.argmax(1)] == alone
    assert message_items(ledger) == expected
    assert ledger.information_units == sum(len(v) for v in expected.values())
    assert actions.shape == (len(positions),)


@pytest.mark.parametrize("method", ["dcc", "eph"])
def test_requests_batched_equal_one_pair_at_a_time_and_messages_are_twice_them(
    checkpoints: dict[str, Path], method: str
) -> None:
    rng = np.random.default_rng(11)
    cells = rng.choice(64, size=9, replace=False)
    positions = np.column_stack([cells // 8, cells % 8])
    policy = (EPHPolicy if method == "eph" else DCCPolicy)(weights=str(checkpoints[method]))
    policy.reset(instance(OPEN, [tuple(p) for p in positions.tolist()], [(11, k) for k in range(9)]), 0)
    policy.hidden = torch.rand(9, 256)
    st = state([tuple(p) for p in positions.tolist()], [(11, k) for k in range(9)])
    obs, last = policy.observe(st), torch.as_tensor(TO_METHOD[st.previous_actions])  # STAY: index 4
    with torch.no_grad():
        hidden = policy.net.remember(obs, last, policy.hidden)
        requests = policy.requests(obs, last, hidden, positions)
        looped = np.zeros_like(requests)
        for i in range(9):
            own = policy.net.q_values(
                policy.net.remember(obs[i : i + 1], last[i : i + 1], policy.hidden[i : i + 1])
            ).argmax()
            for j in range(9):
                offset = positions[j] - positions[i]
                if j == i or np.abs(offset).max() > 4:
                    continue
                without = obs[i : i + 1].clone()
                without[0, 0, offset[0] + 4, offset[1] + 4] = 0.0
                q = policy.net.q_values(policy.net.remember(without, last[i : i + 1], policy.hidden[i : i + 1]))
                looped[i, j] = bool(q.argmax() != own)
    assert np.array_equal(requests, looped)
    ledger = InformationLedger(9)
    policy.hidden = torch.zeros(9, 256)
    with torch.no_grad():
        sent = policy.requests(obs, last, policy.net.remember(obs, last, policy.hidden), positions)
        policy.q_values(st, ledger)
    assert message_items(ledger) == message_items_of(sent)
    assert ledger.information_units == 2 * int(sent.sum())


def message_items_of(requests: np.ndarray) -> dict[int, list[int]]:
    """What request/reply rounds over ``requests`` deliver: j gets i's request, i gets j's reply."""
    got: dict[int, list[int]] = {}
    for i, j in zip(*np.nonzero(requests)):
        got.setdefault(int(j), []).append(int(i))
        got.setdefault(int(i), []).append(int(j))
    return {recipient: sorted(about) for recipient, about in sorted(got.items())}


# --- EPH's inference additions --------------------------------------------------------------------


def eph(checkpoints: dict[str, Path], agents: int = 4, **params: Any) -> EPHPolicy:
    """An EPH policy with random weights, reset for ``agents`` agents."""
    policy = EPHPolicy(weights=str(checkpoints["eph"]), **params)
    cells = [(0, k) for k in range(agents)]
    policy.reset(instance(OPEN, cells, cells), 0)
    return policy


def test_conflicts_are_shared_cells_and_swaps() -> None:
    free = OPEN.free
    positions = np.array([[0, 0], [0, 2], [5, 5], [5, 6], [9, 9]])
    # 0 right and 1 left meet at (0, 1); 2 right and 3 left swap; 4 up into nothing.
    chosen = np.array([3, 2, 3, 2, 0])
    target = targets(free, positions, chosen, np.zeros(5, dtype=bool))
    assert target.tolist() == [[0, 1], [0, 1], [5, 6], [5, 5], [8, 9]]
    assert sorted(g.tolist() for g in conflicts(positions, target)) == [[0, 1], [2, 3]]
    # Off the map is a wait; an arrived agent waits whatever it chose.
    assert targets(free, np.array([[0, 0]]), np.array([0]), np.array([False])).tolist() == [[0, 0]]
    assert targets(free, np.array([[3, 3]]), np.array([1]), np.array([True])).tolist() == [[3, 3]]


def test_conflict_resolution_higher_q_wins_and_the_loser_repicks(checkpoints: dict[str, Path]) -> None:
    policy = eph(checkpoints)
    st = state([(0, 0), (0, 2), (7, 7)], [(11, 11), (11, 0), (7, 7)], t=3)
    q = np.array([[0, 0, 0, 5.0, 1], [0, 2.0, 3.0, 0, 1], [0, 0, 0, 0, 1]])
    ledger = InformationLedger(3)
    chosen = policy.resolve(st, q, np.array([3, 2, 4]), ledger)
    # 0 (Q 5 for right) beats 1 (Q 3 for left); 1 re-picks down (Q 2), its next best.
    assert chosen.tolist() == [3, 1, 4]
    assert message_items(ledger, "global") == {0: [1], 1: [0]}
    assert all((d.items[:, 3] == 3).all() for d in ledger)


def test_conflict_resolution_swaps_and_arrived_agents(checkpoints: dict[str, Path]) -> None:
    policy = eph(checkpoints)
    # 0 and 1 would swap; 2 sits on its goal, where 3 wants to go.
    st = state([(5, 5), (5, 6), (8, 8), (8, 9)], [(5, 11), (5, 0), (8, 8), (8, 0)])
    q = np.array([[1.0, 0, 0, 4.0, 3.5], [0, 0, 6.0, 0, 1], [0, 0, 0, 0, 1], [0, 0, 9.0, 0, 2]])
    ledger = InformationLedger(4)
    chosen = policy.resolve(st, q, np.array([3, 2, 4, 2]), ledger)
    # Round 1: 3 loses to the arrived 2 despite Q 9 and waits (2); 1 wins the swap (6 > 4) and 0
    # waits (3.5). Round 2: 1 still moves into 0's cell and wins again (6 > 3.5): 0 steps up (1).
    assert chosen.tolist() == [0, 2, 4, 4]
    assert message_items(ledger, "global") == {0: [1, 1], 1: [0, 0], 2: [3], 3: [2]}
    after = targets(OPEN.free, st.positions, chosen, st.arrived)
    assert not conflicts(st.positions, after)


def test_guidance_follows_astar_when_alone_and_reads_every_other_agent(checkpoints: dict[str, Path]) -> None:
    policy = eph(checkpoints, 3, escape=False, conflict_resolution=False)
    st = state([(0, 0), (11, 0), (11, 11)], [(0, 5), (11, 5), (11, 11)], t=2)
    ledger = InformationLedger(3)
    actions = policy.act(st, ledger)
    # 0 and 1 are alone (2 has finished): both step right, along their shortest path.
    assert actions[:2].tolist() == [Action.RIGHT, Action.RIGHT]
    assert message_items(ledger, "global") == {0: [1, 2], 1: [0, 2]}
    finished = eph(checkpoints, 3, escape=False, conflict_resolution=False, guidance_obstacles="finished")
    ledger = InformationLedger(3)
    assert finished.act(st, ledger)[:2].tolist() == [Action.RIGHT, Action.RIGHT]
    assert message_items(ledger, "global") == {0: [2], 1: [2]}


def test_guidance_leaves_agents_near_an_unfinished_one_to_the_network(checkpoints: dict[str, Path]) -> None:
    guided = eph(checkpoints, 2, escape=False, conflict_resolution=False, active_agent_radius=3)
    plain = eph(checkpoints, 2, escape=False, conflict_resolution=False, guidance=False)
    st = state([(0, 0), (0, 3)], [(0, 11), (11, 3)])
    ledger = InformationLedger(2)
    assert guided.act(st, ledger).tolist() == plain.act(st, InformationLedger(2)).tolist()
    assert not message_items(ledger, "global")
    # Radius 5 reaches past the 9x9 view: the agent at distance 5 is read for the check.
    wide = eph(checkpoints, 2, escape=False, conflict_resolution=False, active_agent_radius=5)
    ledger = InformationLedger(2)
    wide.act(state([(0, 0), (0, 5)], [(0, 11), (11, 5)]), ledger)
    assert message_items(ledger, "global") == {0: [1], 1: [0]}


def test_escape_does_not_step_back_into_an_oscillation(checkpoints: dict[str, Path]) -> None:
    policy = eph(checkpoints)
    st = state([(4, 4), (8, 8)], [(0, 0), (8, 8)])
    policy.before = [np.array([[4, 5], [8, 8]]), np.array([[4, 4], [8, 8]])]  # 0 went right, came back
    q = np.array([[0, 1.0, 0, 2.0, 0.5], [0, 0, 0, 3.0, 1]])
    # Right (back to (4, 5)) is the best Q: escape takes the next best, down. 1 is on its goal.
    assert policy.escape(st, q, q.argmax(axis=1)).tolist() == [1, 3]
    policy.before = [np.array([[3, 4], [8, 8]]), np.array([[2, 4], [8, 8]])]  # moving on: no escape
    assert policy.escape(st, q, q.argmax(axis=1)).tolist() == [3, 3]


# --- whole runs -----------------------------------------------------------------------------------


@pytest.mark.parametrize("method", sorted(PUBLISHED))
def test_a_rollout_with_random_weights_is_valid_metered_and_deterministic(
    checkpoints: dict[str, Path], method: str
) -> None:
    policy_cls = SOLVERS[method].policy

    def run() -> tuple[Any, InformationLedger]:
        ledger = InformationLedger(CROSS.agents)
        context = SolveContext(1e12, 1e12, 4, ledger)
        return rollout(CROSS, policy_cls(weights=str(checkpoints[method])), 12, context), ledger

    (result, ledger), (again, ledger_again) = run(), run()
    assert result.paths == again.paths and result.steps == again.steps
    assert message_items(ledger) == message_items(ledger_again)
    assert [v for v in validate(CROSS, result.paths) if v.kind is not ViolationKind.WRONG_GOAL] == []
    sensed = 0
    for t in range(result.steps):
        cells = np.array([path[t] for path in result.paths])
        sensed += int((np.abs(cells[:, None] - cells[None]).max(axis=2) <= 4).sum()) - len(cells)
    assert sum(d.information_units for d in ledger if d.kind == "fov") == sensed


@pytest.mark.parametrize("method", sorted(PUBLISHED))
def test_solver_result_is_honest_and_records_the_weights(checkpoints: dict[str, Path], method: str) -> None:
    solved = solve(SOLVERS[method], CROSS, seed=1, weights=str(checkpoints[method]), max_steps=8)
    assert solved.output.status in ("solved", "unsolved")
    if solved.output.status == "unsolved":
        assert solved.output.message == "not every agent on its goal after 8 steps"
    assert solved.stats["weights_sha256"] == hashlib.sha256(checkpoints[method].read_bytes()).hexdigest()
    assert solved.stats["weights_origin"] == "param"


def test_eph_guidance_solves_agents_that_never_meet_and_ensemble_keeps_the_best(
    checkpoints: dict[str, Path],
) -> None:
    single = solve(EPHSolver, APART, weights=str(checkpoints["eph"]))
    assert single.output.status == "solved" and single.stats["steps"] == 11
    assert message_items(single.ledger) == {} and message_items(single.ledger, "fov") == {}
    assert message_items(single.ledger, "global") == {0: [1] * 11, 1: [0] * 11}  # one A* read per step
    three = solve(EPHSolver, APART, weights=str(checkpoints["eph"]), ensemble=3)
    assert three.output.status == "solved" and three.output.paths == single.output.paths
    assert three.stats["ensemble_member"] == 0  # all three take 11 steps: the first is kept
    # The runs' A* reads (11, 11, and none with only finished agents as obstacles: there are none),
    # and the selection: each agent reads the other's outcome once.
    assert message_items(three.ledger, "global") == {0: [1] * 23, 1: [0] * 23}


def test_dcc_and_dhc_send_nothing_when_nobody_is_in_view(checkpoints: dict[str, Path]) -> None:
    for method in ("dcc", "dhc"):
        ran = solve(SOLVERS[method], APART, weights=str(checkpoints[method]), max_steps=5)
        assert len(ran.ledger) == 0


@pytest.mark.parametrize("method", sorted(PUBLISHED))
def test_the_hidden_state_is_carried_to_the_next_step(checkpoints: dict[str, Path], method: str) -> None:
    positions, goals = [(1, 1), (3, 4), (6, 2)], [(11, 0), (11, 1), (11, 2)]
    policy = SOLVERS[method].policy(weights=str(checkpoints[method]))
    policy.reset(instance(OPEN, positions, goals), 0)
    with torch.no_grad():
        first = policy.q_values(state(positions, goals), InformationLedger(3))
        second = policy.q_values(state(positions, goals, t=1), InformationLedger(3))
        policy.reset(instance(OPEN, positions, goals), 0)
        fresh = policy.q_values(state(positions, goals), InformationLedger(3))
    assert torch.equal(first, fresh)  # reset starts from zero hidden states
    assert not torch.allclose(first, second)  # the same view a step later: the memory differs


@pytest.mark.skipif(torch.cuda.is_available(), reason="a CUDA device is present")
def test_device_cuda_without_one_is_one_line(checkpoints: dict[str, Path]) -> None:
    assert DCCPolicy(weights=str(checkpoints["dcc"]), device="auto").params["device"] == "auto"
    with pytest.raises(HarnessError) as refused:
        solve(DCCSolver, CROSS, weights=str(checkpoints["dcc"]), device="cuda", max_steps=1)
    assert str(refused.value) == "policy dcc: parameter device=cuda, but torch sees no CUDA device"


# --- refusals -------------------------------------------------------------------------------------


@pytest.mark.parametrize("method", sorted(PUBLISHED))
def test_no_weights_is_one_line(data_dir: Path, method: str) -> None:
    with pytest.raises(HarnessError) as refused:
        SOLVERS[method]()
    assert str(refused.value) == (
        f"model {method}: weights not fetched; run `harness models fetch {method}` (or add --from PATH), "
        "or pass --param weights=PATH"
    )


def test_a_checkpoint_of_another_network_is_one_line(checkpoints: dict[str, Path]) -> None:
    with pytest.raises(HarnessError) as refused:
        solve(DCCSolver, CROSS, weights=str(checkpoints["eph"]), max_steps=2)
    assert str(refused.value) == (
        f"{checkpoints['eph']}: does not fit the DCCNet network: missing key 'comm.request_comm.norm.weight' "
        "(shape (256,)) (and 43 more)"
    )
    with pytest.raises(HarnessError, match="no such file"):
        DHCSolver(weights="/nonexistent/dhc.pth")
