"""The imagined protocol: the reachability critic and planning through the generator's samples, with no data."""

import contextlib
import io
import json

import numpy as np
import pytest
import torch
from benchmark_modules import load_benchmark
from safetensors.torch import load_file, save_file

from cigan.causal_infogan import CausalInfoGAN
from cigan.data import Dataset
from cigan.domains import make_domain
from cigan.errors import CiganError
from cigan.evaluation.pairs import evaluation_set
from cigan.io import sha256
from cigan.model.critic import CriticConfig, fit_critic


@pytest.fixture(scope="module")
def tunnels():
    return make_domain("tunnels")


@pytest.fixture(scope="module")
def imagined_model(tunnels):
    data = Dataset.generate(tunnels, 0)
    return CausalInfoGAN(tunnels, protocol="imagined", iterations=150, critic_iterations=60, progress=False).fit(data)


def _same(p, q):
    return all((a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))
               for a, b in zip(p, q))


def test_imagined_plans_read_no_data(imagined_model, tunnels, tmp_path):
    """A checkpoint stripped of every data table plans exactly as the fitted model."""
    dev = evaluation_set(tunnels, "dev")
    before = imagined_model.plan_observations(dev.starts[:60], dev.goals[:60])
    imagined_model.save(tmp_path)
    weights = load_file(tmp_path / "model.safetensors")
    assert any(k.startswith("extra.") for k in weights)  # the data protocol's tables were saved ...
    save_file({k: v for k, v in weights.items() if not k.startswith("extra.")}, tmp_path / "model.safetensors")
    config = json.loads((tmp_path / "config.json").read_text())
    config["extras"] = []
    config["weights_sha256"] = sha256((tmp_path / "model.safetensors").read_bytes())  # the config names its weights
    (tmp_path / "config.json").write_text(json.dumps(config))
    loaded = CausalInfoGAN.load(tmp_path, tunnels)  # ... and are gone now
    assert loaded.protocol == "imagined" and loaded.planning_tables_ is None and loaded.routes_ is None
    after = loaded.plan_observations(dev.starts[:60], dev.goals[:60])
    assert any(p is not None for p in after)
    assert _same(before, after)
    for p, s, g in zip(after, dev.starts[:60], dev.goals[:60]):
        if p is not None:  # the plan runs from the real start to the real goal through generated nodes
            assert np.array_equal(p[0], s) and np.array_equal(p[-1], g)
            nodes = loaded.hallucinated().nodes
            assert all(np.any(np.all(nodes == w, axis=1)) for w in p[1:-1])


def test_save_load_gives_identical_imagined_plans(imagined_model, tunnels, tmp_path):
    dev = evaluation_set(tunnels, "dev")
    imagined_model.save(tmp_path)
    loaded = CausalInfoGAN.load(tmp_path, tunnels)
    assert _same(imagined_model.plan_observations(dev.starts[:40], dev.goals[:40]),
                 loaded.plan_observations(dev.starts[:40], dev.goals[:40]))


def test_a_prepared_start_plans_as_an_unprepared_one_and_links_once(imagined_model, tunnels, tmp_path, monkeypatch):
    """`prepare_start` (the explorer's start click) links the start ahead; the goal's plan is the same, and the
    start is not linked again (a fresh graph, so nothing is remembered from the other tests)."""
    imagined_model.save(tmp_path)
    fresh, prepared = CausalInfoGAN.load(tmp_path, tunnels), CausalInfoGAN.load(tmp_path, tunnels)
    dev = evaluation_set(tunnels, "dev")
    graph = prepared.hallucinated()
    calls = []
    real_links = graph.links
    monkeypatch.setattr(graph, "links", lambda points, outgoing: calls.append(outgoing) or real_links(points, outgoing))
    for s, g in zip(dev.starts[:12], dev.goals[:12]):
        prepared.prepare_start(s)
        assert calls[-1] is True
        n = len(calls)
        assert _same(prepared.plan_observations(s[None], g[None]), fresh.plan_observations(s[None], g[None]))
        assert calls[n:] == [False]  # only the goal was linked by the plan


