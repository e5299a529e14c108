"""Plans along T's own transitions: a random-walk bridge from the encoded start's code to the goal's.

The paper's plan is the straight line between the two codes. With T(s'|s) = N(s, σ²) (the rope preset fixes σ =
`STEP_SIGMA`, so T is that random walk), the straight line with equal steps is the *most likely* path of T between
the ends — but not a typical one: its steps are a third of a step of T (README, "Nor do real paths run straight"),
while G was trained (its pair discriminator, L_cont) on pairs s, s' ~ T(s), i.e. steps of T's size, and the real
paths' codes move about one step of T per poke. G draws the line's short steps between real codes as a morph of
the whole rope (21% of them replay as one poke, against 99.6% of real steps: `benchmarks/rope_steps.py`).

Here a plan's inner codes are drawn from T conditioned on its ends: the Brownian bridge of the walk, step by step

    s_{t+1} = s_t + (s_goal − s_t) / m + scale · σ · √((m − 1) / m) · ε,    m = steps left, ε ~ N(0, I),

so the last step lands on the goal's code and, with scale = 1, each step has the spread of one step of T (scale 0
is the straight line). K such paths per task are decoded with the encoded noise path, and the one the judge likes
best is kept: the model's own pair discriminator (Σ log D over the transitions: nothing outside the model) or the
causal classifier (its mean one-poke score, the paper's best-of-K judge). No training frame is read at plan time:
the imagined protocol.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from cigan.errors import CiganError

__all__ = ["bridge_codes", "bridge_decode"]


def bridge_codes(s_start: Tensor, s_goal: Tensor, n_frames: int, sigma: float, k: int, *, scale: float = 1.0,
                 generator: torch.Generator | None = None) -> Tensor:
    """(k, n_frames, d) codes: k draws of T's random-walk bridge from `s_start` (d,) to `s_goal` (d,); candidate 0
    is the straight line (the mean path), so the best of K is never worse than the line by the judge's measure.
    Codes stay in the prior's support [-1, 1]."""
    if n_frames < 2:
        raise CiganError(f"a bridge needs n_frames ≥ 2, got {n_frames}")
    if k < 1:
        raise CiganError(f"a bridge needs k ≥ 1 candidates, got {k}")
    if s_start.shape != s_goal.shape or s_start.dim() != 1:
        raise CiganError(f"start and goal codes must both be shaped (d,), got {tuple(s_start.shape)} and "
                         f"{tuple(s_goal.shape)}")
    steps = n_frames - 1
    s = s_start[None].repeat(k, 1)
    out = [s]
    eps = torch.randn(k, steps, s.shape[-1], generator=generator, dtype=s.dtype)
    eps[0] = 0.0
    for t in range(steps):
        m = steps - t
        s = s + (s_goal - s) / m + scale * sigma * ((m - 1) / m) ** 0.5 * eps[:, t]
        s = s.clamp(-1.0, 1.0)
        out.append(s)
    codes = torch.stack(out, 1)
    codes[:, -1] = s_goal  # exact, whatever the clamp did
    return codes


@torch.no_grad()
def bridge_decode(model, s_start: Tensor, s_goal: Tensor, z_path: Tensor, *, k: int = 16, scale: float = 1.0,
                  sigma: float | None = None, judge=None, seed: int = 0) -> tuple[np.ndarray, np.ndarray, float]:
    """(frames (T, 64, 64) float32, codes (T, d), the chosen path's judge score) for one task: the best of `k`
    bridges (`bridge_codes`) decoded by G with the noise path `z_path` (T, noise_dim). `judge`: None — the model's
    pair discriminator, score the mean log σ(D(o_t, o_t+1)); else an object with `trajectory_scores(frames)` (the
    causal classifier), score its mean. `sigma`: T's σ (None: the model's T at the start code, mean over
    dimensions)."""
    G, D = model.generator, model.discriminator
    T = z_path.shape[0]
    if sigma is None:
        sigma = float(torch.exp(0.5 * model.latent.log_var(s_start[None])).mean())
    modes = G.training, D.training
    G.eval()
    D.eval()
    try:
        gen = torch.Generator().manual_seed(seed)
        codes = bridge_codes(s_start, s_goal, T, sigma, k, scale=scale, generator=gen)
        frames = G.decode_path(z_path[None].expand(k, -1, -1), codes)  # (k, T, 64, 64)
        if judge is None:
            a = frames[:, :-1].reshape(-1, 1, *frames.shape[2:])
            b = frames[:, 1:].reshape(-1, 1, *frames.shape[2:])
            score = F.logsigmoid(D(a, b)).view(k, T - 1).mean(1)
        else:
            score = torch.as_tensor(np.asarray(judge.trajectory_scores(frames), np.float64))
        best = int(torch.argmax(score))
        return frames[best].numpy().astype(np.float32), codes[best].numpy(), float(score[best])
    finally:
        G.train(modes[0])
        D.train(modes[1])
