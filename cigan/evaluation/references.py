"""Trivial reference planners, scored on the same pairs as every method so each number can be read against them.

- `no-plan`: always answers "no plan" (right exactly on the unreachable pairs);
- `straight`: a straight segment from start to goal;
- `reachable-straight`: "no plan" when the goal is unreachable (ground truth, i.e. the other tunnel room),
  else a straight segment. It uses the oracle's knowledge, so it is an upper reference for naive planning.
"""

from __future__ import annotations

import numpy as np

from cigan.data import Dataset
from cigan.domains import PlanarDomain


class NoPlan:
    def __init__(self, domain: PlanarDomain, **_: object) -> None:
        self.domain = domain

    def fit(self, data: Dataset) -> "NoPlan":
        return self

    def plan_observations(self, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray | None]:
        return [None] * len(starts)


class Straight(NoPlan):
    def plan_observations(self, starts, goals):
        return [np.stack([s, g]) for s, g in zip(starts, goals)]


class ReachableStraight(NoPlan):
    def plan_observations(self, starts, goals):
        reach = self.domain.reachable(starts, goals)
        return [np.stack([s, g]) if r else None for s, g, r in zip(starts, goals, reach)]