def test_a_saved_graph_is_reused_only_when_it_fits(imagined_model, tunnels, tmp_path, monkeypatch, caplog):
    """A checkpoint saved after the graph was built holds it (nodes and one verdict bit per candidate hop): the
    load plans the same without generating nodes or judging hops again; under another config, or with verdicts
    that do not fit the candidates, it is built afresh."""
    from cigan.planning import imagined
    from cigan.planning.hop_judge import HopJudge
    from cigan.planning.imagined import SAVED_PREFIX, HallucinatedGraph, ImaginedConfig
    dev = evaluation_set(tunnels, "dev")
    before = imagined_model.plan_observations(dev.starts[:40], dev.goals[:40])  # builds the graph
    imagined_model.save(tmp_path)
    loaded = CausalInfoGAN.load(tmp_path, tunnels)
    assert sorted(loaded.saved_graph_) == [f"{SAVED_PREFIX}{k}" for k in
                                           ("config", "counts", "hops_sha256", "nodes", "verdicts")]
    assert loaded.planning_tables_ is not None  # the graph's extras are not taken for planning tables
    variant = loaded.with_params(protocol="data").with_params(protocol="imagined")  # as the explorer makes them
    assert variant.saved_graph_ is loaded.saved_graph_

    def never(*_a, **_k):
        raise AssertionError("the saved graph was not used")
    with monkeypatch.context() as m:
        m.setattr(imagined, "hallucinate", never)
        m.setattr(HopJudge, "accept", never)
        graph = HallucinatedGraph(loaded.model_, ImaginedConfig(seed=loaded.seed), saved=loaded.saved_graph_)
    built = imagined_model.hallucinated()
    assert np.array_equal(graph.nodes, built.nodes) and np.array_equal(graph.edges, built.edges)
    assert _same(before, loaded.plan_observations(dev.starts[:40], dev.goals[:40]))

    calls = []
    monkeypatch.setattr(imagined, "hallucinate",
                        lambda *_: calls.append(1) or np.asarray(loaded.saved_graph_[f"{SAVED_PREFIX}nodes"],
                                                                 dtype=np.float64))
    HallucinatedGraph(loaded.model_, ImaginedConfig(seed=loaded.seed, threshold=0.45), saved=loaded.saved_graph_)
    assert calls == [1]  # another config: built afresh
    bad = dict(loaded.saved_graph_)
    bad[f"{SAVED_PREFIX}hops_sha256"] = torch.zeros(32, dtype=torch.uint8)
    again = HallucinatedGraph(loaded.model_, ImaginedConfig(seed=loaded.seed), saved=bad)
    assert "judged afresh" in caplog.text and np.array_equal(again.edges, built.edges)


def test_the_data_protocol_refuses_a_model_without_tables_and_imagined_refuses_no_critic(tunnels):
    data = Dataset.generate(tunnels, 0)
    m = CausalInfoGAN(tunnels, protocol="data", iterations=20, critic_iterations=0, progress=False).fit(data)
    with pytest.raises(Exception, match="critic"):
        m.with_options(protocol="imagined")


SHORT_CRITICS = {"fourier": CriticConfig(iterations=600, batch=512), "grid": CriticConfig.of(500, 128, "grid")}
"""A short training of each point field (the grid's is the fast recipe's, `TrainConfig.fast`)."""


@pytest.mark.parametrize("field", sorted(SHORT_CRITICS))
def test_critic_learns_the_meridian(tunnels, field):
    """After a short training, real one-step moves score above moves straight across the meridian."""
    torch.manual_seed(0)
    data = Dataset.generate(tunnels, 0)
    critic = fit_critic(data.trajectories, np.ones(2), SHORT_CRITICS[field])
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.9, 0.9, 400)
    across_a = np.stack([x, np.full(400, -0.06)], 1)
    across_b = np.stack([x, np.full(400, -0.14)], 1)
    traj = data.trajectories
    real_a, real_b = traj[:, :-1].reshape(-1, 2)[:400], traj[:, 1:].reshape(-1, 2)[:400]
    assert critic.probability(real_a, real_b).mean() > 2 * critic.probability(across_a, across_b).mean()
    assert 0.0 < critic.hop.item() < 0.2


