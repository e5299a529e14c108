"""The one interface that Causal InfoGAN and every baseline implement: fit / encode / plan / decode.

The evaluation harness and the explorer talk only to this interface, so comparing two methods is one line.
Following scikit-learn's estimator contract, constructor arguments are stored unchanged and learned
attributes (ending in `_`) are set only by `fit`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Sequence

import numpy as np

from cigan.data import Dataset
from cigan.domains import PlanarDomain


class Abstraction(ABC):
    """A learned map from observations to abstract states, with planning in the abstract space."""

    domain: PlanarDomain

    @abstractmethod
    def fit(self, data: Dataset) -> "Abstraction":
        """Learn the abstraction from the domain's training data. Returns self."""

    @abstractmethod
    def encode(self, obs: np.ndarray) -> np.ndarray:
        """Abstract states of observations (n, obs_dim): integer ids for discrete abstractions."""

    @abstractmethod
    def plan(self, s_start: np.ndarray, s_goal: np.ndarray) -> list[Sequence | None]:
        """For each pair of abstract states, a sequence of abstract states from start to goal, or None."""

    @abstractmethod
    def decode(self, paths: list[Sequence | None], starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray | None]:
        """Turn abstract plans into observation waypoints (m, obs_dim) that begin at the start and end at the goal."""

    def plan_observations(self, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray | None]:
        """encode → plan → decode for a batch of start/goal observations."""
        starts = np.asarray(starts, dtype=np.float64)
        goals = np.asarray(goals, dtype=np.float64)
        return self.decode(self.plan(self.encode(starts), self.encode(goals)), starts, goals)
