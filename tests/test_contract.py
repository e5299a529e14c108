"""The estimator contract of `cigan.abstraction.Abstraction`: the constructor stores, fit checks, get_params /
with_params on every baseline and Causal InfoGAN, and the capabilities each declares."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from cigan.abstraction import Abstraction
from cigan.baselines import KMeansAbstraction, ReplayGraph, SpectralAbstraction, TemporalKMeansAbstraction
from cigan.data import Dataset
from cigan.domains import make_domain
from cigan.errors import CiganError
from cigan.evaluation.methods import BASELINES, method_spec

FAST = {SpectralAbstraction: {"n_fit": 600}}
"""Options that keep a baseline's fit short here."""
CLUSTERS = {method_spec(m).make: FAST.get(method_spec(m).make, {}) for m in BASELINES}
"""Every clustering baseline the registry has (`cigan.names.METHODS`): a new one is checked without a line here."""


@pytest.fixture(scope="module")
def domain():
    return make_domain("tunnels")


@pytest.fixture(scope="module")
def data(domain):
    return Dataset.generate(domain, 0)


@pytest.fixture(scope="module")
def pairs(data):
    rng = np.random.default_rng(1)
    obs = data.observations
    return obs[rng.choice(len(obs), 40)], obs[rng.choice(len(obs), 40)]


@pytest.fixture(scope="module")
def fitted(domain, data):
    return {cls: cls(domain, n_clusters=12, **kw).fit(data) for cls, kw in CLUSTERS.items()}


@pytest.fixture(scope="module")
def cigan(domain, data):
    from cigan.causal_infogan import CausalInfoGAN

    return CausalInfoGAN(domain, iterations=40, log_every=20, critic_iterations=0, progress=False).fit(data)


def same_plans(a, b) -> bool:
    return len(a) == len(b) and all((x is None and y is None) or (x is not None and y is not None
                                                                  and np.array_equal(x, y)) for x, y in zip(a, b))


# ---------------------------------------------------------------------- get_params
@pytest.mark.parametrize("cls", [*CLUSTERS, ReplayGraph])
def test_get_params_reads_the_constructor_back(domain, cls):
    model = cls(domain)
    params = model.get_params()
    assert "domain" not in params and set(params) == set(cls.param_names())
    assert type(model)(domain, **params).get_params() == params
    if cls is not ReplayGraph:  # the base class's parameters come through a subclass's **kwargs
        assert {"n_clusters", "epsilon", "seed", "decoder", "route_radius"} <= set(params)
    assert set(cls.PLAN_PARAMS) <= set(params)


def test_the_constructor_stores_and_fit_checks(domain, data):
    model = KMeansAbstraction(domain, decoder="no-such-decoder")  # stored as given, no error yet
    assert model.decoder == "no-such-decoder" and not model.is_fitted()
    with pytest.raises(CiganError, match="decoder must be one of centroids, routes, got 'no-such-decoder'"):
        model.fit(data)


def test_causal_infogan_stores_its_arguments_and_lists_the_training_fields(domain, data):
    from cigan.causal_infogan import CausalInfoGAN
    from cigan.model.config import TrainConfig

    model = CausalInfoGAN(domain, protocol="imagined", decoder="routes", hidden=16)  # bad together, not yet checked
    params = model.get_params()
    assert (params["protocol"], params["graph"], params["decoder"], params["hidden"]) == ("imagined", None,
                                                                                          "routes", 16)
    assert {f.name for f in dataclasses.fields(TrainConfig)} - {"seed"} <= set(params)
    assert CausalInfoGAN(domain, **params).train_config == model.train_config
    with pytest.raises(CiganError, match="imagined"):
        model.fit(data)


# ---------------------------------------------------------------------- with_params
@pytest.mark.parametrize("cls", list(CLUSTERS))
def test_with_params_replans_a_cluster_baseline_as_a_fit_would(domain, data, pairs, fitted, cls):
    model = fitted[cls]
    strict = model.with_params(epsilon=0.3)
    assert strict is not model and strict.centroids_ is model.centroids_ and model.epsilon == 0.05
    assert strict.graph_.epsilon == 0.3 and model.graph_.epsilon == 0.05
    np.testing.assert_array_equal(strict.graph_.transition, model.graph_.transition)
    refit = cls(domain, n_clusters=12, epsilon=0.3, **CLUSTERS[cls]).fit(data)
    assert same_plans(strict.plan_observations(*pairs), refit.plan_observations(*pairs))
    assert model.with_params(n_clusters=12).get_params() == model.get_params()  # an unchanged value passes
    with pytest.raises(CiganError, match="'n_clusters' changes what"):
        model.with_params(n_clusters=13)
    with pytest.raises(CiganError, match="no parameter 'n_clusterz'"):
        model.with_params(n_clusterz=13)
    with pytest.raises(CiganError, match="with_routes"):
        model.with_params(decoder="routes")  # the routes decoder's tables come from the training walks
    with pytest.raises(CiganError, match="not fitted"):
        cls(domain).with_params(epsilon=0.3)


