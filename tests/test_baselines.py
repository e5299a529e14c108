"""Discrete planning (TransitionGraph) and the clustering baselines on small tunnels data."""

from __future__ import annotations

import numpy as np
import pytest

from cigan.baselines import KMeansAbstraction, SpectralAbstraction, TemporalKMeansAbstraction
from cigan.data import Dataset
from cigan.planning import TransitionGraph


# ============================================================================ TransitionGraph
def test_dijkstra_returns_none_on_a_disconnected_graph():
    P = np.array([[0.0, 1.0, 0.0, 0.0],
                  [1.0, 0.0, 0.0, 0.0],
                  [0.0, 0.0, 0.0, 1.0],
                  [0.0, 0.0, 1.0, 0.0]])
    g = TransitionGraph(P)
    assert g.shortest_paths(np.array([0, 0, 2]), np.array([2, 1, 3])) == [None, [0, 1], [2, 3]]


def test_dijkstra_takes_the_maximum_probability_path_not_the_fewest_hops():
    # 0 → 3 directly with p = 0.1, or 0 → 1 → 2 → 3 with p = 0.9 each (0.729 in all)
    P = np.array([[0.0, 0.9, 0.0, 0.1],
                  [0.05, 0.0, 0.9, 0.05],
                  [0.0, 0.05, 0.0, 0.95],
                  [0.0, 0.0, 0.0, 1.0]])
    g = TransitionGraph(P, epsilon=0.01)
    assert g.shortest_paths(np.array([0]), np.array([3])) == [[0, 1, 2, 3]]
    # and it follows the edges' direction: nothing leaves state 3
    assert g.shortest_paths(np.array([3]), np.array([0])) == [None]


def test_probability_one_edges_are_usable():
    """-log 1 = 0 would read as "no edge" to scipy; the weights are clipped above 0 instead."""
    P = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    assert TransitionGraph(P).shortest_paths(np.array([0]), np.array([2])) == [[0, 1, 2]]


