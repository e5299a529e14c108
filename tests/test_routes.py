"""The routes decoder alone (cigan.planning.routes, cigan.planning.route_search): tables that round-trip, routes
through real observations that respect one-way dimensions, edges crossed by real one-step moves, and the batched
searches and decoding that find exactly the routes of one search at a time."""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
import pytest

import cigan.planning.routes as routes_module
from cigan.errors import CiganError
from cigan.planning.route_search import RouteSearch, shortest_route
from cigan.planning.routes import RoutesDecoder, RouteTables, crossing_moves, one_way_dims, route_graph


def key_walks() -> np.ndarray:
    """Two walks whose positions are exact in float32 (the tables' precision)."""
    return np.array([[[0.0, 0.0, 0.0], [0.125, 0.0, 0.0], [0.25, 0.0, 1.0], [0.375, 0.0, 1.0]],  # picks up the key
                     [[0.375, 0.5, 0.0], [0.25, 0.5, 0.0], [0.125, 0.5, 0.0], [0.0, 0.5, 0.0]]])  # x both ways


def test_routes_take_moves_backwards_unless_they_change_a_one_way_dimension():
    """A route through the real observations may take a walk's move backwards, except a move that changes a
    dimension that only ever changes one way in the walks (door-key's key: the reverse of a pick-up would drop it)."""
    walks = key_walks()
    routes = RoutesDecoder.from_walks(np.zeros((2, 4), dtype=int), walks, 1, route_radius=0.005)
    a = walks[0]
    np.testing.assert_array_equal(one_way_dims(walks), [False, False, True])
    np.testing.assert_array_equal(np.array(routes.route(0, a[0], a[3])), a)
    np.testing.assert_array_equal(np.array(routes.route(0, a[1], a[0])), a[[1, 0]])  # backwards: allowed
    np.testing.assert_array_equal(np.array(routes.route(0, a[3], a[2])), a[[3, 2]])  # with the key: allowed
    assert routes.route(0, a[3], a[0]) == []  # would drop the key: no route


def test_an_edge_is_crossed_by_a_real_one_step_move_and_each_state_by_a_route():
    # one walk along y = 0 from state 0 (x < 0.25) into state 1; a second walk stays in state 1
    walks = np.array([[[x, 0.0] for x in (0.0, 0.125, 0.25, 0.375, 0.5)],
                      [[x, 0.5] for x in (0.375, 0.5, 0.625, 0.75, 0.875)]])
    labels = (walks[..., 0] > 0.3).astype(int)
    exits, entries = crossing_moves(labels, walks, 2)
    np.testing.assert_array_equal(exits[0, 1], [0.25, 0.0])
    np.testing.assert_array_equal(entries[0, 1], [0.375, 0.0])
    assert np.isnan(exits[1, 0]).all()  # no walk goes from 1 back to 0 in one step
    routes = RoutesDecoder.from_walks(labels, walks, 2)
    plan = routes.decode([[0, 1], None], np.array([[0.0, 0.0], [0.0, 0.0]]), np.array([[0.5, 0.0], [0.5, 0.0]]))
    assert plan[1] is None
    # start, route through state 0 to its exit, the exit, the entry, route through state 1 to the goal, goal
    np.testing.assert_array_equal(plan[0], [[0.0, 0.0], [0.0, 0.0], [0.125, 0.0], [0.25, 0.0], [0.25, 0.0],
                                            [0.375, 0.0], [0.375, 0.0], [0.5, 0.0], [0.5, 0.0]])


