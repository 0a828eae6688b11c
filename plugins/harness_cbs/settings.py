"""The solver's parameters as a search reads them: one frozen value, built by
field name, that a search over a group of agents derives its own from
(``dataclasses.replace``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import Any


class Variant(StrEnum):
    IMPROVED = "improved"  # prioritised conflicts, bypass, heuristic, symmetry reasoning, ...
    BASIC = "basic"  # plain CBS: earliest conflict first, no heuristic


class Heuristic(StrEnum):
    WDG = "wdg"  # weighted pairwise dependencies
    GROUPS = "groups"  # WDG raised to each small conflict group's joint extra cost
    CG = "cg"  # cardinal conflict graph
    NONE = "none"


class Choice(StrEnum):
    ADAPTIVE = "adaptive"  # the category whose splits lately raised f most (``choice.py``)
    CARDINAL = "cardinal"  # cardinal first, then semi-cardinal


@dataclass(frozen=True)
class Settings:
    """One constraint-tree search's settings; the defaults are the solver's."""

    variant: Variant = Variant.IMPROVED
    heuristic: Heuristic = Heuristic.WDG
    corridor: bool = True
    rectangle: bool = True
    disjoint: bool = True
    choice: Choice = Choice.ADAPTIVE
    independence: bool = True
    max_nodes: int = 300_000

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> Settings:
        """From the solver's checked parameters, which carry these fields' names."""
        return cls(
            variant=Variant(params["variant"]),
            heuristic=Heuristic(params["heuristic"]),
            corridor=params["corridor"],
            rectangle=params["rectangle"],
            disjoint=params["disjoint"],
            choice=Choice(params["choice"]),
            independence=params["independence"],
            max_nodes=params["max_nodes"],
        )

    @property
    def improved(self) -> bool:
        return self.variant is Variant.IMPROVED
