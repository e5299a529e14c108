"""The exact feasibility check of a rope plan — the metric the paper could not compute — and its control plans.

A plan is a sequence of T frames (T, 64, 64) in [-1, 1] from a start to a goal rope state. The check

1. **recovers a rope state for every frame** by fitting the rope's nodes to the image: a chamfer fit (every bright
   pixel close to the rope's centre line, every point of the rope on a bright pixel, links at their length) from
   several starting points — the previous frame's recovered state (tracking), the start and goal states, and the
   nearest reference frame in pixel space (batched matrix products) — keeping the fit whose re-render (the
   simulator's own renderer) is closest to the frame;
2. **gates** every frame: the RMS pixel error between the frame and the render of its recovered rope must be at most
   `gate` — the frame must really show one rope. A blend of two ropes, a blank frame or noise cannot be rendered
   by one rope and fails;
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

All thresholds come from the data (`calibrate`), on real frames: the gate is a high percentile of the residual of
real frames (times a margin); the one-poke threshold a high percentile of the true step of real hits (2.7% of real
pokes move some node further than the poke's magnitude, so the magnitude itself is no threshold) plus the fit's
error at both ends; the stay threshold a high percentile of the recovered displacement of real misses.

Control plans: `crossfade`, `stay_then_jump`, and `real_path` (real frames of one run, misses dropped). A metric is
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
        term_b = d2s.min(dim=2).values.clamp_min(0.0).mean(1)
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


def _flat(frames: np.ndarray) -> np.ndarray:
    return np.asarray(frames, np.float32).reshape(len(frames), -1)


class _Nearest:
    """Nearest reference frame in pixel space, by matrix products on flattened frames."""

    def __init__(self, frames: np.ndarray):
        self.ref = _flat(frames)
        self.sq = (self.ref ** 2).sum(1)

    def __call__(self, query: np.ndarray, chunk: int = 512) -> tuple[np.ndarray, np.ndarray]:
        q = _flat(query)
        idx = np.empty(len(q), np.int64)
        dist = np.empty(len(q))
        for s in range(0, len(q), chunk):
            d2 = self.sq[None, :] - 2.0 * q[s:s + chunk] @ self.ref.T + (q[s:s + chunk] ** 2).sum(1)[:, None]
            idx[s:s + chunk] = d2.argmin(1)
            dist[s:s + chunk] = np.sqrt(np.maximum(d2[np.arange(len(d2)), idx[s:s + chunk]], 0) / q.shape[1])
        return idx, dist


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


def recover(frames: np.ndarray, candidates: list[np.ndarray], link: float, *, refine_iters: int = 30,
            **fit) -> tuple[np.ndarray, np.ndarray]:
    """Fit every frame from every candidate initial state (each (B, L, 2)); keep the fit with the smallest residual;
    then try sliding it along itself by `SLIDES` links, re-fit the best slide for `refine_iters` steps and keep it if
    its residual is smaller. Returns states (B, L, 2) and residuals (B,)."""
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
    return states, res


# ------------------------------------------------------------------------------------------------ calibration
def held_out_runs(data, share: float = 0.2) -> np.ndarray:
    """The last `share` of the runs (at least one): the runs tasks and calibration use by default."""
    runs = data.runs()
    n = max(1, int(round(share * len(runs))))
    return runs[-n:]


def calibrate(data, *, runs=None, n_pairs: int = 300, seed: int = 0, percentile: float = 99.5,
              gate_margin: float = 1.25, poke_margin: float = 1.0, **fit) -> Calibration:
    """Measure the check's thresholds on real frames of `runs` (default: `held_out_runs(data)`).

    For `n_pairs` random real hits (i-1 → i) and as many misses, both frames are fitted the way the check fits a
    plan (frame i from its true state, frame i+1 from frame i's recovered state and true state); the gate is
    gate_margin × the `percentile` of the residuals; one_poke is poke_margin × the `percentile` of the true step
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
    s_i, r_i = recover(data.frames[i], [nodes[i]], link, **fit)
    s_j, r_j = recover(data.frames[j], [s_i, nodes[i]], link, **fit)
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
    q = lambda a: {f"p{x:g}": float(np.percentile(a, x)) for x in (0, 1, 50, 90, 99, 99.5, 100)} if len(a) else {}
    stats = {"runs": [int(r) for r in runs], "n_hits": int(nh), "n_all_hits": int(len(all_hits)),
             "true_hit_step_all": q(true_all), "fit_error_p90": fit_err, "n_misses": int(len(misses)), "percentile": percentile,
             "gate_margin": gate_margin, "poke_margin": poke_margin, "residual": q(res),
             "recovered_hit_step": q(hit_step), "recovered_miss_step": q(miss_step), "true_hit_step": q(true_step[:nh]),
             "fit_error": q(err)}
    return Calibration(gate=gate, one_poke=one_poke, stay=stay, link=link, stats=stats)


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
    nearest = _Nearest(reference.frames)
    ref_nodes = reference.nodes.astype(np.float64)
    T_max = max(len(p) for p in plans)
    L = starts.shape[1]
    states = [np.zeros((len(p), L, 2)) for p in plans]
    res = [np.zeros(len(p)) for p in plans]
    prev = starts.copy()
    for t in range(T_max):  # track through the plans: frame t starts from frame t-1's state
        live = [k for k in range(n) if t < len(plans[k])]
        frames = np.stack([plans[k][t] for k in live])
        nn, _ = nearest(frames)
        s, r = recover(frames, [prev[live], ref_nodes[nn], starts[live], goals[live]], calibration.link, **fit)
        for m, k in enumerate(live):
            states[k][t], res[k][t] = s[m], r[m]
        prev[live] = s
    return [_verdict(states[k], res[k], starts[k], goals[k], calibration, max_stays) for k in range(n)]


def check_plan(plan, start, goal, reference, calibration: Calibration, **kw) -> PlanVerdict:
    """`check_plans` for one plan (T, 64, 64) with start / goal states (L, 2)."""
    return check_plans([plan], np.asarray(start)[None], np.asarray(goal)[None], reference, calibration, **kw)[0]


def _verdict(states, res, start, goal, cal: Calibration, max_stays) -> PlanVerdict:
    steps = curve_distance(states[1:], states[:-1])
    to_goal = curve_distance(states, goal[None])
    start_err, goal_err = float(curve_distance(states[0], start)), float(to_goal[-1])
    off = res > cal.gate
    jumps = steps > cal.one_poke
    stays = steps < cal.stay
    moves = ~jumps & ~stays
    away = np.diff(to_goal) > cal.stay
    if off.any():
        t = int(np.flatnonzero(off)[0])
        reason = f"frame {t} is not a rope: residual {res[t]:.3f} > gate {cal.gate:.3f} ({int(off.sum())} such frames)"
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
                       int(off.sum()), int(jumps.sum()), int(stays.sum()), int(moves.sum()), int(away.sum()))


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