def test_tables_round_trip_through_arrays_and_plan_the_same():
    rng = np.random.default_rng(0)
    walks = np.cumsum(rng.normal(0, 0.01, size=(20, 30, 2)), axis=1)
    labels = (walks[..., 0] > 0).astype(int) + 2 * (walks[..., 1] > 0)
    i, t = np.meshgrid(np.arange(20), np.arange(25), indexing="ij")
    pairs = (walks[i, t].reshape(-1, 2), walks[i, t + 5].reshape(-1, 2), labels[i, t].ravel(), labels[i, t + 5].ravel())
    tables = RouteTables.build(labels, walks, 4, pairs=pairs)
    arrays = tables.to_arrays()
    assert arrays["labels"].dtype == np.int32 and arrays["walks"].dtype == np.float32
    back = RouteTables.from_arrays(arrays)
    for name in tables.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(back, name), getattr(tables, name))
    assert back.n_states == 4
    starts, goals = walks[:5, 0], walks[5:10, -1]
    paths = [[int(a), int(b)] if a != b else [int(a)] for a, b in zip(labels[:5, 0], labels[5:10, -1])]
    for p, q in zip(RoutesDecoder(tables).decode(paths, starts, goals), RoutesDecoder(back).decode(paths, starts, goals)):
        np.testing.assert_array_equal(p, q)
    with pytest.raises(KeyError):
        RouteTables.from_arrays({k: v for k, v in arrays.items() if k != "crossings"})


def test_a_state_without_observations_needs_a_fallback():
    walks = np.array([[[0.0, 0.0], [0.125, 0.0]]])
    routes = RoutesDecoder.from_walks(np.zeros((1, 2), dtype=int), walks, 2)  # state 1 has no observation
    with pytest.raises(CiganError, match="no training observation"):
        routes.edge_points([0, 1])
    fallback = RoutesDecoder(routes.tables, missing=lambda s: np.array([9.0, 9.0]))
    np.testing.assert_array_equal(fallback.edge_points([0, 1]), [[0.0625, 0.0], [9.0, 9.0]])


def test_route_graph_links_close_observations_at_three_times_their_length():
    walks = np.array([[[0.0, 0.0], [0.1, 0.0]], [[0.2, 0.004], [0.1, 0.004]]])  # x moves both ways
    g = route_graph(walks, 0.005)
    w = g.edges.toarray()
    assert w[0, 1] == pytest.approx(0.1) and w[1, 0] == pytest.approx(0.1)  # a move, both ways
    assert w[1, 3] == pytest.approx(3 * 0.004) and w[3, 1] == pytest.approx(3 * 0.004)  # a link
    assert w[0, 3] == 0 and w[0, 2] == 0 and route_graph(walks, 0.005, member=np.zeros((2, 2), dtype=bool)) is None


def lattice_walks() -> np.ndarray:
    """Walks on a lattice of step 0.125 (exact in float32): many routes of exactly equal length, so Dijkstra's
    ties decide the predecessors."""
    rng = np.random.default_rng(3)
    steps = np.array([[0.125, 0.0], [-0.125, 0.0], [0.0, 0.125], [0.0, -0.125]])
    return np.cumsum(steps[rng.integers(4, size=(6, 40))], axis=1)


def test_batched_searches_find_exactly_the_routes_of_one_search_at_a_time(monkeypatch):
    """RouteSearch.routes (one Dijkstra run per source, a tie check along each route) against shortest_route
    pair by pair: on a lattice full of equal-length routes (where the tie check sends routes to a search of
    their own), and across a one-way key pick-up (unreachable targets in the start's weak component)."""
    verdicts = []
    check = RouteSearch._unique_offers
    monkeypatch.setattr(RouteSearch, "_unique_offers", lambda self, *a: verdicts.append(check(self, *a)) or verdicts[-1])
    for walks in (lattice_walks(), key_walks()):
        g = route_graph(walks, 0.005)
        src, dst = (x.ravel() for x in np.meshgrid(np.arange(len(g.points)), np.arange(len(g.points))))
        found = RouteSearch(g).routes(src, dst)
        for s, t, path in zip(src, dst, found):
            want = shortest_route(g, int(s), int(t))
            assert (path is None) == (want is None) and (path is None or path.tolist() == want), (s, t)
    assert False in verdicts and True in verdicts  # ties along some routes, none along others
    assert found[int(np.flatnonzero((src == 3) & (dst == 0))[0])] is None  # would drop the key


