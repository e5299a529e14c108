"""Ground-truth shortest paths among rectangular walls and disc obstacles: a visibility graph.

A shortest path in the plane among polygonal obstacles bends only at obstacle corners, so Dijkstra over the
graph of mutually visible corners (plus the two query points) gives the exact geodesic distance. Corners are
pushed diagonally outward by `margin` so that edges between them stay clear of the closed rectangles; a disc
is replaced, for the graph's nodes only, by the vertices of a circumscribed polygon (its visibility is still
tested against the exact disc). Both approximations lengthen paths by at most ~1e-4 (margin) and
r·(1/cos(π/n) − 1) ≈ 0.5% of a disc's radius for n = 32 sides. Unreachable pairs get distance `inf`.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import shortest_path

from cigan.geometry import in_box, points_in_discs, points_in_rects, segments_hit_discs, segments_hit_rects


class VisibilityGraph:
    """Exact geodesic distances inside [-1, 1]² minus closed rectangles and discs."""

    def __init__(self, rects: np.ndarray, discs: np.ndarray | None = None, *, margin: float = 1e-5,
                 disc_sides: int = 32) -> None:
        self.rects = np.asarray(rects, dtype=np.float64).reshape(-1, 4)
        self.discs = np.zeros((0, 3)) if discs is None else np.asarray(discs, dtype=np.float64).reshape(-1, 3)
        corners = [
            np.stack([self.rects[:, i] + sx * margin, self.rects[:, j] + sy * margin], axis=1)
            for i, sx in ((0, -1), (1, 1))
            for j, sy in ((2, -1), (3, 1))
        ]
        angles = 2 * np.pi * (np.arange(disc_sides) + 0.5) / disc_sides
        ring = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        polys = [d[:2] + ring * (d[2] / np.cos(np.pi / disc_sides) * (1 + 1e-4) + margin) for d in self.discs]
        nodes = np.concatenate(corners + polys, axis=0) if corners or polys else np.zeros((0, 2))
        self.nodes = nodes[self.is_free(nodes)]
        n = len(self.nodes)
        ii, jj = np.triu_indices(n, k=1)
        vis = self.visible(self.nodes[ii], self.nodes[jj])
        weights = np.full((n, n), np.inf)
        dist = np.linalg.norm(self.nodes[ii] - self.nodes[jj], axis=1)
        weights[ii[vis], jj[vis]] = dist[vis]
        weights[jj[vis], ii[vis]] = dist[vis]
        # Dense csgraph input reads 0 as "no edge"; distances between distinct nodes are > 0.
        self.node_dist = shortest_path(np.where(np.isinf(weights), 0, weights), method="D", directed=False) \
            if n else np.zeros((0, 0))

    def is_free(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        free = in_box(p)
        if len(self.rects):
            free &= ~points_in_rects(p, self.rects).any(axis=1)
        if len(self.discs):
            free &= ~points_in_discs(p, self.discs[:, :2], self.discs[:, 2]).any(axis=1)
        return free

    def visible(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Paired test: the segment a_i–b_i stays in free space. The map is convex, so only walls matter."""
        ok = np.ones(len(a), dtype=bool)
        if len(self.rects):
            ok &= ~segments_hit_rects(a, b, self.rects).any(axis=1)
        if len(self.discs):
            ok &= ~segments_hit_discs(a, b, self.discs[:, :2], self.discs[:, 2]).any(axis=1)
        return ok

    def _straight_to_nodes(self, p: np.ndarray) -> np.ndarray:
        """(P, C): straight-line distance from each point to each node it sees, inf for the others."""
        n = len(self.nodes)
        a, b = np.repeat(p, n, axis=0), np.tile(self.nodes, (len(p), 1))
        return np.where(self.visible(a, b), np.linalg.norm(a - b, axis=1), np.inf).reshape(len(p), n)

    def _to_nodes(self, p: np.ndarray) -> np.ndarray:
        """(P, C): geodesic distance from each point to every node, through visible nodes."""
        out = np.full((len(p), len(self.nodes)), np.inf)
        for lo in range(0, len(p), 256):  # chunks bound the (P, C, C) temporary
            first = self._straight_to_nodes(p[lo:lo + 256])
            out[lo:lo + 256] = (first[:, :, None] + self.node_dist[None]).min(axis=1)
        return out

    def distance(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """Paired geodesic distances (P,) between p_i and q_i; inf where q_i cannot be reached from p_i."""
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        q = np.asarray(q, dtype=np.float64).reshape(-1, 2)
        direct = np.where(self.visible(p, q), np.linalg.norm(p - q, axis=1), np.inf)
        if len(self.nodes) == 0:
            return direct
        return np.minimum(direct, (self._to_nodes(p) + self._straight_to_nodes(q)).min(axis=1))

    def distance_matrix(self, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        """All-pairs geodesic distances (P, Q)."""
        p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
        q = np.asarray(q, dtype=np.float64).reshape(-1, 2)
        pa, qb = np.repeat(p, len(q), axis=0), np.tile(q, (len(p), 1))
        direct = np.where(self.visible(pa, qb), np.linalg.norm(pa - qb, axis=1), np.inf).reshape(len(p), len(q))
        if len(self.nodes) == 0:
            return direct
        via, last = self._to_nodes(p), self._straight_to_nodes(q)
        return np.minimum(direct, (via[:, None, :] + last[None, :, :]).min(axis=2))
