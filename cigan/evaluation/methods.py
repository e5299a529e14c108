"""The methods `cigan evaluate` and `cigan plan` know, with the hyper-parameter grid each is tuned over on dev."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from cigan.baselines import KMeansAbstraction, SpectralAbstraction, TemporalKMeansAbstraction
from cigan.errors import CiganError
from cigan.evaluation.references import NoPlan, ReachableStraight, Straight

CLUSTER_COUNTS = [8, 16, 32, 64, 128, 256]


@dataclass(frozen=True)
class MethodSpec:
    make: Callable
    """make(domain, seed=..., **params) -> an object with fit(data) and plan_observations(starts, goals)."""
    grid: list[dict] = field(default_factory=lambda: [{}])
    """Candidate hyper-parameters, chosen on dev."""
    seeded: bool = True
    """False for deterministic references: one run stands for every seed."""


def _causal_infogan(domain, seed: int = 0, **params):
    """Causal InfoGAN with its defaults (binary latent, T's graph, edge decoder); no training progress bar
    inside the harness's own."""
    from cigan.causal_infogan import CausalInfoGAN  # imported here: torch costs seconds at start-up

    return CausalInfoGAN(domain, seed=seed, progress=False, **params)


METHODS: dict[str, MethodSpec] = {
    "cigan": MethodSpec(_causal_infogan),
    "kmeans": MethodSpec(KMeansAbstraction, [{"n_clusters": k} for k in CLUSTER_COUNTS]),
    "temporal-kmeans": MethodSpec(TemporalKMeansAbstraction, [{"n_clusters": k} for k in CLUSTER_COUNTS]),
    "spectral": MethodSpec(SpectralAbstraction, [{"n_clusters": k} for k in CLUSTER_COUNTS]),
    "no-plan": MethodSpec(NoPlan, seeded=False),
    "straight": MethodSpec(Straight, seeded=False),
    "reachable-straight": MethodSpec(ReachableStraight, seeded=False),
}
BASELINES = ("kmeans", "temporal-kmeans", "spectral")
REFERENCES = ("no-plan", "straight", "reachable-straight")


def method_spec(name: str) -> MethodSpec:
    if name not in METHODS:
        raise CiganError(f"unknown method {name!r}, expected one of {', '.join(METHODS)}")
    return METHODS[name]
