"""The replay graph (cigan.baselines.ReplayGraph), the planner that learns nothing: "no plan" between the tunnel
rooms, feasible plans within one, the key never dropped, deterministic, and only in the data protocol."""

from __future__ import annotations

import numpy as np
import pytest

from cigan.baselines import ReplayGraph
from cigan.data import Dataset
from cigan.errors import CiganError
from cigan.evaluation import evaluate, method_options
from cigan.evaluation.pairs import evaluation_set


@pytest.fixture(scope="module")
def tunnels_data(tunnels):
    return Dataset.generate(tunnels, 0)


@pytest.fixture(scope="module")
def replay(tunnels, tunnels_data):
    return ReplayGraph(tunnels).fit(tunnels_data)


@pytest.fixture(scope="module")
def dev_pairs(tunnels):
    dev = evaluation_set(tunnels, "dev")
    within, across = np.flatnonzero(dev.reachable)[:40], np.flatnonzero(~dev.reachable)[:40]
    return dev, within, across


def test_no_plan_between_the_tunnel_rooms(replay, dev_pairs):
    dev, _, across = dev_pairs
    assert replay.plan_observations(dev.starts[across], dev.goals[across]) == [None] * len(across)


def test_feasible_plans_within_one_room(tunnels, replay, dev_pairs):
    dev, within, _ = dev_pairs
    starts, goals = dev.starts[within], dev.goals[within]
    plans = replay.plan_observations(starts, goals)
    verdicts = tunnels.check_plans(starts, goals, plans, reachable=dev.reachable[within])
    assert all(v.feasible for v in verdicts), [v.reason for v in verdicts if not v.feasible]
    for s, g, p in zip(starts, goals, plans):
        assert np.array_equal(p[0], s) and np.array_equal(p[-1], g)
        # the waypoints between are training observations, the start's and the goal's nearest at the ends
        assert np.array_equal(p[1], replay.route_graph_.points[replay.encode(s)[0]])
        assert np.array_equal(p[-2], replay.route_graph_.points[replay.encode(g)[0]])


def test_plans_are_deterministic(tunnels, tunnels_data, replay, dev_pairs):
    dev, within, across = dev_pairs
    idx = np.concatenate([within[:10], across[:5]])
    again = ReplayGraph(tunnels).fit(tunnels_data)
    for a, b in zip(replay.plan_observations(dev.starts[idx], dev.goals[idx]),
                    again.plan_observations(dev.starts[idx], dev.goals[idx])):
        assert (a is None and b is None) or np.array_equal(a, b)


def test_the_key_is_never_dropped(door_key):
    """Door-key's key is only ever picked up in the walks, so no route leads from "key" to "no key"."""
    replay = ReplayGraph(door_key).fit(Dataset.generate(door_key, 0))
    start, goal = np.array([[0.5, 0.5, 1.0]]), np.array([[0.5, 0.6, 0.0]])
    assert replay.plan_observations(start, goal) == [None]
    plan = replay.plan_observations(goal, start)[0]  # the other way round: pick the key up
    assert plan is not None and door_key.check_plans(goal, start, [plan])[0].feasible


def test_only_in_the_data_protocol(tunnels):
    assert method_options("replay-graph", "data") == {}
    with pytest.raises(CiganError, match="imagined"):
        method_options("replay-graph", "imagined")
    with pytest.raises(CiganError, match="imagined"):
        evaluate(tunnels, "replay-graph", 1, protocol="imagined", progress=False)
