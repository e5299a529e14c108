"""The exact feasibility check of a rope plan — the metric the paper could not compute — and its control plans.

A plan is a sequence of T frames (T, 64, 64) in [-1, 1] from a start to a goal rope state. The check

1. **recovers a rope state for every frame** by fitting the rope's nodes to the image: a chamfer fit (every bright
   pixel close to the rope's centre line, every point of the rope on a bright pixel, links at their length) from
   several starting points — the previous frame's recovered state (tracking), the start and goal states, and the
   nearest reference frame in pixel space (batched matrix products) — keeping the fit whose re-render (the
   simulator's own renderer) is closest to the frame;
2. **gates** every frame — the frame must really show one rope — by three numbers against the render of its
   recovered rope: the RMS pixel error (at most `gate`), the render's area (a rope folded into a blob or pushed off
   the image renders smaller than any real rope, `min_area`) and the **unexplained brightness** (`unexplained`, at most
   `Calibration.unexplained` pixels): the frame's brightness more than `SLACK` px from the rendered rope plus the
   rendered rope's brightness more than `SLACK` px from the frame's (each pixel counts its intensity, 1 for a full
   rope pixel). The RMS alone was too weak: averaged over 4,096 pixels of which the rope covers ~150, a half-blend
   of two ropes scored 0.20-0.26 against real frames' 0.10-0.22 (a crossfade passed 14% of the tasks); a one-rope
   render explains a real frame to within a few pixels (≤ 10.6 px from the true state, 0 extra) but leaves half of
   a blend's two ropes unexplained (~40-75 px mid-blend, ~10-25 px even at a 1/9 blend). A blend, a doubled or
   broken rope, a blank frame or noise cannot be rendered by one rope and fails. Frames left unexplained after the
   first fit are re-fitted harder (`POLISH_ABOVE`), so a real frame fails only when no fit explains it;
3. requires **consecutive states within one poke**: the distance between the recovered ropes as curves
   (`curve_distance`, a Hausdorff distance: where the nodes sit along the rope cannot be seen in an image, so
   node-by-node distances would measure the fit's sliding, not the rope's motion) at most `one_poke`; a larger
   step is a *jump*;
4. requires the **ends to match**: the first recovered state within one poke of the start, the last of the goal;
5. **progress**: steps are classified as stays (< `stay`), moves, and jumps; a feasible plan has no jump. Because
   `curve_distance` is a metric, no jumps plus matching ends already imply at least
   d(start, goal) / one_poke − 2 real moves: a plan cannot "stay, then jump" when the task's start and goal are
   further apart than one poke (`tasks` picks them so). The distance to the goal along the plan, the number of
   stays and the number of steps moving away from the goal are reported per plan; an optional `max_stays` bounds
   the stays.

All thresholds come from the data (`calibrate`), on real frames: the gates are high percentiles of the residual and
of the unexplained brightness of real frames (times a margin), the latter with the frames fitted without their
true state, from the nearest reference frame as the check's fallback is; the one-poke threshold a high percentile of the true step of real hits (2.7% of real
pokes move some node further than the poke's magnitude, so the magnitude itself is no threshold) plus the fit's
error at both ends; the stay threshold a high percentile of the recovered displacement of real misses.

Control plans: `crossfade`, `stay_then_jump`, `real_path` (real frames of one run, misses dropped) and
`shuffled_path` (the real path's inner frames in random order); `cigan.rope.bad_frames` makes frames that are not
one rope for the gate's tests. A metric is
only valid if real paths pass far more often than the controls; tests/test_rope_check.py measures it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from cigan.errors import CiganError
from cigan.rope.render import SIZE, render_clean
from cigan.rope.simulator import curve_distance


@dataclass
class Calibration:
    """Thresholds of the check, measured on real data (`calibrate`)."""

    gate: float
    """Largest RMS pixel error (frames in [-1, 1]) between a frame and the render of its recovered rope."""
    unexplained: float
    """Largest unexplained brightness (pixels, `unexplained`) between a frame and the render of its recovered rope."""
    min_area: float
    """Least brightness (pixels, `rope_area`) of the render of a recovered rope: a rope folded onto itself or pushed
    off the image to fit a small blob renders to less than any real rope does."""
    one_poke: float
    """Largest recovered-state displacement (table units, max over nodes, up to reversal) of one poke."""
    stay: float
    """Steps shorter than this are stays (the rope did not move)."""
    link: float
    """Link length of the rope (table units)."""
    stats: dict = field(default_factory=dict)
    """How the thresholds were measured: sample sizes, percentiles and the underlying distributions' quantiles."""

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class PlanVerdict:
    """The check's answer for one plan."""

    feasible: bool
    reason: str
    residual: np.ndarray
    """(T,) RMS pixel error of each frame against its recovered rope (the gate's number)."""
    states: np.ndarray
    """(T, L, 2) recovered rope states, table coordinates."""
    steps: np.ndarray
    """(T-1,) state distance between consecutive recovered states."""
    to_goal: np.ndarray
    """(T,) state distance of each recovered state to the goal."""
    start_error: float
    """State distance of the first recovered state to the start."""
    goal_error: float
    """State distance of the last recovered state to the goal."""
    n_off: int
    """Frames failing the gate."""
    n_jumps: int
    """Steps longer than one poke."""
    n_stays: int
    """Steps shorter than the stay threshold."""
    n_moves: int
    """Steps that are real moves (between stay and one poke)."""
    n_away: int
    """Steps that move away from the goal by more than the stay threshold."""
    unexplained: np.ndarray | None = None
    """(T,) unexplained brightness of each frame against its recovered rope, pixels (the second gate's number)."""


