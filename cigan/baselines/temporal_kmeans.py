"""Temporal K-means (Baram et al. 2016, spatio-temporal clustering): K-means in which the distance between
two observations is the Euclidean distance summed over a window of consecutive observations around each.

Each observation o_t of a trajectory is embedded as the window (o_{t-w}, …, o_{t+w}) (clamped at the ends of
the trajectory), so two points are close only if the walks through them are close too. Training observations
take their cluster from their window; a lone observation (a start or goal) has no window, so it goes to the
cluster whose centre frame — the middle of the window centroid, which is the decoded waypoint — is nearest.
"""

from __future__ import annotations

import numpy as np

from cigan.baselines.base import ClusterAbstraction
from cigan.data import Dataset
from cigan.domains import PlanarDomain


class TemporalKMeansAbstraction(ClusterAbstraction):
    def __init__(self, domain: PlanarDomain, *, window: int = 2, **kwargs) -> None:
        super().__init__(domain, **kwargs)
        self.window = window
        """Half-width w of the window: 2w + 1 consecutive observations."""

    def with_routes(self, data: Dataset) -> "TemporalKMeansAbstraction":
        """Decoding by routes: the training observations are labelled by their windows, which the fitted model
        does not keep, so this fits again with decoder="routes" (the same seed and data: the same centroids)."""
        if self.routes_ is not None:
            return self.with_params(decoder="routes")
        return type(self)(self.domain, **{**self.get_params(), "decoder": "routes"}).fit(data)

    def _windows(self, trajectories: np.ndarray) -> np.ndarray:
        n, length, d = trajectories.shape
        offsets = np.arange(-self.window, self.window + 1)
        t = np.clip(np.arange(length)[:, None] + offsets[None, :], 0, length - 1)  # (T, 2w+1)
        return trajectories[:, t, :].reshape(n, length, -1) / np.sqrt(len(offsets))

    def _cluster(self, data: Dataset, rng: np.random.Generator) -> np.ndarray:
        windows = self._windows(data.trajectories)  # (N, T, (2w+1)·d)
        flat = windows.reshape(-1, windows.shape[-1])
        from sklearn.cluster import KMeans  # imported here: scikit-learn costs ~1 s, a loaded fit needs none

        km = KMeans(n_clusters=self.n_clusters, n_init=1, random_state=self.seed)
        km.fit(self._subsample(flat, rng))
        d = data.trajectories.shape[-1]
        centre = km.cluster_centers_.reshape(self.n_clusters, 2 * self.window + 1, d)[:, self.window]
        self.centroids_ = centre * np.sqrt(2 * self.window + 1)
        return km.predict(flat).reshape(windows.shape[:2])  # training observations: the cluster of their window
