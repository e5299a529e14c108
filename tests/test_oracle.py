"""The exact oracle (PlanarDomain.check_plans) and the ground truth (reachable, shortest_length) on hand cases.

Coordinates come from the geometry in cigan/domains/tunnels.py and cigan/domains/doorkey.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest


def verdict(domain, start, goal, plan):
    start, goal = np.array([start], float), np.array([goal], float)
    return domain.check_plans(start, goal, [None if plan is None else np.array(plan, float)])[0]


# ============================================================================ tunnels
def test_tunnels_straight_plan_through_the_top_divider_is_infeasible_and_names_the_wall(tunnels):
    v = verdict(tunnels, (0.5, 0.5), (-0.5, 0.5), [(0.5, 0.5), (-0.5, 0.5)])
    assert not v.feasible
    assert "crosses wall 'top divider'" in v.reason


def test_tunnels_plan_crossing_the_meridian_names_the_meridian(tunnels):
    v = verdict(tunnels, (0.5, 0.2), (0.5, -0.4), [(0.5, 0.2), (0.5, -0.4)])
    assert not v.feasible and "'meridian'" in v.reason


# Around the T-shaped obstacle through the top tunnel (y ∈ (-0.09, -0.03), x ∈ [-0.2, 0.2]); hops < 0.6.
AROUND_THROUGH_TOP_TUNNEL = [(0.5, 0.5), (0.4, 0.2), (0.3, -0.06), (0.0, -0.06), (-0.3, -0.06), (-0.4, 0.2),
                             (-0.5, 0.5)]


def test_tunnels_plan_around_the_obstacle_through_the_top_tunnel_is_feasible(tunnels):
    v = verdict(tunnels, (0.5, 0.5), (-0.5, 0.5), AROUND_THROUGH_TOP_TUNNEL)
    assert v.feasible, v.reason
    assert v.reason == "feasible"
    p = np.array(AROUND_THROUGH_TOP_TUNNEL)
    assert v.length == pytest.approx(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def test_tunnels_four_waypoint_detour_through_the_top_tunnel_is_feasible(tunnels):
    # hops of about 0.595, 0.6, 0.595: within the horizon of tunnels (≈ 0.77)
    plan = [(0.5, 0.5), (0.3, -0.06), (-0.3, -0.06), (-0.5, 0.5)]
    assert tunnels.horizon > 0.6
    v = verdict(tunnels, (0.5, 0.5), (-0.5, 0.5), plan)
    assert v.feasible, v.reason


def test_tunnels_plan_grazing_the_roof_is_infeasible(tunnels):
    """Walls are closed: a segment along the roof's underside (y = -0.03) touches it."""
    plan = [(0.5, 0.5), (0.3, -0.03), (-0.3, -0.03), (-0.5, 0.5)]
    v = verdict(tunnels, (0.5, 0.5), (-0.5, 0.5), plan)
    assert not v.feasible and "'top roof'" in v.reason


def test_no_plan_between_the_two_rooms_is_correct(tunnels):
    v = verdict(tunnels, (0.5, 0.5), (0.5, -0.5), None)
    assert v.feasible
    assert "correct" in v.reason and "unreachable" in v.reason
    assert math.isnan(v.length)


def test_no_plan_inside_one_room_is_wrong(tunnels):
    v = verdict(tunnels, (0.5, 0.5), (-0.5, 0.5), None)
    assert not v.feasible
    assert "wrong" in v.reason


def test_any_plan_between_the_two_rooms_is_infeasible(tunnels):
    # the meridian spans the whole map: even a plan that hugs the border crosses it
    plan = [(0.5, 0.5), (0.99, 0.2), (0.99, -0.3), (0.5, -0.5)]
    v = verdict(tunnels, (0.5, 0.5), (0.5, -0.5), plan)
    assert not v.feasible and "'meridian'" in v.reason


def test_plan_that_does_not_begin_at_the_start_is_infeasible(tunnels):
    v = verdict(tunnels, (0.5, 0.5), (0.6, 0.6), [(0.4, 0.5), (0.6, 0.6)])
    assert not v.feasible and "does not begin at the start" in v.reason


def test_plan_that_does_not_end_at_the_goal_is_infeasible(tunnels):
    v = verdict(tunnels, (0.5, 0.5), (0.6, 0.6), [(0.5, 0.5), (0.6, 0.7)])
    assert not v.feasible and "does not end at the goal" in v.reason


