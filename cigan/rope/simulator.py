"""A planar, inextensible rope with a bending limit, poked at random: the stand-in for Nair et al.'s rope data.

The rope is a chain of `n_nodes` points in table coordinates [0, 1]² with fixed link length
`length / (n_nodes - 1)` (default 24 nodes, 0.8 of the table, about 51 px at 64 px).

A poke picks a node, a direction and a magnitude U(poke_min, poke_max); a share `miss_rate` of pokes miss
(the rope does not move, the action is recorded with hit = 0). A hit drags the grasped node along the poke in
sub-steps of at most half a link. After each sub-step the rest of the rope follows the grasped node outward in both
directions, node by node ("follow the leader"), where each node is put at exactly one link length from its
already-placed inner neighbour, in the direction of its old position — *with that direction clamped so that the
joint angle stays within ± bend_limit*. Placing each node at exact link length from its neighbour keeps the rope
exactly inextensible (link lengths are exact up to float rounding), and clamping the joint while placing it keeps
every bend bounded, so the rope cannot crumple into squiggles over long runs. The joint at the grasped node itself
is clamped by turning both of its links by half the excess. A rope that would leave the table margin is shifted
back rigidly (the table edge pushes it; lengths and bends are unchanged), and a poke whose grasped node would leave
the margin has that component of its direction reflected.

Why this and not position-based distance constraints: those stretched links by 8-13% on average (up to 32%), and
follow-the-leader with a separate, weak bending pass let the rope crumple (median max bend 73° against a 50°
limit). See benchmarks/rope_data.py for the measured statistics of this model.

Everything is vectorised over runs: all runs advance one poke at a time together; the only Python loops are over
the (fixed, small) number of sub-steps and the nodes along the chain.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from cigan.errors import CiganError


@dataclass(frozen=True)
class RopeParams:
    """The rope and its pokes. Lengths are in table units (the table is [0, 1]²)."""

    n_nodes: int = 24
    """Nodes of the chain (links = n_nodes - 1)."""
    length: float = 0.8
    """Total rope length."""
    bend_limit_deg: float = 40.0
    """Largest joint angle (the turn between two consecutive links), in degrees."""
    margin: float = 0.06
    """Nodes stay in [margin, 1 - margin]² (the rope is 2-3 px thick on a 64 px image)."""
    poke_min: float = 0.03
    """Smallest poke magnitude."""
    poke_max: float = 0.09
    """Largest poke magnitude."""
    miss_rate: float = 0.2
    """Share of pokes that miss the rope (nothing moves)."""
    stiffness: float = 0.5
    """Bending stiffness: step size of the Laplacian smoothing that straightens the rope after a hit (0 = none)."""
    stiffness_iters: int = 8
    """Smoothing iterations per hit."""
    stiffness_reach: float = 12.0
    """Links over which the smoothing fades away from the grasped node (e-folding length)."""
    init_bend_max: float = 0.7
    """Initial (reset) shapes are smooth with max joint angle up to this share of bend_limit."""

    @property
    def link(self) -> float:
        return self.length / (self.n_nodes - 1)

    @property
    def bend_limit(self) -> float:
        return math.radians(self.bend_limit_deg)

    def validate(self) -> "RopeParams":
        if self.n_nodes < 3:
            raise CiganError(f"n_nodes must be at least 3, got {self.n_nodes}")
        if not 0 < self.length <= 1 - 2 * self.margin:
            raise CiganError(f"rope length must be in (0, {1 - 2 * self.margin:.2f}] to fit the table, got {self.length}")
        if not 0 < self.bend_limit_deg < 180:
            raise CiganError(f"bend_limit_deg must be in (0, 180), got {self.bend_limit_deg}")
        if not 0 < self.poke_min <= self.poke_max:
            raise CiganError(f"need 0 < poke_min <= poke_max, got {self.poke_min}, {self.poke_max}")
        if not 0 <= self.miss_rate < 1:
            raise CiganError(f"miss_rate must be in [0, 1), got {self.miss_rate}")
        return self

    def to_dict(self) -> dict:
        return asdict(self)


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles to (-π, π]."""
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


