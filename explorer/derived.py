"""What the views draw for a fitted model, computed once per (domain, method) and shared by all tabs:
the cluster map of each key layer, the latent view, the state centres and a sample of the training data."""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from cigan.abstraction import Abstraction
from cigan.domains import PlanarDomain
from explorer.colouring import cluster_raster
from explorer.graph import n_states, state_centres
from explorer.latent import LatentView, latent_view
from explorer.layout import MapLayout

RASTER = 160
"""Cluster-map resolution (cells per side); 160² encodes in ~50 ms for k = 256."""
DATA_POINTS = 3000
"""Training observations shown in the data cloud and the latent view."""


@dataclass
class ModelViews:
    model: Abstraction
    n_states: int
    cluster_images: list[np.ndarray]
    """One (RASTER, RASTER, 3) image per key layer."""
    latent: LatentView
    centres: np.ndarray
    """(K, obs_dim) map position of each abstract state."""


def sample_data(observations: np.ndarray, n: int = DATA_POINTS, seed: int = 0) -> np.ndarray:
    if len(observations) <= n:
        return observations
    return observations[np.random.default_rng(seed).choice(len(observations), n, replace=False)]


def model_views(domain: PlanarDomain, model: Abstraction, data_obs: np.ndarray) -> ModelViews:
    layout = MapLayout(domain)
    k = n_states(model)
    images = [cluster_raster(domain, model, layer.key, RASTER, k or None) for layer in layout.layers]
    sample = sample_data(data_obs)
    lv = latent_view(model, sample, max_points=len(sample))
    centres = state_centres(model, sample) if k else np.zeros((0, domain.obs_dim))
    return ModelViews(model, k, images, lv, centres)


class ViewCache:
    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._locks: dict[tuple[str, str], threading.Lock] = {}
        self._views: dict[tuple[str, str], ModelViews] = {}

    def get(self, domain: PlanarDomain, method: str, model: Abstraction, data_obs: np.ndarray) -> ModelViews:
        key = (domain.name, method)
        with self._lock:
            lock = self._locks.setdefault(key, threading.Lock())
        with lock:  # one computation per key, even when two tabs ask at once
            if key not in self._views or self._views[key].model is not model:
                self._views[key] = model_views(domain, model, data_obs)
            return self._views[key]
