"""Which hops the hallucinated graph (`cigan.planning.imagined`) asks the critic about: for each point its nearest
nodes within the hop radius, and a wider look from the points left with few accepted hops. Geometry only: the
verdicts come from `cigan.planning.hop_judge.HopJudge`."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import cKDTree

from cigan.arrays import member_of, sorted_unique

if TYPE_CHECKING:
    from cigan.planning.imagined import ImaginedConfig

__all__ = ["NodePairs", "pair_keys"]


def pair_keys(i, j, n: int) -> np.ndarray:
    """One int64 per pair (i, j), j one of `n` node indices: sorted keys are the pairs sorted by (i, j)."""
    return np.asarray(i, dtype=np.int64) * n + j


class NodePairs:
    """(point index, node index) pairs near each other, over a KD tree of the nodes' x, y."""

    def __init__(self, nodes: np.ndarray, radius: float, config: ImaginedConfig) -> None:
        """`radius`: the link radius in data units (the critic's hop radius × `config.radius`)."""
        self.nodes, self.radius, self.config = nodes, radius, config
        self.tree = cKDTree(nodes[:, :2])

    def near(self, points: np.ndarray, exclude_self: bool = False, wide: bool = False) -> np.ndarray:
        """(point index, node index) pairs: each point's `neighbours` nearest nodes within the radius (`wide`:
        `sparse_neighbours` within `sparse_radius`)."""
        cfg = self.config
        k = (cfg.sparse_neighbours if wide else cfg.neighbours) + int(exclude_self)
        radius = self.radius * cfg.sparse_radius / cfg.radius if wide else self.radius
        dist, idx = self.tree.query(points[:, :2], k=min(k, len(self.nodes)), distance_upper_bound=radius)
        p = np.broadcast_to(np.arange(len(points))[:, None], idx.shape)
        keep = np.isfinite(dist) & ((p != idx) if exclude_self else True)
        return np.stack([p[keep], idx[keep]], 1)

    def second_look(self, points: np.ndarray, tried: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """(point index, node index) pairs of the wider look (`sparse_neighbours` within `sparse_radius`) from the
        points with fewer than `sparse_degree` accepted hops among the `tried` pairs, less the pairs tried."""
        if self.config.sparse_degree <= 0:
            return np.zeros((0, 2), dtype=np.int64)
        sparse = np.flatnonzero(np.bincount(tried[ok, 0], minlength=len(points)) < self.config.sparse_degree)
        more = self.near(points[sparse], wide=True)
        more[:, 0] = sparse[more[:, 0]]
        return more[~self.among(more, tried)]

    def node_pairs(self) -> np.ndarray:
        """The first look's candidate hops between nodes: each node's near nodes, both ways, each pair once,
        sorted."""
        return self.both_ways(self.near(self.nodes, exclude_self=True))

    def wider_node_pairs(self, pairs: np.ndarray, ok: np.ndarray) -> np.ndarray:
        """The second look's candidate hops between nodes (`second_look` from the nodes left with few accepted
        hops among `pairs`), both ways, less `pairs`: a pair found from both ends is judged once."""
        more = self.second_look(self.nodes, pairs, ok)
        more = self.both_ways(more[more[:, 0] != more[:, 1]])
        return more[~self.among(more, pairs)]

    def among(self, pairs: np.ndarray, of: np.ndarray) -> np.ndarray:
        """Whether each (i, j) of `pairs` is one of `of`."""
        n = len(self.nodes)
        return member_of(pair_keys(pairs[:, 0], pairs[:, 1], n), pair_keys(of[:, 0], of[:, 1], n))

    def both_ways(self, pairs: np.ndarray) -> np.ndarray:
        """The (i, j) node pairs and their reverses, each once, sorted (as np.unique(axis=0) gives them, through
        one int64 key per pair: several times faster on 10⁶ pairs)."""
        n = len(self.nodes)
        keys = sorted_unique(np.concatenate([pair_keys(pairs[:, 0], pairs[:, 1], n),
                                             pair_keys(pairs[:, 1], pairs[:, 0], n)]))
        return np.stack([keys // n, keys % n], 1).astype(pairs.dtype)