def test_a_batch_decodes_as_each_path_alone(monkeypatch):
    """RoutesDecoder.decode (all the routes of the batch searched together, `routes`) gives the waypoints that
    `waypoints` gives path by path, on states of several pieces (routes that fall back to all the observations,
    whose graph decoders of the same walks share: not here, so that each finds its own routes)."""
    rng = np.random.default_rng(1)
    walks = np.cumsum(rng.normal(0, 0.01, size=(20, 30, 2)), axis=1).astype(np.float32).astype(np.float64)
    labels = (walks[..., 0] > 0).astype(int) + 2 * (walks[..., 1] > 0)
    obs = walks.reshape(-1, 2)
    starts, goals = obs[rng.integers(len(obs), size=40)], obs[rng.integers(len(obs), size=40)]
    paths = [None if i % 7 == 0 else [int(x) for x in rng.integers(4, size=1 + i % 4)] for i in range(40)]
    batch = RoutesDecoder.from_walks(labels, walks, 4).decode(paths, starts, goals)
    monkeypatch.setattr(routes_module, "_SHARED", OrderedDict())
    alone = RoutesDecoder.from_walks(labels, walks, 4)
    for p, s, g, got in zip(paths, starts, goals, batch):
        if p is None:
            assert got is None
            continue
        np.testing.assert_array_equal(got, np.concatenate([s[None], alone.waypoints(p, s, g), g[None]]))
    assert len(alone._searches) > 4  # some routes went through all the observations


def test_decoders_of_the_same_walks_share_the_graph_over_all_observations():
    rng = np.random.default_rng(2)
    walks = np.cumsum(rng.normal(0, 0.01, size=(5, 20, 2)), axis=1)
    a = RoutesDecoder.from_walks((walks[..., 0] > 0).astype(int), walks, 2)
    b = RoutesDecoder.from_walks((walks[..., 1] > 0).astype(int), walks, 2)
    other = RoutesDecoder.from_walks((walks[..., 1] > 0).astype(int), walks + 1.0, 2)
    assert a.graph(None, 0.005) is b.graph(None, 0.005) and a.search(None, 0.005) is b.search(None, 0.005)
    assert a.graph(None, 0.005) is not a.graph(None, 0.01) and other.graph(None, 0.005) is not a.graph(None, 0.005)
    assert a.graph(0, 0.005) is not b.graph(0, 0.005)


def test_graphs_built_beforehand_decode_the_same_and_leave_a_plan_nothing_to_build(monkeypatch):
    """RoutesDecoder.build_graphs (what the explorer runs when a data-protocol planner is made): afterwards
    decoding builds no graph, and the waypoints are those of a decoder that built its graphs on the way."""
    rng = np.random.default_rng(4)
    walks = np.cumsum(rng.normal(0, 0.01, size=(20, 30, 2)), axis=1).astype(np.float32).astype(np.float64)
    labels = (walks[..., 0] > 0).astype(int) + 2 * (walks[..., 1] > 0)
    obs = walks.reshape(-1, 2)
    starts, goals = obs[rng.integers(len(obs), size=20)], obs[rng.integers(len(obs), size=20)]
    paths = [[int(x) for x in rng.integers(4, size=1 + i % 4)] for i in range(20)]
    monkeypatch.setattr(routes_module, "_SHARED", OrderedDict())
    lazy = RoutesDecoder.from_walks(labels, walks, 4)
    want = [lazy.waypoints(p, s, g) for p, s, g in zip(paths, starts, goals)]
    monkeypatch.setattr(routes_module, "_SHARED", OrderedDict())
    built = RoutesDecoder.from_walks(labels, walks, 4)
    assert not built.graphs_built
    built.build_graphs()
    assert built.graphs_built and len(built._graphs) == 4 + 2  # every state's, all the observations' at 2 radii
    monkeypatch.setattr(routes_module, "route_graph", lambda *a, **k: pytest.fail("a plan built a graph"))
    for p, s, g, w in zip(paths, starts, goals, want):
        np.testing.assert_array_equal(built.waypoints(p, s, g), w)
