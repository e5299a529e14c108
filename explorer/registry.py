"""The fitted models behind the explorer's methods, loaded or fitted lazily in the background and shared by every
browser tab, with the domain data they are fitted on; the one object the tabs ask for domains, methods, models and
planners.

What is offered and what it is called: `explorer.catalogue.Catalogue` (domains, checkpoints, methods, labels).
How each method's model is made (`request`):
  * "kmeans", "temporal-kmeans", "spectral": the clustering baselines, fitted on the domain's seed-0 data with
    the number of clusters chosen on dev (from `benchmarks/results`, else 64), cached on disk (see
    `explorer.fitcache`) so that a second launch is instant — or read from `assets/baselines` when shipped;
  * "replay-graph": the no-learning reference (`cigan.baselines.ReplayGraph`: Dijkstra over every training
    observation), data protocol only; it has no abstract states, so the views draw no cluster map, transition
    graph or latent nodes for it (`explorer.derived.ModelViews.abstract`);
  * "cigan:PATH": a Causal InfoGAN checkpoint found by the catalogue, loaded with `CausalInfoGAN.load`
    (`cigan.model.checkpoint`) in the data protocol (the views draw its Q-label graph).
The models the tabs plan with (per-tab ε, decoder and best-of-K; each method's planner under a planning protocol)
are derived from these by `explorer.planners.PlannerCache`, so no tab changes another's model.

A domain or method the catalogue does not offer is refused unopened (see explorer.security).
"""

from __future__ import annotations

import threading
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np

from cigan.abstraction import Abstraction
from cigan.data import Dataset
from cigan.domains import PlanarDomain
from cigan.errors import CiganError
from cigan.names import BASELINES, DATA_REFERENCES
from explorer import fitcache
from explorer.catalogue import ASSETS, CIGAN_PREFIX, Catalogue, Checkpoint, discover_checkpoints, shipped_domains
from explorer.planners import PlannerCache
from explorer.scores import Score

__all__ = ["ASSETS", "CIGAN_PREFIX", "Checkpoint", "ModelRegistry", "discover_checkpoints", "shipped_domains"]