def link_lengths(nodes: np.ndarray) -> np.ndarray:
    """(..., L, 2) → (..., L-1) link lengths."""
    return np.linalg.norm(np.diff(nodes, axis=-2), axis=-1)


def joint_angles(nodes: np.ndarray) -> np.ndarray:
    """(..., L, 2) → (..., L-2) signed turn between consecutive links, radians."""
    d = np.diff(nodes, axis=-2)
    phi = np.arctan2(d[..., 1], d[..., 0])
    return _wrap(np.diff(phi, axis=-1))


def _fit_in_table(nodes: np.ndarray, margin: float) -> np.ndarray:
    """Shift each rope rigidly so that all its nodes are in [margin, 1 - margin]² (it always fits)."""
    lo, hi = nodes.min(axis=-2), nodes.max(axis=-2)  # (R, 2)
    shift = np.maximum(0.0, margin - lo) - np.maximum(0.0, hi - (1 - margin))
    return nodes + shift[:, None, :]


def random_shapes(rng: np.random.Generator, n: int, params: RopeParams) -> np.ndarray:
    """`n` random smooth ropes, (n, L, 2) float64: a random heading, joint angles a sum of three random sinusoids
    along the rope scaled to a random max within init_bend_max · bend_limit, placed at a random spot on the table."""
    L = params.n_nodes
    s = np.linspace(0.0, 1.0, L - 2)[None, :]
    freq = rng.uniform(0.3, 2.5, (n, 3, 1))
    phase = rng.uniform(0, 2 * np.pi, (n, 3, 1))
    amp = rng.normal(size=(n, 3, 1))
    bends = (amp * np.sin(2 * np.pi * freq * s[:, None] + phase)).sum(axis=1)  # (n, L-2)
    scale = rng.uniform(0.0, params.init_bend_max, (n, 1)) * params.bend_limit
    bends *= scale / np.maximum(np.abs(bends).max(axis=1, keepdims=True), 1e-9)
    heading = rng.uniform(0, 2 * np.pi, (n, 1))
    phi = heading + np.concatenate([np.zeros((n, 1)), np.cumsum(bends, axis=1)], axis=1)  # (n, L-1)
    steps = params.link * np.stack([np.cos(phi), np.sin(phi)], axis=-1)
    nodes = np.concatenate([np.zeros((n, 1, 2)), np.cumsum(steps, axis=1)], axis=1)
    lo, hi = nodes.min(axis=1), nodes.max(axis=1)
    room = np.maximum((1 - 2 * params.margin) - (hi - lo), 0.0)
    offset = params.margin - lo + rng.uniform(0, 1, (n, 2)) * room
    return nodes + offset[:, None, :]


