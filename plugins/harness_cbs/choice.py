"""Which conflict a node splits on (the improved variant's prioritisation).

Cardinal first (Boyarski et al. 2015) is the textbook rule. Under WDG a
cardinal conflict's children often keep their parent's f, though: the pair's
extra cost is already in the heuristic. A semi-cardinal conflict between two
agents that cost nothing more together pushes its cardinal side's child up
instead. Which of the two raises f faster differs between instances
(random-32-32-20, 60 agents: cardinal first solves scenario 2 in 27 s and on
scenario 4 is still 6 f-levels short of the optimum at 72 s; free pairs first
solves scenario 4 in 53 s and times out on scenario 2), so ``adaptive`` learns it as
the search goes: it splits on the category whose splits have lately raised
their children's f most, and every ``EXPLORE``-th choice among several
categories on the runner-up, so that its estimate stays current. The choice
decides only the shape of the tree, never which solutions it holds, so the
search stays optimal.
"""

from __future__ import annotations

from typing import Sequence

from harness.search.conflicts import Conflict

CARDINAL, FREE, COSTLY, NON = "cardinal", "semi-cardinal, free pair", "semi-cardinal, costly pair", "non-cardinal"
CATEGORIES = (CARDINAL, FREE, COSTLY, NON)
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
        self.means = {CARDINAL: 2.0, FREE: 2.0, COSTLY: 1.0, NON: 0.5}
        self.choices = 0
        self.category = CARDINAL  # of the last conflict chosen

    def choose(self, conflicts: Sequence[Conflict], classes: Sequence[int], weights: dict[tuple[int, int], int]) -> int:
        """The index of the conflict to split on; ``classes`` as ``CLASSES`` indices."""
        best: dict[str, tuple[int, int]] = {}
        for i, (conflict, rank) in enumerate(zip(conflicts, classes)):
            weight = weights.get((min(conflict.agents), max(conflict.agents)), 0)
            if rank != 1:
                category = CARDINAL if rank == 2 else NON
            else:  # by class alone (not adaptive), both semi-cardinal categories rank as one
                category = FREE if weight == 0 or not self.adaptive else COSTLY
            key = (weight, -i)
            if category not in best or key > best[category]:
                best[category] = key
        if self.adaptive:
            order = sorted(best, key=lambda c: (-self.means[c], CATEGORIES.index(c)))
            self.choices += 1
            self.category = order[1] if len(order) > 1 and self.choices % EXPLORE == 0 else order[0]
        else:
            self.category = min(best, key=CATEGORIES.index)
        return -best[self.category][1]

    def learn(self, parent_f: int, children_f: Sequence[int]) -> None:
        """Count the split just made: its children's f (two, less those with no plan)."""
        if not self.adaptive:
            return
        gain = sum(min(GAIN_CAP, f - parent_f) for f in children_f) + GAIN_CAP * (2 - len(children_f))
        self.means[self.category] += RATE * (gain - self.means[self.category])