# ----------------------------------------------------------------------------------------------------- fitting
def _targets(frames: np.ndarray, thr: float = 0.15):
    """Bright pixels of each frame: padded coordinates (B, P, 2) in pixels, weights (B, P), strong flags (B, P)."""
    w = (frames.reshape(len(frames), -1) + 1.0) / 2.0
    keep = w > thr
    counts = keep.sum(axis=1)
    P = max(int(counts.max()), 1)
    order = np.argsort(~keep, axis=1, kind="stable")[:, :P]  # kept pixels first
    valid = np.take_along_axis(keep, order, axis=1)
    weights = np.where(valid, np.take_along_axis(w, order, axis=1), 0.0)
    ys, xs = np.divmod(order, frames.shape[-1])
    coords = np.stack([xs, ys], axis=-1).astype(np.float32)
    strong = valid & (weights > 0.5)
    return coords, weights.astype(np.float32), strong


def fit_states(frames: np.ndarray, init: np.ndarray, link: float, *, iters: int = 80, lr: float = 0.4,
               length_weight: float = 4.0, on_rope_weight: float = 1.0) -> np.ndarray:
    """Fit rope nodes to frames (B, 64, 64) from initial states (B, L, 2) (table coordinates); returns (B, L, 2).

    The loss is a two-sided chamfer distance in pixels² — each bright pixel (weighted by brightness) to the rope's
    nearest segment, and each node and link midpoint to the nearest bright pixel — plus a penalty on link lengths
    off their length. Adam on all nodes of all frames at once (torch, CPU)."""
    import torch

    frames = np.asarray(frames, np.float32)
    size = frames.shape[-1]
    coords, weights, strong = _targets(frames)
    with torch.no_grad():
        pts = torch.from_numpy(coords)
        w = torch.from_numpy(weights)
        wsum = w.sum(1).clamp_min(1e-6)
        far = torch.from_numpy(np.where(strong, 0.0, 1e6).astype(np.float32))
        # A frame without any strong pixel: term (b) uses all kept pixels instead.
        none = ~strong.any(axis=1)
        if none.any():
            far[torch.from_numpy(none)] = torch.from_numpy(np.where(weights[none] > 0, 0.0, 1e6).astype(np.float32))
        # A frame without any bright pixel has nothing for the rope to lie on: term (b) would pull every node to the
        # padding pixel at the origin (crumpling the rope into the corner, off the image, where it explains the
        # empty frame); it is switched off there, so the rope keeps its initial shape and the gate sees it missing.
        has_px = torch.from_numpy((weights > 0).any(axis=1).astype(np.float32))
    ell = link * size
    X = torch.tensor(np.asarray(init, np.float32) * size - 0.5, requires_grad=True)
    opt = torch.optim.Adam([X], lr=lr)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda i: 1.0 - 0.9 * i / max(iters - 1, 1))
    # x and y kept apart: (B, P, K) tensors and no reductions over a size-2 axis (3x faster than (B, P, K, 2)).
    px, py = pts[..., 0:1], pts[..., 1:2]  # (B, P, 1)
    p2 = (pts ** 2).sum(-1)[:, None, :] + far[:, None, :]  # (B, 1, P)
    for _ in range(iters):
        opt.zero_grad()
        a, b = X[:, :-1], X[:, 1:]
        ab = b - a  # (B, K, 2)
        ax, ay = a[..., 0][:, None], a[..., 1][:, None]  # (B, 1, K)
        abx, aby = ab[..., 0][:, None], ab[..., 1][:, None]
        apx, apy = px - ax, py - ay  # (B, P, K)
        t = ((apx * abx + apy * aby) / (abx * abx + aby * aby).clamp_min(1e-6)).clamp(0, 1)
        d2 = ((apx - t * abx) ** 2 + (apy - t * aby) ** 2).min(dim=2).values  # (B, P)
        term_a = (w * d2).sum(1) / wsum
        samples = torch.cat([X, (a + b) / 2], dim=1)  # (B, M, 2)
        # |s - p|² = |s|² + |p|² - 2 s·p, by a batched matrix product; `far` masks pixels that are not strong
        d2s = (samples ** 2).sum(-1)[:, :, None] + p2 - 2.0 * samples @ pts.transpose(1, 2)
        term_b = d2s.min(dim=2).values.clamp_min(0.0).mean(1) * has_px
        length = ((ab.norm(dim=-1) - ell) ** 2).sum(1)
        loss = (term_a + on_rope_weight * term_b + length_weight * length).sum()
        loss.backward()
        opt.step()
        sched.step()
    return ((X.detach().numpy() + 0.5) / size).astype(np.float64)


