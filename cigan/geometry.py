"""Exact, vectorised planar geometry: segments against closed axis-aligned rectangles and closed discs.

Walls, obstacles and doors are closed rectangles (xmin, xmax, ymin, ymax): a segment that merely touches one
counts as hitting it, so a feasible path never grazes a wall. Every function broadcasts over many segments and
many shapes at once; nothing loops over data points.
"""

from __future__ import annotations

import numpy as np


def segments_hit_rects(p0: np.ndarray, p1: np.ndarray, rects: np.ndarray) -> np.ndarray:
    """Exact segment–rectangle intersection (Liang–Barsky clipping against closed rectangles).

    p0, p1: (S, 2) segment end points (a zero-length segment is a point test). rects: (R, 4) as
    (xmin, xmax, ymin, ymax). Returns a bool array (S, R): True where segment s touches rectangle r.
    """
    p0 = np.asarray(p0, dtype=np.float64)[:, None, :2]  # (S, 1, 2)
    d = np.asarray(p1, dtype=np.float64)[:, None, :2] - p0
    rects = np.asarray(rects, dtype=np.float64).reshape(-1, 4)
    lo = rects[None, :, [0, 2]]  # (1, R, 2) lower bounds in x and y
    hi = rects[None, :, [1, 3]]
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (lo - p0) / d
        tb = (hi - p0) / d
    parallel = d == 0
    inside_slab = (p0 >= lo) & (p0 <= hi)
    # A segment parallel to an axis either lies inside that slab for every t, or for none.
    t_enter = np.where(parallel, np.where(inside_slab, -np.inf, np.inf), np.minimum(ta, tb))
    t_exit = np.where(parallel, np.where(inside_slab, np.inf, -np.inf), np.maximum(ta, tb))
    t_lo = np.maximum(t_enter.max(axis=-1), 0.0)
    t_hi = np.minimum(t_exit.min(axis=-1), 1.0)
    return t_lo <= t_hi


def segments_hit_discs(p0: np.ndarray, p1: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Exact segment–disc intersection for closed discs. Returns bool (S, D)."""
    p0 = np.asarray(p0, dtype=np.float64)[:, None, :2]
    d = np.asarray(p1, dtype=np.float64)[:, None, :2] - p0
    c = np.asarray(centres, dtype=np.float64).reshape(1, -1, 2)
    r = np.asarray(radii, dtype=np.float64).reshape(1, -1)
    dd = (d * d).sum(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dd > 0, ((c - p0) * d).sum(-1) / dd, 0.0)
    t = np.clip(t, 0.0, 1.0)
    closest = p0 + t[..., None] * d
    return ((closest - c) ** 2).sum(-1) <= r * r


def points_in_rects(p: np.ndarray, rects: np.ndarray) -> np.ndarray:
    """Closed point-in-rectangle test. p: (P, 2). Returns bool (P, R)."""
    p = np.asarray(p, dtype=np.float64)[:, None, :2]
    rects = np.asarray(rects, dtype=np.float64).reshape(1, -1, 4)
    return (
        (p[..., 0] >= rects[..., 0])
        & (p[..., 0] <= rects[..., 1])
        & (p[..., 1] >= rects[..., 2])
        & (p[..., 1] <= rects[..., 3])
    )


def points_in_discs(p: np.ndarray, centres: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Closed point-in-disc test. Returns bool (P, D)."""
    p = np.asarray(p, dtype=np.float64)[:, None, :2]
    c = np.asarray(centres, dtype=np.float64).reshape(1, -1, 2)
    return ((p - c) ** 2).sum(-1) <= np.asarray(radii, dtype=np.float64).reshape(1, -1) ** 2


def in_box(p: np.ndarray, half_width: float = 1.0) -> np.ndarray:
    """True where a point lies in the closed map [-1, 1]²."""
    p = np.asarray(p, dtype=np.float64)
    return np.all(np.abs(p[..., :2]) <= half_width, axis=-1)
