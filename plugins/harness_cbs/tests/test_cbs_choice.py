"""Conflict prioritisation: cardinal first, or learnt per instance."""

from __future__ import annotations

from harness.search.conflicts import Conflict
from harness_cbs import choice
from harness_cbs.choice import Category, ConflictClass, Prioritiser

CARDINAL, FREE, COSTLY, NON = Category.CARDINAL, Category.FREE_PAIR, Category.COSTLY_PAIR, Category.NON_CARDINAL
N, S, C = ConflictClass.NON_CARDINAL, ConflictClass.SEMI_CARDINAL, ConflictClass.CARDINAL


def conflict(t: int, a: int, b: int) -> Conflict:
    return Conflict(t, "vertex", ((0, t),), (a, b))


CONFLICTS = [conflict(0, 0, 1), conflict(1, 2, 3), conflict(2, 4, 5), conflict(3, 6, 7), conflict(4, 0, 2)]
CLASSES = [S, C, N, S, C]
WEIGHTS = {(0, 1): 0, (2, 3): 1, (6, 7): 2, (0, 2): 3}  # (4, 5) unknown: weight 0


def test_cardinal_first_takes_the_costliest_cardinal_pair() -> None:
    prioritiser = Prioritiser(adaptive=False)
    assert prioritiser.choose(CONFLICTS, CLASSES, WEIGHTS) == 4  # cardinal, weight 3 beats weight 1
    # Without cardinal conflicts: the semi-cardinal one of the costlier pair, whatever its pair costs.
    assert prioritiser.choose(CONFLICTS, [S, N, N, S, N], WEIGHTS) == 3
    assert prioritiser.choose(CONFLICTS, [N] * 5, {}) == 0  # all equal: the earliest
    prioritiser.learn(10, [10, 10])  # learns nothing
    assert prioritiser.choose(CONFLICTS, CLASSES, WEIGHTS) == 4


def test_adaptive_takes_the_category_whose_splits_raised_f_most() -> None:
    prioritiser = Prioritiser(adaptive=True)
    assert prioritiser.choose(CONFLICTS, CLASSES, WEIGHTS) == 4 and prioritiser.category == CARDINAL
    for _ in range(200):  # cardinal splits that keep both children at their parent's f
        prioritiser.category = CARDINAL
        prioritiser.learn(10, [10, 10])
    assert prioritiser.means[CARDINAL] < prioritiser.means[FREE]
    assert prioritiser.choose(CONFLICTS, CLASSES, WEIGHTS) == 0 and prioritiser.category == FREE
    # A semi-cardinal conflict of a pair with extra cost is its own category.
    assert prioritiser.choose(CONFLICTS[3:4], [S], WEIGHTS) == 0 and prioritiser.category == COSTLY
    assert prioritiser.choose(CONFLICTS[2:3], [N], WEIGHTS) == 0 and prioritiser.category == NON


def test_learn_counts_capped_rises_and_missing_children() -> None:
    prioritiser = Prioritiser(adaptive=True)
    prioritiser.category = FREE
    before = prioritiser.means[FREE]
    prioritiser.learn(10, [11, 100])  # 1 + capped 8
    assert prioritiser.means[FREE] == before + choice.RATE * (1 + choice.GAIN_CAP - before)
    prioritiser.category = NON
    before = prioritiser.means[NON]
    prioritiser.learn(10, [])  # no child had a plan: the split closed the branch
    assert prioritiser.means[NON] == before + choice.RATE * (2 * choice.GAIN_CAP - before)


def test_every_explore_th_choice_takes_the_runner_up() -> None:
    prioritiser = Prioritiser(adaptive=True)
    taken = [prioritiser.choose(CONFLICTS, CLASSES, WEIGHTS) for _ in range(2 * choice.EXPLORE)]
    runner_up = [n for n, i in enumerate(taken, 1) if i != 4]
    assert runner_up == [choice.EXPLORE, 2 * choice.EXPLORE] and taken[choice.EXPLORE - 1] == 0
    # With one category in the node there is nothing else to take.
    lone = Prioritiser(adaptive=True)
    assert {lone.choose(CONFLICTS[1:2], [C], WEIGHTS) for _ in range(2 * choice.EXPLORE)} == {0}
