"""A learned frame refiner R for G's rope frames: plans decode as R(G(z, s)).

Why: the tracked check fails most imagined plans on a frame that is not one rope (a dotted haze, gaps, a thin or
fading rope), and G's redraw of a real start or goal is often more than one poke from it. R is a small U-Net trained,
after the GAN and its encoder, to map G's redraw of each training frame (at the encoder's code, with the code
jittered so that R also sees G's frames between codes) back to that frame. So R learns what G gets wrong about a
rope, from training frames only; at plan time it reads nothing but G's frame — the imagined protocol holds: every
frame of a plan is the model's, no training frame is read.

What it cannot do: make a plan's consecutive frames one poke apart if G's are not, or invent the right rope where
G's frame is ambiguous (an L1 regression then draws the median, a faint rope the gate rejects).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from safetensors.torch import load as st_load
from safetensors.torch import save as st_save
from torch import Tensor, nn

from cigan.errors import CiganError
from cigan.io import json_bytes, write_atomic
from cigan.model.dcgan import as_images

SPEC_FILE, WEIGHTS_FILE = "refiner.json", "refiner.safetensors"
LOSSES = ("l1", "balanced")
ROPE_LEVEL = -0.5
"""A target pixel above this (frames in [-1, 1], background -1) is rope, for the "balanced" loss."""


def _block(c_in: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(c_in, c_out, 3, 1, 1), nn.BatchNorm2d(c_out), nn.LeakyReLU(0.2),
                         nn.Conv2d(c_out, c_out, 3, 1, 1), nn.BatchNorm2d(c_out), nn.LeakyReLU(0.2))


class FrameRefiner(nn.Module):
    """(n, 1, 64, 64) → (n, 1, 64, 64) in [-1, 1] (the frames' range): a three-level U-Net (widths w, 2w, 4w, 8w at
    64, 32, 16, 8 px) predicting a correction of its input (artanh of the input plus a residual, through tanh), so
    an untrained R is the identity."""

    def __init__(self, width: int = 16) -> None:
        super().__init__()
        self.width = width
        w = width
        self.down = nn.ModuleList([_block(1, w), _block(w, 2 * w), _block(2 * w, 4 * w), _block(4 * w, 8 * w)])
        self.up = nn.ModuleList([_block(8 * w + 4 * w, 4 * w), _block(4 * w + 2 * w, 2 * w), _block(2 * w + w, w)])
        self.out = nn.Conv2d(w, 1, 1)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, x: Tensor) -> Tensor:
        x = as_images(x, "frames")
        skips, h = [], x
        for i, block in enumerate(self.down):
            h = block(h if i == 0 else F.avg_pool2d(h, 2))
            skips.append(h)
        for block, skip in zip(self.up, reversed(skips[:-1])):
            h = block(torch.cat([F.interpolate(h, scale_factor=2, mode="nearest"), skip], 1))
        return torch.tanh(torch.atanh(x.clamp(-0.999, 0.999)) + self.out(h))

    @torch.no_grad()
    def refine(self, frames: Tensor, chunk: int = 256) -> Tensor:
        """R of frames (..., 64, 64) in eval mode, same shape."""
        was = self.training
        self.eval()
        try:
            flat = frames.reshape(-1, 1, *frames.shape[-2:])
            out = torch.cat([self(flat[i:i + chunk]) for i in range(0, len(flat), chunk)])
        finally:
            self.train(was)
        return out.reshape(frames.shape)

    def save(self, directory: str | Path, meta: dict | None = None) -> Path:
        """refiner.json (the width, plus `meta`) and refiner.safetensors in `directory`; the JSON is encoded before
        anything is written, so bad metadata leaves no half-written folder."""
        d = Path(directory)
        try:
            spec = json_bytes({"width": self.width, **(meta or {})})
        except (TypeError, ValueError) as e:
            raise CiganError(f"{d / SPEC_FILE}: metadata is not JSON ({e})") from None
        d.mkdir(parents=True, exist_ok=True)
        write_atomic(d / WEIGHTS_FILE, st_save({k: v.detach().contiguous() for k, v in self.state_dict().items()}))
        write_atomic(d / SPEC_FILE, spec)
        return d

    @classmethod
    def load(cls, directory: str | Path) -> "FrameRefiner":
        d = Path(directory)
        for f in (SPEC_FILE, WEIGHTS_FILE):
            if not (d / f).is_file():
                raise CiganError(f"{d / f}: not found (a refiner folder has {SPEC_FILE} and {WEIGHTS_FILE}; "
                                 f"benchmarks/rope_refiner.py writes one)")
        try:
            spec = json.loads((d / SPEC_FILE).read_text())
            r = cls(int(spec["width"]))
            r.load_state_dict(st_load((d / WEIGHTS_FILE).read_bytes()))
        except Exception as e:  # bad JSON, a wrong width, or a corrupted safetensors file (its own error type)
            raise CiganError(f"{d}: not a frame refiner ({type(e).__name__}: {e})") from None
        return r.eval()


def train_refiner(generator_frames, codes: dict[str, Tensor], frames: np.ndarray | Tensor, *, iterations: int = 2000,
                  batch: int = 32, lr: float = 1e-3, width: int = 16, code_jitter: float = 0.05,
                  noise_jitter: float = 0.2, loss: str = "l1", seed: int = 0, progress: bool = False
                  ) -> tuple[FrameRefiner, dict[str, list[float]]]:
    """Train R on (G's frame at a training frame's code, jittered; the training frame), by `loss`: "l1" (pixel
    L1) or "balanced" (the mean L1 over the target's rope pixels plus the mean over its background, halved: the
    rope is ~6% of a frame, and under plain L1 R learned to erase the rope wherever G's is uncertain — measured in
    README "A learned frame refiner").

    generator_frames: (s (n, d), z (n, noise)) → G's frames (n, 1, 64, 64), no gradient needed; codes: the
    encoder's {"s", "z"} of `frames` (n, 64, 64). Jitter: N(0, code_jitter) on s (clamped to the prior's box) and
    N(0, noise_jitter) on z, so that R sees G's frames near the codes, not only at them."""
    if loss not in LOSSES:
        raise CiganError(f"train_refiner: loss must be one of {', '.join(LOSSES)}, got {loss!r}")
    x = as_images(torch.as_tensor(np.asarray(frames, dtype=np.float32)), "frames")
    s_all, z_all = codes["s"].float(), codes["z"].float()
    if len(s_all) != len(x) or len(z_all) != len(x):
        raise CiganError(f"train_refiner: {len(x)} frames but {len(s_all)} codes and {len(z_all)} noises")
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed + 1)
    r = FrameRefiner(width)
    opt = torch.optim.Adam(r.parameters(), lr=lr, betas=(0.5, 0.999))
    hist: dict[str, list[float]] = {"iteration": [], "loss_l1": [], "loss_l1_identity": []}
    r.train()
    for it in range(iterations):
        idx = torch.randint(len(x), (batch,), generator=gen)
        s = (s_all[idx] + code_jitter * torch.randn(s_all[idx].shape, generator=gen)).clamp(-1, 1)
        z = z_all[idx] + noise_jitter * torch.randn(z_all[idx].shape, generator=gen)
        with torch.no_grad():
            g = generator_frames(s, z)
        err = (r(g) - x[idx]).abs()
        if loss == "l1":
            value = err.mean()
        else:
            rope = (x[idx] > ROPE_LEVEL).float()
            value = 0.5 * ((err * rope).sum() / rope.sum().clamp_min(1) + (err * (1 - rope)).sum()
                           / (1 - rope).sum().clamp_min(1))
        opt.zero_grad(set_to_none=True)
        value.backward()
        opt.step()
        if (it + 1) % 50 == 0 or it + 1 == iterations:
            hist["iteration"].append(it + 1)
            hist["loss_l1"].append(float(err.detach().mean()))
            hist["loss_l1_identity"].append(float(F.l1_loss(g, x[idx])))
            if progress:
                print(f"refiner {it + 1}/{iterations}: L1 {hist['loss_l1'][-1]:.4f} (G alone "
                      f"{hist['loss_l1_identity'][-1]:.4f})", flush=True)
    r.eval()
    return r, hist
