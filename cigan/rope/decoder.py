"""The decoder phase (ours): after the GAN and its amortised encoder, G and the encoder E learn together to redraw
the training frames at E's codes, G(E(x)) ≈ x, while G keeps its own training loss against D, Q and T.

Why: a plan's frames are G's drawings of codes between the encoded start and goal, and G draws even the real
paths loosely at their own codes (README, "Plans along T's transitions"), so no choice of codes can make such a
plan pass the check. The GAN's coverage term ties G's range to the real ropes only at Q's code and a random z,
not at the codes the plans use. On the 2D domains a phase after the GAN, on G alone, is what made G's samples
cover the data (`cigan.model.coverage`); this is the image domain's counterpart, with the encoder that plans use.

Causal InfoGAN may also pull E's codes of each real one-poke pair to one step of its transition model
(`step_weight`: −log T(E(x')|E(x)), the paper's prior on a real transition), so that real paths run in short steps
through the codes the line interpolates. InfoGAN and the DCGAN have no T, so for them that term is undefined and
refused. And it may train G and E on the plans' own steps (`line_weight`): the straight line between the codes of
two real frames a task apart, drawn by G, each consecutive pair judged by D as a one-poke pair — the transitions
the line planner makes rather than T's random steps, which are all the GAN trained on. D then learns too, against
the real one-poke pairs. InfoGAN's and the DCGAN's D judge single frames (o, o), so that term is refused for them
as well: it is Causal InfoGAN's pair structure at work. Its own short loop, like the coverage phase's and the
critic's; Q and T are not changed.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F

from cigan.errors import CiganError
from cigan.model.step import bce, draw, generate, losses_g, what_d_sees
from cigan.model.step import loss_d as loss_d_of
from cigan.rope.model import noise_path

__all__ = ["DecoderConfig", "fit_decoder"]


@dataclass
class DecoderConfig:
    """The decoder phase (`fit_decoder`)."""

    iterations: int = 300
    """Adam steps on G and E (0: none)."""
    lr: float = 5e-5
    """Adam learning rate (the GAN's is 2e-4: a fine-tune, not a new training)."""
    redraw_weight: float = 1.0
    """Weight of E's redraw error, the mean L2 norm ‖G(E(x)) − x‖ over real frames (the units of the GAN's
    coverage term, which weighs 0.3)."""
    step_weight: float = 0.0
    """Causal InfoGAN only: weight of −log T(s_E(x')|s_E(x)) / code size over real one-poke pairs (0: off)."""
    trains_encoder: bool = True
    """E learns with G (its code loss on G's samples, as `train_encoder`'s, keeps it G's inverse); False: E frozen."""
    line_weight: float = 0.0
    """Causal InfoGAN only: weight of the adversarial term on the plans' own steps — pairs of real frames 5–9 frames
    apart in one run (as the tasks' ends) are encoded by E, the straight line between their codes drawn by G in
    `line_frames` frames, and D (trained here too, against the real one-poke pairs) judges each consecutive pair
    of the line as a one-poke pair; G and E are pulled to lines that D takes for pokes (0: off, D frozen)."""
    line_tasks: int = 8
    """Pairs of real ends per step for `line_weight`."""
    line_frames: int = 10
    """Frames of each line (the plans': 10)."""

    def validate(self) -> "DecoderConfig":
        if (self.iterations < 0 or self.lr <= 0 or self.redraw_weight < 0 or self.step_weight < 0
                or self.line_weight < 0 or self.line_tasks < 1 or self.line_frames < 2):
            raise CiganError("the decoder phase needs iterations ≥ 0, lr > 0, weights ≥ 0, line_tasks ≥ 1 and "
                             f"line_frames ≥ 2; got {asdict(self)}")
        return self


def fit_decoder(model, encoder, sample, n_pairs: int, config: DecoderConfig | None = None, *, ends=None,
                n_ends: int = 0, seed: int = 0) -> dict[str, list[float]]:
    """Fine-tune `model.generator` (and `encoder`, a `cigan.rope.model.RopeEncoder`) in place on the real pairs
    `sample(idx, gen) -> (o, o')` (idx < n_pairs; `cigan.rope.model.RopePairs`); `ends` (idx < n_ends, the same
    kind of sampler) gives the lines' real ends when `config.line_weight` > 0. Returns the history (every 25 steps
    and the last): iteration, loss_g (G's own training loss), redraw, step, code, line, loss_d, seconds."""
    config = (config or DecoderConfig()).validate()
    cfg, latent, G, D = model.config, model.latent, model.generator, model.discriminator
    causal = cfg.variant == "causal"
    if config.step_weight > 0 and not causal:
        raise CiganError(f"step_weight needs a transition model T: the {cfg.variant} variant has none")
    if config.line_weight > 0 and not causal:  # their D sees one frame twice, (o, o), and knows no transition
        raise CiganError(f"line_weight needs a discriminator of one-poke pairs: the {cfg.variant} variant's "
                         "judges single frames")
    lines = config.line_weight > 0
    if lines and (ends is None or n_ends < 1):
        raise CiganError("line_weight needs the lines' real ends (ends, n_ends ≥ 1)")
    hist: dict[str, list[float]] = {k: [] for k in ("iteration", "loss_g", "redraw", "step", "code", "line",
                                                    "loss_d", "seconds")}
    if config.iterations == 0:
        return hist
    frozen = ([] if lines else [D]) + [model.posterior, latent]
    saved = [{k: v.clone() for k, v in m.state_dict().items()} for m in frozen]  # BN statistics included
    flags = [[p.requires_grad for p in m.parameters()] for m in frozen]
    for m in frozen:
        m.requires_grad_(False)
    params = list(G.parameters()) + (list(encoder.parameters()) if config.trains_encoder else [])
    opt = torch.optim.Adam(params, lr=config.lr, betas=(cfg.beta1, 0.999))
    opt_d = torch.optim.Adam(D.parameters(), lr=config.lr, betas=(cfg.beta1, 0.999)) if lines else None
    gen = torch.Generator().manual_seed(seed + 53)
    w_line = torch.linspace(0.0, 1.0, config.line_frames)[:, None, None]  # (T, 1, 1)
    zero = torch.zeros(())
    tie = cfg.image_generator == "frame" or causal
    model.train()
    encoder.train(config.trains_encoder)
    t0 = time.perf_counter()
    try:
        for it in range(config.iterations):
            # ------------------------------------ G's own loss (Q, T frozen; D too without lines), no instance noise
            draws = draw(model, sample, n_pairs, cfg, cfg.iterations, 1.0, gen)
            pairs = generate(model, draws, 1.0, cfg)
            seen = what_d_sees(pairs, draws, 0.0, cfg)
            line = loss_d = step = code = zero
            if lines:  # ------------------------------------ the plans' own steps: the line between encoded ends
                xa, xb = ends(torch.randint(n_ends, (config.line_tasks,), generator=gen), gen)
                (sa, za, _), (sb, zb, _) = encoder(xa), encoder(xb)
                s_line = (1 - w_line) * sa + w_line * sb  # (T, B, d)
                z_line = noise_path(za, zb, config.line_frames)  # (T, B, noise_dim), as the plans' noise
                f = G.frames(z_line.flatten(0, 1), s_line.flatten(0, 1)).unflatten(0, s_line.shape[:2])
                f0, f1 = f[:-1].flatten(0, 1), f[1:].flatten(0, 1)
                # D step: the iteration's D loss, and the line's steps as generated pairs (a pure batch, as D's BN)
                loss_d = loss_d_of(model, seen, cfg) + bce(D(f0.detach(), f1.detach()), 0.0)
                opt_d.zero_grad(set_to_none=True)
                loss_d.backward()
                opt_d.step()
                line = bce(D(f0, f1), 1.0)
            loss_g, _ = losses_g(model, pairs, seen, draws, cfg)
            # ------------------------------------------------ redraw the real frames at E's codes
            x = torch.cat([draws["o_real"], draws["o_next_real"]])
            e_s, e_z, e_next = encoder(x)
            x_hat = G.first(e_z, e_s, e_s if tie or e_next is None else e_next)
            redraw = (x_hat - x).flatten(1).norm(dim=1).mean()
            # ------------------------------------------------ real one-poke pairs one step of T apart
            if config.step_weight > 0:
                n = len(draws["o_real"])
                step = -latent.log_prob_next(e_s[:n], e_s[n:]).mean() / latent.dim
            # ------------------------------------------------ E stays G's inverse on G's own samples
            if config.trains_encoder:
                g_s, g_z, g_next = encoder(pairs["o_fake"].detach())
                code = F.mse_loss(g_s, pairs["s"]) + F.mse_loss(g_z, draws["z"])
                if g_next is not None:
                    code = code + F.mse_loss(g_next, pairs["s_next"])
            loss = loss_g + config.redraw_weight * redraw + config.step_weight * step + code + config.line_weight * line
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if lines:  # G's step also left gradients in D's parameters; the next D step starts from zero
                D.zero_grad(set_to_none=True)
            if (it + 1) % 25 == 0 or it + 1 == config.iterations:
                for k, v in (("iteration", it + 1), ("loss_g", loss_g), ("redraw", redraw), ("step", step),
                             ("code", code), ("line", line), ("loss_d", loss_d), ("seconds", time.perf_counter() - t0)):
                    hist[k].append(float(v.detach()) if torch.is_tensor(v) else float(v))
                if not all(math.isfinite(hist[k][-1]) for k in hist):
                    raise CiganError(f"the decoder phase diverged at step {it + 1}: "
                                     + ", ".join(f"{k}={hist[k][-1]}" for k in hist))
    finally:
        for m, state, fl in zip(frozen, saved, flags):
            m.load_state_dict(state)
            for p, f in zip(m.parameters(), fl):
                p.requires_grad_(f)
        model.eval()
        encoder.eval()
    return hist