def test_counts_and_labels_give_the_same_graph_and_self_pairs_count_only_when_asked():
    labels, labels_next = np.array([0, 0, 0, 1, 1, 2]), np.array([0, 1, 2, 1, 0, 2])
    counts = np.zeros((3, 3))
    np.add.at(counts, (labels, labels_next), 1.0)
    for count_self in (False, True):
        a = TransitionGraph.from_labels(labels, labels_next, 3, count_self=count_self)
        b = TransitionGraph.from_counts(counts, count_self=count_self)
        np.testing.assert_array_equal(a.transition, b.transition)
    np.testing.assert_array_equal(TransitionGraph.from_counts(counts).transition,
                                  [[0.0, 0.5, 0.5], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(TransitionGraph.from_counts(counts, count_self=True).transition[0], [1 / 3] * 3)
    assert counts[0, 0] == 1.0  # the counts given are not changed


def test_epsilon_drops_edges_with_probability_at_most_epsilon():
    P = np.array([[0.0, 0.95, 0.05], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    g = TransitionGraph(P, epsilon=0.05)
    assert not g.edges[0, 2] and g.edges[0, 1]
    assert g.shortest_paths(np.array([0]), np.array([2])) == [None]  # P = ε is dropped
    g = TransitionGraph(P, epsilon=0.04)
    assert g.edges[0, 2]
    assert g.shortest_paths(np.array([0]), np.array([2])) == [[0, 2]]


def test_self_loops_are_never_edges_and_start_equal_goal_is_one_state():
    P = np.array([[1.0, 0.0], [0.0, 1.0]])
    g = TransitionGraph(P)
    assert not g.edges.any()
    assert g.shortest_paths(np.array([0, 1]), np.array([0, 1])) == [[0], [1]]
    assert g.shortest_paths(np.array([0]), np.array([1])) == [None]


def test_many_pairs_with_repeated_sources_in_one_call():
    P = np.array([[0.0, 0.5, 0.5], [0.5, 0.0, 0.5], [0.5, 0.5, 0.0]])
    g = TransitionGraph(P)
    paths = g.shortest_paths(np.array([2, 0, 2, 0]), np.array([0, 1, 1, 0]))
    assert paths == [[2, 0], [0, 1], [2, 1], [0]]
    assert g.shortest_paths(np.array([], dtype=int), np.array([], dtype=int)) == []
    assert g.n_states == 3


def test_transition_matrix_must_be_square():
    with pytest.raises(ValueError, match="square"):
        TransitionGraph(np.zeros((2, 3)))


def test_from_labels_without_and_with_self_counts():
    labels = np.array([0, 0, 0, 0, 1, 1])
    labels_next = np.array([0, 1, 1, 2, 1, 0])
    g = TransitionGraph.from_labels(labels, labels_next, 4, count_self=False)
    np.testing.assert_allclose(g.transition, [[0, 2 / 3, 1 / 3, 0], [1, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]])
    g = TransitionGraph.from_labels(labels, labels_next, 4, count_self=True)
    np.testing.assert_allclose(g.transition, [[1 / 4, 2 / 4, 1 / 4, 0], [1 / 2, 1 / 2, 0, 0], [0, 0, 0, 0],
                                              [0, 0, 0, 0]])
    assert g.epsilon == 0.05
    # rows without data stay 0; states with no data are unreachable
    assert g.shortest_paths(np.array([0]), np.array([3])) == [None]


# ============================================================================ clustering baselines
N_CLUSTERS = 16
BASELINES = [KMeansAbstraction, TemporalKMeansAbstraction, SpectralAbstraction]


@pytest.fixture(scope="module")
def data(tunnels):
    return Dataset.generate(tunnels, 0)


@pytest.fixture(scope="module")
def pairs(tunnels):
    rng = np.random.default_rng(5)
    starts, goals = tunnels.sample_starts(60, rng), tunnels.sample_starts(60, rng)
    goals[:5] = starts[:5]  # start and goal in one cell too
    return starts, goals


@pytest.fixture(scope="module")
def fitted(tunnels, data):
    return {cls: cls(tunnels, n_clusters=N_CLUSTERS, seed=0).fit(data) for cls in BASELINES}


@pytest.mark.parametrize("cls", BASELINES, ids=lambda c: c.__name__)
def test_baseline_fit_and_encode(fitted, data, cls):
    model = fitted[cls]
    k = len(model.centroids_)
    assert 1 <= k <= N_CLUSTERS and model.centroids_.shape == (k, 2)
    assert model.graph_.n_states == k
    labels = model.encode(data.o[:500])
    assert labels.shape == (500,) and np.issubdtype(labels.dtype, np.integer)
    assert labels.min() >= 0 and labels.max() < k


@pytest.mark.parametrize("cls", BASELINES, ids=lambda c: c.__name__)
def test_baseline_plans_start_at_start_end_at_goal_with_centroids_between(fitted, pairs, cls):
    model = fitted[cls]
    starts, goals = pairs
    plans = model.plan_observations(starts, goals)
    assert len(plans) == len(starts)
    assert any(p is not None for p in plans)
    for s, g, p in zip(starts, goals, plans):
        if p is None:
            continue
        assert p.ndim == 2 and p.shape[1] == 2 and len(p) >= 3
        assert np.array_equal(p[0], s) and np.array_equal(p[-1], g)
        middle = p[1:-1]
        assert all(np.any(np.all(model.centroids_ == w, axis=1)) for w in middle)
        # the waypoints follow the abstract plan from the start's cell to the goal's cell
        assert np.array_equal(middle[0], model.centroids_[model.encode(s[None])[0]])
        assert np.array_equal(middle[-1], model.centroids_[model.encode(g[None])[0]])


@pytest.mark.parametrize("cls", BASELINES, ids=lambda c: c.__name__)
def test_baseline_same_seed_gives_identical_plans(tunnels, data, fitted, pairs, cls):
    again = cls(tunnels, n_clusters=N_CLUSTERS, seed=0).fit(data)
    a, b = fitted[cls].plan_observations(*pairs), again.plan_observations(*pairs)
    assert np.array_equal(fitted[cls].centroids_, again.centroids_)
    assert all((x is None and y is None) or (x is not None and y is not None and np.array_equal(x, y))
               for x, y in zip(a, b))


def test_baseline_plans_are_judged_by_the_oracle(tunnels, fitted, pairs):
    starts, goals = pairs
    plans = fitted[KMeansAbstraction].plan_observations(starts, goals)
    verdicts = tunnels.check_plans(starts, goals, plans)
    assert len(verdicts) == len(plans)
    assert all(isinstance(v.feasible, (bool, np.bool_)) and v.reason for v in verdicts)


@pytest.mark.parametrize("cls", BASELINES, ids=lambda c: c.__name__)
def test_routes_decoder_walks_the_same_cluster_plan_through_real_observations(tunnels, data, fitted, pairs, cls):
    """decoder="routes": the same graph and "no plan" answers as the centroids, waypoints that are (float32) real
    observations, and at least as many feasible plans."""
    routed = cls(tunnels, n_clusters=N_CLUSTERS, seed=0, decoder="routes").fit(data)
    np.testing.assert_array_equal(routed.graph_.transition, fitted[cls].graph_.transition)
    starts, goals = pairs
    plans, centroid_plans = routed.plan_observations(starts, goals), fitted[cls].plan_observations(starts, goals)
    assert [p is None for p in plans] == [p is None for p in centroid_plans]
    real = {tuple(o) for o in data.observations.astype(np.float32).astype(np.float64)}
    middle = [tuple(w) for p in plans if p is not None for w in p[1:-1]]
    assert middle and np.mean([w in real for w in middle]) > 0.95
    for s, g, p in zip(starts, goals, plans):
        assert p is None or (np.array_equal(p[0], s) and np.array_equal(p[-1], g))
    feasible = [sum(v.feasible for v in tunnels.check_plans(starts, goals, ps)) for ps in (plans, centroid_plans)]
    assert feasible[0] >= feasible[1]


def test_unknown_baseline_decoder_is_refused_at_fit(tunnels, data):
    from cigan.errors import CiganError

    model = KMeansAbstraction(tunnels, n_clusters=4, decoder="generator")  # the constructor only stores it
    with pytest.raises(CiganError, match="decoder"):
        model.fit(data)
