"""K-means abstraction: clusters of observations by Euclidean distance (scikit-learn's KMeans, k-means++)."""

from __future__ import annotations

import numpy as np

from cigan.baselines.base import ClusterAbstraction
from cigan.data import Dataset


class KMeansAbstraction(ClusterAbstraction):
    def _cluster(self, data: Dataset, rng: np.random.Generator) -> np.ndarray:
        from sklearn.cluster import KMeans  # imported here: scikit-learn costs ~1 s, a loaded fit needs none

        km = KMeans(n_clusters=self.n_clusters, n_init=1, random_state=self.seed)
        km.fit(self._subsample(data.observations, rng))
        self.centroids_ = km.cluster_centers_.astype(np.float64)
        return self._observation_labels(data)
