"""The ``rl`` planner: the paper's learned single-agent policy (IC-MAPF,
"Towards Information-Optimized Multi-Agent Path Finding", S1 and S4) planning
an agent's requests greedily, with the core's space-time A* (the one
``st-astar`` is) as the fallback, each fallback counted.

What the policy sees is its request and the static map only
(``harness_rl.env.observe``, the training observation):

- ``OBSTACLES``: the map's obstacles and, when the request has a ``region``,
  every cell outside it;
- ``DYNAMIC`` at step ``t``: the cells the request blocks at ``t``, that is
  its forbidden cells whose window holds ``t`` and the other agents' moving
  sub-path cells at ``t`` (in training: the dynamic obstacles' current cells;
  in the paper: the AlertMask).

An action is valid when its cell is on the map, free, inside the region and
free at ``t + 1`` under the request (a forbidden window, a moving sub-path's
cell, or a swap with one makes it invalid: the reservation table st-astar
searches); WAIT can be invalid too. The policy takes the valid action of
highest score (DDQN's Q-value, PPO's logit, whose GRU state starts at zero
for each request). A walk ends:

- arrived: on the target, and with ``park`` at or after the first time from
  which the target stays free for good: the path, exactly as long as walked;
- a loop: one ``(cell, t mod LOOP_PERIOD)`` state entered ``LOOP_VISITS`` times;
- a dead end: no valid action, or ``PROGRESS_STEPS`` steps without a new low
  of ``max(BFS distance to the target, first rest time - t)``, the fewest
  steps still needed;
- a step limit: ``max_policy_steps`` actions taken, or ``max_time`` reached.

All but the first give the whole request to space-time A*, which answers it
exactly as ``st-astar`` would; so does a request with no route at all (the
target unreachable, or never free for good when parking). ``plan_batch``
walks every request in lockstep, one forward pass per timestep for those
still walking (BatchNorm in eval mode: each row's output is its output alone).

Weights are a state dict of ``ResNetDQN`` (``algo=ddqn``) or
``PPOActorCritic`` (``algo=ppo``) of ``size``, loaded with
``torch.load(weights_only=True)`` and strictly (``harness.models``); the
default is the checkpoint shipped in this package, ``checkpoints/ALGO-SIZE.pt``.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from harness import Parameter, Planner, PlanRequest, Statistic
from harness.errors import HarnessError
from harness.model import Cell, GridMap
from harness.models import Weights
from harness.rollout import Action
from harness.search import DeadlineExceeded, ReservationTable, distance_map
from harness.search.spacetime import INFINITY
from harness_icmapf.planner import SpaceTimeAStar, reservations
from harness_learned.checkpoint import NETWORK_PARAMETERS, pick_device

from .env import Observation, observe, target_cell

if TYPE_CHECKING:
    import torch

    from .nets import PPOActorCritic, RecurrentState, ResNetDQN

#: A loop is one ``(cell, t mod LOOP_PERIOD)`` state entered ``LOOP_VISITS`` times.
LOOP_PERIOD = 4
LOOP_VISITS = 3
#: A dead end is this many steps without getting closer (see the module docstring).
PROGRESS_STEPS = 16

#: Where the shipped checkpoints are: ``ALGO-SIZE.pt``.
CHECKPOINTS = Path(__file__).parent / "checkpoints"
#: How the file is laid out for ``harness.models``: it is the state dict itself.
LAYOUT = Weights("rl", "checkpoint.pt", None, manual="trained here with `harness train`")

ARRIVED, LOOPS, DEAD_ENDS, STEP_LIMITS = "arrived", "loops", "dead_ends", "step_limits"


def shipped_checkpoint(algo: str, size: str) -> Path:
    """The checkpoint this package ships for ``algo`` at ``size``."""
    return CHECKPOINTS / f"{algo}-{size}.pt"


def blocked_at(request: PlanRequest, t: int) -> list[Cell]:
    """The cells ``request`` blocks at ``t``: forbidden ones whose window holds it, moving sub-paths' cells then."""
    cells = [cell for cell, first, last in request.forbidden if first <= t and (last is None or t <= last)]
    return cells + [cell for subpath in request.moving for cell, when in subpath if when == t]


