"""A learned judge of single frames — real rope image or G's — trained after the GAN, for the trellis decode.

The exact check fails Causal InfoGAN's plans on frames that are not one rope (README, "Rope"); neither the GAN's
own discriminator (in equilibrium with G at the end of training, and a judge of pairs) nor the causal classifier (a
judge of one-poke steps, fooled by generated frames) picks out the frames that are (`cigan.rope.trellis`: both
measured). This critic is trained to convergence on the model's training frames against G's frames with G frozen
(codes from the prior, noise N(0, 1)), so it learns what still tells G's frames from real ones — the artefacts the
check rejects, if it can see them. It is part of the fitted model (trained on the training data); at plan time it
reads nothing but the frames it scores (the imagined protocol).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cigan.model.dcgan import DCGANPosterior


class FrameCritic(nn.Module):
    """logit(frame is real) for frames (n, 64, 64) or (n, 1, 64, 64); the DCGAN trunk of Q with one output."""

    def __init__(self, width: int = 16) -> None:
        super().__init__()
        self.net = DCGANPosterior(1, width)

    def forward(self, o: Tensor) -> Tensor:
        return self.net(o).flatten()

    def pair(self) -> "PairOfFrames":
        """The critic as a judge of pairs (o, o_next) for `trellis_decode`: the score of o_next."""
        return PairOfFrames(self)


class PairOfFrames(nn.Module):
    def __init__(self, critic: FrameCritic) -> None:
        super().__init__()
        self.critic = critic

    def forward(self, o: Tensor, o_next: Tensor) -> Tensor:
        return self.critic(o_next)


def train_frame_critic(model, frames: np.ndarray, *, iterations: int = 600, batch: int = 64, lr: float = 2e-4,
                       width: int = 16, seed: int = 0) -> tuple[FrameCritic, dict]:
    """Train a `FrameCritic` on real `frames` (n, 64, 64) in [-1, 1] against G's frames of `model` (a fitted
    CausalInfoGANModel, frozen, eval mode). Returns (critic in eval mode, history with the last 50 steps'
    accuracy on real and on G's frames)."""
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed + 1)
    real = torch.as_tensor(np.asarray(frames, np.float32))
    critic = FrameCritic(width)
    opt = torch.optim.Adam(critic.parameters(), lr=lr, betas=(0.5, 0.999))
    G = model.generator
    was = G.training
    G.eval()
    acc_real, acc_fake = [], []
    try:
        for _ in range(iterations):
            with torch.no_grad():
                s = model.latent.sample_prior(batch, gen)
                z = model.noise(batch, gen)
                fake = G.first(z, s, s)[:, 0]
            x = real[torch.randint(len(real), (batch,), generator=gen)]
            lr_, lf = critic(x), critic(fake)
            loss = F.binary_cross_entropy_with_logits(lr_, torch.ones_like(lr_)) + \
                F.binary_cross_entropy_with_logits(lf, torch.zeros_like(lf))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            acc_real.append(float((lr_ > 0).float().mean()))
            acc_fake.append(float((lf < 0).float().mean()))
    finally:
        G.train(was)
    critic.eval()
    return critic, {"iterations": iterations, "accuracy_real_last50": float(np.mean(acc_real[-50:])),
                    "accuracy_fake_last50": float(np.mean(acc_fake[-50:]))}
