"""History carry-over against a dictionary reference."""

import numpy as np

from polysq_cli.kernels.history import carry_history


def sorted_pairs(rng, n, m):
    i = rng.integers(0, n, m)
    j = rng.integers(0, n, m)
    keep = i < j
    pairs = np.unique(np.stack([i[keep], j[keep]], 1), axis=0)
    return pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)


def test_carry_matches_a_dictionary_merge():
    rng = np.random.default_rng(5)
    for trial in range(30):
        oi, oj = sorted_pairs(rng, 40, 300)
        ni, nj = sorted_pairs(rng, 40, 300)
        old = rng.normal(size=(oi.size, 9))
        new = np.full((ni.size, 9), np.nan)
        carried = carry_history(oi, oj, old, ni, nj, new)
        ref = {(a, b): row for a, b, row in zip(oi, oj, old)}
        expect = np.array([ref.get((a, b), np.zeros(9)) for a, b in zip(ni, nj)]).reshape(-1, 9)
        assert np.array_equal(new, expect)
        assert carried == sum((a, b) in ref for a, b in zip(ni, nj))


def test_empty_lists():
    e = np.zeros(0, np.int64)
    new = np.ones((2, 3))
    assert carry_history(e, e, np.zeros((0, 3)), np.array([0, 1]), np.array([1, 2]), new) == 0
    assert np.all(new == 0.0)
    assert carry_history(np.array([0]), np.array([1]), np.ones((1, 3)), e, e,
                         np.zeros((0, 3))) == 0
