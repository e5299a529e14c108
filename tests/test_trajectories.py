"""Your own trajectories (issue 12): .npz and Minari sources, the episodes → pairs → scaling pipeline, the CLI on
recorded data (train → save → plan → evaluate without an oracle) and the explorer opening on it. Every dataset is
written by the test itself (the Minari one into a temporary store via MINARI_DATASETS_PATH)."""

from __future__ import annotations

import json
import time
import warnings

import numpy as np
import pytest

from cigan.cli import main
from cigan.data import Dataset
from cigan.domains import make_domain
from cigan.errors import CiganError
from cigan.sources.domain import MAX_ROW, data_name

TINY_TRAIN = ("--iterations", "60", "--hidden", "16", "--batch", "32", "--log-every", "30", "--critic-iterations",
              "0", "--coverage-iterations", "0")


def ragged(rng, n: int = 12, lo: int = 15, hi: int = 40, d: int = 2, offset: float = 100.0):
    """Concatenated random walks in "data units" (far from [-1, 1]) and their lengths."""
    lengths = rng.integers(lo, hi, size=n)
    obs = rng.normal(0, 0.5, size=(lengths.sum(), d)).cumsum(axis=0) * 3 + offset
    return obs, lengths


@pytest.fixture
def walks_npz(tmp_path):
    obs, lengths = ragged(np.random.default_rng(0))
    path = tmp_path / "walks.npz"
    np.savez(path, observations=obs, episode_lengths=lengths)
    return path, obs, lengths


def test_dense_lengths_and_starts_give_the_same_episodes(tmp_path):
    rng = np.random.default_rng(1)
    dense = rng.normal(size=(5, 30, 3))
    np.savez(tmp_path / "dense.npz", observations=dense)
    np.savez(tmp_path / "lengths.npz", observations=dense.reshape(-1, 3), episode_lengths=np.full(5, 30))
    np.savez(tmp_path / "starts.npz", observations=dense.reshape(-1, 3), episode_starts=np.arange(0, 150, 30))
    domains = [make_domain(str(tmp_path / f"{k}.npz")) for k in ("dense", "lengths", "starts")]
    for d in domains[1:]:
        np.testing.assert_array_equal(d.walks, domains[0].walks)
        np.testing.assert_array_equal(d.lengths, domains[0].lengths)
    assert domains[0].obs_dim == 3 and domains[0].n_held_out == 1 and len(domains[0].walks) == 4


def test_pairs_never_cross_an_episode_and_padding_is_never_used(walks_npz):
    path, obs, lengths = walks_npz
    d = make_domain(data_name(str(path), k_range=(2, 5)))
    data = Dataset.generate(d, 0)
    i, t, t_next = data.index.T
    assert np.all(t_next < data.lengths[i]) and np.all((t_next - t >= 2) & (t_next - t <= 5))
    # every pair is a pair of the same recorded episode: find both ends among that episode's real observations
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    raw = d.to_data(data.o)
    raw_next = d.to_data(data.o_next)
    episode_of = {tuple(np.round(o, 9)): e for e, (s, n) in enumerate(zip(starts, lengths)) for o in obs[s:s + n]}
    for a, b in zip(raw[:200], raw_next[:200]):
        assert episode_of[tuple(np.round(a, 9))] == episode_of[tuple(np.round(b, 9))]


def test_scaling_maps_the_training_box_onto_minus_one_one_and_back(walks_npz):
    path, obs, _ = walks_npz
    d = make_domain(str(path))
    valid = np.arange(d.walks.shape[1])[None, :] < d.lengths[:, None]
    net = d.walks[valid]
    np.testing.assert_allclose(net.min(0), -1.0)
    np.testing.assert_allclose(net.max(0), 1.0)
    np.testing.assert_allclose(d.to_data(d.scaling.to_net(obs[:50])), obs[:50])
    assert np.abs(d.to_data(net)).min() > 10  # data units are the file's, far from [-1, 1]


def test_long_episodes_are_cut_into_rows_and_short_ones_skipped_with_a_count(tmp_path):
    rng = np.random.default_rng(2)
    lengths = np.array([3, 2 * MAX_ROW + 5, 50, 4, 60])
    np.savez(tmp_path / "w.npz", observations=rng.normal(size=(lengths.sum(), 2)), episode_lengths=lengths)
    d = make_domain(data_name(str(tmp_path / "w.npz"), k_range=(4, 4)))
    assert d.skipped == 2 and "skipped 2 episode(s) shorter than 5 observations" in d.summary()
    assert d.n_episodes == 3 and d.lengths.max() <= MAX_ROW
    assert sum(d.lengths) + (0 if d.held_out_lengths is None else sum(d.held_out_lengths)) == 2 * MAX_ROW + 5 + 110