def test_critic_never_accepts_dropping_the_key():
    """A one-way flag moved against the data's direction is rejected whatever the network says."""
    dom = make_domain("door-key")
    data = Dataset.generate(dom, 0)
    critic = fit_critic(data.trajectories[:50], np.ones(3), CriticConfig(iterations=0))
    assert critic.one_way.tolist() == [False, False, True] and critic.one_way_sign[2].item() == 1.0
    a = np.array([[0.5, 0.5, 1.0]] * 3)
    b = np.array([[0.52, 0.5, 0.0]] * 3)
    assert np.all(critic.probability(a, b) < 1e-9)


@pytest.mark.parametrize("field", sorted(SHORT_CRITICS))
def test_critic_learns_where_the_key_is_picked_up(field):
    """The key head (a soft maximum over the segment's points) accepts pick-ups through the key region and
    rejects those far from it; short moves, as the hallucinated graph's hops are."""
    dom = make_domain("door-key")
    data = Dataset.generate(dom, 0)
    critic = fit_critic(data.trajectories, np.ones(3), SHORT_CRITICS[field])
    rng = np.random.default_rng(1)
    angle = rng.uniform(0, 2 * np.pi, 200)
    ring = np.stack([0.7 + 0.25 * np.cos(angle), 0.7 + 0.25 * np.sin(angle)], 1)  # 0.05 outside the region
    into = np.stack([0.7 + 0.1 * np.cos(angle), 0.7 + 0.1 * np.sin(angle)], 1)   # 0.1 inside it
    far_a = np.stack([rng.uniform(-0.9, 0.2, 200), rng.uniform(0.1, 0.9, 200)], 1)
    far_b = far_a + np.array([0.1, 0.0])
    off, on = np.zeros((200, 1)), np.ones((200, 1))
    touching = critic.probability(np.hstack([ring, off]), np.hstack([into, on]))
    missing = critic.probability(np.hstack([far_a, off]), np.hstack([far_b, on]))
    assert touching.mean() > 0.3 and missing.mean() < 0.5 * touching.mean()


def test_a_grid_critic_saves_and_loads_and_a_bad_field_is_named(tunnels, tmp_path):
    """The grid field round-trips through a checkpoint (the same probabilities); an unknown field is refused by
    name before anything trains."""
    data = Dataset.generate(tunnels, 0)
    m = CausalInfoGAN(tunnels, protocol="imagined", iterations=40, critic_iterations=40, critic_field="grid",
                      progress=False).fit(data)
    assert m.model_.critic.field_kind == "grid"
    m.save(tmp_path / "m")
    loaded = CausalInfoGAN.load(tmp_path / "m", tunnels)
    traj = data.trajectories
    a, b = traj[:, :-1].reshape(-1, 2)[:300], traj[:, 1:].reshape(-1, 2)[:300]
    assert loaded.model_.config.critic_field == "grid"
    assert np.array_equal(m.model_.critic.probability(a, b), loaded.model_.critic.probability(a, b))
    with pytest.raises(CiganError, match="critic_field must be one of fourier, grid, got 'hash'"):
        CausalInfoGAN(tunnels, iterations=40, critic_field="hash", progress=False).fit(data)
    with pytest.raises(CiganError, match="CriticConfig.field: expected"):
        fit_critic(traj, np.ones(2), CriticConfig(iterations=1, field="hash"))