def inside(grid: GridMap, region: tuple[int, int, int, int] | None) -> GridMap:
    """``grid`` with every cell outside ``region`` (row0, col0, row1, col1 inclusive) an obstacle."""
    if region is None:
        return grid
    r0, c0, r1, c1 = region
    box = np.zeros_like(grid.free)
    box[max(r0, 0) : max(r1 + 1, 0), max(c0, 0) : max(c1 + 1, 0)] = True
    return GridMap(grid.name, grid.free & box)


@dataclass
class Walk:
    """One request walked by the policy: the path so far and what detects a loop or a dead end."""

    request: PlanRequest
    grid: GridMap  # the map with the cells outside the region blocked
    table: ReservationTable
    distance: np.ndarray
    rest_from: int  # the first time the walk may end on the target
    path: list[Cell]
    visits: Counter[tuple[Cell, int]] = field(default_factory=Counter)
    least: int = INFINITY  # the fewest steps still needed, the lowest seen
    since_least: int = 0
    stop: str | None = None

    @property
    def t(self) -> int:
        return self.request.start_time + len(self.path) - 1

    @property
    def steps(self) -> int:
        return len(self.path) - 1

    def observation(self) -> Observation:
        return observe(self.grid, self.path[-1], self.request.target, blocked_at(self.request, self.t))

    def valid_actions(self) -> np.ndarray:
        """``(ACTIONS,)`` bool: the actions whose cell is free at ``t + 1`` under the request."""
        here, t = self.path[-1], self.t
        targets = [target_cell(here, action) for action in Action]
        return np.array([self.grid.is_free(there) and self.table.can_move(here, there, t) for there in targets])

    def settle(self, max_policy_steps: int) -> None:
        """Set ``stop`` if the walk has ended (see the module docstring)."""
        here, t = self.path[-1], self.t
        if here == self.request.target and t >= self.rest_from:
            self.stop = ARRIVED
            return
        self.visits[(here, t % LOOP_PERIOD)] += 1
        needed = max(int(self.distance[here]), self.rest_from - t)
        self.least, self.since_least = (needed, 0) if needed < self.least else (self.least, self.since_least + 1)
        max_time = self.request.max_time
        if self.visits[(here, t % LOOP_PERIOD)] >= LOOP_VISITS:
            self.stop = LOOPS
        elif self.since_least >= PROGRESS_STEPS:
            self.stop = DEAD_ENDS
        elif self.steps >= max_policy_steps or (max_time is not None and t >= max_time):
            self.stop = STEP_LIMITS

    def step(self, action: int, max_policy_steps: int) -> None:
        self.path.append(target_cell(self.path[-1], action))
        self.settle(max_policy_steps)


def begin(grid: GridMap, request: PlanRequest, max_policy_steps: int) -> Walk | None:
    """The walk of ``request`` at its start, or ``None`` when no path can exist
    (the start or target blocked or apart, or the target never free for good when parking)."""
    local = inside(grid, request.region)
    if not local.is_free(request.start) or not local.is_free(request.target):
        return None
    distance = distance_map(local, request.target)
    if distance[request.start] < 0:
        return None
    table = reservations(grid, request)
    rest_from = max(request.start_time, table.earliest_rest(request.target)) if request.park else request.start_time
    if rest_from >= INFINITY:
        return None
    walk = Walk(request, local, table, distance, rest_from, [request.start])
    walk.settle(max_policy_steps)
    return walk


