"""Coverage fine-tuning of the generator: after the GAN, G learns to cover every part of each state's region.

The imagined protocol plans through G's samples (`cigan.planning.imagined`), so a region G never generates is a
region no plan can cross. A GAN is mode-seeking, and the mutual-information term pulls each state's samples to
where Q is most sure, so a trained G leaves gaps between the states and drops the low-density tunnels
(docs/decisions.md). This phase trains G alone (Q, T and D are frozen, so the abstraction and the data protocol
are unchanged) with implicit maximum likelihood (IMLE, Li & Malik 2018): each real pair (o, o') pulls the nearest
of `samples` pairs generated for its own states G(z, s*(o), s*(o')) towards itself, which covers every real pair
by construction. Its own short loop, like the critic's.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import torch
from torch import Tensor

__all__ = ["CoverageConfig", "fit_coverage"]


@dataclass
class CoverageConfig:
    """The coverage phase (`fit_coverage`)."""

    iterations: int = 400
    """Adam steps on G (0: none, G as the GAN left it)."""
    samples: int = 32
    """Generated candidate pairs per real pair; the nearest is pulled."""
    batch: int = 256
    """Real pairs per step."""
    lr: float = 1e-3
    """Adam learning rate, cosine-annealed to 0 so that the samples settle."""
    balance: float = 1.0
    """Real pairs are drawn with weight (pairs in their cell)^-balance, cells `cell` wide over o's position: 1
    draws every occupied cell equally often, so G covers the support rather than the density; 0 draws them as
    the data has them. Tunnels dev, same GAN: seed 2 75.5% → 99.5% with 1, seed 4 99.75% either way
    (docs/decisions.md#planning-in-imagination)."""
    cell: float = 0.05
    """Cell width for `balance`, in network units."""


def fit_coverage(model, o: Tensor, o_next: Tensor, config: CoverageConfig | None = None, *, seed: int = 0) -> float:
    """Fine-tune `model.generator` on the real pairs (o, o_next) (n, obs_dim), network units. Returns seconds."""
    config = config or CoverageConfig()
    if config.iterations == 0:
        return 0.0
    latent, G = model.latent, model.generator
    with torch.no_grad():  # each real pair's states, as Q labels them (hard codes)
        s_star = torch.cat([latent.posterior_hard(model.posterior(x)) for x in (o, o_next)])
    s, s_next = s_star[:len(o)], s_star[len(o):]
    gen = torch.Generator().manual_seed(seed + 31)
    opt = torch.optim.Adam(G.parameters(), lr=config.lr, betas=(0.5, 0.999))
    n, k = config.batch, config.samples
    weights = _support_weights(o[:, :2], config.cell, config.balance)
    t0 = time.perf_counter()
    G.train()
    for it in range(config.iterations):
        for group in opt.param_groups:
            group["lr"] = config.lr * 0.5 * (1 + math.cos(math.pi * it / config.iterations))
        i = (torch.randint(len(o), (n,), generator=gen) if weights is None
             else torch.multinomial(weights, n, replacement=True, generator=gen))
        c_o, c_next = G(model.noise(n * k, gen), s[i].repeat_interleave(k, 0), s_next[i].repeat_interleave(k, 0))
        real = torch.cat([o[i], o_next[i]], 1).repeat_interleave(k, 0)
        dist = (torch.cat([c_o, c_next], 1) - real).norm(dim=1).view(n, k)
        loss = dist.min(1).values.mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    G.eval()
    return time.perf_counter() - t0


def _support_weights(position: Tensor, cell: float, balance: float) -> Tensor | None:
    """Sampling weights (n,) ∝ (points in the same cell)^-balance; None for balance 0 (uniform draws)."""
    if balance == 0:
        return None
    cells = torch.floor(position / cell).long()
    _, inverse, counts = torch.unique(cells, dim=0, return_inverse=True, return_counts=True)
    return counts[inverse].double().pow(-balance)