def test_the_fast_recipe_benchmark_times_its_phases_and_tables_them(tmp_path, monkeypatch):
    """benchmarks/fast_recipe.py end to end, shortened: an ensemble of 2 seeds with the fast recipe's grid critic,
    each phase timed, the JSON and the markdown row written."""
    fast = load_benchmark("fast_recipe")
    monkeypatch.setattr(fast, "RESULTS", tmp_path / "fast_recipe")
    fast.main(fast.Args(domains=["tunnels"], seeds=2, iterations=30, no_score=True))
    r = json.loads((tmp_path / "fast_recipe" / "tunnels_fast.json").read_text())
    assert r["config"]["critic_field"] == "grid" and r["config"]["iterations"] == 30 and r["seeds"] == [0, 1]
    assert r["gan_phase_s"] > 0 and len(r["post_gan_s"]) == 2
    assert r["train_s"] == pytest.approx(r["gan_phase_s"] + sum(r["post_gan_s"]))
    assert "| tunnels | fast | **" in (tmp_path / "fast_recipe.md").read_text()


def test_the_sweep_names_a_bad_variant():
    """benchmarks/imagined_sweep.py: an unknown field or a value that is not a literal is an error naming it."""
    from cigan.errors import CiganError

    sweep = load_benchmark("imagined_sweep")
    assert sweep.parse_variant("") == {}
    assert sweep.parse_variant("threshold=0.4, link_threshold=0.3") == {"threshold": 0.4, "link_threshold": 0.3}
    with pytest.raises(CiganError, match="'thresh=0.4'.*FIELD one of"):
        sweep.parse_variant("thresh=0.4")
    with pytest.raises(CiganError, match="threshold expects a Python literal.*'abc'"):
        sweep.parse_variant("threshold=abc")


def _judge(config, critic=None):
    from cigan.planning.hop_judge import HopJudge
    return HopJudge(config, critic)


def test_link_trust_cuts_only_the_real_ends():
    """The unchecked part of a link is cut next to the real start or goal only, in x, y only, and a short hop
    keeps its middle."""
    from cigan.planning.imagined import ImaginedConfig
    judge = _judge(ImaginedConfig(link_trust=0.01))
    a = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    b = np.array([[0.1, 0.0, 1.0], [0.0, 0.004, 1.0]])
    a2, b2 = judge.trust(a, b, np.array([True, True]), np.array([False, True]))
    assert np.allclose(a2[0], [0.01, 0.0, 1.0]) and np.array_equal(b2[0], b[0])  # from the start only
    assert np.allclose(a2[1, :2], [0.0, 0.002]) and np.allclose(b2[1, :2], [0.0, 0.002])  # met in the middle
    assert a2[1, 2] == 0.0 and b2[1, 2] == 1.0  # the flags are left as they are
    same = _judge(ImaginedConfig(link_trust=0.0)).trust(a, b, True, True)
    assert all(np.array_equal(x, y) for x, y in zip(same, (a, b)))  # 0: off


def test_change_cost_weighs_only_key_changes_by_the_critics_doubt():
    dom = make_domain("door-key")
    critic = fit_critic(Dataset.generate(dom, 0).trajectories[:200], np.ones(3), CriticConfig(iterations=30))
    from cigan.planning.imagined import ImaginedConfig
    config = ImaginedConfig(change_cost=0.3)
    judge = _judge(config, critic)
    a = np.array([[0.5, 0.5, 0.0], [0.5, 0.5, 0.0]])
    b = np.array([[0.55, 0.5, 0.0], [0.55, 0.5, 1.0]])
    extra = judge.change_cost(a, b)
    p = critic.probability(a[1:], b[1:], spacing=config.spacing, change_margin=config.change_margin)
    assert extra[0] == 0.0 and np.isclose(extra[1], 0.3 * (1 - p[0])) and extra[1] > 0
    assert np.all(_judge(ImaginedConfig(change_cost=0.0), critic).change_cost(a, b) == 0.0)


