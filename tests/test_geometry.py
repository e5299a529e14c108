"""Exact segment tests of cigan.geometry: closed rectangles and discs, hand cases and properties."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cigan.geometry import in_box, points_in_discs, points_in_rects, segments_hit_discs, segments_hit_rects

UNIT = np.array([[0.0, 1.0, 0.0, 1.0]])  # the closed square [0, 1]²


def hit_rect(p0, p1, rect=UNIT) -> bool:
    out = segments_hit_rects(np.array([p0], float), np.array([p1], float), np.asarray(rect, float))
    assert out.shape == (1, len(np.asarray(rect).reshape(-1, 4)))
    return bool(out[0, 0])


def hit_disc(p0, p1, centre=(0.0, 0.0), radius=1.0) -> bool:
    out = segments_hit_discs(np.array([p0], float), np.array([p1], float), np.array([centre], float),
                             np.array([radius], float))
    assert out.shape == (1, 1)
    return bool(out[0, 0])


# ---------------------------------------------------------------------------- rectangles: hand cases
@pytest.mark.parametrize("p0, p1, expected", [
    # crossing
    ((-1.0, 0.5), (2.0, 0.5), True),
    ((0.5, -1.0), (0.5, 2.0), True),
    ((-1.0, -1.0), (2.0, 2.0), True),  # the diagonal
    ((-0.5, 0.5), (0.5, 1.5), True),  # cuts the top-left corner off
    # fully inside
    ((0.2, 0.2), (0.8, 0.7), True),
    # from inside to outside
    ((0.5, 0.5), (3.0, 4.0), True),
    # touching an edge (closed rectangle)
    ((-1.0, 1.0), (2.0, 1.0), True),  # runs along the top edge
    ((-1.0, 0.0), (0.5, 0.0), True),  # runs along the bottom edge, partly
    ((0.5, 2.0), (0.5, 1.0), True),  # ends exactly on the top edge
    ((-1.0, 0.5), (0.0, 0.5), True),  # ends exactly on the left edge
    # touching a corner only
    ((0.0, 2.0), (2.0, 0.0), True),  # x + y = 2 meets the square only at (1, 1)
    ((-1.0, 1.0), (0.0, 1.0), True),  # horizontal, ends on the corner (0, 1)
    ((-1.0, -1.0), (0.0, 0.0), True),  # diagonal, ends on the corner (0, 0)
    # missing
    ((0.0, 2.01), (2.01, 0.0), False),  # x + y = 2.01 passes just outside the corner
    ((-1.0, 2.0), (2.0, 2.0), False),  # above
    ((2.0, -1.0), (3.0, 5.0), False),  # to the right
    ((-2.0, 0.5), (-1.0, 1.5), False),  # the line would cross, the segment stops before
    # ending just short of a wall
    ((-1.0, 0.5), (-1e-9, 0.5), False),
    ((0.5, 2.0), (0.5, 1.0 + 1e-9), False),
    ((2.0, 2.0), (1.0 + 1e-9, 1.0 + 1e-9), False),
])
def test_segment_rect_hand_cases(p0, p1, expected):
    assert hit_rect(p0, p1) is expected
    assert hit_rect(p1, p0) is expected  # direction does not matter


@pytest.mark.parametrize("x, y0, y1, expected", [
    (0.5, -1.0, 2.0, True),  # vertical, inside the x slab, spans the y range
    (0.5, 2.0, 3.0, False),  # vertical, inside the x slab, above the square
    (0.5, -3.0, -0.5, False),  # vertical, inside the x slab, below
    (0.5, 1.0, 3.0, True),  # vertical, inside the x slab, starts on the top edge
    (1.5, -1.0, 2.0, False),  # vertical, outside the x slab
    (-0.5, 0.2, 0.8, False),
    (1.0, -1.0, 2.0, True),  # vertical, on the slab's boundary x = 1
    (0.0, 0.3, 0.4, True),  # vertical, on the boundary x = 0, inside the y range
    (1.0 + 1e-12, -1.0, 2.0, False),
])
def test_axis_parallel_segments(x, y0, y1, expected):
    assert hit_rect((x, y0), (x, y1)) is expected
    # the same case mirrored onto the other axis (horizontal segment, y slab)
    assert hit_rect((y0, x), (y1, x)) is expected


@pytest.mark.parametrize("p, expected", [
    ((0.5, 0.5), True),
    ((0.0, 0.0), True),  # corner
    ((1.0, 1.0), True),  # corner
    ((1.0, 0.3), True),  # edge
    ((1.0 + 1e-9, 0.5), False),
    ((-1e-9, 0.5), False),
    ((2.0, 2.0), False),
    ((0.5, -0.5), False),
])
def test_zero_length_segment_is_a_point_test(p, expected):
    assert hit_rect(p, p) is expected
    assert bool(points_in_rects(np.array([p]), UNIT)[0, 0]) is expected


def test_many_segments_against_many_rects_broadcasts():
    rects = np.array([[0.0, 1.0, 0.0, 1.0], [2.0, 3.0, 0.0, 1.0], [-1.0, -0.5, -1.0, -0.5]])
    p0 = np.array([[-1.0, 0.5], [0.5, 0.5], [-2.0, -2.0], [5.0, 5.0]])
    p1 = np.array([[4.0, 0.5], [0.5, 0.5], [0.0, 0.0], [6.0, 6.0]])
    out = segments_hit_rects(p0, p1, rects)
    assert out.dtype == bool and out.shape == (4, 3)
    np.testing.assert_array_equal(out, [[True, True, False], [True, False, False], [True, False, True],
                                        [False, False, False]])
    # a flat (4,) rectangle is accepted, and no rectangles gives an (S, 0) answer
    assert segments_hit_rects(p0, p1, rects[0]).shape == (4, 1)
    assert segments_hit_rects(p0, p1, np.zeros((0, 4))).shape == (4, 0)


def test_segments_with_extra_columns_use_only_xy():
    """Observations (x, y, key) are passed straight in: only the first two columns count."""
    p0 = np.array([[-1.0, 0.5, 1.0]])
    p1 = np.array([[2.0, 0.5, 0.0]])
    assert segments_hit_rects(p0, p1, UNIT)[0, 0]
    assert segments_hit_discs(p0, p1, np.array([[0.5, 0.5]]), np.array([0.1]))[0, 0]


# ---------------------------------------------------------------------------- discs: hand cases
@pytest.mark.parametrize("p0, p1, expected", [
    ((-2.0, 0.0), (2.0, 0.0), True),  # through the centre
    ((-2.0, 0.5), (2.0, 0.5), True),  # a chord
    ((-2.0, 1.0), (2.0, 1.0), True),  # tangent: touching counts (closed disc)
    ((-2.0, 1.0001), (2.0, 1.0001), False),  # just outside the tangent
    ((1.0, 0.0), (2.0, 0.0), True),  # starts on the circle
    ((2.0, 0.0), (1.0, 0.0), True),  # ends on the circle
    ((2.0, 0.0), (1.0001, 0.0), False),  # ends just short
    ((2.0, 0.0), (3.0, 0.0), False),  # the line crosses the disc, the segment does not
    ((-3.0, 0.0), (-1.0001, 0.0), False),
    ((0.1, 0.1), (0.2, -0.3), True),  # inside
    ((0.0, 2.0), (2.0, 0.0), False),  # x + y = 2 stays √2 away
])
def test_segment_disc_hand_cases(p0, p1, expected):
    assert hit_disc(p0, p1) is expected
    assert hit_disc(p1, p0) is expected


@pytest.mark.parametrize("p, expected", [((0.0, 0.0), True), ((0.0, 1.0), True), ((-1.0, 0.0), True),
                                         ((0.6, 0.8), True), ((0.8, 0.8), False), ((0.0, 1.0 + 1e-9), False)])
def test_zero_length_segment_against_disc_is_a_point_test(p, expected):
    assert hit_disc(p, p) is expected
    assert bool(points_in_discs(np.array([p]), np.array([[0.0, 0.0]]), np.array([1.0]))[0, 0]) is expected


def test_discs_broadcast_and_use_their_own_radius():
    centres = np.array([[0.0, 0.0], [5.0, 0.0]])
    radii = np.array([1.0, 0.5])
    p0 = np.array([[-2.0, 0.0], [4.4, -2.0], [4.6, -2.0]])
    p1 = np.array([[6.0, 0.0], [4.4, 2.0], [4.6, 2.0]])
    out = segments_hit_discs(p0, p1, centres, radii)
    assert out.shape == (3, 2)
    np.testing.assert_array_equal(out, [[True, True], [False, False], [False, True]])


def test_in_box_is_closed():
    p = np.array([[1.0, -1.0], [0.0, 0.0], [1.0 + 1e-12, 0.0], [0.0, -1.5]])
    np.testing.assert_array_equal(in_box(p), [True, True, False, False])


# ---------------------------------------------------------------------------- properties
def _exact_segment_hits_rect(p0, p1, rect) -> bool:
    """Reference by the separating-axis theorem in exact rational arithmetic (closed shapes)."""
    x0, y0, x1, y1 = (Fraction(v) for v in (*p0, *p1))
    xmin, xmax, ymin, ymax = (Fraction(v) for v in rect)
    if max(x0, x1) < xmin or min(x0, x1) > xmax or max(y0, y1) < ymin or min(y0, y1) > ymax:
        return False
    nx, ny = y0 - y1, x1 - x0  # normal of the segment (zero for a point: the two box axes decide)
    c = nx * x0 + ny * y0
    proj = [nx * x + ny * y for x in (xmin, xmax) for y in (ymin, ymax)]
    return min(proj) <= c <= max(proj)


grid_coord = st.integers(-16, 16).map(lambda k: k / 8)  # dyadic: touching cases happen often, and exactly


@st.composite
def grid_rects(draw):
    xa, xb = sorted((draw(grid_coord), draw(grid_coord)))
    ya, yb = sorted((draw(grid_coord), draw(grid_coord)))
    return (xa, xb, ya, yb)


@settings(max_examples=400, deadline=None)
@given(p0=st.tuples(grid_coord, grid_coord), p1=st.tuples(grid_coord, grid_coord), rect=grid_rects())
def test_segment_rect_matches_exact_reference_on_grid_points(p0, p1, rect):
    """On dyadic coordinates (exact in floats) the clipping test agrees with an exact rational reference,
    including segments that only touch an edge or a corner, degenerate rectangles and zero-length segments."""
    assert hit_rect(p0, p1, [rect]) is _exact_segment_hits_rect(p0, p1, rect)


coord = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)


@st.composite
def float_rects(draw):
    xa, xb = sorted((draw(coord), draw(coord)))
    ya, yb = sorted((draw(coord), draw(coord)))
    return (xa, xb, ya, yb)


@settings(max_examples=300, deadline=None)
@given(p0=st.tuples(coord, coord), p1=st.tuples(coord, coord), rects=st.lists(float_rects(), min_size=1, max_size=4))
def test_segment_rect_finds_every_hit_that_dense_sampling_finds(p0, p1, rects):
    """Sampling points along the segment can only find hits the exact test also finds. (Points count as
    inside only when inside the rectangle shrunk by 1e-9, so float rounding of the samples cannot decide.)"""
    rects = np.array(rects)
    p0, p1 = np.array(p0), np.array(p1)
    t = np.linspace(0.0, 1.0, 2001)[:, None]
    pts = p0 + t * (p1 - p0)
    shrunk = rects + np.array([1e-9, -1e-9, 1e-9, -1e-9])
    sampled = points_in_rects(pts, shrunk).any(axis=0)
    exact = segments_hit_rects(p0[None], p1[None], rects)[0]
    assert not np.any(sampled & ~exact), (p0, p1, rects[sampled & ~exact])
    # endpoints are exact samples: an endpoint inside a (closed) rectangle is always a hit
    ends = points_in_rects(np.stack([p0, p1]), rects).any(axis=0)
    assert not np.any(ends & ~exact)


def _exact_segment_disc_distance2(p0, p1, c) -> Fraction:
    x0, y0, x1, y1, cx, cy = (Fraction(v) for v in (*p0, *p1, *c))
    dx, dy = x1 - x0, y1 - y0
    dd = dx * dx + dy * dy
    t = Fraction(0) if dd == 0 else min(max(((cx - x0) * dx + (cy - y0) * dy) / dd, Fraction(0)), Fraction(1))
    qx, qy = x0 + t * dx - cx, y0 + t * dy - cy
    return qx * qx + qy * qy


@settings(max_examples=300, deadline=None)
@given(p0=st.tuples(coord, coord), p1=st.tuples(coord, coord), c=st.tuples(coord, coord),
       r=st.floats(0.01, 1.5))
def test_segment_disc_matches_exact_distance_and_dense_sampling(p0, p1, c, r):
    got = hit_disc(p0, p1, c, r)
    d2 = _exact_segment_disc_distance2(p0, p1, c)
    r2 = Fraction(r) ** 2
    if abs(d2 - r2) > Fraction(1, 10**9):  # away from tangency, floats must agree with exact arithmetic
        assert got is (d2 <= r2)
    t = np.linspace(0.0, 1.0, 2001)[:, None]
    pts = np.array(p0) + t * (np.array(p1) - np.array(p0))
    if points_in_discs(pts, np.array([c]), np.array([r - 1e-9])).any():
        assert got
