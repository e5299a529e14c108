"""Best frames along the latent line, chosen by the model's own discriminator: a trellis (Viterbi) decode.

The paper decodes a plan's codes with one noise z; since 2026-12-22 ours decodes the straight line between the
encoded ends with the noise path between their encoded noises (`RopeAbstraction.decode_scored`). Its plans fail
the exact check on frames that are not one rope (a median 7 of 10 frames of a failing plan: README, "Resize
convolutions and the encoded noise"), while a fair share of G's frames near the line are one rope. Here every
inner step of the line gets K candidates — the line's own point and K − 1 draws around it (code s + σ_s·ε,
noise z + σ_z·ε'; the ends stay the encoded start and goal) — and the plan is the chain of candidates with the
highest sum of log D(o_t, o_t+1) over its transitions: D is the GAN's discriminator of real transitions
(Causal InfoGAN's pair discriminator, trained to tell real consecutive frames from G's), so the score prefers
transitions that look real, frames and step alike. Nothing outside the model is read: no training frame, no
check (the imagined protocol), and the causal classifier plays no part.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from cigan.errors import CiganError


@torch.no_grad()
def trellis_decode(model, codes: Tensor, z_path: Tensor, *, k: int = 16, sigma_s: float = 0.15,
                   sigma_z: float = 0.5, seed: int = 0, judge=None) -> tuple[np.ndarray, float]:
    """(frames (T, 64, 64) float32, the chain's mean log σ(judge) per transition) for one plan: `codes`
    (T, code_dim) and `z_path` (T, noise_dim), the line and its noise path; `model` a fitted CausalInfoGANModel.
    `judge`: a module scoring pairs (o, o_next) by a logit, or a sequence of them (their log σ summed) — None: the
    model's discriminator; the causal classifier (`cigan.rope.classifier.CausalClassifier`) judges one-poke pairs
    instead, a `cigan.rope.frame_critic.FrameCritic`'s `pair()` each next frame alone."""
    if k < 1:
        raise CiganError(f"the trellis needs k ≥ 1 candidates per step, got {k}")
    T = codes.shape[0]
    if T < 2 or z_path.shape[0] != T:
        raise CiganError(f"codes and noises must both have T ≥ 2 rows, got {tuple(codes.shape)}, {tuple(z_path.shape)}")
    G = model.generator
    judges = [model.discriminator] if judge is None else list(judge) if isinstance(judge, (list, tuple)) else [judge]
    modes = G.training, [j.training for j in judges]
    G.eval()
    for j in judges:
        j.eval()
    try:
        gen = torch.Generator().manual_seed(seed)
        s = codes[None].repeat(k, 1, 1)
        z = z_path[None].repeat(k, 1, 1)
        if k > 1 and T > 2:  # candidate 0 is the line itself; the ends are never moved
            s[1:, 1:-1] += sigma_s * torch.randn(k - 1, T - 2, s.shape[-1], generator=gen)
            z[1:, 1:-1] += sigma_z * torch.randn(k - 1, T - 2, z.shape[-1], generator=gen)
            s.clamp_(-1.0, 1.0)  # the codes' prior U(-1, 1), which G was trained on
        frames = G.decode_path(z, s)  # (k, T, 64, 64)
        x = frames[:, :, None]  # (k, T, 1, 64, 64)
        logp = []  # per transition t: (k, k) log D(candidate i at t, candidate j at t + 1)
        for t in range(T - 1):
            a = x[:, t].repeat_interleave(k, 0)
            b = x[:, t + 1].repeat(k, 1, 1, 1)
            logp.append(sum(F.logsigmoid(j(a, b)) for j in judges).view(k, k))
        # Viterbi from candidate 0 at step 0 to candidate 0 at step T - 1 (the encoded ends): value[j] is the
        # best sum of log D over a chain ending at candidate j of the current step
        value = logp[0][0].clone()
        backs = []  # backs[t - 1][j]: the best candidate of step t before candidate j of step t + 1
        for t in range(1, T - 1):
            cand = value[:, None] + logp[t]
            backs.append(cand.argmax(0))
            value = cand.max(0).values
        total = float(value[0])
        idx = [0] * T
        c = 0
        for t in range(T - 2, 0, -1):
            c = int(backs[t - 1][c])
            idx[t] = c
        out = frames[torch.tensor(idx), torch.arange(T)].numpy().astype(np.float32)
        return out, total / (T - 1)
    finally:
        G.train(modes[0])
        for j, m in zip(judges, modes[1]):
            j.train(m)
