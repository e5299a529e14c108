"""The batched ensemble (`cigan.model.ensemble`) trains each member as `train()` trains it alone — bit for bit where
the CPU's batched kernels round as the single ones do, within `ROUNDING` otherwise: same weights, same loss
history, same plans — for the default recipe, door-key's key noise, the other latents and
variants, and restarts through `CausalInfoGAN.fit_together`."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from benchmark_modules import load_benchmark

from cigan.causal_infogan import CausalInfoGAN
from cigan.data import Dataset
from cigan.domains import make_domain
from cigan.errors import CiganError
from cigan.model.config import TrainConfig
from cigan.model.ensemble import train_ensemble
from cigan.model.train import train

SEEDS = (0, 7)


ROUNDING = 1e-6
"""Bit for bit on the CPU the ensemble was checked on; on an AMD EPYC (2026-12-18) one batched product (T's first
layer) rounds differently, 1.5e-8 after 40 iterations. A wrong gradient, seed or Adam state differs by far more."""


def assert_same_model(a, b):
    sa, sb = a.state_dict(), b.state_dict()
    assert sa.keys() == sb.keys()
    for k in sa:
        if not torch.equal(sa[k], sb[k]):
            diff = (sa[k].double() - sb[k].double()).abs().max().item()
            assert diff <= ROUNDING, f"{k}: max diff {diff}"
    assert a.history.keys() == b.history.keys()
    assert np.allclose(np.asarray(_numbers(a.history), float), np.asarray(_numbers(b.history), float),
                       rtol=1e-5, atol=ROUNDING)


def _numbers(history: dict) -> list[float]:
    """Every number in a loss history (name → list of numbers), in order."""
    return [float(x) for k in sorted(history) for x in history[k]]


@pytest.mark.parametrize("domain_name,options", [
    ("tunnels", {}),  # the default recipe (binary latent, IIC term, self-consistency)
    ("door-key", {}),  # key noise drawn from each member's generator
    ("tunnels", {"latent": "onehot", "instance_noise": 0.1, "coverage_weight": 0.5}),
    ("tunnels", {"latent": "continuous", "variant": "infogan"}),
], ids=["tunnels", "door-key", "onehot-noise-coverage", "continuous-infogan"])
def test_each_member_is_bit_for_bit_its_own_run(domain_name, options):
    domain = make_domain(domain_name)
    datas = [Dataset.generate(domain, s) for s in SEEDS]
    configs = [TrainConfig(seed=s, iterations=40, log_every=20, critic_iterations=0, **options) for s in SEEDS]
    alone = [train(domain, d, c, progress=False) for d, c in zip(datas, configs)]
    together = train_ensemble(domain, datas, configs)
    for a, b in zip(alone, together):
        assert_same_model(a, b)
    assert not torch.equal(together[0].generator.g1[0].weight, together[1].generator.g1[0].weight)


def test_fit_together_keeps_the_same_restarts_and_plans_as_fit():
    domain = make_domain("tunnels")
    datas = [Dataset.generate(domain, s) for s in SEEDS]
    # the edges decoder: dev scoring of each restart in a second or so (routes build per-state graphs)
    kw = dict(iterations=40, critic_iterations=0, restarts=2, restart_target=0.99, progress=False, decoder="edges")
    alone = [CausalInfoGAN(domain, seed=s, **kw).fit(d) for s, d in zip(SEEDS, datas)]
    together = CausalInfoGAN.fit_together([CausalInfoGAN(domain, seed=s, **kw) for s in SEEDS], datas)
    starts, goals = datas[0].o[:40], datas[1].o[:40]
    for a, b in zip(alone, together):
        assert a.restart_dev_ == b.restart_dev_ and len(a.restart_dev_) == 2  # 40 iterations never reach 99%
        assert_same_model(a.model_, b.model_)
        for p, q in zip(a.plan_observations(starts, goals), b.plan_observations(starts, goals)):
            assert (p is None and q is None) or np.array_equal(p, q)


def test_members_must_differ_in_their_seed_only():
    domain = make_domain("tunnels")
    data = Dataset.generate(domain, 0)
    with pytest.raises(CiganError, match="seed only"):
        train_ensemble(domain, [data, data], [TrainConfig(seed=0, iterations=5), TrainConfig(seed=1, iterations=6)])
    with pytest.raises(CiganError, match="MLP"):
        train_ensemble(domain, [data], [TrainConfig(seed=0, iterations=5, network="dcgan")])


def test_two_threads_give_the_same_members_as_one():
    """The batched products have work for several threads (TrainConfig.num_threads): split over two they must
    round as on one (bit for bit on the AMD EPYC this was checked on, within ROUNDING elsewhere), or a run's
    models would depend on its thread count."""
    domain = make_domain("door-key")
    datas = [Dataset.generate(domain, s) for s in SEEDS]
    one, two = (train_ensemble(domain, datas, [TrainConfig(seed=s, iterations=20, log_every=10, critic_iterations=0,
                                                           num_threads=k) for s in SEEDS]) for k in (1, 2))
    for a, b in zip(one, two):
        assert_same_model(a, b)


def test_the_scaling_benchmark_times_every_size_and_thread_count(tmp_path):
    """benchmarks/ensemble_scaling.py end to end, shortened: the reference, train() and each ensemble size on one
    thread and on torch's default, in one JSON."""
    scaling = load_benchmark("ensemble_scaling")
    out = tmp_path / "scaling.json"
    scaling.main(scaling.Args(members=[1, 2], iterations=3, rounds=1, out=out))
    rows = json.loads(out.read_text())["rows"]
    threads = sorted({1, torch.get_num_threads()})
    assert [(r["what"], r["members"], r["threads"]) for r in rows] == (
        [("reference", 1, 1), ("train", 1, 1)] + [("ensemble", e, k) for e in (1, 2) for k in threads])
    assert all(r["model_iterations_per_s"] > 0 for r in rows)
