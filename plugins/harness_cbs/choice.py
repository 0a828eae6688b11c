"""Which conflict a node splits on (the improved variant's prioritisation).

Cardinal first (Boyarski et al. 2015) is the textbook rule. Under WDG a
cardinal conflict's children often keep their parent's f, though: the pair's
extra cost is already in the heuristic. A semi-cardinal conflict between two
agents that cost nothing more together pushes its cardinal side's child up
instead. Which of the two raises f faster differs between instances, so
``adaptive`` learns it as the search goes: it splits on the category whose
splits have lately raised their children's f most, and every ``EXPLORE``-th
choice among several categories on the runner-up, so that its estimate stays
current. The choice decides only the shape of the tree, never which solutions
it holds, so the search stays optimal.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import IntEnum

from harness.search.conflicts import Conflict


class ConflictClass(IntEnum):
    """How many of a conflict's two agents it is cardinal for: every cheapest
    path of that agent (its MDD at its cost) meets the conflict."""

    NON_CARDINAL = 0
    SEMI_CARDINAL = 1
    CARDINAL = 2

    @property
    def label(self) -> str:
        """The class's key in the ``conflicts`` statistic: ``semi-cardinal``, ..."""
        return self.name.lower().replace("_", "-")


BY_CARDINAL_AGENTS = tuple(ConflictClass)  # indexed by the number of agents the conflict is cardinal for


class Category(IntEnum):
    """The adaptive choice's categories, in the order that breaks ties."""

    CARDINAL = 0
    FREE_PAIR = 1  # semi-cardinal, between agents that cost nothing more together
    COSTLY_PAIR = 2  # semi-cardinal, between agents that cost more together
    NON_CARDINAL = 3


EXPLORE = 64  # one choice in this many takes the runner-up category
RATE = 0.01  # weight of the latest split in a category's running mean
GAIN_CAP = 8  # a child's f rise counted at most this (a child with no plan at all counts this)


class Prioritiser:
    """``adaptive=False`` is cardinal first, then semi-cardinal, then the rest;
    within a class (``adaptive``: within a category) the conflict whose pair
    costs most more together (its WDG weight), then the earliest."""

    def __init__(self, adaptive: bool) -> None:
        self.adaptive = adaptive
        # Starting means: the two leading categories level, cardinal ahead on ties.
        self.means = {
            Category.CARDINAL: 2.0,
            Category.FREE_PAIR: 2.0,
            Category.COSTLY_PAIR: 1.0,
            Category.NON_CARDINAL: 0.5,
        }
        self.choices = 0
        self.category = Category.CARDINAL  # of the last conflict chosen

    def choose(
        self, conflicts: Sequence[Conflict], classes: Sequence[ConflictClass], weights: dict[tuple[int, int], int]
    ) -> int:
        """The index of the conflict to split on."""
        best: dict[Category, tuple[int, int]] = {}
        semi, cardinal = ConflictClass.SEMI_CARDINAL, ConflictClass.CARDINAL
        for i, (conflict, rank) in enumerate(zip(conflicts, classes)):
            weight = weights.get((min(conflict.agents), max(conflict.agents)), 0)
            if rank != semi:
                category = Category.CARDINAL if rank == cardinal else Category.NON_CARDINAL
            elif weight == 0 or not self.adaptive:  # by class alone, both semi-cardinal categories rank as one
                category = Category.FREE_PAIR
            else:
                category = Category.COSTLY_PAIR
            key = (weight, -i)
            if category not in best or key > best[category]:
                best[category] = key
        if self.adaptive:
            order = sorted(best, key=lambda c: (-self.means[c], c))
            self.choices += 1
            self.category = order[1] if len(order) > 1 and self.choices % EXPLORE == 0 else order[0]
        else:
            self.category = min(best)
        return -best[self.category][1]

    def learn(self, parent_f: int, children_f: Sequence[int]) -> None:
        """Count the split just made: its children's f (two, less those with no plan)."""
        if not self.adaptive:
            return
        gain = sum(min(GAIN_CAP, f - parent_f) for f in children_f) + GAIN_CAP * (2 - len(children_f))
        self.means[self.category] += RATE * (gain - self.means[self.category])
