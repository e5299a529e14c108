"""What the views draw for a fitted model, computed once per (domain, method) and shared by all tabs:
the cluster map of each key layer, the latent view, the state centres and a sample of the training data.

A method without abstract states (the replay graph, `cigan.names.DATA_REFERENCES`: its "states" are the
training observations) gets no cluster map, no centres and no latent nodes; its latent view is the observations
themselves."""

from __future__ import annotations

import contextlib
import threading
from dataclasses import dataclass

import numpy as np

from cigan.abstraction import Abstraction
from cigan.domains import PlanarDomain
from cigan.names import DATA_REFERENCES
from explorer.colouring import cluster_raster
from explorer.graph import n_states, state_centres
from explorer.latent import LatentView, latent_view
from explorer.layout import MapLayout

RASTER = 128
"""Cluster-map resolution (cells per side); 128² encodes in ~0.2 s for k = 256 on two cores."""
DATA_POINTS = 3000
"""Training observations shown in the data cloud and the latent view."""


@dataclass
class ModelViews:
    model: Abstraction | None
    """None for views read from disk before the model has loaded (`explorer.saved_views`): drawn, not planned with."""
    n_states: int
    cluster_images: list[np.ndarray]
    """One (RASTER, RASTER, 3) image per key layer."""
    latent: LatentView
    centres: np.ndarray
    """(K, obs_dim) map position of each abstract state."""
    abstract: bool = True
    """False for a method without abstract states (no cluster map, graph or latent nodes to draw)."""
    family: str = ""
    """The model's `Abstraction.FAMILY` ("generative" for Causal InfoGAN)."""
    transition: np.ndarray | None = None
    """(K, K) the fitted model's transition graph, drawn while there is no model (None: it has none)."""
    epsilon: float | None = None
    """That graph's ε."""
    epsilon_tunable: bool = False
    """The tab's ε applies to it (`"epsilon" in model.PLAN_PARAMS`)."""

    def fitted_graph(self, epsilon: float | None):
        """The fitted model's transition graph as drawn (`.transition`, `.epsilon`) at the tab's `epsilon`, or
        None: what a map draws before its model has loaded."""
        if self.transition is None:
            return None
        tab = self.epsilon_tunable and epsilon is not None  # None: the model's own
        return _DrawnGraph(self.transition, float(epsilon) if tab else float(self.epsilon))


@dataclass(frozen=True)
class _DrawnGraph:
    transition: np.ndarray
    epsilon: float


def sample_data(observations: np.ndarray, n: int = DATA_POINTS, seed: int = 0) -> np.ndarray:
    if len(observations) <= n:
        return observations
    return observations[np.random.default_rng(seed).choice(len(observations), n, replace=False)]


def _one_blas_thread():
    """BLAS limited to one thread: on a busy machine multi-threaded OpenBLAS spins and a 1000×256 SVD took
    5.4 s instead of 0.05 s (measured on two shared cores)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # threadpoolctl comes with scikit-learn; without it, run as is
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def model_views(domain: PlanarDomain, model: Abstraction, data_obs: np.ndarray, abstract: bool = True
                ) -> ModelViews:
    with _one_blas_thread():
        return _model_views(domain, model, data_obs, abstract)


def _model_views(domain: PlanarDomain, model: Abstraction, data_obs: np.ndarray, abstract: bool) -> ModelViews:
    layout = MapLayout(domain)
    k = n_states(model) if abstract else 0
    images = ([cluster_raster(domain, model, layer.key, RASTER, k or None) for layer in layout.layers]
              if abstract else [])
    sample = sample_data(data_obs)
    lv = latent_view(model, sample, max_points=len(sample))
    centres = state_centres(model, sample) if k else np.zeros((0, domain.obs_dim))
    graph = model.transition_graph() if abstract else None
    return ModelViews(model, k, images, lv, centres, abstract, family=getattr(model, "FAMILY", ""),
                      transition=None if graph is None else np.asarray(graph.transition, np.float32),
                      epsilon=None if graph is None else float(graph.epsilon),
                      epsilon_tunable="epsilon" in getattr(model, "PLAN_PARAMS", ()))


class ViewCache:
    """The views of each (domain, method), computed once; and, before a model has loaded, its views saved on disk
    (`explorer.saved_views`: the shipped ones, else those `cache_dir` kept from an earlier launch)."""

    def __init__(self, cache_dir=None) -> None:
        self.cache_dir = cache_dir
        self._lock = threading.Lock()
        self._locks: dict[tuple[str, str], threading.Lock] = {}
        self._views: dict[tuple[str, str], ModelViews] = {}
        self._saved: dict[str, ModelViews | None] = {}

    def get(self, domain: PlanarDomain, method: str, model: Abstraction, data_obs: np.ndarray,
            saved_as: str | None = None) -> ModelViews:
        """The views of `model`; `saved_as` (`saved_views.key`): the file they are kept in for the next launch."""
        key = (domain.name, method)
        with self._lock:
            lock = self._locks.setdefault(key, threading.Lock())
        with lock:  # one computation per key, even when two tabs ask at once
            if key not in self._views or self._views[key].model is not model:
                self._views[key] = model_views(domain, model, data_obs, abstract=method not in DATA_REFERENCES)
                if saved_as is not None and self.saved(domain, saved_as, data_obs) is None:
                    from explorer import saved_views

                    saved_views.save(self.cache_dir, saved_as, self._views[key])
            return self._views[key]

    def saved(self, domain: PlanarDomain, name: str | None, data_obs: np.ndarray) -> ModelViews | None:
        """The views saved as `name` (the user's cache first, then the shipped ones), without a model, on the data
        points `data_obs` they were computed on; None if none."""
        if name is None:
            return None
        with self._lock:
            if name in self._saved:
                return self._saved[name]
        from explorer import saved_views

        views = saved_views.load((self.cache_dir, saved_views.SHIPPED), name, domain, data_obs)
        with self._lock:
            return self._saved.setdefault(name, views)
