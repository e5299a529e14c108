"""Set operations on 1-D integer arrays by sorting, for the hot paths.

numpy 2.4's np.unique and np.isin on integers go through a hash table: 0.51 s and 0.45 s on 6·10⁵ pair keys on
this 2-core machine, against 0.01 s for a sort and 0.13 s for a binary search. In the hallucinated graph's load
(`cigan.planning.node_pairs`) they were 1.6 of the 1.8 s a shipped model's saved graph took, the wait of an
explorer tab's first click (`python benchmarks/explorer_launch.py`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["member_of", "sorted_unique"]


def sorted_unique(keys: np.ndarray) -> np.ndarray:
    """np.unique(keys) for a 1-D array (sorted, each value once), by a sort."""
    s = np.sort(np.asarray(keys).ravel())
    return s[np.concatenate([[True], s[1:] != s[:-1]])] if len(s) else s


def member_of(keys: np.ndarray, of: np.ndarray) -> np.ndarray:
    """np.isin(keys, of) for 1-D arrays, by a binary search over `of` sorted."""
    keys = np.asarray(keys)
    if len(of) == 0:
        return np.zeros(keys.shape, dtype=bool)
    ref = np.sort(np.asarray(of).ravel())
    at = np.minimum(np.searchsorted(ref, keys), len(ref) - 1)
    return ref[at] == keys
