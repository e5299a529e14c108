"""Choosing on the dev pairs: one score (`dev_feasibility`) and one rule (`BestOnDev`) for the harness's
hyper-parameter sweep, `cigan plan`'s choice of clusters and Causal InfoGAN's restarts (`Restarts`). The test pairs
are never looked at here."""

from __future__ import annotations

from dataclasses import replace
from typing import Callable, Generic, TypeVar

from cigan.domains import PlanarDomain
from cigan.model.config import TrainConfig

T = TypeVar("T")

RESTART_SEED_STEP = 1000
"""Restart k trains with seed + k · RESTART_SEED_STEP (far from the next seeds of a 5-seed benchmark)."""

__all__ = ["BestOnDev", "Restarts", "dev_feasibility", "RESTART_SEED_STEP"]


def dev_feasibility(domain: PlanarDomain, model) -> float:
    """Share of the domain's fixed dev pairs (`cigan.evaluation.pairs`) that `model`'s plans answer correctly
    (the oracle's feasibility)."""
    from cigan.evaluation.metrics import score
    from cigan.evaluation.pairs import evaluation_set

    dev = evaluation_set(domain, "dev")
    return score(domain, dev, model.plan_observations(dev.starts, dev.goals))[0]["feasibility"]


class BestOnDev(Generic[T]):
    """The best of candidates offered one at a time with their dev score: a higher score replaces the best, a
    tie keeps the earlier one (as `numpy.argmax`). With a `target`, `offer` says when a score reaches it, so the
    caller can stop making candidates. With `count` 1 there is nothing to choose: the lone candidate is kept
    unscored (a score given as a function is not called)."""

    def __init__(self, target: float | None = None, *, count: int | None = None) -> None:
        self.target = target
        self.count = count
        self.scores: list[float] = []
        """Every score taken, in order (empty for a lone candidate)."""
        self.best: T | None = None
        self.best_score: float | None = None
        self.best_index: int | None = None

    def offer(self, candidate: T, score: float | Callable[[], float]) -> bool:
        """Record `candidate` with its dev `score` (a number, or a function that computes it); True when no
        further candidate is needed (the score reaches the target, or `count` is 1)."""
        if self.count == 1:
            self.best, self.best_index = candidate, 0
            return True
        score = float(score() if callable(score) else score)
        self.scores.append(score)
        if self.best_score is None or score > self.best_score:
            self.best, self.best_score, self.best_index = candidate, score, len(self.scores) - 1
        return self.target is not None and score >= self.target


class Restarts(BestOnDev[T]):
    """The restarts of one fit: restart k trains with `config` but seed + k · RESTART_SEED_STEP; each trained
    model is offered with its dev score, the best is kept, and none is trained after one reaches `target`."""

    def __init__(self, config: TrainConfig, count: int, target: float) -> None:
        super().__init__(target, count=count)
        self.base = config

    def config(self, k: int) -> TrainConfig:
        """The training config of restart k."""
        return replace(self.base, seed=self.base.seed + RESTART_SEED_STEP * k)
