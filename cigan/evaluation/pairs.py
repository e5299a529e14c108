"""Fixed, seeded dev and test sets of start/goal pairs.

Each split has its own seed and its own held-out random walks (never the training data of any seed); starts
and goals are observations drawn independently from them, so on tunnels about half of the pairs lie in
different rooms (answer: no plan). Hyper-parameters are chosen on dev and reported on test, never tuned on test.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from cigan.domains import PlanarDomain

SPLIT_SEEDS = {"dev": 1_000_003, "test": 2_000_029}
N_PAIRS = 400
N_HELD_OUT_WALKS = 200


@dataclass(frozen=True)
class EvaluationSet:
    split: str
    starts: np.ndarray
    goals: np.ndarray
    reachable: np.ndarray
    """Ground truth: can the goal be reached from the start at all?"""
    shortest: np.ndarray
    """Ground-truth geodesic distance (inf where unreachable)."""

    def __len__(self) -> int:
        return len(self.starts)


def make_evaluation_set(domain: PlanarDomain, split: str, n_pairs: int = N_PAIRS) -> EvaluationSet:
    if split not in SPLIT_SEEDS:
        raise ValueError(f"unknown split {split!r}, expected one of {sorted(SPLIT_SEEDS)}")
    seed = SPLIT_SEEDS[split]
    walks = domain.sample_trajectories(N_HELD_OUT_WALKS, seed=seed).reshape(-1, domain.obs_dim)
    rng = np.random.default_rng(seed + 1)
    starts = walks[rng.integers(len(walks), size=n_pairs)]
    goals = walks[rng.integers(len(walks), size=n_pairs)]
    shortest = domain.shortest_length(starts, goals)
    return EvaluationSet(split, starts, goals, np.isfinite(shortest), shortest)


@lru_cache(maxsize=32)
def _cached(domain_name: str, split: str) -> EvaluationSet:
    from cigan.domains import make_domain

    return make_evaluation_set(make_domain(domain_name), split)


def evaluation_set(domain: PlanarDomain, split: str) -> EvaluationSet:
    """The split's pairs for a domain (cached by domain name)."""
    return _cached(domain.name, split)
