"""Causal InfoGAN end to end on a small tunnels run: training raises the information bound, checkpoints round-trip
and refuse bad files (cigan.model.train, cigan.model.checkpoint, cigan.causal_infogan)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cigan.causal_infogan import CausalInfoGAN, straddling_share
from cigan.data import Dataset
from cigan.domains import make_domain
from cigan.errors import CiganError
from cigan.evaluation.methods import METHODS
from cigan.model import checkpoint
from cigan.model.config import TrainConfig

ITERATIONS = 400


@pytest.fixture(scope="module")
def domain():
    return make_domain("tunnels")


@pytest.fixture(scope="module")
def data(domain):
    return Dataset.generate(domain, 0)


@pytest.fixture(scope="module")
def fitted(domain, data):
    return CausalInfoGAN(domain, seed=0, iterations=ITERATIONS, log_every=50, progress=False).fit(data)


@pytest.fixture(scope="module")
def queries(data):
    rng = np.random.default_rng(0)
    obs = data.observations
    return obs[rng.choice(len(obs), 16)], obs[rng.choice(len(obs), 16)]


def test_training_raises_the_information_bound(fitted):
    mi = fitted.model_.history["loss_mi"]
    assert len(mi) == ITERATIONS // 50
    # the MI loss is minus the variational lower bound (up to the constant entropy): it must fall
    assert mi[-1] < mi[0] - 0.5, mi


def test_plans_begin_at_start_and_end_at_goal(fitted, queries):
    starts, goals = queries
    for graph in ("data", "model"):
        for decoder in ("edges", "generator", "sequential") if graph == "data" else ("edges",):
            a = fitted.with_params(graph=graph, decoder=decoder, n_samples=8)
            for s, g, p in zip(starts, goals, a.plan_observations(starts, goals)):
                if p is not None:
                    assert p.shape[1] == 2 and np.allclose(p[0], s) and np.allclose(p[-1], g)


def test_save_load_gives_identical_plans(fitted, data, queries, tmp_path, domain):
    rebuilt = CausalInfoGAN.from_model(domain, fitted.model_, data)  # the tables are a function of model + data
    for k, v in fitted.tables_.items():
        np.testing.assert_array_equal(rebuilt.tables_[k], v)
    fitted.save(tmp_path)
    assert (tmp_path / "model.safetensors").is_file() and (tmp_path / "config.json").is_file()
    loaded = CausalInfoGAN.load(tmp_path, domain)
    starts, goals = queries
    np.testing.assert_array_equal(loaded.encode(starts), fitted.encode(starts))
    for a, b in zip(fitted.plan_observations(starts, goals), loaded.plan_observations(starts, goals)):
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a, b)
    gen_a = CausalInfoGAN.load(tmp_path, domain, decoder="generator").plan_observations(starts, goals)
    gen_b = CausalInfoGAN.load(tmp_path, domain, decoder="generator").plan_observations(starts, goals)
    for a, b in zip(gen_a, gen_b):
        assert (a is None) == (b is None) and (a is None or np.array_equal(a, b))


def test_truncated_or_corrupted_checkpoint_raises(fitted, tmp_path, domain):
    fitted.save(tmp_path)
    weights = tmp_path / "model.safetensors"
    raw = weights.read_bytes()
    weights.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(CiganError, match="corrupted or truncated"):
        checkpoint.load(tmp_path, domain)
    weights.write_bytes(b"\xff" * 64)
    with pytest.raises(CiganError, match="corrupted or truncated"):
        checkpoint.load(tmp_path, domain)
    (tmp_path / "config.json").write_text("{not json")
    with pytest.raises(CiganError, match="not a valid checkpoint config"):
        checkpoint.load(tmp_path, domain)
    (tmp_path / "config.json").unlink()
    with pytest.raises(CiganError, match="not found"):
        checkpoint.load(tmp_path, domain)


def test_wrong_latent_domain_or_dimension_raises(fitted, tmp_path, domain):
    fitted.save(tmp_path)
    with pytest.raises(CiganError, match="latent"):
        checkpoint.load(tmp_path, domain, latent="onehot")
    with pytest.raises(CiganError, match="domain"):
        checkpoint.load(tmp_path, make_domain("door-key"))
    info = json.loads((tmp_path / "config.json").read_text())
    info["config"]["hidden"] = 50  # the weights no longer fit the architecture the config describes
    (tmp_path / "config.json").write_text(json.dumps(info))
    with pytest.raises(CiganError, match="dimension mismatch"):
        checkpoint.load(tmp_path, domain)


def test_config_is_validated():
    with pytest.raises(CiganError):
        TrainConfig(latent="ternary").validate()
    with pytest.raises(CiganError):
        TrainConfig(lr_g=0).validate()
    with pytest.raises(CiganError):
        TrainConfig.from_dict({"no_such_field": 1})
    cfg = TrainConfig(temperature=1.0, temperature_final=0.25, iterations=3)
    assert cfg.temperature_at(0) == 1.0 and abs(cfg.temperature_at(2) - 0.25) < 1e-12


def test_onehot_and_continuous_variants_run(domain, data, queries):
    starts, goals = queries
    for kwargs in ({"latent": "onehot", "n_states": 8}, {"latent": "continuous", "code_dim": 2},
                   {"variant": "infogan", "graph": "data"}, {"variant": "gan", "graph": "data"}):
        a = CausalInfoGAN(domain, seed=1, iterations=20, progress=False, n_samples=4, **kwargs).fit(data)
        plans = a.plan_observations(starts[:5], goals[:5])
        assert len(plans) == 5


def test_model_graph_needs_a_transition_model(domain, data):
    with pytest.raises(CiganError, match="transition model"):
        CausalInfoGAN(domain, variant="infogan", graph="model").fit(data)  # refused before any training


def test_straddling_share_and_registry():
    assert straddling_share(np.array([0, 0, 0, 1, 1]), np.array([1, 1, 0, 0, 0])) == pytest.approx(0.2)
    assert "cigan" in METHODS


def test_networks_see_range_scaled_observations(fitted, data, tmp_path, domain):
    model = fitted.model_
    obs = data.observations
    span = obs.max(0) - obs.min(0)
    np.testing.assert_array_equal(model.obs_shift.numpy(), 0.0)  # "range" scaling: equal widths, no shift
    np.testing.assert_allclose(model.obs_scale.numpy(), span / span.max(), rtol=1e-5)
    import torch

    x = torch.as_tensor(obs[:5], dtype=torch.float32)
    np.testing.assert_allclose(model.from_net(model.to_net(x)).numpy(), obs[:5], atol=1e-5)
    # Q is applied to the scaled input
    np.testing.assert_allclose(model.posterior_params(obs[:5]).numpy(),
                               model.posterior(model.to_net(x)).detach().numpy(), atol=1e-6)
    loaded = CausalInfoGAN.load(fitted.save(tmp_path / "m"), domain)
    np.testing.assert_array_equal(loaded.model_.obs_scale.numpy(), model.obs_scale.numpy())


def test_the_training_callback_sees_progress_and_can_stop(domain, data):
    seen = []

    def callback(model, iteration, losses):
        seen.append((iteration, sorted(losses)))
        return iteration < 100

    from cigan.model.train import train

    model = train(domain, data, TrainConfig(iterations=400, log_every=50, critic_iterations=0), progress=False,
                  callback=callback)  # no critic: the GAN loop's callback is what is tested
    assert [it for it, _ in seen] == [50, 100]
    assert "loss_real_mi" in seen[0][1] and model.history["iteration"] == [50, 100]


def test_restarts_keep_the_best_on_dev(domain, data, tmp_path):
    model = CausalInfoGAN(domain, seed=0, iterations=20, log_every=10, progress=False, restarts=2,
                          restart_target=1.01, decoder="edges").fit(data)  # target > 100%: both are trained
    assert len(model.restart_dev_) == 2
    assert model.dev_feasibility() == pytest.approx(max(model.restart_dev_))
    assert model.model_.config.seed in (0, 1000)
    loaded = CausalInfoGAN.load(model.save(tmp_path / "ckpt"), domain)  # the dev scores travel with the checkpoint
    assert loaded.restart_dev_ == model.restart_dev_
    with pytest.raises(CiganError, match="restarts"):
        CausalInfoGAN(domain, restarts=0).fit(data)


def test_the_protocol_sets_the_default_graph_and_decoder(domain, data):
    data_model = CausalInfoGAN(domain, progress=False)
    assert (data_model.protocol, data_model.planning_graph, data_model.planning_decoder) == ("data", "data", "routes")
    assert (data_model.graph, data_model.decoder) == (None, None)  # stored as given
    imagined = CausalInfoGAN(domain, protocol="imagined", progress=False)
    assert (imagined.planning_graph, imagined.planning_decoder) == ("hallucinated", "generator")
    assert CausalInfoGAN(domain, protocol="imagined", decoder="sequential").planning_decoder == "sequential"
    for reads_data in ({"decoder": "routes"}, {"decoder": "edges"}, {"graph": "data"}):
        with pytest.raises(CiganError, match="imagined"):
            CausalInfoGAN(domain, protocol="imagined", **reads_data).fit(data)
    with pytest.raises(CiganError, match="transition model"):  # T's graph needs a T; the hallucinated one does not
        CausalInfoGAN(domain, protocol="imagined", graph="model", variant="infogan").fit(data)
    assert CausalInfoGAN(domain, protocol="imagined", variant="infogan").planning_graph == "hallucinated"
    with pytest.raises(CiganError, match="protocol"):
        CausalInfoGAN(domain, protocol="dreamt").fit(data)


def test_a_new_protocol_brings_its_own_graph_and_decoder(fitted, queries, tmp_path, domain):
    imagined = fitted.with_options(protocol="imagined", n_samples=4)  # with_options: with_params's older name
    assert (imagined.planning_graph, imagined.planning_decoder) == ("hallucinated", "generator")
    starts, goals = queries
    assert len(imagined.plan_observations(starts, goals)) == len(starts)
    back = imagined.with_params(protocol="data")
    assert (back.planning_graph, back.planning_decoder) == ("data", "routes")
    imagined.save(tmp_path)
    loaded = CausalInfoGAN.load(tmp_path, domain)
    assert (loaded.protocol, loaded.planning_graph, loaded.planning_decoder, loaded.n_samples) == (
        "imagined", "hallucinated", "generator", 4)
    assert CausalInfoGAN.load(tmp_path, domain, protocol="data").planning_decoder == "routes"
