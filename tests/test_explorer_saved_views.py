"""Saved views (explorer.saved_views): the shipped files equal a fresh computation, a tab draws them before its
models load and plans once they have, and a stale or broken file is never used."""

from __future__ import annotations

import shutil
import threading
import time

import numpy as np
import pytest

from cigan.evaluation import evaluation_set
from explorer import saved_views
from explorer.app import Explorer
from explorer.derived import model_views
from explorer.registry import ModelRegistry
from explorer.testing import click_message, open_tab

SHIPPED_DOMAINS = ["tunnels", "door-key", "rescaled-door-key", "maze:four-rooms", "maze:serpentine", "maze:spiral"]


@pytest.fixture(scope="module")
def registry():
    r = ModelRegistry(cache_dir=None, extra_domains=SHIPPED_DOMAINS)
    yield r
    r.close()


@pytest.mark.parametrize("domain_name", SHIPPED_DOMAINS)
def test_shipped_views_equal_a_fresh_computation(registry, domain_name):
    """If this fails, a shipped model, baseline fit or the views' code changed: run `python -m explorer.saved_views`
    (and bump saved_views.VERSION if the code did)."""
    domain = registry.domain(domain_name)
    sample = registry.sample(domain_name)
    for method in registry.default_pair(domain_name):
        name = registry.views_key(domain_name, method)
        saved = saved_views.load([saved_views.SHIPPED], name, domain, sample)
        assert saved is not None, f"{domain_name} {method}: no shipped views {name} (python -m explorer.saved_views)"
        fresh = model_views(domain, registry.get(domain_name, method), sample)
        assert saved.model is None and saved.n_states == fresh.n_states and saved.family == fresh.family
        assert len(saved.cluster_images) == len(fresh.cluster_images)
        for a, b in zip(saved.cluster_images, fresh.cluster_images):
            assert np.array_equal(a, b)
        np.testing.assert_allclose(saved.latent.points, fresh.latent.points, atol=1e-6)
        np.testing.assert_allclose(saved.latent.nodes, fresh.latent.nodes, atol=1e-6)
        assert np.array_equal(np.asarray(saved.latent.states), np.asarray(fresh.latent.states))
        np.testing.assert_allclose(saved.centres, fresh.centres, atol=1e-12)
        np.testing.assert_allclose(saved.transition, fresh.transition, atol=1e-7)
        assert saved.epsilon == fresh.epsilon and saved.epsilon_tunable == fresh.epsilon_tunable
        probe = sample[:5]  # the saved PCA projects new points as the fresh one does
        saved.latent.model = fresh.model
        np.testing.assert_allclose(saved.latent.project(probe), fresh.latent.project(probe), atol=1e-6)


def test_key_follows_the_checkpoint_bytes_and_stale_files_are_ignored(registry, tmp_path):
    domain = registry.domain("tunnels")
    method = registry.default_pair("tunnels")[0]
    ckpt = registry.catalogue.checkpoint(method.split(":", 1)[1]).path
    copy = tmp_path / "ckpt"
    shutil.copytree(ckpt, copy)
    name = saved_views.key(domain, method, checkpoint=copy)
    assert name == registry.views_key("tunnels", method)
    (copy / "config.json").write_text((copy / "config.json").read_text() + " ")
    assert saved_views.key(domain, method, checkpoint=copy) != name  # any change to the model: a new file
    assert saved_views.key(domain, "spectral") is None  # nothing identifies its fit: never saved
    sample = registry.sample("tunnels")
    views = model_views(domain, registry.get("tunnels", method), sample)
    path = saved_views.save(tmp_path / "cache", name, views)
    assert path is not None and saved_views.load([tmp_path / "cache"], name, domain, sample) is not None
    assert saved_views.load([tmp_path / "cache"], name, domain, sample[:100]) is None  # other data points
    path.write_bytes(path.read_bytes()[:200])  # a truncated file is skipped, the next folder tried
    assert saved_views.load([tmp_path / "cache"], name, domain, sample) is None
    got = saved_views.load([tmp_path / "cache", saved_views.SHIPPED], name, domain, sample)
    assert got is not None and got.n_states == views.n_states
    old = saved_views.VERSION
    try:
        saved_views.VERSION = old + 1  # files of an older version are not read
        assert saved_views.load([saved_views.SHIPPED], name, domain, sample) is None
    finally:
        saved_views.VERSION = old


def test_a_tab_draws_saved_views_before_the_models_load_and_plans_after(monkeypatch, tmp_path):
    release = threading.Event()
    build = ModelRegistry._build

    def slow_build(self, domain_name, method):
        release.wait(60)  # the models load only when the test says so
        return build(self, domain_name, method)

    monkeypatch.setattr(ModelRegistry, "_build", slow_build)
    app = Explorer("tunnels", port=0, cache_dir=tmp_path)
    try:
        client, view = open_tab(app)
        drawn = {"/map0/layer0/clusters", "/map1/layer0/clusters", "/latent0/nodes", "/latent1/nodes"}
        assert client.wait_for(lambda: drawn <= {m.get("name") for m in client.received}, 20)
        deadline = time.time() + 20
        assert all(p.views.model is None for p in view.panes) and not view.loaded
        assert all("loading" in p.title_text() for p in view.panes)
        dev = evaluation_set(view.domain, "dev")
        layout = view.layout
        for obs in (dev.starts[0], dev.goals[0]):  # a start and a goal clicked while the models load
            world = layout.to_world(0, obs)[0]
            client.send(click_message(world + np.array([0.0, 0.0, 3.0]), world))
        while view.state.goal is None and time.time() < deadline:
            time.sleep(0.02)
        assert view.state.goal is not None and view.state.plans == []  # taken, not planned yet
        release.set()
        deadline = time.time() + 60
        while not (view.loaded and len(view.state.plans) == 2) and time.time() < deadline:
            time.sleep(0.05)
        assert view.loaded and len(view.state.plans) == 2  # planned once the models are in
        assert all(p.views.model is not None for p in view.panes)
        client.close()
    finally:
        release.set()
        app.stop()


def test_a_tab_is_registered_before_it_draws(monkeypatch, tmp_path):
    """Saved views are drawn at once, so a click can come as soon as the first messages do: the tab must already
    be the app's (a click for a client without a tab is dropped; the launch benchmark once lost its clicks so)."""
    from explorer.view import ClientView

    registered = []
    original = ClientView.open

    def spy(self):
        registered.append(self.app.tabs.get(self.client.client_id) is self)
        original(self)

    monkeypatch.setattr(ClientView, "open", spy)
    app = Explorer("tunnels", port=0, cache_dir=tmp_path)
    try:
        client, _ = open_tab(app)
        client.close()
    finally:
        app.stop()
    assert registered == [True]