def test_relinked_shares_nodes_and_edges_and_refuses_other_fields():
    """A sweep over the link fields reuses one graph: `relinked` keeps its nodes and edges, starts its margin checks
    afresh, and refuses a change of any field the nodes or edges depend on."""
    from cigan.planning.edge_checks import EdgeChecks
    from cigan.planning.imagined import HallucinatedGraph, ImaginedConfig
    graph = HallucinatedGraph.__new__(HallucinatedGraph)  # no nodes to build: only what relinked reads
    graph.config, graph.critic = ImaginedConfig(), None
    graph.nodes, graph.edges = np.zeros((3, 2)), np.array([[0, 1], [1, 2]])
    graph.checks = EdgeChecks(graph.edges, np.ones(2), 3)
    graph.checks.record(np.arange(2), np.array([True, False]))
    other = graph.relinked(ImaginedConfig(link_threshold=0.2, link_trust=0.0))
    assert other.nodes is graph.nodes and other.edges is graph.edges and other.config.link_threshold == 0.2
    assert other.judge.config.link_threshold == 0.2
    assert np.array_equal(other.checks.state, [0, 0]) and np.array_equal(graph.checks.state, [1, -1])
    with pytest.raises(ValueError, match="link_threshold, link_trust"):
        graph.relinked(ImaginedConfig(threshold=0.5))


def test_shipped_models_names_a_bad_domain_or_folder(tmp_path):
    """benchmarks/shipped_models.py: a domain without a shipped model, or a --models path that is not a folder, is
    an error naming it, raised before any model is loaded or any result written."""
    from cigan.errors import CiganError

    shipped = load_benchmark("shipped_models")
    with pytest.raises(CiganError, match=r"no shipped model for \['maze:nowhere'\]"):
        shipped.main(shipped.Args(domains=["tunnels", "maze:nowhere"]))
    with pytest.raises(CiganError, match="--models: .*missing.* is not a folder"):
        shipped.main(shipped.Args(domains=["tunnels"], models=tmp_path / "missing"))


def test_ship_models_chooses_on_dev_by_the_worse_protocol(tmp_path, monkeypatch):
    """benchmarks/ship_models.py ships, of the saved seeds, the one whose worse dev feasibility of the two protocols
    is highest (test numbers play no part); a seed without its benchmark result, or no saved seed, is an error
    naming it, raised before anything is copied."""
    from cigan.errors import CiganError

    ship = load_benchmark("ship_models")
    monkeypatch.setattr(ship, "RESULTS", tmp_path / "results")
    (tmp_path / "results").mkdir()
    runs = {0: (1.0, 0.5, 0.0), 1: (0.9, 0.9, 0.1), 2: (0.95, 0.85, 1.0)}  # dev imagined, dev data, test (both)
    for seed, (imagined, data, test) in runs.items():
        (tmp_path / "ck" / f"tunnels-seed{seed}").mkdir(parents=True)
        planners = {k: {"dev": {"feasibility": v}, "test": {"feasibility": test}}
                    for k, v in (("imagined", imagined), ("data", data))}
        (tmp_path / "results" / f"tunnels_seed{seed}.json").write_text(json.dumps({"planners": planners}))
    choice = ship.choose("tunnels", tmp_path / "ck")
    assert choice["seed"] == 1 and choice["seeds_saved"] == [0, 1, 2]
    (tmp_path / "ck" / "door-key-seed3").mkdir()
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(CiganError, match=r"door-key-seed3.*no benchmark result"):
        ship.main(ship.Args(checkpoints=tmp_path / "ck", domains=["tunnels", "door-key"], out=out))
    with pytest.raises(CiganError, match=r"holds no maze-spiral-seed\* folder"):
        ship.main(ship.Args(checkpoints=tmp_path / "ck", domains=["maze:spiral"], out=out))
    with pytest.raises(CiganError, match=r"no shipped model for \['maze:nowhere'\]"):
        ship.main(ship.Args(checkpoints=tmp_path / "ck", domains=["maze:nowhere"], out=out))
    assert list(out.iterdir()) == []  # nothing copied


@pytest.fixture(scope="module")
def graph_checkpoint(imagined_model, tunnels, tmp_path_factory):
    """`python -m cigan.planning.add_graph DIR` run once on a checkpoint saved without its graph (built with its
    margin checks, about 30 s): (the folder, what it printed). Shared by the two tests below."""
    from cigan.planning import add_graph

    ck = tmp_path_factory.mktemp("graph") / "ck"
    fresh = CausalInfoGAN.load(_saved(imagined_model, ck), tunnels)  # never planned: no graph
    fresh.save(ck)
    extras = json.loads((ck / "config.json").read_text())["extras"]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        add_graph.main(add_graph.Args(ck))
    return ck, extras, out.getvalue()


