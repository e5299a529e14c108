"""Training data: random-walk trajectories (or recorded episodes, `cigan.sources`) and the pairs (o_t, o_{t+k})
they yield."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cigan.domains import PlanarDomain


@dataclass
class Dataset:
    """Everything a method may learn from. Generated from one seed; identical for the same seed."""

    trajectories: np.ndarray
    """(N, T, obs_dim) random walks."""
    o: np.ndarray
    """(P, obs_dim) first observation of each training pair."""
    o_next: np.ndarray
    """(P, obs_dim) the observation k steps later."""
    index: np.ndarray
    """(P, 3) (trajectory, t, t + k) of each pair."""
    seed: int
    lengths: np.ndarray | None = None
    """(N,) valid steps of each row (recorded episodes, padded by their last observation), or None: all T."""

    @classmethod
    def generate(cls, domain: PlanarDomain, seed: int) -> "Dataset":
        walks, lengths = domain.training_walks(seed)
        return cls.from_trajectories(domain, walks, seed, lengths=lengths)

    @classmethod
    def from_trajectories(cls, domain: PlanarDomain, trajectories: np.ndarray, seed: int, *,
                          lengths: np.ndarray | None = None) -> "Dataset":
        """The dataset of given walks (N, T, obs_dim), its training pairs drawn as `generate` draws them."""
        # The pair seed is derived from, but distinct from, the walk seed so that the two streams never align.
        o, o_next, index = domain.training_pairs(trajectories, seed=seed + 7919, lengths=lengths)
        return cls(trajectories, o, o_next, index, seed, lengths)

    @property
    def observations(self) -> np.ndarray:
        """All observations, (N·T, obs_dim) (padded steps of recorded episodes included: shapes stay (N, T))."""
        return self.trajectories.reshape(-1, self.trajectories.shape[-1])