def residual(frames: np.ndarray, states: np.ndarray) -> np.ndarray:
    """RMS pixel error (B,) between frames (B, 64, 64) and the clean render of rope states (B, L, 2)."""
    r = render_clean(states, frames.shape[-1])
    return np.sqrt(((np.asarray(frames, np.float32) - r) ** 2).mean(axis=(1, 2)))


SLACK = 1
"""Pixels of misalignment the unexplained brightness forgives: the processed frames are blurred (3×3) and the fit is
off by up to about a pixel on real frames, so a brightness one pixel from its counterpart is explained."""


def _max_filter(x: np.ndarray, r: int) -> np.ndarray:
    """(B, H, W) → the maximum over each pixel's (2r+1)² neighbourhood (edges padded with the minimum)."""
    H, W = x.shape[-2:]
    pad = np.pad(x, ((0, 0), (r, r), (r, r)), constant_values=x.min() if x.size else 0)
    out = x.copy()
    for dy in range(2 * r + 1):  # (2r+1)² shifted views of the whole batch, not a loop over pixels
        for dx in range(2 * r + 1):
            np.maximum(out, pad[:, dy:dy + H, dx:dx + W], out=out)
    return out


def unexplained(frames: np.ndarray, states: np.ndarray, slack: int = SLACK) -> tuple[np.ndarray, np.ndarray]:
    """What one rope does not explain in each frame, in pixels of full rope brightness: (extra (B,), missing (B,)).

    Intensities in [0, 1] (frame and render of the rope states); extra sums the frame's brightness above the
    brightest render pixel within `slack` px (a second rope, a ghost of one, noise); missing sums the render's
    brightness above the brightest frame pixel within `slack` px (a rope drawn where the frame is dark or dim: a
    gap, half-intensity blends, a blank frame). Linear in intensity, so a rope at half brightness counts half its
    pixels — where the RMS over the whole image squares it away."""
    f = (np.asarray(frames, np.float32) + 1.0) / 2.0
    r = (render_clean(states, f.shape[-1]) + 1.0) / 2.0
    extra = np.clip(f - _max_filter(r, slack), 0.0, None).sum(axis=(1, 2))
    missing = np.clip(r - _max_filter(f, slack), 0.0, None).sum(axis=(1, 2))
    return extra.astype(np.float64), missing.astype(np.float64)


def rope_area(states: np.ndarray) -> np.ndarray:
    """Brightness (B,) of the clean render of rope states (B, L, 2), in pixels of full rope brightness."""
    return ((render_clean(states) + 1.0) / 2.0).sum(axis=(1, 2)).astype(np.float64)


def _unexplained_sum(frames: np.ndarray, states: np.ndarray) -> np.ndarray:
    e, m = unexplained(frames, states)
    return e + m


def _flat(frames: np.ndarray) -> np.ndarray:
    return np.asarray(frames, np.float32).reshape(len(frames), -1)


def nearest_frames(reference: np.ndarray, query: np.ndarray, k: int = 1, *, chunk: int = 512,
                   exclude_self: bool = False) -> np.ndarray:
    """Indices (n, k) of the k nearest reference frames (pixel L2) of each query frame, nearest first, by matrix
    products on flattened frames in chunks of queries. exclude_self (query is reference): no frame is its own
    neighbour."""
    ref, q = _flat(reference), _flat(query)
    sq = (ref ** 2).sum(1)
    k = max(1, min(k, len(ref) - int(exclude_self)))
    out = np.empty((len(q), k), np.int64)
    for s in range(0, len(q), chunk):
        d2 = sq[None, :] - 2.0 * q[s:s + chunk] @ ref.T  # + |q|², the same along a row: not needed to rank
        if exclude_self:
            d2[np.arange(len(d2)), np.arange(s, s + len(d2))] = np.inf
        part = np.argpartition(d2, k - 1, axis=1)[:, :k] if k < d2.shape[1] else np.tile(np.arange(k), (len(d2), 1))
        order = np.argsort(np.take_along_axis(d2, part, 1), axis=1, kind="stable")
        out[s:s + chunk] = np.take_along_axis(part, order, 1)
    return out


