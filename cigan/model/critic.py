"""The reachability critic C(o, o'): is the straight move o → o' one the data's dynamics could make?

It is what lets the model plan on its own (the `imagined` protocol, `cigan.planning.imagined`): the generator
hallucinates observations, and the critic says which hops between them are possible. In the spirit of the
authors' follow-up (Hallucinative Topological Memory, Liu et al. 2020), whose edges are scored by a learned
energy model; here the critic is trained once, after the GAN, on the real one-step moves of the walks.

Training is contrastive against a proposal: positives are real moves (o_t, o_{t+1}) (taken both ways unless they
change a one-way dimension such as door-key's key), negatives are o_t + δ with δ the displacement of another,
random move. Where a proposed move is possible, real and proposed moves are about equally likely (the classifier
sits near 0.5); where it would cross a wall, real moves never occur (it goes to 0). So the critic learns the
walls from the data alone.

Its form makes thin walls learnable: a point field g(p) (an MLP on random Fourier features of the position, so
that it can change within the 0.02 width of a wall) is evaluated at points along the segment, and the logit is a
soft minimum over them — a move is as good as its worst point. Because g is point-wise, segments longer than
the training moves can be checked by sampling more points (`spacing`). A move that changes a one-way dimension
(picking up the key) also has to pass a head h that learns where such changes happen (a soft maximum over the
segment's points).

The point field comes in two forms (`CriticConfig.field`): the Fourier MLP above (every table before 2026-12-24)
and multi-resolution feature grids read bilinearly and passed through a small MLP (`GridField`, as Instant-NGP's
encoding, Müller et al. 2022). A grid cell learns only from the moves that touch it, so the walls are learned in a
few hundred steps of 256 moves (tunnels: ~2.5 s against ~100 s for the Fourier field's 1,500 steps of 1,024, the
same dev feasibility; docs/decisions.md, "A fast recipe").
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cigan.errors import CiganError
from cigan.names import CRITIC_FIELDS, CriticField
from cigan.planning.routes import one_way_dims

__all__ = ["CriticConfig", "ReachabilityCritic", "fit_critic"]

SOFTMIN_SHARPNESS = 4.0
"""logit = -logsumexp(-k g) / k over the segment's points: close to the minimum, with gradient to every point."""