def _drag(nodes: np.ndarray, grasp: np.ndarray, delta: np.ndarray, params: RopeParams) -> np.ndarray:
    """Move node `grasp[r]` of rope r by `delta[r]`; the rest follows the leader outward with exact link lengths
    and clamped joint angles. nodes (R, L, 2) float64."""
    R, L, _ = nodes.shape
    link, lim = params.link, params.bend_limit
    k = np.arange(L)
    # Two outward chains per rope, stacked: rows 0..R-1 go g, g+1, ...; rows R..2R-1 go g, g-1, ...
    idx = np.concatenate([grasp[:, None] + k, grasp[:, None] - k], axis=0)  # (2R, L)
    valid = (idx >= 0) & (idx < L)
    rows = np.concatenate([np.arange(R), np.arange(R)])
    old = nodes[rows[:, None], np.clip(idx, 0, L - 1)]  # (2R, L, 2)
    new = np.empty_like(old)
    new[:, 0] = old[:, 0] + np.concatenate([delta, delta])
    psi_prev = None
    both = valid[:R, 1] & valid[R:, 1]  # the grasped node has neighbours on both sides: its own joint to clamp
    for j in range(1, L):
        v = old[:, j] - new[:, j - 1]
        psi = np.arctan2(v[:, 1], v[:, 0])
        if j == 1:
            # Joint at the grasped node: between link (g-1 → g), direction psi_left + π, and link (g → g+1).
            bend = _wrap(psi[:R] - psi[R:] - np.pi)
            excess = np.where(both, bend - np.clip(bend, -lim, lim), 0.0)
            psi = psi + np.concatenate([-excess / 2, excess / 2])
        else:
            psi = psi_prev + np.clip(_wrap(psi - psi_prev), -lim, lim)
        new[:, j] = new[:, j - 1] + link * np.stack([np.cos(psi), np.sin(psi)], axis=-1)
        psi_prev = psi
    out = nodes.copy()
    out[rows[:, None].repeat(L, 1)[valid], idx[valid]] = new[valid]
    return out


def _relax(nodes: np.ndarray, grasp: np.ndarray, params: RopeParams) -> np.ndarray:
    """Bending stiffness: a few steps of Laplacian smoothing (each node towards the midpoint of its neighbours),
    strongest next to the grasped node and fading along the rope, followed by the exact re-projection of `_drag`
    (zero motion of the grasped node) so lengths stay exact and bends bounded. Smoothing removes high-frequency
    wiggles fast and large-scale curves slowly, and it shortens the rope only to second order in the bend, so the
    re-projection moves the far parts of the rope very little."""
    if params.stiffness <= 0 or params.stiffness_iters <= 0:
        return nodes
    R, L, _ = nodes.shape
    dist = np.abs(np.arange(L)[None, :] - grasp[:, None])
    w = params.stiffness * np.exp(-dist / params.stiffness_reach)
    w[:, [0, L - 1]] = 0.0  # the ends have no bend to relax
    w[np.arange(R), grasp] = 0.0  # the grasped node is held
    zero = np.zeros((R, 2))
    for _ in range(params.stiffness_iters):
        lap = np.zeros_like(nodes)
        lap[:, 1:-1] = 0.5 * (nodes[:, :-2] + nodes[:, 2:]) - nodes[:, 1:-1]
        nodes = _fit_in_table(_drag(nodes + w[..., None] * lap, grasp, zero, params), params.margin)
    return nodes


