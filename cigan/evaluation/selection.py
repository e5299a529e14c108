"""Choosing on the dev pairs: one score (`dev_feasibility`) and one rule (`BestOnDev`) for the harness's
hyper-parameter sweep, `cigan plan`'s choice of clusters and Causal InfoGAN's restarts. The test pairs are never
looked at here."""

from __future__ import annotations

from typing import Generic, TypeVar

from cigan.domains import PlanarDomain

T = TypeVar("T")

__all__ = ["BestOnDev", "dev_feasibility"]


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
    caller can stop making candidates."""

    def __init__(self, target: float | None = None) -> None:
        self.target = target
        self.scores: list[float] = []
        """Every offered score, in order."""
        self.best: T | None = None
        self.best_score: float | None = None
        self.best_index: int | None = None

    def offer(self, candidate: T, score: float) -> bool:
        """Record `candidate` with its dev `score`; True when `score` reaches the target (no more needed)."""
        self.scores.append(float(score))
        if self.best_score is None or score > self.best_score:
            self.best, self.best_score, self.best_index = candidate, float(score), len(self.scores) - 1
        return self.target is not None and score >= self.target