@pytest.mark.parametrize("cls", [KMeansAbstraction, TemporalKMeansAbstraction])
def test_with_routes_equals_a_fit_that_decodes_by_routes(domain, data, pairs, fitted, cls):
    routed = fitted[cls].with_routes(data)
    assert routed.decoder == "routes" and fitted[cls].decoder == "centroids"
    refit = cls(domain, n_clusters=12, decoder="routes").fit(data)
    assert same_plans(routed.plan_observations(*pairs), refit.plan_observations(*pairs))
    back = routed.with_params(decoder="centroids", route_radius=0.01)
    assert same_plans(back.plan_observations(*pairs), fitted[cls].plan_observations(*pairs))
    assert back.routes_.route_radius == 0.01 and routed.routes_.route_radius == routed.route_radius


def test_with_params_on_the_replay_graph(domain, data, pairs):
    model = ReplayGraph(domain).fit(data)
    small = model.with_params(batch=4)
    assert small.batch == 4 and small.route_graph_ is model.route_graph_
    assert same_plans(small.plan_observations(*pairs), model.plan_observations(*pairs))
    with pytest.raises(CiganError, match="'route_radius' changes what ReplayGraph.fit learns"):
        model.with_params(route_radius=0.01)


def test_with_params_on_causal_infogan(cigan, pairs):
    other = cigan.with_params(decoder="edges", epsilon=0.1)
    assert other.model_ is cigan.model_ and other.planning_tables_ is cigan.planning_tables_
    assert (other.planning_decoder, other.epsilon, cigan.planning_decoder, cigan.epsilon) == ("edges", 0.1,
                                                                                              "routes", 0.05)
    assert other.graph_.epsilon == 0.1 and cigan.graph_.epsilon == 0.05
    assert same_plans(other.with_params(decoder="routes", epsilon=0.05).plan_observations(*pairs),
                      cigan.plan_observations(*pairs))
    assert cigan.with_options(n_samples=4).n_samples == 4  # the older name
    for name, value in (("latent", "onehot"), ("restarts", 3), ("hidden", 7)):
        with pytest.raises(CiganError, match=f"'{name}' changes what CausalInfoGAN.fit learns"):
            cigan.with_params(**{name: value})
    with pytest.raises(CiganError, match="critic"):  # trained without one: no imagined protocol
        cigan.with_params(protocol="imagined")


# ---------------------------------------------------------------------- capabilities
def test_the_capabilities_each_method_declares(domain, data, fitted, cigan):
    obs = data.observations[:30]
    for model in fitted.values():
        assert model.FAMILY == "cluster" and model.transition_graph() is model.graph_
        assert model.state_centres() is model.centroids_
        emb = model.embedding(obs)
        assert emb.shape == (30, len(model.centroids_)) and np.allclose(emb.sum(axis=1), 1)
    assert cigan.FAMILY == "generative" and cigan.transition_graph() is cigan.graph_
    np.testing.assert_array_equal(cigan.state_centres(), cigan.planning_tables_.routes.state_means)
    assert cigan.embedding(obs).shape[0] == 30 and not cigan.can_imagine and cigan.fitted_state() is None
    replay = ReplayGraph(domain)
    assert replay.FAMILY == "data-reference" and replay.planning_decoder is None
    assert replay.transition_graph() is None and replay.embedding(obs) is None and replay.state_centres() is None


@pytest.mark.parametrize("cls", [KMeansAbstraction, TemporalKMeansAbstraction])
def test_fitted_state_rebuilds_the_model(domain, pairs, fitted, cls):
    model = fitted[cls]
    back = cls.from_fitted_state(domain, model.fitted_state(), **model.get_params())
    assert same_plans(back.plan_observations(*pairs), model.plan_observations(*pairs))
    np.testing.assert_array_equal(back.encode(pairs[0]), model.encode(pairs[0]))


def test_spectral_has_no_fitted_state(domain, fitted):
    assert fitted[SpectralAbstraction].fitted_state() is None
    with pytest.raises(CiganError, match="cannot be rebuilt"):
        SpectralAbstraction.from_fitted_state(domain, {})


def test_an_abstraction_without_capabilities_answers_none(domain):
    class Bare(Abstraction):
        def __init__(self, domain, *, k: int = 1):
            self.domain, self.k = domain, k

        def fit(self, data):
            self.fitted_ = True
            return self

        encode = plan = decode = None

    bare = Bare(domain)
    assert bare.get_params() == {"k": 1} and bare.PLAN_PARAMS == () and bare.FAMILY is None
    assert bare.transition_graph() is None and bare.fitted_state() is None and bare.planning_decoder is None
    with pytest.raises(CiganError, match="'k' changes what Bare.fit learns"):
        bare.fit(None).with_params(k=2)