class Network:
    """The loaded network on its device, scoring observation batches (PPO's recurrent state carried per row)."""

    def __init__(
        self, net: ResNetDQN | PPOActorCritic, device: torch.device, normalisation: Normalisation | None = None
    ) -> None:
        from .nets import PPOActorCritic

        self.net = net.to(device).eval()
        self.device = device
        self.ppo = net if isinstance(net, PPOActorCritic) else None
        self.normalisation = normalisation

    def start(self, batch: int) -> RecurrentState | None:
        """The recurrent state of ``batch`` requests starting (``None`` for DDQN)."""
        return None if self.ppo is None else self.ppo.initial_state(batch)

    def scores(
        self, observations: Sequence[Observation], state: RecurrentState | None
    ) -> tuple[np.ndarray, RecurrentState | None]:
        """``(B, ACTIONS)`` scores of a batch, and the next recurrent state."""
        import torch

        grid, feature = np.stack([o.grid for o in observations]), np.stack([o.features for o in observations])
        if self.normalisation is not None:
            grid, feature = self.normalisation.apply(grid, feature)
        grids, features = torch.from_numpy(grid).to(self.device), torch.from_numpy(feature).to(self.device)
        with torch.inference_mode():
            if self.ppo is None:
                return self.net(grids, features).cpu().numpy(), None
            output = self.ppo(grids, features, state)
            return output.logits.cpu().numpy(), output.state

    def keep(self, state: RecurrentState | None, rows: list[int]) -> RecurrentState | None:
        """The recurrent state of the ``rows`` still walking."""
        import torch

        if state is None:
            return None
        index = torch.tensor(rows, dtype=torch.long, device=self.device)
        return type(state)(*(part.index_select(0, index) for part in state))


