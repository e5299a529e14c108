"""The best-on-dev rule shared by the harness, `cigan plan` and Causal InfoGAN's restarts
(`cigan.evaluation.selection`)."""

from __future__ import annotations

import numpy as np

from cigan.baselines import KMeansAbstraction
from cigan.data import Dataset
from cigan.domains import make_domain
from cigan.evaluation.selection import BestOnDev, dev_feasibility


def test_best_on_dev_keeps_the_first_of_ties_and_stops_at_the_target():
    chooser = BestOnDev()
    for name, score in (("a", 0.5), ("b", 0.7), ("c", 0.7), ("d", 0.6)):
        assert not chooser.offer(name, score)
    assert (chooser.best, chooser.best_score, chooser.best_index, chooser.scores) == ("b", 0.7, 1, [0.5, 0.7, 0.7,
                                                                                                   0.6])
    rng = np.random.default_rng(0)
    for _ in range(50):  # the same choice as numpy's argmax (the rule the harness used)
        scores = rng.integers(0, 4, size=6) / 4
        chooser = BestOnDev()
        for i, s in enumerate(scores):
            chooser.offer(i, s)
        assert chooser.best == int(np.argmax(scores))
    target = BestOnDev(target=0.9)
    assert [target.offer(i, s) for i, s in enumerate((0.2, 0.95))] == [False, True] and target.best == 1


def test_dev_feasibility_is_the_harness_score():
    from cigan.evaluation.metrics import score
    from cigan.evaluation.pairs import evaluation_set

    domain = make_domain("tunnels")
    dev = evaluation_set(domain, "dev")
    model = KMeansAbstraction(domain, n_clusters=12).fit(Dataset.generate(domain, 0))
    assert dev_feasibility(domain, model) == score(domain, dev, model.plan_observations(dev.starts,
                                                                                        dev.goals))[0]["feasibility"]


def test_a_lone_candidate_is_kept_unscored_and_restarts_step_the_seed():
    from cigan.evaluation.selection import RESTART_SEED_STEP, Restarts
    from cigan.model.config import TrainConfig

    def never():
        raise AssertionError("a lone candidate is not scored")

    lone = BestOnDev(target=0.9, count=1)
    assert lone.offer("a", never) and lone.best == "a" and lone.scores == []
    lazy = BestOnDev(count=2)
    assert not lazy.offer("a", lambda: 0.5) and not lazy.offer("b", 0.75) and (lazy.best, lazy.scores) == ("b",
                                                                                                         [0.5, 0.75])
    restarts = Restarts(TrainConfig(seed=3, iterations=10), 3, 0.99)
    assert [restarts.config(k).seed for k in range(3)] == [3 + k * RESTART_SEED_STEP for k in range(3)]
    assert restarts.config(2).iterations == 10 and restarts.target == 0.99
