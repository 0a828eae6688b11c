"""What every method with a published checkpoint shares: its ``weights`` and
``device`` parameters, the choice of torch device, and the solver side: which
file a run loaded (its SHA-256, and whether it came from ``--param weights``
or ``harness models fetch``) goes into every result's statistics, so a stored
result names the weights that produced it."""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

from harness import Instance, Parameter, SolveContext, SolverOutput, Statistic
from harness.errors import HarnessError
from harness.models import resolve_weights
from harness.rollout import RolloutSolver

if TYPE_CHECKING:
    import torch

#: The parameters of every policy with a published checkpoint.
NETWORK_PARAMETERS = {
    "weights": Parameter("", "checkpoint file (empty: the copy `harness models fetch NAME` stored)"),
    "device": Parameter(
        "auto", "where the network runs: auto (cuda when present), cpu or cuda", choices=("auto", "cpu", "cuda")
    ),
}


def pick_device(owner: str, choice: str) -> torch.device:
    """The torch device of a ``device`` parameter; ``cuda`` without one is one line."""
    import torch

    if choice == "auto":
        choice = "cuda" if torch.cuda.is_available() else "cpu"
    if choice == "cuda" and not torch.cuda.is_available():
        raise HarnessError(f"policy {owner}: parameter device=cuda, but torch sees no CUDA device")
    return torch.device(choice)


class CheckpointSolver(RolloutSolver):
    """A rollout solver whose policy declares its ``weights`` (``harness.models.Weights``)."""

    statistics: ClassVar[tuple[Statistic, ...]] = (
        *RolloutSolver.statistics,
        Statistic("weights_sha256", "SHA-256 of the checkpoint the run loaded"),
        Statistic("weights_origin", "where the checkpoint came from: fetched, or param (--param weights=PATH)"),
    )

    def solve(self, instance: Instance, context: SolveContext) -> SolverOutput:
        weights = self.policy.weights
        assert weights is not None, f"{self.policy.__name__} declares no weights"
        context.stats.update(resolve_weights(weights, self.params["weights"]).stats())
        return super().solve(instance, context)
