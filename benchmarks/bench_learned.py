"""Learned methods: inference speed, and Follower-lite beside IC-MAPF.

    python benchmarks/bench_learned.py speed [--agents 64] [--steps 20]
    python benchmarks/bench_learned.py compare [--scens 1:2] [--agents 8,16,32,64] [--time-limit 60]

``speed``: each network's per-agent step (the observation encoder and the
recurrent cell: what every agent computes every step) for ``--agents`` agents,
batched over the agents (what the adapters do) against a Python loop over the
agents, batch 1 each, in the same process; agent-steps per second. DCC, EPH,
DHC and SCRIMP run with random weights of the published shapes (speed does not
depend on the values); Follower-lite with its published weights.

``compare``: Follower-lite, the weight-free ``fov-astar`` baseline and IC-MAPF
on MovingAI random-32-32-20 scenarios and as many seeded den312d instances
(the mirror has no den312d scenario files), through the harness's own
isolated runs into a temporary store, metered by ``fov`` (radius 4) along every
method's paths: success rate, and over solved runs makespan, sum of costs, IU
(the run's own ledger: what the method sensed with its own view, plus messages)
and FOV IU (the ``fov`` meter, the same 9x9 view for every method).
Follower-lite's weights are fetched through ``harness models fetch`` from
``HARNESS_FOLLOWER_URL`` (default: the mirror beside the checkout).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
MIRROR = ROOT.parent / "shared"


def _rate(agents: int, steps: int, call: Callable[[], Any]) -> float:
    """Agent-steps per second of ``call`` (one step of every agent), median of 5."""
    call()  # warm up
    times = []
    for _ in range(5):
        started = time.perf_counter()
        for _ in range(steps):
            call()
        times.append(time.perf_counter() - started)
    return agents * steps / statistics.median(times)


def _networks(agents: int) -> dict[str, tuple[Callable[[int], Any], Callable[[int], Any]]]:
    """Per network: (a step of ``agents`` agents batched, one agent's step), as functions of an agent index."""
    import torch

    from harness_learned.nets.dcc import DCCNet, EPHNet
    from harness_learned.nets.dhc import DHCNet
    from harness_learned.nets.follower import FollowerLiteNet
    from harness_learned.nets.scrimp import ScrimpNet

    torch.manual_seed(0)
    nets: dict[str, Any] = {"dcc": DCCNet(), "eph": EPHNet(), "dhc": DHCNet(), "scrimp": ScrimpNet()}
    nets["follower-lite"] = _follower(FollowerLiteNet())
    obs6, obs2 = torch.rand(agents, 6, 9, 9), torch.rand(agents, 2, 7, 7)
    views, vectors = torch.rand(agents, 8, 3, 3), torch.rand(agents, 7)
    last, hidden = torch.zeros(agents, dtype=torch.long), torch.zeros(agents, 256)
    memory = (torch.zeros(agents, 256), torch.zeros(agents, 256))

    def recurrent(name: str) -> Callable[[slice], Any]:
        net = nets[name]
        if name in ("dcc", "eph"):
            return lambda s: net.remember(obs6[s], last[s], hidden[s])
        if name == "dhc":
            return lambda s: net.remember(obs6[s], hidden[s])
        if name == "scrimp":
            return lambda s: net.lstm_memory(net.encode(views[s], vectors[s]), (memory[0][s], memory[1][s]))
        return lambda s: net(obs2[s])

    table = {}
    for name in nets:
        step = recurrent(name)
        table[name] = (lambda i, step=step: step(slice(None)), lambda i, step=step: step(slice(i, i + 1)))
    return table


def _follower(net: Any) -> Any:
    """Follower-lite's network with its published weights, fetched through ``harness models``."""
    from harness import models

    source = os.environ.get("HARNESS_FOLLOWER_URL", (MIRROR / "models" / "follower-lite").as_uri() + "/")
    models.fetch_weights(models.FOLLOWER_LITE, source)
    models.load_weights(net, models.FOLLOWER_LITE, "")
    return net


def speed(agents: int, steps: int) -> list[str]:
    import torch

    torch.set_num_threads(1)
    lines = [f"agents: {agents}, steps per timing: {steps}, torch {torch.__version__}, threads 1, CPU"]
    with torch.inference_mode():
        for name, (batched, single) in _networks(agents).items():
            together = _rate(agents, steps, lambda batched=batched: batched(0))
            looped = _rate(agents, max(1, steps // 4), lambda single=single: [single(i) for i in range(agents)])
            lines.append(
                f"{name}: batched {together:,.0f} agent-steps/s, per-agent loop {looped:,.0f} "
                f"agent-steps/s, ratio {together / looped:.1f}x"
            )
    return lines


def compare(scens: str, agents: str, time_limit: float) -> list[str]:
    from harness import plugins
    from harness.campaign import run_all
    from harness.metering import parse_meter
    from harness.results.frame import frame
    from harness.results.store import ResultStore
    from harness.selection import Selection, instances, parse_list

    _follower_fetched()
    dataset = plugins.DATASETS.get("movingai")(notify=lambda line: None)
    lines = []
    with tempfile.TemporaryDirectory() as folder, ResultStore(Path(folder) / "r.db") as store:
        for map_name in ("random-32-32-20", "den312d"):
            numbers = parse_list("--scen", scens)
            if dataset.scenarios(map_name, "random"):
                selection = Selection([map_name], parse_list("--agents", agents), "random", numbers)
            else:  # the mirror has no den312d scenarios: as many seeded instances (seeds 1, 2, ...)
                selection = Selection([map_name], parse_list("--agents", agents), "random", None, len(numbers), 1)
            chosen = instances(dataset, selection, lambda line: None)
            for solver in ("follower-lite", "fov-astar", "icmapf"):
                solver_cls = plugins.SOLVERS.get(solver)
                params = solver_cls().params
                run_all(solver_cls, params, chosen, store, time_limit, 8192, requested=(parse_meter("fov"),))
        runs = frame(store.runs())
    keys = ["map", "agents", "solver"]
    success = runs.groupby(keys).agg(success=("solved", "mean"), runs=("solved", "size"))
    solved = runs[runs.solved].groupby(keys).agg(  # MS, SOC and IU over solved runs, as the paper's tables
        makespan=("makespan", "mean"),
        soc=("sum_of_costs", "mean"),
        iu=("information_units", "mean"),
        fov_iu=("fov_iu", "mean"),
    )
    lines.append(success.join(solved).to_string(float_format=lambda v: f"{v:.1f}"))
    return lines


def _follower_fetched() -> None:
    from harness import models

    source = os.environ.get("HARNESS_FOLLOWER_URL", (MIRROR / "models" / "follower-lite").as_uri() + "/")
    models.fetch_weights(models.FOLLOWER_LITE, source)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("part", choices=("speed", "compare"))
    parser.add_argument("--agents", default=None)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--scens", default="1:2")
    parser.add_argument("--time-limit", type=float, default=60.0)
    args = parser.parse_args()
    if args.part == "speed":
        print("\n".join(speed(int(args.agents or 64), args.steps)))
    else:
        print("\n".join(compare(args.scens, args.agents or "8,16,32,64", args.time_limit)))


if __name__ == "__main__":
    sys.exit(main())