def test_add_graph_stores_the_graph_in_a_checkpoint_and_names_a_bad_folder(graph_checkpoint, imagined_model,
                                                                           tunnels, tmp_path):
    """`python -m cigan.planning.add_graph DIR`: a checkpoint saved without its graph gets it (a load then has it);
    a folder that is not a checkpoint is a one-line error naming it, and nothing is written there."""
    from cigan.planning import add_graph
    from cigan.planning.imagined import SAVED_PREFIX

    ck, extras_before, printed = graph_checkpoint
    assert not any(k.startswith(SAVED_PREFIX) for k in extras_before)
    assert "stored the hallucinated graph" in printed
    loaded = CausalInfoGAN.load(ck, tunnels)
    assert np.array_equal(np.asarray(loaded.saved_graph_[f"{SAVED_PREFIX}nodes"], dtype=np.float64),
                          imagined_model.hallucinated().nodes)
    (tmp_path / "empty").mkdir()
    with pytest.raises(SystemExit, match=r"error: .*empty.* is not a checkpoint folder \(no config.json\)"):
        add_graph.main(add_graph.Args(tmp_path / "empty"))
    assert list((tmp_path / "empty").iterdir()) == []


def test_saved_margin_checks_plan_as_lazy_checking_does(graph_checkpoint, imagined_model, tunnels, tmp_path):
    """add_graph also stores every edge's margin check (`check_margins`): the load starts with all of them made,
    keeps them in `relinked` copies, and plans what lazy checking plans."""
    from cigan.planning.imagined import SAVED_PREFIX, ImaginedConfig

    dev = evaluation_set(tunnels, "dev")
    loaded = CausalInfoGAN.load(graph_checkpoint[0], tunnels)
    assert f"{SAVED_PREFIX}margins" in loaded.saved_graph_
    graph = loaded.hallucinated()
    assert (graph.checks.state != 0).all() and (graph.checks.state < 0).any()
    assert np.array_equal(graph.relinked(ImaginedConfig(seed=loaded.seed, link_trust=0.0)).checks.state,
                          graph.checks.state)
    lazy = CausalInfoGAN.load(_saved(imagined_model, tmp_path / "lazy"), tunnels)
    lazy.saved_graph_ = {k: v for k, v in lazy.saved_graph_.items() if k != f"{SAVED_PREFIX}margins"}
    assert (lazy.hallucinated().checks.state == 0).all()
    assert _same(lazy.plan_observations(dev.starts[:60], dev.goals[:60]),
                 loaded.plan_observations(dev.starts[:60], dev.goals[:60]))


def _saved(model, directory):
    model.save(directory)
    return directory


def test_data_budget_takes_the_full_data_cell_from_the_imagined_benchmark(tmp_path, monkeypatch, tunnels):
    """On all of a seed's walks, the data budget's Causal InfoGAN is the imagined benchmark's model of that seed:
    its stored test scores are used (both protocols); any smaller budget, or no stored result, trains (None)."""
    budget = load_benchmark("data_budget")
    monkeypatch.setattr(budget, "IMAGINED", tmp_path)
    monkeypatch.setattr(budget, "RESULTS", tmp_path / "results" / "data_budget")
    full = Dataset.generate(tunnels, 0)
    planners = {"imagined": {"test": {"feasibility": 0.9}}, "data": {"test": {"feasibility": 0.8}}}
    assert budget.from_imagined_benchmark("tunnels", full, full, 0) is None  # nothing stored yet
    (tmp_path / "tunnels_seed0.json").write_text(json.dumps({"fit_time_s": 12.0, "planners": planners}))
    cells = budget.from_imagined_benchmark("tunnels", full, full, 0)
    assert {k: v["test"] for k, v in cells.items()} == {"cigan-imagined": 0.9, "cigan-data": 0.8}
    assert budget.from_imagined_benchmark("tunnels", budget.subset(full, tunnels, 100, 0), full, 0) is None
