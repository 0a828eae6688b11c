"""The solver side every method with a published checkpoint shares: which file
a run loaded (its SHA-256, and whether it came from ``--param weights`` or
``harness models fetch``) goes into every result's statistics, so a stored
result names the weights that produced it."""

from __future__ import annotations

from typing import ClassVar

from harness import Instance, SolveContext, SolverOutput, Statistic
from harness.models import resolve_weights
from harness.rollout import RolloutSolver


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