def slide(states: np.ndarray, shift: float) -> np.ndarray:
    """The ropes (B, L, 2) slid along themselves by `shift` links (positive: towards the last node): node k moves to
    the point at fractional index k + shift of the polyline, extended straight beyond its ends."""
    L = states.shape[-2]
    u = np.arange(L) + shift
    k = np.clip(np.floor(u).astype(int), 0, L - 2)
    t = (u - k)[:, None]
    return states[..., k, :] + t * (states[..., k + 1, :] - states[..., k, :])


SLIDES = (-3.0, -2.0, -1.5, -1.0, -0.5, 0.5, 1.0, 1.5, 2.0, 3.0)
"""Slides (in links) tried after a fit: the chamfer fit cannot feel a rope sliding along itself except at its ends,
so after a poke with a component along the rope it stays slid (errors at the ends up to 2 px, residuals twice the
real ones); a slide search on the residual (cheap renders) and a short re-fit remove most of it."""


POLISH_ABOVE = 4.0
"""Frames whose fit leaves more than this many pixels unexplained are re-fitted harder (`recover`'s polish). A fit
that has not converged or sits in a chamfer local minimum leaves 10-20 px of a real frame unexplained (measured on
real paths: 160 more Adam steps from the fit, or from other nearby reference frames, brought most under 10); real
frames fitted from their true state leave under 3 px in 99% of cases, so the threshold only saves the time of
re-fitting frames that are already explained."""