def poke(nodes: np.ndarray, rng: np.random.Generator, params: RopeParams) -> tuple[np.ndarray, np.ndarray]:
    """One random poke on every rope at once. nodes (R, L, 2) float64 → (new nodes, actions (R, 4)), an action
    being (node, dx, dy, hit): the grasped node, the displacement the poke asked for, and 1.0 / 0.0 for hit / miss."""
    R, L, _ = nodes.shape
    grasp = rng.integers(0, L, R)
    theta = rng.uniform(0, 2 * np.pi, R)
    mag = rng.uniform(params.poke_min, params.poke_max, R)
    hit = rng.random(R) >= params.miss_rate
    d = mag[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    moved, d = apply_poke(nodes, grasp, d, params)
    new = np.where(hit[:, None, None], moved, nodes)
    actions = np.concatenate([grasp[:, None], d, hit[:, None]], axis=1).astype(np.float64)
    return new, actions


def apply_poke(nodes: np.ndarray, grasp: np.ndarray, d: np.ndarray, params: RopeParams) -> tuple[np.ndarray, np.ndarray]:
    """The hit of a given poke on every rope: node `grasp[r]` of rope r (R, L, 2) dragged by `d[r]` (R, 2) (its
    component that would leave the table reflected). Returns (new nodes, the displacement applied (R, 2)). `poke`
    draws the pokes; the exact check replays candidate pokes through this to ask whether a step is one poke."""
    R = len(nodes)
    target = nodes[np.arange(R), grasp] + d
    out = (target < params.margin) | (target > 1 - params.margin)
    d = np.where(out, -d, d)  # reflect the component that would push the grasped node off the table
    n_sub = max(1, math.ceil(params.poke_max / (0.5 * params.link)))
    step = d / n_sub
    moved = nodes
    for _ in range(n_sub):
        moved = _fit_in_table(_drag(moved, grasp, step, params), params.margin)
    return _relax(moved, grasp, params), d


def simulate(n_runs: int, pokes_per_run: int, rng: np.random.Generator, params: RopeParams,
             progress: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """`n_runs` runs of `pokes_per_run` pokes from random smooth shapes.

    Returns nodes (n_runs, pokes_per_run + 1, L, 2) float64 and actions (n_runs, pokes_per_run + 1, 4) float64,
    action t being the poke that produced frame t from frame t-1 (a NaN row at t = 0)."""
    params.validate()
    nodes = np.empty((n_runs, pokes_per_run + 1, params.n_nodes, 2))
    actions = np.full((n_runs, pokes_per_run + 1, 4), np.nan)
    nodes[:, 0] = random_shapes(rng, n_runs, params)
    it = range(1, pokes_per_run + 1)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc="simulating pokes", unit="poke")
    for t in it:
        nodes[:, t], actions[:, t] = poke(nodes[:, t - 1], rng, params)
    return nodes, actions


def state_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Largest node displacement between rope states, up to the rope's end-to-end symmetry (node order reversed).

    a, b broadcastable (..., L, 2) → (...). This is a metric on ropes-up-to-reversal (reversal is an isometry)."""
    fwd = np.linalg.norm(a - b, axis=-1).max(axis=-1)
    rev = np.linalg.norm(a - b[..., ::-1, :], axis=-1).max(axis=-1)
    return np.minimum(fwd, rev)


def _densify(nodes: np.ndarray, per_link: int) -> np.ndarray:
    """(..., L, 2) → (..., (L-1)·per_link + 1, 2): points along the polyline, per_link per link."""
    a, b = nodes[..., :-1, :], nodes[..., 1:, :]
    t = (np.arange(per_link) / per_link)[:, None]
    pts = a[..., :, None, :] + t * (b - a)[..., :, None, :]  # (..., L-1, per_link, 2)
    pts = pts.reshape(*nodes.shape[:-2], -1, 2)
    return np.concatenate([pts, nodes[..., -1:, :]], axis=-2)


def _to_polyline(points: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Distance (..., M) from each point (..., M, 2) to the polyline through nodes (..., L, 2)."""
    a, b = nodes[..., None, :-1, :], nodes[..., None, 1:, :]  # (..., 1, K, 2)
    p = points[..., :, None, :]  # (..., M, 1, 2)
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - a - t[..., None] * ab, axis=-1).min(axis=-1)


def curve_distance(a: np.ndarray, b: np.ndarray, per_link: int = 4) -> np.ndarray:
    """Symmetric Hausdorff distance between the ropes as curves (the polylines through their nodes), (..., L, 2)
    broadcastable → (...), table units.

    This is the distance an image can observe: it ignores where the nodes sit along the curve (sliding along the
    rope is invisible in a picture, and a fit of nodes to an image cannot recover it) and the rope's end-to-end
    symmetry. It is a metric on curves (the Hausdorff distance of compact sets), approximated by sampling each
    curve at `per_link` points per link (error at most a quarter link's sag, far below a pixel). It is at most
    `state_distance`."""
    a, b = np.broadcast_arrays(np.asarray(a, np.float64), np.asarray(b, np.float64))
    ab = _to_polyline(_densify(a, per_link), b).max(axis=-1)
    ba = _to_polyline(_densify(b, per_link), a).max(axis=-1)
    return np.maximum(ab, ba)
