"""What the clustering baselines share (paper §6.1): cluster observations by Euclidean distance, count
cluster transitions on the training pairs, plan by Dijkstra over the cluster graph, and decode a plan as the
sequence of cluster centroids between the real start and goal (decoder "centroids", the paper's) or through
the real observations of each cluster (decoder "routes", `cigan.planning.routes`, as Causal InfoGAN's data
protocol does).
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from cigan.abstraction import Abstraction
from cigan.data import Dataset
from cigan.domains import PlanarDomain
from cigan.errors import CiganError
from cigan.names import CLUSTER_DECODERS as DECODERS
from cigan.planning import TransitionGraph
from cigan.planning.routes import ROUTE_RADIUS, RoutesDecoder


class ClusterAbstraction(Abstraction):
    """Base class: subclasses implement `_cluster`, which sets `centroids_` and returns the cluster of every
    training observation."""

    def __init__(self, domain: PlanarDomain, *, n_clusters: int = 64, epsilon: float = 0.05, seed: int = 0,
                 max_fit_points: int = 20000, count_self: bool = False, decoder: str = "centroids",
                 route_radius: float = ROUTE_RADIUS) -> None:
        self.domain = domain
        self.n_clusters = n_clusters
        self.epsilon = epsilon
        self.seed = seed
        self.max_fit_points = max_fit_points
        """Clusters are fitted on a random subset of this many observations (all pairs are still counted)."""
        self.count_self = count_self
        """Count pairs that stay in one cluster as transitions (see `TransitionGraph.from_labels`)."""
        self.decoder = decoder
        """"centroids": the centroids of the planned clusters; "routes": real observations (RoutesDecoder)."""
        self.route_radius = route_radius
        """Decoder "routes": links between observations closer than this."""

    @abstractmethod
    def _cluster(self, data: Dataset, rng: np.random.Generator) -> np.ndarray:
        """Fit the clustering; set `centroids_`; return the cluster of every training observation, (N, T)."""

    def fit(self, data: Dataset) -> "ClusterAbstraction":
        if self.decoder not in DECODERS:
            raise CiganError(f"decoder must be one of {', '.join(DECODERS)}, got {self.decoder!r}")
        rng = np.random.default_rng(self.seed)
        labels = self._cluster(data, rng)
        i, t, t_next = data.index.T
        lab, lab_next = labels[i, t], labels[i, t_next]
        self.graph_ = TransitionGraph.from_labels(lab, lab_next, len(self.centroids_), self.epsilon,
                                                 count_self=self.count_self)
        self.routes_ = None
        if self.decoder == "routes":
            self.routes_ = RoutesDecoder.from_walks(labels, data.trajectories, len(self.centroids_),
                                                    self.route_radius, pairs=(data.o, data.o_next, lab, lab_next),
                                                    missing=self._centroid)
        return self

    def encode(self, obs: np.ndarray) -> np.ndarray:
        """Nearest centroid (Euclidean), as |o|² - 2 o·c + |c|² so that the work is one matrix product."""
        obs = np.asarray(obs, dtype=np.float64)
        c = self.centroids_
        return ((c * c).sum(axis=1)[None, :] - 2.0 * obs @ c.T).argmin(axis=1)

    def plan(self, s_start: np.ndarray, s_goal: np.ndarray) -> list[list[int] | None]:
        return self.graph_.shortest_paths(s_start, s_goal)

    def decode(self, paths, starts, goals):
        if self.decoder == "routes":
            return self.routes_.decode(paths, starts, goals)
        return [None if p is None else np.concatenate([starts[i:i + 1], self.centroids_[p], goals[i:i + 1]])
                for i, p in enumerate(paths)]

    def _centroid(self, state: int) -> np.ndarray:
        """Decoder "routes": where a cluster without training observations is decoded (its centroid)."""
        return self.centroids_[state]

    def _observation_labels(self, data: Dataset) -> np.ndarray:
        """`encode` of every training observation, (N, T)."""
        return self.encode(data.observations).reshape(data.trajectories.shape[:2])

    def _subsample(self, x: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return x if len(x) <= self.max_fit_points else x[rng.choice(len(x), self.max_fit_points, replace=False)]