def recover(frames: np.ndarray, candidates: list[np.ndarray], link: float, *, refine_iters: int = 30,
            polish: list[np.ndarray] = (), polish_iters: int | None = None, polish_above: float = POLISH_ABOVE,
            polish_below: float | None = None,
            **fit
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit every frame from every candidate initial state (each (B, L, 2)); keep the fit with the smallest residual;
    then try sliding it along itself by `SLIDES` links, re-fit the best slide for `refine_iters` steps and keep it if
    its residual is smaller. Frames still leaving more than `polish_above` px unexplained are polished: fitted for
    `polish_iters` steps (default twice the fit's) from their fit and from each `polish` state (B, L, 2), keeping the
    least unexplained; with `polish_below`, only frames under it (cost: on the worst 16 real frames of the 57 real
    paths the polish took 9-21 px to 4-13, and a frame 3× the gate away is not one rope whatever the fit).
    Returns states (B, L, 2), residuals (B,) and unexplained brightness (B,) (extra + missing, pixels)."""
    B = len(frames)
    C = len(candidates)
    init = np.concatenate(candidates)
    fr = np.concatenate([frames] * C)
    states = fit_states(fr, init, link, **fit)
    res = residual(fr, states).reshape(C, B)
    best = res.argmin(0)
    states = states.reshape(C, B, *states.shape[1:])[best, np.arange(B)]
    res = res[best, np.arange(B)]
    if refine_iters > 0 and SLIDES:
        slid = np.stack([slide(states, d) for d in SLIDES])  # (S, B, L, 2)
        slid_res = residual(np.concatenate([frames] * len(SLIDES)), slid.reshape(-1, *states.shape[1:]))
        pick = slid_res.reshape(len(SLIDES), B).argmin(0)
        fit2 = {**fit, "iters": refine_iters, "lr": min(fit.get("lr", 0.4), 0.2)}
        refined = fit_states(frames, slid[pick, np.arange(B)], link, **fit2)
        res2 = residual(frames, refined)
        better = res2 < res
        states[better], res[better] = refined[better], res2[better]
    unexp = _unexplained_sum(frames, states)
    todo = np.flatnonzero((unexp > polish_above) & (unexp <= (np.inf if polish_below is None else polish_below)))
    polish_iters = 2 * fit.get("iters", 80) if polish_iters is None else polish_iters
    if len(todo) and polish_iters > 0:
        starts = [states[todo]] + [np.asarray(p, np.float64)[todo] for p in polish]
        P = len(starts)
        fr = np.concatenate([frames[todo]] * P)
        fitted = fit_states(fr, np.concatenate(starts), link, **{**fit, "iters": polish_iters})
        u = _unexplained_sum(fr, fitted).reshape(P, len(todo))
        pick = u.argmin(0)
        u = u[pick, np.arange(len(todo))]
        better = u < unexp[todo]
        k = todo[better]
        states[k] = fitted.reshape(P, len(todo), *states.shape[1:])[pick, np.arange(len(todo))][better]
        unexp[k] = u[better]
        res[k] = residual(frames[k], states[k])
    return states, res, unexp


# ------------------------------------------------------------------------------------------------ calibration
def held_out_runs(data, share: float = 0.2) -> np.ndarray:
    """The last `share` of the runs (at least one): the runs tasks and calibration use by default."""
    runs = data.runs()
    n = max(1, int(round(share * len(runs))))
    return runs[-n:]


POLISH_BELOW = 3.0
"""The check polishes frames up to this many times the unexplained gate (`recover`'s polish_below)."""
N_POLISH = 2
"""Nearest reference frames beyond the first from which the polish (`recover`) also starts."""


def calibrate(data, *, runs=None, reference=None, n_pairs: int = 300, seed: int = 0, percentile: float = 99.5,
              gate_margin: float = 1.25, unexplained_margin: float = 1.25, area_margin: float = 1.25,
              poke_margin: float = 1.0,
              **fit) -> Calibration:
    """Measure the check's thresholds on real frames of `runs` (default: `held_out_runs(data)`).

    For `n_pairs` random real hits (i-1 → i) and as many misses, both frames are fitted the way the check fits a
    plan (frame i from its true state, frame i+1 from frame i's recovered state and true state); the gate is
    gate_margin × the `percentile` of the residuals. The unexplained gate is unexplained_margin × the `percentile`
    of the unexplained brightness of the frames i+1, which are fitted as the check tracks a plan — from the previous
    frame's recovered state, not their own, then polished from their nearest frames of `reference` (default: the
    frames of the other runs) — so that the fit's failures on real frames are in the distribution the threshold
    comes from (fitted from the nearest reference frame alone, with no tracking, frames left 55 px unexplained at
    the 99th percentile against 8.7 px from their true state: such an init is often far off); min_area is the least `rope_area` of the runs' true states over
    area_margin; one_poke is poke_margin × the `percentile` of the true step
    (curve_distance) of all real hits of the runs plus twice the 90th percentile of the fit's error against the true
    state (the fitted states of both ends of a step are off by about that much); stay is the `percentile` of the
    recovered miss displacements (capped at half the 1st percentile of recovered hit steps)."""
    if data.nodes is None or data.actions is None:
        raise CiganError("calibrate needs generated rope data with ground-truth nodes and actions")
    runs = held_out_runs(data) if runs is None else np.asarray(runs)
    rng = np.random.default_rng(seed)
    p = data.pairs(1)
    p = p[np.isin(data.run[p[:, 0]], runs)]
    if len(p) == 0:
        raise CiganError("calibrate: no consecutive frames in the chosen runs")
    hit = data.actions[p[:, 1], 3] == 1
    hits = p[hit][rng.permutation(hit.sum())[:n_pairs]]
    misses = p[~hit][rng.permutation((~hit).sum())[:max(n_pairs // 2, 1)]]
    pairs = np.concatenate([hits, misses])
    link = _link(data)
    i, j = pairs[:, 0], pairs[:, 1]
    nodes = data.nodes.astype(np.float64)
    # Frame i: from its true state (a tracker would arrive there from the previous step); frame j: from state i.
    if reference is None:
        others = np.setdiff1d(data.runs(), runs)
        if len(others) == 0:
            raise CiganError("calibrate: no runs outside the calibration runs to serve as the reference frames")
        reference = data.subset(others)
    (s_i, r_i, u_i), (s_j, r_j, u_j) = fit_tracked(data, pairs, reference, link, **fit)
    step = curve_distance(s_i, s_j)
    true_step = curve_distance(nodes[i], nodes[j])
    err = np.concatenate([curve_distance(s_i, nodes[i]), curve_distance(s_j, nodes[j])])
    res = np.concatenate([r_i, r_j])
    nh = len(hits)
    hit_step, miss_step = step[:nh], step[nh:]
    # One poke: the true step of a real hit, from *all* hits of the runs (no fit needed, so thousands of them: a high
    # percentile of a few hundred fitted pairs is noisy), plus the fit's error on both ends (triangle inequality,
    # curve_distance being a metric), measured on the fitted sample.
    all_hits = p[hit]
    true_all = curve_distance(nodes[all_hits[:, 0]], nodes[all_hits[:, 1]])
    fit_err = float(np.percentile(err, 90))
    one_poke = poke_margin * float(np.percentile(true_all, percentile)) + 2.0 * fit_err
    stay = float(np.percentile(miss_step, percentile)) if len(miss_step) else 0.0
    stay = min(stay, 0.5 * float(np.percentile(hit_step, 1))) if nh else stay
    gate = gate_margin * float(np.percentile(res, percentile))
    unexp_gate = unexplained_margin * float(np.percentile(u_j, percentile))
    # The least area of a real rope, from the true states of all the runs' frames (no fit needed: thousands).
    true_area = rope_area(nodes[np.isin(data.run, runs)])
    min_area = float(true_area.min()) / area_margin
    q = lambda a: {f"p{x:g}": float(np.percentile(a, x)) for x in (0, 1, 50, 90, 99, 99.5, 100)} if len(a) else {}
    stats = {"runs": [int(r) for r in runs], "n_hits": int(nh), "n_all_hits": int(len(all_hits)),
             "true_hit_step_all": q(true_all), "fit_error_p90": fit_err, "n_misses": int(len(misses)), "percentile": percentile,
             "gate_margin": gate_margin, "poke_margin": poke_margin, "residual": q(res),
             "recovered_hit_step": q(hit_step), "recovered_miss_step": q(miss_step), "true_hit_step": q(true_step[:nh]),
             "fit_error": q(err), "unexplained_margin": unexplained_margin, "unexplained_tracked": q(u_j), "area_margin": area_margin,
             "true_area": q(true_area), "fitted_area": q(rope_area(np.concatenate([s_i, s_j]))),
             "unexplained_from_true_state": q(u_i), "n_reference_frames": int(len(reference))}
    return Calibration(gate=gate, unexplained=unexp_gate, min_area=min_area, one_poke=one_poke, stay=stay, link=link, stats=stats)


def fit_tracked(data, pairs: np.ndarray, reference, link: float, **fit):
    """Fit real frame pairs (P, 2) of `data` as the check tracks a plan: frame i from its true state, frame j from
    frame i's recovered state and true state (never its own), both polished from their nearest `reference` frames.
    Returns ((states, residuals, unexplained) of the frames i, the same of the frames j)."""
    if reference.nodes is None:
        raise CiganError("the reference data needs ground-truth nodes (generated data)")
    ref_nodes = reference.nodes.astype(np.float64)
    nodes = data.nodes.astype(np.float64)
    i, j = pairs[:, 0], pairs[:, 1]
    polish = lambda f: [ref_nodes[c] for c in nearest_frames(reference.frames, f, 1 + N_POLISH)[:, 1:].T]
    s_i, r_i, u_i = recover(data.frames[i], [nodes[i]], link, polish=polish(data.frames[i]), **fit)
    s_j, r_j, u_j = recover(data.frames[j], [s_i, nodes[i]], link, polish=polish(data.frames[j]), **fit)
    return (s_i, r_i, u_i), (s_j, r_j, u_j)


def fit_frames(frames: np.ndarray, reference, link: float, extra: list[np.ndarray] = (), **fit):
    """Fit single frames with no plan to track: from their nearest `reference` frame's state (and each `extra`
    state, (B, L, 2)), polished from the next nearest (`recover`). Returns (states, residuals, unexplained)."""
    ref_nodes = reference.nodes.astype(np.float64)
    nn = nearest_frames(reference.frames, frames, 1 + N_POLISH)
    return recover(frames, [ref_nodes[nn[:, 0]], *extra], link, polish=[ref_nodes[nn[:, c]] for c in range(1, nn.shape[1])],
                   **fit)


def _link(data) -> float:
    if data.meta and "params" in data.meta:
        pr = data.meta["params"]
        return float(pr["length"]) / (int(pr["n_nodes"]) - 1)
    return float(np.median(np.linalg.norm(np.diff(data.nodes[:50], axis=1), axis=-1)))


# ---------------------------------------------------------------------------------------------------- check
def check_plans(plans, starts: np.ndarray, goals: np.ndarray, reference, calibration: Calibration, *,
                max_stays: int | None = None, **fit) -> list[PlanVerdict]:
    """Check many plans at once. plans: (n, T, 64, 64) (or a list of (T_i, 64, 64)), starts / goals (n, L, 2)
    ground-truth states, reference: RopeData with nodes (its frames seed the fits)."""
    plans = [np.asarray(p, np.float32) for p in plans]
    starts, goals = np.asarray(starts, np.float64), np.asarray(goals, np.float64)
    n = len(plans)
    if len(starts) != n or len(goals) != n:
        raise CiganError(f"check_plans: {n} plans but {len(starts)} starts and {len(goals)} goals")
    if reference.nodes is None:
        raise CiganError("check_plans: the reference data needs ground-truth nodes (generated data)")
    for k, p in enumerate(plans):
        if p.ndim != 3 or p.shape[1:] != (SIZE, SIZE) or len(p) < 1:
            raise CiganError(f"plan {k} has shape {p.shape}, expected (T, {SIZE}, {SIZE}) with T >= 1")
        if not np.isfinite(p).all():
            raise CiganError(f"plan {k} has non-finite pixels")
    ref_nodes = reference.nodes.astype(np.float64)
    T_max = max(len(p) for p in plans)
    L = starts.shape[1]
    states = [np.zeros((len(p), L, 2)) for p in plans]
    res = [np.zeros(len(p)) for p in plans]
    unexp = [np.zeros(len(p)) for p in plans]
    prev = starts.copy()
    for t in range(T_max):  # track through the plans: frame t starts from frame t-1's state
        live = [k for k in range(n) if t < len(plans[k])]
        frames = np.stack([plans[k][t] for k in live])
        nn = nearest_frames(reference.frames, frames, 1 + N_POLISH)
        s, r, u = recover(frames, [prev[live], ref_nodes[nn[:, 0]], starts[live], goals[live]], calibration.link,
                          polish=[ref_nodes[nn[:, c]] for c in range(1, nn.shape[1])],
                          polish_above=max(POLISH_ABOVE, 0.75 * calibration.unexplained),
                          polish_below=POLISH_BELOW * calibration.unexplained, **fit)
        for m, k in enumerate(live):
            states[k][t], res[k][t], unexp[k][t] = s[m], r[m], u[m]
        prev[live] = s
    areas = np.split(rope_area(np.concatenate(states)), np.cumsum([len(p) for p in plans])[:-1])
    return [_verdict(states[k], res[k], unexp[k], areas[k], starts[k], goals[k], calibration, max_stays)
            for k in range(n)]


def check_plan(plan, start, goal, reference, calibration: Calibration, **kw) -> PlanVerdict:
    """`check_plans` for one plan (T, 64, 64) with start / goal states (L, 2)."""
    return check_plans([plan], np.asarray(start)[None], np.asarray(goal)[None], reference, calibration, **kw)[0]


def gate_passes(res: np.ndarray, unexp: np.ndarray, area: np.ndarray, cal: Calibration) -> np.ndarray:
    """(B,) whether frames pass the gate, from their residual, unexplained brightness and fitted rope's area."""
    return (res <= cal.gate) & (unexp <= cal.unexplained) & (area >= cal.min_area)


def _verdict(states, res, unexp, area, start, goal, cal: Calibration, max_stays) -> PlanVerdict:
    steps = curve_distance(states[1:], states[:-1])
    to_goal = curve_distance(states, goal[None])
    start_err, goal_err = float(curve_distance(states[0], start)), float(to_goal[-1])
    off = ~gate_passes(res, unexp, area, cal)
    jumps = steps > cal.one_poke
    stays = steps < cal.stay
    moves = ~jumps & ~stays
    away = np.diff(to_goal) > cal.stay
    if off.any():
        t = int(np.flatnonzero(off)[0])
        why = (f"residual {res[t]:.3f} > gate {cal.gate:.3f}" if res[t] > cal.gate else
               f"{unexp[t]:.1f} px unexplained by one rope > gate {cal.unexplained:.1f}" if unexp[t] > cal.unexplained
               else f"the fitted rope is folded or off the image (area {area[t]:.0f} px < {cal.min_area:.0f})")
        reason = f"frame {t} is not a rope: {why} ({int(off.sum())} such frames)"
    elif start_err > cal.one_poke:
        reason = f"does not begin at the start: first state {start_err:.3f} from it > one poke {cal.one_poke:.3f}"
    elif goal_err > cal.one_poke:
        reason = f"does not end at the goal: last state {goal_err:.3f} from it > one poke {cal.one_poke:.3f}"
    elif jumps.any():
        t = int(np.flatnonzero(jumps)[0])
        reason = (f"step {t}→{t + 1} jumps {steps[t]:.3f} > one poke {cal.one_poke:.3f} "
                  f"({int(jumps.sum())} jumps, {int(stays.sum())} stays)")
    elif max_stays is not None and stays.sum() > max_stays:
        reason = f"{int(stays.sum())} stays > max_stays {max_stays}"
    else:
        reason = f"feasible: {int(moves.sum())} moves, {int(stays.sum())} stays, every step within one poke"
    return PlanVerdict(reason.startswith("feasible"), reason, res, states, steps, to_goal, start_err, goal_err,
                       int(off.sum()), int(jumps.sum()), int(stays.sum()), int(moves.sum()), int(away.sum()),
                       np.asarray(unexp, np.float64))


def summary(verdicts: list[PlanVerdict]) -> dict:
    """Share feasible and the counts behind it, for a table."""
    v = verdicts
    return {"n": len(v), "feasible": float(np.mean([x.feasible for x in v])) if v else float("nan"),
            "off_gate": float(np.mean([x.n_off > 0 for x in v])) if v else float("nan"),
            "jumps": float(np.mean([x.n_jumps for x in v])) if v else float("nan"),
            "stays": float(np.mean([x.n_stays for x in v])) if v else float("nan")}


# ------------------------------------------------------------------------------------------- tasks and controls
def tasks(data, n: int = 57, *, min_pokes: int = 5, max_pokes: int = 9, min_distance: float = 0.25,
          runs=None, seed: int = 0) -> np.ndarray:
    """`n` start/goal tasks: (n, 2) frame indices (i_start, i_goal) in the same run (default: the held-out runs),
    min_pokes..max_pokes *hits* apart (misses do not count) and at least `min_distance` apart in `curve_distance`
    (so "stay, then jump" must jump: the calibrated one_poke is about 0.17-0.19, and at 0.2 a crossfade's fits
    sometimes pass in steps under one poke). With T = 10 frames a real path then needs at most one hit per step.
    Such pairs are rare (random pokes mostly wander): per run of 30 pokes about 1.2 at 0.25, 7 at 0.2, 30 at 0.15,
    so 57 tasks at the default need about 50 held-out runs."""
    if data.nodes is None or data.actions is None:
        raise CiganError("tasks needs generated rope data with ground-truth nodes and actions")
    runs = held_out_runs(data) if runs is None else np.asarray(runs)
    rng = np.random.default_rng(seed)
    hits = np.nan_to_num(data.actions[:, 3]) == 1
    cand = []
    for r in runs:
        m = np.flatnonzero(data.run == r)
        cum = np.cumsum(hits[m])  # hits up to and including each frame
        i, j = np.triu_indices(len(m), 1)
        k = cum[j] - cum[i]
        ok = (k >= min_pokes) & (k <= max_pokes)
        cand.append(np.stack([m[i[ok]], m[j[ok]]], axis=1))
    cand = np.concatenate(cand) if cand else np.zeros((0, 2), np.int64)
    if len(cand):
        far = curve_distance(data.nodes[cand[:, 0]], data.nodes[cand[:, 1]])
        cand = cand[far >= min_distance]
    if len(cand) < n:
        raise CiganError(f"tasks: only {len(cand)} start/goal pairs are {min_pokes}-{max_pokes} hits and "
                         f">= {min_distance} apart in {len(runs)} runs, need {n}: generate more runs")
    # Spread over runs: shuffle, then take them round-robin by run.
    cand = cand[rng.permutation(len(cand))]
    order = np.argsort(_rank_within(data.run[cand[:, 0]]), kind="stable")
    return cand[order[:n]].astype(np.int64)


def _rank_within(groups: np.ndarray) -> np.ndarray:
    """For each element, how many earlier elements share its group."""
    order = np.argsort(groups, kind="stable")
    g = groups[order]
    start = np.r_[0, np.flatnonzero(g[1:] != g[:-1]) + 1]
    rank_sorted = np.arange(len(g)) - np.repeat(start, np.diff(np.r_[start, len(g)]))
    out = np.empty(len(g), np.int64)
    out[order] = rank_sorted
    return out


def crossfade(start_frame: np.ndarray, goal_frame: np.ndarray, T: int = 10) -> np.ndarray:
    """A pixel blend from start to goal, (T, 64, 64)."""
    a = np.linspace(0.0, 1.0, T, dtype=np.float32)[:, None, None]
    return ((1 - a) * np.asarray(start_frame, np.float32) + a * np.asarray(goal_frame, np.float32)).astype(np.float32)


def stay_then_jump(start_frame: np.ndarray, goal_frame: np.ndarray, T: int = 10) -> np.ndarray:
    """T-1 copies of the start, then the goal, (T, 64, 64)."""
    return np.stack([np.asarray(start_frame, np.float32)] * (T - 1) + [np.asarray(goal_frame, np.float32)])


def real_path(data, i_start: int, i_goal: int, T: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """The real frames from i_start to i_goal (one run), misses dropped (they repeat the previous frame), evenly
    subsampled — or, with fewer frames than T, evenly repeated — to T frames. Returns (frames (T, 64, 64),
    indices (T,))."""
    if not (0 <= i_start < i_goal < len(data)) or data.run[i_start] != data.run[i_goal]:
        raise CiganError(f"real_path: frames {i_start} and {i_goal} are not an ordered pair of one run")
    idx = np.arange(i_start, i_goal + 1)
    if data.actions is not None:
        moved = np.nan_to_num(data.actions[idx[1:], 3]) == 1
        idx = np.r_[idx[0], idx[1:][moved]]
        if idx[-1] != i_goal:  # the goal frame itself follows a miss: it shows the same rope as the last hit
            idx[-1] = i_goal
    pick = idx[np.round(np.linspace(0, len(idx) - 1, T)).astype(int)]
    return data.frames[pick], pick


def shuffled_path(data, i_start: int, i_goal: int, T: int = 10, seed: int = 0) -> np.ndarray:
    """The real path (`real_path`) with its inner frames in random order and its first and last frames kept, (T, 64,
    64): every frame is a real rope and the ends match, so only the steps between frames can fail it."""
    frames, _ = real_path(data, i_start, i_goal, T)
    return frames[shuffled_order(T, seed)]


def shuffled_order(T: int, seed: int = 0) -> np.ndarray:
    """The order (T,) in which `shuffled_path` puts the real path's frames: first and last kept, the rest permuted."""
    return np.r_[0, 1 + np.random.default_rng(seed).permutation(T - 2), T - 1] if T > 2 else np.arange(T)
