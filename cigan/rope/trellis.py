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

Other judges of pairs: the causal classifier (one-poke pairs) or a frame critic. A cost of single frames can be
added (`frame_cost`): `cigan.rope.gate_score.GateScore`, the exact check's gate as an excess over its thresholds,
which makes the chain first keep frames the gate takes for one rope — and reads the check's reference frames, so
plans chosen that way are not in the imagined protocol (their results say so). With the task's start and goal
images (`end_images`) the ends get candidates too, chosen by their pixel distance to those images.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from cigan.errors import CiganError


@torch.no_grad()
def trellis_decode(model, codes: Tensor, z_path: Tensor, *, k: int = 16, sigma_s: float = 0.15,
                   sigma_z: float = 0.5, seed: int = 0, judge=None, frame_cost=None, cost_weight: float = 100.0,
                   end_images: np.ndarray | None = None, end_sigma_s: float = 0.05, end_sigma_z: float = 0.2,
                   end_weight: float = 20.0, log_floor: float | None = None) -> tuple[np.ndarray, float]:
    """(frames (T, 64, 64) float32, the chain's mean log σ(judge) per transition) for one plan: `codes`
    (T, code_dim) and `z_path` (T, noise_dim), the line and its noise path; `model` a fitted CausalInfoGANModel.
    `judge`: a module scoring pairs (o, o_next) by a logit, or a sequence of them (their log σ summed) — None: the
    model's discriminator; the causal classifier (`cigan.rope.classifier.CausalClassifier`) judges one-poke pairs
    instead, a `cigan.rope.frame_critic.FrameCritic`'s `pair()` each next frame alone.

    `frame_cost`: a callable (N, 64, 64) frames → (N,) costs ≥ 0 of single frames (`cigan.rope.gate_score.GateScore`:
    the gate's excess), subtracted × `cost_weight` from a chain's score (a weight above the judge's range makes the
    chain first minimise the frames' cost). `end_images` (2, 64, 64), the task's start and goal images: the ends get
    candidates too (spread `end_sigma_s` / `end_sigma_z` around the encoded ends, candidate 0 the encoded end itself),
    each costing `end_weight` × its pixel RMSE to its image besides `frame_cost`; without it the ends stay the
    encoded start and goal. `log_floor`: the judge's log σ per transition is clamped from below (None: not), so that
    one pair the judge finds absurd does not outweigh everything else."""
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
        if k > 1 and T > 2:  # candidate 0 is the line itself; the ends are never moved here
            s[1:, 1:-1] += sigma_s * torch.randn(k - 1, T - 2, s.shape[-1], generator=gen)
            z[1:, 1:-1] += sigma_z * torch.randn(k - 1, T - 2, z.shape[-1], generator=gen)
        if k > 1 and end_images is not None:  # drawn after the inner steps': the inner candidates stay as without
            ends = [0, T - 1]
            s[1:, ends] += end_sigma_s * torch.randn(k - 1, 2, s.shape[-1], generator=gen)
            z[1:, ends] += end_sigma_z * torch.randn(k - 1, 2, z.shape[-1], generator=gen)
        s.clamp_(-1.0, 1.0)  # the codes' prior U(-1, 1), which G was trained on
        frames = G.decode_path(z, s)  # (k, T, 64, 64)
        if end_images is not None and np.shape(end_images) != (2, *frames.shape[2:]):
            raise CiganError(f"end_images must be the start and goal images (2, {frames.shape[2]}, "
                             f"{frames.shape[3]}), got shape {np.shape(end_images)}")
        x = frames[:, :, None]  # (k, T, 1, 64, 64)
        logp = []  # per transition t: (k, k) log D(candidate i at t, candidate j at t + 1)
        for t in range(T - 1):
            a = x[:, t].repeat_interleave(k, 0)
            b = x[:, t + 1].repeat(k, 1, 1, 1)
            lp = sum(F.logsigmoid(j(a, b)) for j in judges).view(k, k)
            logp.append(lp if log_floor is None else lp.clamp_min(log_floor))
        # node costs (T, k): the frames' own cost, the ends' distance to their images, or the ends pinned
        cost = torch.zeros(T, k, dtype=torch.float64)
        if frame_cost is not None:
            # pinned ends are one frame k times over and cost every chain the same: only free steps are scored
            rows = slice(0, T) if end_images is not None else slice(1, T - 1)
            free = frames[:, rows].transpose(0, 1)  # (steps, k, 64, 64), step-major
            if free.shape[0]:
                with torch.enable_grad():  # the gate's fits run their own optimiser
                    fc = frame_cost(free.reshape(-1, *frames.shape[2:]).numpy())
                cost[rows] += cost_weight * torch.from_numpy(np.asarray(fc, np.float64).reshape(free.shape[:2]))
        if end_images is None:
            cost[[0, -1], 1:] = float("inf")
        else:
            im = torch.as_tensor(np.asarray(end_images, np.float32))
            for row, img in ((0, im[0]), (T - 1, im[1])):
                cost[row] += end_weight * ((frames[:, row] - img) ** 2).mean((1, 2)).sqrt().double()
        # Viterbi: value[j] is the best score of a chain ending at candidate j of the current step
        value = -cost[0]
        backs = []  # backs[t - 1][j]: the best candidate of step t - 1 before candidate j of step t
        for t in range(1, T):
            cand = value[:, None] + logp[t - 1].double() - cost[t][None]
            backs.append(cand.argmax(0))
            value = cand.max(0).values
        c = int(value.argmax())
        idx = [0] * T
        idx[-1] = c
        for t in range(T - 1, 0, -1):
            c = int(backs[t - 1][c])
            idx[t - 1] = c
        sel = torch.tensor(idx)
        judge_sum = float(sum(logp[t][idx[t], idx[t + 1]] for t in range(T - 1)))
        out = frames[sel, torch.arange(T)].numpy().astype(np.float32)
        return out, judge_sum / (T - 1)
    finally:
        G.train(modes[0])
        for j, m in zip(judges, modes[1]):
            j.train(m)
