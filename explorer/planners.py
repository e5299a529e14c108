"""The models the tabs plan with, derived from the fitted ones and shared by every tab: per-tab planning options
(ε, decoder, best-of-K) and each method's planner under a planning protocol.

Planning protocols (`cigan.protocols`, the panel's "Planning protocol"): `planner(domain, method, model, protocol)`
is the model each method plans with under a protocol, as `cigan.evaluation.methods.method_options` defines them —
Causal InfoGAN `with_params(protocol=...)` ("imagined": through the observations G hallucinates, hops accepted by
its critic; the graph is built in the background, a few seconds), the clustering baselines by their decoder
("imagined": centroids, "data": routes through their labels of the training walks), the replay graph in "data"
only. A planner that cannot exist (no critic, the replay graph imagined) is a failed future with a sentence for
the panel. Per-tab options give a shallow copy with its own planning graph (`with_params`), so no tab changes
another's model.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor

from cigan.abstraction import Abstraction
from cigan.data import Dataset
from cigan.errors import CiganError
from cigan.names import CLUSTER_DECODER_BY_PROTOCOL, DATA_REFERENCES, SAMPLING_DECODERS
from cigan.protocols import check_protocol

NO_CRITIC = ("this checkpoint has no critic: retrain it with one (critic_iterations > 0, the default — e.g. "
             "**Train Causal InfoGAN** below) to plan in the imagined protocol, or switch the protocol to data")
"""The panel's note for a Causal InfoGAN without a reachability critic under the imagined protocol."""
REPLAY_DATA_ONLY = ("the replay graph plans over the training observations themselves, so it exists only in the "
                    "data protocol: switch the protocol to data")


class PlannerCache:
    """Derived models and planners, each made once per model it was made from (thread-safe); the slow ones are
    made on `pool`. `dataset(domain_name)` gives the training walks the baselines' routes decoder labels."""

    def __init__(self, pool: ThreadPoolExecutor, dataset: Callable[[str], Dataset]) -> None:
        self._pool = pool
        self._dataset = dataset
        self._lock = threading.Lock()
        self._variants: dict[tuple, tuple[Abstraction, Abstraction]] = {}
        """Derived models (per-tab ε, decoder, best-of-K): key → (the model it was made from, the variant)."""
        self._planners: dict[tuple, tuple[Abstraction, Future]] = {}
        """(domain, method, protocol) → (the model it was made from, the future of its planner)."""
        self.imagined_options: dict = {}
        """ImaginedConfig fields for the imagined protocol's hallucinated graph (e.g. {"n_nodes": 600} in tests);
        empty: the library's own (`CausalInfoGAN.hallucinated`)."""

    # ------------------------------------------------------------------ per-tab planning options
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

    def _variant(self, key: tuple, source: Abstraction, make) -> Abstraction:
        """Cached derived model; rebuilt when `source` is another object than the one it was made from (a
        reloaded checkpoint, or a live training snapshot)."""
        with self._lock:
            hit = self._variants.get(key)
            if hit is not None and hit[0] is source:
                return hit[1]
        variant = make()
        with self._lock:
            self._variants[key] = (source, variant)
        return variant

    # ------------------------------------------------------------------ planning protocols
    def planner(self, domain_name: str, method: str, model: Abstraction, protocol: str, *, start: bool = True
                ) -> Future | None:
        """Future of the model `method` plans with under `protocol`, made from its fitted `model` and shared by
        every tab; per-tab ε, decoder and best-of-K go on top (`with_planning`).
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
                    data_model = model if model.protocol == "data" else model.with_params(protocol="data")
                except CiganError as e:
                    return _failed(e)
                return self._pool.submit(_routes_built, data_model) if start else None
            if not model.can_imagine:
                return _failed(CiganError(NO_CRITIC))
            return self._pool.submit(self._imagined, model) if start else None
        decoder = CLUSTER_DECODER_BY_PROTOCOL[protocol]
        if model.planning_decoder == decoder and not _graphs_to_build(model):
            return _done(model)
        return self._pool.submit(self._with_decoder, domain_name, model, decoder) if start else None

    def _imagined(self, model: Abstraction) -> Abstraction:
        """Causal InfoGAN in the imagined protocol, its hallucinated graph built (G's samples, critic-scored hops)."""
        variant = model.with_params(protocol="imagined")
        variant.hallucinated(**self.imagined_options)
        return variant

    def _with_decoder(self, domain_name: str, model: Abstraction, decoder: str) -> Abstraction:
        """A clustering baseline decoding by `decoder`: for "routes", with the routes decoder over its labels of
        the domain's training walks (`ClusterAbstraction.with_routes`, as `fit(decoder="routes")` builds it)."""
        if decoder == "routes":
            return _routes_built(model.with_routes(self._dataset(domain_name)))
        return model.with_params(decoder=decoder)


def _routes_built(model: Abstraction) -> Abstraction:
    """`model`, the graphs of its routes decoder (if it has one) built now, in the planner's background job, so
    that no click builds one (`RoutesDecoder.build_graphs`)."""
    if _graphs_to_build(model):
        model.routes_.build_graphs()
    return model


def _graphs_to_build(model: Abstraction) -> bool:
    routes = getattr(model, "routes_", None)
    return routes is not None and not routes.graphs_built


def _done(value) -> Future:
    f: Future = Future()
    f.set_result(value)
    return f


def _failed(error: BaseException) -> Future:
    f: Future = Future()
    f.set_exception(error)
    return f
