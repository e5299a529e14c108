"""Frames that are not one rope, in the processed frames' format ((n, 64, 64) in [-1, 1]): what the exact check's gate
(`cigan.rope.check`) must reject. Made from real frames of a RopeData so they carry its look (blur, anti-aliasing):

- `blend`: two ropes of different runs mixed at weight `alpha` (a crossfade's frame);
- `doubled`: two ropes at full brightness in one frame (their pixel-wise maximum);
- `broken`: one rope with `gap` consecutive links erased (their pixels set to the table);
- `empty`: the bare table; `noise`: uniform noise.

Each returns (frames, states): the true state of the frame's (first) rope, which the gate's tests give the fit as a
starting point — the most favourable case for a frame to pass.
"""

from __future__ import annotations

import numpy as np

from cigan.errors import CiganError
from cigan.rope.render import SIZE, render_clean

KINDS = ("blend", "doubled", "broken", "empty", "noise")


def _pairs_of_runs(data, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """n frame pairs (a, b) from different runs (two frames of one run can be nearly the same rope)."""
    if data.nodes is None:
        raise CiganError("bad frames need rope data with ground-truth nodes")
    if len(data.runs()) < 2:
        raise CiganError("bad frames need at least 2 runs")
    a = rng.integers(0, len(data), n)
    b = rng.integers(0, len(data), n)
    same = data.run[a] == data.run[b]
    while same.any():
        b[same] = rng.integers(0, len(data), int(same.sum()))
        same = data.run[a] == data.run[b]
    return a, b


def blend(data, n: int, rng: np.random.Generator, alpha: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    if not 0.0 < alpha < 1.0:
        raise CiganError(f"alpha must be in (0, 1), got {alpha}")
    a, b = _pairs_of_runs(data, n, rng)
    f = (1.0 - alpha) * data.frames[a] + alpha * data.frames[b]
    return f.astype(np.float32), data.nodes[a if alpha <= 0.5 else b].astype(np.float64)


def doubled(data, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    a, b = _pairs_of_runs(data, n, rng)
    return np.maximum(data.frames[a], data.frames[b]), data.nodes[a].astype(np.float64)


def broken(data, n: int, rng: np.random.Generator, gap: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Erase the pixels of `gap` consecutive links (within 2 px of them) that are not within 1 px of the rest of the
    rope, so the two pieces stay as they were and only the gap is missing."""
    if data.nodes is None:
        raise CiganError("bad frames need rope data with ground-truth nodes")
    L = data.nodes.shape[1]
    if not 1 <= gap <= L - 3:
        raise CiganError(f"gap must be 1..{L - 3} links, got {gap}")
    idx = rng.integers(0, len(data), n)
    first = rng.integers(1, L - 1 - gap, n)  # the gap's first link; at least one link kept at either end
    out = data.frames[idx].copy()
    for m, (i, k) in enumerate(zip(idx, first)):  # pieces of different lengths: one render each
        nodes = data.nodes[i].astype(np.float64)
        keep = np.maximum(render_clean(nodes[None, :k + 1])[0], render_clean(nodes[None, k + gap:])[0]) > -1
        gone = render_clean(nodes[None, k:k + gap + 1])[0] > -1
        keep = _dilate(keep, 1)
        gone = _dilate(gone, 2)
        out[m][gone & ~keep] = -1.0
    return out, data.nodes[idx].astype(np.float64)


def _dilate(mask: np.ndarray, r: int) -> np.ndarray:
    p = np.pad(mask, r)
    H, W = mask.shape
    return np.any([p[dy:dy + H, dx:dx + W] for dy in range(2 * r + 1) for dx in range(2 * r + 1)], axis=0)


def empty(data, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    return np.full((n, SIZE, SIZE), -1.0, np.float32), data.nodes[rng.integers(0, len(data), n)].astype(np.float64)


def noise(data, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    f = rng.uniform(-1.0, 1.0, (n, SIZE, SIZE)).astype(np.float32)
    return f, data.nodes[rng.integers(0, len(data), n)].astype(np.float64)


def make(kind: str, data, n: int, rng: np.random.Generator, **kw) -> tuple[np.ndarray, np.ndarray]:
    """One of `KINDS` by name."""
    fns = {"blend": blend, "doubled": doubled, "broken": broken, "empty": empty, "noise": noise}
    if kind not in fns:
        raise CiganError(f"unknown bad-frame kind {kind!r}; expected one of {', '.join(KINDS)}")
    return fns[kind](data, n, rng, **kw)


def gate_report(data, calibration, reference, n: int = 100, seed: int = 0, *, real_runs=None, gaps=(3, 6, 10),
                **fit) -> dict:
    """Share of frames passing the check's gate (`check.gate_passes`) per kind: real frames of `real_runs` (default:
    all of `data`'s runs; hits only, so each differs from the frame before) fitted as the check tracks a plan
    (`check.fit_tracked`: from the previous frame's fit), and each bad kind (blends at 1/9 — a crossfade's frame next
    to an end — and 1/2, doubled, broken with each of `gaps` links erased, empty, noise) fitted from the true state
    of its first rope and the nearest reference frames, the most favourable start. Per kind: n, pass share (and by
    the RMS alone), quantiles of the unexplained brightness, and the margin: the gate over the kind's largest
    unexplained (real frames) or the kind's smallest over the gate (the others; < 1 where some pass on it)."""
    from cigan.rope import check

    rng = np.random.default_rng(seed)
    pool = data if real_runs is None else data.subset(real_runs)
    p = pool.pairs(1)
    p = p[np.nan_to_num(pool.actions[p[:, 1], 3]) == 1] if pool.actions is not None else p
    p = p[rng.choice(len(p), min(n, len(p)), replace=False)]
    _, (s_r, res_r, u_r) = check.fit_tracked(pool, p, reference, calibration.link, **fit)
    kinds: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    kinds["blend 1/9"] = blend(pool, n, rng, alpha=1 / 9)
    kinds["blend 1/2"] = blend(pool, n, rng, alpha=0.5)
    kinds["doubled"] = doubled(pool, n, rng)
    for g in gaps:
        kinds[f"broken, {g} links"] = broken(pool, n, rng, gap=g)
    kinds["empty"] = empty(pool, max(n // 10, 1), rng)
    kinds["noise"] = noise(pool, max(n // 10, 1), rng)
    q = lambda a: {f"p{x:g}": float(np.percentile(a, x)) for x in (0, 1, 50, 99, 100)}

    def row(kind, res, u, states):
        ok = check.gate_passes(res, u, check.rope_area(states), calibration)
        margin = (calibration.unexplained / max(float(u.max()), 1e-9) if kind == "real"
                  else float(u.min()) / calibration.unexplained)
        return {"n": int(len(u)), "pass": float(ok.mean()), "pass_residual_only": float((res <= calibration.gate).mean()),
                "unexplained": q(u), "residual": q(res), "margin": margin}

    out = {"real": row("real", res_r, u_r, s_r)}
    for kind, (frames, true) in kinds.items():
        s, res, u = check.fit_frames(frames, reference, calibration.link, [true], **fit)
        out[kind] = row(kind, res, u, s)
    return out