def test_plan_end_points_are_matched_within_1e_6(tunnels):
    v = verdict(tunnels, (0.5, 0.5), (0.6, 0.6), [(0.5 + 5e-7, 0.5), (0.6, 0.6 - 5e-7)])
    assert v.feasible, v.reason


def test_hop_longer_than_the_horizon_is_infeasible(tunnels):
    start, goal = (0.9, 0.9), (0.1, 0.1)  # same room quadrant, no wall in between, 1.13 apart
    assert math.dist(start, goal) > tunnels.horizon
    v = verdict(tunnels, start, goal, [start, goal])
    assert not v.feasible and "beyond the horizon" in v.reason
    # the same trip in short hops is fine
    v = verdict(tunnels, start, goal, [start, (0.5, 0.5), goal])
    assert v.feasible, v.reason


def test_waypoint_off_the_map_is_infeasible(tunnels):
    v = verdict(tunnels, (0.9, 0.5), (0.9, 0.6), [(0.9, 0.5), (1.2, 0.55), (0.9, 0.6)])
    assert not v.feasible
    assert "off the map" in v.reason and "(1.200, 0.550)" in v.reason


def test_off_map_start_is_named_in_the_reason(tunnels):
    v = verdict(tunnels, (1.5, 0.5), (0.5, 0.5), [(1.5, 0.5), (0.5, 0.5)])
    assert not v.feasible
    assert "(1.500, 0.500)" in v.reason


def test_single_waypoint_plan_for_start_equal_goal_is_feasible_with_zero_length(tunnels):
    v = verdict(tunnels, (0.5, 0.5), (0.5, 0.5), [(0.5, 0.5)])
    assert v.feasible and v.length == 0.0


@pytest.mark.parametrize("plan, words", [
    (np.zeros((0, 2)), "shape"),
    (np.zeros((2, 3)), "shape"),
    (np.array([[0.5, 0.5], [np.nan, 0.5], [0.6, 0.6]]), "non-finite"),
])
def test_malformed_plans_are_infeasible(tunnels, plan, words):
    v = tunnels.check_plans(np.array([[0.5, 0.5]]), np.array([[0.6, 0.6]]), [plan])[0]
    assert not v.feasible and words in v.reason


def test_check_plans_judges_a_batch_independently(tunnels):
    starts = np.array([[0.5, 0.5], [0.5, 0.5], [0.5, 0.5], [0.5, 0.5]])
    goals = np.array([[-0.5, 0.5], [-0.5, 0.5], [0.5, -0.5], [0.6, 0.6]])
    plans = [np.array(AROUND_THROUGH_TOP_TUNNEL), np.array([(0.5, 0.5), (-0.5, 0.5)]), None,
             np.array([(0.5, 0.5), (0.6, 0.6)])]
    got = [v.feasible for v in tunnels.check_plans(starts, goals, plans)]
    assert got == [True, False, True, True]
    # a given `reachable` overrides the ground truth for "no plan"
    v = tunnels.check_plans(starts[2:3], goals[2:3], [None], reachable=np.array([True]))[0]
    assert not v.feasible


def test_tunnels_reachable_false_across_rooms_true_within(tunnels):
    starts = np.array([[0.5, 0.5], [0.5, -0.05], [0.5, 0.5], [0.5, -0.5], [-0.9, 0.9], [0.15, -0.06]])
    goals = np.array([[0.5, -0.5], [0.5, -0.15], [-0.5, 0.5], [-0.5, -0.5], [0.9, -0.05], [-0.15, -0.06]])
    np.testing.assert_array_equal(tunnels.reachable(starts, goals), [False, False, True, True, True, True])
    d = tunnels.shortest_length(starts, goals)
    assert np.isinf(d[:2]).all() and np.isfinite(d[2:]).all()


def test_tunnels_shortest_length_is_euclidean_between_mutually_visible_points(tunnels):
    starts = np.array([[0.5, 0.5], [-0.9, 0.9], [0.3, -0.5], [-0.15, -0.06]])
    goals = np.array([[0.8, 0.1], [-0.1, 0.1], [0.9, -0.9], [0.15, -0.06]])
    np.testing.assert_allclose(tunnels.shortest_length(starts, goals), np.linalg.norm(starts - goals, axis=1),
                               atol=1e-9)


