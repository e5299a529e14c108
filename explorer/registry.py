"""Which methods the explorer can show for a domain, and the fitted models behind them, loaded lazily.

Method ids:
  * "kmeans", "temporal-kmeans", "spectral": the clustering baselines, fitted on the domain's seed-0 data with
    the number of clusters chosen on dev (from `benchmarks/results`, else 64), cached on disk (see
    `explorer.fitcache`) so that a second launch is instant — or read from `assets/baselines` when shipped;
  * "replay-graph": the no-learning reference (`cigan.baselines.ReplayGraph`: Dijkstra over every training
    observation), data protocol only; it has no abstract states, so the views draw no cluster map, transition
    graph or latent nodes for it (`explorer.derived.ModelViews.abstract`);
  * "cigan:PATH": a Causal InfoGAN checkpoint folder (any folder holding `config.json` + `model.safetensors`)
    found under `assets/` or the user's `--runs` folder, loaded with `CausalInfoGAN.load`
    (`cigan.model.checkpoint`) in the data protocol (the views draw its Q-label graph).
Models are shared by every browser tab; per-tab ε gives a shallow copy with its own planning graph, so no tab
changes another's model.

Planning protocols (`cigan.protocols`, the panel's "Planning protocol"): `planner(domain, method, model, protocol)`
is the model each method plans with under a protocol, as `cigan.evaluation.methods.method_options` defines them —
Causal InfoGAN `with_params(protocol=...)` ("imagined": through the observations G hallucinates, hops accepted by
its critic; the graph is built in the background, a few seconds), the clustering baselines by their decoder
("imagined": centroids, "data": routes through their labels of the training walks), the replay graph in "data"
only. A planner that cannot exist (no critic, the replay graph imagined) is a failed future with a sentence for
the panel.

Domains and methods are looked up by name among those the registry offers (`domain_names`: the shipped ones and
those given on the command line; `methods(domain)`): a name a client sends is never parsed as a path, so a tab
can only open what the server itself listed (see explorer.security).
"""

from __future__ import annotations

import json
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cigan.abstraction import Abstraction
from cigan.data import Dataset
from cigan.domains import ASSETS, PAPER_DOMAINS, PlanarDomain, make_domain
from cigan.errors import CiganError
from cigan.names import BASELINES, CLUSTER_DECODER_BY_PROTOCOL, DATA_REFERENCES, METHODS, SAMPLING_DECODERS
from cigan.protocols import check_protocol
from explorer import fitcache
from explorer.scores import REPO, Score, load_scores

__all__ = ["ASSETS", "CIGAN_PREFIX", "Checkpoint", "ModelRegistry", "discover_checkpoints", "shipped_domains"]

NO_CRITIC = ("this checkpoint has no critic: retrain it with one (critic_iterations > 0, the default — e.g. "
             "**Train Causal InfoGAN** below) to plan in the imagined protocol, or switch the protocol to data")
"""The panel's note for a Causal InfoGAN without a reachability critic under the imagined protocol."""
REPLAY_DATA_ONLY = ("the replay graph plans over the training observations themselves, so it exists only in the "
                    "data protocol: switch the protocol to data")
DEFAULT_CLUSTERS = 64
CIGAN_PREFIX = "cigan:"


def shipped_domains() -> list[str]:
    """The paper's domains and every maze shipped in assets/mazes."""
    mazes = sorted(p.stem for p in (ASSETS / "mazes").glob("*.txt"))
    return [*PAPER_DOMAINS, *(f"maze:{m}" for m in mazes)]


@dataclass(frozen=True)
class Checkpoint:
    path: Path
    domain: str
    """The domain named in its config.json."""
    label: str


def discover_checkpoints(roots: list[Path]) -> list[Checkpoint]:
    """Every folder under `roots` holding config.json + model.safetensors (unreadable configs are skipped)."""
    found: dict[Path, Checkpoint] = {}
    for root in roots:
        if not root.is_dir():
            continue
        for cfg in sorted(root.rglob("config.json")):
            folder = cfg.parent.resolve()
            if folder in found or not (folder / "model.safetensors").is_file():
                continue
            try:
                domain = str(json.loads(cfg.read_text())["domain"])
            except (OSError, ValueError, KeyError, TypeError):
                continue
            try:
                label = str(folder.relative_to(REPO))
            except ValueError:
                label = str(folder)
            found[folder] = Checkpoint(folder, domain, label)
    return list(found.values())


