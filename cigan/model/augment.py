"""Differentiable augmentation of D's inputs (DiffAugment, Zhao et al. 2020) for the image networks.

A GAN on a few thousand frames lets D memorise the training set: on the CPU rope model D won within 1,500
iterations (loss_d 0.006-0.01 at 32 px) unless its inputs were blurred by instance noise, and blurred inputs let
G draw blurred ropes (docs/decisions.md). DiffAugment instead transforms every image D sees — real and
generated, in the D step and in the G step — with the same random family, differentiably, so D judges
augmented images and G, whose frames pass through the same transform, still learns to draw unaugmented ones.

The two transforms that keep a rope frame a rope frame: a shift (translation; the vacated border is the
background, -1) and a cutout (a square set to the background). A pair (o, o') is one sample of D: both frames
get the same transform. Color transforms are left out: the frames are background-subtracted masks.

`draws` makes the random parameters from the training generator (after every other draw of an iteration, so
that runs without augmentation draw exactly what they did before); `apply` transforms the pairs.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["draws", "apply"]

BACKGROUND = -1.0


def draws(n: int, size: int, translation: float, cutout: float, gen: torch.Generator) -> dict[str, Tensor]:
    """Parameters for the real and the generated batch of `n` pairs of size × size frames: shifts (2, n, 2) in
    [-k, k] px (k = round(translation · size)) and cutout centres (2, n, 2) in [0, size) px; only the enabled ones."""
    out: dict[str, Tensor] = {}
    k = round(translation * size)
    if k > 0:
        out["shift"] = torch.randint(-k, k + 1, (2, n, 2), generator=gen)
    if round(cutout * size) > 0:
        out["cut"] = torch.randint(0, size, (2, n, 2), generator=gen)
    return out


def _shift(x: Tensor, shift: Tensor, k: int) -> Tensor:
    """x (n, c, H, W) moved by shift (n, 2) = (dx, dy) px, |shift| ≤ k; the border filled with the background.
    One gather over the padded batch (differentiable in x)."""
    n, _, H, W = x.shape
    padded = torch.nn.functional.pad(x, (k, k, k, k), value=BACKGROUND)
    rows = torch.arange(H)[None] + k - shift[:, 1:2]  # (n, H): output row i reads padded row i + k - dy
    cols = torch.arange(W)[None] + k - shift[:, 0:1]
    return padded[torch.arange(n)[:, None, None, None], torch.arange(x.shape[1])[None, :, None, None],
                  rows[:, None, :, None], cols[:, None, None, :]]


def _cutout(x: Tensor, centre: Tensor, side: int) -> Tensor:
    """x (n, c, H, W) with a side × side square around centre (n, 2) = (x, y) px set to the background (clipped
    at the image's edges)."""
    _, _, H, W = x.shape
    lo = centre - side // 2
    ys = torch.arange(H)[None]
    xs = torch.arange(W)[None]
    in_rows = (ys >= lo[:, 1:2]) & (ys < lo[:, 1:2] + side)  # (n, H)
    in_cols = (xs >= lo[:, 0:1]) & (xs < lo[:, 0:1] + side)  # (n, W)
    mask = in_rows[:, None, :, None] & in_cols[:, None, None, :]
    return torch.where(mask, torch.full_like(x, BACKGROUND), x)


def apply(o: Tensor, o_next: Tensor, params: dict[str, Tensor], which: int, translation: float,
          cutout: float) -> tuple[Tensor, Tensor]:
    """The pairs (o, o_next) (n, 1, H, W) as D sees them: batch `which` (0 real, 1 generated) of `params`."""
    if not params:
        return o, o_next
    size = o.shape[-1]
    x = torch.cat([o, o_next], 1)
    if "shift" in params:
        x = _shift(x, params["shift"][which], round(translation * size))
    if "cut" in params:
        x = _cutout(x, params["cut"][which], round(cutout * size))
    return x[:, :1], x[:, 1:]
