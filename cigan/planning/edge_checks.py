"""The hallucinated graph's hops between nodes as the sparse matrix its plan search runs Dijkstra over, with each
hop's margin check (`ImaginedConfig.margin`, made lazily by `cigan.planning.imagined.HallucinatedGraph.plan`)."""

from __future__ import annotations

import copy
from functools import cached_property

import numpy as np
from scipy.sparse import csr_matrix

from cigan.planning.node_pairs import pair_keys

__all__ = ["EdgeChecks"]


class EdgeChecks:
    """The node hops `edges` (e, 2) with their search costs and margin checks; a hop that failed costs infinity."""

    def __init__(self, edges: np.ndarray, cost: np.ndarray, n_nodes: int,
                 saved_margins: np.ndarray | None = None) -> None:
        """`saved_margins`: one bit per edge as saved with the graph (passed or not; packed bits, so up to 7 more),
        or None. Bits of another number of edges are not used."""
        self.edges, self.cost, self.n_nodes = edges, cost, n_nodes
        fits = saved_margins is not None and len(edges) <= len(saved_margins) < len(edges) + 8  # whole bytes
        self.saved = np.where(saved_margins[:len(edges)], 1, -1).astype(np.int8) if fits else None
        """The margin check of every edge as saved with the graph, or None."""
        self.state = np.zeros(len(edges), dtype=np.int8) if self.saved is None else self.saved.copy()
        """Each edge under the margin check: 0 not checked yet, 1 passed, -1 failed (kept across plan calls, so
        the graph searched is always "every hop that passes both checks", whatever was asked before)."""
        self._csr: csr_matrix | None = None  # `matrix`

    def fresh(self) -> "EdgeChecks":
        """The same edges with the margin checks as they were at the start (the saved ones, else none made)."""
        checks = copy.copy(self)
        checks.state = np.zeros_like(self.state) if self.saved is None else self.saved.copy()
        checks._csr = None
        return checks

    def pending(self) -> np.ndarray:
        """The indices in `edges` of the hops whose margin check is not made yet."""
        return np.flatnonzero(self.state == 0)

    def record(self, hops: np.ndarray, passed: np.ndarray) -> None:
        """The margin checks of node hops (indices in `edges`): a failed one is never searched again."""
        self.state[hops[passed]] = 1
        failed = hops[~passed]
        self.state[failed] = -1
        if self._csr is not None:
            self._csr.data[self._sort[2][failed]] = np.inf

    def matrix(self) -> csr_matrix:
        """The (n, n) CSR matrix of the hops, made once; a failed hop costs infinity there (`record`), so that a
        click searches it as it is instead of rebuilding 10⁵-10⁶ edges."""
        if self._csr is None:
            _, order, _ = self._sort
            rows = self.edges[order, 0]
            indptr = np.searchsorted(rows, np.arange(self.n_nodes + 1))
            data = np.where(self.state[order] < 0, np.inf, self.cost[order])
            self._csr = csr_matrix((data, self.edges[order, 1], indptr), shape=(self.n_nodes,) * 2)
        return self._csr

    def index(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The index in `edges` of each hop u → v."""
        keys, order, _ = self._sort
        return order[np.searchsorted(keys, pair_keys(u, v, self.n_nodes))]

    @cached_property
    def _sort(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(sorted keys, order, position): the hops sorted by (from, to) as the CSR matrix holds them, and each
        hop's place in that order."""
        keys = pair_keys(self.edges[:, 0], self.edges[:, 1], self.n_nodes)
        order = np.argsort(keys, kind="stable")
        position = np.empty_like(order)
        position[order] = np.arange(len(order))
        return keys[order], order, position
