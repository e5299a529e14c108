"""A generated domain's training data: uniform free starts, random walks from them, and the pairs drawn from walks.

The walks follow the domain's dynamics (`PlanarDomain.step_allowed`, `PlanarDomain.picks_key`), the same the
oracle judges plans by. Every function takes the domain and reads its public fields and methods, so a subclass's
overrides (a recorded domain's `is_free`) apply here as well.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from cigan.errors import CiganError

if TYPE_CHECKING:
    from cigan.domains.base import PlanarDomain

MAX_START_TRIES = 1000
"""Uniform candidates drawn per start position before `sample_starts` gives up (free space under 1/1000 of the map)."""


def sample_starts(domain: PlanarDomain, n: int, rng: np.random.Generator) -> np.ndarray:
    """Uniform free positions (key not held), with a share `start_region_fraction` inside the start regions."""
    def free_uniform(lo: np.ndarray, hi: np.ndarray, count: int) -> np.ndarray:
        """Rejection sampling of free positions (without the key) in boxes lo..hi, in batches, with at most
        MAX_START_TRIES candidates per position (free space under 0.1% of the boxes is an error, not a hang)."""
        got, drawn, budget = np.zeros((0, 2)), 0, MAX_START_TRIES * count + 10_000
        while len(got) < count:
            if drawn >= budget:
                raise CiganError(f"domain {domain.name!r}: only {len(got)} of {count} uniform start positions "
                                 f"were free after {drawn:,} tries (free space about {len(got) / drawn:.2g} "
                                 f"of the map), expected at least 1/{MAX_START_TRIES} free")
            idx = rng.integers(len(lo), size=2 * (count - len(got)) + 16)
            drawn += len(idx)
            cand = rng.uniform(lo[idx], hi[idx])
            if domain.key is not None:
                cand = np.concatenate([cand, np.zeros((len(cand), 1))], axis=1)
            got = np.concatenate([got, cand[domain.is_free(cand)][:, :2][: count - len(got)]], axis=0)
        return got

    n_region = int(round(domain.start_region_fraction * n)) if domain.start_regions else 0
    rects = np.array([w.rect for w in domain.start_regions]).reshape(-1, 4)
    in_regions = free_uniform(rects[:, [0, 2]], rects[:, [1, 3]], n_region) if n_region else np.zeros((0, 2))
    anywhere = free_uniform(np.array([[-1.0, -1.0]]), np.array([[1.0, 1.0]]), n - n_region)
    return np.concatenate([in_regions, anywhere], axis=0)


def sample_trajectories(domain: PlanarDomain, n: int, length: int, seed: int) -> np.ndarray:
    """Random walks (n, length, obs_dim), float64, reproducible from `seed`.

    Each step is N(0, step_std²·I); a step that is not allowed (leaves the map, touches a wall, or the door
    without the key) is resampled up to `max_tries` times, and then the walker stays. The loop runs over
    time steps; every trajectory advances at once.
    """
    rng = np.random.default_rng(seed)
    pos = domain.sample_starts(n, rng)
    key = np.zeros(n, dtype=bool)
    out = np.zeros((n, length, domain.obs_dim))
    out[:, 0, :2] = pos
    for t in range(1, length):
        new = pos.copy()
        todo = np.arange(n)
        for _ in range(domain.max_tries):
            prop = pos[todo] + rng.normal(0.0, domain.step_std, size=(len(todo), 2))
            ok = domain.step_allowed(pos[todo], prop, key[todo])
            new[todo[ok]] = prop[ok]
            todo = todo[~ok]
            if len(todo) == 0:
                break
        if domain.key is not None:
            key |= domain.picks_key(pos, new)
        pos = new
        out[:, t, :2] = pos
        if domain.key is not None:
            out[:, t, 2] = key * domain.key_scale
    return out


def draw_pairs(trajectories: np.ndarray, k_range: tuple[int, int], *, seed: int, lengths: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs (o_t, o_{t+k}), k ~ U{k_range}, one per (trajectory, t) with t + k inside the trajectory (inside
    its first `lengths[i]` steps when given: padded steps of recorded episodes are never used).

    Returns (o, o_next, index) where index (P, 3) holds (trajectory, t, t + k).
    """
    n, length, _ = trajectories.shape
    rng = np.random.default_rng(seed)
    k = rng.integers(k_range[0], k_range[1] + 1, size=(n, length))
    tt = np.broadcast_to(np.arange(length), (n, length))
    ii = np.broadcast_to(np.arange(n)[:, None], (n, length))
    keep = tt + k < (length if lengths is None else np.asarray(lengths)[:, None])
    i, t, kk = ii[keep], tt[keep], k[keep]
    return trajectories[i, t], trajectories[i, t + kk], np.stack([i, t, t + kk], axis=1)
