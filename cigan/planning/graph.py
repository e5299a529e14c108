"""Discrete planning (paper §4.3): Dijkstra over abstract states with edges where T(s'|s) > ε.

Edge weights are -log T(s'|s), so Dijkstra returns the maximum-probability path, not the fewest hops (as in
the authors' code). -log p is ≥ 0 but scipy's csgraph treats an explicit 0 as "no edge", so weights are clipped
at a tiny positive value instead of at 0. An unreachable goal state gives `None` ("no plan").
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

MIN_WEIGHT = 1e-9


class TransitionGraph:
    """A row-stochastic transition matrix over K abstract states and the planning graph it induces."""

    def __init__(self, transition: np.ndarray, epsilon: float = 0.05) -> None:
        transition = np.asarray(transition, dtype=np.float64)
        if transition.ndim != 2 or transition.shape[0] != transition.shape[1]:
            raise ValueError(f"transition matrix must be square, got shape {transition.shape}")
        self.transition = transition
        self.epsilon = epsilon
        edges = transition > epsilon
        np.fill_diagonal(edges, False)
        with np.errstate(divide="ignore"):
            weights = np.maximum(-np.log(transition), MIN_WEIGHT)
        self.edges = edges
        self._graph = csr_matrix(np.where(edges, weights, 0.0))

    @classmethod
    def from_labels(cls, labels: np.ndarray, labels_next: np.ndarray, n_states: int, epsilon: float = 0.05,
                    *, count_self: bool = False) -> "TransitionGraph":
        """P(s'|s) from counts of abstract-state transitions on the training pairs (rows without data stay 0).

        With `count_self=False` pairs that stay in one state are not counted, so P(s'|s) is the probability of
        moving to s' given that the walk leaves s. Dijkstra never uses self-loops, and counting them makes ε mean
        different things for large and small states (a large state keeps most pairs inside itself).
        """
        counts = np.zeros((n_states, n_states))
        np.add.at(counts, (np.asarray(labels), np.asarray(labels_next)), 1.0)
        return cls.from_counts(counts, epsilon, count_self=count_self)

    @classmethod
    def from_counts(cls, counts: np.ndarray, epsilon: float = 0.05, *, count_self: bool = False
                    ) -> "TransitionGraph":
        """P(s'|s) from (S, S) counts of transitions s → s' (rows without data stay 0); the diagonal (pairs that
        stay in one state) is dropped unless `count_self` (see `from_labels`)."""
        counts = np.array(counts, dtype=np.float64)
        if not count_self:
            np.fill_diagonal(counts, 0.0)
        rows = counts.sum(axis=1, keepdims=True)
        return cls(np.divide(counts, rows, out=np.zeros_like(counts), where=rows > 0), epsilon)

    @property
    def n_states(self) -> int:
        return self.transition.shape[0]

    def shortest_paths(self, sources: np.ndarray, targets: np.ndarray) -> list[list[int] | None]:
        """Maximum-probability state paths source_i → target_i (inclusive), or None when unreachable.

        One Dijkstra run per distinct source state, all in one scipy call.
        """
        sources, targets = np.asarray(sources, dtype=int), np.asarray(targets, dtype=int)
        uniq, inv = np.unique(sources, return_inverse=True)
        if len(uniq) == 0:
            return []
        _, pred = dijkstra(self._graph, directed=True, indices=uniq, return_predecessors=True)
        paths: list[list[int] | None] = []
        for row, t, s in zip(inv, targets, sources):
            if s == t:
                paths.append([int(s)])
                continue
            if pred[row, t] < 0:
                paths.append(None)
                continue
            path = [int(t)]
            while path[-1] != s:
                path.append(int(pred[row, path[-1]]))
            paths.append(path[::-1])
        return paths
