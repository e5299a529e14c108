"""Is a step one poke? Replay candidate pokes through the simulator and measure how close the best one lands.

The exact check (`cigan.rope.check`) calls a step feasible when the recovered ropes are within `one_poke` of each
other. That bounds a step's size, not its kind: a shuffled real path whose steps are several small pokes each can
pass. The simulator is known, so a sharper question can be asked of a step a → b: is there one poke p (a grasped
node, a direction, a magnitude in [poke_min, poke_max]) whose result p(a) is the rope b? `poke_residual` answers
with min over p of curve_distance(p(a), b): a coarse grid of pokes replayed through `simulator.apply_poke`, then
a few rounds of random local refinement of the best ones.

On ground-truth states a real one-hit step replays to within ~0.01 (the grid's resolution), a two-hit step to a
median ~0.02 (benchmarks/rope_check_dev.py). On states recovered from images both carry the fit's error
(~0.015 a state), which is what limits this test in the check — measured there, not assumed here.
"""

from __future__ import annotations

import numpy as np

from cigan.rope.simulator import RopeParams, _to_polyline, apply_poke, curve_distance


def _coarse_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A cheap stand-in for curve_distance (..., L, 2) → (...): nodes to the other polyline, both ways, max."""
    return np.maximum(_to_polyline(a, b).max(-1), _to_polyline(b, a).max(-1))


def poke_grid(L: int, params: RopeParams, n_directions: int = 16, n_magnitudes: int = 5
              ) -> tuple[np.ndarray, np.ndarray]:
    """Every one-poke move of a rope of L nodes on a grid: (grasped node (C,), displacement (C, 2)), each node ×
    `n_directions` directions × `n_magnitudes` magnitudes in [poke_min, poke_max]."""
    theta = np.arange(n_directions) * 2 * np.pi / n_directions
    mags = np.linspace(params.poke_min, params.poke_max, n_magnitudes)
    g, t, m = (x.ravel() for x in np.meshgrid(np.arange(L), theta, mags, indexing="ij"))
    return g, m[:, None] * np.stack([np.cos(t), np.sin(t)], -1)


def poke_residual(a: np.ndarray, b: np.ndarray, params: RopeParams = RopeParams(), *, n_directions: int = 16,
                  n_magnitudes: int = 5, top: int = 4, rounds: int = 3, perturbations: int = 24, seed: int = 0,
                  chunk: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """For steps a → b (S, L, 2) of rope states: (residual (S,), best poke (S, 3) as (node, dx, dy)), the residual
    being the least curve_distance between b and one poke's result from a found by the search.

    The grid: every node × `n_directions` directions × `n_magnitudes` magnitudes in [poke_min, poke_max]; the
    `top` best by `_coarse_distance` are refined for `rounds` rounds of `perturbations` random changes each (the
    node by ±1, the displacement by a normal of halving spread), kept where curve_distance improves. Steps are
    processed `chunk` at a time (memory: chunk × grid ropes). An upper bound on the true minimum: a poorer search
    can only make a real step look less like a poke."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape or a.ndim != 3 or a.shape[-1] != 2:
        raise ValueError(f"poke_residual needs two (S, L, 2) arrays of the same shape, got {a.shape} and {b.shape}")
    S, L, _ = a.shape
    g, grid_d = poke_grid(L, params, n_directions, n_magnitudes)
    C = len(g)
    rng = np.random.default_rng(seed)
    res = np.empty(S)
    best = np.empty((S, 3))
    for s0 in range(0, S, chunk):
        aa, bb = a[s0:s0 + chunk], b[s0:s0 + chunk]
        n = len(aa)
        moved, _ = apply_poke(np.repeat(aa, C, 0), np.tile(g, n), np.tile(grid_d, (n, 1)), params)
        score = _coarse_distance(moved, np.repeat(bb, C, 0)).reshape(n, C)
        pick = np.argsort(score, 1)[:, :top]  # (n, top)
        cur_g, cur_d = g[pick].reshape(-1), grid_d[pick].reshape(-1, 2)
        a_t, b_t = np.repeat(aa, top, 0), np.repeat(bb, top, 0)
        cur = curve_distance(apply_poke(a_t, cur_g, cur_d, params)[0], b_t)
        P = perturbations
        for r in range(rounds):
            spread = 0.012 / 2 ** r
            pg = np.clip(np.repeat(cur_g, P) + rng.integers(-1, 2, len(cur_g) * P), 0, L - 1)
            pd = np.repeat(cur_d, P, 0) + rng.normal(0.0, spread, (len(cur_g) * P, 2))
            out, _ = apply_poke(np.repeat(a_t, P, 0), pg, pd, params)
            sc = curve_distance(out, np.repeat(b_t, P, 0)).reshape(-1, P)
            k = sc.argmin(1)
            new = sc[np.arange(len(sc)), k]
            better = new < cur
            cur = np.where(better, new, cur)
            cur_g = np.where(better, pg.reshape(-1, P)[np.arange(len(sc)), k], cur_g)
            cur_d = np.where(better[:, None], pd.reshape(-1, P, 2)[np.arange(len(sc)), k], cur_d)
        cur = cur.reshape(n, top)
        j = cur.argmin(1)
        res[s0:s0 + n] = cur[np.arange(n), j]
        best[s0:s0 + n, 0] = cur_g.reshape(n, top)[np.arange(n), j]
        best[s0:s0 + n, 1:] = cur_d.reshape(n, top, 2)[np.arange(n), j]
    return res, best
