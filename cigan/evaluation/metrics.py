"""Scores of one method's plans on one evaluation set, from the exact oracle."""

from __future__ import annotations

import numpy as np

from cigan.domains import PlanarDomain, Verdict
from cigan.evaluation.pairs import EvaluationSet


def score(domain: PlanarDomain, pairs: EvaluationSet, plans: list[np.ndarray | None]) -> tuple[dict, list[Verdict]]:
    """feasibility: share of pairs answered correctly (a feasible plan, or "no plan" for an unreachable goal);
    reach_rate: share of reachable pairs with a feasible plan; no_plan_correct: share of "no plan" answers that
    were right; unreachable_detected: share of unreachable pairs answered "no plan"; path_length_ratio: median of
    plan length / shortest length over the feasible plans of reachable pairs (1.0 is optimal)."""
    verdicts = domain.check_plans(pairs.starts, pairs.goals, plans, reachable=pairs.reachable)
    ok = np.array([v.feasible for v in verdicts])
    none = np.array([p is None for p in plans])
    reach = pairs.reachable
    good = ok & reach & ~none & (pairs.shortest > 1e-9)
    ratio = np.array([v.length for v in verdicts])[good] / pairs.shortest[good]

    def share(mask: np.ndarray, within: np.ndarray) -> float | None:
        return float(mask[within].mean()) if within.any() else None

    return {
        "feasibility": float(ok.mean()),
        "reach_rate": share(ok, reach),
        "no_plan_correct": share(~reach, none),
        "unreachable_detected": share(none, ~reach),
        "path_length_ratio": float(np.median(ratio)) if len(ratio) else None,
        "n_pairs": int(len(ok)),
        "n_unreachable": int((~reach).sum()),
    }, verdicts
