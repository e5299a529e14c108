"""Spectral clustering on a Euclidean nearest-neighbour graph (scikit-learn's SpectralClustering).

Spectral clustering has no out-of-sample assignment and its cost grows fast with the number of points, so it
is fitted on a random subset of `n_fit` observations and any other observation takes the cluster of its nearest
fitted neighbour. Centroids (the decoded waypoints) are the means of the fitted points of each cluster.
"""

from __future__ import annotations

import warnings

import numpy as np

from cigan.baselines.base import ClusterAbstraction
from cigan.data import Dataset
from cigan.domains import PlanarDomain


class SpectralAbstraction(ClusterAbstraction):
    ENCODES_BY_CENTROID = False  # by the nearest fitted point's label (`nn_`)

    def __init__(self, domain: PlanarDomain, *, n_neighbors: int = 10, n_fit: int = 3000, **kwargs) -> None:
        super().__init__(domain, **kwargs)
        self.n_neighbors = n_neighbors
        """Neighbours per point in the affinity graph."""
        self.n_fit = n_fit
        """Observations the spectral embedding is computed on."""

    def _cluster(self, data: Dataset, rng: np.random.Generator) -> np.ndarray:
        from sklearn.cluster import SpectralClustering  # imported here: scikit-learn costs ~1 s at import
        from sklearn.neighbors import KNeighborsClassifier

        obs = data.observations
        fit_points = obs[rng.choice(len(obs), min(self.n_fit, len(obs)), replace=False)]
        sc = SpectralClustering(n_clusters=self.n_clusters, affinity="nearest_neighbors",
                                n_neighbors=self.n_neighbors, assign_labels="cluster_qr", random_state=self.seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "graph is not fully connected" is expected across walls
            labels = sc.fit_predict(fit_points)
        used = np.unique(labels)  # cluster_qr may leave a label empty; keep ids dense
        labels = np.searchsorted(used, labels)
        self.centroids_ = np.stack([fit_points[labels == c].mean(axis=0) for c in range(len(used))])
        self.nn_ = KNeighborsClassifier(n_neighbors=1).fit(fit_points, labels)
        return self._observation_labels(data)

    def encode(self, obs: np.ndarray) -> np.ndarray:
        return self.nn_.predict(np.asarray(obs, dtype=np.float64))
