"""Even steps in the frames, not in the codes: a plan's path re-timed by how much G's drawing changes along it.

The straight line takes equal steps in code space, but G's rope does not change evenly along it: on the 57 rope
tasks (w = 32 / code-24 recipe, seed 2) the largest step of a plan's recovered rope states is a median 2.2× the
plan's median step (`benchmarks/rope_steps.py`), so much of a plan's change falls in one or two steps, which can
then fail the check as "not one poke" or "jump". Here the path is decoded densely (`dense` points
per step, codes and noises piecewise linear between the path's own points), the change of G's frames measured
along it — the distance between consecutive frames blurred by a Gaussian of `blur` px, so that a rope moved by a
few pixels counts by how far it moved rather than saturating once it no longer overlaps itself — and the path's
points moved to equal shares of that change. The ends stay where they are and the path stays the same curve in
(s, z); only where its frames fall along it changes. Only G's frames are read (the imagined protocol).

Measured on that seed (README, "Re-timing the line"): the steps even out (largest / median 2.2 → 1.9, a third as
many jumps) but the plans pass as often (21.1% both ways): a step of a poke's size is still a morph of the whole
rope. An option (`RopeAbstraction(spacing="image")`), off by default.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

from cigan.errors import CiganError


def _blur_kernel(blur: float) -> Tensor:
    r = max(1, math.ceil(3 * blur))
    x = torch.arange(-r, r + 1, dtype=torch.float32)
    k = torch.exp(-0.5 * (x / blur) ** 2)
    return k / k.sum()


def blurred(frames: Tensor, blur: float) -> Tensor:
    """Brightness of frames (N, 64, 64) in [-1, 1], in [0, 1], blurred by a separable Gaussian of std `blur` px
    (N, 64, 64)."""
    k = _blur_kernel(blur)
    x = ((frames + 1.0) / 2.0)[:, None]
    r = len(k) // 2
    x = F.conv2d(F.pad(x, (r, r, r, r), mode="replicate"), k.view(1, 1, 1, -1))
    x = F.conv2d(x, k.view(1, 1, -1, 1))
    return x[:, 0]


def densify(path: Tensor, dense: int) -> Tensor:
    """(B, (T-1)·dense + 1, D): `dense` points per step of paths (B, T, D), piecewise linear, the path's own points
    kept at every `dense`-th row."""
    b, t, d = path.shape
    w = torch.arange(dense, dtype=path.dtype) / dense  # (dense,)
    seg = path[:, :-1, None] * (1 - w)[:, None] + path[:, 1:, None] * w[:, None]  # (B, T-1, dense, D)
    return torch.cat([seg.reshape(b, (t - 1) * dense, d), path[:, -1:]], dim=1)


@torch.no_grad()
def even_image_steps(draw, codes: Tensor, z: Tensor, *, dense: int = 8, blur: float = 2.0
                     ) -> tuple[Tensor, Tensor, Tensor]:
    """(codes (B, T, code_dim), noises (B, T, noise_dim), the drawn change per dense step (B, (T-1)·dense)):
    paths re-timed so that each of their T - 1 steps carries an equal share of the change of the frames drawn
    along them. `draw(z, codes)` → frames (B, T', 64, 64) for noises and codes (B, T', ·) (G's decode_path, then
    the model's finish). The re-timed points lie on the same piecewise-linear path; a path along which nothing
    changes is returned as it was."""
    if codes.dim() != 3 or z.dim() != 3 or codes.shape[:2] != z.shape[:2] or codes.shape[1] < 2:
        raise CiganError(f"codes and noises must be shaped (B, T ≥ 2, ·) alike, got {tuple(codes.shape)} and "
                         f"{tuple(z.shape)}")
    if dense < 1 or blur <= 0:
        raise CiganError(f"dense must be ≥ 1 and blur > 0, got {dense} and {blur}")
    b, t, _ = codes.shape
    dc, dz = densify(codes, dense), densify(z, dense)
    n = dc.shape[1]
    frames = blurred(draw(dz, dc).reshape(b * n, 64, 64), blur).reshape(b, n, -1)
    change = (frames[:, 1:] - frames[:, :-1]).norm(dim=-1)  # (B, n-1)
    cum = torch.cat([torch.zeros(b, 1, dtype=torch.float64), change.double().cumsum(1)], dim=1)  # (B, n)
    target = cum[:, -1:] * torch.linspace(0.0, 1.0, t, dtype=torch.float64)  # (B, T) equal shares
    lo = (torch.searchsorted(cum.contiguous(), target.contiguous(), right=True) - 1).clamp(0, n - 2)
    c0, c1 = cum.gather(1, lo), cum.gather(1, lo + 1)
    w = torch.where(c1 > c0, (target - c0) / (c1 - c0).clamp_min(1e-300), torch.zeros_like(target)).clamp(0, 1)
    u = lo.double() + w  # fractional dense index of each re-timed point
    u[cum[:, -1] <= 0] = torch.arange(t, dtype=torch.float64) * dense  # nothing changes: the path as it was
    u[:, 0], u[:, -1] = 0.0, n - 1.0  # the ends exactly
    lo = u.floor().long().clamp(0, n - 2)
    w = (u - lo.double()).to(codes.dtype)[..., None]

    def at(p: Tensor) -> Tensor:
        idx = lo[..., None].expand(-1, -1, p.shape[-1])
        return p.gather(1, idx) * (1 - w) + p.gather(1, idx + 1) * w

    return at(dc), at(dz), change
