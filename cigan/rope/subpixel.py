"""Sub-pixel rope fits: refine a recovered rope state by matching its rendering to the frame's brightness.

The check's chamfer fit (`cigan.rope.check.fit_states`) matches bright pixels to the rope's segments; it cannot
see how bright a pixel is relative to its distance from the rope, so it stops about a pixel off (0.013 Hausdorff
from the true state, the ends off by ~0.45 px, measured by `benchmarks/rope_subpixel.py`). Here the frame's
brightness itself is fitted: a pixel at distance d from the rope has on average brightness `profile(d)`, measured
once on reference frames with their true states (`estimate_profile`), separately along the rope and past its ends
(OpenCV's anti-aliased thick line and the background subtraction's blur and knee make the end caps dimmer than the
body). `refine` moves every node to minimise the squared difference between the frame and that rendering, with
the links held near their length — Adam on all frames of a chunk at once, on the pixels within `band` px of the
starting rope (and every bright pixel), not the whole image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cigan.errors import CiganError
from cigan.rope.render import to_pixels

SIZE = 64


@dataclass(frozen=True)
class RopeProfile:
    """Mean brightness in [0, 1] of a processed frame's pixel against its distance to the rope, in bins of `step`
    px from 0: `body` for pixels nearest the rope's inside, `cap` for pixels past either end."""

    step: float
    body: np.ndarray
    cap: np.ndarray

    def to_dict(self) -> dict:
        return {"step": self.step, "body": self.body.tolist(), "cap": self.cap.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "RopeProfile":
        return cls(float(d["step"]), np.asarray(d["body"], np.float64), np.asarray(d["cap"], np.float64))


def _distances(X, P):
    """Rope nodes X (B, L, 2) and pixels P (B or 1, N, 2), both in pixels → (distance (B, N) to the polyline, past an
    end (B, N) bool). x and y kept apart: (B, N, K) tensors, no reductions over a size-2 axis."""
    import torch

    a, ab = X[:, :-1], X[:, 1:] - X[:, :-1]
    ax, ay = a[..., 0][:, None], a[..., 1][:, None]  # (B, 1, K)
    abx, aby = ab[..., 0][:, None], ab[..., 1][:, None]
    apx, apy = P[..., 0:1] - ax, P[..., 1:2] - ay  # (B, N, K)
    t_raw = (apx * abx + apy * aby) / (abx * abx + aby * aby).clamp_min(1e-6)
    t = t_raw.clamp(0, 1)
    d2, k = ((apx - t * abx) ** 2 + (apy - t * aby) ** 2).min(dim=2)
    tk = t_raw.gather(2, k[..., None])[..., 0]
    K = ab.shape[1]
    cap = ((k == 0) & (tk < 0)) | ((k == K - 1) & (tk > 1))
    return torch.sqrt(d2 + 1e-8), cap


def _grid(size: int = SIZE):
    """Every pixel centre (1, size², 2), x then y: broadcasts against any batch in `_distances`."""
    import torch

    g = np.stack(np.meshgrid(np.arange(size), np.arange(size), indexing="xy"), -1).reshape(1, -1, 2)
    return torch.from_numpy(g.astype(np.float32))


def _pixels(nodes: np.ndarray, size: int = SIZE) -> np.ndarray:
    return to_pixels(np.asarray(nodes, np.float32), size)


def estimate_profile(frames: np.ndarray, nodes: np.ndarray, *, step: float = 0.1, max_distance: float = 4.0,
                     chunk: int = 64) -> RopeProfile:
    """The brightness profile of processed frames (N, 64, 64) in [-1, 1] whose true rope states are `nodes`
    (N, L, 2): the mean brightness of the pixels in each distance bin; a bin no pixel falls in (the first bins past
    an end: a pixel there is rarely that close) takes the value interpolated from its neighbours."""
    import torch

    frames, nodes = np.asarray(frames, np.float32), np.asarray(nodes, np.float64)
    if frames.ndim != 3 or nodes.ndim != 3 or len(frames) != len(nodes) or len(frames) == 0:
        raise CiganError(f"estimate_profile needs frames (N, H, W) and nodes (N, L, 2) with N ≥ 1, got "
                         f"{frames.shape} and {nodes.shape}")
    n_bins = int(round(max_distance / step)) + 1
    sums, counts = np.zeros((2, n_bins)), np.zeros((2, n_bins))
    for s in range(0, len(frames), chunk):
        X = torch.from_numpy(_pixels(nodes[s:s + chunk]))
        d, cap = _distances(X, _grid(frames.shape[-1]))
        k = np.minimum(np.round(d.numpy().ravel() / step).astype(np.int64), n_bins - 1)
        c = cap.numpy().ravel().astype(np.int64)
        bright = ((frames[s:s + chunk] + 1.0) / 2.0).ravel()
        sums += np.bincount(c * n_bins + k, bright, 2 * n_bins).reshape(2, n_bins)
        counts += np.bincount(c * n_bins + k, None, 2 * n_bins).reshape(2, n_bins)
    prof = sums / np.maximum(counts, 1)
    centres = np.arange(n_bins) * step
    for row, seen in zip(prof, counts > 0):
        if seen.any():
            row[~seen] = np.interp(centres[~seen], centres[seen], row[seen])
    prof[:, -1] = 0.0  # beyond max_distance a pixel is table
    return RopeProfile(step, prof[0], prof[1])


def _lookup(table, d, step: float):
    """Piecewise-linear table lookup at distances d (differentiable in d)."""
    u = (d / step).clamp(max=len(table) - 1.001)
    k = u.floor().long()
    f = u - k
    return table[k] * (1 - f) + table[k + 1] * f


def _band(frames: np.ndarray, init_px: np.ndarray, band: float, bright: float = 0.02):
    """Per frame, the pixels that can matter: within `band` px of the starting rope, or brighter than `bright`;
    padded to the most any frame has. Returns coordinates (B, P, 2), brightness (B, P), valid (B, P)."""
    import torch

    B, size = len(frames), frames.shape[-1]
    with torch.no_grad():
        d, _ = _distances(torch.from_numpy(init_px), _grid(size))
    f = (frames.reshape(B, -1) + 1.0) / 2.0
    keep = (d.numpy() <= band) | (f > bright)
    P = max(int(keep.sum(1).max()), 1)
    order = np.argsort(~keep, axis=1, kind="stable")[:, :P]
    valid = np.take_along_axis(keep, order, 1)
    ys, xs = np.divmod(order, size)
    return (np.stack([xs, ys], -1).astype(np.float32), np.take_along_axis(f, order, 1).astype(np.float32),
            valid)


def refine(frames: np.ndarray, states: np.ndarray, link: float, profile: RopeProfile, *, iters: int = 100,
           lr: float = 0.05, length_weight: float = 1.0, band: float = 4.0, chunk: int = 64,
           return_loss: bool = False):
    """Refine rope states (B, L, 2) (table coordinates) to frames (B, 64, 64) in [-1, 1] against `profile`;
    returns the refined states (B, L, 2) (and with `return_loss` each frame's final brightness loss (B,)). The
    loss per frame: Σ over the band's pixels of (frame − rendering)² plus `length_weight` × Σ over links of
    (length − link)², in pixels."""
    import torch

    frames, states = np.asarray(frames, np.float32), np.asarray(states, np.float64)
    if frames.ndim != 3 or states.ndim != 3 or len(frames) != len(states):
        raise CiganError(f"refine needs frames (B, H, W) and states (B, L, 2) of the same B, got {frames.shape} and "
                         f"{states.shape}")
    size = frames.shape[-1]
    body = torch.as_tensor(profile.body, dtype=torch.float32)
    cap = torch.as_tensor(profile.cap, dtype=torch.float32)
    ell = link * size
    out = np.empty_like(states)
    losses = np.empty(len(states))
    for s in range(0, len(frames), chunk):
        x0 = _pixels(states[s:s + chunk], size)
        coords, target, valid = _band(frames[s:s + chunk], x0, band)
        P, I, m = torch.from_numpy(coords), torch.from_numpy(target), torch.from_numpy(valid.astype(np.float32))
        X = torch.tensor(x0, requires_grad=True)
        opt = torch.optim.Adam([X], lr=lr)
        for _ in range(iters):
            opt.zero_grad()
            d, past_end = _distances(X, P)
            r = torch.where(past_end, _lookup(cap, d, profile.step), _lookup(body, d, profile.step))
            length = ((X[:, 1:] - X[:, :-1]).norm(dim=-1) - ell) ** 2
            per_frame = (m * (r - I) ** 2).sum(1)
            loss = per_frame.sum() + length_weight * length.sum()
            loss.backward()
            opt.step()
        out[s:s + chunk] = (X.detach().numpy().astype(np.float64) + 0.5) / size
        losses[s:s + chunk] = per_frame.detach().numpy()  # the last step's, before its update: close enough to rank
    return (out, losses) if return_loss else out


def quick_loss(frame: np.ndarray, states: np.ndarray, profile: RopeProfile, bright: float = 0.05) -> np.ndarray:
    """A cheap score (C,) of candidate states (C, L, 2) for one frame (64, 64), to rank thousands of them before
    refining a few: the rendering's squared error on the frame's bright pixels, plus the darkness of the frame under
    each node and link midpoint (a rope laid where the frame is dark)."""
    import torch

    f = (np.asarray(frame, np.float32) + 1.0) / 2.0
    ys, xs = np.nonzero(f > bright)
    X = _pixels(states, f.shape[-1])
    P = torch.from_numpy(np.stack([xs, ys], -1).astype(np.float32))[None]
    with torch.no_grad():
        d, past_end = _distances(torch.from_numpy(X), P)
        body, cap = (torch.as_tensor(t, dtype=torch.float32) for t in (profile.body, profile.cap))
        r = torch.where(past_end, _lookup(cap, d, profile.step), _lookup(body, d, profile.step))
        on = ((r - torch.from_numpy(f[ys, xs])[None]) ** 2).sum(1).numpy()
    S = np.concatenate([X, (X[:, 1:] + X[:, :-1]) / 2], 1)
    n = f.shape[-1] - 1
    xi, yi = (np.clip(np.round(S[..., c]).astype(np.int64), 0, n) for c in (0, 1))
    return on + ((1.0 - f[yi, xi]) ** 2).sum(1)


def track(plans: np.ndarray, fits: np.ndarray, starts: np.ndarray, link: float, profile: RopeProfile, params, *,
          n_directions: int = 16, n_magnitudes: int = 5, top: int = 3, **refine_kw) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel states of plans (n, T, 64, 64), tracked from the true start states (n, L, 2): frame t's state is
    the one with the least brightness loss among its chamfer fit `fits[:, t]` and the `top` best (by `quick_loss`)
    of every one-poke move of frame t-1's state (a grid of nodes × directions × magnitudes replayed through the
    simulator with `params`), each refined (`refine`). A real step is one poke of the previous state, so one of
    those lands in its basin, where a chamfer fit can sit in a kink a few pixels off (measured in
    benchmarks/rope_subpixel.py); the choice is by the frame's brightness alone, so a step that is not one poke gets
    whatever explains its frame best. Returns states (n, T, L, 2) and brightness losses (n, T)."""
    from cigan.rope.poke_replay import poke_grid
    from cigan.rope.simulator import apply_poke

    plans, fits = np.asarray(plans, np.float32), np.asarray(fits, np.float64)
    n, T = plans.shape[:2]
    L = fits.shape[2]
    g, grid_d = poke_grid(L, params, n_directions, n_magnitudes)
    C = len(g)
    states, losses = np.empty_like(fits), np.empty((n, T))
    prev = np.asarray(starts, np.float64)
    for t in range(T):
        moved, _ = apply_poke(np.repeat(prev, C, 0), np.tile(g, n), np.tile(grid_d, (n, 1)), params)
        moved = moved.reshape(n, C, L, 2)
        best = np.stack([np.argsort(quick_loss(plans[i, t], moved[i], profile))[:top] for i in range(n)])  # (n, top)
        cands = [fits[:, t]] + [moved[np.arange(n), best[:, j]] for j in range(best.shape[1])]
        fitted, loss = refine(np.concatenate([plans[:, t]] * len(cands)), np.concatenate(cands), link, profile,
                              return_loss=True, **refine_kw)
        k = loss.reshape(len(cands), n).argmin(0)
        states[:, t] = fitted.reshape(len(cands), n, L, 2)[k, np.arange(n)]
        losses[:, t] = loss.reshape(len(cands), n)[k, np.arange(n)]
        prev = states[:, t]
    return states, losses
