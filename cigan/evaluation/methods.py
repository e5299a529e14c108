"""The methods `cigan evaluate` and `cigan plan` know: the hyper-parameter grid each is tuned over on dev, and the
constructor options each runs with under each planning protocol (`cigan.protocols`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from cigan.baselines import KMeansAbstraction, ReplayGraph, SpectralAbstraction, TemporalKMeansAbstraction
from cigan.errors import CiganError
from cigan.evaluation.references import NoPlan, ReachableStraight, Straight
from cigan.names import BASELINES, CLUSTER_DECODER_BY_PROTOCOL, DATA_REFERENCES, GENERATIVE, REFERENCES
from cigan.names import METHODS as METHOD_NAMES
from cigan.protocols import PROTOCOLS, check_protocol

__all__ = ["MethodSpec", "METHODS", "BASELINES", "GENERATIVE", "DATA_REFERENCES", "REFERENCES", "method_spec",
           "method_options"]

CLUSTER_COUNTS = [8, 16, 32, 64, 128, 256]


@dataclass(frozen=True)
class MethodSpec:
    make: Callable
    """make(domain, seed=..., **params) -> an object with fit(data) and plan_observations(starts, goals)."""
    grid: list[dict] = field(default_factory=lambda: [{}])
    """Candidate hyper-parameters, chosen on dev."""
    seeded: bool = True
    """False for deterministic references: one run stands for every seed."""
    batched: bool = False
    """True when the made objects can fit several seeds at once (`type(obj).fit_together(objs, datas)`)."""
    protocols: dict[str, dict] | None = None
    """Constructor options per protocol; a protocol missing here is one the method cannot plan in. None: the
    method reads nothing at plan time that a protocol governs (the trivial references), so any protocol."""


def _causal_infogan(domain, seed: int = 0, **params):
    """Causal InfoGAN with its defaults (binary latent; graph and decoder from the protocol, see
    CausalInfoGAN(protocol=...)); no training progress bar inside the harness's own."""
    from cigan.causal_infogan import CausalInfoGAN  # imported here: torch costs seconds at start-up

    return CausalInfoGAN(domain, seed=seed, progress=False, **{"restarts": RESTARTS, **params})


RESTARTS = 3
"""The harness's Causal InfoGAN keeps the best of up to 3 restarts on dev (CausalInfoGAN(restarts=...)); the
time of all of them is the seed's fit time."""


PAPER_FAITHFUL = {"graph": "model", "decoder": "sequential", "real_mi_weight": 0.0, "residual": False,
                  "lr_g": 1e-4, "lr_d": 5e-4, "obs_scaling": "none", "restarts": 1}
"""The paper's recipe as written (§4, Appendix B.1): Q trained on generated pairs only, Dijkstra over T's
transition matrix, plans decoded by the sequential generator (best of K by D), plain G2, the paper's learning
rates, raw observations, one run per seed. Everything else (binary latent, 4 + 3 bits, iterations, τ annealing, self-consistency) as the defaults."""


def _paper_faithful(domain, seed: int = 0, **params):
    return _causal_infogan(domain, seed=seed, **{**PAPER_FAITHFUL, **params})


def _infogan(domain, seed: int = 0, **params):
    """InfoGAN: the same loop and planner with a code that has no transition model (s' drawn independently)."""
    return _causal_infogan(domain, seed=seed, **{"variant": "infogan", **params})


def _replay_graph(domain, seed: int = 0, **params):
    """The replay graph; it learns nothing, so the seed only chooses its data."""
    return ReplayGraph(domain, **params)


GENERATIVE_PROTOCOLS = {p: {"protocol": p} for p in PROTOCOLS}
"""Causal InfoGAN and InfoGAN take the protocol itself (CausalInfoGAN(protocol=...))."""
CLUSTER_PROTOCOLS = {p: {"decoder": d} for p, d in CLUSTER_DECODER_BY_PROTOCOL.items()}
"""The clustering baselines: their decoder under each protocol (`cigan.names.CLUSTER_DECODER_BY_PROTOCOL`)."""
CLUSTER_GRID = [{"n_clusters": k} for k in CLUSTER_COUNTS]

METHODS: dict[str, MethodSpec] = {
    "cigan": MethodSpec(_causal_infogan, protocols=GENERATIVE_PROTOCOLS, batched=True),
    "cigan-paper": MethodSpec(_paper_faithful, protocols=GENERATIVE_PROTOCOLS, batched=True),
    "infogan": MethodSpec(_infogan, protocols=GENERATIVE_PROTOCOLS, batched=True),
    "kmeans": MethodSpec(KMeansAbstraction, CLUSTER_GRID, protocols=CLUSTER_PROTOCOLS),
    "temporal-kmeans": MethodSpec(TemporalKMeansAbstraction, CLUSTER_GRID, protocols=CLUSTER_PROTOCOLS),
    "spectral": MethodSpec(SpectralAbstraction, CLUSTER_GRID, protocols=CLUSTER_PROTOCOLS),
    "replay-graph": MethodSpec(_replay_graph, protocols={"data": {}}),
    "no-plan": MethodSpec(NoPlan, seeded=False),
    "straight": MethodSpec(Straight, seeded=False),
    "reachable-straight": MethodSpec(ReachableStraight, seeded=False),
}
# every method named in cigan.names is made here, and nothing else
assert tuple(METHODS) == tuple(METHOD_NAMES), "cigan.evaluation.methods: METHODS differs from cigan.names.METHODS"


def method_spec(name: str) -> MethodSpec:
    if name not in METHODS:
        raise CiganError(f"unknown method {name!r}, expected one of {', '.join(METHODS)}")
    return METHODS[name]


def method_options(name: str, protocol: str) -> dict:
    """The constructor options method `name` runs with under `protocol`; CiganError if it cannot plan in it."""
    spec = method_spec(name)
    check_protocol(protocol)
    if spec.protocols is None:
        return {}
    if protocol not in spec.protocols:
        raise CiganError(f"method {name!r} has no {protocol!r} protocol: it plans over the training data (use "
                         f"--protocol {' or '.join(spec.protocols)})")
    return dict(spec.protocols[protocol])