def test_a_minari_dataset_in_a_temporary_store_loads_its_field_and_dims(tmp_path, monkeypatch):
    pytest.importorskip("minari")
    from bad_inputs import tiny_minari

    tiny_minari(tmp_path)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "store"))
    import minari

    episodes = list(minari.load_dataset("test/tiny-v0").iterate_episodes())
    d = make_domain(data_name("minari:test/tiny-v0", dims=(0, 1)))
    assert d.obs_dim == 2 and d.n_episodes == 3 and d.n_held_out == 1
    raw = np.concatenate([e.observations["observation"][:, :2] for e in episodes]).astype(np.float64)
    valid = np.arange(d.walks.shape[1])[None, :] < d.lengths[:, None]
    got = d.to_data(d.walks[valid])
    assert {tuple(np.round(r, 5)) for r in got} <= {tuple(np.round(r, 5)) for r in raw}


def test_train_save_plan_and_evaluate_on_an_npz_file(walks_npz, tmp_path, capsys):
    path, obs, _ = walks_npz
    out = tmp_path / "ckpt"
    assert main(["train", "--data", str(path), "--pair-k", "1,3", "--out", str(out), *TINY_TRAIN]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["domain"] == f"{path};k=1,3" and config["meta"]["data"]["scaling"]["scale"][0] > 1
    start, goal = obs[3], obs[-3]
    capsys.readouterr()
    argv = ["plan", "--data", str(path), "--pair-k", "1,3", "--method", "cigan", "--checkpoint", str(out),
            "--start", ",".join(map(str, start)), "--goal", ",".join(map(str, goal)), "--json"]
    assert main(argv) == 0
    answer = json.loads(capsys.readouterr().out)
    assert answer["feasible"] is None and "not measured" in answer["reason"]
    if answer["plan"] is not None:  # in the data's own units: begins at the start, ends at the goal
        np.testing.assert_allclose(answer["plan"][0], start)
        np.testing.assert_allclose(answer["plan"][-1], goal)
        assert np.abs(np.asarray(answer["plan"])).min() > 10
    # another selection of the data refuses the checkpoint by its dimensions
    argv = ["plan", "--data", str(path), "--dims", "0", "--method", "cigan", "--checkpoint", str(out), "--start",
            "100", "--goal", "101"]
    assert main(argv) == 2 and "trained on 2-dimensional observations" in capsys.readouterr().err
    res = tmp_path / "r.json"
    assert main(["evaluate", "--data", str(path), "--method", "replay-graph", "--seeds", "1", "--out", str(res)]) == 0
    printed = capsys.readouterr().out
    assert "feasibility not measured" in printed
    result = json.loads(res.read_text())
    c = result["candidates"][0]
    assert result["feasibility_mean"] is None and 0 <= c["path_exists_mean"] <= 1 and c["planned_mean"] > 0


def test_a_changed_data_file_refuses_the_checkpoint_trained_on_it(walks_npz, tmp_path, capsys):
    path, obs, lengths = walks_npz
    out = tmp_path / "ckpt"
    assert main(["train", "--data", str(path), "--out", str(out), *TINY_TRAIN]) == 0
    np.savez(path, observations=obs * 2, episode_lengths=lengths)
    capsys.readouterr()
    assert main(["plan", "--data", str(path), "--method", "cigan", "--checkpoint", str(out), "--start", "0,0",
                 "--goal", "1,1"]) == 2
    assert "another scaling of the data" in capsys.readouterr().err


def test_evaluate_reports_held_out_likelihood_for_each_cluster_count(walks_npz):
    from cigan.evaluation.held_out import evaluate_held_out, format_held_out

    path, _, _ = walks_npz
    d = make_domain(str(path))
    result = evaluate_held_out(d, "kmeans", 1, protocol="imagined", progress=False)  # centroids: no routes to build
    assert [c["params"]["n_clusters"] for c in result["candidates"]] == [8, 16, 32, 64, 128, 256]
    small, large = result["candidates"][0], result["candidates"][-1]
    assert small["transition_log_lik_mean"] is not None and small["transition_log_lik_mean"] <= 0
    assert small["moved_share_mean"] < large["moved_share_mean"]  # finer states: more pairs leave their state
    assert "not measured" in format_held_out(result)


def test_restarts_need_an_oracle(walks_npz):
    from cigan.causal_infogan import CausalInfoGAN

    domain = make_domain(str(walks_npz[0]))
    with pytest.raises(CiganError, match="cannot measure"):  # checked by fit, before any training
        CausalInfoGAN(domain, restarts=3).fit(Dataset.generate(domain, 0))


def test_train_and_plan_on_a_minari_dataset(tmp_path, monkeypatch, capsys):
    pytest.importorskip("minari")
    from bad_inputs import tiny_minari

    tiny_minari(tmp_path)
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "store"))
    out = tmp_path / "ckpt"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["train", "--data", "minari:test/tiny-v0", "--dims", "0,1", "--out", str(out), *TINY_TRAIN]) == 0
    capsys.readouterr()
    assert main(["plan", "--data", "minari:test/tiny-v0", "--dims", "0,1", "--method", "cigan", "--checkpoint",
                 str(out), "--start", "0,0", "--goal", "0.5,0.5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["feasible"] is None


def test_the_explorer_opens_on_recorded_data_and_plans_between_clicks(walks_npz, tmp_path):
    from explorer.layout import MapLayout
    from explorer.registry import ModelRegistry
    from explorer.session import TabState, plan_all

    name = str(walks_npz[0])
    out = tmp_path / "runs" / "ckpt"
    out.parent.mkdir()
    assert main(["train", "--data", name, "--out", str(out), *TINY_TRAIN]) == 0
    reg = ModelRegistry(runs=tmp_path / "runs", n_clusters=4, cache_dir=tmp_path / "cache", extra_domains=[name])
    try:
        domain = reg.domain(name)
        methods = reg.methods(name)
        assert methods[0].startswith("cigan:") and "kmeans" in methods
        layout, state = MapLayout(domain), TabState(name, [methods[0], "kmeans"])
        down = np.array([0.0, 0.0, -1.0])
        assert state.click(domain, layout.pick(np.array([layout.centres_x[0] + 0.2, 0.1, 3.0]), down)).kind == "start"
        np.testing.assert_allclose(state.start, [0.2, 0.1])
        models = [(m, reg.label(m, name), reg.get(name, m)) for m in state.methods]
        start, goal = domain.walks[0, 0], domain.walks[1, 5]
        plans = plan_all(domain, models, start, goal)
        assert all(p.headline in ("planned", "no plan") for p in plans)
        assert any("not measured" in p.text() for p in plans)
    finally:
        reg.close()


def test_the_explorer_server_opens_on_recorded_data(walks_npz, tmp_path):
    from explorer.app import Explorer
    from explorer.testing import FakeClient, camera_message, click_message, record

    app = Explorer(str(walks_npz[0]), port=0, n_clusters=4, cache_dir=tmp_path)
    try:
        app.wait_ready(60)
        client = FakeClient(app.port)
        client.send(camera_message())
        deadline = time.time() + 20
        while not app.tabs and time.time() < deadline:
            time.sleep(0.05)
        (_, view), = app.tabs.items()
        record(view)
        cx = view.layout.centres_x[0]
        client.send(click_message((cx - 0.2, 0.1, 3.0), (cx - 0.2, 0.1, 0.0)))  # start
        client.send(click_message((cx + 0.3, -0.2, 3.0), (cx + 0.3, -0.2, 0.0)))  # goal
        assert view.observer.plans_drawn.wait(20)
        assert len(view.state.plans) == 2 and "not measured" in view.panel.results.content
        client.close()
    finally:
        app.stop()


def test_the_explorer_maps_more_than_two_dimensions_by_pca(tmp_path):
    from explorer.colouring import cluster_raster
    from explorer.layout import MapLayout
    from explorer.registry import ModelRegistry
    from explorer.session import TabState, plan_all

    rng = np.random.default_rng(3)
    xy, lengths = ragged(rng, d=2)
    # (x, y, vx, vy)-like data: two positions and their (noisy) velocities, which vary less
    obs = np.concatenate([xy, 0.1 * np.diff(xy, axis=0, prepend=xy[:1]) + rng.normal(0, 0.01, xy.shape)], axis=1)
    path = tmp_path / "state.npz"
    np.savez(path, observations=obs, episode_lengths=lengths)
    reg = ModelRegistry(n_clusters=4, cache_dir=tmp_path / "cache", extra_domains=[str(path)])
    try:
        domain = reg.domain(str(path))
        layout = MapLayout(domain)
        assert not layout.projection.flat and domain.obs_dim == 4
        # the map shows the data's spread: the projected training observations fill the square
        pts = layout.to_world(0, domain.walks[0])[:, :2] - [layout.centres_x[0], 0.0]
        assert np.abs(pts).max() <= 1.0
        # a click picks the training observation projected nearest to it
        down = np.array([0.0, 0.0, -1.0])
        state = TabState(str(path), ["kmeans", "temporal-kmeans"])
        target = domain.walks[2, 4]
        at = layout.projection.to_map(target)[0]
        assert state.click(domain, layout.pick(np.array([layout.centres_x[0] + at[0], at[1], 3.0]), down)).kind == \
            "start"
        np.testing.assert_allclose(state.start, target)
        models = [(m, reg.label(m, str(path)), reg.get(str(path), m)) for m in state.methods]
        assert cluster_raster(domain, models[0][2], res=20).shape == (20, 20, 3)
        plans = plan_all(domain, models, state.start, domain.walks[5, 3])
        assert all(p.headline in ("planned", "no plan") for p in plans)
        assert any(p.waypoints is not None and p.waypoints.shape[1] == 4 for p in plans)
    finally:
        reg.close()