def test_tunnels_shortest_length_across_the_top_divider_goes_round_the_tunnel(tunnels):
    start, goal = np.array([[0.5, 0.5]]), np.array([[-0.5, 0.5]])
    # by hand: to the roof's lower right corner (0.2, -0.03), along the tunnel, up from (-0.2, -0.03)
    by_hand = 2 * math.hypot(0.5 - 0.2, 0.5 + 0.03) + 0.4
    got = float(tunnels.shortest_length(start, goal)[0])
    assert got == pytest.approx(by_hand, abs=1e-3)
    assert got > 1.0  # longer than the straight line
    # and never longer than a feasible plan
    assert got <= verdict(tunnels, (0.5, 0.5), (-0.5, 0.5), AROUND_THROUGH_TOP_TUNNEL).length + 1e-9


def test_tunnels_points_close_across_a_divider_are_far_apart(tunnels):
    start, goal = np.array([[0.05, 0.5]]), np.array([[-0.05, 0.5]])
    d = float(tunnels.shortest_length(start, goal)[0])
    assert math.isfinite(d) and d > 1.0  # 0.1 apart, but the walk goes down to the tunnel and back
    assert tunnels.shortest_length(start, start)[0] == 0.0


def test_tunnels_ground_truth_is_symmetric(tunnels):
    rng = np.random.default_rng(3)
    a, b = tunnels.sample_starts(40, rng), tunnels.sample_starts(40, rng)
    np.testing.assert_allclose(tunnels.shortest_length(a, b), tunnels.shortest_length(b, a), rtol=1e-9)


# ============================================================================ door-key
# wall at y ∈ [-0.01, 0.01], door x ∈ [-0.7, -0.4], key disc centre (0.7, 0.7) radius 0.2; obs (x, y, key)
DOWN_THROUGH_DOOR = [(-0.55, 0.5), (-0.55, -0.5)]


def with_key(points, key):
    return [(x, y, key) for x, y in points]


def test_door_without_the_key_is_infeasible_and_names_the_door(door_key):
    plan = with_key(DOWN_THROUGH_DOOR, 0.0)
    v = verdict(door_key, plan[0], plan[-1], plan)
    assert not v.feasible and "door" in v.reason and "without the key" in v.reason


def test_door_with_the_key_is_feasible(door_key):
    plan = with_key(DOWN_THROUGH_DOOR, 1.0)
    v = verdict(door_key, plan[0], plan[-1], plan)
    assert v.feasible, v.reason


def test_wall_beside_the_door_blocks_even_with_the_key(door_key):
    plan = with_key([(-0.3, 0.5), (-0.3, -0.5)], 1.0)
    v = verdict(door_key, plan[0], plan[-1], plan)
    assert not v.feasible and "'wall (right part)'" in v.reason


def test_picking_up_the_key_outside_the_key_region_is_infeasible(door_key):
    plan = [(-0.5, 0.5, 0.0), (-0.3, 0.5, 1.0)]  # far from the disc
    v = verdict(door_key, plan[0], plan[-1], plan)
    assert not v.feasible and "key turns on" in v.reason and "never touches the key region" in v.reason


def test_picking_up_the_key_on_a_segment_that_touches_the_disc_is_feasible(door_key):
    for plan in ([(0.3, 0.7, 0.0), (0.6, 0.7, 1.0)],  # enters the disc
                 [(0.3, 0.7, 0.0), (0.9, 0.7, 1.0)],  # passes through it
                 [(0.3, 0.3, 0.0), (0.7, 0.7, 1.0)]):  # ends at its centre
        v = verdict(door_key, plan[0], plan[-1], plan)
        assert v.feasible, (plan, v.reason)


def test_dropping_the_key_is_infeasible(door_key):
    plan = [(0.3, 0.3, 1.0), (0.3, 0.4, 0.0)]
    v = verdict(door_key, plan[0], plan[-1], plan)
    assert not v.feasible and "dropped" in v.reason


def test_segment_without_the_key_through_the_disc_is_infeasible(door_key):
    plan = [(0.4, 0.7, 0.0), (0.95, 0.7, 0.0)]  # both ends outside the disc, the middle inside
    v = verdict(door_key, plan[0], plan[-1], plan)
    assert not v.feasible and "passes through the key region" in v.reason


