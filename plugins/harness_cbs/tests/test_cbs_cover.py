"""The high-level heuristics' vertex covers against exhaustive enumeration."""

from __future__ import annotations

import itertools
import random

import pytest

from harness_cbs import cover


def exhaustive(weights: dict[tuple[int, int], int], n: int) -> int:
    top = max(weights.values())
    covers = (x for x in itertools.product(range(top + 1), repeat=n))
    return min(sum(x) for x in covers if all(x[u] + x[v] >= w for (u, v), w in weights.items()))


def random_graph(seed: int, n: int, top: int) -> dict[tuple[int, int], int]:
    rng = random.Random(seed)
    return {(u, v): rng.randrange(1, top + 1) for u, v in itertools.combinations(range(n), 2) if rng.random() < 0.5}


@pytest.mark.parametrize("seed", range(60))
def test_weighted_cover_is_the_least_total(seed: int) -> None:
    n = 2 + seed % 6
    weights = random_graph(seed, n, 3)
    if weights:
        assert cover.weighted_cover(weights) == exhaustive(weights, n)


@pytest.mark.parametrize("seed", range(20))
def test_unit_weights_give_the_minimum_vertex_cover(seed: int) -> None:
    n = 2 + seed % 7
    weights = random_graph(seed, n, 1)
    if weights:
        assert cover.vertex_cover(sorted(weights)) == exhaustive(weights, n)


def test_a_component_too_big_to_search_still_gets_a_lower_bound(monkeypatch: pytest.MonkeyPatch) -> None:
    weights = random_graph(7, 7, 3)
    exact = cover.weighted_cover(weights)
    monkeypatch.setattr(cover, "BUDGET", 1)
    bound = cover.weighted_cover(weights)
    assert 0 < bound < exact  # admissible, and indeed the fallback (weaker) was taken


def test_memo_gives_the_same_covers_and_is_read(monkeypatch: pytest.MonkeyPatch) -> None:
    memo: dict[frozenset[tuple[int, int, int]], int] = {}
    graphs = [random_graph(seed, 2 + seed % 6, 3) for seed in range(40)]
    for weights in graphs + graphs:  # the second pass reads every component from the memo
        if weights:
            assert cover.weighted_cover(weights, memo) == cover.weighted_cover(weights)
    assert memo and all(len({u for u, _, _ in key} | {v for _, v, _ in key}) > 2 for key in memo)
    triangle = {(0, 1): 1, (1, 2): 1, (0, 2): 1}
    poisoned = {frozenset((u, v, w) for (u, v), w in triangle.items()): 7}
    assert cover.weighted_cover(triangle, poisoned) == 7 and cover.weighted_cover(triangle) == 2
    monkeypatch.setattr(cover, "MEMO_SIZE", 1)
    cover.weighted_cover({(5, 6): 1, (6, 7): 1}, poisoned)  # full: starts afresh
    assert list(poisoned.values()) == [1]
