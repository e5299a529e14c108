"""The transition graph as drawable data: edges with T(s'|s) > ε between abstract states, their strength, and
where each state sits on the map (its centre) — for any `Abstraction` that plans over a `TransitionGraph`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cigan.abstraction import Abstraction
from cigan.planning import TransitionGraph

STRENGTH_BINS = (0.0, 0.2, 0.5)
"""Edges are drawn in three thickness classes: P in (ε, 0.2], (0.2, 0.5], (0.5, 1]."""


@dataclass(frozen=True)
class Edges:
    src: np.ndarray
    dst: np.ndarray
    p: np.ndarray

    def __len__(self) -> int:
        return len(self.p)


def transition_graph(model: Abstraction) -> TransitionGraph | None:
    """The graph over abstract states the model plans on (`Abstraction.transition_graph`), or None."""
    return model.transition_graph()


def is_discrete(model: Abstraction) -> bool:
    return transition_graph(model) is not None


def n_states(model: Abstraction) -> int:
    g = transition_graph(model)
    return g.n_states if g is not None else 0


def extract_edges(transition: np.ndarray, epsilon: float) -> Edges:
    """Directed edges s → s' with transition[s, s'] > ε (no self-loops), strongest last so they draw on top."""
    t = np.asarray(transition, dtype=np.float64)
    mask = t > epsilon
    np.fill_diagonal(mask, False)
    src, dst = np.nonzero(mask)
    p = t[src, dst]
    order = np.argsort(p, kind="stable")
    return Edges(src[order], dst[order], p[order])


def strength_class(p: np.ndarray) -> np.ndarray:
    """0, 1 or 2 for each edge probability (see STRENGTH_BINS)."""
    return np.digitize(np.asarray(p), STRENGTH_BINS[1:], right=True)


def edge_colours(p: np.ndarray) -> np.ndarray:
    """(E, 3) uint8: light grey for weak edges to near-black for P → 1."""
    t = np.clip(np.asarray(p, dtype=np.float64), 0, 1)[:, None]
    light, dark = np.array([170, 170, 180]), np.array([20, 20, 40])
    return ((1 - t) * light + t * dark).round().astype(np.uint8)


def state_centres(model: Abstraction, obs: np.ndarray) -> np.ndarray:
    """(K, obs_dim) where each abstract state sits: the centroids of a cluster baseline, the state means of a
    Causal InfoGAN, else the mean of the observations (`obs`) it encodes; NaN rows for empty states."""
    k = n_states(model)
    centres = model.state_centres()
    if centres is not None and len(centres) == k:
        return np.asarray(centres, dtype=np.float64)
    obs = np.asarray(obs, dtype=np.float64)
    labels = np.asarray(model.encode(obs)).astype(int)
    sums = np.zeros((k, obs.shape[1]))
    np.add.at(sums, labels, obs)
    counts = np.bincount(labels, minlength=k)[:, None]
    return np.divide(sums, counts, out=np.full_like(sums, np.nan), where=counts > 0)


def segments(points: np.ndarray, edges: Edges) -> tuple[np.ndarray, np.ndarray]:
    """(E', 2, 3) segments between node positions (K, 3), and the kept edge indices (edges with a NaN end dropped)."""
    pts = np.asarray(points, dtype=np.float64)
    seg = np.stack([pts[edges.src], pts[edges.dst]], axis=1)
    keep = np.flatnonzero(np.isfinite(seg).all(axis=(1, 2)))
    return seg[keep], keep
