"""Colours: one per abstract state, a ramp for true x / y / key, and the cluster map raster.

The cluster map is the abstraction's `encode` on a regular raster of map points: each location takes the colour
of the abstract state it is assigned to, walls are dark and the door orange. Row r of the raster is at
y = -1 + (r + ½)·2/res, so row 0 is the bottom of the map (the orientation viser's scene images use).
"""

from __future__ import annotations

import colorsys

import numpy as np

from cigan.abstraction import Abstraction
from cigan.domains import PlanarDomain
from explorer.projection import projection

WALL = np.array([55, 55, 60], dtype=np.uint8)
DOOR = np.array([230, 140, 30], dtype=np.uint8)
KEY = np.array([240, 200, 40], dtype=np.uint8)
COLOUR_BY = ("abstract state", "true x", "true y", "true key")
# A perceptual blue → green → yellow ramp (viridis stops).
_RAMP = np.array([[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]], dtype=np.float64)


def palette(n: int) -> np.ndarray:
    """(n, 3) uint8, distinct and deterministic: golden-ratio hue steps, alternating lightness."""
    hues = (np.arange(n) * 0.61803398875) % 1.0
    out = [colorsys.hsv_to_rgb(h, 0.55 + 0.3 * (i % 2), 0.95 - 0.2 * ((i // 2) % 2)) for i, h in enumerate(hues)]
    return (np.array(out).reshape(-1, 3) * 255).round().astype(np.uint8)


def ramp(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(n, 3) uint8 colours of values on the viridis ramp between lo and hi."""
    t = np.clip((np.asarray(values, dtype=np.float64) - lo) / max(hi - lo, 1e-12), 0, 1) * (len(_RAMP) - 1)
    i = np.minimum(t.astype(int), len(_RAMP) - 2)
    f = (t - i)[:, None]
    return ((1 - f) * _RAMP[i] + f * _RAMP[i + 1]).round().astype(np.uint8)


def state_colours(states: np.ndarray, n_states: int) -> np.ndarray:
    """Colours of abstract states: palette entries for integer ids, a colour from the first code dimensions for
    continuous codes (n, dim)."""
    states = np.asarray(states)
    if states.ndim == 1:
        return palette(max(n_states, 1))[states.astype(int) % max(n_states, 1)]
    codes = states[:, :3].astype(np.float64)
    lo, hi = codes.min(axis=0), codes.max(axis=0)
    rgb = (codes - lo) / np.maximum(hi - lo, 1e-9)
    if rgb.shape[1] < 3:
        rgb = np.concatenate([rgb, np.full((len(rgb), 3 - rgb.shape[1]), 0.5)], axis=1)
    return (40 + 200 * rgb).round().astype(np.uint8)


def colour_points(mode: str, obs: np.ndarray, states: np.ndarray, n_states: int, key_scale: float = 1.0
                  ) -> np.ndarray:
    """Colours of data points by abstract state or by true x / y / key (one of COLOUR_BY)."""
    if mode == "abstract state":
        return state_colours(states, n_states)
    if mode == "true x":
        return ramp(obs[:, 0], -1, 1)
    if mode == "true y":
        return ramp(obs[:, 1], -1, 1)
    if mode == "true key":
        key = obs[:, 2] if obs.shape[1] > 2 else np.zeros(len(obs))
        return ramp(key, 0, key_scale)
    raise ValueError(f"unknown colour mode {mode!r}, expected one of {COLOUR_BY}")


def legend(mode: str, n_states: int) -> str:
    """One line of markdown describing the colours."""
    if mode == "abstract state":
        return f"Colour: one per abstract state ({n_states} states), as on the cluster map."
    axis = {"true x": "x", "true y": "y", "true key": "key"}[mode]
    hi = "has key" if axis == "key" else "+1"
    lo = "no key" if axis == "key" else "−1"
    return f"Colour: true {axis}, purple = {lo} → yellow = {hi}."


def raster_points(res: int, key: float | None = None) -> np.ndarray:
    """(res·res, 2 or 3) cell centres, row-major with row 0 at y = -1."""
    c = -1 + (np.arange(res) + 0.5) * 2 / res
    xx, yy = np.meshgrid(c, c)  # yy[r] = c[r]
    pts = np.stack([xx.ravel(), yy.ravel()], axis=1)
    if key is not None:
        pts = np.concatenate([pts, np.full((len(pts), 1), key)], axis=1)
    return pts


def cluster_raster(domain: PlanarDomain, model: Abstraction, key: float = 0.0, res: int = 160,
                   n_states: int | None = None) -> np.ndarray:
    """(res, res, 3) uint8 image: the abstract state of every map location (walls dark, the closed door orange)."""
    pts = raster_points(res, key if domain.key is not None else None)
    states = model.encode(projection(domain).from_map(pts))  # more than 2D: each pixel's nearest observation
    if n_states is None:
        n_states = int(np.max(states)) + 1 if np.asarray(states).ndim == 1 else 1
    img = state_colours(states, n_states).copy()
    in_wall = np.zeros(len(pts), dtype=bool)
    for w in domain.walls:
        in_wall |= (pts[:, 0] >= w.xmin) & (pts[:, 0] <= w.xmax) & (pts[:, 1] >= w.ymin) & (pts[:, 1] <= w.ymax)
    img[in_wall] = WALL
    if domain.door is not None and key < domain.key_scale / 2:
        d = domain.door
        in_door = (pts[:, 0] >= d.xmin) & (pts[:, 0] <= d.xmax) & (pts[:, 1] >= d.ymin) & (pts[:, 1] <= d.ymax)
        img[in_door] = DOOR
    return img.reshape(res, res, 3)