class ModelRegistry:
    """Domains, data and fitted models, built once and shared by all tabs (thread-safe)."""

    def __init__(self, *, runs: Path | None = None, n_clusters: int | None = None, seed: int = 0,
                 cache_dir: Path | None = fitcache.DEFAULT_DIR, extra_domains: list[str] | None = None) -> None:
        self.runs = runs
        self.n_clusters = n_clusters
        self.seed = seed
        self.cache_dir = cache_dir
        self.scores: dict[tuple[str, str], Score] = load_scores()
        self.checkpoints = discover_checkpoints([ASSETS] + ([runs] if runs is not None else []))
        self.domain_names = shipped_domains() + [d for d in (extra_domains or []) if d not in shipped_domains()]
        self._lock = threading.Lock()
        self._domains: dict[str, PlanarDomain] = {}
        self._data: dict[str, Dataset] = {}
        self._data_locks: dict[str, threading.Lock] = {}
        self._samples: dict[str, np.ndarray] = {}
        self._models: dict[tuple[str, str], Future] = {}
        self._eps: dict[tuple, tuple[Abstraction, Abstraction]] = {}
        """Derived models (per-tab ε, decoder, best-of-K): key → (the model it was made from, the variant)."""
        self._planners: dict[tuple, tuple[Abstraction, Future]] = {}
        """(domain, method, protocol) → (the model it was made from, the future of its planner)."""
        self.imagined_options: dict = {}
        """ImaginedConfig fields for the imagined protocol's hallucinated graph (e.g. {"n_nodes": 600} in tests);
        empty: the library's own (`CausalInfoGAN.hallucinated`)."""
        self._pool = ThreadPoolExecutor(max_workers=4, thread_name_prefix="explorer-fit")

    # ------------------------------------------------------------------ domains and methods
    def domain(self, name: str) -> PlanarDomain:
        """One of the offered domains (`domain_names`), made once; any other name is refused unopened."""
        if name not in self.domain_names:
            raise CiganError(f"domain {str(name)[:200]!r} is not offered by this explorer; expected one of "
                             f"{', '.join(self.domain_names)}")
        with self._lock:
            if name not in self._domains:
                self._domains[name] = make_domain(name)
            return self._domains[name]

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

    def add_checkpoint(self, folder: Path, domain_name: str) -> str:
        """Register a checkpoint saved while the explorer runs (panel training); returns its method id."""
        folder = Path(folder).resolve()
        try:
            label = str(folder.relative_to(REPO))
        except ValueError:
            label = str(folder)
        with self._lock:
            if all(c.path != folder for c in self.checkpoints):
                self.checkpoints.append(Checkpoint(folder, domain_name, label))
        return CIGAN_PREFIX + label

    def methods(self, domain_name: str) -> list[str]:
        """Causal InfoGAN checkpoints of this domain first, then the baselines, then the replay graph."""
        return ([CIGAN_PREFIX + c.label for c in self.checkpoints if c.domain == domain_name] + list(BASELINES)
                + list(DATA_REFERENCES))

    def default_pair(self, domain_name: str) -> tuple[str, str]:
        """(left, right): Causal InfoGAN beside K-means when a checkpoint exists, else K-means beside temporal
        K-means."""
        m = self.methods(domain_name)
        return (m[0], "kmeans") if m[0].startswith(CIGAN_PREFIX) else ("kmeans", "temporal-kmeans")

    def label(self, method: str, domain_name: str | None = None) -> str:
        if method.startswith(CIGAN_PREFIX):
            return f"Causal InfoGAN ({Path(method[len(CIGAN_PREFIX):]).name})"
        k = self.clusters(domain_name, method) if domain_name and method in BASELINES else None
        label = METHODS[method].label if method in METHODS else method
        return label + ("" if k is None else f" (k={k})")

    def clusters(self, domain_name: str, method: str) -> int:
        if self.n_clusters is not None:
            return self.n_clusters
        s = self.scores.get((domain_name, method))
        return int(s.selected.get("n_clusters", DEFAULT_CLUSTERS)) if s else DEFAULT_CLUSTERS

    def score(self, domain_name: str, method: str) -> Score | None:
        return self.scores.get((domain_name, "cigan" if method.startswith(CIGAN_PREFIX) else method))

    # ------------------------------------------------------------------ data and models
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

    def get(self, domain_name: str, method: str, timeout: float | None = None) -> Abstraction:
        return self.request(domain_name, method).result(timeout)

    def with_epsilon(self, model: Abstraction, domain_name: str, method: str, epsilon: float) -> Abstraction:
        """The model planning with edges P > epsilon (`with_params`: its own graph, the shared one untouched)."""
        graph = model.transition_graph()
        if graph is None or "epsilon" not in model.PLAN_PARAMS or abs(graph.epsilon - epsilon) < 1e-12:
            return model
        key = ("eps", domain_name, method, model.planning_decoder, round(float(epsilon), 6))
        return self._variant(key, model, lambda: model.with_params(epsilon=float(epsilon)))

    def with_planning(self, model: Abstraction, domain_name: str, method: str, *, epsilon: float | None = None,
                      decoder: str | None = None, n_samples: int | None = None) -> Abstraction:
        """A Causal InfoGAN with other planning options (ε, decoder, best-of-K `n_samples`), sharing the trained
        network and tables (`with_params`); other models get only ε (`with_epsilon`).
        None keeps the model's own value; K matters only for the sampling decoders (generator, sequential)."""
        if model.FAMILY != "generative":
            return model if epsilon is None else self.with_epsilon(model, domain_name, method, epsilon)
        options = {}
        if epsilon is not None and abs(float(epsilon) - float(model.epsilon)) > 1e-12:
            options["epsilon"] = round(float(epsilon), 6)
        if decoder is not None and decoder != model.planning_decoder:
            options["decoder"] = decoder
        sampling = options.get("decoder", model.planning_decoder) in SAMPLING_DECODERS
        if sampling and n_samples is not None and int(n_samples) != int(model.n_samples):
            options["n_samples"] = int(n_samples)
        if not options:
            return model
        key = ("planning", domain_name, method, tuple(sorted(options.items())))
        return self._variant(key, model, lambda: model.with_params(**options))

    # ------------------------------------------------------------------ planning protocols
    def planner(self, domain_name: str, method: str, model: Abstraction, protocol: str, *, start: bool = True
                ) -> Future | None:
        """Future of the model `method` plans with under `protocol`, made from its fitted `model` (the one
        `request` gives) and shared by every tab; per-tab ε, decoder and best-of-K go on top (`with_planning`).
        A failed future (CiganError with a sentence for the panel) when the method has no such planner.
        `start=False`: None instead of starting work in the background (the caller asks again when it needs it)."""
        check_protocol(protocol)
        key = (domain_name, method, protocol)
        with self._lock:
            hit = self._planners.get(key)
            if hit is not None and hit[0] is model:
                return hit[1]
        fut = self._make_planner(domain_name, method, model, protocol, start)
        if fut is None:
            return None
        with self._lock:
            hit = self._planners.get(key)
            if hit is not None and hit[0] is model:  # another tab was quicker
                fut.cancel()
                return hit[1]
            self._planners[key] = (model, fut)
        return fut

    def _make_planner(self, domain_name: str, method: str, model: Abstraction, protocol: str, start: bool
                      ) -> Future | None:
        if method in DATA_REFERENCES:
            return _done(model) if protocol == "data" else _failed(CiganError(REPLAY_DATA_ONLY))
        if model.FAMILY == "generative":
            if protocol == "data":
                try:
                    return _done(model if model.protocol == "data" else model.with_params(protocol="data"))
                except CiganError as e:
                    return _failed(e)
            if not model.can_imagine:
                return _failed(CiganError(NO_CRITIC))
            return self._pool.submit(self._imagined, model) if start else None
        decoder = CLUSTER_DECODER_BY_PROTOCOL[protocol]
        if model.planning_decoder == decoder:
            return _done(model)
        return self._pool.submit(self._with_decoder, domain_name, method, model, decoder) if start else None

    def _imagined(self, model: Abstraction) -> Abstraction:
        """Causal InfoGAN in the imagined protocol, its hallucinated graph built (G's samples, critic-scored hops)."""
        variant = model.with_params(protocol="imagined")
        variant.hallucinated(**self.imagined_options)
        return variant

    def _with_decoder(self, domain_name: str, method: str, model: Abstraction, decoder: str) -> Abstraction:
        """A clustering baseline decoding by `decoder`: for "routes", with the routes decoder over its labels of
        the domain's training walks (`ClusterAbstraction.with_routes`, as `fit(decoder="routes")` builds it)."""
        if decoder == "routes":
            return model.with_routes(self.dataset(domain_name))
        return model.with_params(decoder=decoder)

    def _variant(self, key: tuple, source: Abstraction, make) -> Abstraction:
        """Cached derived model; rebuilt when `source` is another object than the one it was made from (a
        reloaded checkpoint, or a live training snapshot)."""
        with self._lock:
            hit = self._eps.get(key)
            if hit is not None and hit[0] is source:
                return hit[1]
        variant = make()
        with self._lock:
            self._eps[key] = (source, variant)
        return variant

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
        match = [c for c in self.checkpoints if c.label == label]
        if not match:
            raise CiganError(f"no Causal InfoGAN checkpoint {label!r} (found: "
                             f"{', '.join(c.label for c in self.checkpoints) or 'none'})")
        try:
            from cigan.causal_infogan import CausalInfoGAN  # needs cigan.model.checkpoint
        except ImportError as e:
            raise CiganError(f"cannot load checkpoint {label!r}: this cigan has no Causal InfoGAN loader "
                             f"(cigan.causal_infogan / cigan.model.checkpoint: {e})") from None
        try:  # the views draw the Q-label graph: load in the data protocol where the checkpoint has its tables
            return CausalInfoGAN.load(match[0].path, domain, protocol="data")
        except CiganError:
            return CausalInfoGAN.load(match[0].path, domain)

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


def _done(value) -> Future:
    f: Future = Future()
    f.set_result(value)
    return f


def _failed(error: BaseException) -> Future:
    f: Future = Future()
    f.set_exception(error)
    return f
