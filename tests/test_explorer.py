"""The explorer's logic without a browser: picking, planning on click, verdict words, per-tab state, the graph's ε,
the model registry (baselines, fit cache, Causal InfoGAN checkpoints), and the real server driven by a
programmatic websocket client (explorer.testing.FakeClient)."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from cigan.abstraction import Abstraction
from cigan.errors import CiganError
from cigan.names import PROTOCOLS
from explorer import fitcache
from explorer.colouring import WALL, cluster_raster, colour_points, palette
from explorer.export import plan_document, plan_json
from explorer.graph import extract_edges, state_centres, strength_class
from explorer.latent import latent_view
from explorer.layout import MapLayout, pickable_layers
from explorer.registry import ModelRegistry, discover_checkpoints
from explorer.scores import load_scores
from explorer.session import SessionStore, TabState, plan_all

K = 8  # few clusters: every fit here takes well under a second


@pytest.fixture(scope="module")
def registry(tmp_path_factory):
    return ModelRegistry(n_clusters=K, cache_dir=tmp_path_factory.mktemp("cache"))


@pytest.fixture(scope="module")
def models(registry):
    return [(m, registry.label(m, "tunnels"), registry.get("tunnels", m)) for m in ("kmeans", "temporal-kmeans")]


def top_ray(layout: MapLayout, map_index: int, x: float, y: float, height: float = 3.0):
    """A click ray straight down onto (x, y) of map copy `map_index`."""
    return np.array([layout.centres_x[map_index] + x, y, height]), np.array([0.0, 0.0, -1.0])


class NeverPlans(Abstraction):
    """An abstraction that answers "no plan" to everything."""

    def __init__(self, domain):
        self.domain = domain

    def fit(self, data):
        return self

    def encode(self, obs):
        return np.zeros(len(obs), dtype=int)

    def plan(self, s_start, s_goal):
        return [None] * len(s_start)

    def decode(self, paths, starts, goals):
        return [None] * len(paths)


# ---------------------------------------------------------------------- planning and verdicts
def test_a_start_goal_pair_gives_a_plan_and_verdict_for_both_methods(tunnels, models):
    start, goal = np.array([-0.5, 0.5]), np.array([-0.5, 0.8])  # same room, same side of the divider
    plans = plan_all(tunnels, models, start, goal)
    assert [p.method for p in plans] == ["kmeans", "temporal-kmeans"]
    for p in plans:
        assert p.headline in ("feasible", "infeasible", "no plan")
        assert p.text().startswith(p.headline)
        if p.waypoints is not None:
            np.testing.assert_allclose(p.waypoints[0], start)
            np.testing.assert_allclose(p.waypoints[-1], goal)
            assert "length" in p.text()
        assert np.isclose(p.shortest, 0.3)


def test_an_infeasible_plan_names_the_wall_it_crosses(tunnels, models):
    # across the top divider: every K-means plan with k = 8 cuts through it or goes round the tunnel
    plans = plan_all(tunnels, models, np.array([-0.5, 0.5]), np.array([0.5, 0.5]))
    for p in plans:
        if p.headline == "infeasible":
            assert "crosses wall" in p.text() or "horizon" in p.text()


def test_no_plan_says_whether_it_is_correct(tunnels):
    never = [("never", "never", NeverPlans(tunnels))]
    unreachable = plan_all(tunnels, never, np.array([-0.5, 0.5]), np.array([-0.5, -0.5]))[0]
    assert unreachable.headline == "no plan" and "correct" in unreachable.text()
    assert not np.isfinite(unreachable.shortest)
    reachable = plan_all(tunnels, never, np.array([-0.5, 0.5]), np.array([-0.5, 0.8]))[0]
    assert reachable.headline == "no plan" and "wrong" in reachable.text()


# ---------------------------------------------------------------------- clicks
def test_a_click_in_a_wall_says_which_wall_and_changes_nothing(tunnels):
    layout, state = MapLayout(tunnels), TabState("tunnels", ["kmeans", "kmeans"])
    out = state.click(tunnels, layout.pick(*top_ray(layout, 0, 0.3, -0.1)))
    assert out.kind == "refused" and "inside wall 'meridian'" in out.message
    assert state.start is None


def test_a_click_off_the_map_says_so_and_far_clicks_are_ignored(tunnels):
    layout, state = MapLayout(tunnels), TabState("tunnels", ["kmeans", "kmeans"])
    out = state.click(tunnels, layout.pick(*top_ray(layout, 0, -1.3, 0.0)))
    assert out.kind == "refused" and "off the map" in out.message
    assert state.click(tunnels, layout.pick(*top_ray(layout, 0, 0.0, 9.0))).kind == "ignored"


def test_start_then_goal_then_a_new_start(tunnels):
    layout, state = MapLayout(tunnels), TabState("tunnels", ["kmeans", "kmeans"])
    assert state.click(tunnels, layout.pick(*top_ray(layout, 1, -0.5, 0.5))).kind == "start"
    assert state.click(tunnels, layout.pick(*top_ray(layout, 0, 0.5, 0.5))).kind == "goal"
    np.testing.assert_allclose(state.start, [-0.5, 0.5])
    np.testing.assert_allclose(state.goal, [0.5, 0.5])
    assert state.click(tunnels, layout.pick(*top_ray(layout, 0, 0.2, 0.2))).kind == "start"
    assert state.goal is None


def test_picking_inverts_the_layout_on_both_key_layers(door_key):
    layout = MapLayout(door_key)
    for obs in (np.array([0.3, 0.5, 0.0]), np.array([-0.6, -0.5, 1.0])):
        world = layout.to_world(1, obs)[0]
        li = int(obs[2] > 0)
        shown = [0, 1] if li == 1 else [0]  # the upper layer hides the lower one unless it is toggled off
        pick = layout.pick(world + [0, 0, 3.0], [0.0, 0.0, -1.0], shown)
        assert pick.on_map and pick.map_index == 1 and pick.layer_index == li
        np.testing.assert_allclose(pick.obs, obs, atol=1e-12)


def test_clicks_land_on_the_chosen_key_layer():
    assert pickable_layers(1, True) == [0]
    assert pickable_layers(2, True) == [0, 1] and pickable_layers(2, False) == [0]
    assert pickable_layers(2, True, "no key") == [0] and pickable_layers(2, False, "has key") == [1]


def test_tabs_have_their_own_state():
    store = SessionStore()
    a = store.get(1, lambda: TabState("tunnels", ["kmeans", "spectral"]))
    b = store.get(2, lambda: TabState("tunnels", ["kmeans", "spectral"]))
    a.start = np.array([0.1, 0.2])
    a.methods[0] = "temporal-kmeans"
    assert b.start is None and b.methods[0] == "kmeans"
    assert store.get(1, lambda: None) is a
    store.drop(1)
    assert len(store) == 1


# ---------------------------------------------------------------------- graph, colours, latent view
def test_graph_extraction_respects_epsilon():
    t = np.array([[0.5, 0.3, 0.2, 0.0], [0.04, 0.0, 0.9, 0.06], [0.0, 0.0, 1.0, 0.0], [0.25, 0.25, 0.25, 0.25]])
    for eps in (0.0, 0.05, 0.2, 0.5):
        e = extract_edges(t, eps)
        assert np.all(e.p > eps) and np.all(e.src != e.dst)
        expected = {(i, j) for i in range(4) for j in range(4) if i != j and t[i, j] > eps}
        assert set(zip(e.src.tolist(), e.dst.tolist())) == expected
        assert np.all(np.diff(e.p) >= 0)  # strongest last
    assert strength_class(np.array([0.1, 0.3, 0.9])).tolist() == [0, 1, 2]


def test_per_tab_epsilon_leaves_the_shared_model_alone(registry):
    model = registry.get("tunnels", "kmeans")
    loose = registry.with_epsilon(model, "tunnels", "kmeans", 0.0)
    strict = registry.with_epsilon(model, "tunnels", "kmeans", 0.4)
    assert model.graph_.epsilon == 0.05 and loose.graph_.epsilon == 0.0 and strict.graph_.epsilon == 0.4
    assert strict.graph_.edges.sum() <= model.graph_.edges.sum() <= loose.graph_.edges.sum()
    assert registry.with_epsilon(model, "tunnels", "kmeans", 0.05) is model


def test_cluster_map_rows_run_bottom_to_top(tunnels):
    class UpperHalf(NeverPlans):
        def encode(self, obs):
            return (np.asarray(obs)[:, 1] > 0).astype(int)

    img = cluster_raster(tunnels, UpperHalf(tunnels), res=200, n_states=2)
    pal = palette(2)
    assert img.shape == (200, 200, 3)
    assert (img[0, 5] == pal[0]).all() and (img[-1, 5] == pal[1]).all()  # row 0 is y = -1
    assert (img[89, 5] == WALL).all()  # the cell centred at y = -0.105 lies in the meridian


def test_latent_view_and_colours(registry, models, tunnels):
    obs = registry.dataset("tunnels").observations
    model = models[0][2]
    lv = latent_view(model, obs, max_points=500)
    assert lv.points.shape == (500, 3) and np.abs(lv.points).max() <= 1 + 1e-9
    assert lv.nodes.shape == (K, 3)
    assert lv.project(obs[:2]).shape == (2, 3)
    for mode in ("abstract state", "true x", "true y", "true key"):
        assert colour_points(mode, lv.obs, lv.states, K).shape == (500, 3)
    np.testing.assert_allclose(state_centres(model, obs), model.centroids_)


# ---------------------------------------------------------------------- registry, cache, scores, export
def test_fit_cache_round_trip(tmp_path, tunnels, models):
    model = models[0][2]
    fitcache.save(tmp_path, tunnels, "kmeans", K, 0, model)
    back = fitcache.load(tmp_path, tunnels, "kmeans", K, 0)
    probe = np.random.default_rng(0).uniform(-1, 1, (200, 2))
    np.testing.assert_array_equal(back.encode(probe), model.encode(probe))
    np.testing.assert_array_equal(back.graph_.transition, model.graph_.transition)
    assert fitcache.load(tmp_path, tunnels, "kmeans", K + 1, 0) is None


def test_shipped_fits_are_used_without_fitting(tmp_path, monkeypatch, models):
    shipped = tmp_path / "shipped"
    fitcache.save(shipped, models[0][2].domain, "kmeans", K, 0, models[0][2])
    monkeypatch.setattr(fitcache, "SHIPPED", shipped)
    reg = ModelRegistry(n_clusters=K, cache_dir=None)

    def no_data(name):
        raise AssertionError("a shipped fit needs no training data")

    reg.dataset = no_data
    model = reg.get("tunnels", "kmeans")
    np.testing.assert_array_equal(model.centroids_, models[0][2].centroids_)


def test_scores_come_from_the_benchmark_files():
    scores = load_scores()
    if ("tunnels", "kmeans") not in scores:
        pytest.skip("benchmarks/results has no tunnels K-means file")
    s = scores[("tunnels", "kmeans")]
    assert 0 <= s.feasibility_mean <= 1 and "feasible" in s.text()


def test_exported_plan_is_json(tunnels, models):
    state = TabState("tunnels", ["kmeans", "temporal-kmeans"], start=np.array([-0.5, 0.5]),
                     goal=np.array([-0.5, -0.5]))
    state.plans = plan_all(tunnels, models, state.start, state.goal)
    doc = json.loads(plan_json(state))
    assert doc == json.loads(json.dumps(plan_document(state)))
    assert [m["method"] for m in doc["methods"]] == ["kmeans", "temporal-kmeans"]
    assert all(m["shortest"] is None for m in doc["methods"])  # unreachable: inf becomes null


def test_checkpoint_folders_are_discovered_and_bad_ones_refused(tmp_path):
    good = tmp_path / "runs" / "a"
    good.mkdir(parents=True)
    (good / "config.json").write_text(json.dumps({"domain": "tunnels"}))
    (good / "model.safetensors").write_bytes(b"not a safetensors file")
    (tmp_path / "runs" / "b").mkdir()
    (tmp_path / "runs" / "b" / "config.json").write_text("{}")  # no weights: not a checkpoint
    found = discover_checkpoints([tmp_path / "runs"])
    assert [c.domain for c in found] == ["tunnels"]
    reg = ModelRegistry(runs=tmp_path / "runs", n_clusters=K, cache_dir=None)
    method = next(m for m in reg.methods("tunnels") if m.startswith("cigan:") and str(tmp_path) in m)
    assert reg.default_pair("tunnels")[0].startswith("cigan:") and reg.default_pair("tunnels")[1] == "kmeans"
    assert reg.methods("rescaled-door-key")[0] == "cigan:assets/models/rescaled-door-key-cigan"  # shipped
    maze = tmp_path / "mine.txt"
    maze.write_text("\n".join(["." * 20] * 9 + ["#" * 15 + "." * 5] + ["." * 20] * 10))
    assert reg.methods(f"maze:{maze}")[0] == "kmeans"  # a user's maze: no checkpoint for it
    with pytest.raises(CiganError):
        reg.get("tunnels", method)


@pytest.fixture(scope="module")
def tiny_cigan_runs(tmp_path_factory, registry):
    from cigan.causal_infogan import CausalInfoGAN

    runs = tmp_path_factory.mktemp("runs")
    CausalInfoGAN(registry.domain("tunnels"), seed=0, iterations=60, log_every=30, progress=False).fit(
        registry.dataset("tunnels")).save(runs / "tiny")
    return runs


def test_a_causal_infogan_checkpoint_plans_beside_kmeans(tiny_cigan_runs, tunnels, tmp_path):
    reg = ModelRegistry(runs=tiny_cigan_runs, n_clusters=K, cache_dir=tmp_path)
    left, right = reg.default_pair("tunnels")
    assert left.startswith("cigan:") and right == "kmeans"
    assert reg.label(left).startswith("Causal InfoGAN")
    models = [(m, reg.label(m), reg.get("tunnels", m)) for m in (left, right)]
    plans = plan_all(tunnels, models, np.array([-0.5, 0.5]), np.array([-0.5, 0.8]))
    assert [p.headline in ("feasible", "infeasible", "no plan") for p in plans] == [True, True]
    lv = latent_view(models[0][2], reg.dataset("tunnels").observations, max_points=300)
    assert lv.points.shape == (300, 3)


# ---------------------------------------------------------------------- the real server, no browser
def tunnels_free(domain, obs) -> bool:
    return bool(domain.is_free(np.asarray(obs)[None])[0])


@pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")  # a draw in flight as the tab closes
def test_server_plans_on_click_per_tab(tmp_path):
    from explorer.app import Explorer
    from explorer.testing import FakeClient, camera_message, click_message, record

    app = Explorer("tunnels", port=0, n_clusters=K, cache_dir=tmp_path)
    try:
        app.wait_ready(60)
        a, b = FakeClient(app.port), FakeClient(app.port)
        a.send(camera_message())
        b.send(camera_message())
        deadline = time.time() + 20
        while len(app.tabs) < 2 and time.time() < deadline:
            time.sleep(0.05)
        (ida, va), (idb, vb) = sorted(app.tabs.items())
        record(va)
        cx = va.layout.centres_x[0]
        a.send(click_message((cx + 40.0, 0.5, 3.0), (cx + 40.0, 0.5, 0.0)))  # far off both maps: a miss
        a.send(click_message((cx - 0.5, 0.5, 3.0), (cx - 0.5, 0.5, 0.0)))  # start
        a.send(click_message((cx - 0.5, 0.8, 3.0), (cx - 0.5, 0.8, 0.0)))  # goal
        assert va.observer.plans_drawn.wait(10)
        assert va.observer.clicks == ["ignored", "start", "goal"]  # what the browser test's retry reads
        b.send(click_message((cx + 0.3, -0.1, 3.0), (cx + 0.3, -0.1, 0.0)))  # in the meridian
        deadline = time.time() + 10
        while "meridian" not in vb.state.message and time.time() < deadline:
            time.sleep(0.05)
        assert len(va.state.plans) == 2 and va.state.goal is not None
        assert vb.state.start is None and vb.state.plans == [] and "meridian" in vb.state.message
        assert any(word in va.panel.results.content for word in ("feasible", "no plan"))
        time.sleep(0.3)
        drawn = {m.get("name") for m in a.received}
        assert {"/map0/plan/path", "/map1/plan/path", "/map0/plan/goal"} <= drawn
        assert "/map0/plan/path" not in {m.get("name") for m in b.received}
        # a click on a latent node of tab b (a client-scoped batched mesh) selects a start there
        from viser import _messages

        b.send(_messages.SceneNodeClickMessage("/latent0/nodes", 0, (0.0, 0.0, 5.0), (0.0, 0.0, -1.0), (0.5, 0.5),
                                               None, owner=str(idb)))
        deadline = time.time() + 10
        while vb.state.start is None and time.time() < deadline:
            time.sleep(0.05)
        assert vb.state.start is not None and tunnels_free(vb.domain, vb.state.start)
        # panel controls through real GUI messages: ε replans tab a only; a domain switch reloads tab b only
        a.send(_messages.GuiUpdateMessage(va.panel.epsilon._impl.uuid, {"value": 0.3}))
        b.send(_messages.GuiUpdateMessage(vb.panel.domain._impl.uuid, {"value": "door-key"}))
        deadline = time.time() + 30

        def door_key_drawn() -> bool:
            return all(v is not None and v.latent.obs.shape[1] == 3 for v in (p.views for p in vb.panes))

        while (va.state.epsilon != 0.3 or not door_key_drawn()) and time.time() < deadline:
            time.sleep(0.05)
        assert va.state.epsilon == 0.3 and vb.state.epsilon is None
        graphs = [g for g in (getattr(p.planning_model(), "graph_", None) for p in va.panes) if g is not None]
        assert graphs and all(g.epsilon == 0.3 for g in graphs) and len(va.state.plans) == 2  # imagined: K-means's
        assert vb.layout.domain.name == "door-key" and len(vb.layout.layers) == 2
        assert va.layout.domain.name == "tunnels" and door_key_drawn()
        a.close()
        b.close()
    finally:
        app.stop()


def test_a_user_maze_file_is_explorable(tmp_path):
    maze = tmp_path / "corridor.txt"
    maze.write_text("....\n.##.\n....\n")
    name = f"maze:{maze}"
    reg = ModelRegistry(n_clusters=4, cache_dir=tmp_path, extra_domains=[name])
    assert name in reg.domain_names
    domain = reg.domain(name)
    layout, state = MapLayout(domain), TabState(name, ["kmeans", "temporal-kmeans"])
    assert "inside wall" in state.click(domain, layout.pick(*top_ray(layout, 0, 0.0, 0.0))).message
    models = [(m, reg.label(m, name), reg.get(name, m)) for m in state.methods]
    plans = plan_all(domain, models, np.array([-0.8, 0.0]), np.array([0.8, 0.0]))
    assert all(p.headline in ("feasible", "infeasible", "no plan") for p in plans)


@pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")  # a draw in flight as the tab closes
def test_training_from_the_panel_adds_a_method_and_shows_it(tmp_path):
    from viser import _messages

    from explorer.app import Explorer
    from explorer.testing import connect_tab

    app = Explorer("tunnels", port=0, n_clusters=K, cache_dir=tmp_path, runs=tmp_path)
    try:
        app.wait_ready(60)
        fc, view = connect_tab(app, timeout=20)
        deadline = time.time() + 20
        fc.send(_messages.GuiUpdateMessage(view.panel.train_iterations._impl.uuid, {"value": 30}))
        fc.send(_messages.GuiUpdateMessage(view.panel.train_start._impl.uuid, {"value": True}))
        while view.training.job is None and time.time() < deadline:
            time.sleep(0.05)
        assert view.training.job is not None and view.training.job.iterations == 30
        assert view.training.job.done.wait(60), view.training.job.describe()
        assert view.training.job.status == "done", view.training.job.describe()
        method = view.training.job.method
        assert method in app.registry.methods("tunnels") and method.startswith("cigan:")
        deadline = time.time() + 30
        while (view.panes[0].views is None or view.state.methods[0] != method) and time.time() < deadline:
            time.sleep(0.05)
        assert view.state.methods[0] == method and view.panes[0].views is not None
        assert (view.training.job.out_dir / "config.json").is_file()
        assert view.training.job.critic_iterations == 30  # min(the library's 1500, iterations), after the GAN
        assert app.registry.get("tunnels", method).model_.critic is not None  # it can plan imagined
        fc.close()
    finally:
        app.stop()


# ---------------------------------------------------------------------- live training, best-of-K, fallbacks
def _wait_for(predicate, timeout: float) -> bool:
    deadline = time.time() + timeout
    while not predicate():
        if time.time() > deadline:
            return False
        time.sleep(0.02)
    return True


def _gui_values(fc, uuid: str) -> list:
    """Every value the server sent the tab for one GUI element (GuiUpdateMessage updates)."""
    return [m["updates"] for m in list(fc.received) if m.get("type") == "GuiUpdateMessage" and m.get("uuid") == uuid]


@pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")
def test_live_training_shows_progress_losses_snapshots_and_ends_registered(tmp_path):
    from viser import _messages

    from explorer.app import Explorer
    from explorer.testing import click_message, connect_tab

    app = Explorer("tunnels", port=0, n_clusters=K, cache_dir=tmp_path, runs=tmp_path)
    try:
        app.wait_ready(60)
        fc, view = connect_tab(app, timeout=20)
        view.training.options = {"log_every": 50, "snapshot_every": 100}
        p = view.panel
        fc.send(_messages.GuiUpdateMessage(p.train_iterations._impl.uuid, {"value": 300}))
        fc.send(_messages.GuiUpdateMessage(p.train_start._impl.uuid, {"value": True}))
        assert _wait_for(lambda: view.training.job is not None, 20)
        job = view.training.job
        assert job.iterations == 300 and job.log_every == 50
        # a snapshot of the in-progress model takes the left map; the server still answers clicks meanwhile
        assert _wait_for(lambda: view.observer.live_draws >= 1 or job.done.is_set(), 120), job.describe()
        assert view.observer.live_draws >= 1, "training ended before a snapshot was drawn"
        assert view.state.methods[0] == job.live_method and view.panes[0].views is job.snapshot.views
        assert view.label(job.live_method).startswith("Causal InfoGAN (training, iteration ")
        assert view.panes[0].views.cluster_images[0].shape[2] == 3 and len(view.panes[0].views.latent.points) > 0
        cx = view.layout.centres_x[0]
        fc.send(click_message((cx - 0.5, 0.5, 3.0), (cx - 0.5, 0.5, 0.0)))
        fc.send(click_message((cx - 0.5, 0.8, 3.0), (cx - 0.5, 0.8, 0.0)))
        assert view.observer.plans_drawn.wait(20)
        assert {q.method for q in view.state.plans} >= {"kmeans"}
        assert job.done.wait(180), job.describe()
        assert job.status == "done", job.describe()
        assert job.history["iteration"] == [50.0, 100.0, 150.0, 200.0, 250.0, 300.0]
        assert all(len(job.history[k]) == 6 and np.isfinite(job.history[k]).all() for k in ("loss_d", "loss_mi"))
        assert job.n_snapshots == 2 and job.snapshot.iteration == 200
        # the final model is registered, in the pickers, and drawn on the left map
        assert job.method in app.registry.methods("tunnels")
        assert _wait_for(lambda: view.state.methods[0] == job.method and view.panes[0].views is not None, 60)
        assert job.method in p.methods[0].options and job.live_method not in p.methods[0].options
        assert p.train_progress.value == 100.0 and not p.train_start.disabled
        time.sleep(0.3)
        progress = [u["value"] for u in _gui_values(fc, p.train_progress._impl.uuid) if "value" in u]
        assert progress and progress[-1] == 100.0 and any(0 < v < 100 for v in progress)
        assert len([u for u in _gui_values(fc, p.train_losses._impl.uuid) if "data" in u]) >= 6
        xs, *losses = p.train_losses.data
        assert list(xs) == job.history["iteration"] and len(losses) == 6
        fc.close()
    finally:
        app.stop()


@pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")
def test_stop_ends_training_early_and_keeps_the_model(tmp_path):
    from viser import _messages

    from explorer.app import Explorer
    from explorer.testing import connect_tab

    app = Explorer("tunnels", port=0, n_clusters=K, cache_dir=tmp_path, runs=tmp_path)
    try:
        app.wait_ready(60)
        fc, view = connect_tab(app, timeout=20)
        view.training.options = {"log_every": 20, "snapshot_every": 10_000}
        fc.send(_messages.GuiUpdateMessage(view.panel.train_iterations._impl.uuid, {"value": 20_000}))
        fc.send(_messages.GuiUpdateMessage(view.panel.train_start._impl.uuid, {"value": True}))
        assert _wait_for(lambda: view.training.job is not None and view.training.job.iteration >= 20, 60)
        fc.send(_messages.GuiUpdateMessage(view.panel.train_stop._impl.uuid, {"value": True}))
        job = view.training.job
        assert job.done.wait(60), job.describe()
        assert job.status == "stopped" and job.iteration < 20_000 and "Stopped at iteration" in job.describe()
        assert job.method in app.registry.methods("tunnels") and (job.out_dir / "model.safetensors").is_file()
        assert _wait_for(lambda: view.state.methods[0] == job.method and view.panes[0].views is not None, 60)
        assert app.registry.get("tunnels", job.method).model_.critic is None  # stopped before the critic trained
        fc.close()
    finally:
        app.stop()


def _mean_d_score(cigan_model, waypoints: np.ndarray) -> float:
    """The generator decoder's score of a plan: D's mean logit over its generated (exit, entry) pairs."""
    import torch

    mid = torch.as_tensor(waypoints[1:-1], dtype=torch.float32).reshape(-1, 2, waypoints.shape[1])
    with torch.no_grad():
        return float(cigan_model.model_.discriminator(mid[:, 0], mid[:, 1]).mean())


def test_best_of_k_keeps_the_sample_the_discriminator_prefers(tmp_path, tunnels):
    reg = ModelRegistry(n_clusters=K, cache_dir=tmp_path)
    method = reg.default_pair("tunnels")[0]
    if not method.startswith("cigan:"):
        pytest.skip("no shipped tunnels Causal InfoGAN")
    model = reg.get("tunnels", method)
    one = reg.with_planning(model, "tunnels", method, decoder="generator", n_samples=1)
    many = reg.with_planning(model, "tunnels", method, decoder="generator", n_samples=64)
    assert (one.decoder, one.n_samples, many.n_samples) == ("generator", 1, 64)
    assert reg.with_planning(model, "tunnels", method, decoder="generator", n_samples=64) is many  # cached
    assert reg.with_planning(model, "tunnels", method, decoder="routes", n_samples=7) is model  # K unused
    assert model.planning_decoder == "routes" and model.n_samples == 32  # the shared model is untouched
    rng = np.random.default_rng(3)
    starts, goals = tunnels.sample_starts(40, rng), tunnels.sample_starts(40, rng)
    scores = {1: [], 64: []}
    for k, m in ((1, one), (64, many)):
        paths = m.plan(m.encode(starts), m.encode(goals))
        for wp, path in zip(m.decode(paths, starts, goals), paths):
            if wp is not None and len(path) > 1:
                assert len(wp) == 2 + 2 * (len(path) - 1)  # start, (exit, entry) per edge, goal
                scores[k].append(_mean_d_score(m, wp))
    assert len(scores[64]) >= 5 and len(scores[64]) == len(scores[1])
    assert np.mean(scores[64]) > np.mean(scores[1])


@pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")
def test_the_decoder_and_best_of_k_controls_replan_the_causal_infogan_map_only(tmp_path):
    from viser import _messages

    from explorer.app import Explorer
    from explorer.testing import click_message, connect_tab

    app = Explorer("tunnels", port=0, n_clusters=K, cache_dir=tmp_path)
    if not app.methods[0].startswith("cigan:"):
        app.stop()
        pytest.skip("no shipped tunnels Causal InfoGAN")
    try:
        app.wait_ready(60)
        fc, view = connect_tab(app, timeout=30)
        p = view.panel
        fc.send(_messages.GuiUpdateMessage(p.protocol._impl.uuid, {"value": "data"}))  # the decoders are data's
        assert _wait_for(lambda: view.state.protocol == "data" and not p.decoder.disabled, 20)
        cx = view.layout.centres_x[0]
        fc.send(click_message((cx - 0.6, 0.4, 3.0), (cx - 0.6, 0.4, 0.0)))
        fc.send(click_message((cx - 0.3, 0.8, 3.0), (cx - 0.3, 0.8, 0.0)))
        assert view.observer.plans_drawn.wait(20)
        fc.send(_messages.GuiUpdateMessage(p.decoder._impl.uuid, {"value": "generator"}))
        fc.send(_messages.GuiUpdateMessage(p.best_of_k._impl.uuid, {"value": 8}))
        assert _wait_for(lambda: view.state.best_of_k == 8 and view.state.decoder == "generator", 10)
        assert _wait_for(lambda: "best of 8" in p.results.content, 10), p.results.content
        m0, m1 = view.panes[0].planning_model(), view.panes[1].planning_model()
        assert (m0.decoder, m0.n_samples) == ("generator", 8)
        assert m1 is view.panes[1].planner.base and m1.decoder == "routes"  # K-means: its data-protocol planner
        plan = view.panes[0].plan
        assert plan is not None and plan.headline in ("feasible", "infeasible", "no plan")
        if plan.waypoints is not None and plan.states is not None and len(plan.states) > 1:
            assert len(plan.waypoints) == 2 + 2 * (len(plan.states) - 1)
        fc.close()
    finally:
        app.stop()


@pytest.mark.parametrize("domain", ["maze:serpentine", "rescaled-door-key"])
@pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")
def test_domains_without_a_causal_infogan_fall_back_with_a_note(tmp_path, domain):
    from explorer.app import Explorer
    from explorer.testing import click_message, connect_tab

    app = Explorer(domain, port=0, n_clusters=K, cache_dir=tmp_path)
    try:
        app.wait_ready(120)
        fc, view = connect_tab(app, timeout=60)
        has_cigan = app.methods[0].startswith("cigan:")
        assert has_cigan or app.methods == ["kmeans", "temporal-kmeans"]
        assert view.panel.notice.visible == (not has_cigan)
        if not has_cigan:
            assert "No pretrained Causal InfoGAN" in view.panel.notice.content
        lay = view.layout
        for i in range(2):  # every view drawn: cluster maps on each layer, graph, latent cloud and nodes
            v = view.panes[i].views
            assert len(v.cluster_images) == len(lay.layers) and len(v.latent.points) > 0 and len(v.latent.nodes)
            assert view.client.scene.get_handle_by_name(f"/latent{i}/nodes") is not None
            assert view.client.scene.get_handle_by_name(f"/map{i}/layer0/clusters") is not None
        d = view.domain
        rng = np.random.default_rng(0)
        start, goal = d.sample_starts(2, rng)
        top = len(lay.layers) - 1
        obs = [np.concatenate([q, [0.0]]) if d.key is not None else q for q in (start, goal)]
        for q in obs:  # door-key: the lower ("no key") layer, clicked from below
            w = lay.to_world(0, q)[0]
            below = lay.layer_of(q)[0] != top
            fc.send(click_message(w + np.array([0, 0, -3.0 if below else 3.0]), w))
        assert view.observer.plans_drawn.wait(20), view.state.message
        assert len(view.state.plans) == 2
        assert all(q.headline in ("feasible", "infeasible", "no plan") for q in view.state.plans)
        fc.close()
    finally:
        app.stop()


def test_the_explorer_and_the_baselines_import_without_scikit_learn():
    """scikit-learn (~1 s) is imported only to fit a baseline; loading a shipped or cached fit needs none."""
    import subprocess
    import sys

    code = ("import sys\nimport explorer.app, cigan.baselines, cigan.evaluation.methods\n"
            "from explorer import fitcache\nfrom cigan.domains import make_domain\n"
            "fitcache.make(make_domain('tunnels'), 'kmeans', 8, 0)\n"
            "assert 'sklearn' not in sys.modules, 'sklearn'\n")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_shipped_data_samples_match_the_generated_data(tmp_path):
    """The views draw a sample of the training data, shipped in assets/baselines so that start-up generates no
    data; it must be exactly what the data generator makes (else: `python -m explorer.fitcache --no-fits`)."""
    from cigan.data import Dataset
    from explorer.derived import DATA_POINTS, sample_data

    reg = ModelRegistry(n_clusters=K, cache_dir=tmp_path)
    checked = 0
    for name in reg.domain_names:
        domain = reg.domain(name)
        shipped = fitcache.load_sample(fitcache.SHIPPED, domain, 0, DATA_POINTS)
        if shipped is None:
            continue
        np.testing.assert_array_equal(shipped, sample_data(Dataset.generate(domain, 0).observations), err_msg=name)
        checked += 1
    assert checked >= 1
    fresh = ModelRegistry(n_clusters=K, cache_dir=tmp_path / "empty")
    assert fresh.sample("tunnels").shape == (DATA_POINTS, 2) and "tunnels" not in fresh._data  # no generation


def test_general_projection_matches_the_top_down_one():
    from explorer.layout import project_to_pixel, world_to_pixel

    cam, fov, aspect = (0.2, -0.1, 3.0), 0.9, 16 / 9
    for x, y, z in [(0.0, 0.0, 0.0), (0.5, -0.3, 0.2), (-1.0, 0.7, -0.4)]:
        expected = world_to_pixel(x, y, z, cam, fov, aspect, 1280, 720)
        got = project_to_pixel((x, y, z), cam, (0.2, -0.1, 0.0), (0.0, 1.0, 0.0), fov, aspect, 1280, 720)
        np.testing.assert_allclose(got, expected, atol=1e-6)


# ---------------------------------------------------------------------- planning protocols, the replay graph
@pytest.fixture(scope="module")
def imagined_runs(tmp_path_factory, registry):
    """Two tiny tunnels checkpoints of one training run: "imagined" with a reachability critic, "nocritic" the
    same networks saved without it (a few seconds)."""
    from cigan.causal_infogan import CausalInfoGAN

    runs = tmp_path_factory.mktemp("imagined_runs")
    model = CausalInfoGAN(registry.domain("tunnels"), protocol="imagined", iterations=60, critic_iterations=20,
                          progress=False).fit(registry.dataset("tunnels"))
    model.save(runs / "imagined")
    model.model_.critic, model.model_.config.critic_iterations = None, 0
    model.save(runs / "nocritic")
    return runs


def _run_method(runs, name: str) -> str:
    """The method id of the checkpoint `runs/name`."""
    return next(m for m in ModelRegistry(runs=runs).methods("tunnels") if m.endswith(f"/{name}"))


def test_each_protocol_gives_each_method_its_planner(registry, tunnels):
    from explorer.derived import model_views

    kmeans = registry.get("tunnels", "kmeans")
    routes = registry.planner("tunnels", "kmeans", kmeans, "data").result(60)
    assert routes.decoder == "routes" and routes.routes_ is not None and routes is not kmeans
    assert routes.routes_.graphs_built  # in the planner's background job: no click builds a route graph
    assert registry.planner("tunnels", "kmeans", kmeans, "data").result() is routes  # shared by every tab
    assert registry.planner("tunnels", "kmeans", kmeans, "imagined").result(60).decoder == "centroids"
    assert kmeans.decoder == "centroids" and getattr(kmeans, "routes_", None) is None  # the fitted model untouched
    strict = registry.with_epsilon(routes, "tunnels", "kmeans", 0.3)
    assert strict.routes_ is routes.routes_ and registry.with_epsilon(kmeans, "tunnels", "kmeans", 0.3) is not strict

    assert "replay-graph" in registry.methods("tunnels") and registry.label("replay-graph", "tunnels") == \
        "replay graph (no learning)"
    replay = registry.get("tunnels", "replay-graph")
    assert registry.planner("tunnels", "replay-graph", replay, "data").result() is replay
    with pytest.raises(CiganError, match="only in the data protocol"):
        registry.planner("tunnels", "replay-graph", replay, "imagined").result()
    [within] = plan_all(tunnels, [("replay-graph", "replay", replay)], np.array([-0.5, 0.5]), np.array([-0.5, 0.8]))
    [across] = plan_all(tunnels, [("replay-graph", "replay", replay)], np.array([-0.5, 0.5]), np.array([-0.5, -0.5]))
    assert within.headline == "feasible" and len(within.waypoints) > 2
    assert across.headline == "no plan" and "correct" in across.text()
    views = model_views(tunnels, replay, registry.sample("tunnels")[:400], abstract=False)
    assert views.cluster_images == [] and views.n_states == 0 and len(views.latent.nodes) == 0
    assert views.latent.points.shape == (400, 3) and views.latent.project(np.zeros((1, 2))).shape == (1, 3)


@pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")
def test_the_protocol_dropdown_replans_both_maps_and_says_imagined(imagined_runs, tmp_path):
    from viser import _messages

    from explorer.app import Explorer
    from explorer.testing import click_message, connect_tab

    app = Explorer("tunnels", port=0, n_clusters=K, cache_dir=tmp_path, runs=imagined_runs,
                   left=_run_method(imagined_runs, "imagined"), right="kmeans")
    app.registry.imagined_options = {"n_nodes": 600}  # the library's 16,000 take tens of seconds on 2 busy cores
    try:
        app.wait_ready(60)
        fc, view = connect_tab(app, timeout=30)
        p, s = view.panel, view.state
        assert p.protocol.value == s.protocol == "imagined" and p.protocol.options == PROTOCOLS  # default
        fc.send(_messages.GuiUpdateMessage(p.protocol._impl.uuid, {"value": "data"}))
        assert _wait_for(lambda: s.protocol == "data", 20)
        cx = view.layout.centres_x[0]
        fc.send(click_message((cx - 0.5, 0.5, 3.0), (cx - 0.5, 0.5, 0.0)))
        fc.send(click_message((cx - 0.5, 0.8, 3.0), (cx - 0.5, 0.8, 0.0)))
        assert view.observer.plans_drawn.wait(20)
        assert view.panes[0].planning_model().protocol == "data" and view.panes[1].planning_model().decoder == "routes"
        assert view.panes[1].plan.source.startswith("data") and "imagined (" not in p.results.content

        fc.send(_messages.GuiUpdateMessage(p.protocol._impl.uuid, {"value": "imagined"}))
        text = "imagined (generated waypoints): **"
        assert _wait_for(lambda: view.panes[0].plan is not None and text in p.results.content, 120), p.results.content
        plan, model = view.panes[0].plan, view.panes[0].planning_model()
        assert s.protocol == "imagined" and model.planning_graph == "hallucinated"
        assert plan.source.startswith("imagined")
        nodes = model.hallucinated_.nodes
        if plan.waypoints is not None:  # every waypoint between the real start and goal is a generated one
            assert all((np.abs(nodes - w).max(axis=1) < 1e-9).any() for w in plan.waypoints[1:-1])
        right = view.panes[1]
        assert right.planning_model().decoder == "centroids" and right.plan.source == "imagined (cluster centroids)"
        assert view.client.scene.get_handle_by_name("/map0/imagined") is not None
        assert view.client.scene.get_handle_by_name("/map1/imagined") is None
        assert p.decoder.disabled and p.best_of_k.disabled
        # the new dropdown goes through the same guard as every control: a value never offered is refused
        for value in ("hallucinated", 3, None):
            fc.send(_messages.GuiUpdateMessage(p.protocol._impl.uuid, {"value": value}))
        fc.send(_messages.GuiUpdateMessage(p.decoder._impl.uuid, {"value": "routes"}))  # disabled under imagined
        assert _wait_for(lambda: len(view.gui_guard.rejected) >= 4, 10), view.gui_guard.rejected
        assert "Planning protocol" in view.gui_guard.rejected[0] and "disabled" in view.gui_guard.rejected[3]
        assert s.protocol == "imagined" and p.protocol.value == "imagined" and s.decoder is None

        fc.send(_messages.GuiUpdateMessage(p.protocol._impl.uuid, {"value": "data"}))
        assert _wait_for(lambda: s.protocol == "data" and "imagined (generated" not in p.results.content, 20)
        assert view.panes[0].plan.source.startswith("data") and view.panes[1].planning_model().decoder == "routes"
        assert view.client.scene.get_handle_by_name("/map0/imagined") is None and not p.decoder.disabled
        fc.close()
    finally:
        app.stop()


@pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection")
def test_replay_graph_plans_in_the_data_protocol_and_no_critic_gives_a_note(imagined_runs, tmp_path):
    from viser import _messages

    from explorer.app import Explorer
    from explorer.testing import click_message, connect_tab

    app = Explorer("tunnels", port=0, n_clusters=K, cache_dir=tmp_path, runs=imagined_runs,
                   left=_run_method(imagined_runs, "nocritic"), right="replay-graph")
    try:
        app.wait_ready(60)
        fc, view = connect_tab(app, timeout=30)
        p, sc = view.panel, view.client.scene
        v = view.panes[1].views  # the replay graph: no cluster map, no transition graph, no latent nodes
        assert not v.abstract and v.cluster_images == [] and len(v.latent.nodes) == 0
        assert sc.get_handle_by_name("/map1/layer0/clusters") is None and sc.get_handle_by_name("/map1/graph") is None
        assert sc.get_handle_by_name("/latent1/nodes") is None and sc.get_handle_by_name("/latent1/points") is not None
        assert sc.get_handle_by_name("/map0/layer0/clusters") is not None
        assert "no-learning reference" in p.results.content
        cx = view.layout.centres_x[0]
        fc.send(click_message((cx - 0.5, 0.5, 3.0), (cx - 0.5, 0.5, 0.0)))
        fc.send(click_message((cx - 0.5, 0.8, 3.0), (cx - 0.5, 0.8, 0.0)))
        assert view.observer.plans_drawn.wait(20)  # the default protocol, imagined: neither map can plan, each says why
        assert view.state.protocol == "imagined" and "this checkpoint has no critic: retrain" in p.results.content
        assert "only in the data protocol" in p.results.content
        assert view.state.plans == [] and [p.planner.base for p in view.panes] == [None, None]
        assert [p.drawing.title.text.endswith("cannot plan (imagined protocol)") for p in view.panes] == [True, True]
        assert view.loaded  # both maps stay drawn

        fc.send(_messages.GuiUpdateMessage(p.protocol._impl.uuid, {"value": "data"}))
        assert _wait_for(lambda: view.state.protocol == "data" and view.panes[1].plan is not None, 20)
        replay = view.panes[1].plan
        assert replay.headline == "feasible" and replay.source == "data (training observations)"
        left = view.panes[0]
        assert _wait_for(lambda: sc.get_handle_by_name("/map1/plan/path") is not None and left.plan is not None, 10)
        assert _wait_for(lambda: "no critic" not in p.results.content, 10)  # the panel follows the plans
        fc.close()
    finally:
        app.stop()