@dataclass(frozen=True)
class Normalisation:
    """The input normalisation a network was trained with (``harness train`` writes it beside the
    weights, ``ALGO-SIZE.json`` / ``policy.json``): per grid channel, then per feature."""

    mean: np.ndarray
    std: np.ndarray

    def apply(self, grid: np.ndarray, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        channels = grid.shape[1]
        mean, std = self.mean.astype(np.float32), self.std.astype(np.float32)
        grid = (grid - mean[:channels, None, None]) / std[:channels, None, None]
        return grid.astype(np.float32), ((features - mean[channels:]) / std[channels:]).astype(np.float32)


def normalisation_beside(path: Path, algo: str, where: str) -> Normalisation | None:
    """What the training metadata beside ``path`` says about inputs; None without metadata or normalisation.
    Metadata for another algorithm than the one asked for is refused."""
    sidecar = path.with_suffix(".json")
    if not sidecar.is_file():
        return None
    try:
        metadata = json.loads(sidecar.read_text())
    except (OSError, ValueError) as error:
        raise HarnessError(f"{where}: {sidecar}: not readable training metadata ({error})") from None
    if metadata.get("algo", algo) != algo:
        raise HarnessError(f"{where}: {sidecar} says the weights are {metadata['algo']}, not algo={algo}")
    stats = metadata.get("normalisation")
    if stats is None:
        return None
    return Normalisation(np.asarray(stats["mean"], dtype=np.float64), np.asarray(stats["std"], dtype=np.float64))


def load_network(path: Path, algo: str, size: str, device: torch.device) -> Network:
    """The ``algo`` network of ``size`` with the state dict in ``path``, strictly loaded, with the input
    normalisation of the training metadata beside it when there is one."""
    from harness.models import check_state_dict, load_state_dict

    from . import nets

    where = f"planner rl: weights {path}"
    widths = {"paper": nets.PAPER, "cpu": nets.CPU}[size]
    net = nets.ResNetDQN(widths) if algo == "ddqn" else nets.PPOActorCritic(widths)
    check_state_dict(net, load_state_dict(LAYOUT, path, where), where)
    return Network(net, device, normalisation_beside(path, algo, where))


class RLPlanner(Planner):
    """The paper's learned single-agent policy, greedy under the request's
    constraints, with space-time A* as the counted fallback."""

    name = "rl"
    requires = ("torch",)
    parameters = {
        "weights": Parameter(
            "", "state dict file (empty: the checkpoint shipped as harness_rl/checkpoints/ALGO-SIZE.pt)"
        ),
        "size": Parameter(
            "cpu", "network widths: the appendix's (paper) or half of each (cpu)", choices=("paper", "cpu")
        ),
        "algo": Parameter(
            "ppo",
            "the network the weights are for: PPOActorCritic (ppo; the default, which planned more requests itself"
            " than ddqn on every row of the single-agent benchmark) or ResNetDQN (ddqn)",
            choices=("ppo", "ddqn"),
        ),
        "max_policy_steps": Parameter(256, "policy steps a request may take before space-time A* plans it", minimum=1),
        "device": NETWORK_PARAMETERS["device"],
    }
    statistics = (
        Statistic("policy_plans", "requests the policy planned to the end (no fallback)"),
        Statistic("policy_steps", "actions the network chose (one per walking request per timestep)"),
        Statistic(
            "fallbacks",
            "requests space-time A* planned instead: after a loop, a dead end or a step limit, or with no route at all",
        ),
        Statistic("loops", f"walks stopped on entering a (cell, t mod {LOOP_PERIOD}) state {LOOP_VISITS} times"),
        Statistic("dead_ends", f"walks stopped with no valid action or {PROGRESS_STEPS} steps without progress"),
        Statistic("step_limits", "walks stopped at max_policy_steps or at the request's max_time"),
    )

    def __init__(self, **params: Any) -> None:
        super().__init__(**params)
        self.weights = self._weights_file()
        if self.params["device"] == "cuda":
            pick_device(self.name, "cuda")  # refused now, before any run, where there is none
        self.tally: Counter[str] = Counter({statistic.name: 0 for statistic in self.statistics})
        self.fallback = SpaceTimeAStar()
        self._network: Network | None = None

    def _weights_file(self) -> Path:
        given, algo, size = self.params["weights"], self.params["algo"], self.params["size"]
        path = Path(given).expanduser() if given else shipped_checkpoint(algo, size)
        if path.is_file():
            return path
        if given:
            raise HarnessError(f"planner rl: weights={given}: no such file")
        raise HarnessError(
            f"planner rl: no shipped checkpoint {path}: train one with "
            f"`harness train --algo {algo} --preset {size}` and pass it as weights=PATH"
        )

    def network(self) -> Network:
        """The network, loaded on first use (so building the planner to check its parameters stays cheap)."""
        if self._network is None:
            device = pick_device(self.name, self.params["device"])
            self._network = load_network(self.weights, self.params["algo"], self.params["size"], device)
        return self._network

    def counts(self) -> dict[str, int]:
        return dict(self.tally)

    def plan(self, grid: GridMap, request: PlanRequest, deadline: float | None) -> list[Cell] | None:
        return self.plan_batch(grid, [request], deadline)[0]

    def plan_batch(
        self, grid: GridMap, requests: Sequence[PlanRequest], deadline: float | None
    ) -> list[list[Cell] | None]:
        limit = self.params["max_policy_steps"]
        walks = [begin(grid, request, limit) for request in requests]
        self.walk_all([walk for walk in walks if walk is not None and walk.stop is None], deadline)
        return [self._answer(grid, request, walk, deadline) for request, walk in zip(requests, walks, strict=True)]

    def walk_all(self, walks: list[Walk], deadline: float | None) -> None:
        """Step every walk until each has stopped: one forward pass per timestep for those still walking."""
        if not walks:
            return
        limit, network = self.params["max_policy_steps"], self.network()
        state = network.start(len(walks))
        while True:
            if deadline is not None and time.monotonic() > deadline:
                raise DeadlineExceeded
            masks = [walk.valid_actions() for walk in walks]
            for walk, mask in zip(walks, masks, strict=True):
                if walk.stop is None and not mask.any():
                    walk.stop = DEAD_ENDS
            rows = [row for row, walk in enumerate(walks) if walk.stop is None]
            if not rows:
                return
            if len(rows) < len(walks):
                state = network.keep(state, rows)
                walks, masks = [walks[row] for row in rows], [masks[row] for row in rows]
            scores, state = network.scores([walk.observation() for walk in walks], state)
            actions = np.where(np.stack(masks), scores, -np.inf).argmax(axis=1)
            self.tally["policy_steps"] += len(walks)
            for walk, action in zip(walks, actions, strict=True):
                walk.step(int(action), limit)

    def _answer(
        self, grid: GridMap, request: PlanRequest, walk: Walk | None, deadline: float | None
    ) -> list[Cell] | None:
        """The walk's path if it arrived; else space-time A*'s, counted as a fallback with its reason."""
        if walk is not None and walk.stop == ARRIVED:
            self.tally["policy_plans"] += 1
            return walk.path
        self.tally["fallbacks"] += 1
        if walk is not None and walk.stop is not None:
            self.tally[walk.stop] += 1
        return self.fallback.plan(grid, request, deadline)
