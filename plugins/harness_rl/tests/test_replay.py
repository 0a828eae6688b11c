"""Prioritised replay: the sum tree against a cumulative-sum search and
against a brute-force proportional sampler (chi-square on a fixed seed), the
importance-sampling weights against Schaul et al.'s formula, new transitions
at the largest priority, the ring overwriting the oldest, and a restored
buffer sampling as the original does."""

from __future__ import annotations

import numpy as np
import pytest

from harness_rl.replay import PrioritizedReplay, SumTree

#: The 99.9 % quantile of the chi-square distribution with 19 degrees of freedom.
CHI2_19_999 = 43.82


def filled(priorities: np.ndarray, alpha: float = 0.6) -> PrioritizedReplay:
    """A buffer holding one transition per priority, each with its TD error set to that priority."""
    replay = PrioritizedReplay(len(priorities), alpha=alpha, epsilon=0.0)
    for index in range(len(priorities)):
        replay.add({"index": np.int64(index)})
    replay.update_priorities(np.arange(len(priorities)), priorities)
    return replay


def test_sum_tree_finds_what_a_cumulative_sum_search_finds() -> None:
    rng = np.random.default_rng(3)
    priorities = rng.uniform(0.0, 5.0, size=13)  # not a power of two: padded leaves stay empty
    priorities[4] = 0.0  # an empty slot is never found
    tree = SumTree(13)
    tree.update(np.arange(13), priorities)
    assert tree.total == pytest.approx(priorities.sum())
    masses = rng.uniform(0.0, priorities.sum(), size=2_000)
    expected = np.searchsorted(np.cumsum(priorities), masses, side="right")
    assert np.array_equal(tree.find(masses), expected)
    assert 4 not in tree.find(masses)


def test_sum_tree_total_follows_updates() -> None:
    tree = SumTree(5)
    tree.update(np.array([0, 1, 2]), np.array([1.0, 2.0, 3.0]))
    tree.update(np.array([1]), np.array([0.5]))
    assert tree.total == pytest.approx(4.5)
    with pytest.raises(IndexError):
        tree.update(np.array([5]), np.array([1.0]))
    with pytest.raises(ValueError, match="non-negative"):
        tree.update(np.array([0]), np.array([-1.0]))


def test_sampling_frequencies_match_a_brute_force_proportional_sampler() -> None:
    alpha = 0.6
    priorities = np.random.default_rng(7).uniform(0.05, 4.0, size=20)
    replay = filled(priorities, alpha)
    rng = np.random.default_rng(11)
    draws = 40_000
    counts = np.zeros(20)
    for _ in range(draws // 40):
        batch, slots, _ = replay.sample(40, rng, beta=0.4)
        assert np.array_equal(batch["index"], slots)
        np.add.at(counts, slots, 1)
    # The brute-force sampler's probabilities: p_i ** alpha / sum_k p_k ** alpha.
    expected = priorities**alpha / (priorities**alpha).sum() * draws
    chi_square = ((counts - expected) ** 2 / expected).sum()
    assert chi_square < CHI2_19_999, (chi_square, counts, expected)
    # And the sampler is not uniform: the likeliest transition is drawn far more than the least likely.
    assert counts[np.argmax(priorities)] > 2 * counts[np.argmin(priorities)]


def test_importance_weights_follow_the_formula() -> None:
    priorities = np.array([1.0, 4.0, 0.25, 2.0])
    alpha, beta = 0.5, 0.7
    replay = filled(priorities, alpha)
    probability = priorities**alpha / (priorities**alpha).sum()
    n = len(priorities)
    raw = (n * probability) ** -beta
    slots = np.array([1, 2, 3, 0, 1])
    expected = raw[slots] / raw.max()  # normalised by the largest weight any stored transition gets
    assert np.allclose(replay.weights(slots, beta), expected)
    assert replay.weights(np.array([2]), beta)[0] == pytest.approx(1.0)  # the least probable one
    assert np.allclose(replay.weights(slots, 0.0), 1.0)  # beta 0: no correction


def test_new_transitions_get_the_largest_priority_and_the_ring_overwrites_the_oldest() -> None:
    replay = PrioritizedReplay(3, alpha=1.0, epsilon=0.0)
    for index in range(3):
        replay.add({"index": np.int64(index)})
    replay.update_priorities(np.array([0, 1, 2]), np.array([0.5, 3.0, 1.0]))
    replay.add({"index": np.int64(3)})  # over slot 0, at the largest priority seen: 3.0
    assert len(replay) == 3
    assert replay.fields["index"].tolist() == [3, 1, 2]
    assert np.allclose(replay.probabilities(), np.array([3.0, 3.0, 1.0]) / 7.0)


def test_a_restored_buffer_samples_like_the_original() -> None:
    replay = filled(np.array([0.3, 1.5, 2.0, 0.7, 1.1]))
    copy = PrioritizedReplay(5, alpha=0.6, epsilon=0.0)
    copy.restore(replay.state())
    first = replay.sample(8, np.random.default_rng(5), beta=0.5)
    second = copy.sample(8, np.random.default_rng(5), beta=0.5)
    assert np.array_equal(first[1], second[1]) and np.array_equal(first[2], second[2])
    assert np.array_equal(first[0]["index"], second[0]["index"])
