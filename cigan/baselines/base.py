"""What the clustering baselines share (paper §6.1): cluster observations by Euclidean distance, count
cluster transitions on the training pairs, plan by Dijkstra over the cluster graph, and decode a plan as the
sequence of cluster centroids between the real start and goal (decoder "centroids", the paper's) or through
the real observations of each cluster (decoder "routes", `cigan.planning.routes`, as Causal InfoGAN's data
protocol does).

Fitted state: the centroids and the transition matrix (`fitted_state`); a baseline that encodes by the nearest
centroid (K-means, temporal K-means) is rebuilt from them alone (`from_fitted_state`).
"""

from __future__ import annotations

from abc import abstractmethod
from typing import ClassVar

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

    PLAN_PARAMS: ClassVar[tuple[str, ...]] = ("epsilon", "decoder", "route_radius")
    FAMILY = "cluster"
    ENCODES_BY_CENTROID: ClassVar[bool] = True
    """`encode` is the nearest centroid, so the centroids and the graph are the whole fit (`fitted_state`)."""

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
        self._check_decoder(self.decoder)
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

    @staticmethod
    def _check_decoder(decoder: str) -> None:
        if decoder not in DECODERS:
            raise CiganError(f"decoder must be one of {', '.join(DECODERS)}, got {decoder!r}")

    def _replan(self, params: dict) -> "ClusterAbstraction":
        """The same centroids and counts; ε rebuilds the graph's edges, `route_radius` the routes decoder's links.
        Decoding by routes needs the routes decoder's tables, which only a fit with decoder="routes" (or
        `with_routes`) builds."""
        self._check_decoder(params["decoder"])
        if params["decoder"] == "routes" and self.routes_ is None:
            raise CiganError('decoder="routes" needs the routes through the training walks, which this fit did not '
                             'build: use with_routes(data), or fit with decoder="routes"')
        new = super()._replan(params)
        if new.epsilon != self.graph_.epsilon:
            new.graph_ = TransitionGraph(self.graph_.transition, new.epsilon)
        if self.routes_ is not None and new.route_radius != self.route_radius:  # else shared, with its caches
            new.routes_ = RoutesDecoder(self.routes_.tables, new.route_radius, missing=new._centroid)
        return new

    def with_routes(self, data: Dataset) -> "ClusterAbstraction":
        """This fit decoding by routes through `data`'s walks (the data it was fitted on), as `fit` with
        decoder="routes" builds them: the training observations labelled by `encode`."""
        if self.routes_ is not None:
            return self.with_params(decoder="routes")
        new = super()._replan({**self.get_params(), "decoder": "routes"})
        labels = self._observation_labels(data)
        i, t, t_next = data.index.T
        new.routes_ = RoutesDecoder.from_walks(labels, data.trajectories, len(self.centroids_), self.route_radius,
                                               pairs=(data.o, data.o_next, labels[i, t], labels[i, t_next]),
                                               missing=new._centroid)
        return new

    # ------------------------------------------------------------------ capabilities
    def transition_graph(self) -> TransitionGraph:
        return self.graph_

    def state_centres(self) -> np.ndarray:
        return self.centroids_

    def embedding(self, obs: np.ndarray) -> np.ndarray:
        """Soft cluster memberships (n, K): a Gaussian kernel on the distance to each centroid, its width the
        median distance to the nearest one."""
        obs = np.asarray(obs, dtype=np.float64)
        d2 = ((obs[:, None, :] - np.asarray(self.centroids_)[None, :, :obs.shape[1]]) ** 2).sum(-1)
        sigma2 = max(float(np.median(d2.min(axis=1))), 1e-6)
        w = np.exp(-(d2 - d2.min(axis=1, keepdims=True)) / (2 * sigma2))
        return w / w.sum(axis=1, keepdims=True)

    def fitted_state(self) -> dict[str, np.ndarray] | None:
        """{"centroids", "transition", "epsilon"}; None for a baseline that encodes otherwise (spectral) or
        decodes by routes (their tables are not kept)."""
        if not self.ENCODES_BY_CENTROID or self.routes_ is not None:
            return None
        return {"centroids": self.centroids_, "transition": self.graph_.transition,
                "epsilon": np.float64(self.graph_.epsilon)}

    @classmethod
    def from_fitted_state(cls, domain: PlanarDomain, arrays: dict[str, np.ndarray], **params) -> "ClusterAbstraction":
        if not cls.ENCODES_BY_CENTROID:
            raise CiganError(f"{cls.__name__} encodes by more than its centroids: it cannot be rebuilt from them")
        model = cls(domain, **params)
        model.centroids_ = np.asarray(arrays["centroids"]).astype(np.float64)
        model.graph_ = TransitionGraph(arrays["transition"], float(arrays["epsilon"]))
        model.routes_ = None
        return model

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