def test_full_door_key_plan_key_then_door_is_feasible(door_key):
    plan = [(-0.5, 0.5, 0.0), (0.0, 0.6, 0.0), (0.55, 0.65, 1.0), (0.0, 0.4, 1.0), (-0.55, 0.3, 1.0),
            (-0.55, -0.3, 1.0), (-0.5, -0.5, 1.0)]
    v = verdict(door_key, plan[0], plan[-1], plan)
    assert v.feasible, v.reason
    sl = door_key.shortest_length(np.array([plan[0]]), np.array([plan[-1]]))[0]
    assert sl <= v.length + 1e-9


def test_door_key_ground_truth_key_cannot_be_dropped(door_key):
    starts = np.array([[0.5, 0.5, 1.0], [-0.5, -0.5, 1.0]])
    goals = np.array([[0.5, 0.4, 0.0], [-0.5, -0.6, 0.0]])
    np.testing.assert_array_equal(door_key.reachable(starts, goals), [False, False])


def test_door_key_ground_truth_lower_room_without_key_is_shut_in(door_key):
    starts = np.array([[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.5, -0.5, 0.0]])
    goals = np.array([[-0.5, 0.5, 0.0], [0.7, 0.7, 1.0], [-0.5, -0.3, 0.0]])
    np.testing.assert_array_equal(door_key.reachable(starts, goals), [False, False, True])


def test_door_key_ground_truth_upper_room_without_key_reaches_lower_room_with_key(door_key):
    s, g = np.array([-0.5, 0.5, 0.0]), np.array([-0.5, -0.5, 1.0])
    d = float(door_key.shortest_length(s[None], g[None])[0])
    assert math.isfinite(d)
    # lower bound: via the (closed) key disc, ignoring the walls
    a = np.linspace(0, 2 * np.pi, 4096, endpoint=False)
    rim = np.stack([0.7 + 0.2 * np.cos(a), 0.7 + 0.2 * np.sin(a)], axis=1)
    via_disc = (np.linalg.norm(rim - s[:2], axis=1) + np.linalg.norm(rim - g[:2], axis=1)).min()
    assert d >= via_disc - 1e-6
    # by hand: to the disc, to the right wall's corner (-0.4, 0.01) beside the door, then straight to the goal
    # (through the open door); the ground truth rounds the touch point to 128 rim points (error ≤ 0.01)
    corner = np.array([-0.4, 0.01])
    by_hand = (np.linalg.norm(rim - s[:2], axis=1) + np.linalg.norm(rim - corner, axis=1)).min() \
        + float(np.linalg.norm(corner - g[:2]))
    assert by_hand - 1e-6 <= d <= by_hand + 0.01


def test_door_key_ground_truth_with_the_key_the_door_is_open(door_key):
    s, g = np.array([[-0.55, 0.5, 1.0]]), np.array([[-0.55, -0.5, 1.0]])
    assert door_key.shortest_length(s, g)[0] == pytest.approx(1.0, abs=1e-6)
    s0, g0 = s.copy(), g.copy()
    s0[:, 2] = g0[:, 2] = 0.0
    assert not door_key.reachable(s0, g0)[0]


def test_door_key_key_disc_is_an_obstacle_without_the_key(door_key):
    # without the key, going from left to right of the disc must go round it (touching picks the key up)
    s, g = np.array([[0.4, 0.7, 0.0]]), np.array([[0.95, 0.7, 0.0]])
    d = float(door_key.shortest_length(s, g)[0])
    assert math.isfinite(d) and d > 0.55 + 0.01


def test_rescaled_door_key_same_door_case_with_key_0_1(rescaled_door_key):
    assert rescaled_door_key.key_scale == pytest.approx(0.1)
    plan = with_key(DOWN_THROUGH_DOOR, 0.1)
    v = verdict(rescaled_door_key, plan[0], plan[-1], plan)
    assert v.feasible, v.reason
    plan = with_key(DOWN_THROUGH_DOOR, 0.0)
    v = verdict(rescaled_door_key, plan[0], plan[-1], plan)
    assert not v.feasible and "door" in v.reason
    # picking up the key: 0 → 0.1 on a segment touching the disc
    plan = [(0.3, 0.7, 0.0), (0.6, 0.7, 0.1)]
    assert verdict(rescaled_door_key, plan[0], plan[-1], plan).feasible
    s, g = np.array([[-0.55, 0.5, 0.1]]), np.array([[-0.55, -0.5, 0.1]])
    assert rescaled_door_key.reachable(s, g)[0]
    assert not rescaled_door_key.reachable(g, np.array([[-0.55, -0.5, 0.0]]))[0]
