"""cigan.arrays: the sorting set operations give numpy's answers."""

from __future__ import annotations

import numpy as np

from cigan.arrays import member_of, sorted_unique


def test_sorted_set_operations_match_numpy():
    rng = np.random.default_rng(0)
    for n in (0, 1, 7, 5000):
        keys = rng.integers(0, 50, size=n)
        assert np.array_equal(sorted_unique(keys), np.unique(keys))
        of = rng.integers(0, 50, size=max(n // 2, 0))
        assert np.array_equal(member_of(keys, of), np.isin(keys, of))
    assert not member_of(np.array([1, 2]), np.array([], dtype=np.int64)).any()
