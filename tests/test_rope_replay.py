"""The rope replay graph (cigan.rope.replay): its hop-bounded search finds the cheapest path of at most k hops (against
a dense min-plus brute force), Dijkstra the cheapest of any length, plans are real training frames, and bad input is
a clear error. One end-to-end case with the shipped causal classifier on simulated runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from cigan.errors import CiganError
from cigan.rope import dataset
from cigan.rope.replay import RopeReplayGraph

SHIPPED_CLASSIFIER = Path(__file__).resolve().parents[1] / "assets/models/rope-cigan/classifier"


class DistanceScorer:
    """A stand-in classifier: score exp(-RMS pixel distance / 0.1), so near frames are likely one poke apart."""

    def pair_scores(self, o, o_next):
        d = np.sqrt(((np.asarray(o) - np.asarray(o_next)) ** 2).mean(axis=(1, 2)))
        return np.exp(-d / 0.1)


@pytest.fixture(scope="module")
def data():
    return dataset.generate(6, pokes_per_run=8, seed=3)


@pytest.fixture(scope="module")
def graph(data):
    return RopeReplayGraph(DistanceScorer(), neighbours=4, min_score=0.1).fit(data)


def _dense(g: RopeReplayGraph) -> np.ndarray:
    n = len(g.frames_)
    W = np.full((n, n), np.inf)
    W[g.edges_[:, 0], g.edges_[:, 1]] = g.costs_
    np.fill_diagonal(W, 0.0)
    return W


def _cost(g: RopeReplayGraph, path: list[int]) -> float:
    W = _dense(g)
    return float(sum(W[a, b] for a, b in zip(path[:-1], path[1:])))


def test_bounded_search_is_the_cheapest_path_of_at_most_k_hops(graph):
    W = _dense(graph)
    n = len(W)
    rng = np.random.default_rng(0)
    s, t = rng.integers(0, n, 40), rng.integers(0, n, 40)
    for k in (1, 2, 4, 9):
        D = W.copy()  # D[a, b]: cheapest cost of at most k hops (min-plus power, diagonal 0 lets a path stop)
        for _ in range(k - 1):
            D = np.min(D[:, :, None] + W[None, :, :], axis=1)
        paths = graph.plan(s, t, max_hops=k)
        for a, b, p in zip(s, t, paths):
            if not np.isfinite(D[a, b]):
                assert p is None
                continue
            assert p is not None and p[0] == a and p[-1] == b and len(p) - 1 <= k
            assert np.isfinite(W[p[:-1], p[1:]]).all()  # only edges of the graph
            assert _cost(graph, p) == pytest.approx(D[a, b], abs=1e-9)
    # Dijkstra: the cheapest of any length, never dearer than a bounded path
    free = graph.plan(s, t)
    for a, b, p, q in zip(s, t, free, graph.plan(s, t, max_hops=2)):
        if q is not None:
            assert p is not None and _cost(graph, p) <= _cost(graph, q) + 1e-9


def test_plans_are_training_frames_snapped_and_resampled(data, graph):
    idx = np.array([0, 3, 10])
    assert (graph.encode(data.frames[idx]) == idx).all()  # a training frame snaps to itself
    plans, paths = graph.plan_frames(data.frames[[0, 9]], data.frames[[5, 17]], n_frames=10)
    for plan, path in zip(plans, paths):
        if path is None:
            continue
        assert plan.shape == (10, 64, 64) and len(path) <= 10
        np.testing.assert_array_equal(plan[0], graph.frames_[path[0]])
        np.testing.assert_array_equal(plan[-1], graph.frames_[path[-1]])
        # every frame of the plan is a frame of the path, in order
        hit = [int(np.flatnonzero((graph.frames_[path] == f).all(axis=(1, 2)))[0]) for f in plan]
        assert hit == sorted(hit)


def test_bad_input_is_a_clear_error(data, graph):
    with pytest.raises(CiganError, match="not fitted"):
        RopeReplayGraph(DistanceScorer()).encode(data.frames[:2])
    with pytest.raises(CiganError, match="min_score"):
        RopeReplayGraph(DistanceScorer(), min_score=1.5).fit(data)
    with pytest.raises(CiganError, match="expected \\(n, 64, 64\\)"):
        graph.encode(np.zeros((2, 32, 32)))
    with pytest.raises(CiganError, match="max_hops"):
        graph.plan([0], [1], max_hops=0)
    with pytest.raises(CiganError, match="indices must be in"):
        graph.plan([0], [10_000])


def test_shipped_classifier_links_a_run(data):
    from cigan.rope.classifier import CausalClassifier

    clf = CausalClassifier.load(SHIPPED_CLASSIFIER)
    g = RopeReplayGraph(clf, neighbours=8).fit(data)
    assert 0 < g.stats_["edges"] <= g.stats_["candidates"]
    # the runs' consecutive frames are one poke (or a miss) apart: the classifier keeps most of them
    p = data.pairs(1)
    kept = {(int(a), int(b)) for a, b in g.edges_}
    assert np.mean([(int(a), int(b)) in kept for a, b in p]) > 0.7
    # so within a run, a few pokes apart, a path exists
    (path,) = g.plan([0], [4])
    assert path is not None and path[0] == 0 and path[-1] == 4


def test_hallucinated_graph_plans_through_imagined_frames_only(data):
    """HTM on the rope (cigan.rope.hallucinated): every frame of a plan is one G drew — the first and last are G at
    the encoder's codes of the real start and goal — and with no edge the paper's straight line stands in."""
    import torch

    from cigan.rope.hallucinated import HallucinatedRopeGraph
    from cigan.rope.model import RopeAbstraction

    torch.manual_seed(0)
    ab = RopeAbstraction("causal", width=4, batch=8, iterations=2, log_every=1, restarts=2, steps=2, hybrid_steps=1,
                         hybrid_restarts=1, encoder_iterations=2, n_samples=1, n_frames=5, progress=False).fit(data)
    starts, goals = data.frames[[0, 9]], data.frames[[5, 14]]
    ends = ab.encode_full(np.concatenate([starts, goals]))
    with torch.no_grad():
        ab.model_.generator.eval()
        want = ab.model_.generator.first(ends["z"], ends["s"], ends["s"]).numpy()[:, 0]
    plans, info = HallucinatedRopeGraph(ab, DistanceScorer(), n_nodes=40, neighbours=43, min_score=1e-30).plan_frames(
        starts, goals, n_frames=5)
    assert plans.shape == (2, 5, 64, 64) and info["found"] == [True, True] and info["frames"] == 44
    assert all(1 <= h <= 4 for h in info["hops"])
    np.testing.assert_allclose(plans[:, 0], want[:2], atol=1e-6)
    np.testing.assert_allclose(plans[:, -1], want[2:], atol=1e-6)
    plans, info = HallucinatedRopeGraph(ab, DistanceScorer(), n_nodes=40, min_score=1 - 1e-9).plan_frames(
        starts, goals, n_frames=5)
    assert info["found"] == [False, False] and info["edges"] == 0
    # the stand-in is the model's own plan, decoded as it decodes (its encoded noise path, not the best of K)
    assert ab.noise == "encoded"
    np.testing.assert_allclose(plans, np.stack(ab.plan_observations(starts, goals)), atol=1e-6)
    with pytest.raises(CiganError, match="goal"):
        HallucinatedRopeGraph(ab, DistanceScorer()).plan_frames(starts, goals[:1])
    # with a haze floor the nodes are drawn as the model's plans are (cleared), from the caller's encodings
    from cigan.rope.model import clear_haze

    ab.haze_floor = 0.3
    plans, info = HallucinatedRopeGraph(ab, DistanceScorer(), n_nodes=40, neighbours=43, min_score=1e-30).plan_frames(
        starts, goals, n_frames=5, codes=ends)
    assert info["found"] == [True, True]
    cleared = clear_haze(torch.from_numpy(want), 0.3).numpy()
    assert not np.allclose(cleared, want)  # the floor changes this G's frames, so the test can tell
    np.testing.assert_allclose(plans[:, 0], cleared[:2], atol=1e-6)
    np.testing.assert_allclose(plans[:, -1], cleared[2:], atol=1e-6)
    lit = (plans + 1) / 2
    assert not ((lit > 1e-6) & (lit < 0.3 - 1e-6)).any()  # no pixel dimmer than the floor but the background
    with pytest.raises(CiganError, match="4 rows"):
        HallucinatedRopeGraph(ab, DistanceScorer()).plan_frames(starts, goals, codes={"s": ends["s"][:3],
                                                                                     "z": ends["z"]})