@dataclass
class CriticConfig:
    """Training of the reachability critic (`fit_critic`)."""

    @classmethod
    def of(cls, iterations: int, features: int, field: CriticField = "fourier") -> "CriticConfig":
        """The config a TrainConfig names (critic_iterations, critic_features: 32 features per scale,
        critic_field); the grid field brings its own batch, learning rate and steps (`GRID_DEFAULTS`)."""
        n = max(1, min(len(cls.scales), features // 32))
        return cls(iterations=iterations, n_features=32 * n, scales=cls.scales[:n], field=field,
                   **(GRID_DEFAULTS if field == "grid" else {}))

    iterations: int = 1500
    """Adam steps (0: no critic; the imagined protocol then cannot plan)."""
    batch: int = 1024
    """Positive moves per step (and as many negatives)."""
    lr: float = 2e-3
    """Adam learning rate; divided by 4 for the last third of the steps."""
    n_features: int = 128
    """Random Fourier features of the position (split evenly over `scales`)."""
    scales: tuple[float, ...] = (4.0, 16.0, 64.0, 128.0)
    """Standard deviations of the Fourier frequencies on the [-1, 1]² map. 128 resolves the corners where two
    0.02 walls meet: with (4, 16, 64) and 96 features the tunnels critic let hops through the foot of the top
    divider (uniform nodes, dev 84%; with 128: 99.75%, docs/decisions.md)."""
    hidden: int = 96
    """Width of the point field's two hidden layers."""
    points: int = 8
    """Points per segment during training (one-step moves); at plan time the spacing decides."""
    change_share: float = 0.25
    """Share of each batch drawn from the moves that change a one-way dimension (with their proposals).
    Measured on door-key seed 0 (dev): with none the change head accepted pick-ups that miss the key region
    about as often as those that touch it."""
    hop_quantile: float = 0.9
    """The planner's hop radius: this quantile of the real one-step move lengths."""
    field: CriticField = "fourier"
    """The point field g's form. "fourier": an MLP on random Fourier features of the position (`scales`,
    `hidden`). "grid": learned feature grids at several resolutions over the data's extent, read bilinearly,
    then a small MLP (as in Instant-NGP, Müller et al. 2022): a point costs a few lookups instead of a 256-wide
    layer, and each grid cell learns from the moves that touch it, so the walls are learned in far fewer steps."""
    grid_levels: tuple[int, ...] = (16, 32, 64, 128, 256)
    """Cells per side of each grid (over the data's extent in x, y); 256 cells are 0.008 wide on the [-1, 1]
    maps, under half a 0.02 wall."""
    grid_channels: int = 2
    """Features per grid cell and level."""
    grid_hidden: int = 32
    """Width of the grid field's MLP (two hidden layers)."""


GRID_DEFAULTS = {"batch": 256, "points": 8, "lr": 5e-3}
"""The grid field's training batch, points per move and learning rate (chosen on tunnels dev, docs/decisions.md)."""


class GridField(nn.Module):
    """g(p) from multi-resolution feature grids over x, y (bilinear, `F.grid_sample`) and the other dimensions
    (flags) as they are, through a small MLP. Positions are mapped from the data's extent [low, high] (x, y) onto
    the grids' [-1, 1]; outside it the border cells answer."""

    def __init__(self, obs_dim: int, config: CriticConfig, gen: torch.Generator) -> None:
        super().__init__()
        c = config.grid_channels
        self.grids = nn.ParameterList(
            [nn.Parameter(1e-2 * torch.randn(1, c, r, r, generator=gen)) for r in config.grid_levels])
        h = config.grid_hidden
        self.mlp = nn.Sequential(nn.Linear(c * len(config.grid_levels) + obs_dim - 2, h), nn.ReLU(),
                                 nn.Linear(h, h), nn.ReLU(), nn.Linear(h, 1))

    def forward(self, uv: Tensor, rest: Tensor) -> Tensor:
        """uv (..., 2) in the grids' [-1, 1], rest (..., obs_dim - 2) → g (...)."""
        shape = uv.shape[:-1]
        where = uv.reshape(1, -1, 1, 2)
        feats = [F.grid_sample(g, where, mode="bilinear", padding_mode="border", align_corners=True)[0, :, :, 0].T
                 for g in self.grids]
        return self.mlp(torch.cat(feats + [rest.reshape(len(feats[0]), rest.shape[-1])], -1)).view(shape)


class ReachabilityCritic(nn.Module):
    """C(o, o') as a logit; see the module docstring. Observations in data units; `scale` maps them to the
    networks' units (the same per-dimension scale as the GAN's)."""

    def __init__(self, obs_dim: int, config: CriticConfig | None = None, *, seed: int = 0) -> None:
        super().__init__()
        config = config or CriticConfig()
        self.obs_dim = obs_dim
        per = max(1, config.n_features // len(config.scales))
        gen = torch.Generator().manual_seed(seed + 17)
        freqs = torch.cat([torch.randn(2, per, generator=gen) * s for s in config.scales], 1)
        self.register_buffer("freqs", freqs)
        self.register_buffer("scale", torch.ones(obs_dim))
        self.register_buffer("one_way", torch.zeros(obs_dim, dtype=torch.bool))
        """Dimensions the data only ever changes in one direction (door-key's key) ..."""
        self.register_buffer("one_way_sign", torch.zeros(obs_dim))
        """... and that direction (+1: only ever increases)."""
        self.register_buffer("hop", torch.tensor(0.1))
        """The hop radius for planning (CriticConfig.hop_quantile of the real move lengths)."""
        self.register_buffer("low", -torch.ones(obs_dim))
        self.register_buffer("high", torch.ones(obs_dim))
        """The data's extent per dimension (a flag is off at 0 and on at `high`)."""
        h = config.hidden
        self.field_kind = config.field
        if config.field == "grid":
            self.field = GridField(obs_dim, config, gen)
        elif config.field == "fourier":
            self.field = nn.Sequential(nn.Linear(2 * freqs.shape[1] + obs_dim, h), nn.ReLU(), nn.Linear(h, h),
                                       nn.ReLU(), nn.Linear(h, 1))
        else:
            raise CiganError(f"CriticConfig.field: expected one of {', '.join(CRITIC_FIELDS)}, got {config.field!r}")
        self.change = nn.Sequential(nn.Linear(2 * obs_dim, 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(),
                                    nn.Linear(64, 1))

    def point(self, x: Tensor) -> Tensor:
        """g(p) for points (..., obs_dim) in network units."""
        if self.field_kind == "grid":  # x, y in data units, onto the grids' [-1, 1] over the data's extent
            xy = x[..., :2] * self.scale[:2]
            uv = 2 * (xy - self.low[:2]) / (self.high[:2] - self.low[:2]).clamp_min(1e-6) - 1
            return self.field(uv, x[..., 2:])
        p = x[..., :2] @ self.freqs
        return self.field(torch.cat([p.sin(), p.cos(), x], -1)).squeeze(-1)

    def forward(self, a: Tensor, b: Tensor, n_points: int, *, margin: float = 0.0,
                change_margin: float = 0.0) -> Tensor:
        """Logits (n,) for moves a → b (n, obs_dim), data units, with `n_points` points along each segment.

        margin > 0 also judges two paths bowed out to either side of the segment by up to `margin` (data units)
        at its middle (zero at the ends, so a node next to a wall can still be left) and keeps the worst of the
        three: a hop that grazes a wall's corner between two of the checked points is rejected.

        change_margin > 0 (data units) judges a one-way change also on the segment moved by ±change_margin in x
        and in y and keeps the worst: the learned key region's edge is blurred by about 0.015 (door-key), and a
        shortest path picks its change exactly there."""
        logit = self._soft_min(a, b, n_points, 0.0)
        if margin > 0:
            logit = torch.minimum(logit, torch.minimum(self._soft_min(a, b, n_points, margin),
                                                       self._soft_min(a, b, n_points, -margin)))
        if bool(self.one_way.any()):  # a one-way change (the key turning on) must also pass h ...
            an, bn = a / self.scale, b / self.scale
            step = (bn - an)[:, self.one_way]
            changed = (step.abs() > 1e-6).any(1)
            idx = torch.nonzero(changed).squeeze(1)
            if len(idx):
                ai, bi = an[idx], bn[idx]
                # the change must also pass with the segment moved by ±change_margin in x and in y: the five
                # segments in one batch (one call of the head instead of five; each row's value is the same)
                if change_margin > 0:
                    shifts = torch.zeros(5, an.shape[1], dtype=an.dtype, device=an.device)
                    for k, (d, sign) in enumerate(((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)), start=1):
                        shifts[k, d] = sign * change_margin / self.scale[d]
                    hs = self._soft_max_change((ai[None] + shifts[:, None]).flatten(0, 1),
                                               (bi[None] + shifts[:, None]).flatten(0, 1), n_points).view(5, -1)
                    h = hs.min(0).values
                else:  # training
                    h = self._soft_max_change(ai, bi, n_points)
                both = torch.stack([logit[idx], h], 1)
                logit = logit.index_copy(0, idx, -torch.logsumexp(-SOFTMIN_SHARPNESS * both, 1) / SOFTMIN_SHARPNESS)
            # ... and a change against the data's direction (dropping the key) never happens
            backwards = (step * self.one_way_sign[self.one_way] < -1e-6).any(1)
            logit = torch.where(backwards, torch.full_like(logit, -30.0), logit)
        return logit

    def _soft_max_change(self, an: Tensor, bn: Tensor, n_points: int) -> Tensor:
        """h for changing moves an → bn (network units): a soft maximum over points p along the segment of
        h(p, bn). The data turn the key on when a step's segment touches the key region, so a change is as good
        as its best point. Measured on door-key seed 0 (dev) with h(a, b) of the two ends instead: 45 of 400 plans
        turned the key on 0.205-0.3 from the region's centre (radius 0.2), C 0.40-0.47, and the head kept
        pick-ups that miss the region about as often as those that touch it at every threshold."""
        w = torch.linspace(0.0, 1.0, n_points, dtype=an.dtype, device=an.device)[None, :, None]
        pts = an[:, None, :2] * (1 - w) + bn[:, None, :2] * w
        end = bn[:, None].expand(-1, n_points, -1)
        h = self.change(torch.cat([pts, an[:, None, 2:].expand(-1, n_points, -1), end], -1)).squeeze(-1)
        return torch.logsumexp(SOFTMIN_SHARPNESS * h, 1) / SOFTMIN_SHARPNESS

    def _soft_min(self, a: Tensor, b: Tensor, n_points: int, offset: float) -> Tensor:
        w = torch.linspace(0.0, 1.0, n_points, dtype=a.dtype, device=a.device)[None, :, None]
        pts = a[:, None] * (1 - w) + b[:, None] * w
        if offset != 0.0:  # bow the path sideways: offset · 4w(1-w) along the segment's normal in x, y
            d = (b - a)[:, :2]
            normal = torch.stack([-d[:, 1], d[:, 0]], 1) / d.norm(dim=1, keepdim=True).clamp_min(1e-12)
            pts = torch.cat([pts[..., :2] + offset * 4 * w * (1 - w) * normal[:, None], pts[..., 2:]], -1)
        # every dimension but x, y is a flag, not a place: a's value on the first half, b's on the second
        first = (w[..., 0] <= 0.5)[..., None]
        pts = torch.cat([pts[..., :2], torch.where(first, a[:, None, 2:], b[:, None, 2:])], -1) / self.scale
        return -torch.logsumexp(-SOFTMIN_SHARPNESS * self.point(pts), 1) / SOFTMIN_SHARPNESS

    @torch.no_grad()
    def probability(self, a: np.ndarray, b: np.ndarray, *, spacing: float = 0.01, margin: float = 0.0,
                    change_margin: float = 0.0, chunk: int = 4096) -> np.ndarray:
        """C(a, b) ∈ (0, 1) for moves a → b (n, obs_dim), with points along each segment at most `spacing`
        apart in x, y (and at least the training number), `margin` and `change_margin` as in `forward`. Batched;
        no gradient."""
        a = torch.as_tensor(np.asarray(a, dtype=np.float32)).reshape(-1, self.obs_dim)
        b = torch.as_tensor(np.asarray(b, dtype=np.float32)).reshape(-1, self.obs_dim)
        out = np.empty(len(a), dtype=np.float64)
        if len(a) == 0:
            return out
        length = (b[:, :2] - a[:, :2]).norm(dim=1)
        n_pts = torch.clamp((length / spacing).ceil().long() + 1, min=8)
        # group segments by their number of points (powers of two) so that each group is one batched call
        bucket = torch.clamp(torch.log2(n_pts.double()).ceil().long(), min=3)
        for k in bucket.unique().tolist():
            idx = torch.nonzero(bucket == k).squeeze(1)
            for s in range(0, len(idx), chunk):
                j = idx[s:s + chunk]
                logit = self(a[j], b[j], 2 ** k, margin=margin, change_margin=change_margin)
                out[j.numpy()] = torch.sigmoid(logit).double().numpy()
        return out


def _one_step_moves(trajectories: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(starts, ends, one-way direction per dimension: +1/-1, 0 for two-way) of the real one-step moves, each taken both ways unless it changes a
    dimension that the data only ever changes in one direction."""
    d = trajectories.shape[-1]
    a = trajectories[:, :-1].reshape(-1, d)
    b = trajectories[:, 1:].reshape(-1, d)
    delta = b - a
    one_way = one_way_dims(trajectories)  # the same rule the routes decoder follows
    one_way[:2] = False  # positions always move both ways
    sign = np.where(one_way, np.where((delta > 0).any(0), 1.0, -1.0), 0.0)
    back = ~(np.abs(delta[:, one_way]) > 0).any(1)
    return np.concatenate([a, b[back]]), np.concatenate([b, a[back]]), sign


def fit_critic(trajectories: np.ndarray, scale: np.ndarray | Tensor, config: CriticConfig | None = None, *,
               seed: int = 0) -> ReachabilityCritic:
    """Train a critic on the one-step moves of `trajectories` (N, T, obs_dim); `scale` (obs_dim,) is the
    per-dimension scale of the networks (CausalInfoGANModel.obs_scale). Seeded; returns it in eval mode."""
    config = config or CriticConfig()
    trajectories = np.asarray(trajectories, dtype=np.float32)
    d = trajectories.shape[-1]
    critic = ReachabilityCritic(d, config, seed=seed)
    a, b, sign = _one_step_moves(trajectories)
    critic.scale.copy_(torch.as_tensor(np.asarray(scale, dtype=np.float32)).reshape(d))
    critic.one_way.copy_(torch.as_tensor(sign != 0))
    critic.one_way_sign.copy_(torch.as_tensor(sign, dtype=torch.float32))
    hop = float(np.quantile(np.linalg.norm((b - a)[:, :2], axis=1), config.hop_quantile))
    critic.hop.fill_(hop)
    critic.low.copy_(torch.as_tensor(trajectories.reshape(-1, d).min(0)))
    critic.high.copy_(torch.as_tensor(trajectories.reshape(-1, d).max(0)))
    if config.iterations == 0:
        return critic.eval()
    A, B = torch.as_tensor(a), torch.as_tensor(b)
    gen = torch.Generator().manual_seed(seed + 23)
    opt = torch.optim.Adam(critic.parameters(), lr=config.lr)
    n = config.batch
    # the rare moves that change a one-way dimension (door-key: ~0.6% of them pick up the key) get a fixed share
    # of every batch, their proposals with them, so that the change head sees hundreds per step instead of a few
    changes = torch.nonzero(((B - A).abs()[:, torch.as_tensor(sign != 0)] > 1e-6).any(1)).squeeze(1)
    n_change = int(round(config.change_share * n)) if len(changes) else 0
    target = torch.cat([torch.ones(n), torch.zeros(n)])
    critic.train()
    t0 = time.perf_counter()
    for it in range(config.iterations):
        if it == math.ceil(2 * config.iterations / 3):
            for group in opt.param_groups:
                group["lr"] = config.lr / 4
        i = torch.randint(len(A), (n,), generator=gen)
        if n_change:
            i[:n_change] = changes[torch.randint(len(changes), (n_change,), generator=gen)]
        j = torch.randint(len(A), (n,), generator=gen)
        o, o_next = A[i], B[i]
        proposal = o + (B[j] - A[j])
        proposal[:, 2:] = o_next[:, 2:]  # flags as the real move's, so flag changes are as frequent in both
        logits = critic(torch.cat([o, o]), torch.cat([o_next, proposal]), config.points)
        loss = F.binary_cross_entropy_with_logits(logits, target)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    critic.train_time_s = time.perf_counter() - t0
    return critic.eval()
