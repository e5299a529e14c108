"""Where observations sit on the flat map, for data with more than two dimensions. Plain numpy: no viser here.

The built-in domains and 2D recorded data draw an observation at its own (x, y): the map is [-1, 1]², for
recorded data its training box in network units (`cigan.sources.domain.Scaling`). Recorded data with more
dimensions (PointMaze's x, y, vx, vy; a robot's joint angles) has no such plane, so the map is the plane of the
first two principal components of the training observations, scaled into [-1, 1]²: `to_map` projects, and a map
point stands for the training observation projected nearest to it (`from_map`), so a click picks a real
observation and the cluster map colours each pixel by the state of that observation.
"""

from __future__ import annotations

import threading

import numpy as np
from scipy.spatial import cKDTree

from cigan.domains import PlanarDomain

MAX_POINTS = 20_000
"""Training observations the plane is fitted on and clicks snap to (a fixed subset when there are more)."""
FILL = 0.95
"""The projected data fills this share of the half-width of the map."""


class MapProjection:
    """Observations (n, D) ↔ map points (n, 2); the identity where observations are map points already."""

    def __init__(self, domain: PlanarDomain) -> None:
        self.flat = domain.has_oracle or domain.obs_dim <= 2
        if self.flat:
            return
        valid = np.arange(domain.walks.shape[1])[None, :] < domain.lengths[:, None]
        obs = domain.walks[valid]
        if len(obs) > MAX_POINTS:
            obs = obs[np.random.default_rng(0).choice(len(obs), MAX_POINTS, replace=False)]
        self.mean = obs.mean(axis=0)
        _, _, vt = np.linalg.svd(obs - self.mean, full_matrices=False)
        self.axes = vt[:2].T  # (D, 2): the first two principal directions
        xy = (obs - self.mean) @ self.axes
        self.scale = FILL / max(float(np.abs(xy).max()), 1e-9)
        self.points = obs
        self.tree = cKDTree(xy * self.scale)

    def to_map(self, obs: np.ndarray) -> np.ndarray:
        obs = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        return obs[:, :2] if self.flat else (obs - self.mean) @ self.axes * self.scale

    def from_map(self, xy: np.ndarray) -> np.ndarray:
        """The training observations nearest to map points (n, 2) in the plane (identity when flat)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        return xy if self.flat else self.points[self.tree.query(xy)[1]]


_cache: dict[int, tuple[PlanarDomain, MapProjection]] = {}
"""id(domain) → (the domain, kept alive so that its id is not reused, its projection)."""
_lock = threading.Lock()


def projection(domain: PlanarDomain) -> MapProjection:
    """The domain's projection, fitted once per domain object (every tab and map shares it)."""
    with _lock:
        if id(domain) not in _cache:
            _cache[id(domain)] = (domain, MapProjection(domain))
        return _cache[id(domain)][1]