class ModelRegistry:
    """Domains, data and fitted models, built once and shared by all tabs (thread-safe)."""

    def __init__(self, *, runs: Path | None = None, n_clusters: int | None = None, seed: int = 0,
                 cache_dir: Path | None = fitcache.DEFAULT_DIR, extra_domains: list[str] | None = None) -> None:
        self.runs = runs
        self.seed = seed
        self.cache_dir = cache_dir
        self.catalogue = Catalogue(runs=runs, n_clusters=n_clusters, extra_domains=extra_domains)
        """What is offered (domains, checkpoints, methods) and what the panel calls it."""
        self.domain_names = self.catalogue.domain_names
        self._lock = threading.Lock()
        self._data: dict[str, Dataset] = {}
        self._data_locks: dict[str, threading.Lock] = {}
        self._samples: dict[str, np.ndarray] = {}
        self._models: dict[tuple[str, str], Future] = {}
        self._views_keys: dict[tuple[str, str], str | None] = {}
        self._pool = ThreadPoolExecutor(max_workers=4, thread_name_prefix="explorer-fit")
        self.planners = PlannerCache(self._pool, self.dataset)
        """The models the tabs plan with, derived from the fitted ones."""

    # ------------------------------------------------------------------ what is offered (`Catalogue`)
    def domain(self, name: str) -> PlanarDomain:
        """One of the offered domains, made once; any other name is refused unopened (`Catalogue.domain`)."""
        return self.catalogue.domain(name)

    def methods(self, domain_name: str) -> list[str]:
        return self.catalogue.methods(domain_name)

    def default_pair(self, domain_name: str) -> tuple[str, str]:
        return self.catalogue.default_pair(domain_name)

    def label(self, method: str, domain_name: str | None = None) -> str:
        return self.catalogue.label(method, domain_name)

    def clusters(self, domain_name: str, method: str) -> int:
        return self.catalogue.clusters(domain_name, method)

    def score(self, domain_name: str, method: str) -> Score | None:
        return self.catalogue.score(domain_name, method)

    def add_checkpoint(self, folder: Path, domain_name: str) -> str:
        return self.catalogue.add_checkpoint(folder, domain_name)

    # ------------------------------------------------------------------ what the tabs plan with (`PlannerCache`)
    def with_epsilon(self, model: Abstraction, domain_name: str, method: str, epsilon: float) -> Abstraction:
        """`model` planning with edges P > epsilon (`PlannerCache.with_epsilon`)."""
        return self.planners.with_epsilon(model, domain_name, method, epsilon)

    def with_planning(self, model: Abstraction, domain_name: str, method: str, *, epsilon: float | None = None,
                      decoder: str | None = None, n_samples: int | None = None) -> Abstraction:
        """`model` with a tab's planning options (`PlannerCache.with_planning`)."""
        return self.planners.with_planning(model, domain_name, method, epsilon=epsilon, decoder=decoder,
                                           n_samples=n_samples)

    def planner(self, domain_name: str, method: str, model: Abstraction, protocol: str, *, start: bool = True
                ) -> Future | None:
        """Future of `method`'s planner under `protocol`, made from its fitted `model` (the one `request` gives;
        `PlannerCache.planner`)."""
        return self.planners.planner(domain_name, method, model, protocol, start=start)

    @property
    def imagined_options(self) -> dict:
        """ImaginedConfig fields for the imagined protocol's hallucinated graph (`PlannerCache.imagined_options`)."""
        return self.planners.imagined_options

    @imagined_options.setter
    def imagined_options(self, options: dict) -> None:
        self.planners.imagined_options = options

    # ------------------------------------------------------------------ data and models
    def warm(self, domain_name: str) -> Future:
        """Build the domain's oracle caches (horizon R, visibility graphs) in the background, so that the first
        goal click is as fast as the others."""
        def run() -> None:
            d = self.domain(domain_name)
            _ = d.horizon
            p = d.sample_starts(2, np.random.default_rng(0))
            if d.key is not None:
                p = np.concatenate([p, [[0.0], [d.key_scale]]], axis=1)
            d.shortest_length(p[:1], p[1:])
        return self._pool.submit(run)

    def dataset(self, domain_name: str) -> Dataset:
        """The domain's seed data (the baselines' training data; the latent cloud is drawn from it), made once."""
        with self._lock:
            lock = self._data_locks.setdefault(domain_name, threading.Lock())
        with lock:
            if domain_name not in self._data:
                self._data[domain_name] = Dataset.generate(self.domain(domain_name), self.seed)
            return self._data[domain_name]

    def sample(self, domain_name: str) -> np.ndarray:
        """The training observations the views draw (`explorer.derived.sample_data` of `dataset`): from the data
        if it is generated already, else from the fit cache or the shipped one, else generated (and cached)."""
        from explorer.derived import DATA_POINTS, sample_data

        with self._lock:
            lock = self._data_locks.setdefault(domain_name, threading.Lock())
            hit = self._samples.get(domain_name)
        if hit is not None:
            return hit
        domain = self.domain(domain_name)
        with lock:
            if domain_name in self._samples:
                return self._samples[domain_name]
            obs = None
            if domain_name not in self._data:  # reading a cached sample is cheaper than generating the data
                for folder in (self.cache_dir, fitcache.SHIPPED):
                    obs = fitcache.load_sample(folder, domain, self.seed, DATA_POINTS)
                    if obs is not None:
                        break
            if obs is None:
                if domain_name not in self._data:
                    self._data[domain_name] = Dataset.generate(domain, self.seed)
                obs = sample_data(self._data[domain_name].observations)
                fitcache.save_sample(self.cache_dir, domain, self.seed, DATA_POINTS, obs)
            self._samples[domain_name] = obs
            return obs

    def request(self, domain_name: str, method: str) -> Future:
        """Future of the fitted model; the first request starts loading or fitting it in the background. A domain
        or method the registry does not offer gives a failed future at once (nothing is opened or kept)."""
        key = (domain_name, method)
        if domain_name not in self.domain_names or method not in self.methods(domain_name):
            failed: Future = Future()
            try:
                self.domain(domain_name)
                failed.set_exception(CiganError(f"method {str(method)[:200]!r} is not available for "
                                                f"{domain_name!r}; expected one of "
                                                f"{', '.join(self.methods(domain_name))}"))
            except CiganError as e:
                failed.set_exception(e)
            return failed
        with self._lock:
            if key not in self._models:
                self._models[key] = self._pool.submit(self._build, domain_name, method)
            return self._models[key]

    def requested(self, domain_name: str, method: str) -> Future | None:
        """The model's future if it was requested already (`request`), without starting anything."""
        with self._lock:
            return self._models.get((domain_name, method))

    def get(self, domain_name: str, method: str, timeout: float | None = None) -> Abstraction:
        return self.request(domain_name, method).result(timeout)

    def _build(self, domain_name: str, method: str) -> Abstraction:
        domain = self.domain(domain_name)
        if method.startswith(CIGAN_PREFIX):
            return self._load_checkpoint(domain, method[len(CIGAN_PREFIX):])
        if method in DATA_REFERENCES:
            from cigan.baselines import ReplayGraph

            return ReplayGraph(domain).fit(self.dataset(domain_name))
        if method not in BASELINES:
            raise CiganError(f"unknown method {method!r}, expected one of {', '.join(self.methods(domain_name))}")
        k = self.clusters(domain_name, method)
        cached = fitcache.load(self.cache_dir, domain, method, k, self.seed) or \
            fitcache.load(fitcache.SHIPPED, domain, method, k, self.seed)
        if cached is not None:
            return cached
        model = fitcache.make(domain, method, k, self.seed).fit(self.dataset(domain_name))
        fitcache.save(self.cache_dir, domain, method, k, self.seed, model)
        return model

    def _load_checkpoint(self, domain: PlanarDomain, label: str) -> Abstraction:
        checkpoint = self.catalogue.checkpoint(label)
        try:
            from cigan.causal_infogan import CausalInfoGAN  # needs cigan.model.checkpoint
        except ImportError as e:
            raise CiganError(f"cannot load checkpoint {label!r}: this cigan has no Causal InfoGAN loader "
                             f"(cigan.causal_infogan / cigan.model.checkpoint: {e})") from None
        try:  # the views draw the Q-label graph: load in the data protocol where the checkpoint has its tables
            return CausalInfoGAN.load(checkpoint.path, domain, protocol="data")
        except CiganError:
            return CausalInfoGAN.load(checkpoint.path, domain)

    def views_key(self, domain_name: str, method: str) -> str | None:
        """The file `method`'s views on `domain_name` are saved as (`explorer.saved_views.key`), or None; worked
        out once per run (a checkpoint's key hashes its files: ~2 MB, asked for at each map's load)."""
        with self._lock:
            if (domain_name, method) in self._views_keys:
                return self._views_keys[(domain_name, method)]
        from explorer import saved_views

        domain = self.domain(domain_name)
        name = None
        if method.startswith(CIGAN_PREFIX):
            try:
                path = self.catalogue.checkpoint(method[len(CIGAN_PREFIX):]).path
            except CiganError:
                path = None
            if path is not None:
                name = saved_views.key(domain, method, checkpoint=path)
        elif method in fitcache.CACHEABLE:
            name = saved_views.key(domain, method, k=self.clusters(domain_name, method), seed=self.seed)
        with self._lock:
            return self._views_keys.setdefault((domain_name, method), name)

    def opened(self) -> list:
        """The keys of everything made so far: domain names, the data's and samples' domain names, (domain,
        method) of the models requested (explorer.security's tests check that no path a client sent is among
        them)."""
        with self._lock:
            made = [*self._data, *self._samples, *self._models]
        return [*self.catalogue.made_domains(), *made]

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
