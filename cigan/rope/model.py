"""Causal InfoGAN (and the InfoGAN / DCGAN baselines) on 64×64 rope images (paper §6.2, Appendix B.2).

* `rope_config(variant, **overrides)`: the preset — DCGAN networks, continuous 7-d code, noise 2 (released code).
* `train_rope(data, config)`: builds the model and runs the project's ONE training loop (`fit_pairs`) on the
  one-poke pairs of a `RopeData` (moved only), logging σ of T and a mode-collapse check.
* `latent_search(...)`: the paper's encoder — restarts × Adam steps on (s, z) minimising the pixel error of G's
  output, all restarts of all images in one batch.
* `RopeEncoder` / `train_encoder(...)`: an amortised encoder (ours) so that a click is answered in milliseconds
  on a CPU: a conv net E(o) → (s, z) trained on generated (o, s, z) AND on real frames through the frozen G
  (a pixel loss — amortised latent search). "hybrid" encoding refines E's answer with a few search steps.
* `RopeAbstraction`: fit / encode / plan / decode as every method of the project. plan = linear interpolation of
  the codes in `n_frames` frames; decode = G with one z per plan, the best of K z by a causal classifier.

The transition variance is a deliberate choice, not learned: see `STEP_SIGMA`.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict
from pathlib import Path
from typing import Callable, Protocol, Sequence

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cigan.errors import CiganError
from cigan.model import checkpoint
from cigan.model.config import VARIANTS, TrainConfig
from cigan.model.dcgan import as_images, conv_trunk, init_dcgan
from cigan.model.model import CausalInfoGANModel
from cigan.model.train import fit_pairs
from cigan.rope.retime import even_image_steps

__all__ = ["STEP_SIGMA", "rope_config", "train_rope", "frame_diversity", "transition_sigma", "RopePairs",
           "latent_search", "RopeEncoder", "train_encoder", "RopeAbstraction", "ENCODERS", "NOISES", "SPACINGS",
           "noise_path", "clear_haze", "DOMAIN"]

DOMAIN = "rope"
ENCODERS = ("search", "amortised", "hybrid")
NOISES = ("sampled", "encoded")
"""How a plan's noise z is chosen: "sampled" — one z for the whole plan, the best of K noise samples by the causal
classifier (the paper); "encoded" — a path in z from the encoded start's noise to the encoded goal's
(`noise_path`), so that the plan's first and last frames are G's reconstructions of the real start and goal."""
SPACINGS = ("code", "image")
"""Where a plan's frames fall along its path: "code" — equal steps in code space (the paper); "image" — equal
shares of the change G draws along it (`cigan.rope.retime`)."""

STEP_SIGMA = 0.1
"""σ of one poke in the code space, per dimension, FIXED (log σ² = min_log_var = max_log_var). Why: the prior is
U(-1, 1)⁷ (per-dimension std 0.58, mean distance between two random codes ≈ 2.2); a poke moves the rope a
median 4 px of its ≈ 51 px (shared/notes/rope-experiment.md), and a run of 30 pokes changes it substantially.
σ = 0.1 makes one poke ≈ 0.1·√7 ≈ 0.26 in code space, ≈ 1/8 of the distance between two random ropes, so a
10-frame interpolation between distant codes takes steps of about one poke. A learned σ is worse both ways: the
released loss (0.1·Σσ⁴ against the entropy in the bound) settles at σ ≈ 0.45–0.7 (no locality), and without the
entropy term it collapses to σ ≈ 0.003 (s' ≈ s). Bound it instead with rope_config(min_log_var=..., max_log_var=...)
to let T learn inside a range."""


def rope_config(variant: str = "causal", **overrides) -> TrainConfig:
    """The rope training preset (`TrainConfig`); any field may be overridden. Sources per field:

    network "dcgan", width 16 (the paper: 64; 16 trains on 2 CPU cores, ≈ 0.3 s / iteration); latent continuous,
    code_dim 7 (paper), noise_dim 2 (released code; the paper says 4); transition_hidden 64 (released code);
    lr 2e-4 for D and for G+Q+T, β1 0.5 (paper / DCGAN); batch 64 (released: 100; 64 is cheaper on a CPU);
    mi_weight 0.1, cont_weight 0.1 with the released squared form Σσ⁴ (a constant while σ is fixed);
    log σ² fixed at 2·log STEP_SIGMA; self_consistency_weight 0 (the released code has none, and with σ fixed
    it would train nothing); log every 50 iterations.

    Ours, each measured on 300 runs at w = 16 on a shared CPU (train_rope also starts G at the data's brightness,
    `DCGANGenerator.init_output_bias`): image_generator "frame" (see TrainConfig.image_generator); instance noise
    0.3 on D's inputs, annealed to 0 — without it the Causal InfoGAN's D won at once (loss_d 0.006 and sample
    diversity 0.23 of the real frames' at 500 iterations, < 0.001 and 0.22 at 1,500), with it loss_d 0.16 and
    diversity 0.70 at 500 (label smoothing to 0.9 instead: diversity 0.50). Causal InfoGAN and InfoGAN: the
    coverage term at weight 0.3 with one z (`TrainConfig.coverage_weight`: G reconstructs each real frame at Q's
    code of it), which ties G's range to the real ropes — a generated start within one poke of the real one for 64%
    of held-out frames against 34% without, the worst frame of a plan at a median residual of 0.257 against 0.523
    (docs/decisions.md "Rope: the judge and imagined plans"); +22% time per iteration.

    Since 2026-12-22 (docs/decisions.md "Rope: resize convolutions and the encoded noise"): g_upsample "resize"
    (G without stride-2 transposed convolutions, whose dotted background pattern kept every earlier generated frame
    off the rope check's gate), image_output "clamped", 1,500 iterations with the noise annealed over the first
    1,125 (the earlier preset: transposed convolutions, tanh, 4,000 iterations with the noise over 3,000). Causal
    InfoGAN, seeds 0 / 1: 18% / 6% of prior samples one rope against 0% for the earlier preset (real frames
    through the same fit: 81%), 5% / 2% of the 57 tasks' plans pass the exact check against 0%; 1.35 s /
    iteration with one other job on the 2 cores (34 minutes), 2.38 s with three.

    Measured and left out of the preset (docs/decisions.md "Imagined plans: a weight average of G, ..." and
    "Imagined plans: DiffAugment, ..."): g_ema 0.999 (over 1,500 iterations its average still holds the early
    weights: 0% of samples one rope against the last weights' 18%), net_resolution 32 (worse on every number),
    augment_translation / augment_cutout (DiffAugment: a D blind to shifts stops tying the rope's position to the
    code)."""
    if variant not in VARIANTS:
        raise CiganError(f"variant must be one of {', '.join(VARIANTS)}, got {variant!r}")
    log_var = 2.0 * math.log(STEP_SIGMA)
    base = dict(variant=variant, network="dcgan", width=16, latent="continuous", code_dim=7, noise_dim=2,
                transition_hidden=64, lr_g=2e-4, lr_d=2e-4, beta1=0.5, batch=64, mi_weight=0.1, cont_weight=0.1,
                cont_squared=True, min_log_var=log_var, max_log_var=log_var, self_consistency_weight=0.0,
                real_mi_weight=0.0, temperature_final=None, instance_noise=0.3,
                instance_noise_iterations=1125, iterations=1500, log_every=50, num_threads=1,
                coverage_weight=0.3 if variant != "gan" else 0.0, coverage_samples=1, g_upsample="resize",
                image_output="clamped")
    base.update(overrides)
    return TrainConfig(**base).validate()


# ---------------------------------------------------------------------------------------------- training
class RopeData(Protocol):  # the contract of cigan.rope.dataset.RopeData that this module uses
    frames: np.ndarray
    run: np.ndarray

    def pairs(self, k: int = 1, *, moved_only: bool = False) -> np.ndarray: ...


def _frames_tensor(frames: np.ndarray | Tensor) -> Tensor:
    x = torch.as_tensor(np.asarray(frames, dtype=np.float32))
    return as_images(x, "frames")


class RopePairs:
    """sample(idx, gen) → (o, o') (n, 1, 64, 64): the real pairs `pairs[idx]` of `frames` (for `fit_pairs`)."""

    def __init__(self, frames: np.ndarray, pairs: np.ndarray) -> None:
        self.frames = _frames_tensor(frames)
        pairs = np.asarray(pairs)
        if pairs.ndim != 2 or pairs.shape[1] != 2 or len(pairs) == 0:
            raise CiganError(f"pairs must be a non-empty (P, 2) index array, got shape {pairs.shape}")
        if pairs.min() < 0 or pairs.max() >= len(self.frames):
            raise CiganError(f"pair indices must lie in [0, {len(self.frames)}), got [{pairs.min()}, {pairs.max()}]")
        self.pairs = torch.as_tensor(pairs, dtype=torch.long)

    def __len__(self) -> int:
        return len(self.pairs)

    def __call__(self, idx: Tensor, gen: torch.Generator | None = None) -> tuple[Tensor, Tensor]:
        p = self.pairs[idx]
        return self.frames[p[:, 0]], self.frames[p[:, 1]]


def frame_diversity(frames: Tensor | np.ndarray) -> float:
    """Mean pairwise RMSE between the frames (n ≥ 2): ≈ 0 for a mode-collapsed generator."""
    x = _frames_tensor(frames).flatten(1).double()
    if len(x) < 2:
        raise CiganError("frame_diversity needs at least two frames")
    d2 = torch.cdist(x, x).pow(2) / x.shape[1]
    n = len(x)
    return float(d2.clamp_min(0).sqrt().sum() / (n * (n - 1)))


@torch.no_grad()
def transition_sigma(model: CausalInfoGANModel, n: int = 256) -> float:
    """Mean per-dimension σ of T(s'|s) over prior samples (0 for the variants without T)."""
    if model.config.variant != "causal":
        return 0.0
    s = model.latent.sample_prior(n, torch.Generator().manual_seed(0))
    return float(torch.exp(0.5 * model.latent.log_var(s)).mean())


@torch.no_grad()
def _diversity_of_samples(model: CausalInfoGANModel, n: int = 64) -> float:
    gen = torch.Generator().manual_seed(1234)
    s, s_next = model.sample_codes(n, 1.0, gen)
    o, _ = model.generator(model.noise(n, gen), s, s_next)
    return frame_diversity(o)


def train_rope(data: RopeData, config: TrainConfig | None = None, *, log_dir: str | Path | None = None,
               progress: bool = True, callback: Callable | None = None) -> CausalInfoGANModel:
    """Train on the one-poke pairs of `data` (`data.pairs(1, moved_only=True)`) with `fit_pairs`. Seeded by
    config.seed. Besides the losses, model.history gets, every log_every iterations: "sigma" (T's mean σ),
    "diversity" (mean pairwise RMSE of 64 generated frames) and "diversity_ratio" (that over the diversity of
    real frames; ≪ 1, e.g. < 0.3, means mode collapse) — also passed to `callback(model, it, losses)` in losses."""
    config = (config or rope_config()).validate()
    if config.network != "dcgan":
        raise CiganError(f"the rope images need network='dcgan', got {config.network!r}")
    pairs = np.asarray(data.pairs(1, moved_only=True))
    sampler = RopePairs(data.frames, pairs)
    rng = np.random.default_rng(config.seed)
    pick = rng.choice(len(sampler.frames), size=min(256, len(sampler.frames)), replace=False)
    real_div = frame_diversity(sampler.frames[torch.as_tensor(pick)]) if len(pick) >= 2 else float("nan")

    torch.manual_seed(config.seed)
    model = CausalInfoGANModel(config, domain_name=DOMAIN, obs_dim=64 * 64)
    model.generator.init_output_bias(float(sampler.frames.mean()))  # see DCGANGenerator.init_output_bias
    writer = None
    if log_dir is not None:
        from torch.utils.tensorboard import SummaryWriter
        writer = SummaryWriter(str(Path(log_dir) / "rope"))

    def hook(m: CausalInfoGANModel, it: int, losses: dict[str, float]):
        extra = {"sigma": transition_sigma(m), "diversity": _diversity_of_samples(m)}
        extra["diversity_ratio"] = extra["diversity"] / real_div if real_div > 0 else float("nan")
        for k, v in extra.items():
            m.history.setdefault(k, []).append(v)
            if writer is not None:
                writer.add_scalar(f"rope/{k}", v, it)
        m.history["real_diversity"] = [real_div]
        if callback is not None:
            return callback(m, it, {**losses, **extra})
        return None

    # channels-last convolutions: one rope iteration 0.83 → 0.62 s on one thread, no change on two (the difference
    # of 10- and 50-iteration runs, 2026-12-20, an ad-hoc script); the trained weights go back to the standard
    # layout (safetensors stores contiguous tensors)
    model.to(memory_format=torch.channels_last)
    try:
        return fit_pairs(model, sampler, len(sampler), config, log_dir=log_dir, progress=progress, callback=hook,
                         desc=f"rope {config.variant} w{config.width}")
    finally:
        model.to(memory_format=torch.contiguous_format)
        if writer is not None:
            writer.close()


# ---------------------------------------------------------------------------------------------- encoding
def _ties_next(model: CausalInfoGANModel) -> bool:
    """True: an image of s is decoded as G(z, s, s) — a frame generator g(z, s) ignores s', and under T s' ≈ s.
    False (two-channel InfoGAN/GAN): s' is an independent, free nuisance code searched alongside s and z."""
    return model.config.image_generator == "frame" or model.config.variant == "causal"


def _decode_first(model: CausalInfoGANModel, s: Tensor, z: Tensor, s_next: Tensor | None) -> Tensor:
    return model.generator.first(z, s, s if s_next is None else s_next)


class _FrozenEval:
    """G in eval mode (BN running statistics) with its parameters frozen, restored on exit."""

    def __init__(self, module: nn.Module) -> None:
        self.module = module

    def __enter__(self):
        self.mode = self.module.training
        self.flags = [p.requires_grad for p in self.module.parameters()]
        self.module.eval()
        for p in self.module.parameters():
            p.requires_grad_(False)
        return self.module

    def __exit__(self, *exc):
        for p, f in zip(self.module.parameters(), self.flags):
            p.requires_grad_(f)
        self.module.train(self.mode)


def latent_search(model: CausalInfoGANModel, images: np.ndarray | Tensor, *, restarts: int = 16, steps: int = 200,
                  lr: float = 0.05, init: tuple[Tensor, Tensor, Tensor | None] | None = None, seed: int = 0,
                  record_at: tuple[int, ...] = ()) -> dict[str, Tensor]:
    """The paper's encoding: argmin over (s, z) (and s' for InfoGAN/GAN) of the pixel MSE between G's o and each
    image, by Adam from `restarts` random starts (s ~ U(-1,1), z ~ N(0, 1)); s is kept in [-1, 1], z in [-3, 3].
    All restarts of all images run as one batch. `init` = (s, z, s' or None), each (n, ·): replaces restart 0
    (e.g. the amortised encoder's answer). Returns {"s", "z", "s_next" (or absent), "rmse"} of the best restart
    per image. The paper: 400 restarts × 1000 steps at lr 1e-2; the default is sized for a CPU.
    `record_at`: steps (≤ `steps`) after which every restart's RMSE is kept, as out["trace"] (len(record_at), n, r):
    Adam is elementwise and the loss a sum, so restart j evolves as if searched alone and one long search answers
    "what would fewer restarts or steps have reached" (`benchmarks/rope_encoding_budget.py`)."""
    target = _frames_tensor(images)
    n, r = len(target), int(restarts)
    if r < 1 or steps < 0:
        raise CiganError(f"restarts must be ≥ 1 and steps ≥ 0, got {restarts}, {steps}")
    d, nz = model.latent.dim, model.config.noise_dim
    gen = torch.Generator().manual_seed(seed)
    s = 2 * torch.rand(n, r, d, generator=gen) - 1
    z = torch.randn(n, r, nz, generator=gen)
    tie = _ties_next(model)
    s2 = None if tie else 2 * torch.rand(n, r, d, generator=gen) - 1
    if init is not None:
        s[:, 0], z[:, 0] = init[0], init[1]
        if s2 is not None and init[2] is not None:
            s2[:, 0] = init[2]
    params = [p.reshape(n * r, -1).clone().requires_grad_(True) for p in (s, z, s2) if p is not None]
    tgt = target.repeat_interleave(r, 0)
    if any(not 0 <= k <= steps for k in record_at):
        raise CiganError(f"record_at must lie in [0, steps={steps}], got {list(record_at)}")
    trace = {}
    with _FrozenEval(model.generator):
        opt = torch.optim.Adam(params, lr=lr)
        for i in range(steps):
            o = _decode_first(model, params[0], params[1], None if tie else params[2])
            err_i = (o - tgt).pow(2).mean((1, 2, 3))
            if i in record_at:  # the error of the codes before step i, i.e. after i steps
                trace[i] = err_i.detach().reshape(n, r).sqrt()
            loss = err_i.sum()
            grads = torch.autograd.grad(loss, params)
            for p, g in zip(params, grads):
                p.grad = g
            opt.step()
            with torch.no_grad():
                params[0].clamp_(-1, 1)
                params[1].clamp_(-3, 3)
                if not tie:
                    params[2].clamp_(-1, 1)
        with torch.no_grad():
            o = _decode_first(model, params[0], params[1], None if tie else params[2])
            err = (o - tgt).pow(2).mean((1, 2, 3)).reshape(n, r)
    if steps in record_at:
        trace[steps] = err.sqrt()
    best = err.argmin(1)
    rows = torch.arange(n)
    out = {"s": params[0].detach().reshape(n, r, d)[rows, best], "z": params[1].detach().reshape(n, r, nz)[rows, best],
           "rmse": err[rows, best].sqrt()}
    if not tie:
        out["s_next"] = params[2].detach().reshape(n, r, d)[rows, best]
    if record_at:
        out["trace"] = torch.stack([trace[k] for k in record_at])
    return out


class RopeEncoder(nn.Module):
    """E(o) → (s, z, s'): the amortised inverse of G (ours). The DCGAN trunk (leaky 0.2, BN) on one image, a conv
    head; s and s' through tanh (the prior's support), z linear. `free_next`: also predict s' (InfoGAN/GAN)."""

    def __init__(self, code_dim: int, noise_dim: int, width: int = 16, *, free_next: bool = False) -> None:
        super().__init__()
        self.code_dim, self.noise_dim, self.width, self.free_next = code_dim, noise_dim, width, free_next
        self.trunk = conv_trunk(1, width)
        self.head = nn.Conv2d(8 * width, code_dim * (2 if free_next else 1) + noise_dim, 4, 1, 0)
        init_dcgan(self)

    def forward(self, o: Tensor) -> tuple[Tensor, Tensor, Tensor | None]:
        h = self.head(self.trunk(as_images(o, "o"))).flatten(1)
        d = self.code_dim
        s, z = torch.tanh(h[:, :d]), h[:, d:d + self.noise_dim]
        s_next = torch.tanh(h[:, d + self.noise_dim:]) if self.free_next else None
        return s, z, s_next

    def spec(self) -> dict:
        return {"code_dim": self.code_dim, "noise_dim": self.noise_dim, "width": self.width,
                "free_next": self.free_next}


def train_encoder(model: CausalInfoGANModel, frames: np.ndarray | None = None, *, iterations: int = 1000,
                  batch: int = 64, lr: float = 1e-3, width: int | None = None, recon_weight: float = 1.0,
                  seed: int = 0, progress: bool = False) -> tuple[RopeEncoder, dict[str, list[float]]]:
    """Train a `RopeEncoder` for `model` (G frozen, eval mode). Each iteration: (1) codes (s, s', z) from the prior
    (and T) → o = G's image → loss MSE(E(o), codes); (2) if `frames` (real images) are given, a batch of them →
    G(E(x)) → recon_weight · pixel MSE against x (amortised latent search on the real data). Returns (E, history)."""
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed + 1)
    tie = _ties_next(model)
    enc = RopeEncoder(model.latent.dim, model.config.noise_dim, width or model.config.width, free_next=not tie)
    real = _frames_tensor(frames) if frames is not None and len(frames) else None
    opt = torch.optim.Adam(enc.parameters(), lr=lr, betas=(0.5, 0.999))
    hist: dict[str, list[float]] = {"iteration": [], "loss_code": [], "loss_recon": []}
    enc.train()
    with _FrozenEval(model.generator):
        for it in range(iterations):
            with torch.no_grad():
                s, s_next = model.sample_codes(batch, 1.0, gen)
                z = model.noise(batch, gen)
                o = _decode_first(model, s, z, None if tie else s_next)
            e_s, e_z, e_next = enc(o)
            loss_code = F.mse_loss(e_s, s) + F.mse_loss(e_z, z) + (F.mse_loss(e_next, s_next) if e_next is not None
                                                                    else 0.0)
            loss_recon = o.new_zeros(())
            if real is not None and recon_weight > 0:
                x = real[torch.randint(len(real), (batch,), generator=gen)]
                r_s, r_z, r_next = enc(x)
                loss_recon = F.mse_loss(_decode_first(model, r_s, r_z, r_next), x)
            loss = loss_code + recon_weight * loss_recon
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if (it + 1) % 50 == 0 or it + 1 == iterations:
                hist["iteration"].append(it + 1)
                hist["loss_code"].append(float(loss_code.detach()))
                hist["loss_recon"].append(float(loss_recon.detach()))
                if progress:
                    print(f"encoder {it + 1}/{iterations}: code {float(loss_code):.4f} recon {float(loss_recon):.4f}")
    enc.eval()
    return enc, hist


# ---------------------------------------------------------------------------------------------- abstraction
class TrajectoryScorer(Protocol):  # cigan.rope.classifier.CausalClassifier
    def trajectory_scores(self, frames: Tensor | np.ndarray) -> np.ndarray: ...


class RopeAbstraction:
    """Causal InfoGAN / InfoGAN / DCGAN on rope images behind the project's fit / encode / plan / decode interface.

    Args:
        variant: "causal", "infogan" or "gan" (the training config's variant).
        seed: training and sampling seed.
        encoder: "search" (the paper's latent search), "amortised" (E only; milliseconds) or "hybrid" (E's answer
            as restart 0 of a short latent search; the default once an encoder exists). "amortised"/"hybrid" need
            an encoder (fit with amortise=True, or `fit_encoder`).
        restarts, steps, lr: latent search (the paper: 400 × 1000 at 1e-2); hybrid_restarts, hybrid_steps for
            "hybrid".
        n_frames: frames per plan, start and goal codes included (the paper: 10).
        n_samples: best of K noise samples z per plan, by `classifier` (the paper 400, the released code 100).
            Without a classifier only the first z is decoded: never a silent fallback to D.
        noise: "encoded" (ours, the default: z runs from the start's encoded noise to the goal's, `NOISES`; no
            choice of K; needs the ends' noises, `plan_scored`) or "sampled" (the paper: one z per plan, the best
            of n_samples). Measured on the 57 rope tasks, seed 0: 5% of plans pass the exact check against 0%
            sampled (docs/decisions.md "Rope: resize convolutions and the encoded noise").
        haze_floor: decoded frames' pixels dimmer than this share of full rope brightness become background
            (`clear_haze`; 0: off, the default). A decoding choice, not training: G draws a faint dotted
            background that the exact check counts as brightness no rope explains, and real frames have none.
        spacing: "code" (the paper: equal steps along the path in code space, the default) or "image" (the path
            re-timed so that each step carries an equal share of the change G draws along it:
            `cigan.rope.retime`; `dense` points a step measure it).
        classifier: a causal classifier (`cigan.rope.classifier.CausalClassifier`) or None.
        amortise: `fit` also trains the amortised encoder (encoder_iterations, on the data's frames too).
        progress, log_dir: for training. **config: TrainConfig overrides of `rope_config`.
    """

    def __init__(self, variant: str = "causal", *, seed: int = 0, encoder: str = "hybrid", restarts: int = 16,
                 steps: int = 200, lr: float = 0.05, hybrid_restarts: int = 4, hybrid_steps: int = 50,
                 n_frames: int = 10, n_samples: int = 32, classifier: TrajectoryScorer | None = None,
                 noise: str = "encoded", haze_floor: float = 0.0, spacing: str = "code", dense: int = 8,
                 amortise: bool = True,
                 encoder_iterations: int = 1000, progress: bool = True,
                 log_dir: str | Path | None = None, **config) -> None:
        if encoder not in ENCODERS:
            raise CiganError(f"encoder must be one of {', '.join(ENCODERS)}, got {encoder!r}")
        if noise not in NOISES:
            raise CiganError(f"noise must be one of {', '.join(NOISES)}, got {noise!r}")
        if spacing not in SPACINGS or dense < 1:
            raise CiganError(f"spacing must be one of {', '.join(SPACINGS)} and dense ≥ 1, got {spacing!r} and "
                             f"{dense!r}")
        if not 0.0 <= haze_floor < 1.0:
            raise CiganError(f"haze_floor must be in [0, 1) (a share of full rope brightness), got {haze_floor!r}")
        if n_frames < 2 or n_samples < 1 or restarts < 1:
            raise CiganError(f"n_frames must be ≥ 2, n_samples and restarts ≥ 1; got {n_frames}, {n_samples}, "
                             f"{restarts}")
        if hybrid_restarts < 1 or hybrid_steps < 0:
            raise CiganError(f"hybrid_restarts must be ≥ 1 and hybrid_steps ≥ 0; got {hybrid_restarts}, {hybrid_steps}")
        self.variant, self.seed, self.encoder = variant, seed, encoder
        self.restarts, self.steps, self.lr = restarts, steps, lr
        self.hybrid_restarts, self.hybrid_steps = hybrid_restarts, hybrid_steps
        self.n_frames, self.n_samples, self.classifier, self.noise = n_frames, n_samples, classifier, noise
        self.haze_floor, self.spacing, self.dense = haze_floor, spacing, dense
        self.amortise, self.encoder_iterations = amortise, encoder_iterations
        self.progress, self.log_dir, self.config = progress, log_dir, config
        self.train_config = rope_config(variant, seed=seed, **config)

    # ------------------------------------------------------------------ fitting
    def fit(self, data: RopeData) -> "RopeAbstraction":
        self.model_ = train_rope(data, self.train_config, log_dir=self.log_dir, progress=self.progress)
        self.encoder_ = None
        if self.amortise:
            self.fit_encoder(np.asarray(data.frames))
        return self

    def fit_refiner(self, frames: np.ndarray, **options) -> "RopeAbstraction":
        """Train a frame refiner R (`cigan.rope.refiner.train_refiner` options) on `frames` (training frames, never
        the held-out ones) at their amortised codes; decode then draws R(G(z, s)). Needs the amortised encoder."""
        from cigan.rope.refiner import train_refiner

        model = self._check_fitted()
        if getattr(self, "encoder_", None) is None:
            raise CiganError("fit_refiner needs the amortised encoder (fit with amortise=True, or fit_encoder)")
        with torch.no_grad():
            x = _frames_tensor(frames)
            s, z, s_next = zip(*(self.encoder_(x[i:i + 512]) for i in range(0, len(x), 512)))
        codes = {"s": torch.cat(s), "z": torch.cat(z)}
        tie = _ties_next(model)
        nxt = None if tie else torch.cat(s_next)
        if nxt is not None:  # a free s' (InfoGAN, GAN): R sees G's frame at the encoder's s' of each frame
            codes["s"] = torch.cat([codes["s"], nxt], 1)
        d = model.latent.dim

        def frames_of(sc: Tensor, zc: Tensor) -> Tensor:
            with _FrozenEval(model.generator):
                return _decode_first(model, sc[:, :d], zc, None if tie else sc[:, d:])

        options.setdefault("seed", self.seed)
        self.refiner_, self.refiner_history_ = train_refiner(frames_of, codes, frames, **options)
        return self

    def fit_encoder(self, frames: np.ndarray | None = None, **options) -> "RopeAbstraction":
        """(Re)train the amortised encoder for the fitted model (`train_encoder` options)."""
        options.setdefault("iterations", self.encoder_iterations)
        options.setdefault("seed", self.seed)
        self.encoder_, self.encoder_history_ = train_encoder(self._check_fitted(), frames, **options)
        return self

    def fit_decoder(self, data: RopeData, **options) -> "RopeAbstraction":
        """The decoder phase (`cigan.rope.decoder`, `DecoderConfig` options): G and the amortised encoder learn to
        redraw `data`'s frames (training runs, never the held-out ones) at the encoder's codes, Q and T frozen (D
        too unless `line_weight` > 0).
        Needs the amortised encoder. The phase's config and history are saved with the checkpoint."""
        from cigan.rope.decoder import DecoderConfig, fit_decoder

        model = self._check_fitted()
        if getattr(self, "encoder_", None) is None:
            raise CiganError("fit_decoder needs the amortised encoder (fit with amortise=True, or fit_encoder)")
        unknown = sorted(set(options) - set(DecoderConfig.__dataclass_fields__))
        if unknown:
            raise CiganError(f"fit_decoder: unknown option(s) {', '.join(unknown)}; expected DecoderConfig's "
                             f"{', '.join(DecoderConfig.__dataclass_fields__)}")
        config = DecoderConfig(**options).validate()
        sampler = RopePairs(data.frames, np.asarray(data.pairs(1, moved_only=True)))
        ends = None
        if config.line_weight > 0:  # the lines' ends: 5–9 frames apart in one run, as the benchmark's tasks
            ends = RopePairs(data.frames, np.concatenate([data.pairs(k) for k in range(5, 10)]))
        model.to(memory_format=torch.channels_last)  # as train_rope: faster convolutions on a CPU
        try:
            hist = fit_decoder(model, self.encoder_, sampler, len(sampler), config, ends=ends,
                               n_ends=0 if ends is None else len(ends), seed=self.seed)
        finally:
            model.to(memory_format=torch.contiguous_format)
        self.decoder_phase_ = {"config": asdict(config), "history": hist}
        return self

    @classmethod
    def from_model(cls, model: CausalInfoGANModel, encoder_net: RopeEncoder | None = None, **options) -> "RopeAbstraction":
        cfg = model.config.to_dict()
        for k in ("seed", "variant"):
            cfg.pop(k)
        self = cls(model.config.variant, seed=model.config.seed, **options, **cfg)
        self.model_, self.encoder_ = model.eval(), encoder_net
        return self

    def _check_fitted(self) -> CausalInfoGANModel:
        if getattr(self, "model_", None) is None:
            raise CiganError("this rope model is not fitted: call fit(data) or RopeAbstraction.load(directory)")
        return self.model_

    # ------------------------------------------------------------------ save / load
    def save(self, directory: str | Path, *, storage: str = "float32") -> Path:
        """checkpoint.save of the model, with the encoder's tensors as extras "encoder.*" (atomic writes);
        `storage="float16"` halves the file (`checkpoint.STORAGES`: the shipped model's)."""
        model = self._check_fitted()
        extras, spec = {}, None
        if getattr(self, "encoder_", None) is not None:
            extras = {f"encoder.{k}": v for k, v in self.encoder_.state_dict().items()}
            spec = self.encoder_.spec()
        meta = {"rope_abstraction": {"encoder_spec": spec, "encoder": self.encoder, "restarts": self.restarts,
                                     "steps": self.steps, "lr": self.lr, "hybrid_restarts": self.hybrid_restarts,
                                     "hybrid_steps": self.hybrid_steps, "n_frames": self.n_frames,
                                     "n_samples": self.n_samples, "noise": self.noise,
                                     "haze_floor": self.haze_floor, "spacing": self.spacing,
                                     "dense": self.dense}}
        if getattr(self, "decoder_phase_", None) is not None:  # provenance: load keeps it, planning ignores it
            meta["decoder_phase"] = self.decoder_phase_
        return checkpoint.save(model, directory, extras=extras, meta=meta, storage=storage)

    @classmethod
    def load(cls, directory: str | Path, *, classifier: TrajectoryScorer | None = None, **options) -> "RopeAbstraction":
        loaded = checkpoint.load(directory, DOMAIN, latent="continuous")
        model = loaded.model
        if model.config.network != "dcgan":
            raise CiganError(f"checkpoint {str(directory)!r} is not a DCGAN (image) model")
        saved = dict(loaded.meta.get("rope_abstraction", {}))
        spec = saved.pop("encoder_spec", None)
        encoder = None
        if spec is not None:
            encoder = RopeEncoder(spec["code_dim"], spec["noise_dim"], spec["width"], free_next=spec["free_next"])
            state = {k[len("encoder."):]: v for k, v in loaded.extras.items() if k.startswith("encoder.")}
            try:
                encoder.load_state_dict(state)
            except RuntimeError as e:
                raise CiganError(f"checkpoint {str(directory)!r}: encoder tensors do not match ({e})") from None
            encoder.eval()
        elif saved.get("encoder") in ("amortised", "hybrid"):
            saved["encoder"] = "search"
        saved.update(options)
        self = cls.from_model(model, encoder, classifier=classifier, progress=False, **saved)
        if "decoder_phase" in loaded.meta:  # kept, so that a model saved again (e.g. shipped) keeps its record
            self.decoder_phase_ = loaded.meta["decoder_phase"]
        return self

    # ------------------------------------------------------------------ encode / plan / decode
    def encode_full(self, obs: np.ndarray | Tensor, method: str | None = None) -> dict[str, Tensor]:
        """{"s", "z", ("s_next"), "rmse"} for images (n, 64, 64) or (n, 1, 64, 64), by `method` (default
        self.encoder; "hybrid"/"amortised" fall back to "search" when no encoder is fitted)."""
        model = self._check_fitted()
        x = _frames_tensor(obs)
        method = method or self.encoder
        if method not in ENCODERS:
            raise CiganError(f"encoder must be one of {', '.join(ENCODERS)}, got {method!r}")
        enc = getattr(self, "encoder_", None)
        if method != "search" and enc is None:
            if method == "amortised":
                raise CiganError("encoder='amortised' needs a fitted encoder (fit with amortise=True or fit_encoder)")
            method = "search"
        if method == "search":
            return latent_search(model, x, restarts=self.restarts, steps=self.steps, lr=self.lr, seed=self.seed)
        with torch.no_grad():
            s, z, s_next = enc(x)
        if method == "hybrid":
            return latent_search(model, x, restarts=self.hybrid_restarts, steps=self.hybrid_steps, lr=self.lr,
                                 init=(s, z, s_next), seed=self.seed)
        with torch.no_grad(), _FrozenEval(model.generator):
            err = (_decode_first(model, s, z, None if _ties_next(model) else s_next) - x).pow(2).mean((1, 2, 3))
        out = {"s": s, "z": z, "rmse": err.sqrt()}
        if s_next is not None:
            out["s_next"] = s_next
        return out

    def encode(self, obs: np.ndarray | Tensor) -> np.ndarray:
        """Codes s (n, code_dim) of images (n, 64, 64) (the abstract states)."""
        return self.encode_full(obs)["s"].numpy().astype(np.float64)

    def plan(self, s_start: np.ndarray, s_goal: np.ndarray) -> list[np.ndarray]:
        """Linear interpolation start → goal in `n_frames` codes, (n_frames, code_dim) per pair."""
        a, b = np.atleast_2d(np.asarray(s_start, dtype=np.float64)), np.atleast_2d(np.asarray(s_goal, dtype=np.float64))
        d = self._check_fitted().latent.dim
        if a.shape != b.shape or a.shape[1] != d:
            raise CiganError(f"start and goal codes must both be shaped (n, {d}), got {a.shape} and {b.shape}")
        w = np.linspace(0.0, 1.0, self.n_frames)[:, None]
        return [(1 - w) * sa + w * sb for sa, sb in zip(a, b)]

    def finish(self, frames: Tensor) -> Tensor:
        """G's frames (..., 64, 64) as the model's plans show them: through the frame refiner when one is fitted,
        then the haze floor. Every planner that draws frames from G passes them through here."""
        if getattr(self, "refiner_", None) is not None:
            frames = self.refiner_.refine(frames)
        return clear_haze(frames, self.haze_floor)

    @torch.no_grad()
    def decode_scored(self, paths: Sequence[np.ndarray], noise_ends: tuple[np.ndarray, np.ndarray] | None = None
                      ) -> tuple[list[np.ndarray], np.ndarray]:
        """Frames (T, 64, 64) float32 per code path (T, code_dim), and the classifier score of each chosen plan
        (NaN without a classifier). Without `noise_ends`: the best of n_samples z per path (one z per plan),
        reproducible (self.seed). With `noise_ends` = (z of the starts, z of the goals), each (n, noise_dim): path
        i decodes `noise_path` between its two noises instead (one candidate; the classifier only scores it)."""
        model = self._check_fitted()
        G = model.generator
        was_training = G.training
        G.eval()
        k = self.n_samples if self.classifier is not None and noise_ends is None else 1
        if noise_ends is not None:
            z_a, z_b = (torch.as_tensor(np.asarray(z), dtype=torch.float32) for z in noise_ends)
            if z_a.shape != (len(paths), model.config.noise_dim) or z_b.shape != z_a.shape:
                raise CiganError(f"noise_ends must be two arrays shaped ({len(paths)}, {model.config.noise_dim}), got "
                                 f"{tuple(z_a.shape)} and {tuple(z_b.shape)}")
        out, scores = [], []
        try:
            for i, path in enumerate(paths):
                codes = torch.as_tensor(np.asarray(path), dtype=torch.float32)
                if codes.dim() != 2 or codes.shape[0] < 2 or codes.shape[1] != model.latent.dim:
                    raise CiganError(f"a path must be shaped (T ≥ 2, {model.latent.dim}), got {tuple(codes.shape)}")
                if noise_ends is None:
                    gen = torch.Generator().manual_seed(self.seed * 1_000_003 + i)
                    z = model.noise(k, gen)
                else:
                    z = noise_path(z_a[i], z_b[i], codes.shape[0])[None]
                codes = codes[None].expand(k, -1, -1)
                if self.spacing == "image":
                    z = z[:, None].expand(-1, codes.shape[1], -1) if z.dim() == 2 else z
                    codes, z, _ = even_image_steps(lambda zz, cc: self.finish(G.decode_path(zz, cc)), codes, z,
                                                   dense=self.dense)
                frames = self.finish(G.decode_path(z, codes))  # (k, T, 64, 64)
                if self.classifier is not None:
                    sc = np.asarray(self.classifier.trajectory_scores(frames), dtype=np.float64)
                    best = int(np.argmax(sc))
                    scores.append(float(sc[best]))
                else:
                    best = 0
                    scores.append(float("nan"))
                out.append(frames[best].numpy().astype(np.float32))
        finally:
            G.train(was_training)
        return out, np.asarray(scores)

    def decode(self, paths: Sequence[np.ndarray], starts: np.ndarray | None = None, goals: np.ndarray | None = None
               ) -> list[np.ndarray]:
        """Generated frames (n_frames, 64, 64) per plan (the generated start and goal, not the real ones), one z
        per plan (noise "sampled"; "encoded" needs the ends' noises: `plan_observations`)."""
        return self.decode_scored(paths)[0]

    def plan_scored(self, starts: np.ndarray, goals: np.ndarray) -> tuple[list[np.ndarray], np.ndarray, dict]:
        """encode → plan → decode for start / goal images (n, 64, 64), by self.noise: (frames per plan, classifier
        scores, the ends' encodings `encode_full` of starts then goals)."""
        n = len(starts)
        codes = self.encode_full(np.concatenate([np.asarray(starts), np.asarray(goals)]))
        s = codes["s"].numpy().astype(np.float64)
        frames, scores = self.decode_scored(self.plan(s[:n], s[n:]), self.noise_ends(codes, n))
        return frames, scores, codes

    def noise_ends(self, codes: dict[str, Tensor], n: int) -> tuple[np.ndarray, np.ndarray] | None:
        """`decode_scored`'s noise_ends for `encode_full` codes of n starts followed by n goals: their noises when
        self.noise is "encoded", else None (the best of K)."""
        if self.noise != "encoded":
            return None
        z = codes["z"].numpy()
        return z[:n], z[n:]

    def plan_observations(self, starts: np.ndarray, goals: np.ndarray) -> list[np.ndarray]:
        """encode → plan → decode for start / goal images (n, 64, 64)."""
        return self.plan_scored(starts, goals)[0]

    def timed_encode(self, obs: np.ndarray, method: str | None = None) -> tuple[np.ndarray, float]:
        """(codes, seconds per image) — for benchmarks."""
        t0 = time.perf_counter()
        codes = self.encode_full(obs, method)["s"].numpy()
        return codes, (time.perf_counter() - t0) / max(len(codes), 1)


def clear_haze(frames: Tensor, floor: float) -> Tensor:
    """Frames in [-1, 1] with every pixel dimmer than `floor` (a share of full rope brightness, 0 = background)
    set to the background's -1; floor 0 returns the frames as they are. A blend's weaker rope goes when it is
    dimmer than the floor (the frame is then its stronger rope); a half-and-half blend stays a blend, and a rope
    drawn too dim is cut, which the check sees as missing brightness (benchmarks/rope_haze_blends.py measures
    both)."""
    if floor <= 0.0:
        return frames
    return torch.where((frames + 1.0) / 2.0 < floor, torch.full_like(frames, -1.0), frames)


def noise_path(z_start: Tensor, z_goal: Tensor, n_frames: int) -> Tensor:
    """(n_frames, *z_start.shape) noises from z_start to z_goal (each (noise_dim,), or a batch (n, noise_dim)):
    (1-w)·a + w·b, divided by √((1-w)² + w²) so that the path keeps N(0, 1)'s per-coordinate variance for
    independent a and b (a straight line halves it midway, and G only saw z of unit variance)."""
    w = torch.linspace(0.0, 1.0, n_frames, dtype=z_start.dtype).reshape(-1, *[1] * z_start.dim())
    return ((1 - w) * z_start + w * z_goal) / ((1 - w) ** 2 + w ** 2).sqrt()
